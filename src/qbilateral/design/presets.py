"""The paper's controllers as named presets, and the one entry point :func:`design`.

===================  ==============  =======================================================
preset               paper methods   controller inputs (u = -C y)
===================  ==============  =======================================================
``4ch-dob``          1               ``th_m``, ``th_s`` (DOB/RFOB of (5)-(6), folded)
``2ch-miso``         2, 4            ``th_m - th_s``                  ((35)-(39))
``2ch-mimo``         3, 5            ``th_m``, ``th_s``                ((21)-(33))
``2ch-miso-divided`` 6               ``acc_m - acc_s``, ``th_m - th_s`` ((62)-(66))
``2ch-mimo-divided`` 7               ``acc_m``, ``acc_s``, ``th_m``, ``th_s`` ((51)-(61))
===================  ==============  =======================================================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from .._errors import ParameterError, check_int_range, check_quantity

if TYPE_CHECKING:  # annotations only; the functions import what they use (flint, numpy) when run
    from ._qs import RationalMatrix

    from .plants import Actuator
    from .result import ControllerDesign

__all__ = ["PRESETS", "PAPER_METHODS", "REALIZATIONS", "DesignParameters", "design", "custom_design", "preset_inputs", "formulation_plants", "scaled_input_names"]

#: Discrete realizations of the controller.
REALIZATIONS = ("balanced", "dob")

#: preset name -> (formulation, controller inputs, paper methods)
PRESETS = {
    "4ch-dob": ("4ch", ("th_m", "th_s"), (1,)),
    "2ch-miso": ("miso", ("th_m - th_s",), (2, 4)),
    "2ch-mimo": ("mimo", ("th_m", "th_s"), (3, 5)),
    "2ch-miso-divided": ("miso-divided", ("acc_m - acc_s", "th_m - th_s"), (6,)),
    "2ch-mimo-divided": ("mimo-divided", ("acc_m", "acc_s", "th_m", "th_s"), (7,)),
}

#: paper method number -> preset
PAPER_METHODS = {m: name for name, (_, _, methods) in PRESETS.items() for m in methods}

#: Largest Q' order n per formulation.  The exact synthesis and minimal realization cost
#: grows steeply with n and with the digits of the parameters.  With sympy's domains (before
#: python-flint), on the development VM with 17-significant-digit parameters (the worst a
#: float can type), k = 1: miso n = 8: 0.8 s, mimo n = 8: 2.2 s, miso-divided n = 4: 21 s
#: (n = 5: 62 s, n = 8: 343 s), mimo-divided n = 3: 4.5 s (n = 4: 37 s, n = 8 at the paper's
#: values: 195 s); these limits kept every preset design under about half a minute.  On
#: python-flint (same VM, loaded, without the sampled-loop check): miso n = 8: 0.5 s, mimo
#: n = 8: 0.06 s, miso-divided n = 4: 0.5 s (n = 5: 0.9 s, n = 8: 2.1 s), mimo-divided
#: n = 3: 0.2 s (n = 4: 0.6 s, n = 8 at the paper's values: 1.5 s): the limits could be 8
#: for every formulation now; they are kept as documented until that is decided.
Q_ORDER_MAX = {"miso": 8, "mimo": 8, "miso-divided": 4, "mimo-divided": 3}
Q_ORDER_MIN = 2

#: DesignParameters field -> quantity kind (qbilateral._errors.QUANTITIES): the bounds.
FIELD_KINDS = {
    "Jm": "inertia", "Js": "inertia", "Bm": "damping", "Bs": "damping",
    "wc": "frequency", "wc12": "frequency", "wc21": "frequency", "w1": "frequency", "w2": "frequency",
    "kp": "gain_kp", "kd": "gain_kd", "kf": "gain_kf",
    "w_dob": "frequency", "w_rfob": "frequency", "g_pd": "frequency",
    "ts": "sample_time", "prewarp": "frequency", "tau_max": "torque",
    "position_scale": "scale", "force_scale": "scale",
}  # fmt: skip
#: fields that may be None (None: the default rule of the field's docstring)
_OPTIONAL = ("wc12", "wc21", "ts", "prewarp")


def preset_inputs(preset: str) -> tuple:
    """Controller input names of a preset."""
    return PRESETS[_check_preset(preset)][1]


def _check_preset(preset: str) -> str:
    if preset not in PRESETS:
        raise ParameterError("preset", preset, f"one of {', '.join(PRESETS)}")
    return preset


@dataclass(frozen=True)
class DesignParameters:
    """Every design parameter, SI units, with the paper's values as defaults.

    Attributes
    ----------
    Jm, Js : nominal inertias [kg m^2] (paper 5.10e-5).
    Bm, Bs : nominal viscous friction [N m s/rad] (paper 1.77e-4).
    wc : cutoff of Q' [rad/s] for the non-divided 2ch presets (paper 700).
    wc12, wc21 : separate cutoffs of Q'12 and Q'21 [rad/s]; default ``wc``.
    w1, w2 : cutoffs of Q1 and Q2 for the divided plant [rad/s] (paper 700, 300); w2 < w1.
    q_family : ``"butterworth"`` (paper) or ``"binomial"``.
    q_order : order n of the Q' denominator (paper 3), in [2, 8]; :func:`design` allows at
        most :data:`Q_ORDER_MAX` per formulation (8 for miso and mimo, 4 for miso-divided,
        3 for mimo-divided: the cost of the exact design).
    q_zero_multiplicity : multiplicity k of the zero of 1 - Q' at s = 0 (paper 2), in [1, n-1].

    Every number is range-checked on construction (bounds in
    :data:`qbilateral._errors.QUANTITIES`: inertias [1e-12, 1e6] kg m^2, damping 0 or
    [1e-12, 1e6] N m s/rad, frequencies [1e-6, 1e9] rad/s, ts [1e-9, 1] s, ...); booleans
    and numeric strings are refused, and every value is stored as a float.
    kp, kd, kf, w_dob, w_rfob, g_pd : gains of the 4ch baseline, see FourChannelGains.
    ts : sample time [s] (paper 200e-6); ``None`` for no discretization.
    discretize : ``"tustin"`` or ``"zoh"``.
    prewarp : Tustin prewarp frequency [rad/s] or ``None``.
    realization : ``"balanced"`` (default: balanced minimal realization of C) or ``"dob"``
        (the DOB-form realization of :mod:`qbilateral.design.dobform`, 2ch presets only;
        it changes the discrete controller's states, not its transfer function).
    tau_max : torque limit of each actuator [N m] (2.23: the SGMJV-02A servomotor's
        instantaneous maximum torque, the paper's actuators).  Not used by the synthesis; it
        is the default of the deployed safety layer's clamp (exported module, qbilateral-rt).
    position_scale, force_scale : alpha and beta of scaled bilateral control [unitless]
        (1: the paper's unscaled control), in [1e-6, 1e6]: the design drives
        ``th_m - alpha th_s`` and ``tau_reac_m + beta tau_reac_s`` to 0
        (docs/design-for-devices.md, "Scaling").
    """

    Jm: float = 5.10e-5
    Bm: float = 1.77e-4
    Js: float = 5.10e-5
    Bs: float = 1.77e-4
    wc: float = 700.0
    wc12: float | None = None
    wc21: float | None = None
    w1: float = 700.0
    w2: float = 300.0
    q_family: str = "butterworth"
    q_order: int = 3
    q_zero_multiplicity: int = 2
    kp: float = 7000.0
    kd: float = 300.0
    kf: float = 5000.0
    w_dob: float = 700.0
    w_rfob: float = 700.0
    g_pd: float = 2000.0
    ts: float | None = 200e-6
    discretize: str = "tustin"
    prewarp: float | None = None
    realization: str = "balanced"
    tau_max: float = 2.23
    position_scale: float = 1.0
    force_scale: float = 1.0

    def __post_init__(self):
        from .qfilters import FAMILIES
        from .realization import DISCRETIZATION_METHODS

        for name, kind in FIELD_KINDS.items():
            value = getattr(self, name)
            if value is None and name in _OPTIONAL:
                continue
            object.__setattr__(self, name, check_quantity(name, value, kind))
        for name, options in (("q_family", FAMILIES), ("realization", REALIZATIONS), ("discretize", DISCRETIZATION_METHODS)):
            value = getattr(self, name)
            if not isinstance(value, str) or value not in options:
                raise ParameterError(name, value, f"one of {', '.join(options)}")
        n = check_int_range("q_order", self.q_order, Q_ORDER_MIN, max(Q_ORDER_MAX.values()))
        k = check_int_range("q_zero_multiplicity", self.q_zero_multiplicity, 1, n - 1)
        object.__setattr__(self, "q_order", n)
        object.__setattr__(self, "q_zero_multiplicity", k)

    def check_q_order(self, formulation: str) -> None:
        """Refuse a Q' order above :data:`Q_ORDER_MAX` for ``formulation`` (before any algebra)."""
        hi = Q_ORDER_MAX.get(formulation)
        if hi is not None and self.q_order > hi:
            raise ParameterError(
                "q_order", self.q_order, f"an integer in [{Q_ORDER_MIN}, {hi}] for the {formulation} formulation (the exact design's cost)"
            )

    @property
    def master(self) -> Actuator:
        from .plants import Actuator

        return Actuator(self.Jm, self.Bm, "m")

    @property
    def slave(self) -> Actuator:
        from .plants import Actuator

        return Actuator(self.Js, self.Bs, "s")

    def cutoffs(self, formulation: str) -> dict:
        """The frequencies [rad/s] a formulation uses, by parameter name."""
        if formulation == "4ch":
            return {"w_dob": self.w_dob, "w_rfob": self.w_rfob, "g_pd": self.g_pd}
        if formulation.endswith("divided"):
            return {"w1": self.w1, "w2": self.w2}
        if self.wc12 is None and self.wc21 is None:
            return {"wc": self.wc}
        return {"wc12": self.wc if self.wc12 is None else self.wc12, "wc21": self.wc if self.wc21 is None else self.wc21}

    def as_dict(self, formulation: str | None = None) -> dict:
        """The parameters as a dict; with ``formulation``, only those that design uses."""
        full = dataclasses.asdict(self)
        if formulation is None:
            return full
        keep = ["Jm", "Bm", "Js", "Bs"]
        if formulation == "4ch":
            keep += ["kp", "kd", "kf", "w_dob", "w_rfob", "g_pd"]
        else:
            keep += list(self.cutoffs(formulation)) + ["q_family", "q_order", "q_zero_multiplicity"]
        keep += ["ts", "discretize", "prewarp", "realization", "tau_max", "position_scale", "force_scale"]
        return {k: full[k] for k in keep}

    @property
    def scaled(self) -> bool:
        return self.position_scale != 1.0 or self.force_scale != 1.0


def _q(p: DesignParameters, cutoff: float, name: str):
    from .qfilters import lowpass

    return lowpass(cutoff, p.q_order, p.q_zero_multiplicity, p.q_family, name)


def formulation_plants(device, formulation: str) -> tuple:
    """The nominal plant matrices a formulation designs for: ``(P,)`` for miso/mimo
    ((35), (21)) and ``(P1, P2)`` for the divided plant ((64)-(65), (55)-(56)), from any
    device (:class:`qbilateral.device.Device`); the divided plant refuses a device whose
    accelerometer is not at its encoder's point, saying why."""
    if formulation == "miso":
        return (device.plant_miso(),)
    if formulation == "mimo":
        return (device.plant_mimo(),)
    if formulation == "miso-divided":
        return device.divided_plant_miso()
    if formulation == "mimo-divided":
        return device.divided_plant_mimo()
    raise ParameterError("formulation", formulation, "one of miso, mimo, miso-divided, mimo-divided")


def _synthesize(formulation: str, p: DesignParameters, device, inputs):
    """The exact controller of a preset: in the virtual coordinates of the scaling (below)
    when ``p`` is scaled, then brought back to the physical signals."""
    from . import _rational as R
    from .fourchannel import FourChannelGains, four_channel_controller
    from .plants import Actuator
    from .qfilters import offdiagonal_q
    from .synthesis import divided_q_controllers, q_controller

    alpha, beta = R.exact(p.position_scale, "position_scale"), R.exact(p.force_scale, "force_scale")
    ratio = alpha / beta
    if formulation == "4ch":
        m, s = device.actuators()
        if p.scaled:  # the virtual slave P_s' = (alpha/beta) P_s is the rigid rotor (J/r, B/r)
            r = float(ratio)
            s = Actuator(s.inertia / r, s.damping / r, "s (scaled)")
        gains = FourChannelGains(p.kp, p.kd, p.kf, p.w_dob, p.w_rfob, p.g_pd)
        C = four_channel_controller(m, s, gains)
        return _physical(C, inputs, alpha, beta), {"C": _physical(C, inputs, alpha, beta)}, {}
    plants = tuple(_virtual_plant(P, ratio) if i == 0 else P for i, P in enumerate(formulation_plants(device, formulation)))
    if p.scaled and formulation.startswith("mimo"):
        _check_matched_virtual_sides(plants[0], p)
    if formulation in ("miso", "mimo"):
        c = p.cutoffs(formulation)
        names = ("wc", "wc") if "wc" in c else ("wc12", "wc21")
        Q = offdiagonal_q(_q(p, c[names[0]], names[0]), _q(p, c[names[1]], names[1]))
        C = _physical(q_controller(plants[0], Q), inputs, alpha, beta)
        return C, {"C": C}, {"Q": Q}
    if not p.w2 < p.w1:
        raise ParameterError("w2", p.w2, f"< w1 (= {p.w1:g} rad/s) for the divided plant")
    Q1 = offdiagonal_q(_q(p, p.w1, "w1"), _q(p, p.w1, "w1"))
    Q2 = offdiagonal_q(_q(p, p.w2, "w2"), _q(p, p.w2, "w2"))
    C1, C2 = divided_q_controllers(*plants, Q1, Q2)
    k1 = C1.shape[1]
    C1, C2 = _physical(C1, inputs[:k1], alpha, beta), _physical(C2, inputs[k1:], alpha, beta)
    return R.hstack(C1, C2), {"C1": C1, "C2": C2}, {"Q1": Q1, "Q2": Q2}


# Scaled bilateral control (docs/design-for-devices.md, "Scaling").  The targets
# th_m - alpha th_s -> 0 and d_m + beta d_s -> 0 are the unscaled ones for a virtual slave
# with th_s' = alpha th_s, d_s' = beta d_s and u_s' = beta u_s: from th_s = P_s (u_s - d_s),
# th_s' = (alpha/beta) P_s (u_s' - d_s'), so the virtual slave is P_s' = (alpha/beta) P_s
# (its every output per torque; accelerations alike) and the paper's synthesis applies to it
# unchanged.  The physical controller takes the slave's measurements times alpha
# (th_s' = alpha th_s) and commands u_s = u_s' / beta: C = diag(1, 1/beta) C' diag(a_i),
# with a_i = alpha on a slave-only input and 1 on the master's; a MISO input is the virtual
# difference itself, th_m - alpha th_s, named so (:func:`scaled_input_names`).


def _check_matched_virtual_sides(P: RationalMatrix, p: DesignParameters) -> None:
    """The MIMO choice Q11 = Q22 = 0 ((31), (59)) reflects forces but does not feed the
    position difference back: th_m - th_s' from d_m is -P_m + Q' P_s', which vanishes at DC
    only when the virtual sides are alike, P_s' = (alpha/beta) P_s = P_m.  A scaled MIMO
    design promises th_m - alpha th_s -> 0, so the scales must match the sides."""
    from . import _rational as R

    Pm, Ps = P.to_list()[0][0], P.to_list()[1][1]
    if Pm != Ps:
        ratio = Pm / (Ps * R.FIELD(R.exact(p.force_scale) / R.exact(p.position_scale)))
        const = R.relative_degree(ratio) == 0 and len(R.numer_denom_coeffs(ratio)[1]) == 1 and len(R.numer_denom_coeffs(ratio)[0]) == 1
        hint = f"alpha/beta = P_m/P_s = {float(R.dc_value(ratio)):.6g} for this device, " if const else ""
        raise ParameterError(
            "position_scale/force_scale", f"{p.position_scale:g}/{p.force_scale:g}",
            f"scales with (alpha/beta) P_s = P_m for the MIMO presets ({hint}the MIMO Q11 = Q22 = 0 tracks the position "
            "only with alike virtual sides); the MISO presets take any scales",
        )


def _virtual_plant(P: RationalMatrix, ratio) -> RationalMatrix:
    """``P`` (or ``P1``) with the slave's column (the second) times ``alpha/beta``."""
    from . import _rational as R

    if ratio == 1:
        return P
    rows = [[e * R.FIELD(ratio) if j == 1 else e for j, e in enumerate(row)] for row in P.to_list()]
    return R.matrix(rows)


def _physical(C: RationalMatrix, inputs, alpha, beta) -> RationalMatrix:
    """The controller of the virtual coordinates in the physical signals."""
    from . import _rational as R

    if alpha == 1 and beta == 1:
        return C
    col = [alpha if name.strip() in ("th_s", "acc_s") else 1 for name in inputs]
    rows = [[e * R.FIELD(col[j]) * (R.FIELD(1) / R.FIELD(beta) if i == 1 else R.FIELD(1)) for j, e in enumerate(row)] for i, row in enumerate(C.to_list())]
    return R.matrix(rows)


def scaled_input_names(inputs, position_scale: float = 1.0) -> tuple:
    """A preset's controller inputs with the position scale: a difference ``X_m - X_s``
    becomes ``X_m - alpha X_s`` (``"th_m - 0.5 th_s"``); alpha = 1 leaves them as they are.

    Examples
    --------
    >>> scaled_input_names(("acc_m - acc_s", "th_m - th_s"), 0.5)
    ('acc_m - 0.5 acc_s', 'th_m - 0.5 th_s')
    """
    if position_scale == 1.0:
        return tuple(inputs)
    out = []
    for name in inputs:
        parts = name.split(" - ")
        out.append(f"{parts[0]} - {float(position_scale)!r} {parts[1]}" if len(parts) == 2 else name)
    return tuple(out)


def _nominal_device(formulation: str, p: DesignParameters, device, overrides):
    """``(parameters, device)``: the nominal device of a design (rigid sides from Jm, Bm,
    Js, Bs when ``device`` is None) and the parameters with a rigid device's values as
    Jm, Bm, Js, Bs, so that both say the same."""
    from ..device import Device

    if device is None:
        return p, _rigid_default(p)
    if not isinstance(device, Device):
        raise ParameterError("device", type(device).__name__, "a qbilateral.device.Device (qbilateral.device.load_device(path) reads a device file)")
    given = [k for k in ("Jm", "Bm", "Js", "Bs") if k in overrides]
    if given:
        raise ParameterError(given[0], overrides[given[0]], "not given with a device (the device file holds the nominal plant; Jm, Bm, Js, Bs are the shorthand for rigid sides)")
    if formulation == "4ch" and not device.is_rigid:
        models = "/".join(side.model for side in device.sides())
        raise ParameterError(
            "device", f"{models} sides",
            "rigid sides for 4ch-dob: its DOB and RFOB assume the rigid nominal model J th'' + B th' = tau - d "
            "(analyze a 4ch design on this device as its true plant instead: analyze --true-device)",
        )
    rigid = {}
    for tag, side in zip("ms", device.sides()):
        if side.model == "rigid":
            rigid[f"J{tag}"], rigid[f"B{tag}"] = side.inertia, side.damping
    return dataclasses.replace(p, **rigid), device


def _parameters(formulation: str, methods, p: DesignParameters, device, keys=None) -> dict:
    """The design document's parameters: ``p.as_dict(formulation)`` (or ``keys`` of it),
    without the J, B of sides that are not rigid, and the device when one was given or a side is not rigid."""
    full = p.as_dict(formulation)
    if keys is not None:
        full = {k: v for k, v in full.items() if k in keys}
    for tag, side in zip("ms", device.sides()):
        if side.model != "rigid":
            full.pop(f"J{tag}", None), full.pop(f"B{tag}", None)
    out = {"formulation": formulation, "paper_methods": list(methods), **full}
    if not device.is_rigid or device != _rigid_default(p):
        out["device"] = device.as_dict()
    return out


def _rigid_default(p: DesignParameters):
    from ..device import Device

    return Device.rigid(p.master, p.slave)


def _required_relative_degree(formulation: str, plants) -> int:
    """The relative degree Q' needs for a proper controller: C's elements are sums of
    products of ``(I - Q)^-1 Q`` (relative degree >= that of Q') with P^+ (or P1^+ and
    P1^+ P2^+ for the divided plant), so Q' must have at least minus the smallest relative
    degree of those matrices' elements (sufficient; exact cancellations can only help)."""
    from . import _rational as R

    mats = [R.pseudo_inverse(plants[0], "P")]
    if len(plants) == 2:
        mats.append(mats[0] * R.pseudo_inverse(plants[1], "P2"))
    need = 0
    for M in mats:
        for row in M.to_list():
            for e in row:
                r = R.relative_degree(e)
                if r is not None:
                    need = max(need, -r)
    return need


def _order_advice(formulation: str, p: DesignParameters, plants) -> str:
    """What to change when the preset's Q' is too short for the plant: the smallest order
    keeping the zero multiplicity, and the smallest order of all."""
    need = _required_relative_degree(formulation, plants)
    k, hi = p.q_zero_multiplicity, Q_ORDER_MAX.get(formulation, max(Q_ORDER_MAX.values()))
    keep_k = max(k + need - 1, k + 1, Q_ORDER_MIN)
    smallest = max(need, Q_ORDER_MIN)  # with q_zero_multiplicity = 1
    text = f"the plant needs Q' of relative degree >= {need} (Q' has n - k + 1 = {p.q_order - k + 1}): "
    options = []
    if keep_k <= hi:
        options.append(f"q_order = {keep_k} with q_zero_multiplicity = {k}")
    if smallest <= hi and (smallest, 1) != (keep_k, k):
        options.append(f"q_order = {smallest} with q_zero_multiplicity = 1 (1 - Q' then has only a simple zero at s = 0)")
    if not options:
        return text + f"no order within the limit {hi} of the {formulation} formulation gives it (the exact design's cost); use a custom Q (--q-file)"
    return text + " or ".join(options)


def design(
    preset: str, params: DesignParameters | None = None, *, device=None, check_discrete_loop: bool = True, **overrides
) -> ControllerDesign:
    """Design a preset controller exactly, realize it minimally, discretize it.

    Parameters
    ----------
    preset : str
        One of :data:`PRESETS`.
    params : DesignParameters, optional
        Defaults to the paper's values; keyword ``overrides`` replace single fields.
    device : qbilateral.device.Device, optional
        The nominal plant (any sides: rigid, two-inertia, lti; docs/device-schema.md)
        instead of the rigid ``Jm, Bm, Js, Bs``.  The 4ch baseline needs rigid sides; the
        divided presets need each side's accelerometer at its encoder's point.
    check_discrete_loop : bool
        Reject a sample time at which the discretized loop with the nominal plant is unstable.

    Examples
    --------
    >>> d = design("2ch-miso")
    >>> d.inputs, d.order
    (('th_m - th_s',), 2)
    >>> d.sympy_matrix()[0, 0]
    147*(s + 350)*(17*s + 59)/(100*s*(s + 1400))
    """
    import numpy as np

    formulation, inputs, methods = PRESETS[_check_preset(preset)]
    p = _replace(params, overrides)
    p, device = _nominal_device(formulation, p, device, overrides)
    p.check_q_order(formulation)
    cut = p.cutoffs(formulation)
    if p.ts is not None:
        nyq = np.pi / p.ts
        for name, w in cut.items():
            if not w < nyq:
                raise ParameterError(name, w, f"< pi/ts = {nyq:.6g} rad/s (Nyquist at ts = {p.ts:g} s)")
    inputs = scaled_input_names(inputs, p.position_scale)
    C, parts, design_q = _synthesize(formulation, p, device, inputs)
    parameters = _parameters(formulation, methods, p, device)
    return _realize(preset, parameters, tuple(inputs), C, parts, design_q, p, max(cut.values()), check_discrete_loop, device)


def _replace(params, overrides) -> DesignParameters:
    """``params`` (default: the paper's) with ``overrides``; an unknown name is a ParameterError."""
    base = params or DesignParameters()
    unknown = sorted(k for k in overrides if k not in DesignParameters.__dataclass_fields__)
    if unknown:
        raise ParameterError(unknown[0], overrides[unknown[0]], f"a design parameter ({', '.join(DesignParameters.__dataclass_fields__)})")
    return dataclasses.replace(base, **overrides)


def _realize(name, parameters, inputs, C, parts, design_q, p: DesignParameters, w_ref, check_discrete_loop, device) -> ControllerDesign:
    """Minimal realization, balancing, discretization and the sampled-loop check (shared by
    the presets and :func:`custom_design`)."""
    from . import _rational as R
    from .realization import StateSpaceData, balance, discretize, exact_minimal_realization
    from .result import ControllerDesign

    for i, row in enumerate(C.to_list()):
        for j, e in enumerate(row):
            if not R.is_proper(e):
                why = f"(controller element [{i}][{j}] has relative degree {R.relative_degree(e)})"
                formulation = parameters["formulation"]
                if name == "custom":
                    need = _required_relative_degree(formulation, formulation_plants(device, formulation))
                    raise ParameterError("Q", "the given matrix", f"a matrix giving a proper controller {why}; the plant needs Q elements of relative degree >= {need}")
                advice = _order_advice(formulation, p, formulation_plants(device, formulation))
                raise ParameterError(
                    "Q (q_zero_multiplicity/q_order)", f"{p.q_zero_multiplicity}/{p.q_order}", f"values giving a proper controller {why}; {advice}"
                )
    real = exact_minimal_realization(C, w_ref)
    (A, B, Cm, D), _ = balance(*real.to_float())
    ss = StateSpaceData(A, B, Cm, D, 0.0, tuple(inputs), ("tau_m", "tau_s"))
    master, slave = device.actuators()
    result = ControllerDesign(name, parameters, tuple(inputs), C, parts, design_q, master, slave, real, ss, device=device)
    if p.ts is not None:
        if p.realization == "dob" and p.scaled:
            raise ParameterError("realization", "dob", "'balanced' with position_scale/force_scale other than 1 (the DOB form is built for unscaled designs)")
        if p.realization == "dob":
            from .dobform import dob_form_discrete

            result.discrete, dob_order = dob_form_discrete(result, p.ts, p.discretize, p.prewarp)
            result.discretization = {"method": p.discretize, "prewarp": p.prewarp, "realization": "dob", "dob_order": dob_order}
        else:
            result.discrete = discretize(ss, p.ts, p.discretize, p.prewarp)
            result.discretization = {"method": p.discretize, "prewarp": p.prewarp, "realization": "balanced"}
        if check_discrete_loop:
            from ..analysis.stability import stability  # analysis builds on design

            rep = stability(result, exact_maps=False)
            if not rep.continuous_stable:  # not the sample time's fault: the design itself
                what = ("device", "the nominal device") if "device" in parameters else ("Q", "the design")
                raise ParameterError(
                    what[0], what[1],
                    "a design whose nominal continuous loop is internally stable (largest real part of the closed-loop "
                    f"poles other than the rigid-body ones at s = 0: {rep.max_real_other:.6g} rad/s; "
                    f"{rep.origin_poles} at s = 0): the synthesis inverts the plant, and here that inverse does not close a stable loop",
                )
            if not rep.discrete_stable and p.realization == "dob":
                raise ParameterError(
                    "realization",
                    "dob",
                    "'balanced' here: the DOB form keeps the double integrator that 1 - Q cancels in C, "
                    f"and the sampled loop with it is not stable (largest |z| other than z = 1: {rep.discrete_max_abs_other:.6f})",
                )
            if not rep.discrete_stable:
                raise ParameterError(
                    "ts",
                    p.ts,
                    "a sample time at which the sampled loop is stable "
                    f"(largest |z| other than z = 1: {rep.discrete_max_abs_other:.6f})",
                )
    return result


#: formulation -> controller inputs, for custom designs
FORMULATION_INPUTS = {f: inputs for f, inputs, _ in PRESETS.values()}


def _largest_pole(Ms) -> float:
    """Largest pole magnitude [rad/s] among the elements of the matrices (a frequency scale)."""
    import numpy as np

    from . import _rational as R

    best = 0.0
    for M in Ms:
        for row in M.to_list():
            for e in row:
                _, den = R.numer_denom_coeffs(e)
                if len(den) > 1:
                    best = max(best, float(np.max(np.abs(np.roots([float(c) for c in den])))))
    return best or 1.0


def custom_design(
    formulation: str,
    Q,
    Q2=None,
    params: DesignParameters | None = None,
    *,
    device=None,
    check_discrete_loop: bool = True,
    **overrides,
) -> ControllerDesign:
    """Design from a user-supplied Q matrix (or Q1 and Q2 for the divided plant).

    Parameters
    ----------
    formulation : {"miso", "mimo", "miso-divided", "mimo-divided"}
    Q : RationalMatrix over Q(s) (2 x 2), or anything :func:`user_q_matrix` takes
        (expressions or strings in s, ``(num, den)`` coefficient pairs).  For the divided
        plant this is Q1.
    Q2 : the same, for the divided plant only.
    params : DesignParameters
        The nominal plant (Jm, Bm, Js, Bs) and the sample time / discretization; the
        filter fields (wc, q_order, ...) are unused.
    device : qbilateral.device.Device, optional
        The nominal plant as a device instead of Jm, Bm, Js, Bs (as for :func:`design`).

    Examples
    --------
    >>> q = "(2*700**2*s + 700**3)/(s**3 + 1400*s**2 + 2*700**2*s + 700**3)"
    >>> d = custom_design("miso", [[0, "-" + q], ["-" + q, 0]])
    >>> d.order
    2
    """
    import numpy as np

    from . import _rational as R
    from ._qs import RationalMatrix
    from .qfilters import user_q_matrix
    from .synthesis import divided_q_controllers, q_controller

    if formulation not in ("miso", "mimo", "miso-divided", "mimo-divided"):
        raise ParameterError("formulation", formulation, "one of miso, mimo, miso-divided, mimo-divided")
    p = _replace(params, overrides)
    p, device = _nominal_device(formulation, p, device, overrides)
    as_q = lambda M, name: M if isinstance(M, RationalMatrix) else user_q_matrix(M, name)  # noqa: E731
    Q = as_q(Q, "Q1" if formulation.endswith("divided") else "Q")
    inputs = scaled_input_names(FORMULATION_INPUTS[formulation], p.position_scale)
    alpha, beta = R.exact(p.position_scale, "position_scale"), R.exact(p.force_scale, "force_scale")
    plants = formulation_plants(device, formulation)
    P = _virtual_plant(plants[0], alpha / beta)  # your Q is the virtual coordinates' (as the presets')
    if formulation.endswith("divided"):
        if Q2 is None:
            raise ParameterError("Q2", None, "a 2 x 2 Q matrix (the divided plant needs Q1 and Q2)")
        Q2 = as_q(Q2, "Q2")
        C1, C2 = divided_q_controllers(P, plants[1], Q, Q2)
        k1 = C1.shape[1]
        C1, C2 = _physical(C1, inputs[:k1], alpha, beta), _physical(C2, inputs[k1:], alpha, beta)
        C, parts, design_q = R.hstack(C1, C2), {"C1": C1, "C2": C2}, {"Q1": Q, "Q2": Q2}
    else:
        C = _physical(q_controller(P, Q), inputs, alpha, beta)
        C, parts, design_q = C, {"C": C}, {"Q": Q}
    w_ref = _largest_pole(design_q.values())
    if p.ts is not None and not w_ref < np.pi / p.ts:
        raise ParameterError("Q", f"poles up to {w_ref:.6g} rad/s", f"poles below pi/ts = {np.pi / p.ts:.6g} rad/s")
    keys = ("Jm", "Bm", "Js", "Bs", "ts", "discretize", "prewarp", "realization", "tau_max", "position_scale", "force_scale")
    parameters = _parameters(formulation, [], p, device, keys)
    return _realize("custom", parameters, inputs, C, parts, design_q, p, w_ref, check_discrete_loop, device)
