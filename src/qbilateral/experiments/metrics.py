"""The paper's evaluation metrics (Tables I and II) and an input-oscillation figure of merit.

From a simulation's logged signals (docs/sim.md), as in the paper's Tables I and II:

- ``theta_e = th_m - th_s`` [rad] (true angles),
- ``tau_e1 = tau'_m + rhat_s``, ``tau_e2 = tau'_s + rhat_m`` [N m], with ``tau'`` the
  feedback torque command (without the friction feed-forward) and ``rhat`` the RFOB
  estimates of the reaction torques,
- ``tau_e = rhat_m + rhat_s`` [N m],

each as RMS and maximum of the absolute value over the run.

Input oscillation (not in the paper, which shows it in Fig. 7): the RMS of the torque
commands ``tau'_m``, ``tau'_s`` after a second-order Butterworth high-pass at
``INPUT_OSCILLATION_CUTOFF_HZ`` = 100 Hz, averaged over both sides [N m].  100 Hz lies
above the operator's motion (a few Hz) and the contact transients' envelope, and below the
Q cutoffs (700 rad/s = 111 Hz and up), so it measures the high-frequency chatter that
quantization noise drives through the controller.

:class:`OnlineMetrics` computes the same figures over a run given in chunks (the
high-pass filter's state carried from chunk to chunk), in memory that does not grow with
the run: equal to :func:`metrics` of the whole log to rounding (tests/sim/test_sim_stream.py).

The high-pass is the Butterworth biquad of ``scipy.signal.butter`` (bilinear transform with
the cutoff prewarped), written here in closed form and run through the C core's state-space
block (:func:`qbilateral.sim.ss_filter`): scipy.signal would cost a simulation 46 MB of
resident memory (it imports scipy.stats, optimize, interpolate, ...) for one filter.  It
equals butter + sosfilt to rounding (tests/unit/test_metrics_highpass.py).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SIGNALS",
    "PAPER_UNITS",
    "INPUT_OSCILLATION_CUTOFF_HZ",
    "error_signals",
    "true_error_signals",
    "metrics",
    "input_oscillation",
    "highpass_biquad",
    "OnlineMetrics",
]

#: Metric names in table order.
SIGNALS = ("theta_e", "tau_e1", "tau_e2", "tau_e")
#: The paper's table units: th_e in 1e-2 rad, torques in 1e-3 N m.
PAPER_UNITS = {"theta_e": 1e-2, "tau_e1": 1e-3, "tau_e2": 1e-3, "tau_e": 1e-3}
INPUT_OSCILLATION_CUTOFF_HZ = 100.0


def error_signals(run: dict) -> dict:
    """The four error signals of Tables I and II (SI units)."""
    return {
        "theta_e": run["th_m"] - run["th_s"],
        "tau_e1": run["tau_fb_m"] + run["rfob_s"],
        "tau_e2": run["tau_fb_s"] + run["rfob_m"],
        "tau_e": run["rfob_m"] + run["rfob_s"],
    }


def highpass_biquad(cutoff_hz: float, dt: float) -> tuple:
    """The second-order Butterworth high-pass at ``cutoff_hz`` [Hz] for samples ``dt`` [s]
    apart, as ``(b, a)`` with ``a[0] = 1``: the bilinear transform of
    ``s^2 / (s^2 + sqrt(2) W s + W^2)``, ``W = (2 / dt) tan(pi cutoff_hz dt)`` prewarped,
    as ``scipy.signal.butter(2, cutoff_hz, "highpass", fs=1/dt)`` designs it.

    Examples
    --------
    >>> b, a = highpass_biquad(100.0, 200e-6)
    >>> float(sum(b))  # no gain at DC
    0.0
    """
    k = 2.0 / dt
    w = k * np.tan(np.pi * cutoff_hz * dt)
    k2, w2, r = k * k, w * w, np.sqrt(2.0) * w * k
    a0 = k2 + r + w2
    b = np.array([k2, -2.0 * k2, k2]) / a0
    a = np.array([1.0, (2.0 * w2 - 2.0 * k2) / a0, (k2 - r + w2) / a0])
    return b, a


def _biquad_state_space(b, a) -> tuple:
    """(A, B, C, D) of the biquad in direct form II transposed: ``v = b0 y + x1``,
    ``x1 <- (b1 - a1 b0) y - a1 x1 + x2``, ``x2 <- (b2 - a2 b0) y - a2 x1``."""
    A = np.array([[-a[1], 1.0], [-a[2], 0.0]])
    B = np.array([[b[1] - a[1] * b[0]], [b[2] - a[2] * b[0]]])
    return A, B, np.array([[1.0, 0.0]]), np.array([[b[0]]])


class _HighPass:
    """The input-oscillation high-pass of one signal, from rest, its state carried from
    call to call (the core's ss block, :func:`qbilateral.sim.ss_filter`)."""

    def __init__(self, cutoff_hz: float, dt: float):
        self.abcd = _biquad_state_space(*highpass_biquad(cutoff_hz, dt))
        self.state = np.zeros(4)  # ss_filter's state (2 n_states): at rest

    def __call__(self, x) -> np.ndarray:
        from ..sim import ss_filter

        x = np.ascontiguousarray(x, dtype=float).reshape(-1, 1)
        return ss_filter(*self.abcd, x, state=self.state)[:, 0]


def input_oscillation(run: dict, ts: float, cutoff_hz: float = INPUT_OSCILLATION_CUTOFF_HZ) -> float:
    """RMS [N m] of the high-passed torque commands, averaged over master and slave."""
    dt = float(run["t"][1] - run["t"][0]) if len(run["t"]) > 1 else ts
    hp = [_HighPass(cutoff_hz, dt)(run[k]) for k in ("tau_fb_m", "tau_fb_s")]
    return float(np.sqrt(np.mean(np.concatenate(hp) ** 2)))


def true_error_signals(run: dict) -> dict:
    """The same errors with the TRUE reaction torques in place of the RFOB estimates (a
    simulation can measure them; the paper's rig could not)."""
    return {
        "theta_e": run["th_m"] - run["th_s"],
        "tau_e1": run["tau_fb_m"] + run["tau_reac_s"],
        "tau_e2": run["tau_fb_s"] + run["tau_reac_m"],
        "tau_e": run["tau_reac_m"] + run["tau_reac_s"],
    }


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.asarray(v) ** 2)))


def metrics(run: dict, ts: float) -> dict:
    """``{"rms": {...}, "max": {...}, "input_oscillation": x, "true_rms": {...},
    "rfob_error_rms": {"m": x, "s": x}}`` in SI units (rad, N m).

    ``rms``/``max`` are the paper's metrics (RFOB estimates); ``true_rms`` uses the true
    reaction torques; ``rfob_error_rms`` is the RMS of ``rhat - tau_reac`` per side, the
    evaluation's own error (encoder quantization through the RFOB)."""
    err = error_signals(run)
    return {
        "rms": {k: _rms(v) for k, v in err.items()},
        "max": {k: float(np.max(np.abs(v))) for k, v in err.items()},
        "input_oscillation": input_oscillation(run, ts),
        "true_rms": {k: _rms(v) for k, v in true_error_signals(run).items()},
        "rfob_error_rms": {side: _rms(run[f"rfob_{side}"] - run[f"tau_reac_{side}"]) for side in ("m", "s")},
    }


class OnlineMetrics:
    """:func:`metrics` accumulated over a run given chunk by chunk, in O(1) memory.

    Feed the logged columns in time order with :meth:`update` (a dict like the result of
    ``qbilateral.sim.simulate``, any number of rows, e.g. the chunks of
    ``qbilateral.sim.iter_chunks``); :meth:`result` gives the dict of :func:`metrics` for
    all rows so far.  Sums of squares and maxima are kept per signal; the input-oscillation
    high-pass (:func:`input_oscillation`: Butterworth, designed at the log's own spacing
    t[1] - t[0] as there, so the first row waits for the second) runs with its state
    carried across chunks.

    Parameters
    ----------
    ts : float
        Controller sample time [s], the filter's spacing when the run has one row only.
    cutoff_hz : float
        The high-pass cutoff [Hz].
    """

    def __init__(self, ts: float, cutoff_hz: float = INPUT_OSCILLATION_CUTOFF_HZ):
        self.ts, self.cutoff_hz = float(ts), float(cutoff_hz)
        self.n = 0
        self.t_first = self.t_last = None
        self._sq = {k: 0.0 for k in SIGNALS}
        self._max = {k: 0.0 for k in SIGNALS}
        self._true_sq = {k: 0.0 for k in SIGNALS}
        self._rfob_sq = {"m": 0.0, "s": 0.0}
        self._hp_sq = 0.0
        self._hp = None
        self._pending = None  # the first row's torque commands until the spacing is known

    def update(self, run: dict) -> None:
        """Add the next rows (columns t, th_m, th_s, tau_fb_*, rfob_*, tau_reac_*)."""
        t = np.asarray(run["t"], dtype=float)
        if t.size == 0:
            return
        if self.t_first is None:
            self.t_first = float(t[0])
        self.t_last = float(t[-1])
        self.n += t.size
        for k, v in error_signals(run).items():
            self._sq[k] += float(np.sum(np.square(v)))
            self._max[k] = max(self._max[k], float(np.max(np.abs(v))))
        for k, v in true_error_signals(run).items():
            self._true_sq[k] += float(np.sum(np.square(v)))
        for side in self._rfob_sq:
            self._rfob_sq[side] += float(np.sum(np.square(run[f"rfob_{side}"] - run[f"tau_reac_{side}"])))
        tau = np.stack([np.asarray(run["tau_fb_m"], dtype=float), np.asarray(run["tau_fb_s"], dtype=float)])
        if self._hp is None:
            if self._pending is not None:  # the second row: now t[1] - t[0] is known
                tau = np.concatenate([self._pending, tau], axis=1)
                dt = float(t[0] - self.t_first)
            elif t.size > 1:
                dt = float(t[1] - t[0])
            else:
                self._pending = tau
                return
            self._pending = None
            self._design(dt)
        self._filter(tau)

    def _design(self, dt: float) -> None:
        self._hp = [_HighPass(self.cutoff_hz, dt) for _ in range(2)]  # per side, from rest

    def _filter(self, tau: np.ndarray) -> None:
        for i in range(2):
            self._hp_sq += float(np.sum(np.square(self._hp[i](tau[i]))))

    def result(self) -> dict:
        """The dict of :func:`metrics` over every row so far (SI units: rad, N m)."""
        if self.n == 0:
            raise ValueError("no rows were given")
        if self._pending is not None:  # a one-row run: the filter at ts, as input_oscillation
            pending, self._pending = self._pending, None
            self._design(self.ts)
            self._filter(pending)
        n = self.n
        return {
            "rms": {k: float(np.sqrt(v / n)) for k, v in self._sq.items()},
            "max": dict(self._max),
            "input_oscillation": float(np.sqrt(self._hp_sq / (2 * n))),
            "true_rms": {k: float(np.sqrt(v / n)) for k, v in self._true_sq.items()},
            "rfob_error_rms": {k: float(np.sqrt(v / n)) for k, v in self._rfob_sq.items()},
        }
