"""One simulated hour of every preset with a biased, drifting accelerometer: the loop stays
finite and bounded and nothing drifts (an integrator left near-cancelled in a controller,
or a bias integrated open-loop, would show here as a growing offset or torque).

Wall time: 5 x 18e6 samples in 2 threads.  RK4 (not the default adaptive integrator) runs
with 4 sub-steps here instead of its default 10 (h = 50 us; the sponge contact is at
240 rad/s, the lag and the accelerometer filter are integrated exactly, so this is still
far inside RK4's accuracy), which brings
the file to roughly 15-25 s on a 2-core machine; with 10 sub-steps it takes about 2.3x
longer.  The integrator's accuracy is tested elsewhere; this file is about the loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from qbilateral.sim import ScenarioConfig, simulate_batch

PRESETS = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")
HOUR = 3600.0


@pytest.fixture(scope="module")
def hour_runs(designs):
    def cfg(preset):
        return ScenarioConfig.from_dict({
            # ~0.2 s, not a multiple of the 2 s period; RK4 (fixed steps: a known, bounded cost)
            "timing": {"duration": HOUR, "integrator": "rk4", "substeps": 4, "log_every": 1013},
            "controller": {"preset": preset},
            "accelerometer": {"bias_g": 0.02, "bias_drift_g": 1e-4},
            "environment": {"preset": "sponge"},
        })  # fmt: skip

    runs = simulate_batch([(cfg(p), designs[p]) for p in PRESETS], workers=2, logs=True)
    return dict(zip(PRESETS, runs))


@pytest.mark.parametrize("preset", PRESETS)
def test_one_hour_finite_bounded_no_drift(hour_runs, preset):
    r = hour_runs[preset]
    assert r["t"][-1] == pytest.approx(HOUR - HOUR % (1013 * 200e-6), abs=1e-6)
    for name, v in r.items():
        assert np.all(np.isfinite(v)), name
    assert max(np.max(np.abs(r["th_m"])), np.max(np.abs(r["th_s"]))) < 1.0  # intention is +-0.5 rad
    assert np.max(np.abs(r["tau_applied_m"])) < 1.0 and np.max(np.abs(r["tau_applied_s"])) < 1.0
    n = len(r["t"])
    first, last = slice(n // 60, n // 6), slice(-n // 6, None)  # minutes 1-10 and 50-60
    e = r["th_m"] - r["th_s"]
    assert abs(np.mean(e[last]) - np.mean(e[first])) < 1e-3
    assert np.max(np.abs(e[last])) < 1.5 * np.max(np.abs(e[first])) + 1e-3
    off = r["th_m"] - r["th_int"]  # common mode: the master's lag behind the intention
    assert abs(np.mean(off[last]) - np.mean(off[first])) < 1e-3
    for side in ("m", "s"):
        tau = r[f"tau_fb_{side}"]
        assert abs(np.mean(tau[last]) - np.mean(tau[first])) < 1e-3
