"""The same spec gives the same dataset (bit-identical results) sequentially, on local
worker processes and on a real Dask LocalCluster; a worker running another version is
refused at connect."""

import os
import sys

import pytest

from qbilateral import ParameterError
from qbilateral.sweep import read_results, run_sweep

distributed = pytest.importorskip("distributed")

SPEC = """
[sweep]
base = "case2_aluminium.toml"
method = 4
[set]
"timing.duration" = 0.3
[axes."controller.wc"]
values = [500.0, 700.0, 20000.0]
[axes."noise.seed"]
integers = [1, 1000]
[axes."plant.slave.inertia"]
uniform = [0.8, 1.2]
relative = true
[sampling]
method = "lhs"
n = 3
seed = 4
"""


def rows(out):
    t = read_results(out)
    return {c: t.column(c).to_pylist() for c in t.column_names if c != "elapsed_s"}


def test_sequential_local_and_dask_local_cluster_agree(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    seq = run_sweep(spec, tmp_path / "seq", workers=1, report=False)
    loc = run_sweep(spec, tmp_path / "loc", workers=2, chunk=2, report=False)
    das = run_sweep(spec, tmp_path / "dask", dask_local=2, chunk=2, report=False)  # a LocalCluster of 2 worker processes
    assert das.executor == "dask" and loc.executor == "local" and seq.executor == "sequential"
    assert seq.computed == loc.computed == das.computed == 9
    # wc = 20000 rad/s > pi/ts: the design is refused and recorded on every executor
    assert seq.status == {"ok": 6, "design_error": 3}
    a, b, c = rows(tmp_path / "seq"), rows(tmp_path / "loc"), rows(tmp_path / "dask")
    assert a["point"] == list(range(9))
    assert a == b == c  # bit-identical, every column


@pytest.fixture(scope="module")
def cluster():
    """A LocalCluster of 2 worker processes, for the --scheduler tests (an existing cluster)."""
    import logging

    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=logging.CRITICAL) as c:
        yield c


def test_version_mismatch_refused_at_connect(tmp_path, cluster, monkeypatch):
    from qbilateral.sweep import evaluate

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    # the workers run the real version; this coordinator claims another one
    monkeypatch.setattr(evaluate, "code_version", lambda: "qbilateral 9.9.9")
    with pytest.raises(ParameterError) as e:
        run_sweep(spec, tmp_path / "out", scheduler=cluster.scheduler_address, report=False)  # an existing cluster
    msg = str(e.value)
    assert msg.startswith(f"scheduler must be a cluster whose workers run qbilateral 9.9.9 like this coordinator (worker tcp://")
    assert f"runs qbilateral {sys.modules['qbilateral'].__version__})" in msg
    assert not list((tmp_path / "out" / "points").glob("part-*"))


def test_unreachable_scheduler_one_line(tmp_path, monkeypatch):
    from qbilateral.sweep import executors

    monkeypatch.setattr(executors, "DASK_CONNECT_TIMEOUT_S", 1)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    with pytest.raises(ParameterError, match=r"scheduler must be the address of a reachable Dask scheduler"):
        run_sweep(spec, tmp_path / "out", scheduler="tcp://127.0.0.1:9", report=False)


def test_a_worker_lost_mid_sweep_has_its_chunk_rerun_never_twice(tmp_path, cluster):
    import os
    import signal
    import threading
    import time

    from distributed import Client

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace('"timing.duration" = 0.3', '"timing.duration" = 1.5').replace("n = 3", "n = 8"))  # 24 points
    with Client(cluster.scheduler_address) as client:
        pids = sorted(client.run(os.getpid).values())
    out, box = tmp_path / "out", {}
    th = threading.Thread(target=lambda: box.setdefault("res", run_sweep(spec, out, scheduler=cluster.scheduler_address, chunk=2, report=False)))
    th.start()
    t0 = time.monotonic()
    while not list((out / "points").glob("part-*")) and time.monotonic() - t0 < 60:
        time.sleep(0.01)
    os.kill(pids[0], signal.SIGKILL)  # one of the cluster's worker processes (started by this test's fixture), mid-sweep
    th.join(120)
    assert not th.is_alive()
    res = box["res"]
    assert res.computed == 24
    t = rows(out)
    assert t["point"] == list(range(24))  # every point once
    ref = run_sweep(spec, tmp_path / "ref", workers=1, report=False)
    assert ref.computed == 24 and rows(tmp_path / "ref") == t


def test_local_cluster_workers_run_without_malloc_trim_threshold(monkeypatch):
    """--dask-local's workers do not get Dask's MALLOC_TRIM_THRESHOLD_ (it fixes glibc's mmap
    threshold, and every point's log is then page-faulted in anew: ~60 % more CPU per
    point); the rest of Dask's worker environment (one BLAS thread) is kept.  (A cluster of
    Dask's defaults started earlier in this process leaves the variable in os.environ,
    where any child inherits it: removed for this test.)"""
    import dask
    import distributed

    from qbilateral.sweep.executors import local_cluster

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    assert "MALLOC_TRIM_THRESHOLD_" in dask.config.get("distributed.nanny.pre-spawn-environ")  # what Dask would set
    with local_cluster(1) as cluster, distributed.Client(cluster.scheduler_address) as client:
        env = client.run(lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "OPENBLAS_NUM_THREADS")})
    (worker_env,) = env.values()
    assert worker_env == {"MALLOC_TRIM_THRESHOLD_": None, "OPENBLAS_NUM_THREADS": "1"}
