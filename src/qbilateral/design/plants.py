"""Nominal actuator models and the plant matrices of every formulation.

Each side (master, slave) is a rigid rotor (paper (1), (2)):

    J th'' + B th' = tau - d          [J: kg m^2, B: N m s/rad, tau, d: N m, th: rad]

so the position plant is ``P = 1 / (J s^2 + B s)``.  The formulations of the paper use it as

- MIMO (21):          ``P = diag(P_m, P_s)``            outputs ``[th_m, th_s]``
- MISO (35):          ``P = [P_m, -P_s]``               output  ``th_m - th_s``
- divided MIMO (55)-(56): ``P1 = diag(s/(J_m s + B_m), s/(J_s s + B_s))`` (torque to
  acceleration) and ``P2 = I / s^2`` (acceleration to position)
- divided MISO (64)-(65): ``P1 = [s/(J_m s + B_m), -s/(J_s s + B_s)]``, ``P2 = 1/s^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._errors import check_quantity
from . import _rational as R
from ._qs import RationalMatrix

__all__ = [
    "Actuator",
    "position_tf",
    "acceleration_tf",
    "plant_mimo",
    "plant_miso",
    "divided_plant_mimo",
    "divided_plant_miso",
    "PAPER_NOMINAL",
]


@dataclass(frozen=True)
class Actuator:
    """A rigid rotor ``J th'' + B th' = tau - d``.

    Parameters
    ----------
    inertia : float
        J in kg m^2, in [1e-12, 1e6].
    damping : float
        Viscous friction B in N m s/rad, 0 or in [1e-12, 1e6].
    name : str
        Used in error messages (``"Jm"`` for the master's inertia, and so on).

    Examples
    --------
    >>> Actuator(5.1e-5, 1.77e-4).inertia
    5.1e-05
    """

    inertia: float
    damping: float
    name: str = ""

    def __post_init__(self):
        tag = self.name
        # the project's physical ranges (qbilateral._errors.QUANTITIES): J = 1e-320 would pass
        # "> 0" and then overflow the algebra's floats
        object.__setattr__(self, "inertia", check_quantity(f"J{tag}", self.inertia, "inertia"))
        object.__setattr__(self, "damping", check_quantity(f"B{tag}", self.damping, "damping"))


#: The paper's nominal model (Section V): J_n = 5.10e-5 kg m^2, B_n = 1.77e-4 N m s/rad.
PAPER_NOMINAL = Actuator(5.10e-5, 1.77e-4)


def position_tf(act: Actuator):
    """``1 / (J s^2 + B s)``: net torque [N m] to position [rad], exact."""
    J, B = R.const(act.inertia), R.const(act.damping)
    return 1 / (J * R.S**2 + B * R.S)


def acceleration_tf(act: Actuator):
    """``s / (J s + B)``: net torque [N m] to angular acceleration [rad/s^2], exact."""
    J, B = R.const(act.inertia), R.const(act.damping)
    return R.S / (J * R.S + B)


def plant_mimo(master: Actuator, slave: Actuator) -> RationalMatrix:
    """(21): ``diag(P_m, P_s)``, inputs ``[tau_m, tau_s]``, outputs ``[th_m, th_s]``."""
    return R.diag([position_tf(master), position_tf(slave)])


def plant_miso(master: Actuator, slave: Actuator) -> RationalMatrix:
    """(35): ``[P_m, -P_s]``, output ``th_m - th_s``."""
    return R.matrix([[position_tf(master), -position_tf(slave)]])


def divided_plant_mimo(master: Actuator, slave: Actuator) -> tuple[RationalMatrix, RationalMatrix]:
    """(55), (56): ``P1 = diag(s/(J s + B))`` and ``P2 = I/s^2``."""
    P1 = R.diag([acceleration_tf(master), acceleration_tf(slave)])
    P2 = R.diag([1 / R.S**2, 1 / R.S**2])
    return P1, P2


def divided_plant_miso(master: Actuator, slave: Actuator) -> tuple[RationalMatrix, RationalMatrix]:
    """(64), (65): ``P1 = [s/(J_m s + B_m), -s/(J_s s + B_s)]`` and ``P2 = 1/s^2``."""
    P1 = R.matrix([[acceleration_tf(master), -acceleration_tf(slave)]])
    P2 = R.matrix([[1 / R.S**2]])
    return P1, P2
