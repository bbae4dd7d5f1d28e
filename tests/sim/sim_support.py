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


def build_c(cc, sources, out: Path, extra=(), include_first=()):
    """Compile C99 sources with the core's include path into an executable (the directories
    of ``include_first`` searched before it: a test's replacement of one header)."""
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", *(f"-I{d}" for d in include_first),
           f"-I{CSRC / 'include'}",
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


#: csrc/src/sim_internal.h QBSIM_RUN_FORCE_GENERAL: never take the RK4 fast paths.
RUN_FORCE_GENERAL = 1
#: csrc/src/sim_internal.h QBSIM_RUN_NO_ACCEL: the adaptive integrator never takes its exact
#: accelerator (sim_expo.c): every period by Dormand-Prince.
RUN_NO_ACCEL = 2
#: csrc/src/sim_internal.h QBSIM_RUN_NO_BOUND: the accelerator without its excursion bound
#: (every period to its check points).
RUN_NO_BOUND = 4
#: csrc/src/sim_internal.h QBSIM_RUN_NO_EXACT_EVENTS: an event's sub-interval by Dormand-Prince
#: instead of on the exact solution (sim_expo_event.c).
RUN_NO_EXACT_EVENTS = 8


def run_opts(p, flags=0):
    """The core's internal entry point qbsim_run_opts (sim_internal.h): qb_sim_run_stats of the
    parameters ``p`` (a SimParams) with QBSIM_RUN_* ``flags`` (not part of the parameters, so
    not of the ABI).  Returns (rc, rows written, out [signals x rows], stats list)."""
    import ctypes

    import numpy as np

    from qbilateral.sim import _native as N

    L = N.lib()
    P = ctypes.POINTER(ctypes.c_double)
    f = L.qbsim_run_opts  # a test-only symbol: its prototype is declared here, not in _native
    f.argtypes = [ctypes.POINTER(N.SimParams), P, ctypes.c_int64, P, ctypes.c_int64, ctypes.POINTER(ctypes.c_int64),
                  ctypes.POINTER(ctypes.c_int64), ctypes.c_uint]  # fmt: skip
    f.restype = ctypes.c_int
    wlen = int(L.qb_sim_workspace_len(ctypes.byref(p)))
    rows = int(L.qb_sim_n_rows(ctypes.byref(p)))
    work, out = np.zeros(max(wlen, 1)), np.zeros((len(N.signal_names()), max(rows, 1)))
    done, stats = ctypes.c_int64(), (ctypes.c_int64 * N.N_STATS)()
    rc = f(ctypes.byref(p), work.ctypes.data_as(P), wlen, out.ctypes.data_as(P), rows, ctypes.byref(done), stats,
           flags)  # fmt: skip
    return rc, done.value, out[:, :rows], list(stats)


#: The smooth (tanh) friction regularization on both sides and in the feed-forward, for
#: tests of the tanh paths on the paper's scenario files (which use "linear_saturated").
TANH = {"plant.master.friction_model": "tanh", "plant.slave.friction_model": "tanh", "feedforward.friction_model": "tanh"}
#: The saturated-linear friction model on both plants (the feed-forward left as configured).
LINSAT = {"plant.master.friction_model": "linear_saturated", "plant.slave.friction_model": "linear_saturated"}


#: A driver of the PRNG alone: `prng_normals SEED STREAM N` writes N qb_rng_normal values
#: as raw native doubles to stdout.
PRNG_DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "qbilateral/prng.h"
int main(int argc, char **argv)
{
    qb_rng r;
    long i, n;
    double buf[4096];
    if (argc != 4)
        return 2;
    qb_rng_seed(&r, strtoull(argv[1], NULL, 10), (unsigned)strtoul(argv[2], NULL, 10));
    n = strtol(argv[3], NULL, 10);
    for (i = 0; i < n; ++i) {
        buf[i % 4096] = qb_rng_normal(&r);
        if (i % 4096 == 4095 || i == n - 1)
            fwrite(buf, sizeof(double), (size_t)(i % 4096 + 1), stdout);
    }
    return 0;
}
"""


def build_prng_driver(cc, directory: Path) -> Path:
    """Compile PRNG_DRIVER with csrc/src/prng.c into ``directory``."""
    (directory / "prng_normals.c").write_text(PRNG_DRIVER)
    return build_c(cc, [directory / "prng_normals.c", CSRC / "src" / "prng.c"], directory / "prng_normals")


def c_normals(exe, seed, stream, n):
    """n normals of (seed, stream) from the driver, as a float64 numpy array."""
    import numpy as np

    res = subprocess.run([str(exe), str(seed), str(stream), str(n)], capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr
    z = np.frombuffer(res.stdout, dtype=np.float64)
    assert z.size == n
    return z
