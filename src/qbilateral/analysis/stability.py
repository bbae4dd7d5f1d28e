"""Internal stability, continuous and sampled, nominal and over a grid of plant errors.

Why not simply "every closed-loop pole in the left half plane": in two-channel bilateral
control the *common-mode* position ``(th_m + th_s)/2`` is deliberately left free (the
operator sets it; only the difference and the torques are regulated).  The interconnection
therefore always has a pole at s = 0 (z = 1), and a second one where the controller
compensates the viscous friction (the 4ch DOB does), which no controller should remove.
The criterion used here is:

1. the position-synchronization map, from ``[d, xi]`` to ``th_m - th_s``, is asymptotically
   stable: its exact denominator is Hurwitz (Routh array in rational arithmetic);
2. every other closed-loop map -- ``u1 + d2``, ``u2 + d1``, the torques ``u`` from ``d``
   and from ``xi``, the sensitivity -- has a denominator ``s^k h(s)`` with ``h`` Hurwitz:
   poles at the origin only (the common mode: a constant common push accelerates the
   pair, and a friction-compensating controller then ramps its torque), tested exactly;
3. the characteristic polynomial of the whole interconnection, computed exactly from the
   exact controller realization and the exact plant, is ``s^k h(s)`` with ``h`` Hurwitz and
   ``k <= 2`` (common-mode position and velocity).  Exactness matters here: a double pole at
   the origin splits numerically by ~sqrt(round-off), into a pair with a positive real part.

For the sampled loop (numerical: the ZOH plant involves a matrix exponential), the k poles
nearest to z = 1 are the rigid-body ones (ZOH maps s = 0 to z = 1 exactly) and must lie
within 1e-6 of it, and every other pole must have |z| < 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..design import _rational as R
from ..design.plants import Actuator
from ..design.result import ControllerDesign
from .closedloop import closed_loop_poles, discrete_closed_loop_poles, exact_characteristic_polynomial, exact_loop, true_device

__all__ = ["is_hurwitz", "hurwitz_except_origin", "exact_map_stability", "StabilityReport", "stability", "robust_stability_grid"]


def is_hurwitz(coeffs) -> bool:
    """Exact Routh-Hurwitz test: True iff every root of the polynomial (coefficients in
    descending powers, rationals or ints) has a negative real part.

    Examples
    --------
    >>> is_hurwitz([1, 3, 3, 1]), is_hurwitz([1, 0, 1]), is_hurwitz([1, -1])
    (True, False, False)
    """
    c = [Fraction(x) for x in coeffs]
    while c and c[0] == 0:
        c.pop(0)
    if not c:
        return False
    if c[0] < 0:
        c = [-x for x in c]
    n = len(c) - 1
    if n == 0:
        return True
    if any(x <= 0 for x in c):  # necessary condition (and decides n <= 2)
        return False
    r0, r1 = c[0::2], c[1::2]
    first = [r0[0], r1[0]]
    for _ in range(n - 1):
        r1p = r1 + [Fraction(0)] * (len(r0) - len(r1))
        nxt = [(r1p[0] * r0[i + 1] - r0[0] * r1p[i + 1]) / r1p[0] for i in range(len(r0) - 1)]
        nxt = nxt or [Fraction(0)]
        if nxt[0] == 0:
            return False
        first.append(nxt[0])
        r0, r1 = r1, nxt
    return all(x > 0 for x in first[: n + 1])


def hurwitz_except_origin(coeffs) -> tuple[bool, int]:
    """``(h Hurwitz, k)`` for a polynomial ``s^k h(s)`` (coefficients descending)."""
    c = [Fraction(x) for x in coeffs]
    k = 0
    while len(c) > 1 and c[-1] == 0:
        c.pop()
        k += 1
    return is_hurwitz(c), k


def _common_denominator(rows) -> list:
    den = R.RING(1)
    for row in rows:
        for e in row:
            den = R.lcm(den, e.denom)
    return R.numer_denom_coeffs(R.FIELD(den))[0]


def exact_map_stability(loop) -> dict:
    """Criteria 1 and 2, exactly: ``{map: {"hurwitz": bool, "origin_poles": k}}``."""
    bil = loop.bilateral.to_list()
    groups = {
        "th_m - th_s": [bil[0]],
        "u + swap(d)": bil[1:],
        "u_from_d": loop.Q_real.to_list(),
        "u_from_noise": loop.u_from_noise.to_list(),
        "sensitivity": loop.S.to_list(),
    }
    out = {}
    for name, rows in groups.items():
        ok, k = hurwitz_except_origin(_common_denominator(rows))
        out[name] = {"hurwitz": ok, "origin_poles": k}
    return out


def _maps_ok(maps: dict) -> bool:
    sync = maps["th_m - th_s"]
    return sync["hurwitz"] and sync["origin_poles"] == 0 and all(m["hurwitz"] for m in maps.values())


@dataclass
class StabilityReport:
    """Outcome of :func:`stability`.

    Attributes
    ----------
    stable : bool
        Continuous criterion 1 and 2 of the module docstring (and the sampled one when
        the design has a sample time).
    maps : dict
        Criteria 1 and 2 per map: ``{"hurwitz": bool, "origin_poles": k}``.
    poles : ndarray
        Continuous interconnection poles [rad/s].
    origin_poles : int
        Number of them at s = 0 (common-mode rigid-body motion), counted exactly.
    max_real_other : float
        Largest real part among the other poles [rad/s].
    discrete_poles : ndarray or None
        Sampled-loop poles (z-plane).
    discrete_max_abs_other : float or None
        Largest |z| among the poles other than z = 1.
    discrete_stable : bool or None
    """

    stable: bool
    maps: dict
    poles: np.ndarray
    origin_poles: int
    max_real_other: float
    discrete_poles: np.ndarray | None = None
    discrete_unit_poles: int | None = None
    discrete_max_abs_other: float | None = None
    discrete_stable: bool | None = None
    continuous_stable: bool = field(default=False)


def stability(
    design: ControllerDesign,
    master: Actuator | None = None,
    slave: Actuator | None = None,
    delay: int = 0,
    exact_maps: bool = True,
    *,
    device=None,
) -> StabilityReport:
    """Internal stability of ``design`` with a plant (nominal by default).

    Parameters
    ----------
    master, slave : Actuator, optional
        Rigid true sides replacing the design's nominal ones.
    device : qbilateral.device.Device, optional
        The true device instead (any sides; not with ``master``/``slave``).
    delay : int
        Computation delay [samples] of the sampled loop.
    exact_maps : bool
        Run criteria 1 and 2 (exact rational maps, slower); the grid scan switches them off
        and relies on criterion 3 (exact characteristic polynomial) alone.
    """
    device = true_device(design, master, slave, device)
    poles = closed_loop_poles(design, device=device)
    h_ok, k = hurwitz_except_origin(exact_characteristic_polynomial(design, device=device))
    at0 = np.argsort(np.abs(poles))[:k]
    others = np.delete(poles, at0)
    max_re = float(np.max(others.real)) if others.size else -np.inf
    maps = exact_map_stability(exact_loop(design, device=device)) if exact_maps else {}
    cont = bool(h_ok and k <= 2 and (not maps or _maps_ok(maps)))
    rep = StabilityReport(cont, maps, poles, k, max_re, continuous_stable=cont)
    if design.discrete is not None:
        zp = discrete_closed_loop_poles(design, delay=delay, device=device)
        near1 = np.argsort(np.abs(zp - 1.0))[:k]
        rest = np.delete(zp, near1)
        zmax = float(np.max(np.abs(rest))) if rest.size else 0.0
        unit_ok = bool(np.all(np.abs(zp[near1] - 1.0) < 1e-6))
        rep.discrete_poles = zp
        rep.discrete_unit_poles = k
        rep.discrete_max_abs_other = zmax
        rep.discrete_stable = bool(zmax < 1.0 and unit_ok)
        rep.stable = cont and rep.discrete_stable
    return rep


def robust_stability_grid(
    design: ControllerDesign,
    j_errors=np.linspace(-0.5, 1.0, 7),
    b_errors=np.linspace(-0.5, 1.0, 7),
    delay: int = 0,
    *,
    device=None,
) -> dict:
    """Stability over relative errors of the true J and B (both sides alike).

    ``J_true = J_n (1 + j_error)`` for every inertia of the device (``device``, default the
    design's nominal one), ``B_true = B_n (1 + b_error)`` for every viscous damping (a
    two-inertia side's shaft damping included); the default grid spans -50 % to +100 %.
    An ``lti`` side has no named inertia and refuses (ParameterError).

    Returns
    -------
    dict with ``j_errors``, ``b_errors`` (lists), ``stable`` (bool grid, rows = J error),
    ``max_real_other`` and, when sampled, ``discrete_max_abs_other`` (float grids).
    """
    base = device if device is not None else design.device
    st, mre, zmx = [], [], []
    for je in j_errors:
        st.append([]), mre.append([]), zmx.append([])
        for be in b_errors:
            rep = stability(design, delay=delay, exact_maps=False, device=base.scaled(1 + je, 1 + be))
            st[-1].append(bool(rep.stable))
            mre[-1].append(rep.max_real_other)
            zmx[-1].append(rep.discrete_max_abs_other)
    out = {
        "j_errors": [float(x) for x in j_errors],
        "b_errors": [float(x) for x in b_errors],
        "stable": st,
        "max_real_other": mre,
    }
    if design.discrete is not None:
        out["discrete_max_abs_other"] = zmx
    return out
