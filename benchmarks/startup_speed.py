"""How long ``qbilateral design PRESET --json`` takes as a whole process (goal: under 0.5 s).

Every preset's command is timed as a fresh process (interpreter start, imports, exact
synthesis and realization, balancing, discretization, the sampled-loop check, the JSON),
``--repeats`` times each, interleaved with baselines measured in the same rounds:

- ``python -c pass``: the interpreter's own start;
- ``python -c "import numpy"``: the array library every numeric path needs;
- ``python -c "import numpy, scipy.linalg, flint"``: the libraries the design itself needs
  (scipy.linalg for the Lyapunov solves of the balancing and the sampled-loop check's
  matrix exponential, python-flint for the exact arithmetic): the floor of any design
  process built on them;
- ``python -c "import sympy"``: what the exact layer cost before it moved to python-flint.

Printed per command: median and spread (min - max) of the wall times [ms], the median as a
ratio of each baseline's median, and whether the median is under the goal.  The VM's speed
can swing by 2x within minutes: compare within one run (the ratios), not across runs.

Bytecode: the children run with a private ``PYTHONPYCACHEPREFIX`` (a temporary directory,
warmed by one untimed run of every command), so that Python compiles nothing in the timed
runs, as for an installed package; ``PYTHONDONTWRITEBYTECODE`` is removed from their
environment.  The package is the one this interpreter imports (set PYTHONPATH=src to time a
checkout).

Run: .venv/bin/python benchmarks/startup_speed.py [--repeats 5] [--presets 2ch-miso ...]
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

PRESETS = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")
GOAL_S = 0.5
BASELINES = {
    "python -c pass": "pass",
    "import numpy": "import numpy",
    "import numpy, scipy.linalg, flint": "import numpy, scipy.linalg, flint",
    "import sympy": "import sympy",
}
#: the ratio columns: command -> header
RATIO_LABELS = {"python -c pass": "/ pass", "import numpy": "/ numpy", "import numpy, scipy.linalg, flint": "/ libs"}


def _wall(cmd, env) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    return time.perf_counter() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="timed runs of every command, interleaved [unitless] (5)")
    ap.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS, metavar="PRESET",
                    help=f"presets to time (all: {', '.join(PRESETS)})")  # fmt: skip
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be an integer >= 1, got {args.repeats}")
    commands = {name: [sys.executable, "-c", code] for name, code in BASELINES.items()}
    for p in args.presets:
        commands[f"design {p} --json"] = [sys.executable, "-m", "qbilateral", "design", p, "--json"]
    with tempfile.TemporaryDirectory(prefix="qb-startup-pyc-") as pyc:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = pyc
        for cmd in commands.values():  # warm: compile everything into the private cache
            _wall(cmd, env)
        times = {name: [] for name in commands}
        for _ in range(args.repeats):  # interleaved: a slow phase of the host hits every command alike
            for name, cmd in commands.items():
                times[name].append(_wall(cmd, env))
    med = {name: statistics.median(t) for name, t in times.items()}
    base = list(RATIO_LABELS)
    print(f"whole-process wall time, {args.repeats} interleaved runs each (median, min - max) [ms]; goal: design PRESET --json < {GOAL_S * 1e3:.0f} ms")
    print("ratios: the median over the medians of python -c pass, import numpy, and libs = import numpy, scipy.linalg, flint")
    head = "".join(f"{RATIO_LABELS[n]:>9s}" for n in base)
    print(f"{'command':34s} {'median':>7s} {'spread':>13s}{head} {'< goal':>7s}")
    for name, t in times.items():
        ratios = "".join(f"{med[name] / med[b]:9.2f}" for b in base)
        goal = ("yes" if med[name] < GOAL_S else "NO") if name.startswith("design") else ""
        print(f"{name:34s} {med[name] * 1e3:7.0f} {min(t) * 1e3:6.0f} - {max(t) * 1e3:4.0f}{ratios} {goal:>7s}")
    designs = [n for n in times if n.startswith("design")]
    floor = med["import numpy, scipy.linalg, flint"]
    worst = max(designs, key=lambda n: med[n])
    print(f"\ngoal line: {GOAL_S * 1e3:.0f} ms.  Slowest preset: {worst} {med[worst] * 1e3:.0f} ms "
          f"({'met' if med[worst] < GOAL_S else 'NOT met'}); its libraries alone (numpy, scipy.linalg, flint) "
          f"take {floor * 1e3:.0f} ms here, the rest ({(med[worst] - floor) * 1e3:.0f} ms) is the package: its imports and the design")  # fmt: skip


if __name__ == "__main__":
    main()
