"""The exact layer on python-flint (qbilateral.design._qs) against sympy's, an independent
implementation: the field operations of Q(s) (hypothesis), the matrix operations, and every
preset and formulation (rigid, two-inertia and LTI devices) computed again with sympy's
``DomainMatrix`` over ``QQ.frac_field(s)`` and compared element by element, exactly.

Nothing here goes through the package's own sympy conversions (``FIELD.to_sympy``): the
sympy elements are built from the coefficients (:func:`to_K`).
"""

from fractions import Fraction
from pathlib import Path

import pytest
import sympy as sp
from flint import fmpq, fmpq_poly
from hypothesis import given, settings
from hypothesis import strategies as st
from sympy import QQ
from sympy.polys.matrices import DomainMatrix

from qbilateral.design import _rational as R
from qbilateral.design import design
from qbilateral.design._qs import FIELD, RationalFunction, RationalMatrix, qq_hstack, qq_matrix, qq_rref, qq_vstack
from qbilateral.design.presets import formulation_plants
from qbilateral.device import Device, LtiSide, load_device

ROOT = Path(__file__).resolve().parents[2]
s = sp.Symbol("s")
K = QQ.frac_field(s)
KS = K.gens[0]


def to_K(el: RationalFunction):
    """The element of sympy's Q(s) with the same coefficients."""
    def poly(p):
        return sum((K(QQ(int(c.p), int(c.q))) * KS**k for k, c in enumerate(p.coeffs())), K(0))

    return poly(el.numer) / poly(el.denom)


def to_DM(M: RationalMatrix) -> DomainMatrix:
    return DomainMatrix([[to_K(e) for e in row] for row in M.to_list()], M.shape, K)


def same(M: RationalMatrix, ref: DomainMatrix) -> bool:
    return M.shape == ref.shape and to_DM(M) == ref


def canonical(el: RationalFunction) -> bool:
    """Monic denominator, coprime parts (gcd computed by sympy), zero as 0/1."""
    n = sp.Poly([sp.Rational(int(c.p), int(c.q)) for c in reversed(el.numer.coeffs())] or [0], s)
    d = sp.Poly([sp.Rational(int(c.p), int(c.q)) for c in reversed(el.denom.coeffs())], s)
    if n.is_zero:
        return d == sp.Poly(1, s)
    return d.LC() == 1 and sp.gcd(n, d).degree() == 0


# ---- the field ---------------------------------------------------------------------------
coeff = st.fractions(min_value=-50, max_value=50, max_denominator=12)
polys = st.lists(coeff, min_size=1, max_size=5)
nonzero = polys.filter(lambda c: any(x != 0 for x in c))


def build(num, den):
    """The same function in both implementations, from ascending coefficient lists."""
    f = RationalFunction(fmpq_poly([fmpq(c.numerator, c.denominator) for c in num]), fmpq_poly([fmpq(c.numerator, c.denominator) for c in den]))
    k = sum((K(QQ(c.numerator, c.denominator)) * KS**i for i, c in enumerate(num)), K(0)) / sum(
        (K(QQ(c.numerator, c.denominator)) * KS**i for i, c in enumerate(den)), K(0)
    )
    return f, k


elements = st.builds(build, polys, nonzero)
#: matrix entries: lower degrees (sympy's 3 x 3 inverse over Q(s) is the slow side)
small = st.builds(build, st.lists(coeff, min_size=1, max_size=3), st.lists(coeff, min_size=1, max_size=2).filter(lambda c: any(x != 0 for x in c)))


@settings(max_examples=80, deadline=None)
@given(elements, elements)
def test_field_operations_agree_with_sympy_and_stay_canonical(x, y):
    (a, ka), (b, kb) = x, y
    assert to_K(a) == ka and canonical(a)
    for got, want in ((a + b, ka + kb), (a - b, ka - kb), (a * b, ka * kb), (-a, -ka), (a**3, ka**3), (3 - a, 3 - ka)):
        assert to_K(got) == want and canonical(got)
    if b:
        assert to_K(a / b) == ka / kb and canonical(a / b)
        assert to_K(b**-2) == kb**-2 and canonical(b**-2)
        assert b * b.inverse() == 1 and b / b == FIELD(1)


@settings(max_examples=60, deadline=None)
@given(elements, elements, elements)
def test_field_axioms(x, y, z):
    a, b, c = x[0], y[0], z[0]
    assert (a + b) + c == a + (b + c) and (a * b) * c == a * (b * c)
    assert a * (b + c) == a * b + a * c and a + b == b + a and a * b == b * a
    assert a - a == 0 and a + 0 == a and a * 1 == a
    if c:
        # the canonical form is unique: the same function built through a common factor is
        # equal, with equal parts and hash
        d = (a * c) / c
        assert d == a and d.numer == a.numer and d.denom == a.denom and hash(d) == hash(a)


@settings(max_examples=60, deadline=None)
@given(polys, nonzero, nonzero)
def test_a_common_factor_is_cancelled_at_construction(num, den, g):
    f = lambda c: fmpq_poly([fmpq(x.numerator, x.denominator) for x in c])  # noqa: E731
    a = RationalFunction(f(num), f(den))
    b = RationalFunction(f(num) * f(g), f(den) * f(g) * 7)
    assert b == a * fmpq(1, 7) and canonical(b)


def test_values_and_constants():
    x = R.S
    e = (x + 2) / (x**2 + 3 * x)
    assert e(1) == fmpq(3, 4) and R.dc_value(1 / (x + 4)) == 0.25 and R.dc_value(e) == float("inf")
    assert FIELD(Fraction(1, 3)) == fmpq(1, 3) == sp.Rational(1, 3) * FIELD(1) and hash(FIELD(fmpq(3, 4))) == hash(Fraction(3, 4))
    with pytest.raises(ZeroDivisionError):
        e(0)
    with pytest.raises(TypeError):  # floats are not exact: _rational.exact turns them into rationals
        e + 0.5
    assert repr(1 / (fmpq(51, 1000000) * x**2 + fmpq(177, 1000000) * x)) == "1000000/(51*s**2 + 177*s)"
    assert FIELD.from_sympy((2 * s + 1) / (s**2 - 1)) == (2 * x + 1) / (x**2 - 1)
    assert sp.simplify(FIELD.to_sympy(e) - (s + 2) / (s**2 + 3 * s)) == 0


# ---- matrices ----------------------------------------------------------------------------
@settings(max_examples=20, deadline=None)
@given(st.lists(small, min_size=9, max_size=9), st.lists(small, min_size=6, max_size=6))
def test_matrix_operations_agree_with_domainmatrix(es, fs):
    A = RationalMatrix([[e[0] for e in es[i : i + 3]] for i in (0, 3, 6)])
    B = RationalMatrix([[f[0] for f in fs[i : i + 2]] for i in (0, 2, 4)])
    dA, dB = to_DM(A), to_DM(B)
    assert same(A * B, dA * dB) and same(A + A, dA + dA) and same(A - A.transpose(), dA - dA.transpose())
    assert to_K(A.det()) == dA.det()
    if dA.det() != K(0):
        assert same(A.inv(), dA.inv()) and A * A.inv() == RationalMatrix.eye(3)
    else:
        with pytest.raises(ZeroDivisionError):
            A.inv()
    P = B.transpose()  # 2 x 3: the right pseudo-inverse of (13)
    dP = to_DM(P)
    if (dP * dP.transpose()).det() != K(0):
        assert same(R.pseudo_inverse(P), dP.transpose() * (dP * dP.transpose()).inv())
    assert same(RationalMatrix.hstack(A, B), DomainMatrix.hstack(dA, dB)) and same(RationalMatrix.vstack(A, B.transpose() * A[0, 0]), DomainMatrix.vstack(dA, dB.transpose() * dA[0, 0].element))


def test_rational_matrices_over_q():
    M = qq_matrix([[1, 2, 3], [2, 4, 6], [0, 1, fmpq(1, 2)]], 3, 3)
    dM = DomainMatrix([[QQ(1), QQ(2), QQ(3)], [QQ(2), QQ(4), QQ(6)], [QQ(0), QQ(1), QQ(1, 2)]], (3, 3), QQ)
    Rr, piv = qq_rref(M)
    dR, dpiv = dM.rref()
    assert piv == tuple(dpiv) and [[str(x) for x in row] for row in Rr.table()] == [[str(x) for x in row] for row in dR.to_list()]
    assert qq_hstack(M, qq_matrix([], 3, 0)).table() == M.table() and qq_vstack(M, M).nrows() == 6


# ---- every design, again in sympy ----------------------------------------------------------
RIGID_AS_LTI = LtiSide(
    [[0, 1], [0, "-1.77e-4/5.10e-5"]],
    [[0, 0], ["1/5.10e-5", "1/5.10e-5"]],
    [[1, 0], [1, 0], [0, 1], [0, "-1.77e-4/5.10e-5"]],
    [[0, 0], [0, 0], [0, 0], ["1/5.10e-5", "1/5.10e-5"]],
)
TWO_INERTIA = load_device(ROOT / "examples" / "devices" / "harmonic_drive_joint.toml")
DEVICES = {"rigid": None, "two-inertia": TWO_INERTIA, "lti": Device(RIGID_AS_LTI, TWO_INERTIA.slave)}
CASES = [(p, "rigid", {}) for p in ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")]
CASES += [(p, dev, {}) for p in ("2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided") for dev in ("two-inertia", "lti")]
CASES += [("2ch-miso", "rigid", {"position_scale": 0.5, "force_scale": 2.0, "q_order": 4, "q_family": "binomial"})]


def _resolvent_sympy(side) -> DomainMatrix:
    """``C (sI - A)^-1 B + D`` of a side's exact state space, in sympy's DomainMatrix."""
    A, B, C, D = ([[K(QQ(x.numerator, x.denominator)) for x in row] for row in M] for M in side._exact_matrices())
    n = len(A)
    dm = lambda rows, r, c: DomainMatrix(rows, (r, c), K)  # noqa: E731
    sI_A = dm([[KS * int(i == j) - A[i][j] for j in range(n)] for i in range(n)], n, n)
    return dm(C, len(C), n) * sI_A.inv() * dm(B, n, len(B[0])) + dm(D, len(D), len(D[0]))


@pytest.mark.parametrize("preset,device,kw", CASES, ids=[f"{p}-{d}-{'+'.join(kw) or 'default'}" for p, d, kw in CASES])
def test_design_equals_the_sympy_domainmatrix_computation(preset, device, kw):
    dev = DEVICES[device]
    d = design(preset, device=dev, **kw)
    for side in d.device.sides():  # the plant: the device's transfer matrix
        assert same(side.transfer_matrix(), _resolvent_sympy(side))
    f = d.formulation
    if f == "4ch":
        from qbilateral.design.fourchannel import FourChannelGains, four_channel_parts

        M_tau, M_th = (to_DM(M) for M in four_channel_parts(d.master, d.slave, FourChannelGains()))
        ref = -((DomainMatrix.eye(2, K) - M_tau).inv() * M_th)
    else:
        pinv = lambda P: P.transpose() * (P * P.transpose()).inv()  # noqa: E731
        plants = [to_DM(P) for P in formulation_plants(d.device, f)]
        a, b = R.exact(d.parameters.get("position_scale", 1)), R.exact(d.parameters.get("force_scale", 1))
        ratio = K(QQ(int((a / b).p), int((a / b).q)))
        P0 = plants[0]
        P0 = DomainMatrix([[e * (ratio if j == 1 else K(1)) for j, e in enumerate(row)] for row in P0.to_list()], P0.shape, K)
        I2 = DomainMatrix.eye(2, K)
        if f in ("miso", "mimo"):
            Q = to_DM(d.design_q["Q"])
            ref = (I2 - Q).inv() * Q * pinv(P0)
        else:
            Q1, Q2 = to_DM(d.design_q["Q1"]), to_DM(d.design_q["Q2"])
            left, P1p = (I2 - Q1).inv(), pinv(P0)
            ref = DomainMatrix.hstack(left * (Q1 - Q2) * P1p, left * Q2 * P1p * pinv(plants[1]))
        if (a, b) != (1, 1):  # back to the physical signals: C = diag(1, 1/beta) C' diag(a_i)
            col = [K(QQ(int(a.p), int(a.q))) if n.strip().endswith(("th_s", "acc_s")) and " - " not in n else K(1) for n in d.inputs]
            rows = ref.to_list()
            ref = DomainMatrix([[e * col[j] / (K(QQ(int(b.p), int(b.q))) if i == 1 else K(1)) for j, e in enumerate(row)] for i, row in enumerate(rows)], ref.shape, K)
    assert same(d.C, ref)
    # the exact minimal realization (sigma = s / w_ref) reproduces C exactly, in sympy
    r = d.realization
    w = QQ(int(r.w_ref.p), int(r.w_ref.q))
    qdm = lambda M: DomainMatrix([[K(QQ(int(x.p), int(x.q))) for x in row] for row in (M.table() if M.nrows() and M.ncols() else [])] or [[]] * M.nrows(), (M.nrows(), M.ncols()), K)  # noqa: E731
    n = r.order
    sigma = KS / K(w)
    sI_A = DomainMatrix([[sigma * int(i == j) for j in range(n)] for i in range(n)], (n, n), K) - qdm(r.A)
    G = qdm(r.C) * sI_A.inv() * qdm(r.B) + qdm(r.D)
    assert same(d.C, G)
    assert n == d.mcmillan_degree


def test_exact_realization_matches_sympy_rref():
    """The observability reduction's RREF and pivots (FLINT) are sympy's for the divided MIMO design."""
    d = design("2ch-mimo-divided")
    B, C = d.realization.B, d.realization.C
    O = qq_vstack(C, C * d.realization.A)
    dO = DomainMatrix([[QQ(int(x.p), int(x.q)) for x in row] for row in O.table()], (O.nrows(), O.ncols()), QQ)
    Rr, piv = qq_rref(O)
    dR, dpiv = dO.rref()
    assert piv == tuple(dpiv) and [[str(x) for x in row] for row in Rr.table()] == [[str(x) for x in row] for row in dR.to_list()]
    assert qq_hstack(B, B).ncols() == 2 * B.ncols() and qq_matrix(B.table(), B.nrows(), B.ncols()) == B
