"""Streamed signal files of ``qbilateral simulate`` (issue 10, section 3): Parquet with one
row group per chunk, CSV and npz written chunk by chunk, the [log] selection, the metrics
online, the figures from an online decimated copy; no whole log is ever built."""

from __future__ import annotations

import csv
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import qbilateral.experiments.simulate as simmod
import qbilateral.sim as sim
import qbilateral.sim.core as core
from qbilateral.experiments.metrics import metrics
from qbilateral.sim import ScenarioConfig, simulate
from qbilateral.sim.config import LOG_SIGNAL_NAMES

SCENARIO = """
[timing]
duration = 0.3
[environment]
preset = "aluminium"
"""


@pytest.fixture
def no_whole_log(monkeypatch):
    """simulate() / qb_sim_run of the whole log refused: the files must come from chunks."""

    def refuse(*a, **k):
        raise AssertionError("a whole log was built")

    monkeypatch.setattr(core, "_run", refuse)
    monkeypatch.setattr(sim, "simulate", refuse)


def _reference(text):
    import tomllib

    cfg = ScenarioConfig.from_dict(tomllib.loads(text))
    # every signal (simulate() alone returns the scenario's [log] columns)
    return cfg, simulate(cfg, signals=LOG_SIGNAL_NAMES)


@pytest.mark.parametrize("signals", [None, ["tau_fb_s", "th_m", "contact"]])
def test_files_equal_the_run(tmp_path, monkeypatch, signals):
    text = SCENARIO + ("" if signals is None else f"[log]\nevery = 3\nsignals = {json.dumps(signals)}\n")
    cfg, ref = _reference(text)
    n = cfg.timing.n_rows
    (tmp_path / "s.toml").write_text(text)
    monkeypatch.setattr(simmod, "CHUNK_ROWS", 333)  # several chunks, one not full
    drawn = {}
    real_plot = simmod.plot_run

    def spy(run, prefix, title):
        drawn.update(run)
        return real_plot(run, prefix, title)

    monkeypatch.setattr(simmod, "plot_run", spy)
    monkeypatch.setattr(simmod, "FIGURE_POINTS", 100)
    monkeypatch.setattr(core, "_run", lambda *a, **k: pytest.fail("a whole log was built"))
    lines = simmod.simulate_to_dir(tmp_path / "s.toml", tmp_path / "out")
    out = tmp_path / "out"
    assert [p.rsplit("/", 1)[1] for p in lines[:4]] == ["signals.csv", "signals.parquet", "signals.npz", "metrics.json"]
    cols = ["t", *(signals or [c for c in ref if c != "t"])]
    pf = pq.ParquetFile(out / "signals.parquet")
    assert pf.schema_arrow.names == cols and pf.metadata.num_rows == n
    assert pf.metadata.num_row_groups == -(-n // 333)  # one per chunk
    table = pf.read()
    npz = np.load(out / "signals.npz")
    assert sorted(npz.files) == sorted(cols)
    with open(out / "signals.csv", newline="") as f:
        header, *rows = list(csv.reader(f))
    assert header == cols and len(rows) == n
    for j, c in enumerate(cols):
        got = table.column(c).to_numpy()
        assert got.dtype == ref[c].dtype and np.array_equal(got, ref[c], equal_nan=True), c
        assert npz[c].dtype == ref[c].dtype and np.array_equal(npz[c], ref[c], equal_nan=True), c
        assert np.array_equal(np.array([float(r[j]) for r in rows]), ref[c].astype(float), equal_nan=True), c
    doc = json.loads((out / "metrics.json").read_text())
    want = metrics(ref, cfg.timing.ts)
    for group in ("rms", "max", "true_rms", "rfob_error_rms"):
        for k, v in want[group].items():
            assert doc[group][k] == pytest.approx(v, rel=1e-12), (group, k)
    assert doc["input_oscillation"] == pytest.approx(want["input_oscillation"], rel=1e-12)
    assert doc["duration"] == float(ref["t"][-1])
    # the figures: what the run logged (the files' columns, the metrics' and the figures'
    # signals), decimated online to at most FIGURE_POINTS rows
    stride = -(-n // 100)
    assert set(drawn) == {*cols, *core.METRIC_SIGNALS, *simmod.RUN_FIGURE_SIGNALS} and len(drawn["t"]) <= 100
    for k in drawn:
        assert np.array_equal(drawn[k], ref[k][::stride], equal_nan=True), k


def test_cli_builds_no_whole_log(tmp_path, no_whole_log):
    (tmp_path / "s.toml").write_text("[timing]\nduration = 0.05\n")
    lines = simmod.simulate_to_dir(tmp_path / "s.toml", tmp_path / "out")
    assert len(lines) == 6 and pq.ParquetFile(tmp_path / "out" / "signals.parquet").metadata.num_rows == 250


def test_decimator_is_a_strided_copy():
    rng = np.random.default_rng(3)
    whole = {"t": np.arange(1000.0), "x": rng.normal(size=1000)}
    for points, sizes in ((7, (1, 3, 996)), (1000, (500, 500)), (33, (10,) * 100)):
        d = simmod.Decimator(1000, points)
        i = 0
        for s in sizes:
            d.update({k: v[i : i + s] for k, v in whole.items()})
            i += s
        got = d.result()
        assert len(got["t"]) <= points
        assert all(np.array_equal(got[k], whole[k][:: d.stride]) for k in whole)


def test_rows_limit_names_log_every(tmp_path, monkeypatch):
    from qbilateral import ParameterError

    monkeypatch.setattr(simmod, "MAX_OUTPUT_ROWS", 100)
    (tmp_path / "s.toml").write_text("[timing]\nduration = 0.1\n[log]\nevery = 2\n")
    with pytest.raises(ParameterError, match=r"^log.every must be >= 5 for 500 samples"):
        simmod.simulate_to_dir(tmp_path / "s.toml", tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_signal_writer_streams_the_npz_through_raw_columns(tmp_path):
    """The npz is assembled from per-column raw files written as the chunks come (nothing
    reads the Parquet file back); the raw files are gone after close, and a failed run
    (close(complete=False)) writes no npz."""
    from qbilateral.experiments.simulate import SignalWriter

    rng = np.random.default_rng(5)
    chunks = [{"t": rng.standard_normal(n), "th_m": rng.standard_normal(n), "contact": rng.random(n) > 0.5} for n in (3, 1, 700)]
    paths = [tmp_path / f for f in ("s.csv", "s.parquet", "s.npz")]
    with SignalWriter(*paths, ("t", "th_m", "contact")) as w:
        for c in chunks:
            w.write(c)
    npz = np.load(paths[2])
    for name in ("t", "th_m", "contact"):
        assert np.array_equal(npz[name], np.concatenate([c[name] for c in chunks])), name
    assert npz["contact"].dtype == bool
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv", "s.npz", "s.parquet"]

    failed = tmp_path / "failed"
    failed.mkdir()
    w = SignalWriter(failed / "s.csv", failed / "s.parquet", failed / "s.npz", ("t",))
    w.write({"t": np.arange(4.0)})
    w.close(complete=False)
    assert sorted(p.name for p in failed.iterdir()) == ["s.csv", "s.parquet"]
