"""Q-parameterized synthesis, exact.

- Two-degree-of-freedom loop (paper (7)): ``u = r - C (y + xi)``, ``y = P (u - d)``.
  With ``S = (I + C P)^-1`` and ``Q = S C P`` (the map from d to u), solving for C gives (12):

      C = (I - Q)^-1 Q P^+,     P^+ = P^T (P P^T)^-1   (P is m x n, n >= m, Q is n x n)

- Divided plant (paper (40)-(48)): ``omega = P1 (u - d)`` (intermediate signal, acceleration),
  ``y = P2 omega`` (position), ``u = r - C1 (omega + xi1) - C2 (y + xi2)``.  With
  ``Q1 - Q2 = Delta^-1 C1 P1`` and ``Q2 = Delta^-1 C2 P2 P1``:

      C1 = (I - Q1)^-1 (Q1 - Q2) P1^+,    C2 = (I - Q1)^-1 Q2 P1^+ P2^+

All arithmetic is in Q(s): common factors cancel exactly (docs/paper-values.md: Closed forms).
"""

from __future__ import annotations

from .._errors import ParameterError
from . import _rational as R
from ._qs import RationalMatrix

__all__ = ["q_controller", "divided_q_controllers"]


def _check_square(Q: RationalMatrix, n: int, what: str):
    if Q.shape != (n, n):
        raise ParameterError(f"{what} shape", f"{Q.shape[0]}x{Q.shape[1]}", f"{n}x{n} (inputs x inputs)")


def q_controller(P: RationalMatrix, Q: RationalMatrix) -> RationalMatrix:
    """``C = (I - Q)^-1 Q P^+`` ((12), (13)) for an m x n plant, n >= m.

    Parameters
    ----------
    P : RationalMatrix over Q(s), m x n
        Nominal plant from the n inputs (torques) to the m outputs.
    Q : RationalMatrix over Q(s), n x n
        Design complementary sensitivity (map from input disturbance to input).

    Returns
    -------
    RationalMatrix, n x m
        The controller, used as ``u = -C y``.

    Examples
    --------
    >>> from qbilateral.design import plants, qfilters, _rational as R
    >>> P = plants.plant_miso(plants.PAPER_NOMINAL, plants.PAPER_NOMINAL)
    >>> Qp = qfilters.lowpass(700)
    >>> C = q_controller(P, qfilters.offdiagonal_q(Qp, Qp))
    >>> R.to_expr(C.to_list()[0][0])
    147*(s + 350)*(17*s + 59)/(100*s*(s + 1400))
    """
    m, n = P.shape
    _check_square(Q, n, "Q")
    return R.inverse(R.eye(n) - Q, "I - Q") * Q * R.pseudo_inverse(P, "P")


def divided_q_controllers(
    P1: RationalMatrix, P2: RationalMatrix, Q1: RationalMatrix, Q2: RationalMatrix
) -> tuple[RationalMatrix, RationalMatrix]:
    """``(C1, C2)`` of (47), (48).

    Parameters
    ----------
    P1 : m x n, inputs (torques) to intermediate signal (acceleration).
    P2 : o x m, intermediate signal to output (position).
    Q1, Q2 : n x n design complementary sensitivities.

    Returns
    -------
    C1 : n x m, acting on the intermediate signal (``u = -C1 omega - C2 y``).
    C2 : n x o, acting on the output.
    """
    m, n = P1.shape
    _check_square(Q1, n, "Q1")
    _check_square(Q2, n, "Q2")
    left = R.inverse(R.eye(n) - Q1, "I - Q1")
    P1p = R.pseudo_inverse(P1, "P1")
    P2p = R.pseudo_inverse(P2, "P2")
    return left * (Q1 - Q2) * P1p, left * Q2 * P1p * P2p
