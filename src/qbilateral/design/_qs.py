"""Exact rational functions over Q(s) and small dense matrices of them, on python-flint.

Why a type of our own: the synthesis needs only a handful of operations (the field's
arithmetic, matrix products, inverses, determinants), and sympy's ``QQ.frac_field(s)`` with
its ``DomainMatrix`` costs about 0.3 s of import before the first one (``any from
sympy.polys...`` imports all of sympy), more than the whole ``design --json`` process may
take.  FLINT's ``fmpq_poly`` (python-flint) gives exact polynomial arithmetic and gcds over
Q at C speed and imports in a few tens of milliseconds.  sympy stays the independent
implementation the tests compare against, and is imported only where a sympy object is
asked for (:meth:`RationalFunctionField.to_sympy`, ``to_Matrix``).

Canonical form
--------------
A :class:`RationalFunction` is ``num / den`` with ``num, den`` in ``Q[s]`` (``fmpq_poly``),
``gcd(num, den) = 1`` and ``den`` monic; zero is ``0 / 1``.  The form is unique, so
``==`` compares coefficients and ``hash`` is consistent with it; a common factor is cancelled
the moment it appears (the ``s^2`` of the divided-plant design, docs/paper-values.md:
Closed forms), never numerically.

Matrices
--------
:class:`RationalMatrix` is a dense row-major matrix over Q(s) with the operations the
package uses: ``shape``, ``to_list``, ``+``, ``-``, ``*`` (matrix product, or a scalar),
``==``, :meth:`~RationalMatrix.transpose`, :meth:`~RationalMatrix.det`,
:meth:`~RationalMatrix.inv` (Gauss-Jordan over the field; each pivot is the nonzero entry of
lowest degree in its column: any nonzero pivot gives the exact result, the choice only keeps
the intermediate degrees low), ``hstack``/``vstack``.  Matrices over Q (the exact
realizations) are FLINT's ``fmpq_mat``, with the few helpers below (:func:`qq_matrix`,
:func:`qq_hstack`, :func:`qq_vstack`, :func:`qq_rref`).
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Iterable, Sequence

from flint import fmpq, fmpq_mat, fmpq_poly, fmpz

__all__ = [
    "RationalFunction",
    "RationalMatrix",
    "RationalFunctionField",
    "FIELD",
    "S",
    "RING",
    "to_fmpq",
    "poly_lcm",
    "qq_matrix",
    "qq_zeros",
    "qq_eye",
    "qq_hstack",
    "qq_vstack",
    "qq_rref",
]

_ONE = fmpq_poly([1])
_ZERO = fmpq_poly([])


def to_fmpq(x) -> fmpq:
    """``x`` as an exact ``fmpq``: an int (numpy integers too), a Fraction, an fmpq/fmpz,
    or a sympy Rational/QQ element (read through its numerator and denominator, without
    importing sympy).  Floats and booleans raise TypeError (no silent rounding: the package
    turns user floats into rationals by :func:`qbilateral.design._rational.exact`)."""
    if isinstance(x, fmpq):
        return x
    if isinstance(x, bool) or type(x).__name__ == "bool_":
        raise TypeError(f"a boolean is not a rational number: {x!r}")
    if isinstance(x, (int, fmpz)):
        return fmpq(x)
    if isinstance(x, Fraction):
        return fmpq(x.numerator, x.denominator)
    if isinstance(x, float) or type(x).__name__.startswith("float"):
        raise TypeError(f"a float is not exact (use _rational.exact): {x!r}")
    if hasattr(x, "__index__"):  # numpy integers
        return fmpq(int(x))
    p, q = getattr(x, "p", None), getattr(x, "q", None)  # sympy Integer/Rational
    if isinstance(p, int) and isinstance(q, int):
        return fmpq(p, q)
    num, den = getattr(x, "numerator", None), getattr(x, "denominator", None)  # sympy QQ (gmpy2 mpq, PythonMPQ)
    if num is not None and den is not None:
        return fmpq(int(num), int(den))
    raise TypeError(f"not an exact rational number: {x!r}")


def _poly(x) -> fmpq_poly:
    if isinstance(x, fmpq_poly):
        return x
    c = to_fmpq(x)
    return fmpq_poly([c]) if c != 0 else _ZERO


def poly_lcm(a: fmpq_poly, b: fmpq_poly) -> fmpq_poly:
    """Monic least common multiple of two nonzero polynomials."""
    g = a.gcd(b)
    m = a * (b // g)
    return m / m.leading_coefficient()


def _reduced(n: fmpq_poly, d: fmpq_poly) -> "RationalFunction":
    """``n / d`` in canonical form (d nonzero)."""
    if n.is_zero():
        return RationalFunction._make(_ZERO, _ONE)
    g = n.gcd(d)
    if not g.is_one():
        n, d = n // g, d // g
    lc = d.leading_coefficient()
    if lc != 1:
        n, d = n / lc, d / lc
    return RationalFunction._make(n, d)


class RationalFunction:
    """An element ``num / den`` of Q(s) in canonical form (module docstring).

    Parameters
    ----------
    num, den : fmpq_poly or exact rational number
        Numerator and denominator (any common factor and scaling are removed).

    Examples
    --------
    >>> s = RationalFunction(fmpq_poly([0, 1]))
    >>> (s**2 + 3 * s) / (2 * s)
    1/2*s + 3/2
    >>> 1 / (2 * s + 1)
    1/(2*s + 1)
    """

    __slots__ = ("_num", "_den")

    def __init__(self, num=0, den=1):
        n, d = _poly(num), _poly(den)
        if d.is_zero():
            raise ZeroDivisionError("rational function with a zero denominator")
        r = _reduced(n, d)
        self._num, self._den = r._num, r._den

    @classmethod
    def _make(cls, num: fmpq_poly, den: fmpq_poly) -> "RationalFunction":
        """From a pair already in canonical form (no check)."""
        obj = object.__new__(cls)
        obj._num, obj._den = num, den
        return obj

    # -- the parts ------------------------------------------------------------------------
    @property
    def numer(self) -> fmpq_poly:
        """The numerator (``fmpq_poly``; coprime with the monic denominator)."""
        return self._num

    @property
    def denom(self) -> fmpq_poly:
        """The monic denominator (``fmpq_poly``)."""
        return self._den

    @property
    def field(self) -> "RationalFunctionField":
        return FIELD

    def degree(self) -> tuple[int, int]:
        """``(deg num, deg den)``; the zero function has numerator degree -1."""
        return self._num.degree(), self._den.degree()

    def is_zero(self) -> bool:
        return self._num.is_zero()

    def __bool__(self) -> bool:
        return not self._num.is_zero()

    # -- arithmetic -----------------------------------------------------------------------
    def __add__(self, other):
        o = _coerce(other)
        if o is NotImplemented:
            return NotImplemented
        a, b, c, d = self._num, self._den, o._num, o._den
        if a.is_zero():
            return o
        if c.is_zero():
            return self
        if b == d:
            return _reduced(a + c, b)
        g = b.gcd(d)
        if g.is_one():  # coprime denominators: a d + c b is coprime with b d
            return RationalFunction._make(a * d + c * b, b * d)
        bb = b // g
        return _reduced(a * (d // g) + c * bb, bb * d)

    __radd__ = __add__

    def __neg__(self):
        return RationalFunction._make(-self._num, self._den)

    def __pos__(self):
        return self

    def __sub__(self, other):
        o = _coerce(other)
        if o is NotImplemented:
            return NotImplemented
        return self + (-o)

    def __rsub__(self, other):
        o = _coerce(other)
        if o is NotImplemented:
            return NotImplemented
        return o + (-self)

    def __mul__(self, other):
        o = _coerce(other)
        if o is NotImplemented:
            return NotImplemented
        a, b, c, d = self._num, self._den, o._num, o._den
        if a.is_zero() or c.is_zero():
            return RationalFunction._make(_ZERO, _ONE)
        g1, g2 = a.gcd(d), c.gcd(b)  # cross cancellation keeps the result canonical
        if not g1.is_one():
            a, d = a // g1, d // g1
        if not g2.is_one():
            c, b = c // g2, b // g2
        return RationalFunction._make(a * c, b * d)  # b, d monic (quotients of monic by monic)

    __rmul__ = __mul__

    def inverse(self) -> "RationalFunction":
        """``1 / self``; ZeroDivisionError for zero."""
        if self._num.is_zero():
            raise ZeroDivisionError("division by the zero rational function")
        lc = self._num.leading_coefficient()
        return RationalFunction._make(self._den / lc, self._num / lc)

    def __truediv__(self, other):
        o = _coerce(other)
        if o is NotImplemented:
            return NotImplemented
        return self * o.inverse()

    def __rtruediv__(self, other):
        o = _coerce(other)
        if o is NotImplemented:
            return NotImplemented
        return o * self.inverse()

    def __pow__(self, n):
        if not isinstance(n, int) or isinstance(n, bool):
            return NotImplemented
        if n < 0:
            return self.inverse() ** (-n)
        if n == 0:
            return RationalFunction._make(_ONE, _ONE)
        return RationalFunction._make(self._num**n, self._den**n)  # coprime and monic stay so

    # -- comparison -----------------------------------------------------------------------
    def __eq__(self, other):
        if not isinstance(other, RationalFunction):
            try:
                other = _coerce(other)
            except TypeError:
                return NotImplemented
            if other is NotImplemented:
                return NotImplemented
        return self._num == other._num and self._den == other._den

    def __ne__(self, other):
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __hash__(self):
        if self._den.is_one() and self._num.degree() <= 0:  # a constant: as the number
            return hash(self._num.coeffs()[0] if not self._num.is_zero() else fmpq(0))
        return hash((tuple(self._num.coeffs()), tuple(self._den.coeffs())))

    # -- values ---------------------------------------------------------------------------
    def __call__(self, x):
        """Exact value at a rational point (ZeroDivisionError at a pole)."""
        x = to_fmpq(x)
        d = self._den(x)
        if d == 0:
            raise ZeroDivisionError(f"pole at s = {x}")
        return self._num(x) / d

    def __repr__(self):
        # as sympy prints its fraction-field elements: integer coefficients (numerator and
        # denominator times the lcm of their coefficients' denominators, over the gcd of all),
        # "num/(den)", terms c*s**k: 1000000/(51*s**2 + 177*s) for 1/(5.1e-5 s^2 + 1.77e-4 s)
        if self._den.is_one():
            return _poly_str(self._num.coeffs())
        cs = list(self._num.coeffs()) + list(self._den.coeffs())
        lcm_q = 1
        for c in cs:
            lcm_q = lcm_q * int(c.q) // math.gcd(lcm_q, int(c.q))
        ints = [int(c.p) * (lcm_q // int(c.q)) for c in cs]
        g = 0
        for x in ints:
            g = math.gcd(g, x)
        ints = [x // g for x in ints]
        k = len(self._num.coeffs())
        num, den = _poly_str(ints[:k]), _poly_str(ints[k:])
        if not num.lstrip("-").isdigit() and num != "s":
            num = f"({num})"
        return f"{num}/({den})"

    __str__ = __repr__


def _poly_str(coeffs) -> str:
    """Ascending coefficients as sympy prints a polynomial: ``3*s**2 - 1/2``."""
    terms = []
    for k in range(len(coeffs) - 1, -1, -1):
        c = coeffs[k]
        if c == 0:
            continue
        mono = "" if k == 0 else "s" if k == 1 else f"s**{k}"
        a = abs(c)
        body = str(a) if not mono else mono if a == 1 else f"{a}*{mono}"
        terms.append(("-" if c < 0 else "+", body))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        out += f" {sign} {body}"
    return out


def _coerce(x):
    """``x`` as a RationalFunction (numbers and polynomials), NotImplemented for the rest."""
    if isinstance(x, RationalFunction):
        return x
    if isinstance(x, (RationalMatrix, float, complex)):
        return NotImplemented
    try:
        return RationalFunction._make(_poly(x), _ONE)
    except TypeError:
        return NotImplemented


class RationalFunctionField:
    """The field Q(s): ``FIELD(x)`` makes an element from a number, a polynomial or an
    element; ``FIELD.gens[0]`` is ``s``; :meth:`to_sympy` and :meth:`from_sympy` convert
    (importing sympy then, only)."""

    __slots__ = ()

    def __call__(self, x=0) -> RationalFunction:
        if isinstance(x, RationalFunction):
            return x
        if isinstance(x, fmpq_poly):
            return RationalFunction._make(x, _ONE)
        return RationalFunction._make(_poly(x), _ONE)

    @property
    def gens(self) -> tuple:
        return (RationalFunction._make(fmpq_poly([0, 1]), _ONE),)

    def __repr__(self):
        return "QQ(s)"

    def __eq__(self, other):
        return isinstance(other, RationalFunctionField)

    def __hash__(self):
        return hash("QQ(s)")

    @staticmethod
    def to_sympy(el: RationalFunction):
        """The element as a sympy expression in ``s`` (num/den, not factored)."""
        import sympy as sp

        s = sp.Symbol("s")

        def poly(p):
            return sum((sp.Rational(int(c.p), int(c.q)) * s**k for k, c in enumerate(p.coeffs())), sp.Integer(0))

        return poly(el.numer) / poly(el.denom)

    @staticmethod
    def from_sympy(expr) -> RationalFunction:
        """The element a sympy rational function of ``s`` with rational coefficients denotes
        (ValueError for anything else)."""
        import sympy as sp

        s = sp.Symbol("s")
        num, den = sp.fraction(sp.together(sp.sympify(expr)))

        def poly(e):
            p = sp.Poly(sp.expand(e), s)
            if p.domain not in (sp.ZZ, sp.QQ):
                raise ValueError(f"not a rational function of s with rational coefficients: {expr}")
            return fmpq_poly([fmpq(int(c.p), int(c.q)) for c in (sp.Rational(x) for x in reversed(p.all_coeffs()))])

        d = poly(den)
        if d.is_zero():
            raise ZeroDivisionError(f"zero denominator: {expr}")
        return RationalFunction(poly(num), d)


#: The field Q(s).
FIELD = RationalFunctionField()
#: The generator ``s``.
S = FIELD.gens[0]


def RING(x=0) -> fmpq_poly:
    """A polynomial of Q[s] (``fmpq_poly``) from a number or a polynomial."""
    return _poly(x)


# -- matrices over Q(s) -------------------------------------------------------------------
class RationalMatrix:
    """A dense matrix over Q(s) (module docstring).

    Parameters
    ----------
    rows : sequence of sequences
        The entries, row-major: RationalFunction elements or exact numbers.
    shape : (int, int), optional
        Needed for a matrix without rows (``(0, n)``); checked otherwise.
    """

    __slots__ = ("_rows", "shape")

    def __init__(self, rows: Sequence[Sequence], shape: tuple | None = None):
        conv = [[FIELD(e) for e in row] for row in rows]
        r = len(conv)
        c = len(conv[0]) if conv else (shape[1] if shape else 0)
        if any(len(row) != c for row in conv):
            raise ValueError("rows of different lengths")
        if shape is not None and tuple(shape) != (r, c):
            raise ValueError(f"shape {tuple(shape)} does not match {r} x {c} entries")
        self._rows, self.shape = conv, (r, c)

    @classmethod
    def _make(cls, rows: list, shape: tuple) -> "RationalMatrix":
        obj = object.__new__(cls)
        obj._rows, obj.shape = rows, shape
        return obj

    @classmethod
    def zeros(cls, rows: int, cols: int) -> "RationalMatrix":
        z = FIELD(0)
        return cls._make([[z] * cols for _ in range(rows)], (rows, cols))

    @classmethod
    def eye(cls, n: int) -> "RationalMatrix":
        one, z = FIELD(1), FIELD(0)
        return cls._make([[one if i == j else z for j in range(n)] for i in range(n)], (n, n))

    @classmethod
    def hstack(cls, *mats: "RationalMatrix") -> "RationalMatrix":
        r = mats[0].shape[0]
        if any(M.shape[0] != r for M in mats):
            raise ValueError("hstack of matrices with different numbers of rows")
        rows = [[e for M in mats for e in M._rows[i]] for i in range(r)]
        return cls._make(rows, (r, sum(M.shape[1] for M in mats)))

    @classmethod
    def vstack(cls, *mats: "RationalMatrix") -> "RationalMatrix":
        c = mats[0].shape[1]
        if any(M.shape[1] != c for M in mats):
            raise ValueError("vstack of matrices with different numbers of columns")
        return cls._make([list(row) for M in mats for row in M._rows], (sum(M.shape[0] for M in mats), c))

    @property
    def domain(self) -> RationalFunctionField:
        return FIELD

    def to_list(self) -> list[list[RationalFunction]]:
        """The entries as a new nested list (row-major)."""
        return [list(row) for row in self._rows]

    def __getitem__(self, ij):
        i, j = ij
        return self._rows[i][j]

    def __iter__(self):
        raise TypeError("iterate over M.to_list() (a RationalMatrix is not a sequence)")

    # -- arithmetic -----------------------------------------------------------------------
    def _check_same(self, other, op):
        if not isinstance(other, RationalMatrix):
            return False
        if other.shape != self.shape:
            raise ValueError(f"{op} of a {self.shape} and a {other.shape} matrix")
        return True

    def __add__(self, other):
        if not self._check_same(other, "sum"):
            return NotImplemented
        return RationalMatrix._make([[a + b for a, b in zip(r1, r2)] for r1, r2 in zip(self._rows, other._rows)], self.shape)

    def __sub__(self, other):
        if not self._check_same(other, "difference"):
            return NotImplemented
        return RationalMatrix._make([[a - b for a, b in zip(r1, r2)] for r1, r2 in zip(self._rows, other._rows)], self.shape)

    def __neg__(self):
        return RationalMatrix._make([[-a for a in row] for row in self._rows], self.shape)

    def __mul__(self, other):
        if isinstance(other, RationalMatrix):
            (n, k), (k2, m) = self.shape, other.shape
            if k != k2:
                raise ValueError(f"product of a {self.shape} and a {other.shape} matrix")
            cols = [[other._rows[t][j] for t in range(k)] for j in range(m)]
            out = []
            for row in self._rows:
                out_row = []
                for col in cols:
                    acc = FIELD(0)
                    for a, b in zip(row, col):
                        if a and b:
                            acc = acc + a * b
                    out_row.append(acc)
                out.append(out_row)
            return RationalMatrix._make(out, (n, m))
        c = _coerce(other)
        if c is NotImplemented:
            return NotImplemented
        return RationalMatrix._make([[a * c for a in row] for row in self._rows], self.shape)

    def __rmul__(self, other):
        c = _coerce(other)
        if c is NotImplemented:
            return NotImplemented
        return RationalMatrix._make([[c * a for a in row] for row in self._rows], self.shape)

    def __eq__(self, other):
        if not isinstance(other, RationalMatrix):
            return NotImplemented
        return self.shape == other.shape and self._rows == other._rows

    __hash__ = None

    def transpose(self) -> "RationalMatrix":
        r, c = self.shape
        return RationalMatrix._make([[self._rows[i][j] for i in range(r)] for j in range(c)], (c, r))

    @property
    def T(self) -> "RationalMatrix":
        return self.transpose()

    # -- elimination ----------------------------------------------------------------------
    @staticmethod
    def _pivot(rows, col: int, start: int) -> int | None:
        """Row (>= start) of the nonzero entry of lowest total degree in column ``col``."""
        best, best_deg = None, None
        for i in range(start, len(rows)):
            e = rows[i][col]
            if e:
                deg = e.numer.degree() + e.denom.degree()
                if best is None or deg < best_deg:
                    best, best_deg = i, deg
        return best

    def det(self) -> RationalFunction:
        """The determinant (Gaussian elimination over Q(s), exact)."""
        n, m = self.shape
        if n != m:
            raise ValueError(f"determinant of a non-square {self.shape} matrix")
        rows = self.to_list()
        det = FIELD(1)
        for c in range(n):
            p = self._pivot(rows, c, c)
            if p is None:
                return FIELD(0)
            if p != c:
                rows[c], rows[p] = rows[p], rows[c]
                det = -det
            piv = rows[c][c]
            det = det * piv
            inv = piv.inverse()
            for i in range(c + 1, n):
                f = rows[i][c]
                if f:
                    f = f * inv
                    rows[i] = [a - f * b if b else a for a, b in zip(rows[i], rows[c])]
        return det

    def inv(self) -> "RationalMatrix":
        """The inverse (Gauss-Jordan over Q(s), exact); ZeroDivisionError when singular."""
        n, m = self.shape
        if n != m:
            raise ValueError(f"inverse of a non-square {self.shape} matrix")
        one, z = FIELD(1), FIELD(0)
        rows = [list(row) + [one if i == j else z for j in range(n)] for i, row in enumerate(self._rows)]
        for c in range(n):
            p = self._pivot(rows, c, c)
            if p is None:
                raise ZeroDivisionError("matrix is singular")
            rows[c], rows[p] = rows[p], rows[c]
            inv = rows[c][c].inverse()
            rows[c] = [a * inv if a else a for a in rows[c]]
            for i in range(n):
                f = rows[i][c]
                if i != c and f:
                    rows[i] = [a - f * b if b else a for a, b in zip(rows[i], rows[c])]
        return RationalMatrix._make([row[n:] for row in rows], (n, n))

    # -- conversion -----------------------------------------------------------------------
    def to_Matrix(self):
        """The matrix as a sympy ``Matrix`` (imports sympy)."""
        import sympy as sp

        return sp.Matrix([[FIELD.to_sympy(e) for e in row] for row in self._rows])

    def __repr__(self):
        return f"RationalMatrix({self._rows!r}, shape={self.shape})"


# -- matrices over Q: FLINT's fmpq_mat ------------------------------------------------------
def qq_matrix(rows: Iterable[Iterable], nrows: int, ncols: int) -> fmpq_mat:
    """An ``fmpq_mat`` of the given shape from nested rows of exact numbers."""
    flat = [to_fmpq(x) for row in rows for x in row]
    if len(flat) != nrows * ncols:
        raise ValueError(f"{len(flat)} entries for a {nrows} x {ncols} matrix")
    return fmpq_mat(nrows, ncols, flat)


def qq_zeros(nrows: int, ncols: int) -> fmpq_mat:
    return fmpq_mat(nrows, ncols)


def qq_eye(n: int) -> fmpq_mat:
    return fmpq_mat(n, n, [fmpq(int(i == j)) for i in range(n) for j in range(n)])


def _qq_rows(M: fmpq_mat) -> list:
    return M.table() if M.nrows() and M.ncols() else [[] for _ in range(M.nrows())]


def qq_hstack(*mats: fmpq_mat) -> fmpq_mat:
    r = mats[0].nrows()
    if any(M.nrows() != r for M in mats):
        raise ValueError("hstack of matrices with different numbers of rows")
    parts = [_qq_rows(M) for M in mats]
    return qq_matrix(([x for P in parts for x in P[i]] for i in range(r)), r, sum(M.ncols() for M in mats))


def qq_vstack(*mats: fmpq_mat) -> fmpq_mat:
    c = mats[0].ncols()
    if any(M.ncols() != c for M in mats):
        raise ValueError("vstack of matrices with different numbers of columns")
    return qq_matrix((row for M in mats for row in _qq_rows(M)), sum(M.nrows() for M in mats), c)


def qq_rref(M: fmpq_mat) -> tuple[fmpq_mat, tuple]:
    """Reduced row-echelon form and the pivot columns (as sympy's ``DomainMatrix.rref``)."""
    R, rank = M.rref()
    rows = _qq_rows(R)
    pivots = []
    for i in range(rank):
        pivots.append(next(j for j, x in enumerate(rows[i]) if x != 0))
    return R, tuple(pivots)
