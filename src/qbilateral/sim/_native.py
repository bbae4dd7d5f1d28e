"""ctypes binding of the C core ``libqbcore`` (csrc/, see docs/sim.md).

The library is looked up, in order, at ``$QBILATERAL_NATIVE_LIB`` and at
``<package>/_native/libqbcore.so`` (where ``pip install`` puts it).  The structures below
mirror ``csrc/include/qbilateral/*.h`` field by field; :func:`lib` checks their sizes
against the library's own ``sizeof`` (``qb_sim_abi``) so that a header change that is not
mirrored here fails loudly instead of passing garbage.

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
]

QB_OK, QB_EINVAL, QB_EDIVERGED, QB_ESIZE, QB_ESTEPS = 0, -1, -2, -3, -4
#: sim.h QB_ODE_MAX_STEPS: the adaptive integrator's step budget per side and period
ODE_MAX_STEPS = 100000
SIGNAL = {"zero": 0, "sines": 1, "press": 2, "series": 3}
ENV = {"none": 0, "kelvin_voigt": 1, "hunt_crossley": 2}
INTEGRATOR = {"rk4": 0, "semi_implicit_euler": 1, "adaptive": 2}
MAX_SINES = 16
#: plant.h: largest state count of a plant block, and the counters of qb_sim_run_stats.
PLANT_MAX_STATES = 12
N_STATS = 8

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
    ]


_ABI_ORDER = (
    SimParams,
    RotorParams,
    ActuatorParams,
    EncoderParams,
    AccelParams,
    SignalParams,
    OperatorParams,
    EnvParams,
    ChannelParams,
    ControllerParams,
    PlantParams,
)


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
        L.qb_ss_filter.argtypes = [c_int, c_int, c_int, _P, _P, _P, _P, _P, c_int, _P, _P, c_int64]
        L.qb_ss_filter.restype = c_int
    except AttributeError as exc:
        raise NativeLibraryError(f"{path} is not a qbilateral core with the simulator: {exc}") from None
    sizes = (c_int64 * len(_ABI_ORDER))()
    n = L.qb_sim_abi(sizes, len(_ABI_ORDER))
    mine = [ctypes.sizeof(t) for t in _ABI_ORDER]
    if n != len(_ABI_ORDER) or list(sizes) != mine:
        raise NativeLibraryError(
            f"{path} does not match this package's structure layout "
            f"(library sizeof {list(sizes)[:n]}, Python {mine}); rebuild the core"
        )
    return L


@functools.lru_cache(maxsize=1)
def signal_names() -> tuple:
    """Names of the logged signals, in the core's column order."""
    L = lib()
    names = []
    i = 0
    while (name := L.qb_sim_signal_name(i)) is not None:
        names.append(name.decode())
        i += 1
    return tuple(names)
