#!/usr/bin/env bash
# The report page in a real headless Chromium (issue 15, part 3): builds tssr, writes a small eval
# report with the built-in model, and checks its index.html with scripts/test-report.py (loads with
# no console error, tables there and sortable, every 3D view non-blank on a screenshot, the wireframe
# switch and the ground-truth flip change the picture, the PNG sheets without WebGL, an empty output,
# 100 cases on one WebGL context, no sideways scrolling at 1280 px). Chromium draws WebGL in
# software (SwiftShader) where there is no GPU.
#
# usage: scripts/test-report.sh [REPORT_DIR]   (an existing report to check instead of a new one)
# env:   TSSR=path/to/tssr (default: a release build; after `cargo test`, target/debug/tssr is a
#        fresh optimised build: `TSSR=target/debug/tssr scripts/test-report.sh` saves the release
#        build), CHROMIUM=path/to/chromium
# Installs Debian's chromium (and python3) with apt-get when they are absent.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt() {
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "test-report: $1 not found and no apt-get to install it; set CHROMIUM=... or install it" >&2
    exit 1
  fi
  local sudo=""
  [ "$(id -u)" = 0 ] || sudo="sudo"
  echo "test-report: installing $1 (apt-get)" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "$1" >/dev/null
}

browser="${CHROMIUM:-}"
if [ -z "$browser" ]; then
  for b in chromium chromium-browser google-chrome; do
    if command -v "$b" >/dev/null 2>&1; then browser="$b"; break; fi
  done
fi
if [ -z "$browser" ]; then
  need_apt chromium
  browser=chromium
fi
command -v python3 >/dev/null 2>&1 || need_apt python3

made=""
if [ $# -ge 1 ]; then
  report="$1"
else
  tssr="${TSSR:-}"
  if [ -z "$tssr" ]; then
    cargo build --release --locked -p tssr-cli
    tssr=target/release/tssr
  fi
  made="$(mktemp -d)"
  report="$made/report"
  # Three validation shapes, few steps: the page, not the model, is under test.
  "$tssr" eval --data validation:3 --steps 4 --metric-points 2000 --out "$report" >/dev/null
fi
echo "test-report: $("$browser" --version 2>/dev/null | head -1)"
python3 scripts/test-report.py "$browser" "$report"
# Kept on failure (set -e stops before this) for a look.
[ -z "$made" ] || rm -rf "$made"
