"""Complementary-sensitivity filters Q' and the Q matrices of the paper.

The paper's filter (32):

    Q'(s) = (a1 s + a0) / (s^3 + a2 s^2 + a1 s + a0),   a2 = 2 wc, a1 = 2 wc^2, a0 = wc^3

has the third-order Butterworth denominator ``(s + wc)(s^2 + wc s + wc^2)`` and keeps the two
lowest-order denominator terms as numerator, so ``1 - Q' = s^2 (s + 2 wc) / den``: a double
zero at s = 0 that cancels the plant's integrator and gives zero steady-state error.

:func:`lowpass` generalizes it: a denominator of order ``n`` (Butterworth or binomial,
cutoff ``wc``) and the numerator made of its ``k`` lowest-order terms, so that ``1 - Q'``
has a zero of multiplicity ``k`` at s = 0 and ``Q'`` a relative degree ``n - k + 1``.
Butterworth polynomials of order other than 1 and 3 have irrational coefficients; they are
rounded to the nearest rational of 17 significant digits.  The numerator uses the same
rounded numbers, so the ``s^k`` zero of ``1 - Q'`` stays exact.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from .._errors import ParameterError, check_int_range, check_positive

if TYPE_CHECKING:  # annotations only; the functions import flint and numpy when run
    from flint import fmpq

    from ._qs import RationalMatrix

__all__ = ["FAMILIES", "denominator_coeffs", "lowpass", "offdiagonal_q", "user_q_matrix"]

FAMILIES = ("butterworth", "binomial")


def _normalized_butterworth(n: int) -> list[fmpq]:
    """Coefficients a_0..a_n (ascending; the polynomial is palindromic) of the
    unit-cutoff Butterworth polynomial of order n.  Orders 1 and 3 are exact."""
    from fractions import Fraction

    from flint import fmpq

    if n == 1:
        return [fmpq(1), fmpq(1)]
    if n == 3:
        return [fmpq(1), fmpq(2), fmpq(2), fmpq(1)]
    # closed form a_k = prod_{j=1}^{k} cos((j-1) g) / sin(j g), g = pi / (2n)
    g = math.pi / (2 * n)
    coeffs = [1.0]
    for k in range(1, n + 1):
        coeffs.append(coeffs[-1] * math.cos((k - 1) * g) / math.sin(k * g))
    # the polynomial is palindromic: use the first half for both ends, so rounding keeps it so
    dec = [Fraction(f"{coeffs[min(k, n - k)]:.17g}") for k in range(n + 1)]  # the exact decimal
    return [fmpq(f.numerator, f.denominator) for f in dec]


def denominator_coeffs(
    cutoff: float, order: int = 3, family: str = "butterworth", name: str = "wc"
) -> list[fmpq]:
    """Exact (rational) denominator coefficients of Q', descending powers of s, monic.

    Examples
    --------
    >>> denominator_coeffs(700)
    [1, 1400, 980000, 343000000]
    """
    from flint import fmpq

    from . import _rational as R

    wc = R.exact(check_positive(name, cutoff), name)
    n = check_int_range("q_order", order, 1)
    if family == "butterworth":
        base = _normalized_butterworth(n)
    elif family == "binomial":
        base = [fmpq(math.comb(n, k)) for k in range(n + 1)]  # (s+1)^n
    else:
        raise ParameterError("q_family", family, f"one of {', '.join(FAMILIES)}")
    # ascending normalized a_k -> s-domain coefficient of s^k is a_k wc^(n-k)
    asc = [base[k] * wc ** (n - k) for k in range(n + 1)]
    asc = [c / asc[n] for c in asc]
    return list(reversed(asc))


def lowpass(
    cutoff: float, order: int = 3, zero_multiplicity: int = 2, family: str = "butterworth", name: str = "wc"
):
    """The filter Q' as an exact element of Q(s).

    Parameters
    ----------
    cutoff : float
        wc in rad/s, > 0.
    order : int
        Denominator order n >= 2.
    zero_multiplicity : int
        k in [1, n-1]: multiplicity of the zero of ``1 - Q'`` at s = 0 (the paper: 2).
    family : {"butterworth", "binomial"}
        Denominator: Butterworth of cutoff wc, or ``(s + wc)^n``.
    name : str
        The parameter name used in error messages (``"wc"``, ``"w1"``, ...).

    Examples
    --------
    >>> from qbilateral.design import _rational as R
    >>> R.to_expr(lowpass(1))
    (2*s + 1)/((s + 1)*(s**2 + s + 1))
    """
    from . import _rational as R

    n = check_int_range("q_order", order, 2)
    k = check_int_range("q_zero_multiplicity", zero_multiplicity, 1, n - 1)
    den = denominator_coeffs(cutoff, n, family, name)  # descending, length n+1
    d = sum((R.FIELD(c) * R.S ** (n - i) for i, c in enumerate(den)), R.FIELD(0))
    num = sum((R.FIELD(den[n - j]) * R.S**j for j in range(k)), R.FIELD(0))
    return num / d


def offdiagonal_q(q12, q21) -> RationalMatrix:
    """(31)-(33), (59)-(61): ``[[0, -Q'12], [-Q'21, 0]]``."""
    from . import _rational as R

    return R.matrix([[R.FIELD(0), -q12], [-q21, R.FIELD(0)]])


def _is_control_system(x) -> bool:
    return type(x).__module__.split(".")[0] == "control" and hasattr(x, "ninputs")


def _from_control(sys, name: str):
    """A python-control ``TransferFunction`` or ``StateSpace`` (continuous time, square) as
    nested ``(num, den)`` coefficient lists; anything else is returned unchanged.  The float
    coefficients become the exact rationals of their shortest decimal form."""
    if not _is_control_system(sys):
        return sys
    import control
    import numpy as np

    if not sys.isctime(strict=True):
        raise ParameterError(name, f"a system with dt = {sys.dt}", "a continuous-time system (dt = 0)")
    if sys.ninputs != sys.noutputs:
        raise ParameterError(name, f"a {sys.noutputs} x {sys.ninputs} system", "a square system (as many inputs as outputs)")
    def element(i, j):  # SISO by SISO: a MIMO StateSpace -> tf needs slycot, an element does not
        e = sys[i, j] if sys.ninputs > 1 else sys
        e = e if isinstance(e, control.TransferFunction) else control.tf(e)
        return list(np.atleast_1d(e.num[0][0])), list(np.atleast_1d(e.den[0][0]))

    return [[element(i, j) for j in range(sys.ninputs)] for i in range(sys.noutputs)]


def user_q_matrix(entries, name: str = "Q") -> RationalMatrix:
    """A Q matrix from user entries.

    Each entry is a string in ``s`` (``"-(1400*s+343e6)/(s**3+...)"``, read by the safe
    grammar of :mod:`qbilateral.design._exprparse`, never evaluated), a sympy expression, a
    ``(num, den)`` pair of coefficient lists in descending powers of s, a SISO python-control
    ``TransferFunction``/``StateSpace``, or a number; or the whole matrix is one square
    continuous-time python-control system.
    Coefficients become exact rationals; degrees and coefficient sizes are bounded.
    """
    import numpy as np

    from . import _rational as R

    entries = _from_control(entries, name)
    if isinstance(entries, (str, bytes)) or not isinstance(entries, (list, tuple, np.ndarray)):
        raise ParameterError(name, entries, "a square matrix (a list of rows)")
    rows = []
    for i, row in enumerate(entries):
        if isinstance(row, (str, bytes)) or not isinstance(row, (list, tuple, np.ndarray)):
            raise ParameterError(f"{name}[{i}]", row, "a row (a list of entries)")
        out = []
        for j, e in enumerate(row):
            label = f"{name}[{i}][{j}]"
            if isinstance(e, tuple) and len(e) == 2 or (
                isinstance(e, list) and len(e) == 2 and all(isinstance(p, (list, tuple, np.ndarray)) for p in e)
            ):
                out.append(R.from_coeffs(e[0], e[1], label))
            elif R.is_element(e):
                out.append(e)
            elif _is_control_system(e):
                (num, den), = _from_control(e, label)[0]
                out.append(R.from_coeffs(num, den, label))
            else:
                out.append(R.from_expr(e, label))
        rows.append(out)
    if not rows or any(len(r) != len(rows) for r in rows):
        raise ParameterError(name, f"{len(rows)} rows", "a square matrix")
    return R.matrix(rows)
