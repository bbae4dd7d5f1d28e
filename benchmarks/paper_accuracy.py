"""The paper scenarios' metrics with fixed-step RK4 and with the reference integrator.

For every method of every paper scenario file (scenarios/case*.toml), the reproduce metrics
(RMS and max of theta_e, tau_e1, tau_e2, tau_e; the input oscillation) of ``simulate()``:

* with the fixed-step RK4 integrator at 10 sub-steps (``timing.integrator = "rk4"``; the
  paper files' integrator until 2026-12-16);
* with the adaptive reference integrator (``timing.integrator = "adaptive"``, the files'
  and the core's default now: Dormand-Prince 5(4) with events at the wall, the no-pull
  force zero and the friction regions) at ``--rtol`` (default 1e-8, the files' own) and
  ``atol = rtol / 100``, and at ``--rtol-ref`` (default 1e-10) as the converged reference;

and the relative differences |rk4 - reference| / |reference| and |adaptive -
reference| / |reference|, with the largest per scenario.  This is the accuracy the default
buys (docs/sim.md, "Integrators"); it is a report, not a test: the test suite checks the
integrators against converged references at stated tolerances
(tests/sim/test_sim_adaptive_accuracy.py).  The adaptive runs are slow (5-15x real time):
``--duration`` shortens every run (default: each file's own duration).

Usage: ``python benchmarks/paper_accuracy.py [--duration 2] [--rtol 1e-8] [--rtol-ref 1e-10] [--files case1_aluminium.toml ...]``
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCENARIOS = HERE.parent / "scenarios"
FILES = ("case1_aluminium.toml", "case1_sponge.toml", "case2_aluminium.toml", "case2_sponge.toml")


def _flat(m: dict) -> dict:
    out = {f"rms.{k}": v for k, v in m["rms"].items()}
    out.update({f"max.{k}": v for k, v in m["max"].items()})
    out["input_oscillation"] = m["input_oscillation"]
    return out


def _rel(a: float, ref: float) -> float:
    return abs(a - ref) / abs(ref) if ref != 0 else (0.0 if a == 0 else math.inf)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=None, help="simulated time of every run [s] (default: each file's own)")
    ap.add_argument("--rtol", type=float, default=1e-8, help="the adaptive run's relative tolerance [unitless] (1e-8, its default)")
    ap.add_argument("--rtol-ref", type=float, default=1e-10, help="the converged reference's relative tolerance [unitless] (1e-10)")
    ap.add_argument("--files", nargs="+", default=list(FILES), help="scenario files under scenarios/ (default: the four paper files)")
    args = ap.parse_args(argv)

    from qbilateral.experiments.metrics import metrics
    from qbilateral.experiments.scenarios import load_experiment, method_config
    from qbilateral.sim import simulate

    def run(cfg, des, **keys):
        c = cfg.replace(**keys) if keys else cfg
        t0 = time.perf_counter()
        r = simulate(c, des)
        return _flat(metrics(r, c.timing.ts)), time.perf_counter() - t0

    print(f"paper scenarios: metrics of RK4 x 10 (fixed steps) and of the adaptive integrator at rtol {args.rtol:g}, "
          f"against the adaptive one at rtol {args.rtol_ref:g} (atol = rtol / 100); relative differences")  # fmt: skip
    print(f"{'file':22s} {'m':>2s} {'metric':18s} {'rk4 x 10':>13s} {'adaptive':>13s} {'reference':>13s} {'rk4 err':>11s} {'adaptive err':>12s}")
    worst = {}
    for fname in args.files:
        exp = load_experiment(SCENARIOS / fname)
        for m in exp.methods:
            cfg, des = method_config(exp, m)
            if args.duration is not None:
                cfg = cfg.replace(**{"timing.duration": min(args.duration, cfg.timing.duration)})
            base, _ = run(cfg, des, **{"timing.integrator": "rk4", "timing.substeps": 10})
            ada, _ = run(cfg, des, **{"timing.integrator": "adaptive", "timing.rtol": args.rtol, "timing.atol": args.rtol / 100})
            ref, t_ref = run(cfg, des, **{"timing.integrator": "adaptive", "timing.rtol": args.rtol_ref, "timing.atol": args.rtol_ref / 100})
            for k in ref:
                e_def, e_ada = _rel(base[k], ref[k]), _rel(ada[k], ref[k])
                w = worst.setdefault(fname, [0.0, "", 0.0, ""])
                if e_def > w[0]:
                    w[0], w[1] = e_def, f"method {m} {k}"
                if e_ada > w[2]:
                    w[2], w[3] = e_ada, f"method {m} {k}"
                print(f"{fname:22s} {m:2d} {k:18s} {base[k]:13.6e} {ada[k]:13.6e} {ref[k]:13.6e} {e_def:11.1e} {e_ada:12.1e}", flush=True)
            print(f"{'':22s}    (reference run {t_ref:.1f} s for {cfg.timing.duration:g} s simulated)", flush=True)
    print("\nlargest relative difference from the reference, per file:")
    for fname, (e_def, where_def, e_ada, where_ada) in worst.items():
        print(f"  {fname:22s} rk4 x 10 {e_def:.1e} ({where_def}); adaptive at rtol {args.rtol:g}: {e_ada:.1e} ({where_ada})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
