"""Run scenarios in the C core: :func:`simulate`, :func:`simulate_batch`, :func:`ss_filter`,
and in bounded memory :func:`iter_chunks`, :func:`simulate_stream`, :func:`simulate_metrics`.

A whole run is ONE foreign call (``qb_sim_run``), a chunked run one ``qb_sim_run_chunk`` per
chunk on a carried-over core state: this module only translates a
:class:`~qbilateral.sim.config.ScenarioConfig` and a designed controller into the core's
parameter structure, allocates the workspace and the output (numpy), and wraps the logged
columns as arrays.  The models are documented in docs/sim.md and the C headers.
"""

from __future__ import annotations

import ctypes
import functools
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .._errors import MEMORY_BUDGET_BYTES, ParameterError
from . import _native as N
from .config import LOG_SIGNAL_NAMES, RotorConfig, ScenarioConfig, _signal_names

__all__ = ["simulate", "simulate_batch", "iter_chunks", "simulate_stream", "simulate_metrics", "DEFAULT_CHUNK_ROWS", "run_stats", "design_for", "build_params", "ss_filter", "SimulationDiverged"]


_FRICTION_MODELS = N.FRICTION  # QB_FRICTION_* (rotor.h), checked against the core at load


class SimulationDiverged(RuntimeError):
    """A state became non-finite; ``partial`` holds the rows logged before that."""

    def __init__(self, t: float, partial: dict):
        self.t = t
        self.partial = partial
        super().__init__(f"the simulation diverged (a state became non-finite) after t = {t:g} s")


def _as_config(config) -> ScenarioConfig:
    if isinstance(config, ScenarioConfig):
        return config
    if isinstance(config, dict):
        return ScenarioConfig.from_dict(config)
    raise ParameterError("config", type(config).__name__, "a ScenarioConfig or a dict")


def design_for(config):
    """The controller a scenario names: ``qbilateral.design(preset, ts=timing.ts,
    realization=controller.realization, device=controller.device, **overrides)``, with
    design errors renamed to the scenario's keys (``controller.w2``, ``timing.ts``).

    Designs are cached by those parameters (and the device file's text), so that
    :func:`simulate` of many scenarios that differ in their plant, environment or seed
    designs once; the cached :class:`~qbilateral.design.ControllerDesign` is shared, so
    treat it as read-only."""
    config = _as_config(config)
    c = config.controller
    device_text = None
    if c.device is not None:
        from .._io import read_input_file

        device_text = read_input_file(c.device, "controller.device")
    # the overrides are scalars (numbers, names: checked by ControllerConfig), so hashable
    return _design_cached(c.preset, config.timing.ts, c.realization, tuple(sorted(c.overrides.items())), c.device, device_text)


@functools.lru_cache(maxsize=32)
def _design_cached(preset, ts, realization, overrides, device_path, device_text):
    from ..design import design

    device = None
    if device_path is not None:  # device_text is in the key: an edited file designs anew
        from ..device import load_device

        device = load_device(device_path, "controller.device")
    try:
        return design(preset, ts=ts, realization=realization, device=device, **dict(overrides))
    except ParameterError as exc:
        raise as_scenario_error(exc) from None


def as_scenario_error(exc: ParameterError) -> ParameterError:
    """A design's ParameterError named by the scenario key that set the value: ``ts`` ->
    ``timing.ts``, a design parameter ``w2`` -> ``controller.w2``; names that already are
    scenario keys (``plant.slave.accelerometer_at``, ``controller.device``) stay."""
    own = exc.name.startswith(("plant.", "controller."))
    name = "timing.ts" if exc.name == "ts" else exc.name if own else f"controller.{exc.name}"
    return ParameterError(name, exc.value, exc.valid)


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=float))


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def _controller_arrays(design, ts: float):
    """(A, B, -C, -D, L) of the design's discrete controller, row-major float64."""
    from ..analysis import selector

    sysd = getattr(design, "discrete", None)
    if sysd is None:
        raise ParameterError("design", getattr(design, "preset", design), "a design with a discretization (give ts)")
    dt = float(sysd.dt)
    if not math.isclose(dt, ts, rel_tol=1e-12, abs_tol=0.0):
        raise ParameterError("timing.ts", ts, f"the design's sample time ({dt:g} s)")
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (sysd.A, sysd.B, sysd.C, sysd.D))
    L = _f64(selector(design.inputs))
    n, m = A.shape[0] if A.size else 0, L.shape[0]
    if D.shape != (2, m) or (n and (B.shape != (n, m) or C.shape != (2, n))):
        raise ParameterError("design", getattr(design, "preset", "?"), f"a 2 x {m} controller for inputs {design.inputs}")
    if n == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, m)), np.zeros((2, 0))
    # u = -C y: the core's ss block applies no sign (N.applied_output_matrices, the one place)
    Cn, Dn = N.applied_output_matrices(C, D)
    return _f64(A), _f64(B), Cn, Dn, L, n, m


def _nominal(design, config):
    """J_n, B_n of each side for the evaluation RFOB: the design's nominal plant."""
    out = []
    for side, (jk, bk) in (("master", ("Jm", "Bm")), ("slave", ("Js", "Bs"))):
        act = getattr(design, side, None)
        if act is not None:
            out.append((float(act.inertia), float(act.damping)))
        elif jk in getattr(design, "parameters", {}):
            out.append((float(design.parameters[jk]), float(design.parameters[bk])))
        else:  # a hand-made controller: the true plant is the best nominal there is
            r = getattr(config.plant, side)
            default = RotorConfig()  # an lti side has no named inertia: the paper's rotor
            out.append((getattr(r, "inertia", default.inertia), getattr(r, "damping", default.damping)))
    return out


def _fill_plant(p, i: int, side) -> None:
    """Side i's plant block (plant.h) and its rotor fields for a non-rigid device side.

    The block gets the side's float state space (docs/device-schema.md ports), its initial
    state (a two-inertia side: both inertias at theta0, omega0, shaft untwisted; an lti
    side: x = 0) and its Coulomb friction on the motor speed (two-inertia: state 1; an lti
    side has none).  The rotor fields only carry what the sampled part reads: the
    feed-forward's v_c (coulomb_velocity; an lti side: the default) and a valid J."""
    A, B, C, D = side.state_space()
    n = A.shape[0]
    blk = p.plant[i]
    blk.n = n
    for dst, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        flat = np.ascontiguousarray(M, dtype=float).ravel()
        arr = getattr(blk, dst)
        for j, v in enumerate(flat):
            arr[j] = v
    default = RotorConfig()
    vc = getattr(side, "coulomb_velocity", default.coulomb_velocity)
    blk.coulomb = getattr(side, "coulomb", 0.0)
    blk.coulomb_velocity = vc
    blk.friction_model = _FRICTION_MODELS[getattr(side, "friction_model", "tanh")]
    blk.friction_row = 1 if side.model == "two-inertia" else -1
    if side.model == "two-inertia":
        th0, om0 = side.theta0, side.omega0
        for j, v in enumerate((th0, om0, th0, om0)):
            blk.x0[j] = v
    r = p.rotor[i]
    r.inertia, r.damping = getattr(side, "inertia", default.inertia), getattr(side, "damping", default.damping)
    r.coulomb, r.coulomb_velocity, r.friction_model = blk.coulomb, vc, blk.friction_model
    p.theta0[i] = blk.x0[0]
    p.omega0[i] = blk.x0[1] if n > 1 else 0.0


def _fill_signal(sig: N.SignalParams, kind: str, keep: list, **v):
    sig.type = N.SIGNAL[kind]
    if kind == "sines":
        amps = v["amplitudes"]
        sig.n_sines = len(amps)
        for i, a in enumerate(amps):
            sig.amplitude[i] = a
            sig.omega[i] = 2.0 * math.pi * v["frequencies"][i]
            sig.phase[i] = v["phases"][i] if v.get("phases") else 0.0
        sig.offset = v.get("offset", 0.0)
    elif kind == "press":
        sig.x0, sig.x1 = v["theta_start"], v["theta_press"]
        sig.t_approach, sig.t_hold = v["approach_time"], v["hold_time"]
        sig.t_release, sig.t_rest = v["release_time"], v["rest_time"]
    elif kind == "series":
        t, x = _f64(v["time"]), _f64(v["torque"])
        keep += [t, x]
        sig.series_t, sig.series_x, sig.series_n = _ptr(t), _ptr(x), len(t)


def build_params(config, design) -> tuple:
    """The core's parameter structure for a scenario and a controller.

    Returns ``(params, keep)``: ``keep`` holds the arrays the structure points into and
    must stay alive while the structure is used.
    """
    c = _as_config(config)
    p = N.SimParams()
    keep: list = []
    t = c.timing
    p.ts, p.n_samples, p.substeps = t.ts, t.n_samples, t.substeps
    p.integrator, p.log_every = N.INTEGRATOR[t.integrator], t.log_every
    p.rtol, p.atol = t.rtol, t.atol
    for i, r in enumerate((c.plant.master, c.plant.slave)):
        if not isinstance(r, RotorConfig):  # another device model: its plant block
            _fill_plant(p, i, r)
            continue
        p.rotor[i].inertia, p.rotor[i].damping = r.inertia, r.damping
        p.rotor[i].coulomb, p.rotor[i].coulomb_velocity = r.coulomb, r.coulomb_velocity
        p.rotor[i].friction_model = _FRICTION_MODELS[r.friction_model]
        p.theta0[i], p.omega0[i] = r.theta0, r.omega0
    a = c.actuator
    p.actuator.delay_samples = a.delay_samples
    p.actuator.lag_cutoff = 2.0 * math.pi * a.lag_cutoff_hz
    p.actuator.torque_limit = a.torque_limit
    p.encoder.q = 2.0 * math.pi / c.encoder.counts_per_rev
    ac = c.accelerometer
    for name in ("radius", "noise_density_g", "bias_g", "bias_drift_g", "bandwidth_hz", "range_g", "phi0"):
        setattr(p.accel, name, getattr(ac, name))
    p.accel.adc_bits, p.accel.gravity, p.accel.absent = ac.adc_bits, int(ac.gravity), int(not ac.enabled)
    p.ff_coulomb, p.pd_cutoff = c.feedforward.coulomb, c.feedforward.pseudo_derivative_cutoff
    p.ff_model = _FRICTION_MODELS[c.feedforward.friction_model]
    op = c.operator
    p.op.inertia = op.inertia
    if op.model == "impedance":
        p.op.stiffness, p.op.damping = op.stiffness, op.damping
        p.op.damping_intended = 1.0 if op.damping_to == "intended" else 0.0
        mo = op.motion
        if mo.type == "sine":
            _fill_signal(p.op.motion, "sines", keep, amplitudes=(mo.amplitude,), frequencies=(mo.frequency,), offset=mo.offset)
        else:
            _fill_signal(p.op.motion, "press", keep, **{k: getattr(mo, k) for k in (
                "theta_start", "theta_press", "approach_time", "hold_time", "release_time", "rest_time")})  # fmt: skip
        _fill_signal(p.op.torque, "zero", keep)
    else:
        p.op.stiffness = p.op.damping = p.op.damping_intended = 0.0
        _fill_signal(p.op.motion, "zero", keep)
        tq = op.torque
        if tq.type == "sines":
            _fill_signal(p.op.torque, "sines", keep, amplitudes=tq.amplitudes, frequencies=tq.frequencies, phases=tq.phases)
        else:
            _fill_signal(p.op.torque, "series", keep, time=tq.time, torque=tq.torque)
    e = c.environment
    p.env.type, p.env.no_pull = N.ENV[e.type], int(e.no_pull)
    p.env.position, p.env.stiffness, p.env.damping, p.env.exponent = e.position, e.stiffness, e.damping, e.exponent
    p.link.delay_samples, p.link.loss_probability = c.link.delay_samples, c.link.loss_probability
    p.rfob_cutoff = c.evaluation.rfob_cutoff
    for i, (jn, bn) in enumerate(_nominal(design, c)):
        p.nominal_inertia[i], p.nominal_damping[i] = jn, bn
    A, B, Cn, Dn, L, n, m = _controller_arrays(design, t.ts)
    if not ac.enabled and np.any(L.reshape(m, 4)[:, :2] != 0.0):
        raise ParameterError("accelerometer.enabled", False, f"true: the controller reads the accelerometers (inputs {list(design.inputs)})")
    keep += [A, B, Cn, Dn, L]
    p.ctrl.n_states, p.ctrl.n_in = n, m
    p.ctrl.A, p.ctrl.B, p.ctrl.C, p.ctrl.D, p.ctrl.L = (_ptr(x) for x in (A, B, Cn, Dn, L))
    p.seed = c.noise.seed
    return p, keep


#: The signals the evaluation metrics read (qbilateral.experiments.metrics: error_signals,
#: true_error_signals, input_oscillation and OnlineMetrics): what :func:`simulate_metrics`
#: asks the core to log.
METRIC_SIGNALS = ("t", "th_m", "th_s", "tau_fb_m", "tau_fb_s", "rfob_m", "rfob_s", "tau_reac_m", "tau_reac_s")


def _log_request(cfg: ScenarioConfig, signals, default_all: bool) -> tuple:
    """(names to return, in the caller's order; the core's log_mask; the logged names in the
    core's column order).  ``signals`` None: every signal when ``default_all`` or the
    scenario chooses none, else the scenario's ``[log]`` columns (t and log.signals)."""
    if signals is None:
        names = LOG_SIGNAL_NAMES if default_all or not cfg.log.signals else cfg.log.columns
    else:  # the scenario's own check of [log] signals, named by this argument
        names = _signal_names("signals", signals)
        if not names:
            raise ParameterError("signals", list(signals), "a non-empty list of signal names (" + ", ".join(LOG_SIGNAL_NAMES) + ")")
    index = {n: i for i, n in enumerate(N.signal_names())}
    mask = 0
    for n in names:
        mask |= 1 << index[n]
    core_order = tuple(n for n in N.signal_names() if mask >> index[n] & 1)
    return tuple(names), mask, core_order


def _output_array(n_cols: int, rows: int) -> np.ndarray:
    """The core's output buffer: n_cols logged signals x rows (signal-major), uninitialized."""
    return np.empty((n_cols, rows))


class RunLog(dict):
    """The logged columns of a run (a dict of str -> numpy.ndarray).  Asking for a known
    signal that was not logged raises a KeyError that says so (and how to log it)."""

    def __missing__(self, key):
        if key in LOG_SIGNAL_NAMES:
            raise KeyError(
                f"{key!r}: a signal this run did not log (logged: {', '.join(self)}); "
                f"add it to [log] signals, or pass signals=[...] to simulate()"
            )
        raise KeyError(key)


def _columns(out: np.ndarray, rows: int, logged: tuple, names: tuple) -> dict:
    """The columns ``names`` of an output buffer whose rows are the signals ``logged``."""
    col = {n: i for i, n in enumerate(logged)}
    res = RunLog((name, out[col[name], :rows]) for name in names)
    if "contact" in res:
        res["contact"] = res["contact"] > 0.5
    return res


def simulate(config, design=None, *, signals=None) -> dict:
    """Run one scenario in the C core.

    Parameters
    ----------
    config : ScenarioConfig or dict
        The scenario (a dict is validated with :meth:`ScenarioConfig.from_dict`).
    design : ControllerDesign, optional
        The controller (anything with ``discrete`` (A, B, C, D, dt) and ``inputs``); default
        :func:`design_for` ``(config)``.  Applied as u = -C y with y = selector(inputs) z.
    signals : sequence of str, optional
        The signals to log and return (names in docs/sim.md).  Default: the scenario's
        ``[log] signals`` with ``t`` (``log.columns``), or every signal when it chooses
        none.  The core logs only these (memory and time of ``len(signals)`` columns);
        their values are those of a run logging every signal, bit for bit.

    Returns
    -------
    dict of str -> numpy.ndarray
        The logged signals in the order asked, one row per ``log_every`` controller
        periods at t = k ts (k = log_every, 2 log_every, ..., n_samples); ``contact`` is bool.
    """
    return _run(config, design, None, signals)


def run_stats(config, design=None, *, signals=None) -> tuple:
    """:func:`simulate` plus the core's step counters (for tests and benchmarks).

    Returns
    -------
    (dict, dict)
        The logged signals (``signals`` as in :func:`simulate`), and ``{"general": (m, s), "steps": (m, s), "rejected": (m, s),
        "events": (m, s), "accelerated": (m, s), "bounded": (m, s), "exact_events": (m, s)}``: RK4 sub-steps of the
        stage-by-stage path, and for
        ``timing.integrator = "adaptive"`` the steps tried (Dormand-Prince's and the exact
        accelerator's: a period or a check interval by its maps is one step), rejected and
        the events located (wall crossings, no-pull force zeros, friction region changes,
        and the joins of the operator's input that were made step ends), and the sample
        periods its exact accelerator took whole (a linear held mode certified not to
        change; no Dormand-Prince step), how many of those its excursion bound
        certified alone (no check points), and how many of the events the accelerator
        located on the exact solution (no Dormand-Prince step), master and slave.
    """
    stats = (ctypes.c_int64 * N.N_STATS)()
    res = _run(config, design, stats, signals)
    return res, stats_dict(list(stats))


#: The names of qb_sim_run_stats' counters (sim.h), each a (master, slave) pair, in order.
RUN_STAT_NAMES = ("general", "steps", "rejected", "events", "accelerated", "bounded", "exact_events")


def stats_dict(v) -> dict:
    """qb_sim_run_stats' counters ``v`` (N_STATS integers) by name: {name: (master, slave)}."""
    return {k: (v[2 * j], v[2 * j + 1]) for j, k in enumerate(RUN_STAT_NAMES)}


def _prepare(config, design, signals=None, default_all=False):
    """(config, library, params, keep, workspace length, rows, (names, logged)) of a run,
    checked; names: the columns to return, logged: the core's columns (_log_request)."""
    cfg = _as_config(config)
    names, mask, logged = _log_request(cfg, signals, default_all)
    if design is None:
        design = design_for(cfg)
    L = N.lib()
    p, keep = build_params(cfg, design)
    p.log_mask = mask
    wlen = L.qb_sim_workspace_len(ctypes.byref(p))
    if wlen < 0:  # every value was range-checked (config.py), so this is a bug, not bad input
        raise RuntimeError(
            f"internal error: the C core refused parameters that passed the scenario checks (code {wlen}); please report it"
        )
    rows = int(L.qb_sim_n_rows(ctypes.byref(p)))
    if int(L.qb_sim_n_logged(ctypes.byref(p))) != len(logged):  # the mask and the names agree
        raise RuntimeError("internal error: the C core logs other columns than asked; please report it")
    return cfg, L, p, keep, int(wlen), rows, (names, logged)


def _check_rc(rc, cfg, res):
    """Raise for a core return code other than QB_OK; ``res``: the rows logged before."""
    if rc == N.QB_ESTEPS:  # a plant too stiff for the explicit pair, or rtol too tight
        t = float(res["t"][-1]) if len(res["t"]) else 0.0
        raise ParameterError(
            "timing.rtol", cfg.timing.rtol,
            f"a looser tolerance, or a less stiff plant: the adaptive integrator needed more than "
            f"{N.ODE_MAX_STEPS} steps in one sample period after t = {t:g} s",
        )
    if rc == N.QB_EDIVERGED:
        raise SimulationDiverged(float(res["t"][-1]) if len(res["t"]) else 0.0, res)
    if rc != N.QB_OK:
        raise RuntimeError(f"the C core failed with code {rc}")


def _run(config, design, stats, signals=None):
    cfg, L, p, keep, wlen, rows, (names, logged) = _prepare(config, design, signals)
    n_sig = len(logged)
    need = (wlen + n_sig * max(rows, 1)) * 8
    if need > MEMORY_BUDGET_BYTES:  # before allocating anything
        raise ParameterError(
            "timing.log_every",
            cfg.timing.log_every,
            f"a value giving a run within the memory budget of {MEMORY_BUDGET_BYTES / 2**30:g} GiB "
            f"(workspace {wlen} doubles + {rows} rows x {n_sig} signals = {need / 2**30:.3g} GiB)",
        )
    work = np.zeros(max(wlen, 1))
    out = _output_array(n_sig, max(rows, 1))
    done = ctypes.c_int64(0)
    rc = L.qb_sim_run_stats(ctypes.byref(p), _ptr(work), wlen, _ptr(out), rows, ctypes.byref(done), stats)
    del keep  # the call has returned: the pointed-to arrays may go
    res = _columns(out[:, :rows] if rows else out[:, :0], int(done.value), logged, names)
    _check_rc(rc, cfg, res)
    return res


#: Rows per chunk of :func:`iter_chunks` by default: 24 signals x 8192 rows x 8 B = 1.5 MB
#: (with every signal logged; a chunk holds the logged signals only).
DEFAULT_CHUNK_ROWS = 8192


def iter_chunks(config, design=None, *, chunk_rows: int = DEFAULT_CHUNK_ROWS, stats=None, signals=None):
    """Run one scenario in the C core in chunks of logged rows (bounded memory).

    The core is initialized once and run on chunk by chunk (``qb_sim_run_chunk``, sim.h):
    the rows are bit for bit those of :func:`simulate`, whatever ``chunk_rows``, and the
    memory held is the core's workspace and one chunk, whatever the duration.

    Parameters
    ----------
    config : ScenarioConfig or dict
        The scenario.
    design : ControllerDesign, optional
        The controller; default :func:`design_for` ``(config)``.
    chunk_rows : int
        Logged rows per chunk (>= 1); the last chunk may be shorter.
    stats : ctypes array of N_STATS int64, optional
        Filled with the core's step counters (as :func:`run_stats`) when the run ends.
    signals : sequence of str, optional
        The signals to log (names in docs/sim.md); default every signal (the caller of a
        stream, e.g. ``qbilateral simulate``, asks for what its files, metrics and figures
        read).  The core logs only these.

    Yields
    ------
    dict of str -> numpy.ndarray
        The next rows of the logged signals (bit for bit the columns of :func:`simulate`,
        fresh arrays the caller may keep).  On divergence, :class:`SimulationDiverged` is raised after
        the rows before it were yielded; its ``partial`` holds only the failing chunk's rows.
    """
    if isinstance(chunk_rows, bool) or not isinstance(chunk_rows, (int, np.integer)) or chunk_rows < 1:
        raise ParameterError("chunk_rows", chunk_rows, "an integer >= 1")
    cfg, L, p, keep, wlen, rows, (names, logged) = _prepare(config, design, signals, default_all=True)
    chunk_rows = int(min(chunk_rows, max(rows, 1)))
    n_sig = len(logged)
    work = np.zeros(max(wlen, 1))
    state = ctypes.create_string_buffer(int(L.qb_sim_state_size()))  # malloc'd: aligned for qb_sim
    out = _output_array(n_sig, chunk_rows)
    done = ctypes.c_int64(0)
    rc = L.qb_sim_init(state, ctypes.byref(p), _ptr(work), wlen)
    if rc != N.QB_OK:
        raise RuntimeError(f"internal error: the C core refused to initialize (code {rc}); please report it")
    n_samples = cfg.timing.n_samples
    while L.qb_sim_samples_done(state) < n_samples:
        rc = L.qb_sim_run_chunk(state, _ptr(out), chunk_rows, ctypes.byref(done))
        got = int(done.value)
        res = RunLog((k, v.copy()) for k, v in _columns(out, got, logged, names).items())
        if rc != N.QB_OK:
            if stats is not None:
                L.qb_sim_stats(state, stats)
            _check_rc(rc, cfg, res)
        if got:
            yield res
    if stats is not None:
        L.qb_sim_stats(state, stats)
    del keep  # p, work and the arrays p points into lived as long as the core used them


def simulate_stream(config, design=None, *, on_chunk, chunk_rows: int = DEFAULT_CHUNK_ROWS, signals=None) -> int:
    """Run one scenario in chunks, handing each to ``on_chunk(columns)`` (:func:`iter_chunks`,
    ``signals`` as there: default every signal).

    Returns
    -------
    int
        The rows logged in all (``timing.n_rows``).
    """
    n = 0
    for chunk in iter_chunks(config, design, chunk_rows=chunk_rows, signals=signals):
        on_chunk(chunk)
        n += len(chunk["t"])
    return n


def simulate_metrics(config, design=None, *, chunk_rows: int = DEFAULT_CHUNK_ROWS) -> dict:
    """The evaluation metrics of one run (:func:`qbilateral.experiments.metrics.metrics`),
    computed online over the chunks: memory O(1) in the duration.  The core logs only the
    signals the metrics read (:data:`METRIC_SIGNALS`)."""
    from ..experiments.metrics import OnlineMetrics

    cfg = _as_config(config)
    acc = OnlineMetrics(cfg.timing.ts)
    simulate_stream(cfg, design, on_chunk=acc.update, chunk_rows=chunk_rows, signals=METRIC_SIGNALS)
    return acc.result()


def simulate_batch(jobs, workers: int = 2, logs: bool = False) -> list:
    """Run ``[(config, design), ...]`` in ``workers`` threads (the core releases the GIL).

    Parameters
    ----------
    jobs : iterable of (config, design)
        The runs (``design`` None: :func:`design_for`).
    workers : int
        Threads (>= 1).
    logs : bool
        False (default): each result is the run's metrics (:func:`simulate_metrics`: online,
        no log held); True: each result is the whole log of :func:`simulate`.

    Returns
    -------
    list
        The results in the order of ``jobs``.
    """
    jobs = list(jobs)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError("workers", workers, "an integer >= 1")
    if not isinstance(logs, bool):
        raise ParameterError("logs", logs, "true or false")
    one = simulate if logs else simulate_metrics
    if workers == 1 or len(jobs) <= 1:
        return [one(c, d) for c, d in jobs]
    with ThreadPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
        return list(pool.map(lambda job: one(*job), jobs))


def ss_filter(A, B, C, D, y, state=None) -> np.ndarray:
    """Run the core's ss block (``v = C x + D y; x <- A x + B y``, no sign) over the
    sample-major input ``y`` (n_samples x n_in).  ``state`` (a float64 array of
    2 n_states, from a previous call) continues a signal processed in pieces; None starts
    from x = 0.  Returns v (n_samples x n_out)."""
    A, B, C, D = (np.atleast_2d(_f64(M)) for M in (A, B, C, D))
    y = np.atleast_2d(_f64(y))
    n = A.shape[0] if A.size else 0
    n_out, n_in = D.shape
    if y.shape[1] != n_in:
        raise ParameterError("y", y.shape, f"n_samples x {n_in}")
    reset = state is None
    if state is None:
        state = np.zeros(max(2 * n, 1))
    elif state.dtype != np.float64 or not state.flags.c_contiguous or state.size < 2 * n:
        raise ParameterError("state", getattr(state, "shape", state), f"a contiguous float64 array of {2 * n}")
    v = np.empty((y.shape[0], n_out))
    rc = N.lib().qb_ss_filter(n, n_in, n_out, _ptr(A), _ptr(B), _ptr(C), _ptr(D), _ptr(state), int(reset), _ptr(y), _ptr(v), y.shape[0])
    if rc != N.QB_OK:
        raise ParameterError("A, B, C, D", (A.shape, B.shape, C.shape, D.shape), "consistent state-space dimensions")
    return v
