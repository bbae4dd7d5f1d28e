"""The input-oscillation high-pass (qbilateral.experiments.metrics): the closed-form
Butterworth biquad run through the core's ss block, against scipy.signal (an independent
implementation) and against the filter's defining properties."""

import numpy as np
import pytest
import scipy.signal

from qbilateral.experiments.metrics import (
    INPUT_OSCILLATION_CUTOFF_HZ,
    OnlineMetrics,
    _HighPass,
    highpass_biquad,
    input_oscillation,
)


@pytest.mark.parametrize("cutoff_hz, dt", [(100.0, 200e-6), (100.0, 4e-3), (5.0, 1e-3), (2000.0, 200e-6), (100.0, 200e-6 * 20)])
def test_coefficients_equal_scipy_butter(cutoff_hz, dt):
    b, a = highpass_biquad(cutoff_hz, dt)
    b_ref, a_ref = scipy.signal.butter(2, cutoff_hz, btype="highpass", fs=1.0 / dt)
    np.testing.assert_allclose(b, b_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(a, a_ref, rtol=1e-13, atol=1e-15)


def test_defining_properties():
    """Zero gain at DC, unit gain at Nyquist, -3 dB at the cutoff (the prewarped bilinear
    transform keeps the analog cutoff exactly)."""
    dt, fc = 200e-6, INPUT_OSCILLATION_CUTOFF_HZ
    b, a = highpass_biquad(fc, dt)

    def gain(f):
        z = np.exp(2j * np.pi * f * dt)
        return abs(np.polyval(b, z) / np.polyval(a, z))

    assert gain(0.0) < 1e-15
    assert gain(0.5 / dt) == pytest.approx(1.0, rel=1e-13)
    assert gain(fc) == pytest.approx(1.0 / np.sqrt(2.0), rel=1e-12)
    assert np.all(np.abs(np.roots(a)) < 1.0)


def test_filtering_equals_sosfilt_whole_and_in_pieces():
    rng = np.random.default_rng(7)
    x = rng.standard_normal(5000) * 0.3 + np.sin(np.arange(5000) * 0.01)
    dt = 200e-6
    sos = scipy.signal.butter(2, 100.0, btype="highpass", fs=1.0 / dt, output="sos")
    ref = scipy.signal.sosfilt(sos, x)
    whole = _HighPass(100.0, dt)(x)
    np.testing.assert_allclose(whole, ref, rtol=0, atol=1e-13 * np.max(np.abs(ref)))
    hp = _HighPass(100.0, dt)
    pieces = np.concatenate([hp(x[:1]), hp(x[1:1234]), hp(x[1234:1235]), hp(x[1235:])])
    np.testing.assert_array_equal(pieces, whole)  # the state carries over exactly


def test_input_oscillation_and_online_metrics_equal_the_scipy_figure():
    rng = np.random.default_rng(3)
    n, dt = 4000, 200e-6
    run = {k: rng.standard_normal(n) * 1e-2 for k in ("th_m", "th_s", "tau_fb_m", "tau_fb_s", "rfob_m", "rfob_s", "tau_reac_m", "tau_reac_s")}
    run["t"] = dt * np.arange(1, n + 1)
    sos = scipy.signal.butter(2, INPUT_OSCILLATION_CUTOFF_HZ, btype="highpass", fs=1.0 / dt, output="sos")
    ref = np.sqrt(np.mean(np.concatenate([scipy.signal.sosfilt(sos, run[k]) for k in ("tau_fb_m", "tau_fb_s")]) ** 2))
    assert input_oscillation(run, dt) == pytest.approx(ref, rel=1e-12)
    om = OnlineMetrics(dt)
    for lo, hi in ((0, 1), (1, 999), (999, n)):
        om.update({k: v[lo:hi] for k, v in run.items()})
    assert om.result()["input_oscillation"] == pytest.approx(ref, rel=1e-12)
