"""Running sweeps: results equal direct simulate() calls, designs once per design, failing
points recorded, the store (resume after a crash, Ctrl-C, changed spec refused), the CLI's
one-line errors, memory flat with the number of points."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from qbilateral import ParameterError
from qbilateral.sweep import pareto_front, read_results, run_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

SPEC = """
[sweep]
base = "case1_aluminium.toml"
method = 2
[set]
"timing.duration" = {duration}
[axes."controller.wc"]
values = [500.0, 800.0]
[axes."noise.seed"]
values = [1, 2, 3]
[axes."plant.master.inertia"]
values = [4.5e-5, 5.6e-5]
[outputs]
plot = ["rms.theta_e"]
pareto = ["rms.theta_e", "rms.tau_e"]
"""

RESULTS = [
    "design.order", "design.stable", "design.discrete_max_abs_other",
    "rms.theta_e", "rms.tau_e1", "rms.tau_e2", "rms.tau_e",
    "max.theta_e", "max.tau_e1", "max.tau_e2", "max.tau_e", "input_oscillation",
]  # fmt: skip


def write_spec(tmp_path, text=SPEC, name="spec.toml", **kw):
    path = tmp_path / name
    path.write_text(text.format(**kw) if kw else text)
    return path


def table_dict(out, drop=("elapsed_s",)):
    t = read_results(out)
    return {c: t.column(c).to_pylist() for c in t.column_names if c not in drop}


def test_results_equal_direct_simulate_and_designs_once(tmp_path, monkeypatch):
    qd = sys.modules["qbilateral.design"]  # (the package's `design` attribute is the function)

    calls = []
    real = qd.design
    monkeypatch.setattr(qd, "design", lambda *a, **k: calls.append((a, k)) or real(*a, **k))
    spec = write_spec(tmp_path, duration=0.25)
    res = run_sweep(spec, tmp_path / "out", workers=1)
    # 12 points over 2 cutoffs: a sweep over scenario keys (seed, plant) designs once per design
    assert res.n_points == res.computed == 12 and res.status == {"ok": 12}
    assert res.designs == 2 and len(calls) == 2
    t = table_dict(tmp_path / "out")
    assert t["point"] == list(range(12))
    assert set(t["code_version"]) == {f"qbilateral {__import__('qbilateral').__version__}"}
    # a few points against the ordinary path: a scenario file, load_experiment, method_config, simulate, metrics
    from qbilateral.experiments.metrics import metrics
    from qbilateral.experiments.scenarios import load_experiment, method_config
    from qbilateral.sim import simulate

    for i in (0, 7, 11):
        wc, seed, jm = t["controller.wc"][i], t["noise.seed"][i], t["plant.master.inertia"][i]
        f = tmp_path / f"p{i}.toml"
        f.write_text(
            f'[experiment]\nbase = "case1_aluminium.toml"\n[timing]\nduration = 0.25\n[controller]\nwc = {wc!r}\n'
            f"[noise]\nseed = {seed}\n[plant.master]\ninertia = {jm!r}\n"
        )
        cfg, d = method_config(load_experiment(f), 2)
        m = metrics(simulate(cfg, d), cfg.timing.ts)
        for name in RESULTS[3:]:
            group, _, sig = name.partition(".")
            want = m[group][sig] if sig else m[group]
            assert t[name][i] == want, (i, name)  # bit-identical
        assert t["design.order"][i] == d.order
    # a rerun records nothing twice and designs nothing
    calls.clear()
    again = run_sweep(spec, tmp_path / "out", workers=1, report=False)
    assert again.computed == 0 and again.skipped == 12 and calls == []
    assert table_dict(tmp_path / "out") == t
    # the report: summary, a heat map per pair of axes per plotted metric, the Pareto front
    rep = tmp_path / "out" / "report"
    assert (rep / "summary.md").read_text().startswith("12 of 12 points recorded: ok 12")
    assert (rep / "figures" / "rms_theta_e__controller_wc__noise_seed.png").is_file()
    assert (rep / "figures" / "pareto.png").is_file()
    front = (rep / "pareto.csv").read_text().splitlines()
    x, y = np.array(t["rms.theta_e"]), np.array(t["rms.tau_e"])
    dominated = [i for i in range(12) if any(x[j] <= x[i] and y[j] <= y[i] and (x[j], y[j]) != (x[i], y[i]) for j in range(12))]
    assert sorted(int(r.split(",")[0]) for r in front[1:]) == sorted(set(range(12)) - set(dominated))


def test_pareto_front_by_hand():
    x = np.array([1.0, 2.0, 3.0, 2.0, np.nan, 0.5, 2.0, 3.0])
    y = np.array([3.0, 1.0, 0.5, 2.0, 0.1, 4.0, 1.0, 0.7])
    # (2, 2) is beaten by (2, 1), (3, 0.7) by (3, 0.5); the two (2, 1) are both kept; NaN left out
    assert pareto_front(x, y).tolist() == [5, 0, 1, 6, 2]


def test_failing_points_recorded_and_sweep_goes_on(tmp_path):
    # wc above pi/ts refuses the design; the analysis-only sweep records it and goes on
    spec = write_spec(tmp_path, '[sweep]\npreset = "2ch-miso"\n[axes."controller.wc"]\nvalues = [700.0, 20000.0]\n[axes."controller.q_order"]\nvalues = [3, 4]\n')
    res = run_sweep(spec, tmp_path / "out", workers=1)
    t = table_dict(tmp_path / "out")
    assert res.status == {"ok": 2, "design_error": 2} and res.designs == 4
    assert t["status"] == ["ok", "ok", "design_error", "design_error"]
    assert "controller.wc must be < pi/ts" in t["error"][2]
    assert t["design.order"][:2] == [2, 3] and t["design.order"][2:] == [None, None]
    assert t["design.stable"][:2] == [True, True]


def test_changed_spec_refused_unless_restart(tmp_path):
    spec = write_spec(tmp_path, duration=0.1)
    run_sweep(spec, tmp_path / "out", workers=1, report=False)
    write_spec(tmp_path, duration=0.15)
    with pytest.raises(ParameterError, match=r"--restart") as e:
        run_sweep(spec, tmp_path / "out", workers=1)
    assert "spec must be the spec of the sweep already in" in str(e.value)
    res = run_sweep(spec, tmp_path / "out", workers=1, restart=True, report=False)
    assert res.computed == 12 and res.skipped == 0
    t = table_dict(tmp_path / "out")
    assert t["point"] == list(range(12))  # the old rows are gone: every point once
    assert len(set(t["spec_hash"])) == 1
    # a directory that is not a sweep's is refused, and so is a file
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("mine")
    with pytest.raises(ParameterError, match="out must be a new or empty directory"):
        run_sweep(spec, tmp_path / "other", workers=1)
    with pytest.raises(ParameterError, match="out must be a directory or a new directory name"):
        run_sweep(spec, tmp_path / "other" / "x.txt", workers=1)


ENTRY = "import sys; from qbilateral.sweep.cli import main; sys.exit(main(sys.argv[1:]))"


#: the directory holding the qbilateral this test imports: the child runs the same one (in
#: CI the installed package, whose C core is in it; src/ has none there)
PACKAGE_PARENT = os.path.dirname(os.path.dirname(os.path.abspath(__import__("qbilateral").__file__)))


def _start(spec, out, *extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = PACKAGE_PARENT + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.Popen(
        [sys.executable, "-c", ENTRY, "sweep", str(spec), "--out", str(out), "--no-report", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True,
    )  # fmt: skip


def _wait_parts(out, proc, n=1, timeout=60):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if len(list((out / "points").glob("part-*.parquet"))) >= n:
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.01)
    return False


CRASH_SPEC = SPEC.replace('values = [1, 2, 3]', 'values = [1, 2, 3, 4, 5, 6, 7, 8]')  # 32 points


def test_resume_after_a_crash_gives_every_point_once_with_the_same_values(tmp_path):
    spec = write_spec(tmp_path, CRASH_SPEC, duration=0.6)
    ref = run_sweep(spec, tmp_path / "ref", workers=2, report=False)
    assert ref.computed == 32
    out = tmp_path / "out"
    proc = _start(spec, out, "--workers", "1", "--chunk", "2", "--no-progress")
    try:
        assert _wait_parts(out, proc, 2), proc.communicate()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the whole sweep, as a crash would
        proc.wait()
    before = sorted(p for part in (out / "points").glob("part-*.parquet") for p in pq.read_table(part).column("point").to_pylist())
    assert 0 < len(before) < 32 and len(before) == len(set(before))  # killed mid-run
    res = run_sweep(spec, out, workers=2, report=False)
    assert res.skipped == len(before) and res.computed == 32 - len(before)
    got, want = table_dict(out), table_dict(tmp_path / "ref")
    assert got["point"] == list(range(32))  # every point exactly once
    assert got == want  # the same values as the uninterrupted run


def test_ctrl_c_stops_the_workers_keeps_finished_chunks(tmp_path):
    spec = write_spec(tmp_path, CRASH_SPEC, duration=0.6)
    out = tmp_path / "out"
    proc = _start(spec, out, "--workers", "2", "--chunk", "2", "--no-progress")
    try:
        assert _wait_parts(out, proc, 1)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the terminal's process group
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == f"qbilateral sweep: interrupted; the finished points are in {out}/points (rerun the same command to resume)"
    assert "Traceback" not in err
    pts = read_results(out).column("point").to_pylist()
    assert 0 < len(pts) == len(set(pts))
    assert not list((out / "points").glob(".part-*"))  # no temporary left behind


HUNG_TERMINATE = textwrap.dedent(
    """
    import multiprocessing.pool, sys, threading, time
    from qbilateral.sweep import executors
    executors.POOL_ABORT_WAIT_S = 0.5
    ex = executors.LocalExecutor({}, 2)
    workers = list(ex.pool._pool)
    busy = [ex.pool.apply_async(time.sleep, (60,)) for _ in workers]  # both workers in a chunk
    time.sleep(0.5)
    hang = lambda *args, **kwargs: threading.Event().wait()
    # where Pool.terminate()'s finalizer blocks for ever (cpython #96995, #78178): joining
    # its task handler, which waits on a queue lock a terminated worker held (after the
    # workers were told to stop), or taking the task queue's read lock an idle worker holds
    # (before they were)
    if sys.argv[1] == "task_handler":
        ex.pool._task_handler.join = hang
    else:
        multiprocessing.pool.Pool._help_stuff_finish = staticmethod(hang)
    t0 = time.monotonic()
    ex.close(abort=True)
    print(round(time.monotonic() - t0, 1), ",".join(str(p.exitcode) for p in workers))
    """
)


@pytest.mark.parametrize("where", ["task_handler", "inqueue_lock"])
def test_an_aborted_pool_whose_terminate_hangs_ends_and_the_process_ends(where):
    env = dict(os.environ)
    env["PYTHONPATH"] = PACKAGE_PARENT + os.pathsep + env.get("PYTHONPATH", "")
    # the process must end by itself (a pool left running would also hang the exit)
    run = subprocess.run([sys.executable, "-c", HUNG_TERMINATE, where], capture_output=True, text=True, env=env, timeout=60)
    assert run.returncode == 0, run.stderr
    waited, codes = run.stdout.split()
    assert 0.5 <= float(waited) < 5.0  # the wait, then on
    codes = codes.split(",")
    if where == "task_handler":  # the pool had terminated its busy workers before it hung
        assert codes == [str(-signal.SIGTERM)] * 2, codes
    else:  # still in their chunks when the pool hung: killed here
        assert codes == [str(-signal.SIGKILL)] * 2, codes


@pytest.mark.parametrize(
    "args, words",
    [
        (["--workers", "0"], "workers must be an integer in [1, 1024], got 0"),
        (["--scheduler", "localhost:8786"], "scheduler must be a scheduler address tcp://HOST:PORT, got 'localhost:8786'"),
        (["--dask-local", "2", "--scheduler", "tcp://127.0.0.1:1"], "scheduler must be not together with --dask-local"),
        (["--chunk", "0"], "chunk must be an integer in [1, 100000], got 0"),
        (["--workers", "2", "--dask-local", "2"], "workers must be not together with --dask-local"),
    ],
)
def test_cli_bad_options_one_line_exit_2(tmp_path, capsys, args, words):
    from qbilateral.sweep.cli import main

    spec = write_spec(tmp_path, duration=0.1)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("qbilateral sweep: error: ") and words in err
    assert not (tmp_path / "out").exists()  # refused before any work


def test_cli_bad_spec_one_line_before_any_work(tmp_path, capsys):
    from qbilateral.sweep.cli import main

    spec = write_spec(tmp_path, SPEC.replace("4.5e-5", "-4.5e-5"), duration=0.1)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plant.master.inertia (sweep point 0: controller.wc = 500.0, noise.seed = 1)" in err
    assert not (tmp_path / "out").exists()  # nothing written


def test_cli_runs_and_prints_the_summary(tmp_path, capsys):
    from qbilateral.sweep.cli import main

    spec = write_spec(tmp_path, '[sweep]\npreset = "2ch-miso"\n[axes."controller.wc"]\nvalues = [500.0, 700.0]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1"]) == 0
    cap = capsys.readouterr()
    assert "2 points computed (0 already recorded, 2 designs)" in cap.out
    assert "points: 100%" in cap.err and "pt/s]" in cap.err and "<00:00" in cap.err  # the bar: rate and ETA, on stderr
    assert (tmp_path / "out" / "report" / "figures" / "design_discrete_max_abs_other__controller_wc.png").is_file()  # one axis: a line
    assert "| design.order | 2 | 2 |" in cap.out
    assert str(tmp_path / "out" / "report" / "summary.md") in cap.out
    manifest = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert manifest["n_points"] == 2 and manifest["format"] == "qbilateral-sweep 1"


MEMORY = textwrap.dedent(
    """
    import resource, sys
    from qbilateral.sweep import run_sweep
    out = sys.argv[1]
    peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    for k, (warm, spec) in enumerate(zip(sys.argv[2::2], sys.argv[3::2])):
        run_sweep(warm, f"{out}-warm{k}", workers=1, report=False)
        before = peak()
        res = run_sweep(spec, f"{out}-{k}", workers=1, report=False)
        print(res.computed, peak() - before)
    """
)


def test_memory_flat_with_the_number_of_points(tmp_path):
    # a many-point analysis-only (design facts) sweep: 2500 points, one design
    facts = '[sweep]\nbase = "case1_aluminium.toml"\nmethod = 2\ncompute = ["design"]\n[axes."noise.seed"]\nintegers = [0, 1000000000]\n[sampling]\nn = {n}\nseed = 2\n'
    # simulated points whose logs take ~2 MB each (10 000 rows x 24 signals): 100 of them
    # held would be 190 MB (measured after the first sweep: its peak is not counted again)
    sim = '[sweep]\nbase = "case1_aluminium.toml"\nmethod = 2\n[set]\n"timing.duration" = 2.0\n[axes."noise.seed"]\nintegers = [0, 1000000]\n[sampling]\nn = {n}\nseed = 1\n'
    files = []
    for name, text, n_warm, n in (("facts", facts, 40, 2500), ("sim", sim, 3, 100)):
        files += [write_spec(tmp_path, text.format(n=n_warm), f"{name}-warm.toml"), write_spec(tmp_path, text.format(n=n), f"{name}.toml")]
    env = dict(os.environ)
    env["PYTHONPATH"] = PACKAGE_PARENT + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run([sys.executable, "-c", MEMORY, str(tmp_path / "out"), *map(str, files)], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    (n1, g1), (n2, g2) = [line.split() for line in r.stdout.splitlines()]
    assert int(n1) == 2500 and float(g1) < 25, g1  # peak growth [MiB]
    assert int(n2) == 100 and float(g2) < 40, g2


def test_report_is_replaced_whole_when_outputs_change(tmp_path):
    text = '[sweep]\npreset = "2ch-miso"\n[axes."controller.wc"]\nvalues = [500.0, 700.0]\n[outputs]\nplot = ["design.order"]\n'
    spec = write_spec(tmp_path, text)
    run_sweep(spec, tmp_path / "out", workers=1)
    figs = tmp_path / "out" / "report" / "figures"
    assert sorted(p.name for p in figs.iterdir()) == ["design_order__controller_wc.png"]
    write_spec(tmp_path, text.replace('plot = ["design.order"]', 'plot = ["design.discrete_max_abs_other"]'))
    res = run_sweep(spec, tmp_path / "out", workers=1)  # [outputs] is not in the hash: no recomputation
    assert res.computed == 0 and res.skipped == 2
    assert sorted(p.name for p in figs.iterdir()) == ["design_discrete_max_abs_other__controller_wc.png"]


def test_the_cli_module_imports_nothing_heavy():
    # qbilateral builds every subcommand's parser at start: the sweep's must not pull in
    # pyarrow, Dask, matplotlib or the optimizer
    code = "import sys, qbilateral.sweep.cli; print(sorted(m for m in ('pyarrow', 'distributed', 'matplotlib', 'scipy.optimize', 'qbilateral.sweep.runner') if m in sys.modules))"
    env = dict(os.environ)
    env["PYTHONPATH"] = PACKAGE_PARENT + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and r.stdout.strip() == "[]", (r.stdout, r.stderr)
