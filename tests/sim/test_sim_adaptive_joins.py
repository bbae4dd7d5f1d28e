"""The adaptive reference integrator ends a step at every non-smooth point of the
operator's input inside a period (docs/sim.md "Integrators"): the kinks of a CSV operator
torque (piecewise linear between its samples) and the press cycle's segment joins (quintic
segments, C2).  Those times are known in advance, so they are step ends like the sample
instants (no root finding); each is counted with the master's events, so on a master
without friction events the counter is exactly the number of joins.

The kink times are chosen off the sample grid (ts = 200 us): a join on a sample instant is
that instant's step end and is not counted again.  Encoder 2^52 counts and no ADC, as in
test_sim_adaptive_accuracy.py: a one-count difference between two correct runs would
otherwise feed back through the controller."""

from __future__ import annotations

import numpy as np
import pytest

from qbilateral.sim import ScenarioConfig
from qbilateral.sim.core import run_stats

TS = 200e-6
# CSV kinks at 6.17 + 36.575 j samples: never closer than 0.005 ts to a sample instant
KINK_T0, KINK_DT, N_KINKS = 0.001234, 0.007315, 60
PRESS = {"approach_time": 0.10037, "hold_time": 0.0513, "release_time": 0.0871, "rest_time": 0.0333}


def _base(duration):
    return {
        "timing": {"duration": duration, "ts": TS, "integrator": "adaptive"},
        "encoder": {"counts_per_rev": 2**52},
        "accelerometer": {"adc_bits": 0},
    }


def _run(doc, **timing):
    doc = {**doc, "timing": {**doc["timing"], **timing}}
    return run_stats(ScenarioConfig.from_dict(doc))


def _rel_err(a, b, key):
    return float(np.max(np.abs(a[key] - b[key])) / np.max(np.abs(b[key])))


def _joins_inside(times, duration):
    """The join times strictly inside the run's periods (none is on a sample instant)."""
    times = np.unique(np.asarray(times))
    inside = times[(times > 0.0) & (times < duration)]
    frac = inside / TS - np.round(inside / TS)
    assert np.all(np.abs(frac) > 1e-3)  # the test's own premise: off the sample grid
    return inside.size


@pytest.fixture(scope="module")
def csv_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("joins")
    t = KINK_T0 + KINK_DT * np.arange(N_KINKS)
    x = np.random.default_rng(3).uniform(-0.05, 0.05, t.size)  # N m, kinks of either sign
    np.savetxt(d / "torque.csv", np.c_[t, x], delimiter=",", header="time,torque")
    duration = 0.3
    doc = {**_base(duration), "operator": {"model": "torque", "torque": {"type": "csv", "file": str(d / "torque.csv")}}}
    return {
        "duration": duration,
        "times": t,
        "ref": _run(doc, rtol=1e-12, atol=1e-14),
        "run": _run(doc),  # the default tolerance, rtol = 1e-8
        "rtol": ScenarioConfig.from_dict({}).timing.rtol,
    }


def test_csv_torque_kinks_are_step_ends(csv_runs):
    """Every sample time of the CSV torque inside the run is a step end of the master (the
    master has tanh friction: no friction events; the operator acts on the master only),
    at the default tolerance and at the reference's alike; the slave has none."""
    n = _joins_inside(csv_runs["times"], csv_runs["duration"])
    assert n == 41
    for key in ("run", "ref"):
        stats = csv_runs[key][1]
        assert stats["general"] == (0, 0) and min(stats["steps"]) > 0  # the adaptive path ran
        assert stats["events"] == (n, 0), (key, stats["events"])


def test_csv_torque_kinks_do_not_cost_accuracy(csv_runs):
    """At rtol = 1e-8 the angles and the master's feedback torque are within 1e-2 rtol of
    the rtol = 1e-12 run (measured 5e-13 and 6e-12: between joins the input is linear and
    the closed loop smooth).  Stepping across the kinks instead (the integrator before the
    joins were step ends) left 1.6e-8 on the angles and 7e-8 on the feedback torque: the
    embedded error estimate does not see a kink's low-order error as such.  The master's
    accelerometer (its filter input jumps with the torque's slope) within 1 rtol."""
    run, ref, rtol = csv_runs["run"][0], csv_runs["ref"][0], csv_runs["rtol"]
    for key in ("th_m", "th_s", "tau_fb_m", "tau_fb_s"):
        assert _rel_err(run, ref, key) <= 1e-2 * rtol, (key, _rel_err(run, ref, key))
    assert _rel_err(run, ref, "acc_meas_m") <= rtol


def _press_joins(p, duration):
    period = sum(p.values())
    ends = np.cumsum([p["approach_time"], p["hold_time"], p["release_time"], p["rest_time"]])
    cycles = np.arange(int(duration / period) + 2)[:, None] * period
    return (cycles + ends[None, :]).ravel()


@pytest.mark.parametrize("press", [PRESS, {**PRESS, "hold_time": 0.0, "rest_time": 0.0}], ids=["four_segments", "no_hold_no_rest"])
def test_press_cycle_joins_are_step_ends(press):
    """The press cycle's segment joins inside the run (0.6 s, two cycles and more) are the
    master's step ends, each counted once (a zero-length hold or rest merges two joins into
    one), and the run at rtol = 1e-8 is within 1e-2 rtol of the rtol = 1e-12 run (angles,
    the master's reaction torque and feedback)."""
    duration = 0.6
    doc = {**_base(duration), "operator": {"motion": {"type": "press", **press}, "damping_to": "intended"}}
    run, stats = _run(doc)
    ref, _ = _run(doc, rtol=1e-12, atol=1e-14)
    n = _joins_inside(_press_joins(press, duration), duration)
    assert n == (8 if press["hold_time"] > 0 else 6)
    assert stats["general"] == (0, 0) and min(stats["steps"]) > 0
    assert stats["events"][0] == n, stats["events"]
    rtol = ScenarioConfig.from_dict({}).timing.rtol
    for key in ("th_m", "th_s", "tau_reac_m", "tau_fb_m"):
        assert _rel_err(run, ref, key) <= 1e-2 * rtol, (key, _rel_err(run, ref, key))


def test_csv_torque_on_the_sample_grid_adds_no_steps(tmp_path):
    """A CSV torque logged at the sample rate by a logger that accumulates t += ts (every
    third row kept): its kinks are the sample instants up to the logger's rounding (up to
    5.5e-10 ts after 6500 samples, either side), and a sample instant already ends a step,
    so no join is counted and no step of a few ulps is taken."""
    t = np.cumsum(np.full(6500, TS))[2::3]
    drift = np.abs(t / TS - np.round(t / TS))
    assert np.max(drift) < 1e-9 and np.count_nonzero(drift > 1e-12) > 100  # the premise
    x = np.random.default_rng(5).uniform(-0.05, 0.05, t.size)
    lines = [f"{float(a)!r},{float(v)!r}" for a, v in zip(t, x)]
    (tmp_path / "torque.csv").write_text("time,torque\n" + "\n".join(lines) + "\n")
    doc = {**_base(1.3), "operator": {"model": "torque", "torque": {"type": "csv", "file": str(tmp_path / "torque.csv")}}}
    _, stats = _run(doc)
    assert stats["events"][0] == 0, stats["events"]
