"""The RK4 fast path with Coulomb friction (docs/sim.md "Integrators"): where tanh(om / v_c)
is exactly +-1 at every stage the precomputed affine maps run with the friction as a
constant input.  It must agree with the stage-by-stage path (forced by the core's internal
entry point qbsim_run_opts with QBSIM_RUN_FORCE_GENERAL) to rounding, and it must actually
be taken."""

from __future__ import annotations

import ctypes
import ctypes.util

import numpy as np
import pytest

from qbilateral import design
from qbilateral.experiments.scenarios import load_experiment, method_config
from qbilateral.sim import ScenarioConfig, build_params
from qbilateral.sim import _native as N

from sim_support import RUN_FORCE_GENERAL, ROOT, TANH, native, run_opts  # noqa: F401 (fixture)



def run_counted(cfg, des, force_general):
    """The run (qbsim_run_opts, the general path forced or not): the logged columns (dict)
    and the general-path sub-step counts.  The fast paths are RK4's (the core's default
    integrator is the adaptive one), so the run is pinned to RK4."""
    cfg = cfg.replace(**{"timing.integrator": "rk4"})
    p, keep = build_params(cfg, des)
    rc, done, out, stats = run_opts(p, RUN_FORCE_GENERAL if force_general else 0)
    assert rc == N.QB_OK and done == int(N.lib().qb_sim_n_rows(ctypes.byref(p))) and keep is not None
    total = int(p.n_samples) * int(p.substeps)
    return dict(zip(N.signal_names(), out)), (stats[0], stats[1]), total


def test_tanh_is_exactly_one_above_the_margin():
    # the core's libm (the same glibc the core links): tanh(x) rounds to +-1 from 19.0616 on,
    # so FRIC_SAT = 25 (sim_linear.c) has a margin of 31 %.
    libm = ctypes.CDLL(ctypes.util.find_library("m"))
    libm.tanh.argtypes, libm.tanh.restype = [ctypes.c_double], ctypes.c_double
    assert libm.tanh(19.06) < 1.0
    xs = np.concatenate([np.linspace(19.0616, 30.0, 20001), np.geomspace(30.0, 1e300, 2000)])
    assert all(libm.tanh(x) == 1.0 and libm.tanh(-x) == -1.0 for x in xs)


def _compare(fast, gen, names=("th_m", "th_s")):
    return {k: float(np.max(np.abs(fast[k] - gen[k])) / np.max(np.abs(gen[k]))) for k in names}


@pytest.mark.parametrize("method", [1, 2])
def test_paper_case1_fast_equals_general(native, method):
    # scenarios/case1_aluminium.toml with tanh friction: Coulomb friction and its feed-forward, the
    # aluminium Kelvin-Voigt no-pull wall, two press cycles (7 s): contacts and reversals.
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), method)
    cfg = cfg.replace(**TANH)
    assert cfg.plant.master.coulomb > 0 and cfg.plant.slave.coulomb > 0 and cfg.feedforward.coulomb > 0
    fast, ng_fast, total = run_counted(cfg, des, False)
    gen, ng_gen, _ = run_counted(cfg, des, True)
    assert ng_gen == (total, total)
    # the fast path is taken for a good part of the run (the rest: |om| / v_c small)
    assert ng_fast[0] < 0.8 * total and ng_fast[1] < 0.85 * total
    assert ng_fast[0] > 0 and ng_fast[1] > 0
    # the run has velocity reversals on both sides and contact changes
    for side in ("om_m", "om_s"):
        assert np.count_nonzero(np.diff(np.sign(gen[side])) != 0) >= 4
    assert np.count_nonzero(np.diff(gen["contact"]) != 0) >= 2
    rel = _compare(fast, gen)
    assert max(rel.values()) < 2e-12, rel
    assert _compare(fast, gen, ("om_m", "om_s", "tau_ff_m", "tau_ff_s"))["om_m"] < 1e-10
    assert np.array_equal(fast["contact"], gen["contact"])


def test_sine_operator_with_friction_fast_equals_general(native):
    # the default sine intention (the master's map takes its phasors; the grid is filled too),
    # unequal friction on the two sides, no feed-forward, a softer wall
    cfg = ScenarioConfig.from_dict({
        "timing": {"duration": 3.0},
        "controller": {"preset": "2ch-mimo"},
        "plant": {"master": {"coulomb": 4e-3}, "slave": {"coulomb": 9e-3, "coulomb_velocity": 2e-3}},
        "environment": {"stiffness": 300.0, "damping": 0.05},
    })  # fmt: skip
    des = design("2ch-mimo")
    fast, ng_fast, total = run_counted(cfg, des, False)
    gen, ng_gen, _ = run_counted(cfg, des, True)
    assert ng_gen == (total, total) and ng_fast[0] < 0.8 * total and ng_fast[1] < 0.8 * total
    rel = _compare(fast, gen)
    assert max(rel.values()) < 2e-12, rel


def test_frictionless_fast_path_counts_and_agrees(native):
    # the linear fast path (no friction) vs the forced general path: only the split
    # sub-steps at contact changes (and no-pull clamps) run stage by stage
    cfg = ScenarioConfig.from_dict({"timing": {"duration": 2.0}, "controller": {"preset": "2ch-miso"},
                                    "environment": {"preset": "aluminium"}})  # fmt: skip
    des = design("2ch-miso")
    fast, ng_fast, total = run_counted(cfg, des, False)
    gen, ng_gen, _ = run_counted(cfg, des, True)
    assert ng_gen == (total, total) and ng_fast[0] == 0 and ng_fast[1] < 0.05 * total
    rel = _compare(fast, gen)
    assert max(rel.values()) < 2e-12, rel
