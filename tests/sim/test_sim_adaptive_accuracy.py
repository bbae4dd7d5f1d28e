"""Accuracy of the adaptive reference integrator (timing.integrator = "adaptive",
docs/sim.md "Integrators") on the paper's rigid scenarios: against converged references
(the adaptive integrator at a tight tolerance, and the fixed-step RK4 at many sub-steps),
the no-pull wall whose force zero the fixed-step RK4 does not locate, and the events it
locates, counted.

The encoder is set to 2^52 counts and the accelerometer's ADC off in these comparisons:
with the paper's quantizers a difference of one count (2^-20 rev) between two runs feeds
back through the controller, so two correct integrations part by whole counts and no
comparison measures the integrator.  The noise draws do not depend on the integrator."""

from __future__ import annotations

import numpy as np
import pytest

from qbilateral.experiments.scenarios import load_experiment
from qbilateral.sim import ScenarioConfig
from qbilateral.sim.core import run_stats

SCENARIOS = ("case1_aluminium", "case1_sponge", "case2_aluminium", "case2_sponge")
SIGNALS = ("th_m", "th_s", "tau_reac_m", "tau_reac_s", "tau_fb_m", "tau_fb_s", "acc_meas_s")


def _doc(name, duration=1.5):
    doc = load_experiment(f"scenarios/{name}.toml").scenario
    doc["timing"] = {**doc["timing"], "duration": duration}
    doc["encoder"] = {"counts_per_rev": 2**52}
    doc["accelerometer"] = {**doc.get("accelerometer", {}), "adc_bits": 0}
    return doc


def _run(doc, **timing):
    return run_stats(ScenarioConfig.from_dict({**doc, "timing": {**doc["timing"], **timing}}))


def _run_dp(doc, **timing):
    """The adaptive integrator with its exact accelerator disabled (Dormand-Prince alone)."""
    from qbilateral.sim import build_params, design_for
    from qbilateral.sim import _native as N
    from sim_support import RUN_NO_ACCEL, run_opts

    cfg = ScenarioConfig.from_dict({**doc, "timing": {**doc["timing"], "integrator": "adaptive", **timing}})
    p, keep = build_params(cfg, design_for(cfg))
    rc, rows, out, st = run_opts(p, RUN_NO_ACCEL)
    assert rc == N.QB_OK
    return dict(zip(N.signal_names(), out))


def _rel_err(a, b, key):
    if np.all(np.isnan(b[key])):  # no accelerometer (case 1): both NaN
        assert np.all(np.isnan(a[key]))
        return 0.0
    return float(np.max(np.abs(a[key] - b[key])) / np.max(np.abs(b[key])))


@pytest.fixture(scope="module", params=SCENARIOS)
def runs(request):
    doc = _doc(request.param)
    rtol = ScenarioConfig.from_dict({}).timing.rtol  # the default, the scenarios' stated accuracy
    return {
        "rtol": rtol,
        "ref": _run(doc, integrator="adaptive", rtol=1e-11, atol=1e-13)[0],
        "adaptive": _run(doc, integrator="adaptive")[0],
        "rk4_1000": _run(doc, integrator="rk4", substeps=1000)[0],
    }


def test_paper_scenario_within_its_tolerance_of_the_converged_reference(runs):
    """Every compared signal at the default tolerance is within 100 rtol (relative to the
    signal's largest value; measured: up to 21 rtol on the wall torque) of the run at
    rtol = 1e-11, the slave's accelerometer within 500 rtol (measured 155: its filter input
    jumps with the Kelvin-Voigt force at every contact onset): the local tolerance bounds
    the global error of the closed loop over 1.5 s (approach and contact) with that factor."""
    for key in SIGNALS:
        err = _rel_err(runs["adaptive"], runs["ref"], key)
        assert err <= (500 if key == "acc_meas_s" else 100) * runs["rtol"], (key, err)


def test_paper_scenario_agrees_with_rk4_at_1000_substeps(runs):
    """The adaptive run against the existing RK4 at 1000 sub-steps per sample (h = 0.2 us):
    within 5e-6 relative (1e-5 for the slave's accelerometer), about 4x that RK4's own
    error at the unlocated no-pull kink (measured 1.2e-6 on the wall torque, 3.3e-6 on the
    accelerometer, whose input jumps with the wall force; docs/sim.md); the two references
    agree within the same bounds."""
    for key in SIGNALS:
        bound = 1e-5 if key == "acc_meas_s" else 5e-6
        assert _rel_err(runs["adaptive"], runs["rk4_1000"], key) <= bound, key
        assert _rel_err(runs["rk4_1000"], runs["ref"], key) <= bound, key


def test_no_pull_wall_torque_converges_with_the_tolerance():
    """The aluminium no-pull wall (paper case 1): the fixed-step RK4 at the default 10
    sub-steps misses the wall torque by about 1e-2 relative (the force zero inside a
    sub-step is not located), the adaptive integrator's error falls in proportion to the
    tolerance (rtol 1e-6, 1e-8, 1e-10: at least 30x per 100x), which an unlocated kink would
    not allow, and at the default tolerance it is below 1e-6."""
    doc = _doc("case1_aluminium")
    ref = _run(doc, integrator="adaptive", rtol=1e-12, atol=1e-14)[0]
    rk4 = _rel_err(_run(doc, integrator="rk4", substeps=10)[0], ref, "tau_reac_s")
    assert rk4 > 3e-3  # the issue's ~1e-2: the problem is there
    # Dormand-Prince's own convergence: with the exact accelerator (sim_expo.c) the periods it
    # takes are exact at every tolerance, so the sweep runs it disabled (QBSIM_RUN_NO_ACCEL)
    errs = [_rel_err(_run_dp(doc, rtol=r, atol=r * 1e-2), ref, "tau_reac_s") for r in (1e-6, 1e-8, 1e-10)]
    assert errs[0] > 30 * errs[1] > 900 * errs[2], errs
    assert _rel_err(_run(doc, integrator="adaptive")[0], ref, "tau_reac_s") < 1e-6


@pytest.mark.parametrize("no_pull,per_contact", [(True, 3), (False, 2)])
def test_wall_events_are_counted(no_pull, per_contact):
    """A sponge press cycle with a friction-free slave: one contact (the log shows it enter
    and leave once); the slave's located events are exactly the wall crossing in, the
    no-pull force zero (the damping would pull during separation) and the crossing out, or
    only the two crossings without the clamp."""
    doc = _doc("case1_sponge", duration=3.5)
    doc["plant"]["slave"] = {**doc["plant"]["slave"], "coulomb": 0.0}
    doc["environment"] = {**doc["environment"], "no_pull": no_pull}
    res, stats = _run(doc, integrator="adaptive")
    contact = res["contact"].astype(int)
    assert contact[0] == 0 and np.count_nonzero(np.diff(contact)) == 2
    assert stats["events"][1] == per_contact
    assert stats["steps"][0] > 0 and stats["general"] == (0, 0)  # the adaptive path ran


@pytest.mark.parametrize("key,value,valid", [
    ("rtol", 0.0, "a real number in [1e-13, 0.01]"),
    ("rtol", 0.5, "a real number in [1e-13, 0.01]"),
    ("atol", -1e-9, "a real number in [1e-15, 0.01]"),
    ("atol", True, "a real number"),
    ("integrator", "dopri", "'adaptive'"),
])  # fmt: skip
def test_tolerance_keys_are_range_checked(key, value, valid):
    """timing.rtol, timing.atol: one line naming the key, the value and the range."""
    from qbilateral import ParameterError

    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"timing": {"integrator": "adaptive", key: value}})
    assert exc.value.name == f"timing.{key}"
    assert valid in exc.value.valid
    assert "\n" not in str(exc.value)
