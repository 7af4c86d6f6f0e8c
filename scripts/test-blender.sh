#!/usr/bin/env bash
# The Blender add-on's tests (integrations/blender/): the add-on zipped, installed into a throw-away
# Blender user folder, enabled, and run on meshes with the tssr binary, in real Blender:
#   1. background mode (blender -b): tests/test_addon.py (results, transforms, the source untouched,
#      every error path, the package path over a stand-in module);
#   2. with a window on a virtual X display (xvfb-run): tests/test_modal.py (the interactive run:
#      progress in the status bar, Esc, an error while running). Skipped with TSSR_BLENDER_GUI=0.
# Installs Debian's blender (and python3-numpy, xvfb) with apt-get when absent; builds the tssr binary
# (cargo build --release -p tssr-cli; a no-op when it is up to date) unless TSSR_BIN names one.
# Prints how long the install, the build and each test took.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
gui=${TSSR_BLENDER_GUI:-1}

# --- Blender and what the tests need ------------------------------------------------------------
t=$(now)
pkgs=()
command -v blender >/dev/null 2>&1 || pkgs+=(blender)
if command -v dpkg >/dev/null 2>&1; then
  dpkg -s python3-numpy >/dev/null 2>&1 || pkgs+=(python3-numpy)   # the package path's test
  [ "$gui" = 0 ] || command -v xvfb-run >/dev/null 2>&1 || pkgs+=(xvfb xauth libgl1-mesa-dri)
fi
if [ ${#pkgs[@]} -gt 0 ]; then
  if ! command -v apt-get >/dev/null 2>&1; then
    echo "test-blender: install ${pkgs[*]} (Blender 3.x or newer as 'blender' on PATH)" >&2; exit 1
  fi
  sudo=()
  [ "$(id -u)" = 0 ] || sudo=(sudo)
  apt=("${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 -q)
  echo "test-blender: apt-get install ${pkgs[*]}"
  "${apt[@]}" install -y --no-install-recommends "${pkgs[@]}" >/dev/null 2>&1 || {
    "${apt[@]}" update >/dev/null
    "${apt[@]}" install -y --no-install-recommends "${pkgs[@]}" >/dev/null
  }
fi
install_s=$(since "$t")
blender --version 2>/dev/null | head -1

# --- the tssr binary ----------------------------------------------------------------------------
t=$(now)
if [ -z "${TSSR_BIN:-}" ]; then
  cargo build --release --locked -p tssr-cli
  TSSR_BIN=$repo/target/release/tssr
fi
[ -x "$TSSR_BIN" ] || { echo "test-blender: no tssr binary at $TSSR_BIN" >&2; exit 1; }
export TSSR_BIN
build_s=$(since "$t")

# --- the add-on's zip and a throw-away Blender user folder ---------------------------------------
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
export TSSR_BLENDER_ZIP=$tmp/tssr_remesh.zip
if command -v python3 >/dev/null 2>&1; then
  python3 integrations/blender/make_zip.py "$TSSR_BLENDER_ZIP" >/dev/null
else
  blender -b --factory-startup --python integrations/blender/make_zip.py -- "$TSSR_BLENDER_ZIP" >/dev/null
fi
export BLENDER_USER_CONFIG=$tmp/config BLENDER_USER_SCRIPTS=$tmp/scripts

# --- the tests ----------------------------------------------------------------------------------
# Each log is printed without the operators' report lines (the tests check them), in full on failure.
run_test() {
  local name=$1 log=$tmp/$1.log rc=0
  shift
  "$@" >"$log" 2>&1 || rc=$?
  if [ "$rc" = 0 ]; then
    grep -vE '^(Info|Error|Warning): |^OBJ import|^Blender quit|^$' "$log" || true
  else
    cat "$log"
    echo "test-blender: $name failed (exit code $rc)" >&2
    exit 1
  fi
}
t=$(now)
run_test test_addon blender -b --factory-startup --python-exit-code 1 \
  --python integrations/blender/tests/test_addon.py
background_s=$(since "$t")

window_s=skipped
if [ "$gui" != 0 ]; then
  t=$(now)
  rm -rf "$tmp/config" "$tmp/scripts"
  run_test test_modal timeout 600 xvfb-run -a -s "-screen 0 1280x800x24" \
    blender --factory-startup --enable-event-simulate --python integrations/blender/tests/test_modal.py
  window_s="$(since "$t") s"
fi
echo "test-blender: ok (install ${install_s} s, tssr build ${build_s} s, background tests ${background_s} s," \
  "window tests ${window_s})"
