"""Scenario configuration: defaults, presets, TOML loading, and ParameterError on every bad
value with the dotted key."""

from __future__ import annotations

import pytest

from qbilateral import ParameterError
from qbilateral.sim import (
    ENVIRONMENT_PRESETS,
    EnvironmentConfig,
    ScenarioConfig,
    TimingConfig,
    design_for,
    load_scenario,
    simulate,
)

BAD = [
    ("timing.ts", -1e-4), ("timing.ts", 0), ("timing.duration", 0.0), ("timing.substeps", 0),
    ("timing.substeps", 2.5), ("timing.integrator", "euler"), ("timing.log_every", 0),
    ("controller.preset", "3ch"), ("controller.realization", "canonical"), ("controller.wc", -700.0),
    ("controller.q_order", 1), ("controller.discretize", "foh"),
    ("plant.master.inertia", 0.0), ("plant.slave.damping", -1e-4), ("plant.master.coulomb", -0.01),
    ("plant.slave.coulomb_velocity", 0.0), ("plant.master.theta0", float("nan")), ("plant.slave.omega0", "fast"),
    ("actuator.delay_samples", -1), ("actuator.lag_cutoff_hz", -5.0), ("actuator.torque_limit", -2.23),
    ("encoder.counts_per_rev", 0), ("encoder.counts_per_rev", 1000.5),
    ("accelerometer.radius", 0.0), ("accelerometer.noise_density_g", -1e-6), ("accelerometer.bias_g", "x"),
    ("accelerometer.bias_drift_g", -1.0), ("accelerometer.bandwidth_hz", 0.0), ("accelerometer.range_g", -1.7),
    ("accelerometer.adc_bits", -1), ("accelerometer.adc_bits", 64), ("accelerometer.gravity", "yes"),
    ("feedforward.coulomb", -1.0), ("feedforward.pseudo_derivative_cutoff", 0.0),
    ("operator.model", "robot"), ("operator.stiffness", -2.0), ("operator.damping", -0.05),
    ("operator.inertia", -1e-6), ("operator.damping_to", "wall"), ("operator.motion.type", "square"),
    ("operator.motion.frequency", -0.5), ("operator.motion.approach_time", 0.0), ("operator.motion.hold_time", -1.0),
    ("operator.torque.type", "wav"), ("operator.torque.frequencies", [-1.0]),
    ("environment.type", "spring"), ("environment.preset", "steel"), ("environment.stiffness", -3.0),
    ("environment.stiffness", 0.0), ("environment.damping", -0.1), ("environment.exponent", 0.0),
    ("environment.no_pull", 1), ("environment.position", float("inf")),
    ("link.delay_samples", -2), ("link.loss_probability", 1.0), ("link.loss_probability", -0.1),
    ("evaluation.rfob_cutoff", 0.0), ("noise.seed", -1), ("noise.seed", 1.5), ("meta.name", 3),
]  # fmt: skip


def _nested(dotted, value):
    d = {}
    *path, last = dotted.split(".")
    cur = d
    for p in path:
        cur = cur.setdefault(p, {})
    cur[last] = value
    return d


@pytest.mark.parametrize("key, value", BAD, ids=[f"{k}={v!r}" for k, v in BAD])
def test_bad_value_raises_parameter_error_with_dotted_name(key, value):
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict(_nested(key, value))
    assert exc.value.name == key or exc.value.name.startswith(key + "[")  # list items: "key[i]"
    assert key in str(exc.value)


@pytest.mark.parametrize("key", ["timing.tss", "environment.stiffnes", "plant.left.inertia", "operator.motion.amp",
                                 "controller.ts", "colour"])  # fmt: skip
def test_unknown_key_is_an_error(key):
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict(_nested(key, 1.0))
    assert exc.value.name == ".".join(key.split(".")[: 2 if key.startswith("plant.left") else None])


def test_section_must_be_a_table():
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"timing": 5})
    assert exc.value.name == "timing"


def test_cross_field_checks():
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"operator": {"model": "torque"}})
    assert exc.value.name == "operator.torque.amplitudes"
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"operator": {"torque": {"amplitudes": [1.0, 2.0], "frequencies": [1.0]}}})
    assert exc.value.name == "operator.torque.frequencies"
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"operator": {"model": "torque", "torque": {"type": "csv", "file": "/nonexistent.csv"}}})
    assert exc.value.name == "operator.torque.file"
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"timing": {"ts": 1.0, "duration": 0.4}})
    assert exc.value.name == "timing.duration"
    with pytest.raises(ParameterError) as exc:  # w2 < w1 is a design rule, reported under controller.
        design_for(ScenarioConfig.from_dict({"controller": {"preset": "2ch-miso-divided", "w1": 300.0, "w2": 700.0}}))
    assert exc.value.name == "controller.w2"


def test_bad_csv_content(tmp_path):
    (tmp_path / "t.csv").write_text("0,1\n0,2\n")
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"operator": {"model": "torque", "torque": {"type": "csv", "file": "t.csv"}}}, base_dir=tmp_path)
    assert exc.value.name == "operator.torque.file" and "increasing" in str(exc.value)


def test_direct_construction_is_validated_too():
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig(timing=TimingConfig(ts=-1.0))
    assert exc.value.name == "timing.ts"
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig().replace(**{"environment.stiffness": -1.0})
    assert exc.value.name == "environment.stiffness"


def test_defaults_and_presets():
    c = ScenarioConfig()
    assert (c.timing.ts, c.timing.substeps, c.timing.integrator, c.timing.n_samples) == (200e-6, 10, "adaptive", 50000)
    assert (c.actuator.delay_samples, c.actuator.lag_cutoff_hz, c.actuator.torque_limit) == (1, 1500.0, 2.23)
    assert (c.accelerometer.noise_density_g, c.accelerometer.range_g) == (110e-6, 1.7)
    assert (c.environment.stiffness, c.environment.damping) == (50.0, 0.1)
    for name, (k, d) in ENVIRONMENT_PRESETS.items():
        e = ScenarioConfig.from_dict({"environment": {"preset": name}}).environment
        assert (e.stiffness, e.damping) == (k, d)
    # inside the sourced ranges of docs/paper-values.md (Friction, Environment)
    assert 1e3 <= ENVIRONMENT_PRESETS["aluminium"][0] <= 1e5
    assert 0.5 <= ENVIRONMENT_PRESETS["sponge"][0] <= 20 and 0.005 <= ENVIRONMENT_PRESETS["sponge"][1] <= 0.05
    e = ScenarioConfig.from_dict({"environment": {"preset": "sponge", "stiffness": 7.0}}).environment
    assert (e.stiffness, e.damping) == (7.0, ENVIRONMENT_PRESETS["sponge"][1])  # explicit value wins
    assert isinstance(EnvironmentConfig(), EnvironmentConfig)


def test_toml_and_design_overrides(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[controller]\npreset = "2ch-mimo"\nwc = 500\n[timing]\nduration = 0.01\nsubsteps = 4\n')
    c = load_scenario(f)
    assert c.controller.preset == "2ch-mimo" and c.controller.overrides == {"wc": 500}
    d = design_for(c)
    assert d.parameters["wc"] == 500.0 and float(d.discrete.dt) == c.timing.ts
    r = simulate(c)  # the design is made from the scenario when not given
    assert len(r["t"]) == 50


def test_simulate_rejects_a_design_at_another_sample_time(designs):
    with pytest.raises(ParameterError) as exc:
        simulate(ScenarioConfig.from_dict({"timing": {"ts": 100e-6, "duration": 0.01}}), designs["2ch-miso"])
    assert exc.value.name == "timing.ts"


def test_friction_too_stiff_for_the_integrator_is_rejected():
    """tau_c / (v_c J) h beyond the RK4 stability interval makes a rotor at rest chatter (a
    fixed-step check: the adaptive integrator's error control sizes its steps)."""
    import pytest

    from qbilateral import ParameterError
    from qbilateral.sim import ScenarioConfig

    rk4 = {"timing": {"integrator": "rk4"}}
    ok = {**rk4, "plant": {"master": {"coulomb": 6.7e-3, "coulomb_velocity": 2e-3}}}
    ScenarioConfig.from_dict(ok)
    bad = {**rk4, "plant": {"master": {"coulomb": 1.5e-2, "coulomb_velocity": 1e-3}}}
    with pytest.raises(ParameterError, match=r"^plant.master.coulomb_velocity must be > "):
        ScenarioConfig.from_dict(bad)
    # more sub-steps make the same friction acceptable
    ScenarioConfig.from_dict({**bad, "timing": {"integrator": "rk4", "substeps": 40}})
    # the adaptive integrator (the default) takes it as it is
    ScenarioConfig.from_dict({**bad, "timing": {"integrator": "adaptive"}})


def test_logged_signal_count_of_the_memory_budget_is_the_cores():
    """config.LOGGED_SIGNALS (the memory budget's row width) is the number of columns the
    core logs, so the budget checked before a run is the memory the run takes."""
    from qbilateral.sim import signal_names
    from qbilateral.sim.config import LOGGED_SIGNALS

    assert LOGGED_SIGNALS == len(signal_names())


def test_every_config_field_has_a_bounded_check():
    """No numeric scenario key is left with only a sign check: each one refuses 1e308."""
    import dataclasses

    from qbilateral.sim import config as C

    def walk(cls, prefix):
        for f in dataclasses.fields(cls):
            if "section" in f.metadata:
                yield from walk(f.metadata["section"], f"{prefix}{f.name}.")
            elif "check" in f.metadata and isinstance(f.default, (int, float)) and not isinstance(f.default, bool):
                yield f"{prefix}{f.name}"

    keys = list(walk(ScenarioConfig, ""))
    assert len(keys) > 40
    for key in keys:
        if key == "noise.seed":  # a 64-bit seed, bounded by its integer range
            continue
        with pytest.raises(ParameterError) as exc:
            ScenarioConfig.from_dict(_nested(key, 1e308))
        assert exc.value.name == key, key
