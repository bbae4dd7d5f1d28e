"""Exact rational-function algebra over Q(s): the package's one vocabulary for it.

Everything the synthesis computes lives in the field ``Q(s)`` of rational functions with
rational coefficients: every element is kept as a coprime numerator/denominator pair (the
denominator monic), so a common factor such as the ``s^2`` of the divided-plant design is
cancelled *exactly* at the moment it appears, never by a numerical ``minreal``.

The elements and matrices are :class:`~qbilateral.design._qs.RationalFunction` and
:class:`~qbilateral.design._qs.RationalMatrix` (FLINT's ``fmpq_poly`` through python-flint);
matrices over Q are FLINT's ``fmpq_mat``.  sympy is imported only by the functions that
return sympy objects (:func:`to_expr`, ``FIELD.to_sympy``, sympy input to :func:`from_expr`).
Floats given by users are turned into rationals through their shortest decimal
representation (``5.1e-05`` becomes ``51/1000000``), so the exact result is the one for the
number the user typed.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from functools import reduce
from typing import Iterable, Sequence

import numpy as np
from flint import fmpq, fmpq_poly

from .._errors import ParameterError
from ._qs import FIELD, RING, S, RationalFunction, RationalMatrix, poly_lcm, to_fmpq

__all__ = [
    "s",
    "FIELD",
    "S",
    "RING",
    "exact",
    "is_element",
    "const",
    "matrix",
    "eye",
    "zeros",
    "diag",
    "hstack",
    "vstack",
    "pseudo_inverse",
    "inverse",
    "entries",
    "is_proper",
    "relative_degree",
    "numer_denom_coeffs",
    "dc_value",
    "evaluate",
    "to_expr",
    "mcmillan_degree",
    "from_expr",
    "from_coeffs",
    "scale_frequency",
    "lcm",
]


def __getattr__(name):
    # ``s``, the Laplace variable as a sympy Symbol (for LaTeX and sympy forms), is made on
    # first use: importing sympy costs about 0.3 s, which ``design --json`` does not pay
    if name == "s":
        import sympy as sp

        return sp.Symbol("s")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _is_sympy(value) -> bool:
    return type(value).__module__.split(".")[0] == "sympy"


def exact(value, name: str = "value") -> fmpq:
    """Exact rational (``flint.fmpq``) for a user-given number (shortest decimal form of a float).

    Examples
    --------
    >>> exact(5.1e-5)
    51/1000000
    """
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(name, value, "a real number (not a boolean)")
    if isinstance(value, fmpq):
        return value
    if isinstance(value, Fraction):
        return fmpq(value.numerator, value.denominator)
    if isinstance(value, (int, np.integer)):
        return fmpq(int(value))
    if _is_sympy(value) and getattr(value, "is_Rational", False):
        return fmpq(int(value.p), int(value.q))
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, "a real number") from None
    if not np.isfinite(x):
        raise ParameterError(name, value, "a finite real number")
    f = Fraction(repr(x))
    return fmpq(f.numerator, f.denominator)


def const(value, name: str = "value") -> RationalFunction:
    """The constant ``value`` as an element of :data:`FIELD`."""
    return FIELD(exact(value, name))


def is_element(e) -> bool:
    """True for an element of :data:`FIELD`."""
    return isinstance(e, RationalFunction)


def matrix(rows: Sequence[Sequence]) -> RationalMatrix:
    """Matrix over :data:`FIELD` from nested lists of field elements or exact numbers."""
    return RationalMatrix(rows)


def eye(n: int) -> RationalMatrix:
    return RationalMatrix.eye(n)


def zeros(rows: int, cols: int) -> RationalMatrix:
    return RationalMatrix.zeros(rows, cols)


def diag(elements: Sequence) -> RationalMatrix:
    n = len(elements)
    return matrix([[elements[i] if i == j else FIELD(0) for j in range(n)] for i in range(n)])


def hstack(*mats: RationalMatrix) -> RationalMatrix:
    """The matrices side by side (equal numbers of rows)."""
    return RationalMatrix.hstack(*mats)


def vstack(*mats: RationalMatrix) -> RationalMatrix:
    """The matrices one above the other (equal numbers of columns)."""
    return RationalMatrix.vstack(*mats)


def entries(M: RationalMatrix) -> list[list]:
    """Nested list of the field elements of ``M`` (row-major)."""
    return M.to_list()


def inverse(M: RationalMatrix, what: str = "matrix") -> RationalMatrix:
    """Exact inverse; a singular matrix raises :class:`ParameterError` naming ``what``."""
    try:
        return M.inv()
    except ZeroDivisionError:
        raise ParameterError(what, "singular", "invertible (its determinant is identically 0)") from None


def pseudo_inverse(P: RationalMatrix, what: str = "P") -> RationalMatrix:
    """Right Moore-Penrose pseudoinverse ``P^T (P P^T)^-1`` of an m x n matrix, n >= m ((13)).

    For a square invertible ``P`` this is ``P^-1``.
    """
    m, n = P.shape
    if n < m:
        raise ParameterError(f"{what} shape", f"{m}x{n}", "m x n with n >= m (more inputs than outputs)")
    return P.transpose() * inverse(P * P.transpose(), f"{what} {what}^T")


def _rat(c) -> Fraction:
    return Fraction(int(c.p), int(c.q))


def lcm(a: fmpq_poly, b: fmpq_poly) -> fmpq_poly:
    """Monic least common multiple of two nonzero polynomials of Q[s] (denominators)."""
    return poly_lcm(a, b)


def numer_denom_coeffs(el) -> tuple[list[Fraction], list[Fraction]]:
    """Numerator and denominator coefficients, descending powers of s, denominator monic."""
    num, den = el.numer, el.denom
    ncoef = [_rat(c) for c in reversed(num.coeffs())] if not num.is_zero() else [Fraction(0)]
    return ncoef, [_rat(c) for c in reversed(den.coeffs())]


def relative_degree(el) -> int | None:
    """deg(den) - deg(num); ``None`` for the zero function."""
    if el.numer.is_zero():
        return None
    return el.denom.degree() - el.numer.degree()


def is_proper(el) -> bool:
    r = relative_degree(el)
    return r is None or r >= 0


def dc_value(el) -> float:
    """Value at s = 0 (``inf`` when the function has a pole there)."""
    num, den = numer_denom_coeffs(el)
    if den[-1] == 0:
        return float("inf") if num[-1] != 0 else float("nan")
    return float(num[-1] / den[-1])


def scale_frequency(el, w) -> RationalFunction:
    """The element ``G(w * sigma)`` as a function of ``sigma`` (exact; ``w`` a rational)."""
    ws = fmpq_poly([0, to_fmpq(w)])
    return RationalFunction(el.numer(ws), el.denom(ws))


def evaluate(el, s_values, scale: float | None = None) -> np.ndarray:
    """Evaluate at complex points.  ``scale`` (rad/s) normalizes s before Horner's rule,
    which keeps coefficients of order one for filters with cutoffs of thousands of rad/s."""
    num, den = numer_denom_coeffs(el)
    sv = np.asarray(s_values, dtype=complex)
    w = float(scale) if scale else 1.0
    nd, dd = len(num) - 1, len(den) - 1
    # p(s) = sum_k c_k s^k = sum_k (c_k w^k) (s/w)^k
    nc = np.array([float(c) * w ** (nd - i) for i, c in enumerate(num)])
    dc = np.array([float(c) * w ** (dd - i) for i, c in enumerate(den)])
    x = sv / w
    return np.polyval(nc, x) / np.polyval(dc, x)


def to_expr(el):
    """sympy expression in :data:`s`, factored over the rationals (imports sympy)."""
    import sympy as sp

    return sp.factor(FIELD.to_sympy(el))


def from_expr(expr, name: str = "Q") -> RationalFunction:
    """Field element from a string or a sympy expression in ``s`` with rational coefficients.

    A string is read by the safe grammar of :func:`qbilateral.design._exprparse.parse_rational`
    (never by ``sympify``, which evaluates Python); a sympy expression (built by program
    code) is converted exactly.  Both are held to the same degree and coefficient limits.
    """
    from ._exprparse import check_element, parse_rational

    if isinstance(expr, str):
        return parse_rational(expr, name)
    if isinstance(expr, (bool, np.bool_)) or not (_is_sympy(expr) or isinstance(expr, (int, float, Fraction, np.number))):
        raise ParameterError(name, expr, "a rational function of s (a string, a sympy expression or a number)")
    if not _is_sympy(expr):
        return check_element(const(expr, name), name)
    import sympy as sp

    expr = sp.nsimplify(expr, rational=True)
    if expr.free_symbols - {sp.Symbol("s")}:
        raise ParameterError(name, str(expr), "a rational function of s alone")
    try:
        el = FIELD.from_sympy(expr)
    except Exception as exc:  # sympy raises PolynomialError and others
        raise ParameterError(name, str(expr), f"a rational function of s with rational coefficients ({exc})") from None
    return check_element(el, name)


def from_coeffs(num: Iterable, den: Iterable, name: str = "Q") -> RationalFunction:
    """Field element from coefficient lists in descending powers of s.

    Each list has at most ``MAX_DEGREE + 1`` entries (:mod:`._exprparse`); each coefficient
    is a real number (not a boolean) or a decimal string, held to the parser's limits.
    """
    from ._exprparse import MAX_DEGREE, check_element

    lists = {}
    for part, coeffs in (("num", num), ("den", den)):
        if isinstance(coeffs, (str, bytes)) or not isinstance(coeffs, (list, tuple, np.ndarray)):
            raise ParameterError(f"{name}.{part}", coeffs, "a list of coefficients in descending powers of s")
        if not 1 <= len(coeffs) <= MAX_DEGREE + 1:
            raise ParameterError(f"{name}.{part}", f"{len(coeffs)} coefficients", f"1 to {MAX_DEGREE + 1} coefficients")
        lists[part] = [_coefficient(c, f"{name}.{part}[{i}]") for i, c in enumerate(coeffs)]
    num, den = lists["num"], lists["den"]
    if all(c == 0 for c in den):
        raise ParameterError(f"{name}.den", den, "a nonzero polynomial")
    return check_element(RationalFunction(fmpq_poly(list(reversed(num))), fmpq_poly(list(reversed(den)))), name)


def _coefficient(c, name: str) -> fmpq:
    """One coefficient of a coefficient list: a number or a decimal string, bounded."""
    from ._exprparse import MAX_COEFF_BITS, parse_rational

    if isinstance(c, (bool, np.bool_)):
        raise ParameterError(name, c, "a real number (not a boolean)")
    if isinstance(c, str):
        el = parse_rational(c, name)
        if el.denom.degree() > 0 or el.numer.degree() > 0:
            raise ParameterError(name, c, "a number")
        return el.numer.coeffs()[0] if not el.numer.is_zero() else fmpq(0)
    if isinstance(c, (int, np.integer)) and int(c).bit_length() > MAX_COEFF_BITS:
        raise ParameterError(name, f"an integer of {int(c).bit_length()} bits", f"at most {MAX_COEFF_BITS} bits")
    return exact(c, name)


def _lcm_all(polys):
    return reduce(poly_lcm, polys, RING(1))


def mcmillan_degree(M: RationalMatrix) -> int:
    """McMillan degree of a proper rational matrix: the degree of the least common
    denominator of all its minors, each minor in lowest terms (Smith-McMillan theory).

    This is computed independently of any realization and is the order a minimal
    realization must have.
    """
    rows, cols = M.shape
    E = M.to_list()
    dens = []
    for k in range(1, min(rows, cols) + 1):
        for ri in itertools.combinations(range(rows), k):
            for ci in itertools.combinations(range(cols), k):
                sub = RationalMatrix([[E[i][j] for j in ci] for i in ri])
                dens.append(sub.det().denom)
    return _lcm_all(dens).degree()
