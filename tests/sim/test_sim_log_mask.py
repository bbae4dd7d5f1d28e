"""The core logs only the chosen signals (qb_sim_params.log_mask, sim.h; issue 10 section 3
"log.signals"), and skips the parts nobody reads (accelerometers, observers), bit for bit.

- a run logging a subset returns exactly those columns, equal bit for bit to the same
  columns of a run logging every signal (every integrator; a controller that reads the
  accelerometers and one that does not);
- the core writes n_logged x n_rows doubles, no more (a guard after a 3-column buffer), in
  one run and in chunks; Python allocates n_logged columns (simulate, iter_chunks,
  simulate_metrics);
- bad signal names are refused, by name; a mask naming no signal of the core is refused;
- the semi-implicit Euler path (the reference problem and two paper scenarios run with it)
  against golden values recorded from the core before this change (float.hex: bit for bit).
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import numpy as np
import pytest

import qbilateral.sim.core as core
from qbilateral._errors import ParameterError
from qbilateral.experiments.metrics import metrics
from qbilateral.experiments.scenarios import load_experiment, method_config
from qbilateral.sim import _native as N
from qbilateral.sim import design_for, iter_chunks, load_scenario, simulate, simulate_metrics
from qbilateral.sim.config import LOG_SIGNAL_NAMES

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "benchmarks" / "reference_problem.toml"
SUBSET = ["th_s", "tau_fb_m", "contact"]


def _case(name, method, **over):
    cfg, d = method_config(load_experiment(ROOT / "scenarios" / name), method)
    return cfg.replace(**{"timing.duration": 0.4, **over}), d


@pytest.fixture(scope="module")
def cases():
    """(label, config, design): 2ch-miso-divided reads the accelerometers, 2ch-miso does not;
    RK4 (fast paths), semi-implicit Euler, adaptive."""
    out = []
    for name, m in (("case2_aluminium.toml", 6), ("case1_aluminium.toml", 2)):
        for integ in ("rk4", "semi_implicit_euler", "adaptive"):
            cfg, d = _case(name, m, **{"timing.integrator": integ})
            out.append((f"{name}:m{m}:{integ}", cfg, d))
    return out


def test_subset_equals_the_full_run(cases):
    for label, cfg, d in cases:
        full = simulate(cfg, d, signals=LOG_SIGNAL_NAMES)
        assert list(full) == list(LOG_SIGNAL_NAMES), label
        for subset in (SUBSET, ["th_m"], ["rfob_s", "v_est_m"], list(core.METRIC_SIGNALS), ["acc_meas_s", "t"]):
            got = simulate(cfg, d, signals=subset)
            assert list(got) == subset, (label, subset)  # exactly those, in the order asked
            for k in subset:
                assert got[k].dtype == full[k].dtype and np.array_equal(got[k], full[k], equal_nan=True), (label, k)


def test_a_signal_not_logged_is_named(cases):
    _, cfg, d = cases[0]
    for run in (simulate(cfg, d, signals=["th_m"]), next(iter_chunks(cfg, d, signals=["th_m"]))):
        with pytest.raises(KeyError, match="'tau_fb_m': a signal this run did not log \\(logged: th_m\\)"):
            run["tau_fb_m"]
        with pytest.raises(KeyError, match="^'nope'$"):
            run["nope"]


def test_chunks_of_a_subset_equal_the_full_run(cases):
    label, cfg, d = cases[1]  # semi-implicit Euler
    full = simulate(cfg, d, signals=LOG_SIGNAL_NAMES)
    parts = list(iter_chunks(cfg, d, chunk_rows=333, signals=SUBSET))
    assert len(parts) > 1 and all(list(p) == SUBSET for p in parts)
    for k in SUBSET:
        assert np.array_equal(np.concatenate([p[k] for p in parts]), full[k]), k


def test_scenario_log_signals_choose_what_simulate_returns(cases):
    _, cfg, d = cases[0]
    got = simulate(cfg.replace(**{"log.signals": ["tau_fb_s", "th_m"]}), d)
    assert list(got) == ["t", "tau_fb_s", "th_m"]  # log.columns: t first
    assert list(simulate(cfg, d)) == list(LOG_SIGNAL_NAMES)  # none chosen: every signal


def test_metrics_only_run_logs_the_metrics_signals(cases, monkeypatch):
    label, cfg, d = cases[4]  # 2ch-miso, semi-implicit Euler
    want = metrics(simulate(cfg, d, signals=LOG_SIGNAL_NAMES), cfg.timing.ts)
    shapes = []
    real = core._output_array
    monkeypatch.setattr(core, "_output_array", lambda n, rows: shapes.append((n, rows)) or real(n, rows))
    got = simulate_metrics(cfg, d, chunk_rows=500)
    assert shapes == [(len(core.METRIC_SIGNALS), 500)]
    for group in ("rms", "max", "true_rms", "rfob_error_rms"):
        for k, v in want[group].items():
            assert got[group][k] == pytest.approx(v, rel=1e-12), (group, k)
    assert got["input_oscillation"] == pytest.approx(want["input_oscillation"], rel=1e-12)


def test_python_allocates_the_logged_columns_only(cases, monkeypatch):
    _, cfg, d = cases[1]
    shapes = []
    real = core._output_array
    monkeypatch.setattr(core, "_output_array", lambda n, rows: shapes.append((n, rows)) or real(n, rows))
    rows = cfg.timing.n_rows
    simulate(cfg, d, signals=SUBSET)
    simulate(cfg, d)
    list(iter_chunks(cfg, d, chunk_rows=100, signals=["th_m"]))
    list(iter_chunks(cfg, d, chunk_rows=100))
    assert shapes == [(3, rows), (24, rows), (1, 100), (24, 100)]


def _params(cfg, d, signals):
    return core._prepare(cfg, d, signals)


def test_core_writes_n_logged_columns_and_no_more(cases):
    """A 3-column buffer with a guard after it: the core writes 3 x n_rows doubles."""
    L = N.lib()
    for label, cfg, d in cases[:2]:
        _, _, p, keep, wlen, rows, (names, logged) = _params(cfg, d, SUBSET)
        assert L.qb_sim_n_logged(ctypes.byref(p)) == 3 and logged == ("th_s", "tau_fb_m", "contact")
        work = np.zeros(wlen)
        buf = np.full(3 * rows + 64, 12345.0)
        done = ctypes.c_int64()
        rc = L.qb_sim_run(ctypes.byref(p), core._ptr(work), wlen, core._ptr(buf), rows, ctypes.byref(done))
        assert rc == N.QB_OK and done.value == rows, label
        assert np.all(buf[3 * rows:] == 12345.0), label  # nothing past n_logged x n_rows
        assert not np.any(buf[: 3 * rows] == 12345.0), label
        full = simulate(cfg, d, signals=LOG_SIGNAL_NAMES)
        for c, name in enumerate(logged):
            assert np.array_equal(buf[c * rows:(c + 1) * rows], full[name].astype(float)), (label, name)
        # chunked: each chunk's buffer holds 3 x max_rows
        state = ctypes.create_string_buffer(int(L.qb_sim_state_size()))
        work2 = np.zeros(wlen)  # outlives the run (the core keeps pointers into it)
        assert L.qb_sim_init(state, ctypes.byref(p), core._ptr(work2), wlen) == N.QB_OK
        chunk = np.full(3 * 50 + 16, -7.0)
        assert L.qb_sim_run_chunk(state, core._ptr(chunk), 50, ctypes.byref(done)) == N.QB_OK and done.value == 50
        assert np.all(chunk[150:] == -7.0)
        assert np.array_equal(chunk[:50], full["th_s"][:50]) and np.array_equal(chunk[50:100], full["tau_fb_m"][:50])
        del keep, work2


def test_no_mask_logs_every_signal(cases):
    L = N.lib()
    _, cfg, d = cases[0]
    p, keep = core.build_params(cfg, d)
    assert p.log_mask == 0 and L.qb_sim_n_logged(ctypes.byref(p)) == len(LOG_SIGNAL_NAMES)


def test_mask_beyond_the_signals_refused(cases):
    L = N.lib()
    _, cfg, d = cases[0]
    p, keep = core.build_params(cfg, d)
    p.log_mask = 1 << len(LOG_SIGNAL_NAMES)
    assert L.qb_sim_workspace_len(ctypes.byref(p)) == N.QB_EINVAL
    assert L.qb_sim_n_logged(ctypes.byref(p)) == N.QB_EINVAL
    p.log_mask = (1 << 3) | (1 << 40)
    assert L.qb_sim_workspace_len(ctypes.byref(p)) == N.QB_EINVAL


@pytest.mark.parametrize(
    "signals, message",
    [
        (["th_m", "nope"], "signals[1] must be one of t, th_m,"),
        (["th_m", "th_m"], "signals[1] must be a signal not already in the list"),
        ("th_m", "signals must be a list of signal names"),
        ([], "signals must be a non-empty list of signal names"),
    ],
)
def test_bad_signal_names_refused(cases, signals, message):
    _, cfg, d = cases[0]
    with pytest.raises(ParameterError) as err:
        simulate(cfg, d, signals=signals)
    assert message in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ParameterError):
        next(iter_chunks(cfg, d, signals=signals))


# ---------------------------------------------------- semi-implicit Euler, golden ----

#: Recorded from the core before the log mask and the semi-implicit Euler rework (commit
#: a9e6f53), every signal logged: the reference problem's th_m(end), th_s(end),
#: rms(th_m - th_s) and sum(tau_reac_s); two paper scenarios (1 s, semi-implicit Euler)
#: th_m(end), th_s(end), sum(tau_reac_s), sum(acc_meas_m), sum(rfob_s).
GOLDEN_REFERENCE = ("-0x1.424858651405ep-5", "-0x1.3a1c6810a3139p-5", "0x1.6dd67496c71c6p-6", "0x1.8a30c1b25924ap+12")
GOLDEN_CASES = {
    ("case2_aluminium.toml", 6): ("0x1.b25ed03f3277bp-3", "0x1.99a3401a42b11p-3", "0x1.0042410463f0fp+8", "0x1.feb8b59f559b3p+10", "0x1.fe013de0afd7dp+7"),
    ("case1_sponge.toml", 1): ("0x1.ebff7e1b333edp-3", "0x1.eba40a39564e5p-3", "0x1.6424a9f7d59b4p+7", "nan", "0x1.631b63efa686bp+7"),
}  # fmt: skip


@pytest.fixture(scope="module")
def reference():
    cfg = load_scenario(REFERENCE)
    return cfg, design_for(cfg)


@pytest.mark.parametrize("signals", [LOG_SIGNAL_NAMES, ["th_m", "th_s", "tau_reac_s"]])
def test_reference_problem_golden(reference, signals):
    """Every signal logged (accelerometers and observers run) and the problem's outputs only
    (they are skipped): the same bits."""
    cfg, d = reference
    r = simulate(cfg, d, signals=signals)
    rms = math.sqrt(np.mean((r["th_m"] - r["th_s"]) ** 2))
    got = (r["th_m"][-1].hex(), r["th_s"][-1].hex(), rms.hex(), float(np.sum(r["tau_reac_s"])).hex())
    assert got == GOLDEN_REFERENCE


@pytest.mark.parametrize("case", sorted(GOLDEN_CASES))
def test_semi_implicit_euler_golden(case):
    cfg, d = method_config(load_experiment(ROOT / "scenarios" / case[0]), case[1])
    cfg = cfg.replace(**{"timing.integrator": "semi_implicit_euler", "timing.duration": 1.0})
    for signals in (LOG_SIGNAL_NAMES, ["th_m", "th_s", "tau_reac_s"]):
        r = simulate(cfg, d, signals=signals)
        got = [r["th_m"][-1].hex(), r["th_s"][-1].hex(), float(np.sum(r["tau_reac_s"])).hex()]
        if "acc_meas_m" in r:
            got += [float(np.sum(r["acc_meas_m"])).hex(), float(np.sum(r["rfob_s"])).hex()]
        assert tuple(got) == GOLDEN_CASES[case][: len(got)], signals
