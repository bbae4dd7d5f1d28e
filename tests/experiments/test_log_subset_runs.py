"""A scenario's [log] signals choose the files' columns only: the metrics of simulate --out,
of a sweep point and of reproduce read the signals they need whatever the scenario logs,
with the same values as a run that logs every signal."""

import json

import numpy as np
import pytest

from qbilateral.experiments.metrics import metrics
from qbilateral.experiments.simulate import simulate_to_dir
from qbilateral.sim import ScenarioConfig, design_for, simulate
from qbilateral.sweep import read_results, run_sweep

SCENARIO = """
[meta]
name = "log subset"
[timing]
duration = 0.2
[controller]
preset = "2ch-miso"
[environment]
preset = "sponge"
[log]
signals = ["th_m"]
"""

METRIC_KEYS = ("rms", "max", "input_oscillation", "true_rms", "rfob_error_rms")


@pytest.fixture(scope="module")
def full_metrics():
    cfg = ScenarioConfig.from_dict({"timing": {"duration": 0.2}, "controller": {"preset": "2ch-miso"}, "environment": {"preset": "sponge"}})
    return metrics(simulate(cfg, design_for(cfg)), cfg.timing.ts)  # every signal logged


def test_simulate_out_writes_the_chosen_columns_and_the_full_metrics(tmp_path, full_metrics):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    simulate_to_dir(path, tmp_path / "out")
    header = (tmp_path / "out" / "signals.csv").read_text().splitlines()[0]
    assert header == "t,th_m"
    assert sorted(np.load(tmp_path / "out" / "signals.npz").files) == ["t", "th_m"]
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())
    for k in METRIC_KEYS:
        assert doc[k] == full_metrics[k], k  # the same bits as the run that logs everything


def test_sweep_point_metrics_do_not_depend_on_the_scenarios_log(tmp_path, full_metrics):
    base = tmp_path / "s.toml"
    base.write_text(SCENARIO)
    spec = tmp_path / "spec.toml"
    spec.write_text(f'[sweep]\nbase = "{base}"\ncompute = ["metrics"]\n[axes."noise.seed"]\nvalues = [1, 2]\n')
    run_sweep(spec, tmp_path / "sweep", workers=1, report=False)
    t = read_results(tmp_path / "sweep")
    assert t.column("status").to_pylist() == ["ok", "ok"]
    assert t.column("rms.theta_e").to_pylist() == [full_metrics["rms"]["theta_e"]] * 2  # case without noise: seeds agree
    assert t.column("input_oscillation").to_pylist() == [full_metrics["input_oscillation"]] * 2
