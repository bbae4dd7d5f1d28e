"""Closed-loop maps of an implemented controller with a (possibly wrong) plant, any device.

Signals (docs/conventions.md, :mod:`qbilateral.analysis.interconnection`): torques
``u = [tau_m, tau_s]`` [N m] are the controller's commands, ``d = [d1, d2] =
[tau_reac_m, tau_reac_s]`` the disturbance (reaction) torques at the contact points,
``z = [acc_m, acc_s, th_m, th_s]`` the physical sensor signals [rad/s^2, rad] and
``w = [thc_m, thc_s, omc_m, omc_s]`` the contact points [rad, rad/s]:

    z = G_u u + G_d d,    w = W_u u + W_d d      (the device's own maps)
    y = L z + xi          (L selects/combines z into the controller inputs, xi: sensor noise)
    u = -C y

so ``(I + H) u = -C L G_d d - C xi`` with the loop ``H = C L G_u``.  For rigid sides
``G_d = -G_u = -[s^2 P; P]``, ``P = diag(1/(J_m s^2 + B_m s), 1/(J_s s^2 + B_s s))``.
Everything here is computed from the *implemented* C and the *true* device; nothing
assumes the design Q is realized: ``Q_real = (I + H)^-1 H`` is the input complementary
sensitivity (the map from a torque disturbance at the motors to u, paper (11), (44)),
``S = (I + H)^-1`` and ``Q_real = I - S``; ``u_from_d = -S C L G_d`` is the map from the
reaction torques at the contact points, equal to ``Q_real`` for rigid sides.  For the MISO
preset Q_real differs from the design Q (docs/paper-values.md: Closed forms).

Exact maps use rational arithmetic; poles use the state-space interconnection of the
minimal controller realization with the device's state space, continuous or sampled (ZOH).
The true plant is a :class:`~qbilateral.device.Device` (``device=``), or rigid
``Actuator`` sides replacing the design's nominal ones (``master``, ``slave``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from flint import fmpq

from .._errors import ParameterError
from ..design import _rational as R
from ..design._qs import RationalMatrix, qq_eye, qq_hstack, qq_matrix, qq_vstack
from ..design.plants import Actuator
from ..design.result import ControllerDesign
from ..device import Device, RigidSide
from .interconnection import CONTACTS, SENSORS, exact_plant_ss, plant_maps, plant_ss

__all__ = [
    "SENSORS",
    "CONTACTS",
    "selector",
    "selector_exact",
    "design_scales",
    "bilateral_rows",
    "true_device",
    "ExactLoop",
    "exact_loop",
    "plant_state_space",
    "closed_loop_matrix",
    "closed_loop_poles",
    "exact_characteristic_polynomial",
    "discrete_closed_loop_matrix",
    "discrete_closed_loop_poles",
]


def true_device(design: ControllerDesign, master: Actuator | None = None, slave: Actuator | None = None, device: Device | None = None) -> Device:
    """The plant an analysis uses: ``device`` if given, else the design's nominal device
    with rigid ``master``/``slave`` sides replacing its own where given."""
    if device is not None:
        if master is not None or slave is not None:
            raise ParameterError("device", "given with master/slave actuators", "either a device or rigid master/slave sides, not both")
        if not isinstance(device, Device):
            raise ParameterError("device", type(device).__name__, "a qbilateral.device.Device")
        return device
    base = design.device
    if master is None and slave is None:
        return base
    m = RigidSide.from_actuator(master, "plant.master") if master is not None else base.master
    s = RigidSide.from_actuator(slave, "plant.slave") if slave is not None else base.slave
    return Device(m, s)


def selector_exact(inputs) -> list:
    """The rows of L (``y = L z``) as exact rationals, for controller inputs named like
    ``th_m``, ``acc_m - acc_s`` or, scaled, ``th_m - 0.5 th_s`` (a positive decimal
    coefficient before the second sensor: the position scale alpha)."""
    rows = []
    valid = f"a sensor of {SENSORS}, a difference of two ('th_m - th_s') or a scaled one ('th_m - 0.5 th_s')"
    for name in inputs:
        row = [fmpq(0)] * len(SENSORS)
        parts = [p.strip() for p in str(name).split(" - ")]
        coef = fmpq(1)
        if len(parts) == 2 and " " in parts[1]:
            text, parts[1] = parts[1].split(" ", 1)
            try:
                coef = R.exact(float(text), "controller input scale")
            except (ValueError, ParameterError):
                raise ParameterError("controller input", name, valid) from None
            if not coef > 0:
                raise ParameterError("controller input", name, valid)
        if len(parts) not in (1, 2) or any(p not in SENSORS for p in parts) or (len(parts) == 2 and parts[0] == parts[1]):
            raise ParameterError("controller input", name, valid)
        row[SENSORS.index(parts[0])] = fmpq(1)
        if len(parts) == 2:
            row[SENSORS.index(parts[1])] = -coef
        rows.append(row)
    return rows


def selector(inputs) -> np.ndarray:
    """L such that ``y = L z`` (float) for the inputs :func:`selector_exact` reads."""
    return np.array([[float(v) for v in row] for row in selector_exact(inputs)], dtype=float).reshape(len(inputs), len(SENSORS))


def _selector_exact(inputs) -> RationalMatrix:
    return R.matrix([[R.FIELD(v) for v in row] for row in selector_exact(inputs)])


@dataclass
class ExactLoop:
    """Exact closed-loop transfer matrices (over Q(s)).

    Attributes
    ----------
    H : loop ``C L G_u`` (2 x 2).
    S : sensitivity ``(I + H)^-1``.
    Q_real : realized complementary sensitivity ``S H`` (a torque disturbance at the
        motors -> u).
    Q2_real : for the divided plant, ``S C2 L2 G_u`` (the part through the position inputs).
    u_from_d, u_from_noise : maps to the torque commands (from the reaction torques d at the
        contact points; from the sensor noise xi).
    z_from_d, z_from_noise : maps to the sensor signals ``[acc_m, acc_s, th_m, th_s]``.
    contact_from_d, contact_from_noise : maps to the contact points
        ``[thc_m, thc_s, omc_m, omc_s]`` [rad, rad/s].
    bilateral : rows ``[thc_m - thc_s, u1 + d2, u2 + d1]``, columns ``[d1, d2, xi...]``
        (one xi per controller input), paper (30)/(38); the positions are the contact
        points' (for rigid sides the rotors').  Scaled (position scale alpha, force scale
        beta): ``[thc_m - alpha thc_s, u1 + beta d2, beta u2 + d1]`` (:func:`bilateral_rows`).
    noise_names : names of the xi columns.
    """

    H: RationalMatrix
    S: RationalMatrix
    Q_real: RationalMatrix
    Q2_real: RationalMatrix | None
    u_from_d: RationalMatrix
    u_from_noise: RationalMatrix
    z_from_d: RationalMatrix
    z_from_noise: RationalMatrix
    bilateral: RationalMatrix
    noise_names: tuple
    contact_from_d: RationalMatrix | None = None
    contact_from_noise: RationalMatrix | None = None

    def maps(self) -> dict:
        """Named maps for reports (``bilateral``, ``sensitivity``, ``Q_real``, ...)."""
        out = {
            "bilateral": self.bilateral,
            "sensitivity": self.S,
            "Q_real": self.Q_real,
            "u_from_d": self.u_from_d,
            "u_from_noise": self.u_from_noise,
            "z_from_d": self.z_from_d,
            "z_from_noise": self.z_from_noise,
            "contact_from_d": self.contact_from_d,
            "contact_from_noise": self.contact_from_noise,
        }
        if self.Q2_real is not None:
            out["Q2_real"] = self.Q2_real
        return out


def exact_loop(
    design: ControllerDesign, master: Actuator | None = None, slave: Actuator | None = None, *, device: Device | None = None
) -> ExactLoop:
    """Exact closed-loop maps of ``design`` with the true plant (nominal by default;
    :func:`true_device` says how the arguments pick it)."""
    pm = plant_maps(true_device(design, master, slave, device))
    L = _selector_exact(design.inputs)
    C = design.C
    Gy = L * pm.Gu
    H = C * Gy
    I2 = R.eye(2)
    S = R.inverse(I2 + H, "I + C P (closed loop)")
    Q_real = S * H
    Q2_real = None
    if "C2" in design.parts:
        k2 = design.parts["C2"].shape[1]
        Gy2 = R.matrix(Gy.to_list()[-k2:])
        Q2_real = S * design.parts["C2"] * Gy2
    SC = S * C
    u_d, u_xi = -(SC * (L * pm.Gd)), -SC
    z_d, z_xi = pm.Gu * u_d + pm.Gd, pm.Gu * u_xi
    w_d, w_xi = pm.Wu * u_d + pm.Wd, pm.Wu * u_xi
    n_xi = len(design.inputs)
    alpha, beta = design_scales(design)
    pos_diff = R.matrix([[1, -alpha, 0, 0]])  # thc_m - alpha thc_s
    # [u1 + beta d2, beta u2 + d1]: each side's command against the other side's (scaled) reaction
    T = R.diag([R.FIELD(1), R.FIELD(beta)])
    swap = R.matrix([[0, beta], [1, 0]])
    top = R.hstack(pos_diff * w_d, pos_diff * w_xi)
    bottom = R.hstack(T * u_d + swap, T * u_xi)
    bil = R.vstack(top, bottom)
    names = tuple(f"xi[{n}]" for n in design.inputs)
    assert bil.shape == (3, 2 + n_xi)
    return ExactLoop(H, S, Q_real, Q2_real, u_d, u_xi, z_d, z_xi, bil, names, w_d, w_xi)


def design_scales(design) -> tuple:
    """``(alpha, beta)``: the design's position and force scales, exact (1, 1 unscaled)."""
    p = getattr(design, "parameters", {}) or {}
    return R.exact(p.get("position_scale", 1.0), "position_scale"), R.exact(p.get("force_scale", 1.0), "force_scale")


def bilateral_rows(design, device: Device | None = None) -> tuple:
    """Names of the bilateral map's rows for ``design`` (scaled when it is) on ``device``
    (default the design's own): the position row is the contact points', named ``thc_*``
    when a side's contact point is not its rotor (a non-rigid side), ``th_*`` otherwise."""
    alpha, beta = design_scales(design)
    dev = device if device is not None else design.device
    th = "th" if dev.is_rigid else "thc"
    pos = f"{th}_m - {th}_s" if alpha == 1 else f"{th}_m - {float(alpha)!r} {th}_s"
    if beta == 1:
        return (pos, "u1 + d2", "u2 + d1")
    b = float(beta)
    return (pos, f"u1 + {b!r} d2", f"{b!r} u2 + d1")


def plant_state_space(master: Actuator, slave: Actuator):
    """Rigid plant realization, states ``[th_m, om_m, th_s, om_s]``, input the motor torques
    ``u`` [N m] (the net torque ``u - d`` of rigid sides), outputs ``z = [acc_m, acc_s,
    th_m, th_s]``; returns (A, B, C, D).  Any device: :func:`~qbilateral.analysis.interconnection.plant_ss`."""
    ss = plant_ss(Device.rigid(master, slave))
    return ss.A, ss.Bu, ss.Cz, ss.Dzu


def _controller_float(sys):
    return tuple(np.atleast_2d(np.asarray(M, dtype=float)) for M in (sys.A, sys.B, sys.C, sys.D))


def closed_loop_matrix(
    design: ControllerDesign, master: Actuator | None = None, slave: Actuator | None = None, *, device: Device | None = None
) -> np.ndarray:
    """State matrix of the continuous interconnection, states ``[plant (n), controller]``.

    Solving ``u = -Cc xc - Dc L (Cp xp + Dp u)`` needs ``I + Dc L Dp`` invertible
    (well-posedness); a loop that is not well posed raises ParameterError.
    """
    ps = plant_ss(true_device(design, master, slave, device))
    Ap, Bp, Cp, Dp = ps.A, ps.Bu, ps.Cz, ps.Dzu
    Ac, Bc, Cc, Dc = _controller_float(design.ss)
    L = selector(design.inputs)
    M = np.eye(2) + Dc @ L @ Dp
    if abs(np.linalg.det(M)) < 1e-12:
        raise ParameterError("controller", design.preset, "a well-posed loop (I + D_c L D_p invertible)")
    Minv = np.linalg.inv(M)
    # u = Ku_p xp + Ku_c xc
    Ku_p = -Minv @ Dc @ L @ Cp
    Ku_c = -Minv @ Cc
    nc = Ac.shape[0]
    top = np.hstack([Ap + Bp @ Ku_p, Bp @ Ku_c])
    y_p = L @ (Cp + Dp @ Ku_p)
    y_c = L @ Dp @ Ku_c
    bottom = np.hstack([Bc @ y_p, Ac + Bc @ y_c]) if nc else np.zeros((0, ps.n_states))
    return np.vstack([top, bottom])


def exact_characteristic_polynomial(
    design: ControllerDesign, master: Actuator | None = None, slave: Actuator | None = None, *, device: Device | None = None
) -> list:
    """Characteristic polynomial of the continuous interconnection, exactly.

    Built from the exact minimal controller realization and the device's exact state space,
    both in the normalized variable ``sigma = s / w_ref`` (roots scale by ``1 / w_ref``,
    which changes neither their count at the origin nor the sign of their real parts).

    Returns
    -------
    list of fractions.Fraction
        Coefficients in descending powers of sigma, monic.
    """
    from fractions import Fraction

    real = design.realization
    Ap, Bp, Cp, Dp = exact_plant_ss(true_device(design, master, slave, device), real.w_ref)
    Lq = qq_matrix(selector_exact(design.inputs), len(design.inputs), 4)
    Ac, Bc, Cc, Dc = real.A, real.B, real.C, real.D
    try:
        Minv = (qq_eye(2) + Dc * Lq * Dp).inv()
    except ZeroDivisionError:
        raise ParameterError("controller", design.preset, "a well-posed loop (I + D_c L D_p invertible)") from None
    Ku_p = -(Minv * Dc * Lq * Cp)
    Ku_c = -(Minv * Cc)
    top = qq_hstack(Ap + Bp * Ku_p, Bp * Ku_c) if real.order else Ap + Bp * Ku_p
    if real.order:
        bottom = qq_hstack(Bc * Lq * (Cp + Dp * Ku_p), Ac + Bc * Lq * Dp * Ku_c)
        Acl = qq_vstack(top, bottom)
    else:
        Acl = top
    return [Fraction(int(c.p), int(c.q)) for c in reversed(Acl.charpoly().coeffs())]


def closed_loop_poles(
    design: ControllerDesign, master: Actuator | None = None, slave: Actuator | None = None, *, device: Device | None = None
) -> np.ndarray:
    """Poles [rad/s] of the whole continuous interconnection (internal stability)."""
    return np.linalg.eigvals(closed_loop_matrix(design, master, slave, device=device))


def _zoh_plant(device: Device, ts: float):
    ps = plant_ss(device)
    Ap, Bp = ps.A, ps.Bu
    n, m = Ap.shape[0], Bp.shape[1]
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = Ap * ts
    blk[:n, n:] = Bp * ts
    import scipy.linalg as sla  # here: the exact loop maps (analysis) need no scipy

    E = sla.expm(blk)
    return E[:n, :n], E[:n, n:], ps.Cz, ps.Dzu


def discrete_closed_loop_matrix(
    design: ControllerDesign,
    master: Actuator | None = None,
    slave: Actuator | None = None,
    delay: int = 0,
    *,
    device: Device | None = None,
) -> np.ndarray:
    """State matrix of the sampled-data loop at the design's sample time.

    Model: torques are held (ZOH) over each period; at sample k the encoders read ``th(t_k)``
    and the accelerometers ``acc(t_k^-)``, which the torque applied during the previous
    period drives (so there is no algebraic loop); the command computed at k is applied from
    ``t_{k+delay}`` on (``delay`` samples of computation delay, 0: immediately).

    States: plant (n), controller, the last ``delay + 1`` computed commands (2 each).
    """
    if design.discrete is None:
        raise ParameterError("ts", None, "a sample time (the design has no discretization)")
    if delay < 0:
        raise ParameterError("delay", delay, ">= 0 samples")
    ts = float(design.discrete.dt)
    Ad, Bd, Cz, Dz = _zoh_plant(true_device(design, master, slave, device), ts)
    Ac, Bc, Cc, Dc = _controller_float(design.discrete)
    L = selector(design.inputs)
    nc, npl = Ac.shape[0], Ad.shape[0]
    npipe = delay + 1  # pipe[0] = u[k-1], pipe[j] = u[k-1-j]
    N = npl + nc + 2 * npipe

    def step(X):
        xp, xc, pipe = X[:npl], X[npl : npl + nc], X[npl + nc :].reshape(npipe, 2)
        applied_prev = pipe[delay]  # torque held over the last period: u[k-1-delay]
        y = L @ (Cz @ xp + Dz @ applied_prev)
        u = -(Cc @ xc + Dc @ y) if nc else -(Dc @ y)
        applied = u if delay == 0 else pipe[delay - 1]
        xp_next = Ad @ xp + Bd @ applied
        xc_next = Ac @ xc + Bc @ y if nc else xc
        pipe_next = np.vstack([u[None, :], pipe[:-1]])
        return np.concatenate([xp_next, xc_next, pipe_next.ravel()])

    # the loop is linear: its state matrix has the images of the unit vectors as columns
    return np.column_stack([step(e) for e in np.eye(N)])


def discrete_closed_loop_poles(
    design: ControllerDesign,
    master: Actuator | None = None,
    slave: Actuator | None = None,
    delay: int = 0,
    *,
    device: Device | None = None,
) -> np.ndarray:
    """Poles (z-plane) of the sampled-data loop; stable iff all |z| < 1."""
    return np.linalg.eigvals(discrete_closed_loop_matrix(design, master, slave, delay, device=device))
