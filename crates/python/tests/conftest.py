"""Fixtures of the Python package's tests: the repository, the CLI binary they compare with, the
built-in model (loaded once), an example mesh. scripts/test-python.sh builds and runs them."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

import tssr

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def cli() -> Path:
    """The `tssr` binary of this tree (TSSR_CLI overrides): the reference the package must match."""
    path = Path(os.environ.get("TSSR_CLI", REPO / "target" / "release" / "tssr"))
    if not path.is_file():
        pytest.fail(f"{path}: no CLI binary to compare with; build it: cargo build --release -p tssr-cli")
    return path


@pytest.fixture(scope="session")
def run_cli(cli):
    """Run the CLI with arguments; returns the CompletedProcess (text), never raises on failure."""

    def run(*args, check=True):
        p = subprocess.run([str(cli), *map(str, args)], capture_output=True, text=True, cwd=REPO)
        if check and p.returncode != 0:
            raise AssertionError(f"tssr {' '.join(map(str, args))} failed ({p.returncode}):\n{p.stderr}")
        return p

    return run


@pytest.fixture(scope="session")
def cli_error(run_cli):
    """The message the CLI prints for a failing command (after `error: `)."""

    def error(*args) -> str:
        p = run_cli(*args, check=False)
        assert p.returncode == 1, f"expected a runtime error, got {p.returncode}: {p.stderr}"
        lines = [line for line in p.stderr.splitlines() if line.startswith("error: ")]
        assert lines, p.stderr
        return lines[-1][len("error: ") :]

    return error


@pytest.fixture(scope="session")
def model() -> tssr.Model:
    return tssr.load()


@pytest.fixture(scope="session")
def barrel(repo) -> Path:
    return repo / "examples" / "kenney-space-kit__barrel.obj"


@pytest.fixture(scope="session")
def cabinet(repo) -> Path:
    return repo / "examples" / "kenney-furniture-pack__cabinetbed.obj"
