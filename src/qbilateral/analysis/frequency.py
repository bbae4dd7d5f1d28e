"""Frequency responses of exact closed-loop maps, as data and as matplotlib figures.

Each ``*_figure`` function returns a :class:`matplotlib.figure.Figure` (made without pyplot,
so nothing global is left open); each ``plot_*`` writes one as PNG.  Frequencies are
angular [rad/s] throughout, magnitudes in dB, phases in degrees.
"""

from __future__ import annotations


import numpy as np

from .._io import save_figure
from ..design import _rational as R
from ..design._qs import RationalMatrix

__all__ = [
    "frequency_grid",
    "frequency_response",
    "max_difference",
    "bode_figure",
    "plot_map",
    "q_comparison_figure",
    "plot_q_comparison",
    "poles_figure",
    "plot_poles",
    "robustness_figure",
    "plot_robustness",
]


def frequency_grid(w_ref: float, decades_below: float = 3.0, decades_above: float = 2.0, points: int = 400) -> np.ndarray:
    """Log-spaced angular frequencies [rad/s] around ``w_ref``."""
    return np.logspace(np.log10(w_ref) - decades_below, np.log10(w_ref) + decades_above, points)


def frequency_response(M: RationalMatrix, omega, scale: float | None = None) -> np.ndarray:
    """Complex response ``M(j omega)``, shape ``(rows, cols, len(omega))``."""
    omega = np.asarray(omega, dtype=float)
    rows = M.to_list()
    out = np.empty((len(rows), len(rows[0]), omega.size), dtype=complex)
    for i, row in enumerate(rows):
        for j, e in enumerate(row):
            out[i, j] = R.evaluate(e, 1j * omega, scale)
    return out


def max_difference(A: RationalMatrix, B: RationalMatrix, omega, scale: float | None = None) -> float:
    """Largest ``|A_ij(j w) - B_ij(j w)|`` over elements and the grid (and w = 0 when finite).

    Exactly zero when A and B are identical rational matrices.
    """
    D = A - B
    if all(e == R.FIELD(0) for row in D.to_list() for e in row):
        return 0.0
    vals = np.abs(frequency_response(D, omega, scale))
    best = float(np.max(vals))
    dc = [abs(R.dc_value(e)) for row in D.to_list() for e in row]
    finite = [v for v in dc if np.isfinite(v)]
    return max([best] + finite)


def _mag_db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-300))


def _phase_deg(x) -> np.ndarray:
    """Unwrapped phase [deg], shifted by a multiple of 360 so that it starts in (-180, 180]."""
    ph = np.unwrap(np.angle(x))
    ph -= 2 * np.pi * np.ceil((ph[0] - np.pi) / (2 * np.pi))
    return np.degrees(ph)


def _is_zero(e) -> bool:
    return e == R.FIELD(0)


def _new_figure(figsize):
    """A pyplot-free Figure (no global state, nothing to close) with constrained layout,
    which leaves room for legends placed ``outside`` the axes."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _bode_axes(fig, n_rows: int):
    """``n_rows`` x 2 axes (magnitude | phase), one shared log frequency axis."""
    axes = fig.subplots(n_rows, 2, sharex=True, squeeze=False)
    for ax in axes.ravel():
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("angular frequency [rad/s]")
    return axes


def _bode_pair(ax_mag, ax_ph, w, resp, **style):
    """One response on a magnitude [dB] and a phase [deg] axis; returns the magnitude line."""
    (line,) = ax_mag.semilogx(w, _mag_db(resp), **style)
    ax_ph.semilogx(w, _phase_deg(resp), **style)
    return line


def _set_phase_ticks(ax):
    from matplotlib.ticker import MultipleLocator

    lo, hi = ax.get_ylim()
    ax.yaxis.set_major_locator(MultipleLocator(90 if hi - lo <= 720 else 180))


def bode_figure(M: RationalMatrix, row_names, col_names, title: str, w_ref: float):
    """Bode magnitude [dB] and phase [deg] of every element of a map: one row of panels per
    output, one line per input (alternately solid and dashed), a shared legend below the
    panels (it covers no data).

    Elements that are exactly zero are not drawn (their magnitude is -inf dB); the legend
    names them.  Returns the :class:`matplotlib.figure.Figure`.
    """
    w = frequency_grid(w_ref)
    resp = frequency_response(M, w, w_ref)
    rows = M.to_list()
    fig = _new_figure((10, 2.3 * len(row_names) + 0.9))
    axes = _bode_axes(fig, len(row_names))
    handles, labels = {}, {}
    for i, name in enumerate(row_names):
        ax_m, ax_p = axes[i]
        for j, col in enumerate(col_names):
            if _is_zero(rows[i][j]):
                continue
            # alternate solid/dashed: maps with equal magnitudes (from d1 and d2) stay visible
            handles[j] = _bode_pair(ax_m, ax_p, w, resp[i, j], color=f"C{j}", ls="-" if j % 2 == 0 else "--")
        ax_m.set_ylabel(f"|{name}| [dB]")
        ax_p.set_ylabel(f"phase {name} [deg]")
        _set_phase_ticks(ax_p)
    for j, col in enumerate(col_names):
        zero_rows = [row_names[i] for i in range(len(rows)) if _is_zero(rows[i][j])]
        labels[j] = f"from {col}" + (f" (0 to {', '.join(zero_rows)})" if zero_rows else "")
    keys = sorted(handles)
    fig.legend([handles[k] for k in keys], [labels[k] for k in keys], loc="outside lower center", ncol=min(len(keys), 4), fontsize=8)
    fig.suptitle(title)
    return fig


def plot_map(M: RationalMatrix, row_names, col_names, title: str, path: str, w_ref: float) -> str:
    """Write :func:`bode_figure` of a map to ``path`` (PNG); returns ``path``."""
    save_figure(bode_figure(M, row_names, col_names, title, w_ref), path)
    return path


def q_comparison_figure(design_q: RationalMatrix, realized_q: RationalMatrix, title: str, w_ref: float):
    """Design Q (the reference, solid) and realized Q (dashed), element by element:
    for each element ``Q[ij]`` a magnitude [dB] and a phase [deg] panel."""
    w = frequency_grid(w_ref)
    d = frequency_response(design_q, w, w_ref)
    r = frequency_response(realized_q, w, w_ref)
    dz, rz = design_q.to_list(), realized_q.to_list()
    n, m = d.shape[0], d.shape[1]
    fig = _new_figure((10, 1.9 * n * m + 0.9))
    axes = _bode_axes(fig, n * m)
    h = {}
    for i in range(n):
        for j in range(m):
            ax_m, ax_p = axes[i * m + j]
            if not _is_zero(dz[i][j]):
                h["d"] = _bode_pair(ax_m, ax_p, w, d[i, j], color="C0", lw=2.2, alpha=0.6)
            if not _is_zero(rz[i][j]):
                h["r"] = _bode_pair(ax_m, ax_p, w, r[i, j], color="C1", ls="--")
            ax_m.set_ylabel(f"|Q{i + 1}{j + 1}| [dB]")
            ax_p.set_ylabel(f"phase Q{i + 1}{j + 1} [deg]")
            lo, hi = ax_m.get_ylim()
            ax_m.set_ylim(max(lo, -100), min(max(hi, 10), 60))
            _set_phase_ticks(ax_p)
            zero = [name for name, z in (("design", dz), ("realized", rz)) if _is_zero(z[i][j])]
            if zero:
                ax_m.text(0.02, 0.04, f"{' and '.join(zero)} Q{i + 1}{j + 1} = 0 (not drawn)", transform=ax_m.transAxes, fontsize=7)
    names = {"d": "design Q (reference)", "r": "realized Q (implemented C, true plant)"}
    keys = [k for k in names if k in h]
    fig.legend([h[k] for k in keys], [names[k] for k in keys], loc="outside lower center", ncol=2, fontsize=8)
    fig.suptitle(title)
    return fig


def plot_q_comparison(design_q: RationalMatrix, realized_q: RationalMatrix, title: str, path: str, w_ref: float) -> str:
    """Write :func:`q_comparison_figure` to ``path`` (PNG); returns ``path``."""
    save_figure(q_comparison_figure(design_q, realized_q, title, w_ref), path)
    return path


def _z_zoom_halfwidth(zpoles) -> float:
    """Half-width of the window around z = 1: twice the distance of the nearest pole that
    is not at z = 1 itself (so the poles at 1 and the slowest ones both show), within
    [1e-5, 0.3]; 1e-3 when every pole is at z = 1 or none is near."""
    dist = np.abs(np.asarray(zpoles) - 1.0)
    off = dist[(dist > 1e-9) & (dist < 0.3)]
    return float(np.clip(2.0 * off.min(), 1e-5, 0.3)) if off.size else 1e-3


def poles_figure(poles, zpoles, title: str):
    """Continuous poles (s-plane [rad/s]) and, when ``zpoles`` is given, the sampled loop's
    poles (z-plane with the unit circle) and a panel zoomed on z = 1, where the slow poles
    and the poles of free motion sit."""
    poles = np.asarray(poles)
    n = 3 if zpoles is not None else 1
    fig = _new_figure((4.2 * n, 4.2))
    axes = fig.subplots(1, n, squeeze=False)[0]
    ax = axes[0]
    ax.plot(poles.real, poles.imag, "x", color="C0", label="closed-loop poles")
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("Re s [rad/s]")
    ax.set_ylabel("Im s [rad/s]")
    ax.set_title("continuous interconnection", fontsize=9)
    ax.grid(alpha=0.3)
    if zpoles is not None:
        zpoles = np.asarray(zpoles)
        t = np.linspace(0, 2 * np.pi, 721)
        ax = axes[1]
        ax.plot(np.cos(t), np.sin(t), "k", lw=0.6)
        ax.plot(zpoles.real, zpoles.imag, "x", color="C0")
        ax.set_aspect("equal")
        ax.set_xlim(-1.15, 1.15)
        ax.set_ylim(-1.15, 1.15)
        ax.set_title("sampled loop (unit circle)", fontsize=9)
        hw = _z_zoom_halfwidth(zpoles)
        ax.add_patch(_rect(1 - hw, -hw, 2 * hw, 2 * hw))
        ax = axes[2]
        a = np.linspace(-4 * hw, 4 * hw, 401)
        ax.plot(np.cos(a), np.sin(a), "k", lw=0.6)
        ax.plot(zpoles.real, zpoles.imag, "x", color="C0")
        ax.plot([1], [0], "+", color="C3", ms=12, label="z = 1")
        ax.set_xlim(1 - hw, 1 + hw)
        ax.set_ylim(-hw, hw)
        ax.set_aspect("equal")
        ax.set_title(f"zoom on z = 1 (half-width {hw:.2g})", fontsize=9)
        ax.ticklabel_format(useOffset=False)
        for ax in axes[1:]:
            ax.set_xlabel("Re z")
            ax.set_ylabel("Im z")
            ax.grid(alpha=0.3)
    fig.suptitle(title)
    return fig


def _rect(x, y, wdt, hgt):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), wdt, hgt, fill=False, ec="C3", lw=0.8)


def plot_poles(poles, zpoles, title: str, path: str) -> str:
    """Write :func:`poles_figure` to ``path`` (PNG); returns ``path``."""
    save_figure(poles_figure(poles, zpoles, title), path)
    return path


def robustness_figure(grid: dict, title: str):
    """Largest real part [rad/s] of the non-origin poles over the J/B error grid: one cell
    per grid point, ticks at the cell centres (the errors computed), a colour bar, and each
    cell marked stable ("ok") or "UNSTABLE"."""
    je, be = np.array(grid["j_errors"]) * 100, np.array(grid["b_errors"]) * 100
    val = np.array(grid["max_real_other"], dtype=float)
    fig = _new_figure((7, 5))
    ax = fig.subplots()
    # cells indexed 0..n-1 (the error grid need not be evenly spaced), labelled with the errors
    im = ax.pcolormesh(np.arange(len(be)), np.arange(len(je)), val, shading="nearest", cmap="viridis")
    lo, hi = np.nanmin(val), np.nanmax(val)
    for i in range(len(je)):
        for j in range(len(be)):
            dark = hi == lo or (val[i, j] - lo) / (hi - lo) < 0.6
            ax.text(j, i, "ok" if grid["stable"][i][j] else "UNSTABLE", ha="center", va="center", fontsize=6, color="w" if dark else "k")
    ax.set_xticks(np.arange(len(be)), [f"{v:+.0f}" for v in be])
    ax.set_yticks(np.arange(len(je)), [f"{v:+.0f}" for v in je])
    fig.colorbar(im, ax=ax, label="max Re(pole) other than s = 0 [rad/s]")
    ax.set_xlabel("B error (true B / nominal B - 1) [%]")
    ax.set_ylabel("J error (true J / nominal J - 1) [%]")
    ax.set_title(title)
    return fig


def plot_robustness(grid: dict, title: str, path: str) -> str:
    """Write :func:`robustness_figure` to ``path`` (PNG); returns ``path``."""
    save_figure(robustness_figure(grid, title), path)
    return path
