"""Fast-path eligibility by one allowlist (csrc/src/sim_linear.c qbsim_fast_mode): each model
is asked whether it is linear between events, and a model kind the allowlist does not list
never runs on the precomputed RK4 maps (csrc/tests/test_sim_fastpath.c)."""

from __future__ import annotations

import re
import subprocess

from sim_support import CSRC, build_c, cc  # noqa: F401 (fixture)
from test_sim_c_units import SIM_SOURCES, WRAP


def _unlisted_environment_header(directory):
    """A copy of environment.h whose enum has one kind more, QB_ENV_UNLISTED, before
    QB_ENV_N_TYPES: a kind added to the model but not to the fast paths' allowlist."""
    text = (CSRC / "include" / "qbilateral" / "environment.h").read_text()
    new, n = re.subn(r"\bQB_ENV_N_TYPES\s*\}", "QB_ENV_UNLISTED, QB_ENV_N_TYPES }", text)
    assert n == 1, "environment.h: the kinds' enum does not end with QB_ENV_N_TYPES"
    (directory / "qbilateral").mkdir(parents=True)
    (directory / "qbilateral" / "environment.h").write_text(new)
    return directory


def test_allowlist_and_an_unlisted_environment_kind_runs_the_general_path(cc, tmp_path):
    inc = _unlisted_environment_header(tmp_path / "include")
    exe = build_c(cc, [CSRC / "tests" / "test_sim_fastpath.c", *(CSRC / "src" / s for s in SIM_SOURCES)],
                  tmp_path / "t", [*WRAP, "-DQB_TEST_UNLISTED_ENV"], include_first=[inc])  # fmt: skip
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "ALL OK" in res.stdout, res.stdout + res.stderr
