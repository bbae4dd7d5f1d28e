"""The paper's MISO controller on a harmonic-drive joint: what the shaft's resonance does,
and what designing for the two-inertia model changes.

1. Design 2ch-miso for the rigid model (the paper's J_n, B_n) and analyze it on the
   two-inertia device examples/devices/harmonic_drive_joint.toml (motor-side encoder):
   closed-loop poles (continuous and sampled), the bilateral map at the contact points, the
   shaft's DC deflection.
2. Design 2ch-miso for the two-inertia model (``design(..., device=...)``) and compare.
3. The same joint with its encoder on the load (harmonic_drive_joint_load_encoder.toml):
   the rigid design is no longer stable, and the device design needs a longer Q'.

Figures (PNG) go to --out (default: a new temporary directory, printed at the end):
device_resonance_bode.png (the bilateral maps, magnitude and phase) and
device_resonance_poles.png (pole maps).  docs/design-for-devices.md explains the results.

Run: python examples/device_resonance.py [--out DIR]
"""

import argparse
import os
import sys
import tempfile

import numpy as np

from qbilateral import design
from qbilateral._errors import ParameterError
from qbilateral._io import check_output_dir
from qbilateral.analysis import dc_matrix, exact_loop, frequency_response, max_difference, stability
from qbilateral.device import load_device

HERE = os.path.dirname(os.path.abspath(__file__))
W_REF = 700.0  # the paper's Q' cutoff [rad/s]: the frequency scale of the evaluations
W = np.logspace(1, 4, 500)  # 10 .. 10^4 rad/s: the band around the cutoff and the shaft mode
# The bilateral map's rows (docs/design-for-devices.md, "The contact points"): the contact
# points' position error and the two force sums; column 0 is the operator's torque d1.
ROWS = (("thc_m - thc_s", "rad/(N m)"), ("u1 + d2", "N m/(N m)"), ("u2 + d1", "N m/(N m)"))


def miso_closed_form(Q):
    """``(Q'/2) [[1, -1], [-1, 1]]`` of a MISO design Q = ``[[0, -Q'], [-Q', 0]]``, exact
    (a matrix of the same exact type as Q: rational functions of s)."""
    h = -Q.to_list()[0][1] / 2
    return type(Q)([[h, -h], [-h, h]])


def least_damped(poles):
    """(damping ratio, |s| [rad/s]) of the least damped pole off the origin."""
    p = poles[np.abs(poles) > 1e-6]
    zeta = -p.real / np.abs(p)
    i = int(np.argmin(zeta))
    return float(zeta[i]), float(np.abs(p[i]))


def report(label, d, dev):
    """Print a design's loop on ``dev`` and return what the figures need."""
    rep = stability(d, device=dev)
    loop = exact_loop(d, device=dev)
    zeta, wn = least_damped(rep.poles)
    resp = frequency_response(loop.bilateral, W, W_REF)[:, 0, :]  # from d1
    pk = int(np.argmax(np.abs(resp[0])))
    print(f"{label}:")
    print(f"  stable: continuous {rep.continuous_stable}, sampled {rep.discrete_stable} "
          f"(largest |z| other than z = 1: {rep.discrete_max_abs_other:.6f})")  # fmt: skip
    print(f"  {len(rep.poles)} closed-loop poles; least damped: zeta = {zeta:.3f} at |s| = {wn:.1f} rad/s")
    dc = [[float(f"{x:.6g}") for x in row] for row in dc_matrix(loop.bilateral)]  # no pole at 0 here
    print(f"  bilateral map at DC, rows [thc_m - thc_s, u1 + d2, u2 + d1], columns [d1, d2, xi]: {dc}")
    print(f"  peak |thc_m - thc_s| / |d1| = {abs(resp[0, pk]):.4g} rad/(N m) at {W[pk]:.0f} rad/s")
    return {"label": label, "poles": rep.poles, "zpoles": rep.discrete_poles, "resp": resp, "loop": loop, "stable": rep.stable}


def plot_bode(curves, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from qbilateral._io import save_figure

    fig, axes = plt.subplots(len(ROWS), 2, figsize=(9, 7.5), sharex=True)
    styles = ("k:", "C0-", "C3--")
    for c, style in zip(curves, styles):
        for i, (name, unit) in enumerate(ROWS):
            h = c["resp"][i]
            axes[i, 0].semilogx(W, 20 * np.log10(np.maximum(np.abs(h), 1e-12)), style, label=c["label"])
            axes[i, 1].semilogx(W, np.degrees(np.unwrap(np.angle(h))), style)
    for i, (name, unit) in enumerate(ROWS):
        axes[i, 0].set_title(f"{name} from d1: magnitude [dB re 1 {unit}]", fontsize=8)
        axes[i, 1].set_title(f"{name} from d1: phase [deg]", fontsize=8)
        axes[i, 0].set_ylabel("[dB]", fontsize=8)
        axes[i, 1].set_ylabel("[deg]", fontsize=8)
    for ax in axes.ravel():
        ax.grid(True, which="both", alpha=0.3)
        ax.axvline(840.0, color="0.6", lw=0.8)  # the shaft mode sqrt(k (1/Jm + 1/Jl))
    for ax in axes[-1]:
        ax.set_xlabel("angular frequency [rad/s]")
    fig.suptitle("bilateral map at the contact points, from the operator's torque d1 (grey: shaft mode 840 rad/s)", fontsize=9)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    save_figure(fig, path, dpi=80)
    plt.close(fig)


def plot_poles(curves, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from qbilateral._io import save_figure

    fig, (ax_s, ax_z) = plt.subplots(1, 2, figsize=(9, 4))
    marks = (("k", "+"), ("C0", "x"), ("C3", "o"), ("C2", "s"))
    for c, (color, m) in zip(curves, marks):
        face = "none" if m in "os" else color
        ax_s.plot(c["poles"].real, c["poles"].imag, m, color=color, mfc=face, label=c["label"])
        ax_z.plot(c["zpoles"].real, c["zpoles"].imag, m, color=color, mfc=face)
    ax_s.axvline(0, color="k", lw=0.5)
    ax_s.set_xlim(-1000, 400)  # the cutoff's poles and the shaft modes (faster poles off scale)
    ax_s.set_ylim(-1000, 1000)
    ax_s.set_xlabel("Re s [rad/s]")
    ax_s.set_ylabel("Im s [rad/s]")
    ax_s.set_title("continuous loop (zoom; faster poles off scale)", fontsize=9)
    t = np.linspace(0, np.pi / 2, 200)
    ax_z.plot(np.cos(t), np.sin(t), "k", lw=0.5)
    ax_z.set_xlim(0.8, 1.1)
    ax_z.set_ylim(-0.01, 0.25)
    ax_z.set_aspect("equal")
    ax_z.set_xlabel("Re z")
    ax_z.set_ylabel("Im z")
    ax_z.set_title("sampled loop, Ts = 200 us (zoom near z = 1, upper half)", fontsize=9)
    for ax in (ax_s, ax_z):
        ax.grid(alpha=0.3)
    fig.legend(loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.12, 1, 1))
    save_figure(fig, path, dpi=80)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="directory for the figures [path] (default: a new temporary directory)")
    args = ap.parse_args(argv)
    if args.out is not None:
        try:  # an existing directory or a new name in an existing writable one
            check_output_dir(args.out, "--out")
        except ParameterError as exc:
            print(exc, file=sys.stderr)
            return 2
        os.makedirs(args.out, exist_ok=True)
    out = args.out or tempfile.mkdtemp(prefix="qb_device_resonance_")

    dev = load_device(os.path.join(HERE, "devices", "harmonic_drive_joint.toml"))
    side = dev.master
    w_r = np.sqrt(side.stiffness * (1 / side.inertia + 1 / side.load_inertia))
    w_a = np.sqrt(side.stiffness / side.load_inertia)
    print(f"device: two-inertia sides, resonance {w_r:.1f} rad/s, anti-resonance {w_a:.1f} rad/s "
          f"(paper cutoff wc = {W_REF:.0f} rad/s); shaft compliance 1/k = {1 / side.stiffness:.5f} rad/(N m)")  # fmt: skip

    print("\n1. the paper's MISO controller, designed for the rigid model")
    rigid = design("2ch-miso")
    print(f"  C: {rigid.order} states, C(s) = {rigid.sympy_matrix()[0, 0]}")
    ref = report("rigid design on the rigid plant", rigid, None)
    on_dev = report("rigid design on the two-inertia device", rigid, dev)
    defl = dc_matrix(on_dev["loop"].bilateral)[0][0] - dc_matrix(ref["loop"].bilateral)[0][0]
    print(f"  DC shaft deflection in the contact error per N m of d1: {defl:.5f} rad (-1/k = {-1 / side.stiffness:.5f})")

    print("\n2. the same MISO controller designed for the two-inertia model")
    for_dev = design("2ch-miso", device=dev)
    print(f"  C: {for_dev.order} states (McMillan degree {for_dev.mcmillan_degree}), C(s) = {for_dev.sympy_matrix()[0, 0]}")
    both = report("device design on the two-inertia device", for_dev, dev)
    loop = both["loop"]
    # the MISO loop realizes (Q'/2) [[1, -1], [-1, 1]], not the design Q = [[0, -Q'], [-Q', 0]]
    # (docs/paper-values.md, Closed forms): exactly so on the plant it was designed for
    for label, d, lp in (("device design", for_dev, loop), ("rigid design", rigid, on_dev["loop"])):
        print(f"  {label} on the device: max |Q_real - (Q'/2) [[1, -1], [-1, 1]]| = "
              f"{max_difference(lp.Q_real, miso_closed_form(d.design_q['Q']), W, W_REF):.3g}")  # fmt: skip
    gap = max_difference(loop.u_from_d, loop.Q_real, W, W_REF)
    print(f"  max |u_from_d - Q_real| = {gap:.3g}: the shaft filters the contact torque on its way to the motor")

    print("\n3. the same joint with the encoder on the load")
    dev_load = load_device(os.path.join(HERE, "devices", "harmonic_drive_joint_load_encoder.toml"))
    load_rigid = report("rigid design on the load-encoder device", rigid, dev_load)
    try:
        design("2ch-miso", device=dev_load)
    except ParameterError as exc:
        print(f"  design for it at q_order = 3 is refused: {exc}")
    load_dev = report("device design (q_order = 4) on the load-encoder device", design("2ch-miso", device=dev_load, q_order=4), dev_load)

    bode = os.path.join(out, "device_resonance_bode.png")
    poles = os.path.join(out, "device_resonance_poles.png")
    plot_bode([ref, on_dev, both], bode)
    plot_poles([on_dev, both, load_rigid, load_dev], poles)
    print(f"\nfigures: {bode}, {poles}")
    return 0 if not load_rigid["stable"] and on_dev["stable"] and both["stable"] and load_dev["stable"] else 1


if __name__ == "__main__":
    sys.exit(main())
