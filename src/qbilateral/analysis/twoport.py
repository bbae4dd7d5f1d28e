"""The closed-loop teleoperator as a two-port: the hybrid matrix H(s), continuous (exact over
Q(s)) and sampled (the 5 kHz loop's frequency response), and the transparency measures.

Port convention (Hannaford 1989, Lawrence 1993; docs/two-port.md), power-conjugate pairs
(velocity [rad/s], torque [N m]) at the contact points:

    [F_h ]          [V_h]          F_h = -d_m   torque the operator applies to the master
    [-V_e] = H(s)   [F_e],         V_h = omc_m  master contact velocity
                                   F_e =  d_s   torque the slave applies to the environment
                                   V_e = omc_s  slave contact velocity

so ``F_h V_h`` is the power into port 1 and ``F_e (-V_e)`` the power into port 2 (the
electrical h-parameters ``[V1; I2] = H [I1; V2]`` with force ~ voltage, velocity ~
current).  The ideal teleoperator scaled as docs/scaling.md (``th_m - alpha th_s -> 0``,
``d_m + beta d_s -> 0``) is ``H_ideal = [[0, beta], [-1/alpha, 0]]``; with it the operator
feels ``Z_t = (beta/alpha) Z_e``.

H is solved exactly with the hybrid terminations (:func:`exact_hybrid`), from the device's
own maps (any device).  Where the admittance ``Y`` (``[V_h; V_e] = Y [F_h; F_e]``, the
velocity rows of ``exact_loop``'s ``contact_from_d``) exists,

    h11 = 1/y11,  h12 = -y12/y11,  h21 = -y21/y11,  h22 = -det(Y)/y11,

which the sampled response uses.

Sampled data (:func:`sampled_hybrid_response`): the discrete controller, ZOH torques, the
computation delay and the sampling of docs/conventions.md; the response at omega is the
fundamental (same-frequency) component of the steady state under sinusoidal port inputs,
computed exactly (docs/two-port.md, "Sampled two-port").
"""

from __future__ import annotations

import numpy as np

from .._errors import ParameterError, check_int_range
from ..design import _rational as R
from ..design._qs import RationalMatrix
from .closedloop import _controller_float, _selector_exact, _zoh_plant, selector, true_device
from .frequency import frequency_response
from .interconnection import plant_maps, plant_ss

__all__ = [
    "HYBRID_NAMES",
    "hybrid_from_admittance",
    "exact_hybrid",
    "ideal_hybrid",
    "design_scales",
    "hybrid_response",
    "sampled_hybrid_response",
    "sampled_loop_gain",
    "analysis_grid",
    "deviation",
    "tracking_bandwidth",
    "transmitted_impedance",
    "environment_impedance",
    "dc_hybrid",
]

#: Names of the hybrid elements (row-major) and their units.
HYBRID_NAMES = (("h11", "N m s/rad"), ("h12", "1"), ("h21", "1"), ("h22", "rad/(N m s)"))


def hybrid_from_admittance(y11, y12, y21, y22):
    """Hybrid elements from the admittance ``[V_h; V_e] = Y [F_h; F_e]`` (exact field
    elements or complex arrays alike)."""
    return 1 / y11, -y12 / y11, -y21 / y11, -(y11 * y22 - y12 * y21) / y11


def exact_hybrid(design, master=None, slave=None, *, device=None) -> RationalMatrix:
    """The exact hybrid matrix ``H(s)`` (2 x 2 over Q(s)) of ``design`` with the true plant.

    Solved with the hybrid terminations themselves (the master's contact velocity ``V_h``
    and the slave's torque ``F_e = d_s`` given; ``u`` and ``d_m = -F_h`` unknown), from the
    device's exact maps (:func:`~qbilateral.analysis.interconnection.plant_maps`, as
    :func:`~qbilateral.analysis.closedloop.exact_loop` uses them):

        (I + C L G_u) u + C L G_d[:, m] d_m = -C L G_d[:, s] F_e
        W_u[omc_m] u + W_d[omc_m, m] d_m    = V_h - W_d[omc_m, s] F_e

    so an ideal two-port (``h11 = 0``, no admittance form) is computed as well.  ``design``
    needs only ``C`` and ``inputs`` (and ``device`` when ``device`` is not given), so a
    controller written by hand works too.  Raises ParameterError when the terminated
    system is singular.
    """
    dev = device if device is not None else true_device(design, master, slave, None)
    pm = plant_maps(dev)
    L = _selector_exact(design.inputs)  # exact rows, scaled MISO inputs ("th_m - 0.5 th_s") too
    CL = design.C * L
    A = R.eye(2) + CL * pm.Gu
    CLGd = (CL * pm.Gd).to_list()
    Wu, Wd = pm.Wu.to_list(), pm.Wd.to_list()
    Al = A.to_list()
    M = R.matrix([[Al[0][0], Al[0][1], CLGd[0][0]], [Al[1][0], Al[1][1], CLGd[1][0]], [Wu[2][0], Wu[2][1], Wd[2][0]]])
    # right-hand sides for the inputs V_h (column 0) and F_e (column 1)
    rhs = R.matrix([[0, -CLGd[0][1]], [0, -CLGd[1][1]], [1, -Wd[2][1]]])
    X = (R.inverse(M, "terminated two-port (velocity-driven master)") * rhs).to_list()  # rows u_m, u_s, d_m
    h = [[-X[2][0], -X[2][1]], [None, None]]
    for j in range(2):  # -V_e = -(W_u u + W_d d)[omc_s]
        d_s = R.FIELD(j)  # F_e = 1 in column 1
        v_e = Wu[3][0] * X[0][j] + Wu[3][1] * X[1][j] + Wd[3][0] * X[2][j] + Wd[3][1] * d_s
        h[1][j] = -v_e
    return R.matrix(h)


def ideal_hybrid(position_scale: float = 1.0, force_scale: float = 1.0) -> RationalMatrix:
    """The ideal hybrid matrix of a teleoperator scaled as docs/scaling.md (exact):
    ``th_m - alpha th_s -> 0`` (``alpha = position_scale``: ``V_e = V_h / alpha``) and
    ``d_m + beta d_s -> 0`` (``beta = force_scale``: ``F_h = beta F_e``), so

        H_ideal = [[0, beta], [-1/alpha, 0]],     Z_t = (beta / alpha) Z_e.
    """
    alpha, beta = R.exact(position_scale, "position_scale"), R.exact(force_scale, "force_scale")
    for name, v, given in (("position_scale", alpha, position_scale), ("force_scale", beta, force_scale)):
        if not v > 0:
            raise ParameterError(name, given, "> 0 (docs/scaling.md)")
    return R.matrix([[0, R.FIELD(beta)], [R.FIELD(-1 / alpha), 0]])


def design_scales(design) -> tuple:
    """``(alpha, beta)`` of a design (docs/scaling.md; 1, 1 when it has none)."""
    p = getattr(design, "parameters", None) or {}
    return float(p.get("position_scale", 1.0) or 1.0), float(p.get("force_scale", 1.0) or 1.0)


def dc_hybrid(H: RationalMatrix) -> list:
    """Exact values ``H(0)`` as fractions.Fraction (``None`` where an element has a pole at
    s = 0)."""
    out = []
    for row in H.to_list():
        out.append([])
        for e in row:
            num, den = R.numer_denom_coeffs(e)
            out[-1].append(None if den[-1] == 0 else num[-1] / den[-1])
    return out


def hybrid_response(H: RationalMatrix, omega, w_ref: float | None = None) -> np.ndarray:
    """``H(j omega)``, complex, shape ``(2, 2, len(omega))``."""
    return frequency_response(H, omega, w_ref)


def analysis_grid(design, points: int = 400, w_min: float | None = None, w_max: float | None = None) -> np.ndarray:
    """Log-spaced angular frequencies [rad/s]: from ``w_ref / 1000`` to ``100 w_ref``, and
    below the Nyquist frequency ``pi / ts`` (at most 0.999 of it) when the design is sampled."""
    points = check_int_range("points", points, 8, 100000)
    w_ref = float(design.realization.w_ref)
    lo = w_ref * 1e-3 if w_min is None else float(w_min)
    hi = w_ref * 1e2 if w_max is None else float(w_max)
    if design.discrete is not None:
        hi = min(hi, 0.999 * np.pi / float(design.discrete.dt))
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ParameterError("frequency range", f"[{lo:g}, {hi:g}] rad/s", "0 < w_min < w_max (below the Nyquist frequency when sampled)")
    return np.logspace(np.log10(lo), np.log10(hi), points)


# ---------------------------------------------------------------- sampled-data two-port ----


def _resolvent_apply(A, B, s_values):
    """``(s I - A)^-1 B`` for every s, shape ``(len(s), n, m)`` (batched solve)."""
    n = A.shape[0]
    M = s_values[:, None, None] * np.eye(n)[None] - A[None]
    return np.linalg.solve(M, np.broadcast_to(B, (len(s_values),) + B.shape))


def _sampled_parts(design, device, delay: int, omega):
    """Per frequency: continuous plant maps, the ZOH-equivalent sensor map, the controller."""
    if design.discrete is None:
        raise ParameterError("ts", None, "a sample time (the design has no discretization)")
    delay = check_int_range("delay", delay, 0, 100000)
    ts = float(design.discrete.dt)
    omega = np.asarray(omega, dtype=float)
    ps = plant_ss(device)
    Ad, Bd_, Cz, Dzu = _zoh_plant(device, ts)
    Ac, Bc, Cc, Dc = _controller_float(design.discrete)
    L = selector(design.inputs)
    s = 1j * omega
    z = np.exp(s * ts)
    # continuous maps at j omega (the port inputs are continuous sinusoids)
    Xu = _resolvent_apply(ps.A, ps.Bu, s)
    Xd = _resolvent_apply(ps.A, ps.Bd, s)
    Gd = ps.Cz @ Xd + ps.Dzd
    Wu = ps.Cw @ Xu + ps.Dwu
    Wd = ps.Cw @ Xd + ps.Dwd
    # sampled sensors from the applied (held) torque: z_k = Cz x_k + Dzu u_applied[k-1]
    zinv = 1 / z
    Guz = (Cz @ _resolvent_apply(Ad, Bd_, z) + Dzu[None] * zinv[:, None, None]) * (zinv**delay)[:, None, None]
    nc = Ac.shape[0]
    K = (Cc @ _resolvent_apply(Ac, Bc, z) if nc else 0) + Dc[None]
    # the fundamental of a held staircase u_k = U z^k is U (1 - e^{-j w ts}) / (j w ts)
    hold = (1 - zinv) / (s * ts)
    return Gd, Wu, Wd, Guz, K, L, hold, zinv**delay


def sampled_hybrid_response(design, omega, master=None, slave=None, *, device=None, delay: int = 0) -> np.ndarray:
    """The sampled-data loop's hybrid matrix at ``omega`` [rad/s] (below ``pi / ts``).

    The discrete controller runs at ``ts`` on the sampled sensors (docs/conventions.md,
    "Sampling model"), its torque is held (ZOH) and applied ``delay`` samples late.  For a
    sinusoidal reaction torque ``d e^{j w t}`` the sensor samples are ``G_d(jw) d z^k``
    (``z = e^{j w ts}``), the torques ``u_k = U z^k`` with

        U = -(I + K(z) L G_zoh(z) z^-delay)^-1 K(z) L G_d(jw) d,

    ``G_zoh(z) = C_z (zI - A_d)^-1 B_d + D_zu z^-1`` the ZOH equivalent of the sensors
    (the accelerometer reads the torque held during the previous period), and the contact
    points' fundamental ``W(jw) = W_d(jw) + W_u(jw) h(jw) z^-delay U`` with the hold's
    fundamental ``h = (1 - z^-1)/(j w ts)``.  The other harmonics (``w + m 2 pi/ts``) are
    outside H.  Returns complex ``(2, 2, len(omega))``.
    """
    dev = true_device(design, master, slave, device)
    Gd, Wu, Wd, Guz, K, L, hold, zd = _sampled_parts(design, dev, delay, omega)
    n = len(omega)
    KL = K @ L[None]
    M = np.eye(2)[None] + KL @ Guz
    U = -np.linalg.solve(M, KL @ Gd)
    W = Wd + Wu @ U * (hold * zd)[:, None, None]
    y11, y12, y21, y22 = -W[:, 2, 0], W[:, 2, 1], -W[:, 3, 0], W[:, 3, 1]
    h = hybrid_from_admittance(y11, y12, y21, y22)
    out = np.empty((2, 2, n), dtype=complex)
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = h
    return out


def sampled_loop_gain(design, omega, master=None, slave=None, *, device=None, delay: int = 0) -> np.ndarray:
    """The sampled loop ``K(z) L G_zoh(z) z^-delay`` (2 x 2 per frequency, shape
    ``(len(omega), 2, 2)``): the return ratio at the actuator inputs (``u = -loop u``)."""
    dev = true_device(design, master, slave, device)
    _, _, _, Guz, K, L, _, _ = _sampled_parts(design, dev, delay, omega)
    return K @ L[None] @ Guz


# --------------------------------------------------------------- transparency measures ----


def deviation(resp: np.ndarray, ideal: np.ndarray) -> dict:
    """Per element ``|h_ij - ideal_ij|`` and, where the ideal is non-zero, the relative
    deviation ``|h_ij / ideal_ij - 1|`` (arrays over the grid)."""
    out = {}
    for k, (name, _) in enumerate(HYBRID_NAMES):
        i, j = divmod(k, 2)
        d = np.abs(resp[i, j] - ideal[i, j])
        out[name] = {"absolute": d, "relative": (d / abs(ideal[i, j])) if ideal[i, j] != 0 else None}
    return out


def tracking_bandwidth(omega, element: np.ndarray, ideal: complex, tolerance: float = 0.1) -> dict:
    """The lowest frequency [rad/s] where ``|h/ideal - 1| > tolerance`` (``"deviation"``) and
    where ``|h/ideal| < 1/sqrt(2)`` (``"minus_3db"``); ``None`` when it does not happen on the
    grid (the bandwidth is beyond ``omega[-1]``).  Between grid points the crossing is
    interpolated linearly in log frequency."""
    ratio = element / ideal
    out = {}
    for key, metric, limit in (("deviation", np.abs(ratio - 1), tolerance), ("minus_3db", -np.abs(ratio), -1 / np.sqrt(2))):
        bad = np.nonzero(metric > limit)[0]
        if bad.size == 0:
            out[key] = None
        elif bad[0] == 0:
            out[key] = float(omega[0])
        else:
            k = bad[0]
            a, b = metric[k - 1] - limit, metric[k] - limit
            t = a / (a - b) if a != b else 1.0
            out[key] = float(10 ** (np.log10(omega[k - 1]) + t * (np.log10(omega[k]) - np.log10(omega[k - 1]))))
    return out


def environment_impedance(omega, stiffness: float, damping: float = 0.0) -> np.ndarray:
    """Kelvin-Voigt environment ``Z_e = B_e + K_e / s`` [N m s/rad] at ``s = j omega``."""
    return damping + stiffness / (1j * np.asarray(omega, dtype=float))


def transmitted_impedance(resp: np.ndarray, Ze) -> np.ndarray:
    """``Z_t = (h11 + (h11 h22 - h12 h21) Z_e) / (1 + h22 Z_e)`` [N m s/rad]: the impedance
    the operator feels with the environment ``Z_e`` at the slave (``F_e = Z_e V_e``)."""
    h11, h12, h21, h22 = resp[0, 0], resp[0, 1], resp[1, 0], resp[1, 1]
    return (h11 + (h11 * h22 - h12 * h21) * Ze) / (1 + h22 * Ze)
