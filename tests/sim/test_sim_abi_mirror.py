"""The Python/C mirror checked field by field (src/qbilateral/sim/_native.py check_mirror
against csrc/src/sim_abi.c): every ctypes field's offset and size, every struct's sizeof,
the enum values and limits, and the logged signals' names; a perturbed mirror is refused
with an error naming the struct and field (or constant, or signal)."""

from __future__ import annotations

import ctypes

import pytest

from qbilateral.sim import _native as N
from qbilateral.sim.config import LOG_SIGNAL_NAMES

from sim_support import native  # noqa: F401 (fixture)


@pytest.fixture(scope="module")
def described(native):
    return N.library_description(native)


def test_mirror_matches_the_library(described):
    fields, consts, names = described
    N.check_mirror(fields, consts, names)  # raises on any difference
    assert set(fields) == set(N.MIRRORS)
    assert sum(len(t) - 1 for t in fields.values()) == sum(len(c._fields_) for c in N.MIRRORS.values())


def test_field_table_tiles_each_struct(described):
    # the C table lists every member: sorted by offset they cover the struct but for padding
    # (< 8 bytes, before an aligned member or at the end), so a member left out of the table
    # (wider than a padding hole) shows up as a gap
    for cname, table in described[0].items():
        size = table[None][1]
        end = 0
        for fname, (off, sz) in sorted(((f, v) for f, v in table.items() if f is not None), key=lambda x: x[1][0]):
            assert 0 <= off - end < 8, f"{cname}.{fname}: at {off}, the previous member ends at {end}"
            end = off + sz
        assert 0 <= size - end < 8, f"{cname}: members end at {end}, sizeof {size}"


def _clone(cls, fields):
    """A ctypes Structure named like cls with the given _fields_."""
    return type(cls.__name__, (ctypes.Structure,), {"_fields_": fields})


def _env(fields):
    return {**N.MIRRORS, "qb_env_params": _clone(N.EnvParams, fields)}


ENV = list(N.EnvParams._fields_)


@pytest.mark.parametrize(
    "mirrors, match",
    [
        # two members swapped: offsets move, the size stays
        (_env([ENV[0], ENV[1], ENV[3], ENV[2], *ENV[4:]]), r"qb_env_params\.position: library offset 8 size 8, Python offset 16"),
        # a member of the wrong type: its size and every later offset differ
        (_env([ENV[0], ("no_pull", ctypes.c_double), *ENV[2:]]), r"qb_env_params\.no_pull: library offset 4 size 4, Python offset 8 size 8"),
        # a member missing in the mirror (sizeof differs too)
        (_env(ENV[:-1]), r"qb_env_params\.exponent: not mirrored in Python"),
        # a member the library does not have
        (_env([*ENV, ("spare", ctypes.c_double)]), r"qb_env_params\.spare: not a field of the library's struct"),
        # a struct nested in the parameters, perturbed deep inside SimParams
        ({**N.MIRRORS, "qb_sim_params": _clone(N.SimParams, [(n, ctypes.c_int) if n == "substeps" else (n, t) for n, t in N.SimParams._fields_][:-1])},
         r"struct qb_sim_params: library sizeof \d+, Python \d+"),
    ],
    ids=["swapped", "wrong-type", "missing", "extra", "sim-params"],
)  # fmt: skip
def test_perturbed_mirror_is_refused(described, mirrors, match):
    with pytest.raises(N.NativeLibraryError, match=match):
        N.check_mirror(*described, mirrors=mirrors)


def test_perturbed_constants_and_signal_names_are_refused(described):
    fields, consts, names = described
    wrong = {**N.mirrored_constants(), "QB_ENV_HUNT_CROSSLEY": 3}
    with pytest.raises(N.NativeLibraryError, match=r"constant QB_ENV_HUNT_CROSSLEY: library 2, Python 3"):
        N.check_mirror(fields, consts, names, constants=wrong)
    # an environment kind the core has and the binding does not (QB_ENV_N_TYPES counts them)
    with pytest.raises(N.NativeLibraryError, match=r"constant QB_ENV_N_TYPES: library 4, Python 3"):
        N.check_mirror(fields, {**consts, "QB_ENV_N_TYPES": 4}, names)
    fewer = {k: v for k, v in N.mirrored_constants().items() if k != "QB_FRICTION_LINEAR_SATURATED"}
    with pytest.raises(N.NativeLibraryError, match=r"constant QB_FRICTION_LINEAR_SATURATED = 1: not mirrored"):
        N.check_mirror(fields, consts, names, constants=fewer)
    swapped = list(LOG_SIGNAL_NAMES)
    swapped[3], swapped[4] = swapped[4], swapped[3]
    with pytest.raises(N.NativeLibraryError, match=r"logged signals: .* column 3 \(library 'om_m', Python 'om_s'\)"):
        N.check_mirror(fields, consts, names, signal_names_expected=swapped)
    with pytest.raises(N.NativeLibraryError, match=r"logged signals: library 24 names, Python 23"):
        N.check_mirror(fields, consts, names, signal_names_expected=LOG_SIGNAL_NAMES[:-1])
