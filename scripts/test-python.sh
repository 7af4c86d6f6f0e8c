#!/usr/bin/env bash
# The Python package's tests (crates/python, issue 15): a venv with maturin, numpy, pytest and trimesh
# from PyPI; the package built from this workspace and installed as a user installs it
# (`pip install ./crates/python`); the release CLI the tests compare with; pytest.
#
#   scripts/test-python.sh [pytest args...]
#
# mypy checks the type stub (tssr/_tssr.pyi) against the module.
#
# Environment: PYTHON (the interpreter for the venv, default python3), TSSR_PY_VENV (default
# .venv-python, gitignored; kept between runs), CARGO_BUILD_JOBS (passed on to cargo).
set -euo pipefail
cd "$(dirname "$0")/.."
start=$SECONDS
venv=${TSSR_PY_VENV:-.venv-python}
case $venv in /*) ;; *) venv="$PWD/$venv" ;; esac
python=${PYTHON:-python3}

step() { printf '== %s (%d s)\n' "$*" $((SECONDS - start)); }

export PATH="$venv/bin:$PATH" # the build backend runs `maturin` from PATH
step "venv $venv"
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "maturin>=1.7,<2" numpy pytest trimesh mypy

step "the CLI the tests compare with: cargo build --release -p tssr-cli -p tssr-python"
# With tssr-python in the same build, the dependencies get the features the package's build (by
# maturin, next) resolves, so it reuses them instead of building candle & co. a second time.
cargo build --release --locked -p tssr-cli -p tssr-python

step "pip install ./crates/python (maturin, release, abi3)"
# Build isolation off: the venv already has the build backend (maturin), so no second download.
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-build-isolation --force-reinstall \
    --no-deps ./crates/python
"$venv/bin/python" -c 'import tssr, sys; print("tssr", tssr.__version__, "from", tssr.__file__, "on Python", sys.version.split()[0])'

step "pytest"
# From the tests' folder's parent, so `import tssr` is the installed package, not crates/python/python.
"$venv/bin/python" -m pytest crates/python/tests -q -p no:cacheprovider "$@"
step "done"
