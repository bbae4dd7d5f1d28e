"""The adaptive integrator's exact accelerator (csrc/src/sim_expo.c, docs/sim.md
"Integrators"): where a side's held modes are linear, the period (or the check intervals
of it that no event can touch) is taken by the exact maps instead of Dormand-Prince steps.

Over the feature matrix (plant model x environment x friction model, with the
accelerometer, link delay and loss and the operator's signal kinds spread over the cases),
the accelerated run and the accelerator-disabled run (QBSIM_RUN_NO_ACCEL) at a tight
tolerance are both within it of a converged reference (Dormand-Prince alone at rtol
1e-12), and the counters show which path ran: periods accelerated where the model is
linear, none with the gravity term, none of the Hunt-Crossley contact periods.  Then the
adversarial cases (a graze shorter than a check interval, friction reversals inside a
period, a fast sine input) and a two-inertia loop against an exact zero-order-hold
discretization built here with scipy.linalg.expm (test_sim_device_plant.py's, now on the
accelerated path).

Encoder 2^52 counts, no ADC, as in test_sim_adaptive_accuracy.py: with the paper's
quantizers a one-count difference between two correct runs feeds back through the
controller.  The wall is moderately stiff and damped (1e3 N m/rad, 0.5 N m s/rad): a
frictionless slave rattling on the stiff aluminium wall is chaotic, so no comparison there
measures an integrator (docs/sim.md)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from qbilateral.experiments.scenarios import load_experiment
from qbilateral.sim import ScenarioConfig, build_params, design_for
from qbilateral.sim import _native as N
from qbilateral.sim.core import stats_dict

from sim_support import RUN_NO_ACCEL, RUN_NO_BOUND, RUN_NO_EXACT_EVENTS, native, run_opts  # noqa: F401 (fixture)

RTOL, ATOL = 1e-10, 1e-12  # the tolerance compared at
REF = {"rtol": 1e-12, "atol": 1e-14}  # the converged reference (Dormand-Prince alone)
KEYS = ("th_m", "th_s", "om_m", "om_s", "tau_reac_m", "tau_reac_s", "tau_fb_m", "tau_fb_s", "acc_meas_s")
#: The accelerated run against the reference is within twice the disabled run's own error
#: plus FLOOR (relative to the signal's largest value): it returns what Dormand-Prince
#: returns, to Dormand-Prince's accuracy at the same tolerance (measured: at most 5e-9
#: above it, the slave's accelerometer at a friction reversal).  Both are within LOOSE
#: (measured: up to 1.8e-5 on the frictionless slave at the no-pull Kelvin-Voigt wall and
#: 1.6e-4 on the accelerometer at the Hunt-Crossley wall, both paths alike: the closed loop
#: amplifies the local tolerance at the contact events).
FLOOR, LOOSE = 1e-8, 1e-3
JOINT = {"inertia": 5.43e-5, "damping": 1.77e-4, "load_inertia": 2.0e-6, "load_damping": 2.0e-5,
         "stiffness": 1.36, "shaft_damping": 1.6e-4}  # fmt: skip
ENVS = {
    "none": {"type": "none"},
    "kv": {"type": "kelvin_voigt", "stiffness": 1e3, "damping": 0.5, "no_pull": False},
    "kv_nopull": {"type": "kelvin_voigt", "stiffness": 1e3, "damping": 0.5, "no_pull": True},
    "hunt_crossley": {"type": "hunt_crossley", "stiffness": 3e4, "damping": 2.0, "exponent": 1.5, "no_pull": True},
}
FRICTION = {"none": None, "tanh": ("tanh", 2e-2), "linear_saturated": ("linear_saturated", 2e-3)}
MODELS = ("rigid", "two-inertia")
CASES = list(itertools.product(MODELS, ENVS, FRICTION))


def _doc(duration=0.35):
    """Case 2 (accelerometers read by the divided presets, simulated here) with a short press
    cycle: contact from about 0.13 s."""
    doc = load_experiment("scenarios/case2_aluminium.toml").scenario
    doc["timing"] = {**doc["timing"], "duration": duration, "integrator": "adaptive"}
    doc["encoder"] = {"counts_per_rev": 2**52}
    doc["accelerometer"] = {**doc.get("accelerometer", {}), "adc_bits": 0}
    doc["operator"] = {**doc["operator"],
                       "motion": {**doc["operator"]["motion"], "approach_time": 0.2, "hold_time": 0.05, "release_time": 0.1}}  # fmt: skip
    return doc


def _case(model, env, friction, index):
    doc = _doc()
    doc["environment"] = {"position": 0.2, **ENVS[env]}
    for side in ("master", "slave"):
        pl = {**doc["plant"][side]}
        if FRICTION[friction] is None:
            pl["coulomb"] = 0.0
        else:
            pl["friction_model"], pl["coulomb_velocity"] = FRICTION[friction]
        if model == "two-inertia" and side == "slave":
            pl = {**{k: v for k, v in pl.items() if k not in ("inertia", "damping")}, "model": "two-inertia", **JOINT,
                  "encoder_at": "motor", "accelerometer_at": "motor"}  # fmt: skip
        doc["plant"][side] = pl
    doc["feedforward"] = {**doc.get("feedforward", {}), "friction_model": FRICTION[friction][0] if FRICTION[friction] else "tanh"}
    # spread the link and the operator's signal kinds over the matrix
    doc["link"] = {"delay_samples": (0, 3)[index % 2], "loss_probability": (0.0, 0.1)[index % 2]}
    if index % 3 == 1:  # a sine intention instead of the press (interpolated per period)
        doc["operator"] = {**doc["operator"], "motion": {"type": "sine", "amplitude": 0.3, "frequency": 2.0}}
    return doc


def _run(doc, flags=0, **timing):
    cfg = ScenarioConfig.from_dict({**doc, "timing": {**doc["timing"], **timing}})
    p, keep = build_params(cfg, design_for(cfg))
    rc, rows, out, st = run_opts(p, flags)
    assert rc == N.QB_OK, rc
    res = dict(zip(N.signal_names(), out))
    return res, stats_dict(st), int(p.n_samples)


def _agree(acc, dp, ref):
    """The accelerated run within the disabled run's own error (x2, + FLOOR) of the reference."""
    for key in KEYS:
        e_acc, e_dp = _err(acc, ref, key), _err(dp, ref, key)
        assert e_acc <= 2.0 * e_dp + FLOOR, (key, e_acc, e_dp)
        assert e_dp <= LOOSE, (key, e_dp)


def _err(a, b, key):
    if np.all(np.isnan(b[key])):
        return 0.0
    return float(np.max(np.abs(a[key] - b[key])) / max(np.max(np.abs(b[key])), 1e-300))


@pytest.mark.parametrize("model,env,friction", CASES, ids=[f"{m}-{e}-{f}" for m, e, f in CASES])
def test_accelerated_and_disabled_runs_agree_with_the_converged_reference(native, model, env, friction):
    doc = _case(model, env, friction, CASES.index((model, env, friction)))
    ref, _, n = _run(doc, RUN_NO_ACCEL, **REF)
    acc, st, _ = _run(doc, 0, rtol=RTOL, atol=ATOL)
    dp, st_dp, _ = _run(doc, RUN_NO_ACCEL, rtol=RTOL, atol=ATOL)
    _agree(acc, dp, ref)
    assert st_dp["accelerated"] == (0, 0)  # the flag disables it
    assert st["general"] == (0, 0)
    # which path ran: the master is linear in every case (its friction saturated or
    # piecewise linear, or none), the slave too except Hunt-Crossley in contact
    assert st["accelerated"][0] > n // 2, st
    assert st["accelerated"][1] > n // 4, st
    if env != "none":
        assert np.any(acc["contact"]) and st["events"][1] >= 1
    if env == "hunt_crossley":
        # a period that starts and ends in contact was in contact throughout (or had events:
        # a period with events is not accelerated whole): never by the maps
        c = acc["contact"].astype(bool)
        both = int(np.count_nonzero(c[:-1] & c[1:]))
        assert both > 20
        assert st["accelerated"][1] <= n - both, (st, both)
    # Dormand-Prince steps saved (the steps counter includes the exact ones): far fewer
    # where nothing is left to Dormand-Prince but the events (tanh in its band and the
    # Hunt-Crossley contact are; so is the two-inertia slave's contact, whose light load on
    # the damped wall is a mode at rho Ts = 50, denser than QBSIM_EXPO_NC_MAX checks)
    partly = friction == "tanh" or env == "hunt_crossley" or (model == "two-inertia" and env != "none")
    assert sum(st["steps"]) < (0.9 if partly else 0.1) * sum(st_dp["steps"])


@pytest.mark.parametrize("model,env,friction", CASES, ids=[f"{m}-{e}-{f}" for m, e, f in CASES])
def test_the_excursion_bound_takes_what_the_check_points_take(native, model, env, friction):
    """The excursion bound in front of the check points (sim_expo.c excursion_open: no event
    function can move by more than W . |q| in the period, q about the equilibrium of the
    period's constant inputs) certifies most periods of a side with event functions, and
    changes nothing else: the same periods accelerated, the same events located, the same
    result (measured over this matrix: bit for bit) as the check points alone."""
    doc = _case(model, env, friction, CASES.index((model, env, friction)))
    acc, st, n = _run(doc, 0, rtol=RTOL, atol=ATOL)
    chk, st_chk, _ = _run(doc, RUN_NO_BOUND, rtol=RTOL, atol=ATOL)
    assert st_chk["bounded"] == (0, 0)  # the flag disables it
    assert st["accelerated"] == st_chk["accelerated"] and st["events"] == st_chk["events"], (st, st_chk)
    for key in KEYS:
        assert _err(acc, chk, key) <= 1e-12, key
    has_events = (friction != "none", friction != "none" or env != "none")  # master, slave
    for side in (0, 1):
        assert st["bounded"][side] <= st["accelerated"][side]
        if has_events[side]:  # measured: 57-97 % of the accelerated periods
            assert st["bounded"][side] >= 0.5 * st["accelerated"][side], st
        else:  # no event function: nothing to bound
            assert st["bounded"][side] == 0, st


@pytest.mark.parametrize("model,env,friction", CASES, ids=[f"{m}-{e}-{f}" for m, e, f in CASES])
def test_events_on_the_exact_solution_agree_with_dormand_prince(native, model, env, friction):
    """The events of an accelerated check interval located on the exact solution
    (sim_expo_event.c: the held mode's Taylor series over the sub-interval, the earliest root
    of its event polynomials, the mode flipped there as Dormand-Prince flips it) against the
    same sub-intervals by Dormand-Prince (QBSIM_RUN_NO_EXACT_EVENTS), both against the
    converged reference: the same events; the exact run within the Dormand-Prince run's own
    error (x2, + FLOOR) of the reference; and every event of a linear mode's sub-interval
    taken exactly (where every mode of the side is linear -- its friction saturated-linear
    or none, a Kelvin-Voigt wall on the rigid slave -- at least 90 % of its events; none with
    the flag; the tanh band, the Hunt-Crossley contact and the two-inertia slave's stiff
    contact stay with Dormand-Prince)."""
    doc = _case(model, env, friction, CASES.index((model, env, friction)))
    ref, _, _ = _run(doc, RUN_NO_ACCEL, **REF)
    ex, st, _ = _run(doc, 0, rtol=RTOL, atol=ATOL)
    dp, st_dp, _ = _run(doc, RUN_NO_EXACT_EVENTS, rtol=RTOL, atol=ATOL)
    assert st_dp["exact_events"] == (0, 0)  # the flag disables them
    assert st["events"] == st_dp["events"], (st, st_dp)
    _agree(ex, dp, ref)
    slave_linear = model == "rigid" and env in ("none", "kv", "kv_nopull") and friction != "tanh"
    linear_events = (friction == "linear_saturated", slave_linear)
    for side in (0, 1):
        assert st["exact_events"][side] <= st["events"][side]
        if linear_events[side] and st["events"][side] >= 5:  # measured: 97-100 %
            assert st["exact_events"][side] >= 0.9 * st["events"][side], st


def test_gravity_term_is_not_accelerated(native):
    doc = _case("rigid", "kv_nopull", "linear_saturated", 0)
    doc["accelerometer"] = {**doc["accelerometer"], "gravity": True}
    acc, st, _ = _run(doc, 0, duration=0.1)
    dp, st_dp, _ = _run(doc, RUN_NO_ACCEL, duration=0.1)
    assert st["accelerated"] == (0, 0)
    for key in KEYS:  # the same computation: bit for bit
        assert np.array_equal(acc[key], dp[key], equal_nan=True), key


def test_graze_shorter_than_a_check_interval_is_located(native):
    """The wall put 1e-8 rad below the free slave's highest angle: the slave touches it for
    ~30 us, less than one check interval (Ts / 4 = 50 us off the wall).  The accelerated run
    sees the contact (the same events as Dormand-Prince alone), and agrees with the
    reference."""
    doc = _case("rigid", "none", "linear_saturated", 0)
    free, _, _ = _run(doc, 0, rtol=RTOL, atol=ATOL)
    th, ts = free["th_s"], doc["timing"]["ts"]
    k = int(np.argmax(th))
    assert 10 < k < len(th) - 10  # an interior maximum
    curv = -(th[k + 1] - 2 * th[k] + th[k - 1]) / ts**2  # rad/s^2 at the top
    assert curv > 0.0
    depth = 0.5 * curv * (15e-6) ** 2  # above the wall for about 2 x 15 us
    doc["environment"] = {**ENVS["kv_nopull"], "position": float(th[k]) - depth}
    ref, st_ref, _ = _run(doc, RUN_NO_ACCEL, **REF)
    acc, st, _ = _run(doc, 0, rtol=RTOL, atol=ATOL)
    dp, _, _ = _run(doc, RUN_NO_ACCEL, rtol=RTOL, atol=ATOL)
    assert st_ref["events"][1] >= 2 and st["events"][1] == st_ref["events"][1], (st, st_ref)
    assert np.count_nonzero(acc["contact"]) <= 1  # the graze is shorter than a period
    _agree(acc, dp, ref)


def test_friction_reversal_inside_a_period_falls_back(native):
    """Saturated-linear friction, the press cycle's turning points: the master's velocity
    crosses the band (events located inside periods); those periods go interval by
    interval with Dormand-Prince where the mode changes, the rest by the maps."""
    doc = _case("rigid", "none", "linear_saturated", 0)
    ref, st_ref, n = _run(doc, RUN_NO_ACCEL, **REF)
    acc, st, _ = _run(doc, 0, rtol=RTOL, atol=ATOL)
    dp, _, _ = _run(doc, RUN_NO_ACCEL, rtol=RTOL, atol=ATOL)
    assert st_ref["events"][0] >= 2
    assert st["events"][0] == st_ref["events"][0], (st, st_ref)  # the same crossings located
    assert st["accelerated"][0] < n  # the crossing periods were not taken whole
    _agree(acc, dp, ref)


def test_fast_sine_input_is_not_taken_as_a_polynomial(native):
    """An intended motion at 3 kHz (0.6 periods per sample): the quintic through six points
    of the period misses the operator input by far more than the tolerance allows, so no
    master period is accelerated; with a slow sine every one is."""
    doc = _case("rigid", "none", "none", 0)
    for freq, want_all in ((3000.0, False), (3.0, True)):
        doc["operator"] = {**doc["operator"], "motion": {"type": "sine", "amplitude": 0.3 * 3.0 / freq, "frequency": freq}}
        ref, _, n = _run(doc, RUN_NO_ACCEL, **REF)
        acc, st, _ = _run(doc, 0, rtol=RTOL, atol=ATOL)
        dp, _, _ = _run(doc, RUN_NO_ACCEL, rtol=RTOL, atol=ATOL)
        if want_all:
            assert st["accelerated"][0] == n, st
        else:
            assert st["accelerated"][0] == 0, st
        assert st["accelerated"][1] == n  # the frictionless slave off the wall: always
        _agree(acc, dp, ref)


def test_two_inertia_loop_against_the_exact_zoh_discretization(native):
    """test_sim_device_plant.py's exact sampled-data model (its own expm construction of the
    plants, drive lags and the sine intention) against the accelerated path: every period
    of both sides by the maps, to 1e-10 at the default tolerance (Dormand-Prince alone:
    within its tolerance only)."""
    import test_sim_device_plant as D

    slave = {"model": "two-inertia", **D.JOINT, "encoder_at": "motor", "accelerometer_at": "motor"}
    doc = D._scenario({}, slave)
    cfg = ScenarioConfig.from_dict(doc)
    des = design_for(cfg)
    J, B = 5.1e-5, 1.77e-4
    rigid = D._side(np.array([[0, 1], [0, -B / J]]), np.array([0, 1 / J]), np.array([0, 1 / J]), [1, 0], [1, 0], [0, 1])
    At, bt, be = D._two_inertia_matrices(*(D.JOINT[k] for k in ("inertia", "damping", "load_inertia", "load_damping", "stiffness", "shaft_damping")))
    two = D._side(At, bt, be, [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1])
    n = cfg.timing.n_samples
    want = D._exact_run(des, n, rigid, two)
    errs = {}
    for flags in (0, RUN_NO_ACCEL):
        p, keep = build_params(cfg, des)
        rc, rows, out, st = run_opts(p, flags)
        res = dict(zip(N.signal_names(), out))
        got = np.column_stack([res["th_m"], res["th_s"], res["tau_applied_m"], res["tau_applied_s"]])
        errs[flags] = np.max(np.abs(got - want), axis=0) / np.max(np.abs(want), axis=0)
        if flags == 0:
            assert (st[8], st[9]) == (n, n), st  # every period of both sides by the maps
    assert np.all(errs[0] < 1e-10), errs[0]
    assert np.max(errs[0]) < np.max(errs[RUN_NO_ACCEL]), errs
