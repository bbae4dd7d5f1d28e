"""The reference problem: the project's run against the minimal hand-written C loop, in one process.

The reference problem (benchmarks/reference_problem.toml; its definition and reference
values in docs/paper-values.md) is a fully specified 2ch MISO loop: 10 s at Ts = 200 us,
10 semi-implicit Euler sub-steps per period.  Three runs of it are timed here, interleaved,
best of ``--repeats``:

* ``hand``: benchmarks/reference_hand.c, the problem written by hand from its definition (a
  Tustin biquad, two rotors, the encoder, the operator and the wall in one loop), compiled
  here with ``cc -O2`` (the flags the problem's definition states) and called through ctypes;
* ``simulate()``, every signal: ``qbilateral.sim.simulate(cfg, design)`` of the scenario
  file, end to end (parameters built, the C core run, all 24 signals logged every sample --
  the accelerometers and observers simulated for their columns -- and returned as numpy
  arrays), with the design made once before the clock starts;
* ``simulate()``, the problem's outputs: the same with ``signals=("t", "th_m", "th_s")``
  (the problem's outputs are th_m, th_s and rms(th_m - th_s) over the samples; the core
  then logs 3 columns and skips what nothing reads: accelerometers, RFOBs,
  pseudo-derivatives).  The hand loop computes exactly these, so the goal line is on this
  run.

Printed: the times, the real-time factors, the ratios and the goal line (the project's run
within 1.43x of the hand loop), and the hand loop's end values against the core's and the
problem's reference values (the hand loop is an independent implementation of the same
equations; the encoder floor turns realization round-off into count flips, so agreement is
to about 1e-7 relative, not bit for bit).  Nothing here asserts a time.

Usage: ``python benchmarks/reference_problem_speed.py [--repeats 7]``
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: th_m(10 s), th_s(10 s), rms(th_m - th_s): docs/paper-values.md, "Reference problem"
REFERENCE_VALUES = (-0.039341137634294164, -0.038343613524895001, 0.022328962772477739)
GOAL = 1.43
#: The reference problem's outputs (docs/paper-values.md): th_m, th_s, rms(th_m - th_s) from them.
OUTPUTS = ("t", "th_m", "th_s")


def _compile_hand(tmp: Path) -> ctypes.CDLL:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise SystemExit("reference_problem_speed: no C compiler (cc, gcc or clang) on PATH")
    so = tmp / "reference_hand.so"
    subprocess.run([cc, "-O2", "-std=c99", "-D_DEFAULT_SOURCE", "-shared", "-fPIC", str(HERE / "reference_hand.c"), "-o", str(so), "-lm"],
                   check=True)  # fmt: skip
    lib = ctypes.CDLL(str(so))
    lib.reference_hand.argtypes = [ctypes.c_double, ctypes.POINTER(ctypes.c_double)]
    lib.reference_hand.restype = None
    return lib


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7, help="timed runs of each, interleaved; the best is printed [unitless] (7)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be an integer >= 1 (got {args.repeats})")

    import numpy as np

    from qbilateral.sim import design_for, load_scenario, simulate

    cfg = load_scenario(HERE / "reference_problem.toml")
    design = design_for(cfg)
    duration = cfg.timing.duration
    tmp = Path(tempfile.mkdtemp(prefix="qb-refspeed-"))
    try:
        lib = _compile_hand(tmp)
        out = (ctypes.c_double * 3)()
        lib.reference_hand(duration, out)  # warm-up (and the values)
        full = simulate(cfg, design)
        run = simulate(cfg, design, signals=OUTPUTS)
        best_hand = best_all = best_sim = float("inf")
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            lib.reference_hand(duration, out)
            best_hand = min(best_hand, time.perf_counter() - t0)
            t0 = time.perf_counter()
            full = simulate(cfg, design)
            best_all = min(best_all, time.perf_counter() - t0)
            t0 = time.perf_counter()
            run = simulate(cfg, design, signals=OUTPUTS)
            best_sim = min(best_sim, time.perf_counter() - t0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    same = all(np.array_equal(run[k], full[k]) for k in OUTPUTS)

    hand = tuple(out)
    err = run["th_m"] - run["th_s"]
    # the log's rows are the samples t_1 .. t_n (after each period), as the problem's rms
    core = (float(run["th_m"][-1]), float(run["th_s"][-1]), float(np.sqrt(np.mean(err**2))))
    ratio = best_sim / best_hand
    print(f"reference problem ({duration:g} s, semi-implicit Euler x {cfg.timing.substeps}), best of {args.repeats}, interleaved:")
    print(f"  hand-written C loop (cc -O2):            {best_hand * 1e3:7.2f} ms  {duration / best_hand:6.0f}x real time")
    print(f"  simulate(), every signal (24 columns):   {best_all * 1e3:7.2f} ms  {duration / best_all:6.0f}x real time  ({best_all / best_hand:.2f}x the hand loop)")
    print(f"  simulate(), the problem's outputs (3):   {best_sim * 1e3:7.2f} ms  {duration / best_sim:6.0f}x real time  ({ratio:.2f}x the hand loop)")
    print(f"  the outputs' columns of both runs bit for bit equal: {same}")
    print(f"  {'':17s} {'hand':>23s}  {'core':>23s}  {'reference':>23s}  hand-ref   core-hand  (relative)")
    for name, h, c, r in zip(("th_m(end)", "th_s(end)", "rms(th_m - th_s)"), hand, core, REFERENCE_VALUES):
        print(f"  {name:17s} {h:+.16e}  {c:+.16e}  {r:+.16e}  {abs(h - r) / abs(r):.1e}    {abs(c - h) / abs(h):.1e}")
    verdict = "met" if ratio <= GOAL else "NOT met"
    print(f"goal <= {GOAL}x the hand loop: simulate() of the problem's outputs {ratio:.2f}x ({verdict})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
