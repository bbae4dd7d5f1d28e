#!/usr/bin/env python3
"""Generate csrc/src/prng_ziggurat_tables.h, the tables of the 256-layer normal ziggurat.

Usage (from the repository root):

    python tools/make_ziggurat_tables.py [OUTPUT]     # default csrc/src/prng_ziggurat_tables.h

The algorithm and the tables' definitions are documented in csrc/include/qbilateral/prng.h.
Everything is computed in mpmath at 60 significant digits (mpmath ships with sympy, a
dependency of qbilateral) and rounded once to the nearest double (or truncated to an integer
for k), so the output is the same byte for byte on every machine; tests/sim/test_prng_normal.py
reruns this script and compares.

The ziggurat (Marsaglia and Tsang 2000) of f(x) = exp(-x^2 / 2) on x >= 0 with N = 256
layers of equal area v: x_0 = 0 < x_1 < ... < x_255 = r, layer i >= 1 is the rectangle
[0, x_i] x [f(x_i), f(x_{i-1})], layer 0 is the base [0, r] x [0, f(r)] plus the tail
x > r under f.  The equations

    v = r f(r) + int_r^inf f(x) dx,     x_i (f(x_{i-1}) - f(x_i)) = v   (i = 255 .. 1),

with x_0 = 0 (f(x_0) = 1) fix r; it is found by bisection (the top of the stack is below 1
when r is too large and above it when r is too small).
"""

from __future__ import annotations

import sys
from fractions import Fraction
from pathlib import Path

import mpmath
from mpmath import mp, mpf

N = 256  #: layers
BITS = 52  #: magnitude bits of one 64-bit draw
DPS = 60  #: working precision (decimal digits)
ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "csrc" / "src" / "prng_ziggurat_tables.h"


def f(x):
    return mpmath.exp(-x * x / 2)


def f_inv(y):
    return mpmath.sqrt(-2 * mpmath.log(y))


def tail_area(r):
    """int_r^inf exp(-x^2/2) dx."""
    return mpmath.sqrt(mpmath.pi / 2) * mpmath.erfc(r / mpmath.sqrt(2))


def layer_area(r):
    return r * f(r) + tail_area(r)


def top(r):
    """f(x_0) that the recursion down from x_255 = r gives (1 at the true r); None when the
    stack already overshoots the peak (r too small)."""
    v = layer_area(r)
    x = r
    for _ in range(N - 2):  # x_254, ..., x_1, then f(x_0)
        y = f(x) + v / x
        if y >= 1:
            return None
        x = f_inv(y)
    return f(x) + v / x


def solve_r():
    lo, hi = mpf(3), mpf(4)  # top(lo) overshoots (or > 1), top(hi) < 1
    for _ in range(400):
        mid = (lo + hi) / 2
        t = top(mid)
        if t is None or t > 1:
            lo = mid
        else:
            hi = mid
        if hi - lo < mpf(10) ** (-(DPS - 5)):
            break
    return (lo + hi) / 2


def to_double(x) -> float:
    """The double nearest to the mpf x (exact rational arithmetic, round half even)."""
    man, exp = x.man_exp
    return float(Fraction(man) * Fraction(2) ** exp)


def tables():
    mp.dps = DPS
    r = solve_r()
    v = layer_area(r)
    xs = [mpf(0)] * N  # xs[i] = x_i
    xs[N - 1] = r
    for i in range(N - 1, 1, -1):
        xs[i - 1] = f_inv(f(xs[i]) + v / xs[i])
    closure = f(xs[1]) + v / xs[1] - 1  # ~0: the top layer ends at the peak
    q = v / f(r)  # width of the base layer's rectangle of area v
    m = mpf(2) ** BITS
    k = [int(mpmath.floor(r / q * m))] + [int(mpmath.floor(xs[i - 1] / xs[i] * m)) for i in range(1, N)]
    w = [to_double(q / m)] + [to_double(xs[i] / m) for i in range(1, N)]
    fs = [1.0] + [to_double(f(xs[i])) for i in range(1, N)]
    return {"r": r, "v": v, "closure": closure, "k": k, "w": w, "f": fs}


def _rows(items, per_line):
    out = []
    for j in range(0, len(items), per_line):
        out.append("    " + ", ".join(items[j : j + per_line]) + ",")
    out[-1] = out[-1][:-1]
    return "\n".join(out)


def render(t) -> str:
    r, v = t["r"], t["v"]
    g = lambda x: "%.17g" % x  # noqa: E731
    head = f"""\
/*
 * prng_ziggurat_tables.h -- GENERATED FILE, do not edit.
 * Made by `python tools/make_ziggurat_tables.py` (from the repository root); a test
 * (tests/sim/test_prng_normal.py) reruns it and checks this file is byte-identical.
 *
 * Tables of the 256-layer ziggurat of qb_rng_normal (algorithm: qbilateral/prng.h), for
 * f(x) = exp(-x^2/2), layers of equal area v, x_0 = 0 < x_1 < ... < x_255 = r:
 *   r = {mpmath.nstr(r, 30)}
 *   v = {mpmath.nstr(v, 30)}
 *   q = v / f(r) = {mpmath.nstr(v / f(r), 30)} (width of the base layer)
 *   QB_ZIG_K[0] = floor(r / q 2^52),  QB_ZIG_K[i] = floor(x_(i-1) / x_i 2^52)  (i >= 1)
 *   QB_ZIG_W[0] = q 2^-52,            QB_ZIG_W[i] = x_i 2^-52
 *   QB_ZIG_F[0] = 1,                  QB_ZIG_F[i] = f(x_i)
 * computed in mpmath at {DPS} digits, doubles rounded to nearest (printed %.17g, exact).
 * Private to prng.c.
 */
#ifndef QBILATERAL_PRNG_ZIGGURAT_TABLES_H
#define QBILATERAL_PRNG_ZIGGURAT_TABLES_H

#include <stdint.h>

/* r, rounded to the nearest double: the start of the tail */
#define QB_ZIG_R {g(to_double(r))}

"""
    k = _rows(["UINT64_C(0x%016x)" % x for x in t["k"]], 3)
    w = _rows([g(x) for x in t["w"]], 3)
    fs = _rows([g(x) for x in t["f"]], 3)
    return (
        head
        + f"static const uint64_t QB_ZIG_K[{N}] = {{\n{k}}};\n\n"
        + f"static const double QB_ZIG_W[{N}] = {{\n{w}}};\n\n"
        + f"static const double QB_ZIG_F[{N}] = {{\n{fs}}};\n\n"
        + "#endif /* QBILATERAL_PRNG_ZIGGURAT_TABLES_H */\n"
    )


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else DEFAULT_OUT
    t = tables()
    if abs(t["closure"]) > mpf(10) ** (-(DPS - 10)):
        raise SystemExit(f"ziggurat does not close: f(x_1) + v / x_1 - 1 = {t['closure']}")
    out.write_bytes(render(t).encode("ascii"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
