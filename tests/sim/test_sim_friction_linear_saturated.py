"""The saturated-linear friction model (``plant.*.friction_model = "linear_saturated"``,
smooth_sign(om) = clamp(om / v_c, -1, 1); docs/sim.md "Models", "Integrators"): every region
is linear, so the RK4 fast path runs the precomputed maps of each region and splits a
sub-step at |om| = v_c.  It must agree with the forced stage-by-stage path (the core's
internal QBSIM_RUN_FORCE_GENERAL flag of qbsim_run_opts) to rounding, be taken for almost
every sub-step, and integrate the model itself correctly (closed forms of a free rotor)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qbilateral import design
from qbilateral._errors import ParameterError
from qbilateral.experiments.scenarios import load_experiment, method_config
from qbilateral.sim import ScenarioConfig, simulate

from sim_support import LINSAT, ROOT, TANH, native  # noqa: F401 (fixture)
from test_sim_friction_fast_path import _compare, run_counted



@pytest.mark.parametrize("fname, method", [("case1_aluminium", 1), ("case1_aluminium", 2), ("case1_sponge", 2), ("case2_sponge", 6)])
def test_paper_case1_linear_saturated_fast_equals_general(native, fname, method):
    # the paper's files (Coulomb friction, feed-forward, a no-pull Kelvin-Voigt wall, hard or
    # soft, two press cycles over 7 s) with the saturated-linear friction
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / f"{fname}.toml"), method)
    cfg = cfg.replace(**LINSAT)
    assert cfg.plant.master.coulomb > 0 and cfg.plant.slave.coulomb > 0
    fast, ng_fast, total = run_counted(cfg, des, False)
    gen, ng_gen, _ = run_counted(cfg, des, True)
    assert ng_gen == (total, total)
    # the maps take almost every sub-step (the rest: crossings of |om| = v_c, contact changes)
    assert ng_fast[0] < 0.01 * total and ng_fast[1] < 0.01 * total, ng_fast
    assert ng_fast[0] > 0 and ng_fast[1] > 0
    # reversals on both sides, contact changes, and the band is entered and left
    for side in ("om_m", "om_s"):
        assert np.count_nonzero(np.diff(np.sign(gen[side])) != 0) >= 4
        band = np.abs(gen[side]) < getattr(cfg.plant, "master" if side == "om_m" else "slave").coulomb_velocity
        assert 0 < np.count_nonzero(band) < band.size
    assert np.count_nonzero(np.diff(gen["contact"]) != 0) >= 2
    rel = _compare(fast, gen)
    assert max(rel.values()) < 2e-12, rel
    assert _compare(fast, gen, ("om_m",))["om_m"] < 1e-10
    assert np.array_equal(fast["contact"], gen["contact"])


def test_linear_saturated_differs_from_tanh_but_little(native):
    # same scenario, the two regularizations: different models, close trajectories
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 2)
    cfg = cfg.replace(**TANH, **{"timing.duration": 2.0})
    a, b = simulate(cfg, des), simulate(cfg.replace(**LINSAT), des)
    d = np.max(np.abs(a["th_s"] - b["th_s"])) / np.max(np.abs(a["th_s"]))
    assert 0 < d < 0.05, d


def _free_rotors(tau_h, om0_m, om0_s, duration=0.03, vc=0.01, tau_c=6.7e-3, J=5.1e-5):
    """Free rotors with only friction (B = 0, no wall, drive clipped to ~0) and the master
    driven by a constant operator torque tau_h (a sine of frequency 0 at phase pi/2)."""
    rotor = {"inertia": J, "damping": 0.0, "coulomb": tau_c, "coulomb_velocity": vc,
             "friction_model": "linear_saturated"}  # fmt: skip
    return ScenarioConfig.from_dict({
        "timing": {"duration": duration},
        "controller": {"preset": "2ch-miso"},
        "plant": {"master": {**rotor, "omega0": om0_m}, "slave": {**rotor, "omega0": om0_s}},
        "actuator": {"torque_limit": 1e-300},
        "operator": {"model": "torque", "inertia": 0.0,
                     "torque": {"type": "sines", "amplitudes": [tau_h], "frequencies": [0.0], "phases": [math.pi / 2]}},
        "environment": {"type": "none"},
    })  # fmt: skip


@pytest.mark.parametrize("force_general", [False, True])
def test_free_rotor_closed_form(native, force_general):
    tau_c, vc, J = 6.7e-3, 0.01, 5.1e-5
    lam = tau_c / (vc * J)  # the band's rate: 1.3e4 1/s (h lam = 0.26)
    tau_h = 0.4 * tau_c
    om0 = 0.5
    cfg = _free_rotors(tau_h, om0, om0, vc=vc, tau_c=tau_c, J=J)
    res, ng, total = run_counted(cfg, design("2ch-miso"), force_general)
    t = res["t"]
    for side, tau in (("om_m", tau_h), ("om_s", 0.0)):
        # saturated: constant deceleration (tau_c - tau) / J down to v_c (RK4 exact) ...
        dec = (tau_c - tau) / J
        t1 = (om0 - vc) / dec
        # ... then the band: exponential approach to tau v_c / tau_c at rate lam
        om_inf = tau * vc / tau_c
        want = np.where(t <= t1, om0 - dec * t, om_inf + (vc - om_inf) * np.exp(-lam * (t - t1)))
        sat = t <= t1
        assert np.count_nonzero(sat) > 10 and np.count_nonzero(~sat) > 10
        assert np.max(np.abs(res[side][sat] - want[sat])) < 1e-12 * om0, side
        # the split at the crossing keeps RK4's accuracy: its error on the exponential is
        # (h lam)^5 / 120 = 1e-5 of the transient per step (h lam = 0.26), not O(h) of a kink
        assert np.max(np.abs(res[side][~sat] - want[~sat])) < 2e-5 * vc, side
        assert abs(res[side][-1] - om_inf) < 1e-9 * vc + 1e-15
    if not force_general:
        assert ng[0] <= 2 * 5 and ng[1] <= 2 * 5  # only the sub-steps that cross v_c


def test_free_rotor_below_breakaway_stays_in_band(native):
    # from rest with |tau| < tau_c: the band only (a viscous approach, never saturated)
    tau_c, vc, J = 6.7e-3, 0.01, 5.1e-5
    lam = tau_c / (vc * J)
    cfg = _free_rotors(0.9 * tau_c, 0.0, 0.0, duration=0.005, vc=vc, tau_c=tau_c, J=J)
    res, ng, total = run_counted(cfg, design("2ch-miso"), False)
    want = 0.9 * vc * (1.0 - np.exp(-lam * res["t"]))
    assert np.max(np.abs(res["om_m"] - want)) < 2e-5 * 0.9 * vc
    # exactly RK4's discrete solution: om_n = om_inf (1 - R(z)^n), R(z) = sum_k<=4 z^k / k!
    z = -lam * cfg.timing.ts / cfg.timing.substeps
    R = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    n = np.rint(res["t"] / cfg.timing.ts * cfg.timing.substeps)
    assert np.max(np.abs(res["om_m"] - 0.9 * vc * (1.0 - R**n))) < 1e-12 * vc
    assert np.max(np.abs(res["om_s"])) < 1e-250
    assert ng == (0, 0)


def test_friction_model_validation():
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"plant": {"master": {"friction_model": "karnopp"}}})
    assert "plant.master.friction_model" in str(exc.value)
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"plant": {"slave": {"friction_model": 1}}})
    assert "plant.slave.friction_model" in str(exc.value)
    ok = ScenarioConfig.from_dict({"plant": {"slave": {"friction_model": "linear_saturated"}}})
    assert ok.plant.slave.friction_model == "linear_saturated" and ok.plant.master.friction_model == "tanh"


@pytest.mark.parametrize("model", ["tanh", "linear_saturated"])
def test_friction_stiffness_check_applies_to_both_models(model):
    # tau_c h / (v_c J) = 6.7e-3 * 2e-5 / (1e-4 * 5.1e-5) = 26: far outside RK4's interval
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"timing": {"ts": 2e-4, "substeps": 10, "integrator": "rk4"},
                                  "plant": {"master": {"coulomb": 6.7e-3, "coulomb_velocity": 1e-4,
                                                       "friction_model": model}}})  # fmt: skip
    assert "plant.master.coulomb_velocity" in str(exc.value)


def test_mixed_models_run_on_the_general_path(native):
    # tanh on the master beside the saturated-linear slave: no fast path (documented), and
    # the same as the forced general path bit for bit
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 2)
    cfg = cfg.replace(**{**TANH, "timing.duration": 1.5, "plant.slave.friction_model": "linear_saturated"})
    fast, ng_fast, total = run_counted(cfg, des, False)
    gen, ng_gen, _ = run_counted(cfg, des, True)
    assert ng_fast == ng_gen == (total, total)
    assert all(np.array_equal(fast[k], gen[k]) for k in ("th_m", "th_s", "contact"))


def test_semi_implicit_euler_uses_the_clamp(native):
    # explicit friction of the semi-implicit Euler: om_{n+1} = om_n - h (tau_c - tau) / J while
    # om_n >= v_c (saturated), then the band
    tau_c, vc, J = 6.7e-3, 0.01, 5.1e-5
    cfg = _free_rotors(0.0, 0.5, 0.5, duration=0.01, vc=vc, tau_c=tau_c, J=J)
    cfg = cfg.replace(**{"timing.integrator": "semi_implicit_euler"})
    res = simulate(cfg, design("2ch-miso"))
    t, om = res["t"], res["om_s"]
    sat = t < (0.5 - vc) * J / tau_c - 1e-4
    assert np.count_nonzero(sat) > 10
    assert np.max(np.abs(om[sat] - (0.5 - tau_c / J * t[sat]))) < 1e-12
    assert 0.0 <= om[-1] < vc


@pytest.mark.parametrize("model", ["tanh", "linear_saturated"])
def test_feedforward_friction_model(native, model):
    # tau_ff = coulomb * smooth_sign(v_est) with the side's v_c: tanh or the clamp
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 2)
    cfg = cfg.replace(**{"timing.duration": 1.5, "feedforward.friction_model": model})
    r = simulate(cfg, des)
    for side, rotor in (("m", cfg.plant.master), ("s", cfg.plant.slave)):
        x = r[f"v_est_{side}"] / rotor.coulomb_velocity
        want = np.tanh(x) if model == "tanh" else np.clip(x, -1.0, 1.0)
        assert np.any(np.abs(x) < 1.0) and np.any(np.abs(x) > 1.0)  # both regions visited
        np.testing.assert_allclose(r[f"tau_ff_{side}"], cfg.feedforward.coulomb * want, rtol=1e-14, atol=1e-18)


def test_feedforward_friction_model_is_validated():
    with pytest.raises(ParameterError, match="feedforward.friction_model"):
        ScenarioConfig.from_dict({"feedforward": {"friction_model": "coulomb"}})
