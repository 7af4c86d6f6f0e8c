#!/usr/bin/env bash
# Set-up for a fresh machine: a Rust toolchain (stable, >= 1.89) with rustfmt and clippy.
# Nothing else is needed: every dependency is a crate fetched by cargo from crates.io.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found. Install Rust from https://rustup.rs (stable toolchain), then re-run." >&2
  exit 1
fi
if command -v rustup >/dev/null 2>&1; then
  for c in rustfmt clippy; do
    rustup component list --installed 2>/dev/null | grep -q "^$c" || rustup component add "$c" || {
      echo "setup: could not add the $c component (rustup component add $c)" >&2; exit 1; }
  done
fi
cargo fetch --locked
echo "setup: ok ($(cargo --version))"
