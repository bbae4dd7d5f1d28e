"""The plant side of the closed loop, for any device: one interconnection, float and exact.

A device (:class:`qbilateral.device.Device`) has per side the inputs ``[tau, tau_ext]`` and
the outputs ``[th_enc, th_contact, om_contact, acc]`` (docs/device-schema.md).  The loop sees
them as (docs/conventions.md, "Signs"):

- ``u = [tau_m, tau_s]`` [N m]: the controller's torque commands (the motors' ``tau``);
- ``d = [d_m, d_s] = -[tau_ext_m, tau_ext_s]`` [N m]: the reaction (disturbance) torques of
  the paper, ``J th'' + B th' = u - d`` for a rigid side;
- ``z = [acc_m, acc_s, th_m, th_s]`` [rad/s^2, rad]: the sensors (each side's ``acc`` and
  ``th_enc``), which the controller reads through ``y = L z``;
- ``w = [thc_m, thc_s, omc_m, omc_s]`` [rad, rad/s]: the contact points, where the operator
  and the environment act (the rows of the bilateral map and of the two-port).

so that ``z = G_u u + G_d d`` and ``w = W_u u + W_d d``.  For a rigid side the contact point
is the rotor, ``G_d = -G_u`` and ``W = [P; s P]``; for a two-inertia side ``d`` enters at the
load and ``u`` at the motor, so the two differ.  The state space stacks the master's states
on the slave's (for rigid sides ``[th_m, om_m, th_s, om_s]``).

:mod:`qbilateral.analysis.closedloop` closes the loop with the controller from these maps
alone, so every analysis takes any device.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from flint import fmpq

from ..design import _rational as R
from ..design._qs import RationalMatrix, qq_matrix
from ..device import Device
from ..device.sides import INPUTS, OUTPUTS

__all__ = ["SENSORS", "CONTACTS", "PlantMaps", "plant_maps", "PlantStateSpace", "plant_ss", "exact_plant_ss"]

#: The physical sensor signals z, in order.
SENSORS = ("acc_m", "acc_s", "th_m", "th_s")
#: The contact-point signals w, in order.
CONTACTS = ("thc_m", "thc_s", "omc_m", "omc_s")

# (device output port, side index) of each row of z and of w
_Z_ROWS = (("acc", 0), ("acc", 1), ("th_enc", 0), ("th_enc", 1))
_W_ROWS = (("th_contact", 0), ("th_contact", 1), ("om_contact", 0), ("om_contact", 1))
_TAU, _EXT = INPUTS.index("tau"), INPUTS.index("tau_ext")


@dataclass(frozen=True)
class PlantMaps:
    """Exact 4 x 2 transfer matrices over Q(s) of a device in the loop's signals.

    Attributes
    ----------
    Gu, Gd : sensors ``z`` from ``u`` and from ``d``.
    Wu, Wd : contact points ``w`` from ``u`` and from ``d``.
    """

    Gu: RationalMatrix
    Gd: RationalMatrix
    Wu: RationalMatrix
    Wd: RationalMatrix


def _rows(device: Device, rows, column: int, sign: int) -> RationalMatrix:
    T = [side.transfer_matrix().to_list() for side in device.sides()]
    zero = R.FIELD(0)
    out = []
    for port, i in rows:
        e = T[i][OUTPUTS.index(port)][column]
        out.append([sign * e if j == i else zero for j in range(2)])
    return R.matrix(out)


def plant_maps(device: Device) -> PlantMaps:
    """The exact maps ``G_u, G_d, W_u, W_d`` of ``device`` (the sides' own resolvents)."""
    return PlantMaps(
        _rows(device, _Z_ROWS, _TAU, 1),
        _rows(device, _Z_ROWS, _EXT, -1),
        _rows(device, _W_ROWS, _TAU, 1),
        _rows(device, _W_ROWS, _EXT, -1),
    )


@dataclass(frozen=True)
class PlantStateSpace:
    """``x' = A x + Bu u + Bd d``, ``z = Cz x + Dzu u + Dzd d``, ``w = Cw x + Dwu u + Dwd d``
    (float arrays; the states of the master, then of the slave)."""

    A: np.ndarray
    Bu: np.ndarray
    Bd: np.ndarray
    Cz: np.ndarray
    Dzu: np.ndarray
    Dzd: np.ndarray
    Cw: np.ndarray
    Dwu: np.ndarray
    Dwd: np.ndarray
    state_names: tuple

    @property
    def n_states(self) -> int:
        return self.A.shape[0]


def _stack(device: Device, matrices, zero, asarray):
    """Block-diagonal stacking of the two sides' (A, B, C, D) in the loop's signals."""
    (Am, Bm, Cm, Dm), (As, Bs, Cs, Ds) = matrices
    nm, ns = len(Am), len(As)
    n = nm + ns
    A = [[zero] * n for _ in range(n)]
    for i in range(nm):
        A[i][:nm] = list(Am[i])
    for i in range(ns):
        A[nm + i][nm:] = list(As[i])
    sides = ((Bm, Cm, Dm, 0), (Bs, Cs, Ds, nm))
    Bu = [[zero, zero] for _ in range(n)]
    Bd = [[zero, zero] for _ in range(n)]
    for j, (B, _, _, off) in enumerate(sides):
        for i in range(len(B)):
            Bu[off + i][j] = B[i][_TAU]
            Bd[off + i][j] = -B[i][_EXT]

    def out(rows):
        Cx = [[zero] * n for _ in rows]
        Du = [[zero, zero] for _ in rows]
        Dd = [[zero, zero] for _ in rows]
        for r, (port, j) in enumerate(rows):
            _, C, D, off = sides[j]
            k = OUTPUTS.index(port)
            for i in range(len(C[k])):
                Cx[r][off + i] = C[k][i]
            Du[r][j] = D[k][_TAU]
            Dd[r][j] = -D[k][_EXT]
        return Cx, Du, Dd

    Cz, Dzu, Dzd = out(_Z_ROWS)
    Cw, Dwu, Dwd = out(_W_ROWS)
    return tuple(asarray(M) for M in (A, Bu, Bd, Cz, Dzu, Dzd, Cw, Dwu, Dwd))


def plant_ss(device: Device) -> PlantStateSpace:
    """The device's float state space in the loop's signals."""
    mats = [side.state_space() for side in device.sides()]
    names = tuple(f"{tag}.{n}" for tag, side in zip(("master", "slave"), device.sides()) for n in side.state_names())
    arrays = _stack(device, [[M.tolist() for M in side] for side in mats], 0.0, lambda M: np.array(M, dtype=float).reshape(len(M), -1))
    return PlantStateSpace(*arrays, state_names=names)


def exact_plant_ss(device: Device, w_ref=None) -> tuple:
    """``(A, Bu, Cz, Dzu)`` over Q (FLINT ``fmpq_mat``), exact, in the normalized variable
    ``sigma = s / w_ref`` when ``w_ref`` (an exact rational) is given: ``A / w_ref``,
    ``Bu / w_ref`` (the time scaling the exact characteristic polynomial uses)."""
    mats = [[[[fmpq(x.numerator, x.denominator) for x in row] for row in M] for M in side._exact_matrices()] for side in device.sides()]
    A, Bu, _, Cz, Dzu, _, _, _, _ = _stack(device, mats, fmpq(0), lambda M: M)
    n = len(A)
    k = fmpq(1) if w_ref is None else 1 / fmpq(w_ref)
    A = qq_matrix([[x * k for x in row] for row in A], n, n)
    Bu = qq_matrix([[x * k for x in row] for row in Bu], n, 2)
    return A, Bu, qq_matrix(Cz, 4, n), qq_matrix(Dzu, 4, 2)
