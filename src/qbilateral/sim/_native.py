"""ctypes binding of the C core ``libqbcore`` (csrc/, see docs/sim.md).

The library is looked up, in order, at ``$QBILATERAL_NATIVE_LIB`` and at
``<package>/_native/libqbcore.so`` (where ``pip install`` puts it).  The structures below
mirror ``csrc/include/qbilateral/*.h`` field by field; :func:`lib` checks every field's
offset and size against the library's own description (``qb_sim_abi_field``, csrc/src/
sim_abi.c: ``offsetof`` and ``sizeof`` from the headers), the enum values and limits
(``qb_sim_abi_const``) and the logged signals' names, so that a header change that is not
mirrored here fails loudly, naming the struct and field, instead of passing garbage
(:func:`check_mirror`).

ctypes releases the GIL during every foreign call, so runs in threads proceed in parallel.
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
from ctypes import POINTER, c_char_p, c_double, c_int, c_int64, c_uint64, c_void_p
from pathlib import Path

__all__ = [
    "NativeLibraryError",
    "lib",
    "library_path",
    "SimParams",
    "SignalParams",
    "signal_names",
    "QB_OK",
    "QB_EINVAL",
    "QB_EDIVERGED",
    "QB_ESIZE",
    "QB_ESTEPS",
    "ODE_MAX_STEPS",
    "SIGNAL",
    "ENV",
    "INTEGRATOR",
    "MAX_SINES",
    "PLANT_MAX_STATES",
    "N_STATS",
    "PlantParams",
    "FRICTION",
    "MIRRORS",
    "check_mirror",
    "mirrored_constants",
    "library_description",
    "applied_output_matrices",
]

QB_OK, QB_EINVAL, QB_EDIVERGED, QB_ESIZE, QB_ESTEPS = 0, -1, -2, -3, -4
#: sim.h QB_ODE_MAX_STEPS: the adaptive integrator's step budget per side and period
ODE_MAX_STEPS = 100000
SIGNAL = {"zero": 0, "sines": 1, "press": 2, "series": 3}
ENV = {"none": 0, "kelvin_voigt": 1, "hunt_crossley": 2}
INTEGRATOR = {"rk4": 0, "semi_implicit_euler": 1, "adaptive": 2}
FRICTION = {"tanh": 0, "linear_saturated": 1}  # QB_FRICTION_* (rotor.h)
MAX_SINES = 16
#: plant.h: largest state count of a plant block, and the counters of qb_sim_run_stats.
PLANT_MAX_STATES = 12
N_STATS = 14

_P = POINTER(c_double)


class NativeLibraryError(ImportError):
    """The C core could not be found or does not match this Python package."""


class RotorParams(ctypes.Structure):
    _fields_ = [
        ("inertia", c_double),
        ("damping", c_double),
        ("coulomb", c_double),
        ("coulomb_velocity", c_double),
        ("friction_model", c_int),  # QB_FRICTION_*: 0 tanh, 1 linear_saturated
    ]


class PlantParams(ctypes.Structure):
    """qb_plant_params (plant.h): one side's plant block; n = 0 is the rigid rotor of
    RotorParams.  Matrices row-major with stride n."""

    _fields_ = [
        ("n", c_int),
        ("A", c_double * (PLANT_MAX_STATES * PLANT_MAX_STATES)),
        ("B", c_double * (PLANT_MAX_STATES * 2)),
        ("C", c_double * (4 * PLANT_MAX_STATES)),
        ("D", c_double * 8),
        ("x0", c_double * PLANT_MAX_STATES),
        ("coulomb", c_double),
        ("coulomb_velocity", c_double),
        ("friction_model", c_int),
        ("friction_row", c_int),  # -1: no friction
        ("contact_inertia", c_double),  # set by the core (op.inertia on the master)
    ]


class ActuatorParams(ctypes.Structure):
    _fields_ = [("delay_samples", c_int), ("lag_cutoff", c_double), ("torque_limit", c_double)]


class EncoderParams(ctypes.Structure):
    _fields_ = [("q", c_double)]


class AccelParams(ctypes.Structure):
    _fields_ = [
        ("radius", c_double),
        ("noise_density_g", c_double),
        ("bias_g", c_double),
        ("bias_drift_g", c_double),
        ("bandwidth_hz", c_double),
        ("range_g", c_double),
        ("adc_bits", c_int),
        ("gravity", c_int),
        ("phi0", c_double),
        ("absent", c_int),  # 1: no accelerometer (config: enabled = false)
    ]


class SignalParams(ctypes.Structure):
    _fields_ = [
        ("type", c_int),
        ("n_sines", c_int),
        ("amplitude", c_double * MAX_SINES),
        ("omega", c_double * MAX_SINES),
        ("phase", c_double * MAX_SINES),
        ("offset", c_double),
        ("x0", c_double),
        ("x1", c_double),
        ("t_approach", c_double),
        ("t_hold", c_double),
        ("t_release", c_double),
        ("t_rest", c_double),
        ("series_t", _P),
        ("series_x", _P),
        ("series_n", c_int64),
    ]


class OperatorParams(ctypes.Structure):
    _fields_ = [
        ("stiffness", c_double),
        ("damping", c_double),
        ("inertia", c_double),
        ("damping_intended", c_double),
        ("motion", SignalParams),
        ("torque", SignalParams),
    ]


class EnvParams(ctypes.Structure):
    _fields_ = [
        ("type", c_int),
        ("no_pull", c_int),
        ("position", c_double),
        ("stiffness", c_double),
        ("damping", c_double),
        ("exponent", c_double),
    ]


class ChannelParams(ctypes.Structure):
    _fields_ = [("delay_samples", c_int), ("loss_probability", c_double)]


class ControllerParams(ctypes.Structure):
    _fields_ = [("n_states", c_int), ("n_in", c_int), ("A", _P), ("B", _P), ("C", _P), ("D", _P), ("L", _P)]


class SimParams(ctypes.Structure):
    _fields_ = [
        ("ts", c_double),
        ("n_samples", c_int64),
        ("substeps", c_int),
        ("integrator", c_int),
        ("log_every", c_int64),
        ("rotor", RotorParams * 2),
        ("theta0", c_double * 2),
        ("omega0", c_double * 2),
        ("actuator", ActuatorParams),
        ("encoder", EncoderParams),
        ("accel", AccelParams),
        ("ff_coulomb", c_double),
        ("ff_model", c_int),  # QB_FRICTION_* of the feed-forward's smooth_sign
        ("pd_cutoff", c_double),
        ("op", OperatorParams),
        ("env", EnvParams),
        ("link", ChannelParams),
        ("rfob_cutoff", c_double),
        ("nominal_inertia", c_double * 2),
        ("nominal_damping", c_double * 2),
        ("ctrl", ControllerParams),
        ("seed", c_uint64),
        ("rtol", c_double),  # adaptive integrator's tolerances
        ("atol", c_double),
        ("plant", PlantParams * 2),  # n = 0: the rigid rotor of rotor[i]
        ("log_mask", c_uint64),  # bit i: log signal i (QB_LOG_*); 0: every signal
    ]


#: The C typedef each ctypes mirror stands for (the structs of qb_sim_abi_field).
MIRRORS = {
    "qb_sim_params": SimParams,
    "qb_rotor_params": RotorParams,
    "qb_plant_params": PlantParams,
    "qb_actuator_params": ActuatorParams,
    "qb_encoder_params": EncoderParams,
    "qb_accel_params": AccelParams,
    "qb_signal_params": SignalParams,
    "qb_operator_params": OperatorParams,
    "qb_env_params": EnvParams,
    "qb_channel_params": ChannelParams,
    "qb_controller_params": ControllerParams,
}


class _AbiField(ctypes.Structure):
    """qb_abi_field (sim.h): one row of the library's field table."""

    _fields_ = [("struct_name", c_char_p), ("field", c_char_p), ("offset", c_int64), ("size", c_int64)]


class _AbiConst(ctypes.Structure):
    """qb_abi_const (sim.h): one named constant."""

    _fields_ = [("name", c_char_p), ("value", c_int64)]


def mirrored_constants() -> dict:
    """The C constants this module mirrors, by their header names (``QB_ENV_KELVIN_VOIGT``: 1)."""
    c = {"QB_OK": QB_OK, "QB_EINVAL": QB_EINVAL, "QB_EDIVERGED": QB_EDIVERGED, "QB_ESIZE": QB_ESIZE,
         "QB_ESTEPS": QB_ESTEPS, "QB_ODE_MAX_STEPS": ODE_MAX_STEPS, "QB_SIM_N_STATS": N_STATS,
         "QB_SIGNAL_MAX_SINES": MAX_SINES, "QB_PLANT_MAX_STATES": PLANT_MAX_STATES}  # fmt: skip
    for prefix, enum in (("INTEGRATOR", INTEGRATOR), ("SIGNAL", SIGNAL), ("ENV", ENV), ("FRICTION", FRICTION)):
        c.update({f"QB_{prefix}_{name.upper()}": value for name, value in enum.items()})
    c["QB_ENV_N_TYPES"] = len(ENV)  # every environment kind of the core is mirrored
    return c


def library_description(L) -> tuple:
    """The loaded core's own description: ({struct: {field or None: (offset, size)}},
    {constant: value}, signal names), from qb_sim_abi_field, qb_sim_abi_const and
    qb_sim_signal_name."""
    fields: dict = {}
    i = 0
    while (row := L.qb_sim_abi_field(i)):
        r = row.contents
        name = r.field.decode() if r.field is not None else None
        fields.setdefault(r.struct_name.decode(), {})[name] = (int(r.offset), int(r.size))
        i += 1
    consts = {}
    i = 0
    while (row := L.qb_sim_abi_const(i)):
        consts[row.contents.name.decode()] = int(row.contents.value)
        i += 1
    names = []
    while (name := L.qb_sim_signal_name(len(names))) is not None:
        names.append(name.decode())
    return fields, consts, tuple(names)


def check_mirror(fields: dict, consts: dict, names, mirrors: dict = MIRRORS, constants: dict | None = None,
                 signal_names_expected=None) -> None:  # fmt: skip
    """Compare a ctypes mirror with a core's description; raise on the first mismatches.

    Parameters
    ----------
    fields, consts, names
        The core's description (:func:`library_description`).
    mirrors : dict
        {C struct name: ctypes Structure}; every field of each, and every C field of each
        struct, must agree in offset and size [bytes], and the structs in sizeof.
    constants : dict, optional
        {C constant name: value} mirrored (default :func:`mirrored_constants`); each must be
        the core's, and every constant the core lists must be mirrored.
    signal_names_expected : sequence of str, optional
        The logged signals' names the package uses (default
        ``qbilateral.sim.config.LOG_SIGNAL_NAMES``), in the core's column order.

    Raises
    ------
    NativeLibraryError
        Naming each struct and field (or constant, or signal) that differs, and the values.
    """
    if constants is None:
        constants = mirrored_constants()
    if signal_names_expected is None:
        from .config import LOG_SIGNAL_NAMES as signal_names_expected
    bad = []
    for cname, cls in mirrors.items():
        table = fields.get(cname)
        if table is None:
            bad.append(f"struct {cname}: not described by the library")
            continue
        size = table.get(None, (0, None))[1]
        if size != ctypes.sizeof(cls):
            bad.append(f"struct {cname}: library sizeof {size}, Python {ctypes.sizeof(cls)}")
        mine = {f[0]: (getattr(cls, f[0]).offset, getattr(cls, f[0]).size) for f in cls._fields_}
        for fname, (off, sz) in mine.items():
            if fname not in table:
                bad.append(f"{cname}.{fname}: not a field of the library's struct (Python offset {off} size {sz})")
            elif table[fname] != (off, sz):
                lo, ls = table[fname]
                bad.append(f"{cname}.{fname}: library offset {lo} size {ls}, Python offset {off} size {sz}")
        for fname, (lo, ls) in table.items():
            if fname is not None and fname not in mine:
                bad.append(f"{cname}.{fname}: not mirrored in Python (library offset {lo} size {ls})")
    for k, v in constants.items():
        if consts.get(k) != v:
            bad.append(f"constant {k}: library {consts.get(k, 'absent')}, Python {v}")
    for k, v in consts.items():
        if k not in constants and k != "QB_LOG_N_SIGNALS":  # that one: the names below
            bad.append(f"constant {k} = {v}: not mirrored in Python")
    expected = tuple(signal_names_expected)
    if tuple(names) != expected or consts.get("QB_LOG_N_SIGNALS") != len(expected):
        diff = next((i for i, (a, b) in enumerate(zip(names, expected)) if a != b), min(len(names), len(expected)))
        bad.append(f"logged signals: library {len(names)} names, Python {len(expected)}; first difference at column "
                   f"{diff} (library {names[diff] if diff < len(names) else None!r}, Python "
                   f"{expected[diff] if diff < len(expected) else None!r})")  # fmt: skip
    if bad:
        more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
        raise NativeLibraryError("the C core does not match this package's mirror of it: " + "; ".join(bad[:5]) + more
                                 + "; rebuild the core (or reinstall the package)")  # fmt: skip


def applied_output_matrices(C, D) -> tuple:
    """The controller's output matrices as the C core's ``qb_ss`` block applies them.

    A design's controller is used as ``u = -C y`` (``qbilateral.design``: ``sign = "u = -C
    y"``); ``qb_ss`` (ss.h) applies no sign, so every caller that hands a design's ``C``,
    ``D`` to the core gives it ``-C``, ``-D``.  This is the one place that sign is applied
    (the simulator's parameters, ``qbilateral.sim.core``).

    Parameters
    ----------
    C, D : array_like
        The design's discrete output matrices (2 x n, 2 x m; torques in N m per input unit).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``-C``, ``-D`` as float64, row-major (C-contiguous).
    """
    import numpy as np

    return (np.ascontiguousarray(-np.asarray(C, dtype=np.float64)),
            np.ascontiguousarray(-np.asarray(D, dtype=np.float64)))  # fmt: skip


def library_path() -> Path:
    """Where the core is taken from (it need not exist)."""
    env = os.environ.get("QBILATERAL_NATIVE_LIB")
    if env:
        return Path(env)
    name = {"darwin": "libqbcore.dylib", "win32": "qbcore.dll"}.get(sys.platform, "libqbcore.so")
    return Path(__file__).resolve().parent.parent / "_native" / name


@functools.lru_cache(maxsize=1)
def lib() -> ctypes.CDLL:
    """The loaded core, prototypes declared and structure sizes checked (cached)."""
    path = library_path()
    if not path.is_file():
        raise NativeLibraryError(
            f"qbilateral's C core was not found at {path}. Install the package with "
            "`pip install .` (which builds it), or build it with "
            "`cmake -S . -B build/dev && cmake --build build/dev` and set "
            "QBILATERAL_NATIVE_LIB to the built libqbcore.so."
        )
    try:
        L = ctypes.CDLL(str(path))
    except OSError as exc:
        raise NativeLibraryError(f"qbilateral's C core at {path} could not be loaded: {exc}") from None
    try:
        L.qb_sim_workspace_len.argtypes = [POINTER(SimParams)]
        L.qb_sim_workspace_len.restype = c_int64
        L.qb_sim_n_rows.argtypes = [POINTER(SimParams)]
        L.qb_sim_n_rows.restype = c_int64
        L.qb_sim_n_logged.argtypes = [POINTER(SimParams)]
        L.qb_sim_n_logged.restype = c_int
        L.qb_sim_run.argtypes = [POINTER(SimParams), _P, c_int64, _P, c_int64, POINTER(c_int64)]
        L.qb_sim_run.restype = c_int
        L.qb_sim_run_counted.argtypes = [POINTER(SimParams), _P, c_int64, _P, c_int64, POINTER(c_int64),
                                         POINTER(c_int64)]
        L.qb_sim_run_counted.restype = c_int
        L.qb_sim_run_stats.argtypes = [POINTER(SimParams), _P, c_int64, _P, c_int64, POINTER(c_int64),
                                       POINTER(c_int64)]
        L.qb_sim_run_stats.restype = c_int
        # chunked runs (sim.h): the qb_sim lives in a caller-owned buffer of qb_sim_state_size()
        L.qb_sim_state_size.argtypes = []
        L.qb_sim_state_size.restype = c_int64
        L.qb_sim_init.argtypes = [c_void_p, POINTER(SimParams), _P, c_int64]
        L.qb_sim_init.restype = c_int
        L.qb_sim_run_chunk.argtypes = [c_void_p, _P, c_int64, POINTER(c_int64)]
        L.qb_sim_run_chunk.restype = c_int
        L.qb_sim_samples_done.argtypes = [c_void_p]
        L.qb_sim_samples_done.restype = c_int64
        L.qb_sim_stats.argtypes = [c_void_p, POINTER(c_int64)]
        L.qb_sim_stats.restype = None
        L.qb_sim_signal_name.argtypes = [c_int]
        L.qb_sim_signal_name.restype = c_char_p
        L.qb_sim_abi.argtypes = [POINTER(c_int64), c_int]
        L.qb_sim_abi.restype = c_int
        L.qb_sim_abi_field.argtypes = [c_int]
        L.qb_sim_abi_field.restype = POINTER(_AbiField)
        L.qb_sim_abi_const.argtypes = [c_int]
        L.qb_sim_abi_const.restype = POINTER(_AbiConst)
        L.qb_ss_filter.argtypes = [c_int, c_int, c_int, _P, _P, _P, _P, _P, c_int, _P, _P, c_int64]
        L.qb_ss_filter.restype = c_int
    except AttributeError as exc:
        raise NativeLibraryError(f"{path} is not a qbilateral core with the simulator: {exc}") from None
    try:
        check_mirror(*library_description(L))
    except NativeLibraryError as exc:
        raise NativeLibraryError(f"{path}: {exc}") from None
    return L


@functools.lru_cache(maxsize=1)
def signal_names() -> tuple:
    """Names of the logged signals, in the core's column order."""
    return library_description(lib())[2]
