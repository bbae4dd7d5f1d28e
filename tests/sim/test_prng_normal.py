"""The normal deviates of the C core (qb_rng_normal, the ziggurat of qbilateral/prng.h):
their distribution over 10^6 draws against scipy.stats, independence of streams, the
generated tables against their generator, and the shipped library against the sources.

(Bit-exactness against an independent Python implementation of the documented algorithm:
test_sim_c_units.py::test_prng_matches_documented_algorithm.)  Fixed seeds throughout, so
every statistic below is one fixed number; the bounds are 5 standard errors (or p > 1e-3).
"""

from __future__ import annotations

import ctypes
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from sim_support import CSRC, ROOT, build_prng_driver, c_normals, cc, native  # noqa: F401 (fixtures)

N = 1_000_000

@pytest.fixture(scope="module")
def driver(cc, tmp_path_factory):
    return build_prng_driver(cc, tmp_path_factory.mktemp("prng_normal"))


def normals(exe, seed, stream, n=N):
    return c_normals(exe, seed, stream, n)


@pytest.fixture(scope="module")
def z(driver):
    return normals(driver, 12345, 0)


def test_ks_against_standard_normal(z):
    assert np.all(np.isfinite(z))
    res = stats.kstest(z, "norm")
    assert res.pvalue > 1e-3, res


def test_chi_square_on_fine_bins(z):
    """200 equiprobable bins of N(0, 1) (a wrong table entry shows up as a bad band of
    one layer's width, which a KS test can miss)."""
    edges = stats.norm.ppf(np.linspace(0.0, 1.0, 201))
    counts, _ = np.histogram(z, bins=edges)
    res = stats.chisquare(counts)
    assert res.pvalue > 1e-3, res


def test_moments_within_five_standard_errors(z):
    n = z.size
    assert abs(z.mean()) < 5 / np.sqrt(n)
    assert abs(z.var() - 1.0) < 5 * np.sqrt(2 / n)
    assert abs(stats.skew(z)) < 5 * np.sqrt(6 / n)
    assert abs(stats.kurtosis(z)) < 5 * np.sqrt(24 / n)  # excess kurtosis


@pytest.mark.parametrize("a", [1.0, 2.0, 3.0, 3.6541528853610088, 4.0])
def test_tail_frequencies(z, a):
    """P(|z| > a), among them the ziggurat's tail start r (its own path) and 4."""
    p = 2 * stats.norm.sf(a)
    got = np.mean(np.abs(z) > a)
    assert abs(got - p) < 5 * np.sqrt(p * (1 - p) / z.size), (a, got, p)


def test_symmetry(z):
    """P(z > 0) = 1/2 and the tail beyond r equally often on both sides."""
    n = z.size
    assert abs(np.mean(z > 0) - 0.5) < 5 * np.sqrt(0.25 / n)
    t = np.abs(z) > 3.6541528853610088
    pos = np.count_nonzero(z[t] > 0)
    assert abs(pos - t.sum() / 2) < 5 * np.sqrt(t.sum() / 4)


def test_streams_and_seeds_uncorrelated(driver, z):
    n = z.size
    others = {
        "seed 12345 stream 1": normals(driver, 12345, 1),
        "seed 12345 stream 2": normals(driver, 12345, 2),
        "seed 12346 stream 0": normals(driver, 12346, 0),
    }
    bound = 5 / np.sqrt(n)
    for name, w in others.items():
        assert not np.array_equal(w, z), name
        assert abs(np.corrcoef(z, w)[0, 1]) < bound, name
        assert abs(np.corrcoef(z * z, w * w)[0, 1]) < bound, name  # and their squares
    a, b = others["seed 12345 stream 1"], others["seed 12345 stream 2"]
    assert abs(np.corrcoef(a, b)[0, 1]) < bound
    # and within one stream, successive values (lags 1, 2)
    for lag in (1, 2):
        assert abs(np.corrcoef(z[:-lag], z[lag:])[0, 1]) < bound, lag
        assert abs(np.corrcoef(z[:-lag] ** 2, z[lag:] ** 2)[0, 1]) < bound, lag


def test_generated_tables_are_current(tmp_path):
    """csrc/src/prng_ziggurat_tables.h is exactly what tools/make_ziggurat_tables.py writes."""
    out = tmp_path / "tables.h"
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "make_ziggurat_tables.py"), str(out)],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr
    committed = (CSRC / "src" / "prng_ziggurat_tables.h").read_bytes()
    assert out.read_bytes() == committed, "regenerate: python tools/make_ziggurat_tables.py"


def test_library_matches_sources(driver, native):
    """The loaded core's qb_rng_normal (ctypes) gives the sources' sequence."""
    from qbilateral.sim import _native

    L = ctypes.CDLL(str(_native.library_path()))  # own function objects: argtypes stay local
    L.qb_rng_seed.argtypes = [ctypes.c_void_p, ctypes.c_uint64, ctypes.c_uint]
    L.qb_rng_seed.restype = None
    L.qb_rng_normal.argtypes = [ctypes.c_void_p]
    L.qb_rng_normal.restype = ctypes.c_double
    state = (ctypes.c_uint64 * 16)()  # larger than any qb_rng
    L.qb_rng_seed(state, 99, 1)
    got = np.array([L.qb_rng_normal(state) for _ in range(5000)])
    np.testing.assert_array_equal(got, normals(driver, 99, 1, 5000))
