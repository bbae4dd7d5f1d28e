"""Device sides (rigid, two-inertia, LTI) and master/slave pairs: docs/device-schema.md.

Every side has the same two inputs and four outputs (:data:`INPUTS`, :data:`OUTPUTS`):

- ``tau`` [N m]: the motor torque (the controller's command);
- ``tau_ext`` [N m]: the external torque applied at the contact point (operator on the
  master, environment on the slave), positive in the direction of positive motion, so the
  paper's disturbance is ``d = -tau_ext`` (docs/conventions.md, "Signs");
- ``th_enc`` [rad]: the encoder's angle; ``th_contact`` [rad], ``om_contact`` [rad/s]: angle
  and speed of the contact point; ``acc`` [rad/s^2]: the accelerometer's angular acceleration.

Each side knows its model exactly: its matrices are kept as rationals (the shortest decimal
form of every float the user typed, :func:`qbilateral.design._rational.exact`), so the
transfer functions over Q(s) are exact, and ``state_space()`` is their float image.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property
from typing import ClassVar

import numpy as np

from .._errors import ParameterError, check_quantity
from ..design import _rational as R
from ..design._qs import RationalMatrix
from ..design.plants import Actuator
from ..sim.config import RotorConfig

__all__ = [
    "INPUTS",
    "OUTPUTS",
    "PLACEMENTS",
    "MAX_STATES",
    "ENTRY_MAX",
    "DeviceSide",
    "RigidSide",
    "TwoInertiaSide",
    "LtiSide",
    "Device",
]

INPUTS = ("tau", "tau_ext")
OUTPUTS = ("th_enc", "th_contact", "om_contact", "acc")
#: Where a two-inertia device's encoder and accelerometer sit.
PLACEMENTS = ("motor", "load")
#: Largest state count of an ``lti`` side: the exact resolvent costs O(n^4) rational
#: operations, and no joint model of the devices this toolkit targets needs more.
MAX_STATES = 12
#: Bound on the magnitude of a nonzero ``lti`` matrix entry (and its reciprocal bound
#: 1/ENTRY_MAX): the entries of the built-in models are quotients of the bounded quantities
#: of qbilateral._errors.QUANTITIES (k/J <= 1e12/1e-12), so this covers them all, and the
#: products the design forms stay finite in double precision.
ENTRY_MAX = 1e24
ENTRY_VALID = "0 or a real number of magnitude in [1e-24, 1e24] (a number or a decimal/rational string)"

# The friction and initial-state keys are the simulator's: their defaults and checks are
# taken from qbilateral.sim.config.RotorConfig, so the two never disagree.
_ROTOR = {f.name: f for f in dataclasses.fields(RotorConfig)}
_FRICTION_KEYS = ("coulomb", "coulomb_velocity", "friction_model", "theta0", "omega0")


def _rotor_opt(key):
    return field(default=_ROTOR[key].default)


def _check_rotor_key(side, key, prefix):
    value = getattr(side, key)
    object.__setattr__(side, key, _ROTOR[key].metadata["check"](f"{prefix}{key}", value))


def _check_placement(name, value):
    if not isinstance(value, str) or value not in PLACEMENTS:
        raise ParameterError(name, value, "one of 'motor', 'load'")
    return value


def _resolvent(A, B, C, D):
    """Exact ``C (sI - A)^-1 B + D`` over Q(s) as a RationalMatrix (outputs x inputs).

    Leverrier-Souriau-Faddeev: ``adj(sI - A) = sum_k s^(n-1-k) N_k`` with ``N_0 = I``,
    ``c_k = -tr(A N_(k-1)) / k``, ``N_k = A N_(k-1) + c_k I``, and
    ``det(sI - A) = sum_k c_k s^(n-k)``: n rational matrix products (FLINT's ``fmpq_mat``)
    instead of an inverse over Q(s), so a 12-state side costs a millisecond.
    """
    from flint import fmpq, fmpq_poly

    from ..design._qs import RationalFunction, qq_eye, qq_matrix

    n, p, m = len(A), len(D), len(D[0])
    Am, Bm, Cm = qq_matrix(A, n, n), qq_matrix(B, n, m), qq_matrix(C, p, n)
    eye = qq_eye(n)
    N, c, terms = eye, [fmpq(1)], []
    for k in range(1, n + 1):
        terms.append(Cm * N * Bm)
        AN = Am * N
        c.append(-sum((AN[i, i] for i in range(n)), fmpq(0)) / k)
        N = AN + eye * c[k]
    den = fmpq_poly(list(reversed(c)))  # c_k is the coefficient of s^(n-k)
    rows = []
    for i in range(p):
        row = []
        for j in range(m):
            num = fmpq_poly([terms[n - 1 - e][i, j] for e in range(n)])  # N_k multiplies s^(n-1-k)
            row.append(RationalFunction(num, den) + R.FIELD(D[i][j]))
        rows.append(row)
    return R.matrix(rows)


def _frac(x) -> Fraction:
    q = R.exact(x)
    return Fraction(int(q.p), int(q.q))


class DeviceSide:
    """What every side model offers (:class:`RigidSide`, :class:`TwoInertiaSide`,
    :class:`LtiSide`).  ``key`` is the table the side came from (``"plant.master"``), used in
    error messages."""

    model: ClassVar[str] = ""

    # --- the model's exact matrices (lists of Fractions), supplied by each subclass ---
    def _exact_matrices(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def state_names(self) -> list[str]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _name(self, key: str) -> str:
        return f"{self.key}.{key}" if self.key else key

    def state_space(self):
        """``(A, B, C, D)`` as float arrays: ``x' = A x + B u``, ``y = C x + D u`` with
        ``u = [tau, tau_ext]`` [N m] and ``y = [th_enc, th_contact, om_contact, acc]``
        [rad, rad, rad/s, rad/s^2]; the states are :meth:`state_names`.  Fresh copies of
        the side's matrices, which are formed once (in exact arithmetic, then rounded): a
        simulation asks for them on every run, and forming them was a third of its Python
        set-up for a two-inertia side."""
        return tuple(M.copy() for M in self._float_matrices)

    @cached_property
    def _float_matrices(self):
        return tuple(np.array([[float(x) for x in row] for row in M], dtype=float) for M in self._exact_matrices())

    @cached_property
    def _tf(self) -> RationalMatrix:
        return _resolvent(*self._exact_matrices())

    def transfer_matrix(self) -> RationalMatrix:
        """Exact 4 x 2 transfer matrix over Q(s), rows :data:`OUTPUTS`, columns :data:`INPUTS`."""
        return self._tf

    def tf(self, output: str, input: str):
        """The exact transfer function from ``input`` (:data:`INPUTS`) to ``output``
        (:data:`OUTPUTS`), an element of Q(s)."""
        if output not in OUTPUTS:
            raise ParameterError("output", output, "one of " + ", ".join(OUTPUTS))
        if input not in INPUTS:
            raise ParameterError("input", input, "one of " + ", ".join(INPUTS))
        return self._tf.to_list()[OUTPUTS.index(output)][INPUTS.index(input)]

    def position_tf(self):
        """``P``: motor torque [N m] to the encoder's angle [rad], exact (the design's plant)."""
        return self.tf("th_enc", "tau")

    def acceleration_tf(self):
        """Motor torque [N m] to the accelerometer's acceleration [rad/s^2], exact."""
        return self.tf("acc", "tau")

    def _check_divided(self) -> None:
        pass

    #: (key, kind) of the numbers an uncertainty scan scales: "inertia" or "damping"
    UNCERTAIN_KEYS: ClassVar[tuple] = ()

    def as_table(self) -> dict:
        """This side as its ``[plant.<side>]`` table (``side_from_table`` of it gives an
        equal side): ``model`` and every field; the ``lti`` matrices as exact rational
        strings (``"-177/51"``) so that nothing is rounded."""
        out = {"model": self.model}
        for f in dataclasses.fields(self):
            if f.name == "key":
                continue
            v = getattr(self, f.name)
            if isinstance(v, tuple):  # an lti matrix of exact rationals (flint fmpq)
                v = [[str(q) for q in row] for row in v]
            out[f.name] = v
        return out

    def scaled(self, inertia: float = 1.0, damping: float = 1.0) -> "DeviceSide":
        """The same side with every inertia multiplied by ``inertia`` and every viscous
        damping by ``damping`` (the robust-stability grid's uncertainty); ``lti`` sides have
        no named inertias and refuse."""
        if not self.UNCERTAIN_KEYS:
            raise ParameterError(
                self._name("model"), self.model, "a rigid or two-inertia side (an lti side has no named inertia or damping to scale)"
            )
        factor = {"inertia": inertia, "damping": damping}
        return dataclasses.replace(self, **{k: getattr(self, k) * factor[kind] for k, kind in self.UNCERTAIN_KEYS})

    def divided_plant(self):
        """``(P1, P2)`` of the divided-plant design: ``P1`` = torque [N m] to the
        acceleration [rad/s^2] at the encoder's point, ``P2 = 1/s^2``, so ``P1 P2 = P``.

        The accelerometer must sit where the encoder is (``P2 = 1/s^2`` integrates that
        point's acceleration into the encoder's angle); any other placement is refused with
        a :class:`ParameterError` saying why.
        """
        self._check_divided()
        P1, P = self.acceleration_tf(), self.position_tf()
        if P1 - R.S**2 * P != R.FIELD(0):
            raise ParameterError(
                self._name("C"), "an acc row that is not the encoder point's acceleration",
                "an accelerometer at the encoder's point for the divided plant (P1 = tau -> acc must equal "
                "s^2 (tau -> th_enc) exactly, so that P1 P2 = P with P2 = 1/s^2)",
            )
        return P1, 1 / R.S**2

    def to_control(self, name: str | None = None):
        """This side as a ``control.StateSpace`` with named inputs, outputs and states."""
        import control

        A, B, C, D = self.state_space()
        kw = {"name": name} if name else {}
        return control.ss(A, B, C, D, inputs=list(INPUTS), outputs=list(OUTPUTS), states=self.state_names(), **kw)


@dataclass(frozen=True)
class RigidSide(DeviceSide):
    """A rigid rotor, paper (1)-(2): ``J th'' + B th' = tau + tau_ext`` (minus Coulomb
    friction in the simulator), states ``[th, om]``; encoder, contact point and
    accelerometer are the rotor.

    Parameters
    ----------
    inertia : float
        J [kg m^2], in [1e-12, 1e6].
    damping : float
        B [N m s/rad], 0 or in [1e-12, 1e6].
    coulomb, coulomb_velocity, friction_model, theta0, omega0
        The simulator's friction and initial state (docs/scenario-schema.md, ``[plant.*]``);
        not part of the linear model.
    key : str
        Table name for error messages.

    Examples
    --------
    >>> RigidSide(5.1e-5, 1.77e-4).position_tf()
    1000000/(51*s**2 + 177*s)
    """

    model: ClassVar[str] = "rigid"
    UNCERTAIN_KEYS: ClassVar[tuple] = (("inertia", "inertia"), ("damping", "damping"))
    inertia: float = _rotor_opt("inertia")
    damping: float = _rotor_opt("damping")
    coulomb: float = _rotor_opt("coulomb")
    coulomb_velocity: float = _rotor_opt("coulomb_velocity")
    friction_model: str = _rotor_opt("friction_model")
    theta0: float = _rotor_opt("theta0")
    omega0: float = _rotor_opt("omega0")
    key: str = field(default="", compare=False)

    def __post_init__(self):
        prefix = f"{self.key}." if self.key else ""
        for k in ("inertia", "damping") + _FRICTION_KEYS:
            _check_rotor_key(self, k, prefix)

    @classmethod
    def from_actuator(cls, act: Actuator, key: str = "") -> "RigidSide":
        """The side of a design's nominal ``Actuator(J, B)``."""
        return cls(act.inertia, act.damping, key=key)

    def actuator(self, name: str = "") -> Actuator:
        """This side's linear part as the design's ``Actuator(J, B)``."""
        return Actuator(self.inertia, self.damping, name)

    def state_names(self):
        return ["th", "om"]

    def _exact_matrices(self):
        J, B = _frac(self.inertia), _frac(self.damping)
        z = Fraction(0)
        A = [[z, Fraction(1)], [z, -B / J]]
        Bu = [[z, z], [1 / J, 1 / J]]
        C = [[Fraction(1), z], [Fraction(1), z], [z, Fraction(1)], A[1]]
        D = [[z, z], [z, z], [z, z], Bu[1]]
        return A, Bu, C, D


@dataclass(frozen=True)
class TwoInertiaSide(DeviceSide):
    """A motor and a load coupled by a compliant shaft, states ``[th_m, om_m, th_l, om_l]``:

        Jm th_m'' + Bm th_m' + k (th_m - th_l) + c (th_m' - th_l') = tau
        Jl th_l'' + Bl th_l' - k (th_m - th_l) - c (th_m' - th_l') = tau_ext

    The operator or the environment acts on the load (the contact point); Coulomb friction
    (simulator only) on the motor.  A geared joint is written with every quantity referred
    to the motor shaft (load inertia / N^2, stiffness / N^2, angles in motor radians).

    Parameters
    ----------
    inertia, damping : float
        Motor Jm [kg m^2] in [1e-12, 1e6], Bm [N m s/rad] 0 or in [1e-12, 1e6].
    load_inertia, load_damping : float
        Load Jl [kg m^2], Bl [N m s/rad], same ranges.
    stiffness : float
        Shaft k [N m/rad], in [1e-12, 1e12].
    shaft_damping : float
        Shaft c [N m s/rad], 0 or in [1e-12, 1e6].
    encoder_at, accelerometer_at : {"motor", "load"}
        Where the encoder and the accelerometer sit.
    coulomb, coulomb_velocity, friction_model, theta0, omega0
        Simulator keys as for :class:`RigidSide` (theta0/omega0: both inertias, shaft untwisted).
    key : str
        Table name for error messages.

    Examples
    --------
    >>> side = TwoInertiaSide(1e-4, 0, 1e-4, 0, 1.0, 0, "motor", "motor")
    >>> side.position_tf()
    (10000*s**2 + 100000000)/(s**4 + 20000*s**2)
    """

    model: ClassVar[str] = "two-inertia"
    inertia: float = None
    damping: float = None
    load_inertia: float = None
    load_damping: float = None
    stiffness: float = None
    shaft_damping: float = None
    encoder_at: str = None
    accelerometer_at: str = None
    coulomb: float = _rotor_opt("coulomb")
    coulomb_velocity: float = _rotor_opt("coulomb_velocity")
    friction_model: str = _rotor_opt("friction_model")
    theta0: float = _rotor_opt("theta0")
    omega0: float = _rotor_opt("omega0")
    key: str = field(default="", compare=False)

    #: (key, QUANTITIES kind) of the linear model's numbers
    QUANTITY_KEYS: ClassVar[tuple] = (
        ("inertia", "inertia"), ("damping", "damping"), ("load_inertia", "inertia"), ("load_damping", "damping"),
        ("stiffness", "stiffness"), ("shaft_damping", "damping"),
    )  # fmt: skip

    def __post_init__(self):
        for k, kind in self.QUANTITY_KEYS:
            object.__setattr__(self, k, check_quantity(self._name(k), getattr(self, k), kind))
        for k in ("encoder_at", "accelerometer_at"):
            _check_placement(self._name(k), getattr(self, k))
        prefix = f"{self.key}." if self.key else ""
        for k in _FRICTION_KEYS:
            _check_rotor_key(self, k, prefix)

    def state_names(self):
        return ["th_m", "om_m", "th_l", "om_l"]

    def _exact_matrices(self):
        Jm, Bm, Jl, Bl, k, c = (_frac(getattr(self, key)) for key, _ in self.QUANTITY_KEYS)
        z, one = Fraction(0), Fraction(1)
        A = [
            [z, one, z, z],
            [-k / Jm, -(Bm + c) / Jm, k / Jm, c / Jm],
            [z, z, z, one],
            [k / Jl, c / Jl, -k / Jl, -(Bl + c) / Jl],
        ]
        Bu = [[z, z], [1 / Jm, z], [z, z], [z, 1 / Jl]]
        enc = [one, z, z, z] if self.encoder_at == "motor" else [z, z, one, z]
        acc = 1 if self.accelerometer_at == "motor" else 3
        C = [enc, [z, z, one, z], [z, z, z, one], A[acc]]
        D = [[z, z], [z, z], [z, z], Bu[acc]]
        return A, Bu, C, D

    UNCERTAIN_KEYS: ClassVar[tuple] = tuple((k, kind) for k, kind in QUANTITY_KEYS if kind in ("inertia", "damping"))

    def _check_divided(self):
        if self.accelerometer_at != self.encoder_at:
            raise ParameterError(
                self._name("accelerometer_at"), self.accelerometer_at,
                f"{self.encoder_at!r} (= encoder_at) for the divided plant: P1 is the torque to the acceleration "
                "at the encoder's point and P2 = 1/s^2 integrates it into the encoder's angle",
            )


def _matrix(name, value, rows, cols):
    """An exact matrix from nested lists: ``rows`` x ``cols`` (None: any count in
    [1, MAX_STATES]); entries numbers or decimal/rational strings, bounded by ENTRY_MAX."""
    shape = f"{rows if rows else 'n'} x {cols if cols else 'n'}"
    valid = f"a {shape} matrix (a list of rows of numbers; n, the state count, in [1, {MAX_STATES}])"
    if isinstance(value, np.ndarray) and value.ndim == 2:  # the Python API's natural form
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not value or not all(isinstance(r, (list, tuple)) for r in value):
        raise ParameterError(name, value, valid)
    n_cols = {len(r) for r in value}
    if (rows is not None and len(value) != rows) or len(n_cols) != 1 or (cols is not None and n_cols != {cols}):
        got = f"{len(value)} rows of {'/'.join(str(c) for c in sorted(n_cols))} entries"
        raise ParameterError(name, got, valid)
    if len(value) > MAX_STATES or next(iter(n_cols)) > MAX_STATES or next(iter(n_cols)) == 0:
        raise ParameterError(name, f"{len(value)} x {next(iter(n_cols))}", valid)
    out = []
    for i, row in enumerate(value):
        out_row = []
        for j, x in enumerate(row):
            ename = f"{name}[{i}][{j}]"
            try:
                q = R._coefficient(x, ename)  # the Q-file parser's numbers: no booleans, bounded strings
            except ParameterError:
                raise ParameterError(ename, x, ENTRY_VALID) from None
            qa = abs(Fraction(int(q.p), int(q.q)))  # fmpq does not compare with floats; Fraction does, exactly
            if qa != 0 and not 1 / ENTRY_MAX <= qa <= ENTRY_MAX:
                raise ParameterError(ename, x, ENTRY_VALID)
            out_row.append(q)
        out.append(tuple(out_row))
    return tuple(out)


@dataclass(frozen=True)
class LtiSide(DeviceSide):
    """Any linear side ``x' = A x + B u``, ``y = C x + D u`` with ``u = [tau, tau_ext]``
    and ``y = [th_enc, th_contact, om_contact, acc]``, 1 <= n <= 12 states.

    The angles and the speed are strictly proper (their rows of ``D`` are zero: a torque
    moves a mass through an integration); the accelerometer's row may have a feedthrough,
    since an acceleration follows a torque at once (the rigid rotor's ``acc = (tau - B om)/J``).

    Parameters
    ----------
    A, B, C : nested lists
        n x n, n x 2 and 4 x n; each entry a real number or a decimal/rational string
        (``"1/5.1e-5"``: exact), 0 or of magnitude in [1e-24, 1e24].
    D : nested list, optional
        4 x 2, rows 0-2 zero (default: all zero).
    key : str
        Table name for error messages.

    Examples
    --------
    >>> LtiSide([[0, 1], [0, -2]], [[0, 0], [1, 1]], [[1, 0], [1, 0], [0, 1], [0, -2]],
    ...         [[0, 0], [0, 0], [0, 0], [1, 1]]).position_tf()
    1/(s**2 + 2*s)
    """

    model: ClassVar[str] = "lti"
    A: tuple = None
    B: tuple = None
    C: tuple = None
    D: tuple = None
    key: str = field(default="", compare=False)

    def __post_init__(self):
        A = _matrix(self._name("A"), self.A, None, None)
        n = len(A)
        if len(A[0]) != n:
            raise ParameterError(self._name("A"), f"{n} x {len(A[0])}", f"a square n x n matrix (n in [1, {MAX_STATES}])")
        B = _matrix(self._name("B"), self.B, n, len(INPUTS))
        C = _matrix(self._name("C"), self.C, len(OUTPUTS), n)
        D = _matrix(self._name("D"), [[0, 0]] * 4 if self.D is None else self.D, len(OUTPUTS), len(INPUTS))
        for i in range(3):
            for j in range(2):
                if D[i][j] != 0:
                    raise ParameterError(
                        f"{self._name('D')}[{i}][{j}]", self.D[i][j],
                        f"0 ({OUTPUTS[i]} must be strictly proper; only the acc row may have a feedthrough)",
                    )
        for k, M in zip("ABCD", (A, B, C, D)):
            object.__setattr__(self, k, M)

    def state_names(self):
        return [f"x{i}" for i in range(len(self.A))]

    @classmethod
    def from_control(cls, sys, key: str = "") -> "LtiSide":
        """A side from a python-control ``StateSpace`` with 2 inputs ``[tau, tau_ext]`` and
        4 outputs ``[th_enc, th_contact, om_contact, acc]``, continuous-time.  The float
        entries become exact rationals through their shortest decimal form, as typed numbers
        do.  (A 4 x 2 ``TransferFunction`` needs a MIMO realization first: ``control.ss``
        does it with slycot installed.)

        Examples
        --------
        >>> import control
        >>> sys = control.ss([[0, 1], [0, -0.5]], [[0, 0], [2, 2]], [[1, 0], [1, 0], [0, 1], [0, -0.5]], [[0, 0]] * 3 + [[2, 2]])
        >>> LtiSide.from_control(sys).position_tf()
        4/(2*s**2 + s)
        """
        import control

        name = key or "device side"
        if not isinstance(sys, control.StateSpace):
            raise ParameterError(name, type(sys).__name__, "a python-control StateSpace (a 4 x 2 TransferFunction: control.ss(tf) first, with slycot)")
        if sys.dt not in (0, None):
            raise ParameterError(f"{name}.dt", sys.dt, "0 (a continuous-time system; the device is physics, not a sampled model)")
        ss = sys
        if (ss.ninputs, ss.noutputs) != (len(INPUTS), len(OUTPUTS)):
            raise ParameterError(
                name, f"{ss.ninputs} inputs x {ss.noutputs} outputs",
                f"{len(INPUTS)} inputs {list(INPUTS)} and {len(OUTPUTS)} outputs {list(OUTPUTS)}",
            )
        mats = [np.asarray(M, dtype=float).tolist() for M in (ss.A, ss.B, ss.C, ss.D)]
        return cls(*mats, key=key)

    def _exact_matrices(self):
        return tuple([[Fraction(int(q.p), int(q.q)) for q in row] for row in M] for M in (self.A, self.B, self.C, self.D))


@dataclass(frozen=True)
class Device:
    """A master/slave pair of sides (each any :class:`DeviceSide`), with the plant
    matrices of every formulation (as :mod:`qbilateral.design.plants` builds for rigid sides).

    Examples
    --------
    >>> dev = Device(RigidSide(5.1e-5, 1.77e-4), RigidSide(5.1e-5, 1.77e-4))
    >>> dev.plant_miso().shape
    (1, 2)
    """

    master: DeviceSide = field(default_factory=RigidSide)
    slave: DeviceSide = field(default_factory=RigidSide)

    def __post_init__(self):
        for side in ("master", "slave"):
            if not isinstance(getattr(self, side), DeviceSide):
                raise ParameterError(side, getattr(self, side), "a DeviceSide (RigidSide, TwoInertiaSide or LtiSide)")

    @classmethod
    def rigid(cls, master: Actuator, slave: Actuator) -> "Device":
        """The pair of a design's nominal actuators."""
        return cls(RigidSide.from_actuator(master, "plant.master"), RigidSide.from_actuator(slave, "plant.slave"))

    @property
    def is_rigid(self) -> bool:
        """Both sides rigid rotors (the paper's plant; what the 4ch baseline's DOB assumes)."""
        return isinstance(self.master, RigidSide) and isinstance(self.slave, RigidSide)

    def actuators(self) -> tuple:
        """``(Actuator, Actuator)`` of rigid sides, else ``(None, None)``."""
        if not self.is_rigid:
            return None, None
        return self.master.actuator("m"), self.slave.actuator("s")

    def as_dict(self) -> dict:
        """``{"master": table, "slave": table}``: the ``[plant]`` tables of a device file."""
        return {"master": self.master.as_table(), "slave": self.slave.as_table()}

    def scaled(self, inertia: float = 1.0, damping: float = 1.0) -> "Device":
        """Both sides :meth:`DeviceSide.scaled` alike."""
        return Device(self.master.scaled(inertia, damping), self.slave.scaled(inertia, damping))

    def sides(self) -> tuple:
        return self.master, self.slave

    def plant_mimo(self) -> RationalMatrix:
        """(21): ``diag(P_m, P_s)``, inputs ``[tau_m, tau_s]``, outputs ``[th_m, th_s]``."""
        return R.diag([self.master.position_tf(), self.slave.position_tf()])

    def plant_miso(self) -> RationalMatrix:
        """(35): ``[P_m, -P_s]``, output ``th_m - th_s``."""
        return R.matrix([[self.master.position_tf(), -self.slave.position_tf()]])

    def divided_plant_mimo(self):
        """(55), (56): ``P1 = diag(P1_m, P1_s)``, ``P2 = I/s^2`` (each side's sensors at one point)."""
        (m1, m2), (s1, s2) = self.master.divided_plant(), self.slave.divided_plant()
        return R.diag([m1, s1]), R.diag([m2, s2])

    def divided_plant_miso(self):
        """(64), (65): ``P1 = [P1_m, -P1_s]``, ``P2 = 1/s^2``."""
        (m1, m2), (s1, _) = self.master.divided_plant(), self.slave.divided_plant()
        return R.matrix([[m1, -s1]]), R.matrix([[m2]])
