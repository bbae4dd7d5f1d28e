"""How fast `qbilateral design` answers, per preset (goal: under one second).

Prints, per preset: the in-process time of ``design(preset)`` (exact synthesis, exact
minimal realization, balancing, Tustin, sampled-loop check), the wall time of the command
``qbilateral design PRESET --json`` in a fresh process, and that wall time as a ratio of a
bare ``python -c pass`` start measured in the same run (the interpreter's own floor).
Then the in-process time of ``design(preset, device=...)`` for a nominal plant that is not
rigid (goal: under one second): both sides the two-inertia harmonic-drive joint of
examples/devices/harmonic_drive_joint.toml (motor-side encoder and accelerometer), and a
rigid master (the paper's rotor) with that two-inertia slave.  The 4ch baseline's DOB
assumes rigid sides and refuses such a device; it is listed as refused.

The whole-process time of ``design PRESET --json`` against its goal of 0.5 s, with the
libraries' own import as a baseline, is benchmarks/startup_speed.py's.

Run: .venv/bin/python benchmarks/design_speed.py [--repeats 5] [--cli-repeats 3]
"""

import argparse
import os
import subprocess
import sys
import time

PRESETS = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")
DEVICE_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "devices", "harmonic_drive_joint.toml")


def best_of(fn, n):
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="in-process design() runs per preset, best is kept [unitless] (5)")
    ap.add_argument("--cli-repeats", type=int, default=3, help="CLI runs per preset, best is kept [unitless] (3)")
    args = ap.parse_args(argv)
    from qbilateral import design

    design("2ch-miso")  # warm the imports
    bare = best_of(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), 5)
    print(f"bare interpreter start: {bare * 1e3:.0f} ms (baseline)")
    print(f"{'preset':18s} {'design() [ms]':>14s} {'CLI --json [ms]':>16s} {'CLI / bare':>11s} {'under 1 s':>10s}")
    for p in PRESETS:
        t_in = best_of(lambda: design(p), args.repeats)
        cmd = [sys.executable, "-m", "qbilateral", "design", p, "--json"]
        t_cli = best_of(lambda: subprocess.run(cmd, check=True, capture_output=True), args.cli_repeats)
        print(f"{p:18s} {t_in * 1e3:14.1f} {t_cli * 1e3:16.0f} {t_cli / bare:11.1f} {'yes' if t_cli < 1.0 else 'NO':>10s}")
    device_table(args.repeats)


def device_table(repeats):
    """In-process ``design(preset, device=...)`` for two non-rigid nominal plants."""
    from qbilateral import design
    from qbilateral._errors import ParameterError
    from qbilateral.device import Device, RigidSide, load_device

    # every timed run builds its device afresh (a side caches its exact transfer matrix)
    devices = {
        "two-inertia/two-inertia": lambda: load_device(DEVICE_FILE),
        "rigid/two-inertia": lambda: Device(RigidSide(5.10e-5, 1.77e-4, key="plant.master"), load_device(DEVICE_FILE).slave),
    }
    print(f"\ndesign(preset, device=...) in process, goal < 1 s; two-inertia sides: {os.path.relpath(DEVICE_FILE)} (motor sensors)")
    print("(time: best of the runs, each reading the device file and designing from its fresh device)")
    print(f"{'preset':18s} {'master/slave':>24s} {'design() [ms]':>14s} {'C order':>8s} {'under 1 s':>10s}")
    for p in PRESETS:
        for name, make in devices.items():
            try:
                d = design(p, device=make())
            except ParameterError:  # 4ch-dob: its DOB and RFOB need rigid sides
                print(f"{p:18s} {name:>24s} {'refused':>14s} {'-':>8s} {'(rigid only)':>10s}")
                continue
            t = best_of(lambda: design(p, device=make()), repeats)
            print(f"{p:18s} {name:>24s} {t * 1e3:14.1f} {d.order:8d} {'yes' if t < 1.0 else 'NO':>10s}")

if __name__ == "__main__":
    main()
