"""How fast the package starts: ``import qbilateral`` (goal: under 0.3 s) and
``qbilateral design PRESET --json`` as a whole process (goal: under 0.5 s per preset).

Every line is a whole fresh process, timed from its start to its exit (wall time), the
median of ``--repeats`` runs; the runs are interleaved round by round (one of each line per
round), so that a change in the host's load touches every line alike.  Each line is also
given as a ratio of a bare ``python -c pass`` measured in the same rounds (the interpreter's
own start).  Two reference lines show the floor of the design command: the libraries the
exact design needs (sympy with its exact domains, numpy, scipy.linalg for the balancing),
imported and nothing else.  No result is cached between runs or on disk.

Run: .venv/bin/python benchmarks/import_speed.py [--repeats 7]
"""

import argparse
import statistics
import subprocess
import sys
import time

PRESETS = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")
IMPORT_GOAL = 0.3  # [s] import qbilateral
DESIGN_GOAL = 0.5  # [s] qbilateral design PRESET --json


def _lines():
    """(label, argv, goal [s] or None) of every timed process."""
    py = sys.executable
    out = [
        ("python -c pass (bare start)", [py, "-c", "pass"], None),
        ("import qbilateral", [py, "-c", "import qbilateral"], IMPORT_GOAL),
        ("import qbilateral.sim", [py, "-c", "import qbilateral.sim"], None),
        ("qbilateral --version", [py, "-m", "qbilateral", "--version"], None),
        ("floor: import sympy", [py, "-c", "import sympy"], None),
        ("floor: sympy, numpy, scipy.linalg", [py, "-c", "import sympy, numpy, scipy.linalg"], None),
    ]
    out += [(f"qbilateral design {p} --json", [py, "-m", "qbilateral", "design", p, "--json"], DESIGN_GOAL) for p in PRESETS]
    return out


def _wall(argv) -> float:
    """Wall time [s] of one process, start to exit."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=7, help="runs of each process, the median is shown [unitless] (7), >= 1")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.exit(2, f"{ap.prog}: error: --repeats must be >= 1, got {args.repeats}\n")
    lines = _lines()
    for _, cmd, _ in lines:  # once untimed: the files in the page cache, the .pyc written
        _wall(cmd)
    times = {label: [] for label, _, _ in lines}
    for _ in range(args.repeats):
        for label, cmd, _ in lines:
            times[label].append(_wall(cmd))
    median = {label: statistics.median(ts) for label, ts in times.items()}
    bare = median[lines[0][0]]
    print(f"whole processes, median of {args.repeats} interleaved runs ({sys.executable})")
    print(f"{'process':42s} {'median [ms]':>12s} {'/ bare':>7s}  goal")
    for label, _, goal in lines:
        t = median[label]
        verdict = "" if goal is None else f"goal < {goal:g} s: {'met' if t < goal else 'NOT met'}"
        print(f"{label:42s} {t * 1e3:12.0f} {t / bare:7.1f}  {verdict}")


if __name__ == "__main__":
    main()
