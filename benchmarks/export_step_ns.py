"""Nanoseconds per controller step of the exported C code, for every preset.

For each preset and precision the controller is exported (:func:`qbilateral.codegen.export_c`),
compiled with ``cc -std=c99 -O2`` together with a timing main and the hand-written baselines
(one command, the same flags; three files, so that every step is called through a function
in a file of its own and nothing is inlined across files), and timed in C with
``clock_gettime(CLOCK_MONOTONIC)`` over many steps.  The kernels are interleaved (each repeat
times all of them, in an order rotated from repeat to repeat) and the median over the
repeats is printed.  The baselines, printed beside it and as ratios:

* ``mac``: a plain C loop doing one multiply-add per coefficient (n^2 + n m + p n + p m of
  them), timed in the same program: the cost of the arithmetic alone;
* ``hand``: a hand-written step of the same state space in its own file, called through a
  function (``u = -(C x + D y)``, ``x = A x + B y``, the matrices as ``static const``
  arrays): the bare arithmetic of the controller, without any check;
* ``hand+chk``: that step with the checks the exported step makes (finite, |y| and
  |y[k] - y[k-1]| bounds per input, finite commands, clamp to tau_max, the rate limit):
  the same work done by hand, so ``step/hand+chk`` is the cost of the exported code's
  structure alone.  Goal: the exported step <= 1.5x of it, for every preset and precision
  (the last line, ``goal <= 1.5x: worst ...``, also gives the worst ratio to ``hand``);
* ``numpy``: the same recursion as four numpy mat-vec products per step, timed in this
  process (what running the controller from Python would cost).

Usage: ``python benchmarks/export_step_ns.py [--steps N] [--repeats R]``.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from qbilateral import design
from qbilateral.codegen import default_name, export_c

PRESETS = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")

_BENCH_C = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "PREFIX.h"
#include "hand.h"

#define N_SAMPLES 1024 /* input samples, cycled */
static REAL ybuf[N_SAMPLES][PFX_N_IN];
static double w[4096], z[4096];

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return 1e9 * (double)t.tv_sec + (double)t.tv_nsec;
}

/* One kernel timed over `steps` steps: ns per step. */
static double time_kernel(int which, long steps, int ncoef, PREFIX_state *st, double *hx, REAL *hprev, REAL *hu,
                          double *sink)
{
    REAL u[PFX_N_OUT];
    double t0 = now_ns(), acc;
    long k;
    int c, idx = 0;

    switch (which) {
    case 0: /* the exported step */
        for (k = 0; k < steps; ++k) {
            *sink += (double)PREFIX_step(st, ybuf[k & (N_SAMPLES - 1)], u);
            *sink += u[0];
        }
        break;
    case 1: /* multiply-adds alone */
        for (k = 0; k < steps; ++k) {
            acc = 0.0;
            for (c = 0; c < ncoef; ++c)
                acc += w[c] * z[c];
            z[idx] = acc * 1e-9; /* a dependency from step to step, like the state */
            idx = idx + 1 == ncoef ? 0 : idx + 1;
            *sink += acc;
        }
        break;
    case 2: /* the plain hand step */
        for (k = 0; k < steps; ++k) {
            hand_step(hx, ybuf[k & (N_SAMPLES - 1)], u);
            *sink += u[0];
        }
        break;
    default: /* the hand step with the same checks */
        for (k = 0; k < steps; ++k) {
            *sink += hand_step_checked(hx, hprev, hu, ybuf[k & (N_SAMPLES - 1)], u);
            *sink += u[0];
        }
        break;
    }
    return (now_ns() - t0) / (double)steps;
}

/* argv: steps, repeats, ncoef.  Prints one line per repeat: the ns per step of the exported
   step, the multiply-adds, the hand step, the hand step with checks.  The four kernels are
   interleaved, in an order rotated from repeat to repeat (none always runs first), in short
   runs (a few ms): a preemption by another process then spoils a few runs, which the median
   over the repeats ignores, and the kernels share whatever load the machine has.  One
   round before the timed ones warms the caches and the branch predictors. */
int main(int argc, char **argv)
{
    long steps, k;
    int repeats, ncoef, r, q, i, c;
    double sink = 0.0, ns[4];
    double hx[HAND_NX > 0 ? HAND_NX : 1] = {0};
    REAL hprev[PFX_N_IN] = {0}, hu[PFX_N_OUT] = {0};
    unsigned long lcg = 12345u;
    PREFIX_state st;

    if (argc != 4)
        return 2;
    steps = atol(argv[1]);
    repeats = atoi(argv[2]);
    ncoef = atoi(argv[3]);
    for (k = 0; k < N_SAMPLES; ++k)
        for (i = 0; i < PFX_N_IN; ++i) {
            lcg = lcg * 6364136223846793005ul + 1442695040888963407ul;
            ybuf[k][i] = (REAL)(1e-2 * ((double)(lcg >> 11) / 9007199254740992.0 - 0.5));
        }
    for (c = 0; c < ncoef; ++c) {
        w[c] = 1e-3 * (c + 1);
        z[c] = 1e-3 * (ncoef - c);
    }
    PREFIX_init(&st);
    for (r = -1; r < repeats; ++r) {
        for (q = 0; q < 4; ++q) {
            const int which = (q + r + 4) % 4;
            ns[which] = time_kernel(which, steps, ncoef, &st, hx, hprev, hu, &sink);
        }
        if (r >= 0)
            printf("%.3f %.3f %.3f %.3f\n", ns[0], ns[1], ns[2], ns[3]);
    }
    fprintf(stderr, "%g\n", sink); /* keeps every result alive */
    return (st.safety.fault != 0) ? 3 : 0; /* the inputs never trip the exported checks */
}
"""


def _hand_sources(d, real: str, limits: dict) -> tuple[str, str]:
    """hand.h, hand.c: the same state space written by hand (and with the same checks)."""
    s = d.discrete
    A, B, C, D = (np.atleast_2d(np.asarray(getattr(s, k), dtype=float)) for k in ("A", "B", "C", "D"))
    n, m = B.shape
    lit = lambda M: "{" + ", ".join("{" + ", ".join(repr(float(v)) for v in row) + "}" for row in M) + "}"  # noqa: E731
    h = (f"#define HAND_NX {n}\n"
         f"void hand_step(double *x, const {real} *y, {real} *u);\n"
         f"double hand_step_checked(double *x, {real} *prev, {real} *uprev, const {real} *y, {real} *u);\n")  # fmt: skip
    from qbilateral.codegen.limits import c_double

    abs_max = ", ".join(c_double(float(v)) for v in limits["abs"])
    step_max = ", ".join(c_double(float(v)) for v in limits["step"])
    c = f"""#include <math.h>
#include "hand.h"
static const double A[{max(n, 1)}][{max(n, 1)}] = {lit(A) if n else "{{0}}"};
static const double B[{max(n, 1)}][{m}] = {lit(B) if n else "{{0}}"};
static const double C[2][{max(n, 1)}] = {lit(C) if n else "{{0}, {0}}"};
static const double D[2][{m}] = {lit(D)};
static const double ABS_MAX[{m}] = {{{abs_max}}}, STEP_MAX[{m}] = {{{step_max}}};
static const double TAU_MAX = {c_double(float(limits["tau_max"]))}, DU_MAX = {c_double(float(limits["du_max"]))};

void hand_step(double *x, const {real} *y, {real} *u)
{{
    double xn[{max(n, 1)}];
    int i, j;
    for (i = 0; i < 2; ++i) {{
        double acc = 0.0;
        for (j = 0; j < {n}; ++j) acc += C[i][j] * x[j];
        for (j = 0; j < {m}; ++j) acc += D[i][j] * (double)y[j];
        u[i] = ({real})(-acc);
    }}
    for (i = 0; i < {n}; ++i) {{
        double acc = 0.0;
        for (j = 0; j < {n}; ++j) acc += A[i][j] * x[j];
        for (j = 0; j < {m}; ++j) acc += B[i][j] * (double)y[j];
        xn[i] = acc;
    }}
    for (i = 0; i < {n}; ++i) x[i] = xn[i];
}}

double hand_step_checked(double *x, {real} *prev, {real} *uprev, const {real} *y, {real} *u)
{{
    int i;
    for (i = 0; i < {m}; ++i)
        if (!isfinite((double)y[i]) || fabs((double)y[i]) > ABS_MAX[i] || fabs((double)(y[i] - prev[i])) > STEP_MAX[i])
            return 1.0; /* a fault (never taken with the benchmark's inputs) */
    for (i = 0; i < {m}; ++i) prev[i] = y[i];
    hand_step(x, y, u);
    for (i = 0; i < 2; ++i) {{
        double v = (double)u[i], lo = (double)uprev[i] - DU_MAX, hi = (double)uprev[i] + DU_MAX;
        if (!isfinite(v)) return 1.0;
        v = v > TAU_MAX ? TAU_MAX : v < -TAU_MAX ? -TAU_MAX : v;
        v = v > hi ? hi : v < lo ? lo : v;
        u[i] = uprev[i] = ({real})v;
    }}
    return 0.0;
}}
"""
    return h, c


def _numpy_ns(d, steps: int, repeats: int) -> float:
    s = d.discrete
    A, B, C, D = (np.asarray(getattr(s, k), dtype=float) for k in ("A", "B", "C", "D"))
    C, D = -C, -D
    Y = 1e-2 * np.random.default_rng(0).standard_normal((1024, B.shape[1]))
    best = float("inf")
    for _ in range(repeats):
        x = np.zeros(A.shape[0])
        t0 = time.perf_counter_ns()
        for k in range(steps):
            y = Y[k & 1023]
            u = C @ x + D @ y  # noqa: F841
            x = A @ x + B @ y
        best = min(best, (time.perf_counter_ns() - t0) / steps)
    return best


def c_ns(d, float32: bool, steps: int, repeats: int, cc: str, tmp: Path) -> tuple[float, float, float, float]:
    """Median ns per step of (exported step, multiply-adds, hand step, hand step + checks)."""
    out = tmp / f"{d.preset}-{'f32' if float32 else 'f64'}"
    files = export_c(d, out, float32=float32)
    prefix = default_name(d)
    bench = out / "bench.c"
    real = "float" if float32 else "double"
    bench.write_text(_BENCH_C.replace("PREFIX", prefix).replace("PFX", prefix.upper()).replace("REAL", real))
    from qbilateral.codegen.limits import safety_limits

    lim = safety_limits(d, float(d.discrete.dt), float32, None, None, None, None)
    rate = float(lim["rate"][0])
    hand_h, hand_c = _hand_sources(d, real, {"abs": lim["abs"], "step": lim["step"], "tau_max": lim["tau"][0],
                                              "du_max": rate * float(d.discrete.dt)})  # fmt: skip
    (out / "hand.h").write_text(hand_h)
    (out / "hand.c").write_text(hand_c)
    srcs = [str(f) for f in files if f.suffix == ".c" and f.name != "main.c"] + [str(out / "hand.c")]
    exe = out / "bench"
    subprocess.run([cc, "-std=c99", "-O2", "-I", str(out), "-o", str(exe), str(bench), *srcs, "-lm"], check=True)
    n, m = d.discrete.B.shape
    ncoef = n * n + n * m + 2 * n + 2 * m
    res = subprocess.run([str(exe), str(steps), str(repeats), str(ncoef)], capture_output=True, text=True, check=True)
    rows = np.array([[float(v) for v in line.split()] for line in res.stdout.splitlines()])
    step_ns, mac_ns, hand_ns, chk_ns = np.median(rows, axis=0)
    return float(step_ns), float(mac_ns), float(hand_ns), float(chk_ns)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000, help="C steps per repeat and kernel [unitless] (2e4)")
    ap.add_argument("--numpy-steps", type=int, default=20_000, help="numpy steps per repeat [unitless] (2e4)")
    ap.add_argument("--numpy-repeats", type=int, default=5, help="numpy repeats, the best is kept [unitless] (5)")
    ap.add_argument("--repeats", type=int, default=101, help="interleaved repeats, the median is kept [unitless] (101)")
    args = ap.parse_args(argv)
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        print("no C compiler on PATH", file=sys.stderr)
        return 1
    print(f"ns per step, cc -std=c99 -O2, median of {args.repeats} interleaved repeats x {args.steps} steps; "
          "ts = 200 us = 200000 ns")
    hdr = (f"{'preset':18s} {'n':>3s} {'coefs':>5s} {'prec':>7s} {'step':>8s} {'mac':>8s} {'hand':>8s} {'hand+chk':>8s} "
           f"{'step/mac':>8s} {'step/hand':>9s} {'step/chk':>8s} {'numpy':>9s} {'numpy/step':>10s}")  # fmt: skip
    print(hdr)
    print("-" * len(hdr))
    worst, worst_chk = (0.0, ""), (0.0, "")
    with tempfile.TemporaryDirectory() as tmp:
        for preset in PRESETS:
            d = design(preset)
            n, m = d.discrete.B.shape
            ncoef = n * n + n * m + 2 * n + 2 * m
            np_ns = _numpy_ns(d, args.numpy_steps, args.numpy_repeats)
            for float32 in (False, True):
                step_ns, mac_ns, hand_ns, chk_ns = c_ns(d, float32, args.steps, args.repeats, cc, Path(tmp))
                where = f"{preset} {'float32' if float32 else 'double'}"
                worst = max(worst, (step_ns / hand_ns, where))
                worst_chk = max(worst_chk, (step_ns / chk_ns, where))
                print(
                    f"{preset:18s} {n:3d} {ncoef:5d} {'float32' if float32 else 'double':>7s} {step_ns:8.1f} {mac_ns:8.1f}"
                    f" {hand_ns:8.1f} {chk_ns:8.1f} {step_ns / mac_ns:8.2f} {step_ns / hand_ns:9.2f} {step_ns / chk_ns:8.2f}"
                    f" {np_ns:9.0f} {np_ns / step_ns:10.0f}"
                )
    print(f"goal <= 1.5x: worst {worst_chk[0]:.2f}x, exported step / hand step with the same checks ({worst_chk[1]}); "
          f"{'met' if worst_chk[0] <= 1.5 else 'NOT met'}.  Against the plain hand step (no checks): worst {worst[0]:.2f}x "
          f"({worst[1]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
