"""Helpers and fixtures of the simulator tests.

A uniquely named module, not a tests/sim/conftest.py: other tests do
``from conftest import ...`` for tests/conftest.py, and a second module named conftest
would shadow it.  Test modules import the fixtures they use from here.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CSRC = ROOT / "csrc"


def build_c(cc, sources, out: Path, extra=()):
    """Compile C99 sources with the core's include path into an executable."""
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", f"-I{CSRC / 'include'}",
           *map(str, sources), "-o", str(out), *extra, "-lm"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, f"compile failed: {' '.join(cmd)}\n{res.stderr}"
    return out


@pytest.fixture(scope="session")
def native():
    """The loaded core (a clear failure, not a skip, when it is missing: CI must build it)."""
    from qbilateral.sim import _native

    return _native.lib()


@pytest.fixture(scope="session")
def cc():
    """The system C compiler (the C unit tests are compiled and run from here)."""
    exe = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if exe is None:
        pytest.skip("no C compiler on PATH")
    return exe


#: The smooth (tanh) friction regularization on both sides and in the feed-forward, for
#: tests of the tanh paths on the paper's scenario files (which use "linear_saturated").
TANH = {"plant.master.friction_model": "tanh", "plant.slave.friction_model": "tanh", "feedforward.friction_model": "tanh"}
