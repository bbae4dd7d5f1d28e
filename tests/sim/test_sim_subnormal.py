"""No subnormal numbers in the simulation (csrc/include/qbilateral/observer.h): arithmetic on
them costs ~100 cycles per operation on common x86 CPUs.  The pseudo-derivative's output
decays geometrically while the encoder reading is constant (a slave pressed on a wall keeps
it for seconds) and is set to exactly 0 below DBL_MIN; every logged signal of the paper's
scenarios stays clear of the subnormal range."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from qbilateral.experiments.scenarios import load_experiment, method_config
from qbilateral.sim import simulate

from sim_support import ROOT, native  # noqa: F401 (fixture)

TINY = sys.float_info.min  # 2.2e-308, the smallest normal double


def _subnormal(x):
    a = np.abs(np.asarray(x, dtype=float))
    return np.count_nonzero((a > 0) & (a < TINY))


@pytest.mark.parametrize("fname, method", [("case1_aluminium", 2), ("case2_sponge", 6)])
def test_paper_scenarios_log_no_subnormals(native, fname, method):
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / f"{fname}.toml"), method)
    r = simulate(cfg, des)
    counts = {k: _subnormal(v) for k, v in r.items() if v.dtype.kind == "f"}
    assert not any(counts.values()), counts


def test_pseudo_derivative_decays_to_exact_zero(native):
    # case 1 on the aluminium wall: the pressed slave's encoder reading stays constant long
    # enough for v_est to pass below DBL_MIN (~1800 samples at a = 2/3); it reads exact 0s
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 2)
    r = simulate(cfg, des)
    enc = r["enc_s"]
    runs, n = [], 1
    for k in range(1, enc.size):
        n = n + 1 if enc[k] == enc[k - 1] else 1
        runs.append(n)
    assert max(runs) > 2000  # a constant reading longer than the decay to DBL_MIN
    v = r["v_est_s"]
    assert np.count_nonzero(v == 0.0) > 1000 and _subnormal(v) == 0
    # where nonzero, the estimate is at least DBL_MIN
    assert np.all((v == 0.0) | (np.abs(v) >= TINY))
