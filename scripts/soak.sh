#!/usr/bin/env bash
# Crash soak of training (the fault issue): a micro model trains to a fixed step count while the
# driver (crates/cli/tests/soak.rs) kills it at random moments — SIGKILL, and SIGTERM one time in
# four, many inside checkpoint writes — and restarts it with --resume each time; at the end the
# weights and optimiser state must be bit-identical to an uninterrupted run, the log must have every
# step once, no temporary file may be left, and no kill may lose more than --checkpoint-every steps.
#
#   scripts/soak.sh [KILLS [STEPS [SEED]]]     (default 60 kills, 3000 steps)
#
# `cargo test` runs the same test with 8 kills over 300 steps.
set -euo pipefail
cd "$(dirname "$0")/.."
export TSSR_SOAK_KILLS="${1:-60}" TSSR_SOAK_STEPS="${2:-3000}" TSSR_SOAK_SEED="${3:-24301}"
time cargo test --locked -p tssr-cli --test soak -- --nocapture 2>&1 | grep -E "^soak:|test result|panicked|assert"
