"""Simulated seconds per wall second of the C core, with baselines measured here.

Prints, for RK4 x 10 (the fixed-step integrator, named in every configuration here: the
default is the adaptive one; 10 sub-steps, contact onset resolved inside the
sub-step), best of ``--repeats`` runs of ``--duration`` simulated seconds on the aluminium
wall (Ke = 1e4 N m/rad, so the slave bounces on a hard contact):

* case 1 (2^20 counts/rev encoder): 4ch-dob, 2ch-miso, 2ch-mimo;
* case 2 (12 000 counts/rev, accelerometers): 2ch-miso, 2ch-mimo, 2ch-miso-divided,
  2ch-mimo-divided;

each as ``simulate()`` end to end (what a user gets: parameter translation, workspace and
output allocation, the one foreign call) and as the bare ``qb_sim_run`` call into
preallocated buffers; then the ratio against a plain numpy per-sample loop of the same
2ch-miso scenario (same models: RK4 on both rotors with the drive's exact lag, operator
impedance, Kelvin-Voigt no-pull wall with the sub-step split at contact changes, encoder,
accelerometer filter, the controller as numpy mat-vec products), run here for a shorter
horizon and scaled; the reference problem (benchmarks/reference_problem.toml, semi-implicit
Euler); and batch mode (``simulate_batch``, both cores) against the same runs in sequence.

Timings are best-of-N wall-clock on whatever machine runs this (other jobs included); the
ratios are against baselines measured in the same process.  Nothing here asserts a time.

Then the paper's scenario files as they are (scenarios/case1_aluminium.toml methods 1-3,
scenarios/case2_aluminium.toml methods 4-7: saturated-linear Coulomb friction with its
feed-forward, press cycles, 7 s each; case 1 without the accelerometer no case-1 controller
reads), the same two columns, plus the share of RK4 sub-steps (master / slave) that the
general stage-by-stage path integrated (the rest took the precomputed maps).  Then the same
files with the tanh regularization of the same friction (``plant.*.friction_model`` and
``feedforward.friction_model`` = ``"tanh"``), the same columns: the general path wherever
tanh is not saturated.  Then the same files on the adaptive reference integrator (its default
tolerance, with its exact accelerator) beside RK4 x 10, with the share of sample periods the
accelerator took whole per side, and a two-inertia device under 2ch-miso: the issue's goal
lines are measured on the adaptive integrator.

Usage: ``python benchmarks/sim_speed.py [--duration 20] [--repeats 5] [--numpy-duration 0.3]
[--adaptive-only]``
"""

from __future__ import annotations

import os

# One BLAS thread: OpenBLAS worker threads left spinning after the designs' linear algebra
# would compete with the core for the machine's two cores (and skew the batch ratio).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import ctypes  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from qbilateral import design  # noqa: E402
from qbilateral.analysis import selector  # noqa: E402
from qbilateral.sim import ScenarioConfig, build_params, design_for, load_scenario, simulate, simulate_batch  # noqa: E402
from qbilateral.sim import _native as N  # noqa: E402

HERE = Path(__file__).resolve().parent
PAPER = (
    ("case1_aluminium.toml", (1, 2, 3)),
    ("case2_aluminium.toml", (4, 5, 6, 7)),
)
#: the fixed-step integrator of the RK4 columns, named: the scenarios' and the config's
#: default is the adaptive integrator (a benchmark of RK4 that only inherited the default
#: measured the adaptive one twice)
RK4 = {"timing.integrator": "rk4", "timing.substeps": 10}
CASES = (
    ("case 1", 2**20, ("4ch-dob", "2ch-miso", "2ch-mimo")),
    ("case 2", 12000, ("2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")),
)


def scenario(preset, counts, duration, **timing):
    """The default scenario on the aluminium wall, on RK4 x 10."""
    return ScenarioConfig.from_dict({
        "timing": {"duration": duration, **timing},
        "controller": {"preset": preset},
        "encoder": {"counts_per_rev": counts},
        "environment": {"preset": "aluminium"},
    }).replace(**RK4)  # fmt: skip


def best_of(fn, repeats):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _ptr(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _core_buffers(cfg, des):
    """Parameters and preallocated (pre-touched) buffers for a bare qb_sim_run call."""
    L = N.lib()
    p, keep = build_params(cfg, des)
    wlen = int(L.qb_sim_workspace_len(ctypes.byref(p)))
    rows = int(L.qb_sim_n_rows(ctypes.byref(p)))
    work, out = np.zeros(max(wlen, 1)), np.zeros((len(N.signal_names()), max(rows, 1)))
    return L, p, keep, wlen, rows, work, out, ctypes.c_int64()


def core_call(cfg, des):
    """A closure running the bare qb_sim_run into preallocated buffers."""
    L, p, keep, wlen, rows, work, out, done = _core_buffers(cfg, des)

    def run():
        rc = L.qb_sim_run(ctypes.byref(p), _ptr(work), wlen, _ptr(out), rows, ctypes.byref(done))
        assert rc == N.QB_OK and keep is not None

    return run


def general_share(cfg, des):
    """Shares of the RK4 sub-steps (master, slave) the general path integrated."""
    L, p, keep, wlen, rows, work, out, done = _core_buffers(cfg, des)
    ng = (ctypes.c_int64 * 2)()
    rc = L.qb_sim_run_counted(ctypes.byref(p), _ptr(work), wlen, _ptr(out), rows, ctypes.byref(done), ng)
    assert rc == N.QB_OK and keep is not None
    total = p.n_samples * p.substeps
    return ng[0] / total, ng[1] / total


# ------------------------------------------------------------------ numpy baseline ----


def numpy_loop(cfg, des, n_samples):
    """The same scenario as a plain per-sample Python loop over numpy arrays (both sides as
    length-2 vectors): the models of docs/sim.md, RK4 with the stage-by-stage right-hand
    side, the slave's sub-step split at a contact change (bisection on the RK4 solution),
    the accelerometer filter advanced exactly (filter_step weights as in sim.c, from
    scipy-free closed forms), no noise (its cost would only add to this baseline).
    Returns th (n_samples x 2) at the samples."""
    t, a, e, op = cfg.timing, cfg.actuator, cfg.environment, cfg.operator
    ts, nsub = t.ts, t.substeps
    h = ts / nsub
    J = np.array([cfg.plant.master.inertia + op.inertia, cfg.plant.slave.inertia])
    B = np.array([cfg.plant.master.damping, cfg.plant.slave.damping])
    wl = 2 * np.pi * a.lag_cutoff_hz
    lim = a.torque_limit if a.torque_limit > 0 else np.inf
    q = 2 * np.pi / cfg.encoder.counts_per_rev
    kr = cfg.accelerometer.radius / 9.80665
    wa = 2 * np.pi * cfg.accelerometer.bandwidth_hz
    Kh, Dh = op.stiffness, op.damping
    c_int = 1.0 if op.damping_to == "intended" else 0.0
    amp, w, off = op.motion.amplitude, 2 * np.pi * op.motion.frequency, op.motion.offset
    Ke, De, thw, no_pull = e.stiffness, e.damping, e.position, e.no_pull
    d = des.discrete
    Ad, Bd, Cd, Dd = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (d.A, d.B, d.C, d.D))
    L = selector(des.inputs)
    lam = wa * h
    m0 = -math.expm1(-lam)
    m1 = 1 - m0 / lam
    m2 = 1 - 2 * m1 / lam
    W = np.array([math.exp(-lam), 2 * m2 - 3 * m1 + m0, 4 * (m1 - m2), 2 * m2 - m1])

    def f(th, om, tau, tt, contact):
        thi = off + amp * np.sin(w * tt)
        thid = amp * w * np.cos(w * tt)
        F = Kh * (thi - th[0]) + Dh * (c_int * thid - om[0])
        fe = Ke * (th[1] - thw) + De * om[1]
        if no_pull:
            fe = max(fe, 0.0)
        tr = np.array([-F, fe if contact else 0.0])
        return om, (tau - tr - B * om) / J

    def rk4(th, om, u, lag, tk, t0, dt, contact):
        # t0: time since the sample tk (the drive's lag), tk + t0: the operator's clock
        tau = lambda s: u + (lag - u) * np.exp(-wl * s)  # noqa: E731
        k1 = f(th, om, tau(t0), tk + t0, contact)
        k2 = f(th + 0.5 * dt * k1[0], om + 0.5 * dt * k1[1], tau(t0 + dt / 2), tk + t0 + dt / 2, contact)
        k3 = f(th + 0.5 * dt * k2[0], om + 0.5 * dt * k2[1], tau(t0 + dt / 2), tk + t0 + dt / 2, contact)
        k4 = f(th + dt * k3[0], om + dt * k3[1], tau(t0 + dt), tk + t0 + dt, contact)
        th1 = th + dt / 6 * (k1[0] + 2 * (k2[0] + k3[0]) + k4[0])
        om1 = om + dt / 6 * (k1[1] + 2 * (k2[1] + k3[1]) + k4[1])
        return th1, om1, kr * k1[1], kr * 0.5 * (k2[1] + k3[1]), kr * k4[1]

    th, om, af = np.zeros(2), np.zeros(2), np.zeros(2)
    x = np.zeros(Ad.shape[0])
    ring = [np.zeros(2) for _ in range(a.delay_samples)]
    lag = np.zeros(2)
    out = np.empty((n_samples, 2))
    for k in range(n_samples):
        enc = np.floor(th / q) * q
        acc = af / kr
        z = np.array([acc[0], acc[1], enc[0], enc[1]])
        y = L @ z
        tau_cmd = -(Cd @ x + Dd @ y)
        x = Ad @ x + Bd @ y
        ring.append(tau_cmd)
        u = np.clip(ring.pop(0), -lim, lim)
        tk = k * ts
        for i in range(nsub):
            t0 = i * h
            contact = th[1] > thw
            th1, om1, x0, xm, x1 = rk4(th, om, u, lag, tk, t0, h, contact)
            if (th1[1] > thw) != contact:  # split the sub-step at the crossing
                lo, hi = 0.0, h
                for _ in range(40):
                    mid = 0.5 * (lo + hi)
                    if (rk4(th, om, u, lag, tk, t0, mid, contact)[0][1] > thw) == contact:
                        lo = mid
                    else:
                        hi = mid
                tha, oma, *_ = rk4(th, om, u, lag, tk, t0, hi, contact)
                th1b, om1b, *_ = rk4(tha, oma, u, lag, tk, t0 + hi, h - hi, not contact)
                th1[1], om1[1] = th1b[1], om1b[1]
            th, om = th1, om1
            af = W[0] * af + W[1] * x0 + W[2] * xm + W[3] * x1
        lag = u + (lag - u) * math.exp(-wl * ts)
        out[k] = th
    return out


# ---------------------------------------------------------------------------- main ----


def paper_table(title, changes, repeats, share_fmt):
    """Speed of every method of the paper's scenario files, with ``changes`` applied;
    returns {(file, method): simulate() real-time factor}."""
    from qbilateral.experiments.scenarios import load_experiment, method_config

    root = HERE.parent / "scenarios"
    print(f"\n{title}")
    print(f"{'file':22s} {'method':>6s} {'preset':18s} {'simulate()':>12s} {'qb_sim_run':>12s} {'general m/s':>12s}")
    speeds = {}
    for fname, methods in PAPER:
        exp = load_experiment(root / fname)
        for m in methods:
            cfg, des = method_config(exp, m)
            cfg = cfg.replace(**{**RK4, **changes})
            pdur = cfg.timing.duration
            t_sim = best_of(lambda: simulate(cfg, des), repeats)
            t_core = best_of(core_call(cfg, des), repeats)
            gm, gs = general_share(cfg, des)
            shares = f"{share_fmt.format(gm)} /{share_fmt.format(gs)}"
            print(f"{fname:22s} {m:6d} {cfg.controller.preset:18s} {pdur / t_sim:11.0f}x {pdur / t_core:11.0f}x {shares}")
            speeds[(fname, m)] = pdur / t_sim
    return speeds


def adaptive_tables(repeats):
    """The adaptive reference integrator (timing.integrator = "adaptive", its default
    tolerances, with its exact accelerator) on the paper's scenario files as they are and
    with the tanh friction (plant and feed-forward), side by side with RK4 x 10 on the same
    configuration, and a two-inertia true plant (examples/devices/harmonic_drive_joint.toml
    on both sides) under the paper's 2ch-miso controller on the case-1 aluminium scenario,
    with the issue's goal lines (measured on the adaptive integrator).  Beside each: the
    share of sample periods the accelerator took whole (master/slave, run_stats
    "accelerated"; the others ran interval by interval or on Dormand-Prince) and the steps
    per period and side (every kind: Dormand-Prince steps and the exact ones).  Returns the
    goal figures."""
    from qbilateral.sim.core import run_stats
    from qbilateral.experiments.scenarios import load_experiment, method_config

    root = HERE.parent / "scenarios"
    print(f'\nadaptive integrator (timing.integrator = "adaptive", default rtol/atol, exact accelerator) beside RK4 x 10, paper scenarios, best of {repeats}')
    print(f"{'file':22s} {'method':>6s} {'preset':18s} {'friction':>14s} {'RK4 x 10':>10s} {'adaptive':>10s} "
          f"{'qb_sim_run':>11s} {'accelerated m/s':>16s} {'steps/period m/s':>17s}")  # fmt: skip
    worst = {}
    tanh = {"plant.master.friction_model": "tanh", "plant.slave.friction_model": "tanh", "feedforward.friction_model": "tanh"}
    for fric, extra in (("as in the file", {}), ("tanh", tanh)):
        for fname, methods in PAPER:
            exp = load_experiment(root / fname)
            for m in methods:
                cfg, des = method_config(exp, m)
                cfg_rk4 = cfg.replace(**{**RK4, **extra})
                cfg = cfg.replace(**{"timing.integrator": "adaptive", **extra})
                dur = cfg.timing.duration
                t_rk4 = best_of(lambda: simulate(cfg_rk4, des), repeats)
                t = best_of(lambda: simulate(cfg, des), repeats)
                t_core = best_of(core_call(cfg, des), repeats)
                st = run_stats(cfg, des)[1]
                n = cfg.timing.n_samples
                acc = "/".join(f"{v / n:.1%}" for v in st["accelerated"])
                per = "/".join(f"{v / n:.2f}" for v in st["steps"])
                rtf = dur / t
                worst[(fric, fname)] = min(worst.get((fric, fname), float("inf")), rtf)
                print(f"{fname:22s} {m:6d} {cfg.controller.preset:18s} {fric:>14s} {dur / t_rk4:9.0f}x {rtf:9.0f}x "
                      f"{dur / t_core:10.0f}x {acc:>16s} {per:>17s}")  # fmt: skip
    from qbilateral.device import load_device

    joint = load_device(HERE.parent / "examples" / "devices" / "harmonic_drive_joint.toml")
    exp = load_experiment(root / "case1_aluminium.toml")
    cfg, des = method_config(exp, 2)
    # the integrator first: every intermediate copy is validated, and a non-rigid side needs it
    cfg2 = cfg.replace(**{"timing.integrator": "adaptive", "accelerometer.gravity": False,
                          "plant.master": joint.master, "plant.slave": joint.slave})  # fmt: skip
    t = best_of(lambda: simulate(cfg2, des), repeats)
    st = run_stats(cfg2, des)[1]
    n = cfg2.timing.n_samples
    acc = "/".join(f"{v / n:.1%}" for v in st["accelerated"])
    two = cfg2.timing.duration / t
    print(f"two-inertia joint (both sides), 2ch-miso, case-1 aluminium, adaptive: {two:.0f}x real time "
          f"(accelerated m/s {acc})")  # fmt: skip
    goals = {
        "case 1": worst.get(("as in the file", "case1_aluminium.toml"), 0.0),
        "tanh": min(v for (f, _), v in worst.items() if f == "tanh"),
        "two-inertia": two,
    }
    print(f"goal >= 1000x with the reference integrator at its default tolerance (case 1): slowest {goals['case 1']:.0f}x; "
          f"goal >= 500x with tanh friction: slowest {goals['tanh']:.0f}x; "
          f"goal >= 500x for the two-inertia device: {goals['two-inertia']:.0f}x")  # fmt: skip
    return goals


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time per run [s] (20)")
    ap.add_argument("--repeats", type=int, default=5, help="best of this many runs [unitless] (5)")
    ap.add_argument("--numpy-duration", type=float, default=0.3, help="simulated time of the numpy loop [s] (0.3)")
    ap.add_argument("--batch", type=int, default=8, help="scenario variations in the batch [unitless] (8)")
    ap.add_argument("--adaptive-only", action="store_true", help="only the adaptive integrator's table and goal lines")
    args = ap.parse_args()
    dur, R = args.duration, args.repeats
    if args.adaptive_only:
        adaptive_tables(R)
        return
    designs = {}
    print(f"RK4 x 10 sub-steps, aluminium wall, {dur:g} s runs, best of {R} (wall clock; shared machine)")
    print(f"{'':8s} {'preset':18s} {'simulate()':>12s} {'qb_sim_run':>12s}")
    speeds = {}
    for case, counts, presets in CASES:
        for p in presets:
            des = designs.setdefault(p, design(p))
            cfg = scenario(p, counts, dur)
            t_sim = best_of(lambda: simulate(cfg, des), R)
            t_core = best_of(core_call(cfg, des), R)
            speeds[(case, p)] = dur / t_sim
            print(f"{case:8s} {p:18s} {dur / t_sim:11.0f}x {dur / t_core:11.0f}x")

    # the paper's scenario files as they are (friction, feed-forward, press cycles), then
    # with the tanh friction regularization
    paper = paper_table(f"paper scenarios as they are (RK4 x 10, saturated-linear Coulomb friction + feed-forward), best of {R}", {}, R, "{:5.1%}")
    tanh = {"plant.master.friction_model": "tanh", "plant.slave.friction_model": "tanh", "feedforward.friction_model": "tanh"}
    paper_table(f'paper scenarios with friction_model = "tanh" (plant and feed-forward; else as they are), best of {R}', tanh, R, "{:5.0%}")

    # numpy baseline of case-1 2ch-miso, same scenario, shorter horizon, scaled
    des = designs["2ch-miso"]
    cfg_np = scenario("2ch-miso", 2**20, args.numpy_duration, **{"log_every": 1})
    n_np = cfg_np.timing.n_samples
    t_np = best_of(lambda: numpy_loop(cfg_np, des, n_np), max(1, min(R, 3)))
    ref = simulate(cfg_np.replace(**{"accelerometer.noise_density_g": 0.0}), des)
    got = numpy_loop(cfg_np, des, n_np)
    agree = np.max(np.abs(got[:, 1] - ref["th_s"])) / max(np.max(np.abs(ref["th_s"])), 1e-12)
    rtf_np = args.numpy_duration / t_np
    print(f"\nnumpy per-sample loop, case 1 2ch-miso, {args.numpy_duration:g} s (best of {max(1, min(R, 3))}): "
          f"{rtf_np:.3g}x real time (th_s agrees with the core to {agree:.1e} relative)")  # fmt: skip
    print(f"core / numpy (simulate(), case 1 2ch-miso): {speeds[('case 1', '2ch-miso')] / rtf_np:.0f}x")

    # reference problem
    cfg_ref = load_scenario(HERE / "reference_problem.toml")
    des_ref = design_for(cfg_ref)
    t_ref = best_of(lambda: simulate(cfg_ref, des_ref), R)
    r = simulate(cfg_ref, des_ref)
    print(f"\nreference problem (semi-implicit Euler x 10, {cfg_ref.timing.duration:g} s): "
          f"{cfg_ref.timing.duration / t_ref:.0f}x real time; th_m(10 s) = {r['th_m'][-1]:.17g}, "
          f"th_s(10 s) = {r['th_s'][-1]:.17g}")  # fmt: skip

    # batch: a stiffness sweep of case-1 2ch-miso on both cores
    bdur = min(dur, 5.0)
    jobs = [(ScenarioConfig.from_dict({
        "timing": {"duration": bdur}, "controller": {"preset": "2ch-miso"},
        "environment": {"stiffness": float(k), "damping": 0.05}}), des)
        for k in np.geomspace(1e2, 1e4, args.batch)]  # fmt: skip
    t_seq = best_of(lambda: [simulate(c, d) for c, d in jobs], max(1, min(R, 3)))
    t_par = best_of(lambda: simulate_batch(jobs, workers=2, logs=True), max(1, min(R, 3)))
    n = len(jobs)
    print(f"\nbatch of {n} x {bdur:g} s (2ch-miso stiffness sweep): simulate_batch(workers=2) {n / t_par:.1f} runs/s, "
          f"sequential {n / t_seq:.1f} runs/s, ratio {t_seq / t_par:.2f}x")  # fmt: skip

    goals = adaptive_tables(R)

    # the goals (issue 10): on the reference integrator, with RK4 x 10 beside them
    c1_paper = min(v for (f, _), v in paper.items() if f.startswith("case1"))
    c1_default = min(v for (c, _), v in speeds.items() if c == "case 1")
    print(f"\ngoal >= 1000x, case-1 methods, simulate(), adaptive (reference) integrator: slowest {goals['case 1']:.0f}x "
          f"(RK4 x 10: {c1_paper:.0f}x on the paper's case-1 file, {c1_default:.0f}x on the default scenario); "
          f"goal >= 500x tanh friction: {goals['tanh']:.0f}x; goal >= 500x two-inertia 2ch-miso: {goals['two-inertia']:.0f}x")  # fmt: skip


if __name__ == "__main__":
    main()
