"""Figures of simulated runs: the paper's Fig. 6 / Fig. 7 layout (positions, position
error, forces, force errors), and the torque commands.

Every signal is named as in the run's CSV and in docs/sim.md (``th_m``, ``th_s``,
``tau_fb_m``, ``tau_fb_s``, ``rfob_m``, ``rfob_s``, ``tau_applied_m``, ...), with the
paper's symbol beside it where it helps (u_m for ``tau_fb_m``, d^_m for ``rfob_m``).
Legends sit outside the axes (right of the last column), so they cover no data; the
controller torques are drawn thin and dashed on top of the wide, light RFOB estimates,
which they nearly mirror (u_m ~ -d^_s).  The ``*_figure`` functions return
:class:`matplotlib.figure.Figure` objects made without pyplot; ``plot_*`` write PNGs.
"""

from __future__ import annotations


import numpy as np

from .._io import save_figure
from .metrics import error_signals

__all__ = ["RUN_FIGURE_SIGNALS", "run_figures", "plot_run", "comparison_figure", "plot_comparison"]

#: The logged signals :func:`run_figures` draws (the comparison figures draw the first seven).
RUN_FIGURE_SIGNALS = ("t", "th_m", "th_s", "rfob_m", "rfob_s", "tau_fb_m", "tau_fb_s", "tau_applied_m", "tau_applied_s")

_LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "borderaxespad": 0.0, "fontsize": 7}
# wide and light under the thin dashed commands on top, so both stay visible
_UNDER = {"lw": 2.6, "alpha": 0.45, "zorder": 2}
_OVER = {"lw": 0.9, "ls": "--", "zorder": 3}


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _panels(axes, run, title=None, legend=True):
    """The four panels of the paper's figures on ``axes`` (legends when ``legend``)."""
    t = run["t"]
    err = error_signals(run)
    ax = axes[0]
    ax.plot(t, run["th_m"], color="C0", lw=1.2, label="th_m (master)")
    ax.plot(t, run["th_s"], color="C1", lw=1.2, ls="--", label="th_s (slave)")
    ax.set_ylabel("position [rad]")
    if title:
        ax.set_title(title, fontsize=9)
    ax = axes[1]
    ax.plot(t, err["theta_e"] * 1e3, color="C3", label="th_m - th_s")
    ax.set_ylabel("th_m - th_s [mrad]")
    ax = axes[2]
    ax.plot(t, run["rfob_m"], color="C2", label="rfob_m (d^_m, RFOB)", **_UNDER)
    ax.plot(t, run["rfob_s"], color="C3", label="rfob_s (d^_s, RFOB)", **_UNDER)
    ax.plot(t, run["tau_fb_m"], color="C0", label="tau_fb_m (u_m)", **_OVER)
    ax.plot(t, run["tau_fb_s"], color="C1", label="tau_fb_s (u_s)", **_OVER)
    ax.set_ylabel("torque [N m]")
    ax = axes[3]
    ax.plot(t, err["tau_e1"] * 1e3, color="C0", lw=0.8, label="tau_e1 = tau_fb_m + rfob_s")
    ax.plot(t, err["tau_e2"] * 1e3, color="C1", lw=0.8, label="tau_e2 = tau_fb_s + rfob_m")
    ax.plot(t, err["tau_e"] * 1e3, color="C2", lw=0.8, label="tau_e = rfob_m + rfob_s")
    ax.set_ylabel("force error [mN m]")
    ax.set_xlabel("time [s]")
    for a in axes:
        a.grid(alpha=0.3)
        if legend:
            a.legend(**_LEGEND)


def _response_figure(run: dict, title: str):
    """The Fig. 6 layout of one run."""
    response = _figure((8.5, 9))
    _panels(response.subplots(4, 1, sharex=True), run, title)
    return response


def _torques_figure(run: dict, title: str):
    """Per side, the controller torque ``tau_fb`` over the applied drive torque."""
    torques = _figure((8.5, 5))
    axes = torques.subplots(2, 1, sharex=True)
    t = run["t"]
    for ax, side in zip(axes, ("m", "s")):
        ax.plot(t, run[f"tau_applied_{side}"], color="C1", label=f"tau_applied_{side} (after delay, saturation, lag)", **_UNDER)
        ax.plot(t, run[f"tau_fb_{side}"], color="C0", label=f"tau_fb_{side} (controller, u_{side})", **_OVER)
        ax.set_ylabel("torque [N m]")
        ax.legend(**_LEGEND)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    torques.suptitle(f"{title}: torque commands", fontsize=9)
    return torques


_RUN_FIGURES = (("response", _response_figure), ("torques", _torques_figure))


def run_figures(run: dict, title: str) -> tuple:
    """``(response, torques)`` figures of one run: the Fig. 6 layout, and per side the
    controller torque ``tau_fb`` over the applied drive torque ``tau_applied``."""
    return tuple(make(run, title) for _, make in _RUN_FIGURES)


def plot_run(run: dict, path_prefix: str, title: str) -> list[str]:
    """Write ``<prefix>_response.png`` (Fig. 6 layout) and ``<prefix>_torques.png``.

    One figure at a time, each gone before the next is drawn: a figure of 20 000-row
    traces takes ~40 MB while it renders, and a long simulation's peak memory is set here."""
    import gc

    paths = []
    for name, make in _RUN_FIGURES:
        fig = make(run, title)
        paths.append(f"{path_prefix}_{name}.png")
        save_figure(fig, paths[-1])
        fig.clear()
        del fig
        gc.collect()  # matplotlib's artists hold reference cycles
    return paths


def comparison_figure(runs: dict, title: str):
    """One column per method (``{label: run}``), the four panels of the paper's figures,
    the same y-limits along each row and the legends right of the last column."""
    n = len(runs)
    fig = _figure((3.4 * n + 2.6, 9))
    axes = np.asarray(fig.subplots(4, n, sharex=True, squeeze=False))
    for j, (label, run) in enumerate(runs.items()):
        _panels(axes[:, j], run, label, legend=j == n - 1)
    # same y-limits per row, so the columns compare at a glance
    for i in range(4):
        lo = min(a.get_ylim()[0] for a in axes[i])
        hi = max(a.get_ylim()[1] for a in axes[i])
        for a in axes[i]:
            a.set_ylim(lo, hi)
    fig.suptitle(title)
    return fig


def plot_comparison(runs: dict, path: str, title: str) -> str:
    """Write :func:`comparison_figure` to ``path`` (PNG); returns ``path``."""
    save_figure(comparison_figure(runs, title), path)
    return path
