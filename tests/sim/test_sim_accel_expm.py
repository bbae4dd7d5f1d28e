"""The matrix exponential of the adaptive integrator's exact accelerator (csrc/src/expm.c,
Higham 2005 scaling and squaring with Pade 13) against scipy.linalg.expm: random matrices
over the norms that select each Pade degree and the squarings (where scipy's own error
exceeds the bound, against a 60-digit mpmath exponential), and the accelerator's own
Van Loan generators (a rigid side in Kelvin-Voigt contact and a two-inertia side, with the
accelerometer filter, the drive lag and the operator input's polynomial chain)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from scipy.linalg import expm

from sim_support import CSRC, build_c, cc  # noqa: F401 (fixture)

RTOL = 1e-13


@pytest.fixture(scope="module")
def c_expm(cc, tmp_path_factory):
    exe = build_c(cc, [CSRC / "tests" / "expm_driver.c", CSRC / "src" / "expm.c"],
                  tmp_path_factory.mktemp("expm") / "expm_driver")  # fmt: skip

    def run(mats):
        text = "".join(f"{a.shape[0]} " + " ".join(repr(float(v)) for v in a.ravel()) + "\n" for a in mats)
        out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        tok, res = out.stdout.split(), []
        for a in mats:
            n = a.shape[0]
            if tok[0] == "FAIL":
                res.append(None)
                tok = tok[1:]
            else:
                res.append(np.array([float(t) for t in tok[: n * n]]).reshape(n, n))
                tok = tok[n * n:]
        return res

    return run


def _rel(E, R):
    return np.max(np.abs(E - R)) / np.max(np.abs(R))


def test_random_matrices_agree_with_scipy(c_expm):
    rng = np.random.default_rng(10)
    mats = []
    for n in (1, 2, 3, 5, 8, 13, 22, 24):
        for scale in (1e-3, 0.1, 0.7, 2.0, 5.0, 30.0):  # every Pade degree, 0..6 squarings
            a = rng.standard_normal((n, n))
            mats.append(scale * a / max(np.linalg.norm(a, 1), 1e-300))
        mats.append(rng.standard_normal((n, n)) * 3.0)  # unnormalised
    got = c_expm(mats)
    far = 0
    for a, e in zip(mats, got):
        assert e is not None
        if _rel(e, expm(a)) >= RTOL:
            # scipy's own error exceeds the bound on the unnormalised, fast-growing cases
            # (e^25 from a 2 x 2 of norm 30: 6.7e-13): there the 60-digit exponential decides
            far += 1
            assert _rel(e, _exact(a)) < RTOL, (a.shape, np.linalg.norm(a, 1))
    assert far <= 3  # the normalised ones all agree with scipy itself


def _exact(a):
    import mpmath as mp

    with mp.workdps(60):
        return np.array(mp.expm(mp.matrix(a.tolist())).tolist(), dtype=float)


def _van_loan(A, Bcols, S, T):
    n, m = A.shape[0], S.shape[0]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:], M[n:, n:] = A, Bcols, S
    return M * T


def _chain(T, lag, m_poly):
    """The input generator: 1, u (constant), the lag (rate -lag), the polynomial chain."""
    m = 3 + m_poly
    S = np.zeros((m, m))
    S[2, 2] = -lag
    for j in range(m_poly - 1):
        S[3 + j, 4 + j] = 1.0 / T
    return S


def test_the_accelerators_generators_agree_with_scipy(c_expm):
    T, J, B, Ke, De, w, k, wl = 2e-4, 1.0e-4, 1e-4, 1e4, 1.0, 2 * np.pi * 2500, 0.05 / 9.80665, 2 * np.pi * 300
    # a rigid slave in Kelvin-Voigt contact with the saturated-linear band (damping + tau_c / v_c)
    for extra in (0.0, 0.05 / 0.01):
        A = np.array([[0, 1, 0], [-Ke / J, -(B + De + extra) / J, 0], [-w * k * Ke / J, -w * k * (B + De + extra) / J, -w]])
        b = np.array([[0, 0, 0], [Ke * 0.01 / J, 1 / J, 1 / J], [w * k * Ke * 0.01 / J, w * k / J, w * k / J]])
        M = _van_loan(A, b, _chain(T, wl, 0), T)
        (e,) = c_expm([M])
        assert _rel(e, expm(M)) < RTOL
    # a two-inertia master with its operator impedance and the quintic input chain
    Jm, Jl, Ks, Ds, Kh, Dh = 1e-4, 2e-4, 50.0, 0.01, 2.0, 0.05
    A = np.array([[0, 1, 0, 0, 0], [-Ks / Jm, -(B + Ds) / Jm, Ks / Jm, Ds / Jm, 0], [0, 0, 0, 1, 0],
                  [Ks / Jl, Ds / Jl, -(Ks + Kh) / Jl, -(Ds + Dh) / Jl, 0], [0, 0, 0, 0, -w]])  # fmt: skip
    A[4, :4] = w * k * A[3, :4]
    b = np.zeros((5, 9))
    b[1, 1] = b[1, 2] = 1 / Jm
    b[3, 3] = 1 / Jl
    b[4, 3] = w * k / Jl
    for TT in (T, 1e-3):
        M = _van_loan(A, b, _chain(TT, wl, 6), TT)
        (e,) = c_expm([M])
        assert _rel(e, expm(M)) < RTOL


def test_refuses_non_finite_input(c_expm):
    a = np.eye(3)
    a[1, 2] = np.nan
    assert c_expm([a]) == [None]
