"""Minimal state-space realization (exact), balancing and discretization.

Why exact: a realization built numerically from a high-order rational matrix and then
reduced by a numerical ``minreal`` may keep near-cancelling pole/zero pairs (for example
integrators that the divided-plant design cancels, docs/paper-values.md: Closed forms), which drift in a
real-time loop.  Here the minimal realization is computed over the rationals:

1. the frequency is normalized, ``sigma = s / w_ref``, so that the exact coefficients are
   of order one (cutoffs of hundreds of rad/s otherwise give coefficients up to 1e17);
2. every column j of the strictly proper part gets a controllable-canonical block on the
   least common denominator of that column (a controllable realization);
3. its unobservable subspace is removed exactly: with ``R`` the nonzero rows of the reduced
   row-echelon form of the observability matrix and ``E`` the selector of its pivot
   columns (``R E = I``), ``(R A E, R B, C E)`` is a controllable and observable, hence
   minimal, realization (``ker O`` is A-invariant, so ``R A = (R A E) R``);
4. only then is it converted to floating point and scaled back to s.

The floating-point realization is then *balanced* (square-root method) so that states are
equally controllable and observable, which keeps coefficient sensitivity and round-off low.
Controllers have integrators (a pole at s = 0, z = 1), for which Gramians do not exist; the
balancing transformation is therefore computed for the system shifted by a small margin
``alpha`` (``A - alpha I`` in continuous time, ``A / rho`` in discrete time) and applied to
the unshifted system: a similarity transformation, so the transfer matrix is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING

from .._errors import ParameterError

if TYPE_CHECKING:  # annotations only; the functions import numpy, scipy.linalg, flint when run
    import numpy as np
    from flint import fmpq, fmpq_mat

    from ._qs import RationalMatrix

__all__ = [
    "StateSpaceData",
    "ExactRealization",
    "exact_minimal_realization",
    "balance",
    "discretize",
    "DISCRETIZATION_METHODS",
]

DISCRETIZATION_METHODS = ("tustin", "zoh")


@dataclass(frozen=True)
class ExactRealization:
    """A minimal realization in the normalized variable ``sigma = s / w_ref`` with exact
    rational matrices (FLINT ``fmpq_mat``).  ``to_float()`` gives it in s."""

    A: fmpq_mat
    B: fmpq_mat
    C: fmpq_mat
    D: fmpq_mat
    w_ref: fmpq

    @property
    def order(self) -> int:
        return self.A.nrows()

    def is_controllable(self) -> bool:
        """Exact rank test of ``[B, AB, ..., A^(n-1) B]``."""
        from ._qs import qq_hstack

        n = self.order
        if n == 0:
            return True
        blocks, M = [], self.B
        for _ in range(n):
            blocks.append(M)
            M = self.A * M
        return qq_hstack(*blocks).rank() == n

    def is_observable(self) -> bool:
        """Exact rank test of ``[C; CA; ...; C A^(n-1)]``."""
        return _observability(self.A, self.C).rank() == self.order

    def to_float(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) as float arrays in s: ``A_s = w A``, ``B_s = C_s scale sqrt(w)``."""
        import numpy as np

        w = float(self.w_ref)
        A, B, C, D = (_to_float(M) for M in (self.A, self.B, self.C, self.D))
        r = np.sqrt(w)
        return A * w, B * r, C * r, D


def _to_float(M: fmpq_mat) -> np.ndarray:
    import numpy as np

    rows, cols = M.nrows(), M.ncols()
    out = np.zeros((rows, cols))
    if rows and cols:
        for i, row in enumerate(M.table()):
            for j, e in enumerate(row):
                out[i, j] = float(Fraction(int(e.p), int(e.q)))  # correctly rounded, as before
    return out


def _observability(A: fmpq_mat, C: fmpq_mat) -> fmpq_mat:
    from ._qs import qq_vstack

    n = A.nrows()
    blocks, M = [], C
    for _ in range(n):
        blocks.append(M)
        M = M * A
    return qq_vstack(*blocks)


def _poly_coeffs_qq(p) -> list:
    """Ascending coefficients (fmpq) of an fmpq_poly."""
    return list(p.coeffs())


def exact_minimal_realization(G: RationalMatrix, w_ref) -> ExactRealization:
    """Minimal realization of a proper rational matrix over Q(s), computed exactly.

    Parameters
    ----------
    G : RationalMatrix over Q(s), p x q
    w_ref : number
        Frequency normalization in rad/s (use the design's cutoff).

    Raises
    ------
    ParameterError
        When an element is improper.
    """
    from flint import fmpq

    from . import _rational as R
    from ._qs import qq_matrix, qq_rref, qq_zeros

    w = R.exact(w_ref, "w_ref")
    p, q = G.shape
    E = [[R.scale_frequency(e, w) for e in row] for row in G.to_list()]
    zero, one = fmpq(0), fmpq(1)
    Dq = [[zero] * q for _ in range(p)]
    strict = [[None] * q for _ in range(p)]
    for i in range(p):
        for j in range(q):
            e = E[i][j]
            rd = R.relative_degree(e)
            if rd is not None and rd < 0:
                raise ParameterError(f"controller element [{i}][{j}]", "improper", "proper (relative degree >= 0)")
            if rd == 0:
                d = e.numer.leading_coefficient() / e.denom.leading_coefficient()
                Dq[i][j] = d
                e = e - R.FIELD(d)
            strict[i][j] = e
    blocks_A, rows_C = [], [[] for _ in range(p)]
    sizes = []
    for j in range(q):
        den = R.RING(1)
        for i in range(p):
            if not strict[i][j].numer.is_zero():
                den = R.lcm(den, strict[i][j].denom)
        n = den.degree()  # monic
        sizes.append(n)
        a = _poly_coeffs_qq(den)  # a_0 .. a_n (a_n = 1)
        Aj = [[zero] * n for _ in range(n)]
        for r in range(n - 1):
            Aj[r][r + 1] = one
        if n:
            Aj[n - 1] = [-a[k] for k in range(n)]
        blocks_A.append(Aj)
        for i in range(p):
            e = strict[i][j]
            if e.numer.is_zero() or n == 0:
                rows_C[i].append([zero] * n)
                continue
            numpoly, rem = divmod(den, e.denom)
            assert rem.is_zero()
            c = _poly_coeffs_qq(e.numer * numpoly)
            c = c + [zero] * (n - len(c))
            rows_C[i].append(c[:n])
    N = sum(sizes)
    A = [[zero] * N for _ in range(N)]
    B = [[zero] * q for _ in range(N)]
    C = [[zero] * N for _ in range(p)]
    off = 0
    for j, n in enumerate(sizes):
        for r in range(n):
            for c in range(n):
                A[off + r][off + c] = blocks_A[j][r][c]
        if n:
            B[off + n - 1][j] = one
        for i in range(p):
            for c in range(n):
                C[i][off + c] = rows_C[i][j][c]
        off += n
    Dm = qq_matrix(Dq, p, q)
    if N == 0:
        return ExactRealization(qq_zeros(0, 0), qq_zeros(0, q), qq_zeros(p, 0), Dm, w)
    Am, Bm, Cm = qq_matrix(A, N, N), qq_matrix(B, N, q), qq_matrix(C, p, N)
    rref, pivots = qq_rref(_observability(Am, Cm))
    r = len(pivots)
    Rm = qq_matrix(rref.table()[:r], r, N)
    Esel = [[zero] * r for _ in range(N)]
    for k, pc in enumerate(pivots):
        Esel[pc][k] = one
    Em = qq_matrix(Esel, N, r)
    return ExactRealization(Rm * Am * Em, Rm * Bm, Cm * Em, Dm, w)


def _gramian_factor(W: np.ndarray) -> np.ndarray:
    """L with W = L L^T for a symmetric positive semi-definite W (eigen-decomposition,
    robust where a Cholesky factorization fails on round-off)."""
    import numpy as np

    W = (W + W.T) / 2
    lam, U = np.linalg.eigh(W)
    return U * np.sqrt(np.clip(lam, 0.0, None))


def balance(A, B, C, D, dt: float = 0.0, alpha: float | None = None):
    """Balanced realization (square-root method) of a continuous (``dt = 0``) or discrete
    (``dt > 0``) system, with the Gramians of the system shifted by ``alpha`` [rad/s].

    Parameters
    ----------
    alpha : float, optional
        Stability margin of the shift.  Default: 1 % of the largest pole magnitude (in
        rad/s; for discrete systems of ``log|z|/dt``), at least 1e-6 rad/s.

    Returns
    -------
    (A, B, C, D), hankel : tuple of arrays, array
        The balanced matrices and the Hankel singular values of the shifted system.  When
        the smallest of these is below 1e-13 of the largest, balancing would be singular and
        the matrices are returned unchanged.
    """
    import numpy as np
    import scipy.linalg as sla

    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    n = A.shape[0]
    if n == 0:
        return (A, B, C, D), np.zeros(0)
    ev = np.linalg.eigvals(A)
    if dt > 0:  # speed of each mode as a continuous-time equivalent, |log z| / dt
        z = np.where(ev == 0, 1e-300, ev).astype(complex)
        scale = float(np.max(np.abs(np.log(z)))) / dt
    else:
        scale = float(np.max(np.abs(ev)))
    if alpha is None:
        alpha = max(1e-2 * scale, 1e-6)
    if dt > 0:
        rho = float(np.exp(alpha * dt)) * max(1.0, float(np.max(np.abs(ev))))
        As = A / rho
        Wc = sla.solve_discrete_lyapunov(As, B @ B.T / rho)
        Wo = sla.solve_discrete_lyapunov(As.T, C.T @ C / rho)
    else:
        shift = alpha + max(0.0, float(np.max(ev.real)))
        As = A - shift * np.eye(n)
        Wc = sla.solve_continuous_lyapunov(As, -B @ B.T)
        Wo = sla.solve_continuous_lyapunov(As.T, -C.T @ C)
    Lc, Lo = _gramian_factor(Wc), _gramian_factor(Wo)
    U, sv, Vt = np.linalg.svd(Lo.T @ Lc)
    if sv[-1] <= sv[0] * 1e-13:
        # A mode with a vanishing Hankel singular value (e.g. an integrator whose residue is
        # ~B/J ~ 1e-300) makes the balancing transformation singular.  The realization is
        # still minimal (exactly); keep it as it is rather than divide by ~0.
        return (A, B, C, D), sv
    isq = 1.0 / np.sqrt(sv)
    T = Lc @ Vt.T * isq  # x = T z
    Tinv = (isq[:, None] * U.T) @ Lo.T
    return (Tinv @ A @ T, Tinv @ B, C @ T, D), sv


@dataclass(frozen=True)
class StateSpaceData:
    """A state-space system ``x' = A x + B y, v = C x + D y`` (``dt = 0``) or
    ``x[k+1] = A x[k] + B y[k], v[k] = C x[k] + D y[k]`` (``dt > 0``, seconds), with named
    signals.  Plain arrays, so that designing needs no python-control import; call
    :meth:`to_control` for a ``control.StateSpace``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float = 0.0
    input_labels: tuple = ()
    output_labels: tuple = ()

    @property
    def nstates(self) -> int:
        return self.A.shape[0]

    @property
    def ninputs(self) -> int:
        return self.B.shape[1] if self.B.ndim == 2 else self.D.shape[1]

    @property
    def noutputs(self) -> int:
        return self.C.shape[0] if self.C.ndim == 2 else self.D.shape[0]

    def to_control(self):
        """The same system as a python-control ``StateSpace`` (``dt`` kept)."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, self.dt, inputs=list(self.input_labels), outputs=list(self.output_labels))

    def frequency_response(self, omega) -> np.ndarray:
        """Complex response at angular frequencies ``omega`` [rad/s], shape (outputs, inputs, len)."""
        import numpy as np

        omega = np.atleast_1d(np.asarray(omega, dtype=float))
        pts = np.exp(1j * omega * self.dt) if self.dt > 0 else 1j * omega
        n = self.nstates
        out = np.empty((self.D.shape[0], self.D.shape[1], omega.size), dtype=complex)
        for k, p in enumerate(pts):
            out[:, :, k] = self.D + (self.C @ np.linalg.solve(p * np.eye(n) - self.A, self.B) if n else 0)
        return out


def _tustin(A, B, C, D, ts: float, prewarp: float | None):
    """Bilinear transform ``s = c (z - 1)/(z + 1)``, ``c = 2/ts`` or, prewarped at w0,
    ``c = w0 / tan(w0 ts / 2)`` (exact match of the response at w0).  Written in the
    balanced-friendly symmetric form: with ``M = (c I - A)^-1``,
    ``Ad = (c I + A) M``, ``Bd = sqrt(2c) M B``, ``Cd = sqrt(2c) C M``, ``Dd = D + C M B``."""
    import numpy as np

    n = A.shape[0]
    c = 2.0 / ts if prewarp is None else prewarp / np.tan(prewarp * ts / 2.0)
    M = np.linalg.inv(c * np.eye(n) - A)
    r = np.sqrt(2.0 * c)
    return (c * np.eye(n) + A) @ M, r * (M @ B), r * (C @ M), D + C @ M @ B


def _zoh(A, B, C, D, ts: float):
    """Zero-order-hold equivalent: ``[Ad Bd; 0 I] = expm([A B; 0 0] ts)``."""
    import numpy as np
    import scipy.linalg as sla

    n, m = B.shape
    blk = np.zeros((n + m, n + m))
    blk[:n, :n] = A * ts
    blk[:n, n:] = B * ts
    E = sla.expm(blk)
    return E[:n, :n], E[:n, n:], C.copy(), D.copy()


def discretize(sys: StateSpaceData, ts: float, method: str = "tustin", prewarp: float | None = None) -> StateSpaceData:
    """Discretize a continuous controller and balance the result.

    Parameters
    ----------
    sys : StateSpaceData, dt = 0
    ts : float
        Sample time in s, > 0.
    method : {"tustin", "zoh"}
    prewarp : float, optional
        Tustin prewarp frequency in rad/s (must be below pi/ts).

    Returns
    -------
    StateSpaceData with ``dt = ts``.
    """
    import numpy as np

    if method not in DISCRETIZATION_METHODS:
        raise ParameterError("discretize", method, f"one of {', '.join(DISCRETIZATION_METHODS)}")
    if prewarp is not None:
        if method != "tustin":
            raise ParameterError("prewarp", prewarp, "only used with --discretize tustin")
        if not 0 < prewarp < np.pi / ts:
            raise ParameterError("prewarp", prewarp, f"in (0, pi/ts) = (0, {np.pi / ts:.6g}) rad/s")
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (sys.A, sys.B, sys.C, sys.D))
    if A.shape[0] == 0:
        mats = (A, B, C, D)
    elif method == "tustin":
        mats = _tustin(A, B, C, D, ts, prewarp)
    else:
        mats = _zoh(A, B, C, D, ts)
    (Ad, Bd, Cd, Dd), _ = balance(*mats, dt=ts)
    return StateSpaceData(Ad, Bd, Cd, Dd, float(ts), sys.input_labels, sys.output_labels)
