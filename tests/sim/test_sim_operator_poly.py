"""The press cycle as a polynomial over a period (csrc/src/sim_grid.c, docs/sim.md
"Integrators"): on the fast paths, a period whose grid lies in one segment of the press
cycle gives the master's period map its operator part from the exact re-expansion of the
quintic smoothstep (x = sum_n mom_n e_n) instead of the 21 grid values, and the grid is
filled only when a sub-step path needs it.  Every fast path must still agree with the forced
stage-by-stage path (which always fills the grid) to rounding, for each friction model and
without friction, over press cycles whose segment boundaries fall inside periods."""

from __future__ import annotations

import numpy as np
import pytest

from qbilateral.experiments.scenarios import load_experiment, method_config

from sim_support import LINSAT, ROOT, TANH, native  # noqa: F401 (fixture)
from test_sim_friction_fast_path import _compare, run_counted

FRICTIONLESS = {"plant.master.coulomb": 0.0, "plant.slave.coulomb": 0.0, "feedforward.coulomb": 0.0}


@pytest.mark.parametrize("changes", [FRICTIONLESS, LINSAT, TANH], ids=["frictionless", "linear_saturated", "tanh"])
def test_press_polynomial_fast_paths_equal_general(native, changes):
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 2)
    # segment durations that are not multiples of Ts: boundaries fall inside periods
    cfg = cfg.replace(**changes, **{
        "timing.duration": 3.0, "operator.motion.approach_time": 0.70013, "operator.motion.hold_time": 0.30007,
        "operator.motion.release_time": 0.50011, "operator.motion.rest_time": 0.20003})  # fmt: skip
    fast, ng_fast, total = run_counted(cfg, des, False)
    gen, ng_gen, _ = run_counted(cfg, des, True)
    assert ng_gen == (total, total)
    # the master's period map is taken (tanh: only where the friction is saturated)
    assert ng_fast[0] < (0.9 if changes is TANH else 0.5) * total, ng_fast
    # the operator's intention and torque as logged: the same values on both paths
    assert np.array_equal(fast["th_int"], gen["th_int"])
    assert np.array_equal(fast["tau_op"], gen["tau_op"])
    # a whole cycle and part of the next: approach, hold, release, rest all simulated
    th_int = gen["th_int"]
    assert np.isclose(th_int.max(), cfg.operator.motion.theta_press) and np.isclose(th_int.min(), 0.0)
    rel = _compare(fast, gen)
    assert max(rel.values()) < 2e-12, rel
