"""Shared fixtures: the project's own binaries (the numbers are checked against
the command line), built in release mode when they are not there yet."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bin_dir():
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release"


@pytest.fixture(scope="session")
def bins():
    d = _bin_dir()
    if not all((d / b).exists() for b in ("topology", "coordinator")):
        subprocess.run(
            ["cargo", "build", "--release", "--quiet", "-p", "topology", "-p", "coordinator"],
            cwd=ROOT,
            check=True,
        )
    return d


@pytest.fixture(scope="session")
def root():
    return ROOT


def run_cli(bins, name, *args, check=True):
    """Runs one of the project's binaries; returns the completed process."""
    p = subprocess.run([str(bins / name), *map(str, args)], capture_output=True, text=True, timeout=300)
    if check and p.returncode != 0:
        raise AssertionError(f"{name} {' '.join(map(str, args))} exited {p.returncode}: {p.stderr}")
    return p
