#!/usr/bin/env bash
# The README's test command: the Rust tests, then the integrations in the programs users run them in
# (each script installs what it needs from the registries when absent and says how long it took).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --locked
# The Python package: a venv, pip install ./crates/python (a release build), pytest.
scripts/test-python.sh
# The Blender add-on in real Blender, with the binary `cargo test` built.
TSSR_BIN=target/debug/tssr scripts/test-blender.sh
# The report page (sortable tables, every case in 3D) in a real headless Chromium.
TSSR=target/debug/tssr scripts/test-report.sh
