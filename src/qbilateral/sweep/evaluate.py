"""Work done for a sweep, in whichever process runs it (the coordinator, a local worker
process or a Dask worker): design a controller once per design request, and evaluate
chunks of points against those designs.

Everything here is a plain function of picklable arguments (dicts, tuples, numpy arrays),
so the same code runs under every executor and gives bit-identical results.  A point whose
design or run fails gets its error text in its row; nothing of a run's log outlives the
point (only its metrics are kept), so a worker's memory does not grow with the points.
"""

from __future__ import annotations

import json
import math
import time
from types import SimpleNamespace

import numpy as np

from .._errors import ParameterError
from .spec import METRICS, apply_point

__all__ = ["design_key", "design_record", "evaluate_chunk", "design_chunk", "code_version", "run_task", "worker_info"]


def code_version() -> str:
    """The code version every row records (``qbilateral <version>``)."""
    from .. import __version__

    return f"qbilateral {__version__}"


def worker_info() -> dict:
    """What a worker runs: the package version and whether its C core loads (checked by the
    Dask executor at connect)."""
    info = {"version": code_version(), "core": "ok"}
    try:
        from ..sim import _native

        _native.lib()
    except Exception as exc:  # noqa: BLE001 (reported to the coordinator as text)
        info["core"] = f"{type(exc).__name__}: {exc}"
    return info


def design_key(request: tuple) -> str:
    """A design request ``(preset, realization, ts, ((name, value), ...), device)`` as a
    string key."""
    preset, realization, ts, over, device = request
    return json.dumps([preset, realization, repr(float(ts)), [[k, repr(v)] for k, v in over], device])


def _renamed(exc: ParameterError) -> str:
    from ..sim.core import as_scenario_error  # the one renaming of design errors to scenario keys

    return str(as_scenario_error(exc))


def _analysis_facts(d) -> dict:
    """The :data:`~qbilateral.sweep.spec.ANALYSIS_FACTS` of a design (None where a figure
    does not exist: no bandwidth on the grid, no delay scan)."""
    from ..analysis.performance import margins, transparency

    t = transparency(d, points=200)
    m = margins(d, points=200, max_delay_samples=20)
    part = t["sampled"] or t["continuous"]
    zw = (m["zwidth"].get("sampled") or m["zwidth"]["continuous"])["rows"]
    z0 = next((r["max_stiffness"] for r in zw if r["damping"] == 0), None)
    dm = (m.get("delay_margin") or {}).get("2ch", {})
    return {
        "analysis.position_bandwidth": part["position_bandwidth"]["deviation"],
        "analysis.force_bandwidth": part["force_bandwidth"]["deviation"],
        "analysis.min_eta": part["llewellyn"]["min_eta"],
        "analysis.zwidth_stiffness": z0,
        "analysis.delay_margin_free": dm.get("free_space", {}).get("samples"),
        "analysis.delay_margin_contact": dm.get("contact", {}).get("samples"),
    }


def design_record(request: tuple, analysis: bool = False) -> dict:
    """Design the controller of ``request`` and report its facts.

    Returns a dict: ``ok``; ``error`` (text) when the design was refused; else the discrete
    controller (``A``, ``B``, ``C``, ``D``, ``dt``), its ``inputs``, ``preset``, the nominal
    device (``device``: its [plant] tables) and ``facts`` (the :data:`DESIGN_FACTS`).  The
    sampled-loop check of :func:`qbilateral.design.design` is made here as a fact (an
    unstable design is reported, not refused); a point simulates only a stable one.
    """
    from ..analysis.stability import stability
    from ..design import design

    preset, realization, ts, over, device_path = request
    t0 = time.perf_counter()
    try:
        device = None
        if device_path is not None:
            from ..device import load_device

            device = load_device(device_path, "controller.device")
        d = design(preset, ts=ts, realization=realization, check_discrete_loop=False, device=device, **dict(over))
        rep = stability(d, exact_maps=False)
    except ParameterError as exc:
        return {"key": design_key(request), "ok": False, "error": _renamed(exc), "seconds": time.perf_counter() - t0}
    except (KeyboardInterrupt, SystemExit, MemoryError):
        raise
    except Exception as exc:  # noqa: BLE001 (a failing design is recorded, the sweep goes on)
        return {"key": design_key(request), "ok": False, "error": f"{type(exc).__name__}: {exc}", "seconds": time.perf_counter() - t0}
    sysd = d.discrete
    facts = {
        "design.order": int(d.order),
        "design.stable": bool(rep.stable),
        "design.continuous_stable": bool(rep.continuous_stable),
        "design.discrete_stable": bool(rep.discrete_stable),
        "design.discrete_max_abs_other": float(rep.discrete_max_abs_other),
        "design.max_real_other": float(rep.max_real_other),
    }
    if analysis:  # the two-port and margins: seconds per design, so only when asked
        try:
            facts.update(_analysis_facts(d))
        except ParameterError as exc:
            return {"key": design_key(request), "ok": False, "error": f"analysis: {exc}", "seconds": time.perf_counter() - t0}
    unstable = None
    if not rep.discrete_stable:  # the refusal design() would give, as the point's error text
        what = "realization" if realization == "dob" else "timing.ts"
        unstable = (
            f"{what}: the sampled loop with the nominal plant is not stable "
            f"(largest |z| other than z = 1: {rep.discrete_max_abs_other:.6f}); not simulated"
        )
    return {
        "key": design_key(request),
        "ok": True,
        "error": None,
        "unstable": unstable,
        "preset": d.preset,
        "inputs": tuple(d.inputs),
        "A": np.array(sysd.A, dtype=float),
        "B": np.array(sysd.B, dtype=float),
        "C": np.array(sysd.C, dtype=float),
        "D": np.array(sysd.D, dtype=float),
        "dt": float(sysd.dt),
        "device": d.device.as_dict(),
        "facts": facts,
        "seconds": time.perf_counter() - t0,
    }


class _Controller:
    """The part of a ControllerDesign that :func:`qbilateral.sim.simulate` uses, rebuilt
    from a design record (the record crosses process boundaries; a design does not need to)."""

    def __init__(self, rec: dict):
        from ..device import device_from_table

        self.preset = rec["preset"]
        self.inputs = tuple(rec["inputs"])
        self.discrete = SimpleNamespace(A=rec["A"], B=rec["B"], C=rec["C"], D=rec["D"], dt=rec["dt"])
        self.device = device_from_table(rec["device"])
        self.master, self.slave = self.device.actuators()
        self.parameters = {}


def _metrics_row(run: dict, ts: float) -> dict:
    from ..experiments.metrics import metrics

    m = metrics(run, ts)
    out = {}
    for name in METRICS:
        group, _, sig = name.partition(".")
        out[name] = float(m[group][sig]) if sig else float(m[group])
    return out


def _evaluate_point(ctx: dict, i: int, values: dict, designs: dict) -> dict:
    from ..sim import ScenarioConfig, SimulationDiverged, simulate
    from ..sim.core import METRIC_SIGNALS
    from .spec import design_request

    t0 = time.perf_counter()
    row = {"point": i, "status": "ok", "error": None}
    compute = ctx["compute"]
    try:
        doc = apply_point(ctx["base"], values)
        simulates = ctx["mode"] == "scenario" and any(c in METRICS for c in compute)
        cfg = ScenarioConfig.from_dict(doc, base_dir=ctx["base_dir"]) if simulates else None  # validated by the spec
        rec = designs[design_key(design_request(doc))]
        if not rec["ok"]:
            row.update(status="design_error", error=rec["error"])
        else:
            row.update({k: v for k, v in rec["facts"].items() if k in compute})
            if simulates:
                if rec["unstable"]:
                    row.update(status="unstable", error=rec["unstable"])
                else:
                    run = simulate(cfg, _Controller(rec), signals=METRIC_SIGNALS)  # only what the metrics read
                    met = _metrics_row(run, cfg.timing.ts)
                    del run  # the log goes now: only the metrics are kept
                    row.update({k: v for k, v in met.items() if k in compute})
                    bad = [k for k in compute if k in met and not math.isfinite(met[k])]
                    if bad:
                        row.update(status="error", error=f"{bad[0]} = {met[bad[0]]} (a metric overflowed)")
    except SimulationDiverged as exc:
        row.update(status="diverged", error=f"{exc}; the closed loop is unstable with these values")
    except ParameterError as exc:
        row.update(status="error", error=str(exc))
    except (KeyboardInterrupt, SystemExit, MemoryError):
        raise
    except Exception as exc:  # noqa: BLE001 (a failing point is recorded, the sweep goes on)
        row.update(status="error", error=f"{type(exc).__name__}: {exc}")
    for name in compute:
        row.setdefault(name, None)
    row["elapsed_s"] = time.perf_counter() - t0
    row["code_version"] = ctx["version"]
    row["spec_hash"] = ctx["spec_hash"]
    return row


def evaluate_chunk(ctx: dict, task: dict) -> dict:
    """Evaluate a chunk of points: ``task = {"id", "points": [(i, {key: value}), ...],
    "designs": {design_key: record}}``.  Returns ``{"id", "rows": [row, ...]}``; every row
    holds the point's axis values, its results (None where not computed), ``status``
    (ok, design_error, unstable, diverged, error) and ``error`` text."""
    rows = []
    for i, values in task["points"]:
        row = _evaluate_point(ctx, i, values, task["designs"])
        row.update(values)
        rows.append(row)
    return {"id": task["id"], "rows": rows}


def design_chunk(ctx: dict, task: dict) -> dict:
    """Design every request of a chunk: ``task = {"id", "requests": [...]}`` ->
    ``{"id", "records": [record, ...]}``."""
    analysis = any(c.startswith("analysis.") for c in ctx.get("compute", ()))
    return {"id": task["id"], "records": [design_record(tuple(r), analysis) for r in task["requests"]]}


def preload() -> None:
    """Import what a point needs (the analysis, the metrics, the C core) in this process,
    so that forked workers start with it instead of each importing it on its first point."""
    from ..analysis import stability  # noqa: F401
    from ..experiments import metrics  # noqa: F401
    from ..sim import _native

    _native.lib()


_BLAS_LIMITED = False


def limit_blas_threads() -> None:
    """One BLAS thread in this (worker) process.

    OpenBLAS threads left spinning after a design's linear algebra compete with the other
    workers' simulations for the cores (every core already has a worker).  numpy and scipy
    each bundle an OpenBLAS, already loaded when a worker is forked, so the environment
    variable is too late: the loaded libraries are told directly (a no-op where none is
    found)."""
    global _BLAS_LIMITED
    if _BLAS_LIMITED:
        return
    _BLAS_LIMITED = True
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8") as f:
            libs = sorted({line.split()[-1] for line in f if "openblas" in line.lower() and line.rstrip().endswith(".so")})
    except OSError:  # not Linux
        return
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("openblas_set_num_threads", "scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                     "openblas_set_num_threads64_"):  # fmt: skip
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(1)


_KINDS = {"design": design_chunk, "points": evaluate_chunk}

#: The context of this worker process (set once by the local executor's initializer).
_CTX: dict | None = None


def init_worker(ctx: dict) -> None:
    """Local worker process start: keep the sweep context; Ctrl-C is the coordinator's
    (it ends the pool), so the workers ignore SIGINT."""
    import signal

    global _CTX
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_blas_threads()
    _CTX = ctx


def run_task(kind: str, task: dict, ctx: dict | None = None) -> dict:
    """Run one task of ``kind`` (``"design"`` or ``"points"``) with ``ctx`` (default: this
    worker's context)."""
    return _KINDS[kind](ctx if ctx is not None else _CTX, task)


def run_remote_task(kind: str, task: dict, ctx: dict) -> dict:
    """:func:`run_task` on a Dask worker (a worker process runs only sweep tasks: one BLAS
    thread there too)."""
    limit_blas_threads()
    return run_task(kind, task, ctx)

