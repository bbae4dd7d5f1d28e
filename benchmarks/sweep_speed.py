"""Throughput and overhead of the sweep machinery (qbilateral.sweep), with baselines run here.

The workload is the reference problem (benchmarks/reference_problem.toml: 2ch MISO, 10 s,
semi-implicit Euler) swept over ``noise.seed`` (a scenario key: one design for every point),
metrics only (RMS/max errors and input oscillation; no log is kept).  Printed side by side:

* the sequential baseline: a plain loop of ``simulate(cfg, d, signals=METRIC_SIGNALS)`` and
  ``metrics(run)`` over the same points with one design (what a script without the sweep
  would do; logging the signals the metrics read, as a sweep point does) [points/s];
* the sweep in this process (``workers=1``): its per-point overhead (spec expansion and
  validation, the design cache, chunking, the Parquet store) as a share of one run, goal
  under 5 %;
* the local executor (worker processes on every core) against the sequential baseline,
  goal at least 1.8x on a 2-core machine;
* a Dask LocalCluster of 2 worker processes (started and warmed up before the clock
  starts; its start-up time printed apart), goal at least 1.6x;
* the coordinator's peak memory (its own RSS, not the workers') in a sweep of
  ``--memory-points`` short points (the coordinator's state does not depend on a run's
  length), goal under 500 MB for 10 000 points.

Timings are the best of ``--repeats`` wall-clock runs on whatever machine runs this (other jobs included; the
in-process overhead is also given in CPU time, which they disturb less); the ratios are
against baselines measured in the same process.  Nothing here asserts a time.

Usage: ``python benchmarks/sweep_speed.py [--points 200] [--repeats 3] [--dask-workers 2] [--memory-points 10000]``
"""

from __future__ import annotations

import os

# One BLAS thread: threads left spinning after the design's linear algebra would compete
# with the workers for the machine's cores.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "reference_problem.toml"


def _spec(points: int, seed0: int, duration: float | None = None) -> str:
    extra = f'[set]\n"timing.duration" = {duration!r}\n' if duration is not None else ""
    return (
        f'[sweep]\nbase = "{REFERENCE}"\ncompute = ["metrics"]\n{extra}'
        f'[axes."noise.seed"]\nlinspace = [{seed0}, {seed0 + points - 1}, {points}]\n'
    )


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


def _sequential(spec) -> float:
    """Seconds for the plain loop over the spec's points: one design, then simulate and
    metrics per point (the scenario built from its dict, as a script would)."""
    from qbilateral.experiments.metrics import metrics
    from qbilateral.sim import ScenarioConfig, design_for, simulate
    from qbilateral.sim.core import METRIC_SIGNALS

    docs = [spec.point_doc(i) for i in range(spec.n_points)]
    t0, c0 = time.perf_counter(), time.process_time()
    d = design_for(ScenarioConfig.from_dict(docs[0], base_dir=spec.base_dir))
    for doc in docs:
        cfg = ScenarioConfig.from_dict(doc, base_dir=spec.base_dir)
        # the signals the metrics read, as a sweep point logs them
        metrics(simulate(cfg, d, signals=METRIC_SIGNALS), cfg.timing.ts)
    return time.perf_counter() - t0, time.process_time() - c0


def _sweep(spec_path, out, **kw) -> float:
    from qbilateral.sweep import run_sweep

    t0, c0 = time.perf_counter(), time.process_time()
    res = run_sweep(spec_path, out, report=False, **kw)
    assert res.status == {"ok": res.computed}, res.status
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=200, help="points per timed run [unitless] (200: the sweep's fixed cost, one design and its facts, spread thin)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per mode, the best is printed [unitless] (3)")
    ap.add_argument("--dask-workers", type=int, default=2, help="worker processes of the Dask LocalCluster [unitless] (2; 0 skips it)")
    ap.add_argument("--memory-points", type=int, default=10_000, help="points of the peak-memory sweep [unitless] (10000; 0 skips it)")
    ap.add_argument("--memory-duration", type=float, default=0.05, help="simulated time of each point of the memory sweep [s] (0.05)")
    args = ap.parse_args(argv)

    from qbilateral.sweep import load_spec
    from qbilateral.sweep.executors import default_workers

    cores = default_workers()
    print(f"sweep_speed: reference problem (10 s, semi-implicit Euler), {args.points} points over noise.seed, metrics only, {cores} cores")
    tmp = Path(tempfile.mkdtemp(prefix="qb-sweep-speed-"))
    try:
        # warm-up: every import (the metrics, pyarrow, the C core) and a
        # design, so that no timed mode pays for them
        warm = _write(tmp, "warm0.toml", _spec(2, 800_000))
        _sequential(load_spec(warm))
        _sweep(warm, tmp / "warm0", workers=1)
        n_run = [0]

        def fresh(name):  # a new spec (other seeds) and directory per timed run: nothing resumes
            n_run[0] += 1
            return _write(tmp, f"{name}{n_run[0]}.toml", _spec(args.points, 1000 * n_run[0])), tmp / f"{name}{n_run[0]}"

        best = lambda f: min(f() for _ in range(args.repeats))  # noqa: E731  (the best wall time, with its CPU time)
        spec_path, _ = fresh("seq")
        t_load = time.perf_counter()
        spec = load_spec(spec_path)
        t_load = time.perf_counter() - t_load
        t_seq, c_seq = best(lambda: _sequential(spec))
        run = t_seq / args.points
        print(f"  sequential loop (simulate + metrics): {args.points / t_seq:8.1f} points/s  ({run * 1e3:.2f} ms per 10 s run, "
              f"CPU {c_seq * 1e3 / args.points:.2f} ms)")
        # the same work through the sweep, in this process: the machinery's overhead, in
        # wall time and in this process's CPU time (which other jobs on the machine disturb less)
        t_one, c_one = best(lambda: _sweep(*fresh("one"), workers=1))
        over, cover = (t_one - t_seq) / args.points, (c_one - c_seq) / args.points
        print(f"  sweep, in this process:               {args.points / t_one:8.1f} points/s  overhead {over * 1e3:+.3f} ms per point "
              f"= {100 * over / run:+.2f} % of a run; CPU {cover * 1e3:+.3f} ms = {100 * cover / (c_seq / args.points):+.2f} % "
              f"(goal < 5 %; spec load and validation {t_load * 1e3 / args.points:.3f} ms per point included)")
        t_loc, _ = best(lambda: _sweep(*fresh("local")))
        print(f"  local executor ({cores} processes):       {args.points / t_loc:8.1f} points/s  {t_seq / t_loc:.2f}x sequential (goal >= 1.8x on 2 cores)")
        if args.dask_workers:
            from qbilateral.sweep.executors import local_cluster

            t0 = time.perf_counter()
            cluster = local_cluster(args.dask_workers)  # the cluster --dask-local starts
            try:
                warm = _write(tmp, "warm.toml", _spec(2 * args.dask_workers, 900_000))
                _sweep(warm, tmp / "warm", scheduler=cluster.scheduler_address)  # the workers import qbilateral
                t_start = time.perf_counter() - t0
                t_dask, _ = best(lambda: _sweep(*fresh("dask"), scheduler=cluster.scheduler_address))
            finally:
                cluster.close()
            print(f"  Dask LocalCluster ({args.dask_workers} workers):      {args.points / t_dask:8.1f} points/s  {t_seq / t_dask:.2f}x sequential "
                  f"(goal >= 1.6x; start-up and warm-up {t_start:.1f} s, not counted)")
        if args.memory_points:
            import subprocess
            import sys

            mem = _write(tmp, "mem.toml", _spec(args.memory_points, 1, args.memory_duration))
            code = ("import resource, sys; from qbilateral.sweep import run_sweep; "
                    "r = run_sweep(sys.argv[1], sys.argv[2], report=False); "
                    "print(r.computed, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)")  # fmt: skip
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", code, str(mem), str(tmp / "mem")], capture_output=True, text=True, check=True)
            n, kib = (int(x) for x in r.stdout.split())
            print(f"  peak memory, coordinator, {n} points:  {kib / 1024:8.1f} MB (goal < 500 MB; {time.perf_counter() - t0:.1f} s, "
                  f"{args.memory_duration:g} s runs, local executor)")
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(f"  (this process: peak {base / 1024:.0f} MB)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
