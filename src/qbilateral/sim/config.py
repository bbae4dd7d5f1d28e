"""Scenario configuration: dataclasses mirroring docs/scenario-schema.md.

Build one from a nested dict (a parsed TOML file) with :meth:`ScenarioConfig.from_dict`, or
from a file with :func:`load_scenario`.  Every value is checked: a bad one raises
:class:`qbilateral.ParameterError` named by its dotted key (``"environment.stiffness"``),
and so does an unknown key.  Constructing the dataclasses directly runs the same checks
when the :class:`ScenarioConfig` is assembled.

Units are SI unless the key says otherwise (``*_hz`` in Hz, ``*_g`` in g0).
"""

from __future__ import annotations

import dataclasses
import io
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._errors import (
    MEMORY_BUDGET_BYTES,
    WORK_BUDGET_SUBSTEPS,
    ParameterError,
    check_int_range,
    check_quantity,
    check_real,
)

__all__ = [
    "ScenarioConfig",
    "MetaConfig",
    "TimingConfig",
    "ControllerConfig",
    "RotorConfig",
    "PlantConfig",
    "ActuatorConfig",
    "EncoderConfig",
    "AccelerometerConfig",
    "FeedforwardConfig",
    "MotionConfig",
    "OperatorTorqueConfig",
    "OperatorConfig",
    "EnvironmentConfig",
    "LinkConfig",
    "EvaluationConfig",
    "NoiseConfig",
    "LogConfig",
    "LOG_SIGNAL_NAMES",
    "ENVIRONMENT_PRESETS",
    "DESIGN_KEYS",
    "load_scenario",
]

#: Environment presets: (stiffness [N m/rad], damping [N m s/rad]); reasons in docs/sim.md.
#: Notes section 5 estimates hard aluminium at the shaft 1e3-1e5 N m/rad (limited by the
#: rig) and a sponge 0.5-20 N m/rad with 0.005-0.05 N m s/rad.  We take the geometric middle
#: of each range (1e4; ~3 and ~0.016), because the ranges span decades and the middle in
#: log scale is the least committal value.  The notes give no damping for aluminium;
#: 0.05 N m s/rad is a damping ratio of 0.035 with J = 5.1e-5 (a lightly damped metal
#: contact), an estimate.
ENVIRONMENT_PRESETS = {"aluminium": (1.0e4, 0.05), "sponge": (3.0, 0.015)}

#: Largest sub-step count per sample, computation/link delay [samples] and encoder
#: resolution [counts/rev] (2^53: every count an exact double; the finest real encoders
#: have about 2^29, and 2^40 is used in tests as "no quantization").
MAX_SUBSTEPS = 10_000
MAX_DELAY_SAMPLES = 100_000
MAX_COUNTS_PER_REV = 2**53
#: Sub-steps a period of the adaptive integrator counts as in the work budget (it does not
#: use timing.substeps): the fixed-step integrators' default count.
ADAPTIVE_WORK_PER_SAMPLE = 10
#: Ranges of timing.rtol and timing.atol: below 1e-13 (rtol) the local error is rounding,
#: not truncation, and the step control cannot reach it; above 1e-2 an error-controlled
#: run is no longer a reference.  atol is in the states' units (rad, rad/s, g).
RTOL_RANGE = (1e-13, 1e-2)
ATOL_RANGE = (1e-15, 1e-2)
#: Signals the core logs per row (qbilateral.sim.signal_names()), for the memory budget;
#: tests/sim/test_sim_config.py checks it against the core.
LOGGED_SIGNALS = 24
#: Their names in the core's column order (qb_sim_signal_name), for [log] signals; the same
#: test checks them against the core.
LOG_SIGNAL_NAMES = (
    "t", "th_m", "th_s", "om_m", "om_s", "enc_m", "enc_s", "acc_meas_m", "acc_meas_s",
    "v_est_m", "v_est_s", "tau_fb_m", "tau_fb_s", "tau_ff_m", "tau_ff_s", "tau_applied_m",
    "tau_applied_s", "tau_reac_m", "tau_reac_s", "rfob_m", "rfob_s", "th_int", "tau_op",
    "contact",
)  # fmt: skip

#: [controller] keys passed to qbilateral.design (DesignParameters names; ts is timing.ts).
DESIGN_KEYS = (
    "wc", "wc12", "wc21", "w1", "w2", "q_family", "q_order", "q_zero_multiplicity", "kp", "kd",
    "kf", "w_dob", "w_rfob", "g_pd", "discretize", "prewarp", "Jm", "Bm", "Js", "Bs",
    "position_scale", "force_scale",
)  # fmt: skip


# ----------------------------------------------------------------------- value checks ----


def _real(name, v):
    return check_real(name, v)  # booleans and strings are not numbers


def _q(kind):
    """A check of a physical quantity against its bounds (qbilateral._errors.QUANTITIES)."""
    return lambda name, v: check_quantity(name, v, kind)


def _int_ge(lo, hi=None):
    return lambda name, v: check_int_range(name, v, lo, hi)


def _choice(*options):
    def check(name, v):
        if v not in options:
            raise ParameterError(name, v, "one of " + ", ".join(repr(o) for o in options))
        return v

    return check


def _optional(check):
    return lambda name, v: None if v is None else check(name, v)


def _bool(name, v):
    if not isinstance(v, bool):
        raise ParameterError(name, v, "true or false")
    return v


def _text(name, v):
    if not isinstance(v, str):
        raise ParameterError(name, v, "a string")
    return v


def _probability(name, v):
    x = _real(name, v)
    if not 0.0 <= x < 1.0:
        raise ParameterError(name, v, "in [0, 1)")
    return x


def _reals(elem):
    def check(name, v):
        if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
            raise ParameterError(name, v, "a list of real numbers")
        return tuple(elem(f"{name}[{i}]", x) for i, x in enumerate(v))

    return check


def _real_in(lo, hi):
    """A real number in [lo, hi] (the adaptive integrator's tolerances)."""

    def check(name, v):
        x = _real(name, v)
        if not lo <= x <= hi:
            raise ParameterError(name, v, f"a real number in [{lo:g}, {hi:g}]")
        return x

    return check


def _opt(default, check, **kw):
    """A config field: default, value check, and ``factory=True`` for mutable defaults."""
    if kw.pop("factory", False):
        return field(default_factory=lambda: default, metadata={"check": check, **kw})
    return field(default=default, metadata={"check": check, **kw})


def _section(cls):
    return field(default_factory=cls, metadata={"section": cls})


# ----------------------------------------------------------------- generic machinery ----


def _validate(obj, prefix: str) -> None:
    """Check (and normalize in place) every field of a config dataclass, recursively."""
    for f in dataclasses.fields(obj):
        name = f"{prefix}.{f.name}" if prefix else f.name
        value = getattr(obj, f.name)
        if "section" in f.metadata:
            other = f.metadata.get("other")  # an alternative type, checked by its own class
            if other is not None and other(value):
                continue
            if not isinstance(value, f.metadata["section"]):
                raise ParameterError(name, value, f"a {f.metadata['section'].__name__}" + (
                    f" or {f.metadata['other_name']}" if other is not None else ""))
            _validate(value, name)
        elif "check" in f.metadata:
            object.__setattr__(obj, f.name, f.metadata["check"](name, value))
    hook = getattr(obj, "_check", None)
    if hook is not None:
        hook(prefix)


def _from_dict(cls, d, prefix: str, base_dir):
    if not isinstance(d, dict):
        raise ParameterError(prefix or "scenario", d, "a table (mapping of keys)")
    custom = getattr(cls, "_from_mapping", None)
    if custom is not None:
        return custom(d, prefix, base_dir)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and not f.metadata.get("internal")}
    kwargs = {}
    for key, value in d.items():
        name = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            raise ParameterError(name, value, f"a known key (known here: {', '.join(fields)})")
        sub = fields[key].metadata.get("section")
        kwargs[key] = _from_dict(sub, value, name, base_dir) if sub is not None else value
    if "base_dir" in {f.name for f in dataclasses.fields(cls)}:
        kwargs["base_dir"] = base_dir
    return cls(**kwargs)


# ------------------------------------------------------------------------- sections ----


@dataclass(frozen=True)
class MetaConfig:
    name: str = _opt("", _text)
    description: str = _opt("", _text)


@dataclass(frozen=True)
class TimingConfig:
    """Controller sample time ts [s], duration [s] (rounded to whole samples), plant
    sub-steps per sample (fixed-step integrators), integrator (default ``"adaptive"``, the
    reference integrator; ``"rk4"`` and ``"semi_implicit_euler"`` are the fixed-step ones),
    the adaptive integrator's relative and absolute local-error tolerances rtol [unitless],
    atol [state units: rad, rad/s, g], and logging decimation."""

    ts: float = _opt(200e-6, _q("sample_time"))
    duration: float = _opt(10.0, _q("duration"))
    substeps: int = _opt(10, _int_ge(1, MAX_SUBSTEPS))
    integrator: str = _opt("adaptive", _choice("rk4", "semi_implicit_euler", "adaptive"))
    rtol: float = _opt(1e-8, _real_in(*RTOL_RANGE))
    atol: float = _opt(1e-10, _real_in(*ATOL_RANGE))
    log_every: int = _opt(1, _int_ge(1))

    @property
    def n_samples(self) -> int:
        """Controller periods simulated: round(duration / ts)."""
        return int(round(self.duration / self.ts))

    @property
    def n_rows(self) -> int:
        """Logged rows: n_samples // log_every."""
        return self.n_samples // self.log_every

    def _check(self, prefix):
        n = self.n_samples
        if n < 1:
            raise ParameterError(f"{prefix}.duration", self.duration, f">= ts (= {self.ts:g} s)")
        # the adaptive integrator does not use substeps: its periods count as the fixed-step
        # integrators' default 10 sub-steps each (its steps per period are bounded in the core)
        per_sample = self.substeps if self.integrator != "adaptive" else ADAPTIVE_WORK_PER_SAMPLE
        work = n * per_sample
        if work > WORK_BUDGET_SUBSTEPS:  # refused before any allocation or run
            most = WORK_BUDGET_SUBSTEPS * self.ts / per_sample
            how = f"{self.substeps} substeps" if self.integrator != "adaptive" else "the adaptive integrator"
            raise ParameterError(
                f"{prefix}.duration",
                self.duration,
                f"<= {most:.6g} s at ts = {self.ts:g} s and {how} (n_samples x {per_sample} = {work:.3g} "
                f"exceeds the work budget of {WORK_BUDGET_SUBSTEPS:.0e} plant sub-steps)",
            )
        if self.log_every > n:
            raise ParameterError(f"{prefix}.log_every", self.log_every, f"an integer in [1, {n}] (the run has {n} samples)")
        log_bytes = self.n_rows * LOGGED_SIGNALS * 8
        if log_bytes > MEMORY_BUDGET_BYTES:
            least = -(-n * LOGGED_SIGNALS * 8 // MEMORY_BUDGET_BYTES)
            raise ParameterError(
                f"{prefix}.log_every",
                self.log_every,
                f">= {least} for {n} samples (the log of {self.n_rows} rows x {LOGGED_SIGNALS} signals x 8 B "
                f"exceeds the memory budget of {MEMORY_BUDGET_BYTES / 2**30:g} GiB)",
            )


@dataclass(frozen=True)
class ControllerConfig:
    """The qbilateral preset and DesignParameters overrides (any of :data:`DESIGN_KEYS`);
    ``device``: a device file (docs/device-schema.md) for the design's nominal plant, a path
    relative to the scenario file, instead of Jm, Bm, Js, Bs."""

    preset: str = _opt("2ch-miso", _choice("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided"))
    realization: str = _opt("balanced", _choice("balanced", "dob"))
    overrides: dict = _opt({}, lambda name, v: dict(v), factory=True)
    device: str | None = _opt(None, lambda name, v: v)

    @classmethod
    def _from_mapping(cls, d, prefix, base_dir):
        kw, overrides = {}, {}
        for key, value in d.items():
            if key in ("preset", "realization"):
                kw[key] = value
            elif key == "device":
                if not isinstance(value, str) or not value or "\x00" in value:
                    raise ParameterError(f"{prefix}.device", value, "a device file name (a path relative to the scenario file)")
                path = Path(value)
                kw["device"] = str(path if path.is_absolute() or base_dir is None else Path(base_dir) / path)
            elif key in DESIGN_KEYS:
                overrides[key] = value
            else:
                known = ", ".join(("preset", "realization", "device") + DESIGN_KEYS)
                raise ParameterError(f"{prefix}.{key}", value, f"a known key (known here: {known})")
        return cls(overrides=overrides, **kw)

    def _check(self, prefix):
        from ..design import DesignParameters  # validates every override with its own rules

        for key in self.overrides:
            if key not in DESIGN_KEYS:
                raise ParameterError(f"{prefix}.{key}", self.overrides[key], "a DesignParameters name other than ts")
        if self.device is not None:
            clash = [k for k in ("Jm", "Bm", "Js", "Bs") if k in self.overrides]
            if clash:
                raise ParameterError(f"{prefix}.{clash[0]}", self.overrides[clash[0]], f"left out with {prefix}.device (the device file holds the nominal plant)")
        try:
            DesignParameters(**self.overrides)
        except ParameterError as exc:
            raise ParameterError(f"{prefix}.{exc.name}", exc.value, exc.valid) from None
        except TypeError as exc:  # a wrongly typed value DesignParameters cannot compare
            raise ParameterError(prefix, self.overrides, f"valid design parameters ({exc})") from None


@dataclass(frozen=True)
class RotorConfig:
    """The TRUE rotor of one side: J [kg m^2], B [N m s/rad], Coulomb tau_c [N m] with
    smooth_sign(w) = tanh(w / coulomb_velocity) (friction_model = "tanh") or
    clamp(w / coulomb_velocity, -1, 1) ("linear_saturated", a Karnopp-style viscous band),
    initial angle [rad] and speed [rad/s]."""

    inertia: float = _opt(5.1e-5, _q("inertia"))
    damping: float = _opt(1.77e-4, _q("damping"))
    coulomb: float = _opt(0.0, _q("torque_or_zero"))
    coulomb_velocity: float = _opt(1e-3, _q("speed_scale"))
    friction_model: str = _opt("tanh", _choice("tanh", "linear_saturated"))
    theta0: float = _opt(0.0, _q("angle"))
    omega0: float = _opt(0.0, _q("speed"))


def _device_side(v) -> bool:
    """A qbilateral.device side of another model than rigid (two-inertia, lti); it checked
    its own values when it was built."""
    from ..device import DeviceSide  # not at import time: qbilateral.device imports this module

    return isinstance(v, DeviceSide) and v.model != "rigid"


def _plant_section():
    return field(default_factory=RotorConfig, metadata={
        "section": RotorConfig, "other": _device_side, "other_name": "a two-inertia/lti side (qbilateral.device)"})


@dataclass(frozen=True)
class PlantConfig:
    """The true plant of each side: ``model = "rigid"`` (the default, :class:`RotorConfig`)
    or any other model of docs/device-schema.md, read by
    :func:`qbilateral.device.side_from_table` (a :class:`qbilateral.device.DeviceSide`;
    simulated with ``timing.integrator = "adaptive"``)."""

    master: object = _plant_section()
    slave: object = _plant_section()

    @classmethod
    def _from_mapping(cls, d, prefix, base_dir):
        from ..device import side_from_table

        sides = {}
        for key, table in d.items():
            name = f"{prefix}.{key}"
            if key not in ("master", "slave"):
                raise ParameterError(name, table, "a known key (known here: master, slave)")
            if not isinstance(table, dict):
                raise ParameterError(name, table, "a table (mapping of keys)")
            model = table.get("model", "rigid")
            if model == "rigid":
                sides[key] = _from_dict(RotorConfig, {k: v for k, v in table.items() if k != "model"}, name, base_dir)
            else:  # the device schema's own checks and messages
                sides[key] = side_from_table(table, name)
        return cls(**sides)


@dataclass(frozen=True)
class ActuatorConfig:
    delay_samples: int = _opt(1, _int_ge(0, MAX_DELAY_SAMPLES))
    lag_cutoff_hz: float = _opt(1500.0, _q("frequency_hz_or_zero"))
    torque_limit: float = _opt(2.23, _q("torque_limit"))


@dataclass(frozen=True)
class EncoderConfig:
    counts_per_rev: int = _opt(1048576, _int_ge(1, MAX_COUNTS_PER_REV))


@dataclass(frozen=True)
class AccelerometerConfig:
    """The tangential accelerometers (docs/sim.md); ``enabled = false``: the device has none
    (not simulated, logged as NaN; only for controllers that do not read them)."""

    enabled: bool = _opt(True, _bool)
    radius: float = _opt(0.05, _q("length"))
    noise_density_g: float = _opt(110e-6, _q("accel_density_g"))
    bias_g: float = _opt(0.0, _q("accel_g"))
    bias_drift_g: float = _opt(0.0, _q("accel_density_g"))
    bandwidth_hz: float = _opt(2500.0, _q("frequency_hz"))
    range_g: float = _opt(1.7, _q("accel_g_positive"))
    adc_bits: int = _opt(12, _int_ge(0, 52))
    gravity: bool = _opt(False, _bool)
    phi0: float = _opt(0.0, _q("angle"))


@dataclass(frozen=True)
class FeedforwardConfig:
    """The controller's Coulomb feed-forward tau_ff = coulomb * smooth_sign(v_est) [N m],
    smooth_sign as in RotorConfig (friction_model), with each side's coulomb_velocity."""

    coulomb: float = _opt(0.0, _q("torque_or_zero"))
    friction_model: str = _opt("tanh", _choice("tanh", "linear_saturated"))
    pseudo_derivative_cutoff: float = _opt(2000.0, _q("frequency"))


@dataclass(frozen=True)
class MotionConfig:
    """Intended motion th_int(t): a sine, or a repeated press cycle (docs/sim.md)."""

    type: str = _opt("sine", _choice("sine", "press"))
    amplitude: float = _opt(0.5, _q("angle"))
    frequency: float = _opt(0.5, _q("frequency_hz_or_zero"))
    offset: float = _opt(0.0, _q("angle"))
    theta_start: float = _opt(0.0, _q("angle"))
    theta_press: float = _opt(0.3, _q("angle"))
    approach_time: float = _opt(1.0, _q("duration"))
    hold_time: float = _opt(1.0, _q("time_or_zero"))
    release_time: float = _opt(1.0, _q("duration"))
    rest_time: float = _opt(0.5, _q("time_or_zero"))


@dataclass(frozen=True)
class OperatorTorqueConfig:
    """Prescribed operator torque: a sum of sines, or a CSV file of (time [s], torque [N m])
    rows (read here, passed to the core as arrays; a header line is allowed)."""

    type: str = _opt("sines", _choice("sines", "csv"))
    amplitudes: tuple = _opt((), _reals(_q("signed_torque")))
    frequencies: tuple = _opt((), _reals(_q("frequency_hz_or_zero")))
    phases: tuple = _opt((), _reals(_q("angle")))
    file: str | None = _opt(None, _optional(_text))
    base_dir: object = field(default=None, repr=False, compare=False, metadata={"internal": True})
    time: tuple = field(default=(), init=False, repr=False, compare=False, metadata={"internal": True})
    torque: tuple = field(default=(), init=False, repr=False, compare=False, metadata={"internal": True})

    def _check(self, prefix):
        n = len(self.amplitudes)
        if n > 16:
            raise ParameterError(f"{prefix}.amplitudes", self.amplitudes, "at most 16 sines")
        if len(self.frequencies) != n:
            raise ParameterError(f"{prefix}.frequencies", self.frequencies, f"a list as long as amplitudes ({n})")
        if self.phases and len(self.phases) != n:
            raise ParameterError(f"{prefix}.phases", self.phases, f"empty or a list as long as amplitudes ({n})")
        if self.type == "csv":
            t, x = _read_series(f"{prefix}.file", self.file, self.base_dir)
            object.__setattr__(self, "time", t)
            object.__setattr__(self, "torque", x)


#: Largest operator-torque CSV file [bytes] (about 400 000 rows of two numbers).
MAX_SERIES_BYTES = 16 * 1024**2


def _read_series(name, file, base_dir):
    from .._io import read_input_file  # a regular file, bounded size, never a device or a FIFO

    if not file:
        raise ParameterError(name, file, "a CSV file name (type = 'csv')")
    if "\x00" in file:
        raise ParameterError(name, file, "a file name without NUL characters")
    path = Path(file)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    text = read_input_file(path, name, MAX_SERIES_BYTES)
    try:
        data = np.loadtxt(io.StringIO(text), delimiter=",", comments="#", ndmin=2)
    except ValueError:
        try:
            data = np.loadtxt(io.StringIO(text), delimiter=",", comments="#", ndmin=2, skiprows=1)
        except ValueError as exc:
            raise ParameterError(name, str(path), f"a CSV of numeric (time, torque) rows ({exc})") from None
    if data.shape[0] < 1 or data.shape[1] != 2 or not np.all(np.isfinite(data)):
        raise ParameterError(name, str(path), "a CSV of finite (time, torque) rows, two columns")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise ParameterError(name, str(path), "a CSV whose time column is strictly increasing")
    for col, what, kind in ((0, "time", "signed_time"), (1, "torque", "signed_torque")):
        worst = float(data[np.argmax(np.abs(data[:, col])), col])  # the largest magnitude decides
        check_quantity(f"{name} ({what} column)", worst, kind)
    return tuple(data[:, 0].tolist()), tuple(data[:, 1].tolist())


@dataclass(frozen=True)
class OperatorConfig:
    """The operator on the master: impedance Kh [N m/rad], Dh [N m s/rad], added inertia
    Jh [kg m^2], driven by the intended motion (model = "impedance"), or a prescribed torque
    (model = "torque": Kh, Dh unused; Jh still moves with the master)."""

    model: str = _opt("impedance", _choice("impedance", "torque"))
    stiffness: float = _opt(2.0, _q("stiffness_or_zero"))
    damping: float = _opt(0.05, _q("damping"))
    inertia: float = _opt(0.0, _q("inertia_or_zero"))
    damping_to: str = _opt("intended", _choice("intended", "ground"))
    motion: MotionConfig = _section(MotionConfig)
    torque: OperatorTorqueConfig = _section(OperatorTorqueConfig)

    def _check(self, prefix):
        if self.model == "torque" and self.torque.type == "sines" and not self.torque.amplitudes:
            raise ParameterError(f"{prefix}.torque.amplitudes", self.torque.amplitudes, "a non-empty list (model = 'torque')")


@dataclass(frozen=True)
class EnvironmentConfig:
    """The environment on the slave; stiffness/damping default to the preset's values,
    else to 50 N m/rad and 0.1 N m s/rad (an explicit value wins over the preset)."""

    type: str = _opt("kelvin_voigt", _choice("none", "kelvin_voigt", "hunt_crossley"))
    preset: str | None = _opt(None, _optional(_choice(*ENVIRONMENT_PRESETS)))
    position: float = _opt(0.2, _q("angle"))
    stiffness: float | None = _opt(None, _optional(_q("stiffness")))
    damping: float | None = _opt(None, _optional(_q("damping")))
    exponent: float = _opt(1.5, _q("exponent"))
    no_pull: bool = _opt(True, _bool)

    def _check(self, prefix):
        k, d = ENVIRONMENT_PRESETS[self.preset] if self.preset else (50.0, 0.1)
        if self.stiffness is None:
            object.__setattr__(self, "stiffness", k)
        if self.damping is None:
            object.__setattr__(self, "damping", d)


@dataclass(frozen=True)
class LinkConfig:
    delay_samples: int = _opt(0, _int_ge(0, MAX_DELAY_SAMPLES))
    loss_probability: float = _opt(0.0, _probability)


@dataclass(frozen=True)
class EvaluationConfig:
    rfob_cutoff: float = _opt(700.0, _q("frequency"))


@dataclass(frozen=True)
class NoiseConfig:
    seed: int = _opt(1, _int_ge(0, 2**64 - 1))


def _signal_names(name, v):
    if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
        raise ParameterError(name, v, "a list of signal names (" + ", ".join(LOG_SIGNAL_NAMES) + ")")
    out = []
    for i, x in enumerate(v):
        if x not in LOG_SIGNAL_NAMES:
            raise ParameterError(f"{name}[{i}]", x, "one of " + ", ".join(LOG_SIGNAL_NAMES))
        if x in out:
            raise ParameterError(f"{name}[{i}]", x, "a signal not already in the list")
        out.append(x)
    return tuple(out)


@dataclass(frozen=True)
class LogConfig:
    """What the log keeps: ``signals`` (names of LOG_SIGNAL_NAMES; empty = every signal) and
    ``every`` (decimation: one row per ``every`` samples; None = ``timing.log_every``, the
    same setting under its older name).  The signal files of ``qbilateral simulate`` hold
    ``t`` and the chosen signals; metrics and figures always see every signal."""

    signals: tuple = _opt((), _signal_names)
    every: int | None = _opt(None, _optional(_int_ge(1)))

    @property
    def columns(self) -> tuple:
        """The written columns: t first, then the chosen signals (all when none chosen)."""
        chosen = self.signals or LOG_SIGNAL_NAMES
        return ("t", *(c for c in chosen if c != "t"))


@dataclass(frozen=True)
class ScenarioConfig:
    """One simulated experiment (docs/scenario-schema.md); every section has defaults."""

    meta: MetaConfig = _section(MetaConfig)
    timing: TimingConfig = _section(TimingConfig)
    controller: ControllerConfig = _section(ControllerConfig)
    plant: PlantConfig = _section(PlantConfig)
    actuator: ActuatorConfig = _section(ActuatorConfig)
    encoder: EncoderConfig = _section(EncoderConfig)
    accelerometer: AccelerometerConfig = _section(AccelerometerConfig)
    feedforward: FeedforwardConfig = _section(FeedforwardConfig)
    operator: OperatorConfig = _section(OperatorConfig)
    environment: EnvironmentConfig = _section(EnvironmentConfig)
    link: LinkConfig = _section(LinkConfig)
    evaluation: EvaluationConfig = _section(EvaluationConfig)
    noise: NoiseConfig = _section(NoiseConfig)
    log: LogConfig = _section(LogConfig)

    def __post_init__(self):
        self._merge_log_every()
        try:
            _validate(self, "")
        except ParameterError as exc:  # the decimation was given as log.every: name that key
            if exc.name == "timing.log_every" and self.log.every is not None:
                raise ParameterError("log.every", exc.value, exc.valid) from None
            raise
        self._check_device_integrator()
        self._check_friction_stiffness()

    def _merge_log_every(self):
        """log.every and timing.log_every are one setting: log.every, when given, becomes
        timing.log_every (which the core and the budgets read); both given must agree
        (timing.log_every = 1 is its default and yields)."""
        if not isinstance(self.log, LogConfig) or not isinstance(self.timing, TimingConfig):
            return  # _validate names the bad section
        _validate(self.log, "log")
        every = self.log.every
        if every is None or every == self.timing.log_every:
            return
        if self.timing.log_every != 1:
            raise ParameterError(
                "log.every", every, f"equal to timing.log_every ({self.timing.log_every}), or timing.log_every left out: they are one setting"
            )
        object.__setattr__(self, "timing", dataclasses.replace(self.timing, log_every=every))

    def _check_device_integrator(self):
        """A two-inertia or lti side runs only on the adaptive integrator (the fixed-step
        paths are written for the rigid rotor: refuse rather than run another model)."""
        for side in ("master", "slave"):
            dev = getattr(self.plant, side)
            if isinstance(dev, RotorConfig):
                continue
            if self.timing.integrator != "adaptive":
                raise ParameterError(
                    "timing.integrator", self.timing.integrator,
                    f"'adaptive' (plant.{side}.model = {dev.model!r}: the fixed-step integrators run only rigid rotors)",
                )
            if self.accelerometer.gravity:
                raise ParameterError(
                    "accelerometer.gravity", True,
                    f"false (plant.{side}.model = {dev.model!r}: the gravity term is modelled for rigid rotors only)",
                )

    def _check_friction_stiffness(self):
        """Near standstill the smooth Coulomb term tau_c tanh(om / v_c) is a damper of slope
        tau_c / v_c (the "linear_saturated" model: exactly that slope in its band |om| < v_c,
        so the same check applies to both friction models); with the rotor's inertia it is a
        mode of rate lambda = tau_c / (v_c J).
        A fixed-step integrator needs lambda h inside its stability interval on the real
        axis (RK4: 2.785, explicit Euler: 2); beyond it the simulated rotor chatters at rest.
        Keep a margin: lambda h < 2.5 (RK4) or < 1.8 (semi-implicit Euler)."""
        if self.timing.integrator == "adaptive":  # its error control sizes the steps
            return
        h = self.timing.ts / self.timing.substeps
        limit = 2.5 if self.timing.integrator == "rk4" else 1.8
        for side in ("master", "slave"):
            rotor = getattr(self.plant, side)
            if rotor.coulomb <= 0:
                continue
            inertia = rotor.inertia + (self.operator.inertia if side == "master" else 0.0)
            rate_h = rotor.coulomb / (rotor.coulomb_velocity * inertia) * h
            if not rate_h < limit:
                v_min = rotor.coulomb * h / (limit * inertia)
                raise ParameterError(
                    f"plant.{side}.coulomb_velocity",
                    rotor.coulomb_velocity,
                    f"> {v_min:.3g} rad/s, so that the friction's slope keeps the {self.timing.integrator} "
                    f"sub-step stable (tau_c h / (v_c J) = {rate_h:.3g}, limit {limit}); or use more timing.substeps",
                )

    @classmethod
    def from_dict(cls, d: dict, base_dir=None) -> "ScenarioConfig":
        """Build and validate from a nested dict; relative file names resolve in base_dir."""
        return _from_dict(cls, d, "", base_dir)

    def replace(self, **sections) -> "ScenarioConfig":
        """A copy with whole sections or dotted keys replaced:
        ``cfg.replace(**{"environment.stiffness": 1e3, "timing": TimingConfig(duration=1)})``."""
        cfg = self
        for key, value in sections.items():
            if key in ("log.every", "timing.log_every") and (key == "log.every" or cfg.log.every is not None):
                # one setting under two names: both change together (else they would disagree)
                every = 1 if value is None else value
                cfg = dataclasses.replace(
                    cfg, timing=dataclasses.replace(cfg.timing, log_every=every), log=dataclasses.replace(cfg.log, every=value)
                )
                continue
            *path, last = key.split(".")
            cfg = _replace_path(cfg, path, last, value)
        return cfg


def _replace_path(obj, path, last, value):
    if not path:
        if last not in {f.name for f in dataclasses.fields(obj)}:
            raise ParameterError(last, value, "a known key")
        return dataclasses.replace(obj, **{last: value})
    head, *rest = path
    return dataclasses.replace(obj, **{head: _replace_path(getattr(obj, head), rest, last, value)})


def load_scenario(path) -> ScenarioConfig:
    """Read a scenario TOML file (relative CSV names resolve next to it): a regular file of
    at most 1 MiB (:func:`qbilateral._io.read_input_file`), valid TOML, valid values."""
    from .._io import read_input_file

    text = read_input_file(path, "scenario")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError("scenario", str(path), f"valid TOML ({exc})") from None
    return ScenarioConfig.from_dict(data, base_dir=Path(path).parent)
