"""``accelerometer.enabled = false``: a device without accelerometers (the paper's case 1).
The sensor is not simulated (no noise draws), its columns log NaN, nothing else changes for
a controller that does not read it, and a controller that does read it is refused."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from qbilateral import design
from qbilateral._errors import ParameterError
from qbilateral.sim import ScenarioConfig, build_params, simulate
from qbilateral.sim import _native as N

from sim_support import native  # noqa: F401 (fixture)


def _cfg(preset, enabled):
    return ScenarioConfig.from_dict({
        "timing": {"duration": 0.5}, "controller": {"preset": preset},
        "accelerometer": {"enabled": enabled, "bias_g": 2e-3, "bias_drift_g": 1e-5},
        "environment": {"preset": "aluminium"}})  # fmt: skip


def test_position_only_controller_is_unchanged_without_accelerometer(native):
    des = design("2ch-miso")
    on, off = simulate(_cfg("2ch-miso", True), des), simulate(_cfg("2ch-miso", False), des)
    assert np.all(np.isfinite(on["acc_meas_m"])) and np.std(on["acc_meas_m"]) > 0
    assert np.all(np.isnan(off["acc_meas_m"])) and np.all(np.isnan(off["acc_meas_s"]))
    for name in on:
        if not name.startswith("acc_meas"):
            assert np.array_equal(on[name], off[name]), name


def test_controller_reading_the_accelerometer_is_refused(native):
    des = design("2ch-miso-divided")
    with pytest.raises(ParameterError, match="accelerometer.enabled") as exc:
        simulate(_cfg("2ch-miso-divided", False), des)
    assert exc.value.value is False
    # the core refuses the same parameters on its own (the Python check bypassed)
    p, keep = build_params(_cfg("2ch-miso-divided", True), des)
    p.accel.absent = 1
    assert N.lib().qb_sim_workspace_len(ctypes.byref(p)) < 0 and keep is not None


def test_cli_exits_2_naming_the_key(native, tmp_path):
    from cli_support import run_cli

    f = tmp_path / "s.toml"
    f.write_text('[timing]\nduration = 0.2\n[controller]\npreset = "2ch-miso-divided"\n[accelerometer]\nenabled = false\n')
    res = run_cli("simulate", str(f), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and "accelerometer.enabled" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()
