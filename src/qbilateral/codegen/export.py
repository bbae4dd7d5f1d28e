"""Export a designed controller as a self-contained C99 module.

:func:`export_c` writes, into one directory, everything a real-time target needs to run the
discretized controller of a :class:`~qbilateral.design.ControllerDesign` without Python:

===============================  ==============================================================
``PREFIX.h``                     the API, units, signal order, sample time, design parameters,
                                 the safety limits and what a fault does
``PREFIX.c``                     the coefficients and the safety limits as ``static const``
                                 data, and the init / step / reset functions
``qbilateral/safety.h``, ``.c``  the core's safety block (sensor checks, torque clamp and rate
                                 limit, latched fault), copied verbatim
``main.c``                       an example program: samples on stdin, torques on stdout
``Makefile``                     builds the example with ``cc -std=c99``
===============================  ==============================================================

The generated API (``PREFIX`` defaults to ``qb_<preset>``, ``-`` replaced by ``_``; ``T`` is
``double``, or ``float`` with ``float32=True``)::

    typedef struct { T work[N_STATES]; qb_safety safety; } PREFIX_state;  /* plain data: x */
    void PREFIX_init(PREFIX_state *s);                     /* x = 0, safety block reset */
    unsigned PREFIX_step(PREFIX_state *s, const T *y, T *u);  /* returns QB_SAFETY_* bits */
    void PREFIX_reset(PREFIX_state *s);                    /* clear a fault, x = 0 */
    const qb_safety *PREFIX_safety(const PREFIX_state *s); /* fault reason, index, value, sample */
    #define PREFIX_N_IN ..., PREFIX_N_OUT 2, PREFIX_N_STATES ..., PREFIX_TS ...

Macros are spelled in upper case (``QB_2CH_MISO_N_IN``).  ``u = -C y`` is applied in the
coefficients: the stored output matrices are the negated ``C`` and ``D`` of the design
(negation is exact in floating point), so ``u`` is the torque command [N m] as is.

Every step runs through the safety block (``qbilateral/safety.h``; docs/safety.md): the
measured ``y`` is checked (finite, ``|y_i| <= sensor_abs_max_i``, ``|y_i[k] - y_i[k-1]| <=
sensor_step_max_i``) before the controller runs; the controller's output is checked finite,
clamped to ``+-tau_max`` and limited to a change of ``tau_rate_max * TS`` per sample.  A failing
check latches a fault: ``u = 0`` exactly from that sample on, the controller state is not
advanced with the bad sample, until ``PREFIX_reset``.  The limits are set at export time
(keyword arguments of :func:`export_c`, defaults below) and printed in the header.

The step is one function, for speed (``benchmarks/export_step_ns.py``: within 1.5x of a
hand-written step with the same checks): ``PREFIX.c`` holds the controller loop with the
sizes as constants (the compiler unrolls it; each sum in the order of the core's
:c:func:`qb_ss_step`, so a double export computes what the core block computes, bit for bit),
and the checks are the safety block's own code, the static inline forms of
``qbilateral/safety.h`` called with the module's const configuration (safety.c's functions
are the same inline forms: there is one implementation of the checks).  The safety block
is double in both precisions: a float export converts ``y`` and ``u`` at its boundary
(exactly for ``y``; its ``tau_max`` is rounded down to a float so that the float ``u`` never
exceeds it).

Coefficients are printed with ``%.17g`` (double) or ``%.9g`` (float): both round-trip
exactly to the binary values of the design.  The output is deterministic (no date).  The
files are written into a staging directory and moved into ``out_dir`` only when all of them
were written (:func:`qbilateral._io.staged_output_dir`): an error leaves ``out_dir`` as it was.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from .._errors import ParameterError
from .._io import check_output_dir, staged_output_dir, write_atomic
from .limits import (  # noqa: F401  (DEFAULT_*: re-exported)
    _SIGNAL_UNITS,
    DEFAULT_SENSOR_ABS_MAX,
    DEFAULT_SPEED_MAX,
    DEFAULT_TAU_MAX,
    c_double,
    format_limit,
    safety_limits,
)

__all__ = [
    "export_c", "default_name", "check_name", "runtime_dir", "RUNTIME_FILES",
    "DEFAULT_TAU_MAX", "DEFAULT_SENSOR_ABS_MAX", "DEFAULT_SPEED_MAX",
]  # fmt: skip

#: Core files the export ships, relative to the core's root (``csrc/`` in a checkout,
#: ``qbilateral/_native/`` when installed).  They are written to the output directory under
#: the same relative path after ``include/`` or ``src/`` is replaced by ``qbilateral/``: the
#: safety block (its header holds the inline checks the step uses; safety.c init/reset/trip).
RUNTIME_FILES = ("include/qbilateral/safety.h", "src/safety.c")

_MAX_NAME_LEN = 64

#: Symbols the runtime files define; a prefix whose generated names hit one is refused.
_RUNTIME_SYMBOLS = frozenset(
    {"qb_ss", "qb_ss_init", "qb_ss_reset", "qb_ss_step", "qb_ss_process", "QB_SS_STATE_LEN", "QB_OK", "QB_EINVAL",
     "QBILATERAL_SS_H", "QBILATERAL_SAFETY_H", "qb_safety", "qb_safety_config", "qb_safety_init", "qb_safety_reset",
     "qb_safety_check_sensors", "qb_safety_limit", "qb_safety_trip", "qb_safety_fault_name",
     "qb_safety_latch", "qb_safety_check_sensors_inline", "qb_safety_limit_inline"}
)  # fmt: skip
#: Name spaces of the runtime (lower-cased prefixes): refused, also for names it may add later.
_RUNTIME_NAMESPACES = ("qb_ss", "qb_safety", "qb_fault", "qbilateral_")
#: Stems of the runtime's files (qbilateral/safety.h; ss: the core's block, kept reserved) and
#: of the example's.
_RUNTIME_STEMS = frozenset({"ss", "safety", "main", "qbilateral"})

#: Standard headers (C99/C11 and POSIX ones a target is likely to include): a prefix
#: ``stdio`` would write ``stdio.h``, which ``-I.`` puts in front of the system's.  Compared
#: case-insensitively (case-insensitive file systems).
_STD_HEADERS = frozenset(
    # C99 and C11
    "assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal stdalign stdarg "
    "stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath threads time uchar wchar wctype "
    # POSIX and common system headers
    "aio alloca arpa byteswap cpio dirent dlfcn endian err errno fcntl features fmtmsg fnmatch ftw getopt glob grp "
    "iconv langinfo libgen libintl link malloc memory monetary mqueue ndbm netdb nl_types poll pthread pwd regex "
    "sched search semaphore spawn strings stropts syslog tar termios trace ucontext ulimit unistd utime utmp utmpx "
    "values wordexp".split()
)
#: Library functions that are ``<name>_init`` / ``_reset`` / ``_step`` / ``_state`` of some
#: prefix (C11 threads, POSIX): the generated ``PREFIX_init`` would redefine them.
_LIBRARY_SYMBOLS = frozenset(
    "mtx_init cnd_init sem_init pthread_attr_init pthread_mutex_init pthread_mutexattr_init pthread_cond_init "
    "pthread_condattr_init pthread_rwlock_init pthread_rwlockattr_init pthread_barrier_init "
    "pthread_barrierattr_init pthread_spin_init posix_spawnattr_init posix_spawn_file_actions_init "
    "posix_trace_attr_init mbstate_init".split()
)

_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)

#: Units of the design parameters, for the header's documentation.
_PARAMETER_UNITS = {
    "Jm": "kg m^2", "Js": "kg m^2", "Bm": "N m s/rad", "Bs": "N m s/rad",
    "wc": "rad/s", "wc12": "rad/s", "wc21": "rad/s", "w1": "rad/s", "w2": "rad/s",
    "kp": "1/s^2", "kd": "1/s", "kf": "1/(kg m^2)", "w_dob": "rad/s", "w_rfob": "rad/s", "g_pd": "rad/s",
    "ts": "s", "prewarp": "rad/s", "tau_max": "N m",
}  # fmt: skip

def runtime_dir() -> Path:
    """The directory holding the core's C sources (``include/`` and ``src/``).

    Looks in the installed package (``qbilateral/_native``) first, then in the source
    checkout (``csrc/`` beside ``src/``); the first one holding every file of
    :data:`RUNTIME_FILES` wins.

    Raises
    ------
    FileNotFoundError
        When neither holds them.
    """
    pkg = Path(__file__).resolve().parent.parent
    candidates = [pkg / "_native", pkg.parent.parent / "csrc"]
    for root in candidates:
        if all((root / f).is_file() for f in RUNTIME_FILES):
            return root
    raise FileNotFoundError(
        "the qbilateral C core sources (" + ", ".join(RUNTIME_FILES) + ") were found in none of: "
        + ", ".join(str(c) for c in candidates)
    )


def default_name(design) -> str:
    """``qb_<preset>`` with ``-`` replaced by ``_`` (``"2ch-miso"`` -> ``"qb_2ch_miso"``)."""
    return "qb_" + re.sub(r"[^A-Za-z0-9_]", "_", str(design.preset))


def check_name(name: object) -> str:
    """Return ``name`` if it can prefix every generated C identifier and file name.

    Raises
    ------
    ParameterError
        Unless ``name`` is a C identifier of at most 64 characters that is not a keyword,
        not reserved (leading ``__`` or ``_`` + capital), not the stem of a file the export
        or the C library has (``main``, ``ss``, ``safety``, ``stdio``, ``math``, ``time``, ...,
        compared case-insensitively) and whose generated symbols do not collide with the
        runtime's (``qb_ss*``, ``qb_safety*``) or with a library function (``mtx`` would
        give ``mtx_init``).  The message names the rule that was broken.
    """
    ident = "a C identifier ([A-Za-z_][A-Za-z0-9_]*)"
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ParameterError("name", name, ident)
    if len(name) > _MAX_NAME_LEN:
        raise ParameterError("name", name, f"a C identifier of at most {_MAX_NAME_LEN} characters")
    if name in _C_KEYWORDS:
        raise ParameterError("name", name, "a C identifier that is not a C keyword")
    if name.startswith("__") or re.match(r"_[A-Z]", name):
        raise ParameterError("name", name, "a C identifier that is not reserved (no leading __ or _ + capital)")
    low = name.lower()
    if low in _RUNTIME_STEMS:
        raise ParameterError("name", name, "a C identifier other than main, ss, safety, qbilateral (the export's and the core's files)")
    if low in _STD_HEADERS:
        raise ParameterError("name", name, f"a C identifier that is not a standard header's name ({low}.h)")
    clash = sorted(_symbols(name) & _RUNTIME_SYMBOLS)
    if clash or low.startswith(_RUNTIME_NAMESPACES):
        why = f": {clash[0]} would be defined twice" if clash else ""
        raise ParameterError("name", name, f"a C identifier outside the runtime's names (qb_ss*, qb_safety*, qb_fault*, qbilateral_*{why})")
    if _symbols(name) & _LIBRARY_SYMBOLS:
        clash = sorted(_symbols(name) & _LIBRARY_SYMBOLS)[0]
        raise ParameterError("name", name, f"a C identifier whose generated symbols do not redefine a library function ({clash})")
    return name


def _symbols(prefix: str) -> set:
    """Every identifier the generated module defines for ``prefix``."""
    low = [f"{prefix}_{s}" for s in ("state", "init", "step", "reset", "safety", "safety_cfg", "controller",
                                      "n_in_check", "A", "B", "C", "D", "example")]  # fmt: skip
    up = [f"{prefix.upper()}_{s}" for s in ("H", "N_IN", "N_OUT", "N_STATES", "TS", "WORK_LEN")]
    return set(low + up)


# ---------------------------------------------------------------------------------------
# C text


def _literal(x: float, float32: bool) -> str:
    """A C literal that reads back as exactly ``x`` (double) or ``float32(x)`` (float)."""
    if not np.isfinite(x):
        raise ParameterError("design.discrete", x, "finite coefficients")
    if not float32:
        s = "%.17g" % x
        return s if any(c in s for c in ".en") else s + ".0"
    s = "%.9g" % float(np.float32(x))
    return (s if any(c in s for c in ".e") else s + ".0") + "f"


def _array(prefix: str, mat_name: str, M: np.ndarray, ctype: str, float32: bool) -> str:
    """``static const ctype PREFIX_X[r*c] = {...};``, row-major, one row per line."""
    rows, cols = M.shape
    lines = [f"/* {mat_name}: {rows} x {cols}, row-major */"]
    lines.append(f"static const {ctype} {prefix}_{mat_name}[{rows * cols}] = {{")
    for r in range(rows):
        lines.append("    " + ", ".join(_literal(v, float32) for v in M[r]) + ",")
    lines.append("};")
    return "\n".join(lines)


def _signal_unit(name: str) -> str:
    head = re.match(r"[A-Za-z]+", name)
    return _SIGNAL_UNITS.get(head.group(0) if head else "", "?")


def _doc_value(val) -> str:
    """A parameter value as the header prints it (``none``, bare strings, round-trip floats)."""
    if val is None:
        return "none"
    if isinstance(val, str):
        return val
    if isinstance(val, (list, tuple)):
        return ", ".join(_doc_value(v) for v in val)
    return repr(val)


def _comment_block(lines: list[str]) -> str:
    return "/*\n" + "\n".join((" * " + ln).rstrip() for ln in lines) + "\n */"


def _safety_doc(prefix: str, design, lim: dict, ctype: str, ts: float) -> list[str]:
    """The header's account of the safety layer: checks, limits with units, fault, status."""
    doc = [
        "",
        "SAFETY LAYER (qbilateral/safety.h, shipped with this module; docs/safety.md).  Every",
        f"{prefix}_step call, in this order:",
        "  1. checks each y[i]: finite, |y[i]| <= ABS_MAX[i] and, from the second sample after",
        "     init/reset on, |y[i][k] - y[i][k-1]| <= STEP_MAX[i];",
        "  2. only if every check passed, runs the controller (the state x advances);",
        "  3. checks each controller output v[j] finite, clamps it to +-TAU_MAX[j] and limits",
        "     its change to TAU_RATE_MAX[j] * TS per sample (from u = 0 after init/reset): u[j].",
        "Limits (set at export time: export again to change them; 'off' = check disabled):",
    ]
    for i, n in enumerate(lim["inputs"]):
        unit = _signal_unit(n)
        doc.append(f"    y[{i}] = {n}:  |y| <= {format_limit(lim['abs'][i], unit)},  step <= {format_limit(lim['step'][i], unit)} per sample")
    for j, n in enumerate(design.outputs):
        doc.append(f"    u[{j}] = {n}:  |u| <= {lim['tau'][j]!r} N m,  rate <= {format_limit(lim['rate'][j], 'N m/s')}"
                   + ("" if lim["rate"][j] == math.inf else f" ({lim['rate'][j] * ts:.6g} N m per sample)"))  # fmt: skip
    if ctype == "float":
        doc.append("    (TAU_MAX rounded down to a float, so that the float u never exceeds it.)")
    doc += [
        "",
        "FAULT.  The first failing check (a non-finite, out-of-range or jumping y[i], or a",
        f"non-finite controller output) latches a fault.  From that sample on, {prefix}_step",
        "  * writes u = 0 exactly (no ramp down: zero torque is the safe state) on every call,",
        "    whatever y is, and returns QB_SAFETY_FAULT;",
        "  * does not run the controller: after a sensor fault its state stays the last good one",
        "    (after a non-finite output it is not trusted: reset clears it).",
        f"The reason, the index of y or u, the offending value and the sample index (0 = the first",
        f"step after init/reset) are in {prefix}_safety(s): fields fault (QB_FAULT_*), fault_index,",
        "fault_value, fault_sample; qb_safety_fault_name(fault) gives its name.",
        f"Only {prefix}_reset clears a fault.  Call it with the actuators stopped: it zeroes the",
        "controller state and the torque ramps in again from 0 at the rate limit (at once when the",
        "rate limit is off).",
        "",
        f"Status word returned by {prefix}_step (bits of this sample; 0 = within every limit):",
        "    QB_SAFETY_SATURATED    1  some |v[j]| > TAU_MAX[j]: clamped",
        "    QB_SAFETY_RATE_LIMITED 2  some step of u[j] held at TAU_RATE_MAX[j] * TS",
        "    QB_SAFETY_FAULT        4  a fault is latched: u = 0",
        f"(counts since init/reset: {prefix}_safety(s)->saturated_samples, ->rate_limited_samples).",
    ]
    return doc


def _header(prefix: str, design, dims: tuple, ts: float, ctype: str, lim: dict) -> str:
    n, m, p = dims
    P = prefix.upper()
    doc = [
        f"{prefix}.h -- controller \"{design.preset}\" exported by qbilateral (generated file, do not edit).",
        "",
        f"Discrete-time state space, {n} states, for the sample time TS = {ts!r} s"
        f" ({_doc_value(design.discretization.get('method', '?'))} discretization, prewarp {_doc_value(design.discretization.get('prewarp'))}).",
        "Running it at another rate changes the controller: export again with the right --ts.",
        "",
        f"Per sample k (call {prefix}_step once every TS seconds):",
        "    v[k]   = Cu x[k] + Du y[k]        with Cu = -C, Du = -D (sign u = -C y applied)",
        "    x[k+1] = A x[k] + B y[k]",
        "    u[k]   = the safety layer's limit of v[k] (below; u = v within the limits)",
        "",
        f"y: measured signals, {m} values ({ctype}), in the order of `design --json` \"inputs\":",
    ]
    doc += [f"    y[{i}] = {name}  [{_signal_unit(name)}]" for i, name in enumerate(design.inputs)]
    doc += [f"u: torque commands, {p} values ({ctype}), [N m], ready for the drivers:"]
    doc += [f"    u[{i}] = {name}  [N m]" for i, name in enumerate(design.outputs)]
    doc += _safety_doc(prefix, design, lim, ctype, ts)
    doc += [
        "",
        f"Memory: {prefix}_state is plain caller-owned data: it may be copied, saved and restored",
        "(its one pointer, to the const limits, is set again by every call).  Nothing here",
        "allocates, does I/O or keeps mutable globals.  Call init before the first step.",
        "",
        "Design parameters (SI units):",
    ]
    for key, val in design.parameters.items():
        unit = _PARAMETER_UNITS.get(key)
        doc.append(f"    {key} = {_doc_value(val)}" + (f"  [{unit}]" if unit and val is not None else ""))
    guard = f"{P}_H"
    return "\n".join(
        [
            _comment_block(doc),
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            '#include "qbilateral/safety.h"',
            "",
            "#ifdef __cplusplus",
            'extern "C" {',
            "#endif",
            "",
            f"#define {P}_N_IN {m}      /* y: measured signals, order above */",
            f"#define {P}_N_OUT {p}     /* u: [tau_m, tau_s] in N m, u = -C y applied */",
            f"#define {P}_N_STATES {n}",
            f"#define {P}_WORK_LEN {n}  /* the controller state x */",
            f"#define {P}_TS {ts!r}   /* sample time the coefficients were made for [s] */",
            "",
            "typedef struct {",
            f"    {ctype} work[{P}_WORK_LEN];",
            "    qb_safety safety; /* the safety block's state: read it through " + f"{prefix}_safety */",
            f"}} {prefix}_state;",
            "",
            "/** Zero the controller state (x = 0) and reset the safety block (no fault, u ramps in from 0). */",
            f"void {prefix}_init({prefix}_state *s);",
            "",
            "/**",
            f" * One sample: checks y[{P}_N_IN], runs the controller, writes the limited u[{P}_N_OUT].",
            " * Returns the QB_SAFETY_* status bits.  On a fault (latched now or earlier): u = 0,",
            " * the controller is not run, QB_SAFETY_FAULT is returned (see FAULT above).",
            " */",
            f"unsigned {prefix}_step({prefix}_state *s, const {ctype} *y, {ctype} *u);",
            "",
            "/** Clear a fault and zero the controller state (the same as init).  Only with the",
            " *  actuators stopped: the torque then ramps in from 0 at the rate limit. */",
            f"void {prefix}_reset({prefix}_state *s);",
            "",
            "/** The safety block of s: fault, fault_index, fault_value, fault_sample, counters. */",
            f"const qb_safety *{prefix}_safety(const {prefix}_state *s);",
            "",
            "#ifdef __cplusplus",
            "}",
            "#endif",
            f"#endif /* {guard} */",
            "",
        ]
    )


def _safety_config(prefix: str, lim: dict, ts: float) -> str:
    """The ``static const qb_safety_config`` of the module (read-only data)."""
    P = prefix.upper()

    def arr(vals):
        return "{" + ", ".join(c_double(v) for v in vals) + "}"

    units = ", ".join(f"{n} [{_signal_unit(n)}]" for n in lim["inputs"])
    return "\n".join(
        [
            f"/* The safety layer's limits, set at export time (see {prefix}.h); INFINITY: check off. */",
            f"typedef char {prefix}_n_in_check[({P}_N_IN <= QB_SAFETY_MAX_SENSORS && {P}_N_OUT <= QB_SAFETY_MAX_ACT) ? 1 : -1];",
            f"static const qb_safety_config {prefix}_safety_cfg = {{",
            f"    .n_sensors = {P}_N_IN,",
            f"    .n_act = {P}_N_OUT,",
            f"    .ts = {c_double(ts)}, /* [s] */",
            f"    .sensor_abs_max = {arr(lim['abs'])}, /* {units} */",
            f"    .sensor_step_max = {arr(lim['step'])}, /* per sample, same units */",
            f"    .tau_max = {arr(lim['tau'])}, /* [N m] */",
            f"    .tau_rate_max = {arr(lim['rate'])}, /* [N m/s] */",
            "};",
        ]
    )


def _step(prefix: str, float32: bool) -> str:
    """The controller and init/step/reset/safety of the module, for either precision.

    The step is one function: the controller loop has the sizes as constants, and the safety
    checks are the inline forms of the core's safety block (qbilateral/safety.h) called with
    the module's static const configuration, so the compiler unrolls and folds them into it.
    """
    P, cfg = prefix.upper(), f"&{prefix}_safety_cfg"
    T, zero = ("float", "0.0f") if float32 else ("double", "0.0")
    if float32:  # the safety block works in double: float -> double is exact
        step_body = f"""\
    float yk[{P}_N_IN], vk[{P}_N_OUT];
    double z[{P}_N_IN], v[{P}_N_OUT], w[{P}_N_OUT];
    unsigned status;
    int i;

    for (i = 0; i < {P}_N_IN; ++i) {{
        yk[i] = y[i];
        z[i] = (double)yk[i];
    }}
    s->safety.cfg = {cfg}; /* a copied or restored state stays valid */
    if (qb_safety_check_sensors_inline(&s->safety, {cfg}, z) == QB_FAULT_NONE) {{
        {prefix}_controller(s->work, yk, vk);
        for (i = 0; i < {P}_N_OUT; ++i)
            v[i] = (double)vk[i];
    }} else {{
        /* a bad sample (or an earlier fault): the controller is not stepped with it; the
           latched block writes u = 0 whatever v is */
        for (i = 0; i < {P}_N_OUT; ++i)
            v[i] = 0.0;
    }}
    /* TAU_MAX is a float, so the limited double converts back to a float of at most TAU_MAX */
    status = qb_safety_limit_inline(&s->safety, {cfg}, v, w);
    for (i = 0; i < {P}_N_OUT; ++i)
        u[i] = (float)w[i];
    return status;"""
    else:
        step_body = f"""\
    double z[{P}_N_IN], v[{P}_N_OUT];
    int i;

    for (i = 0; i < {P}_N_IN; ++i)
        z[i] = y[i];
    s->safety.cfg = {cfg}; /* a copied or restored state stays valid */
    if (qb_safety_check_sensors_inline(&s->safety, {cfg}, z) == QB_FAULT_NONE) {{
        {prefix}_controller(s->work, z, v);
    }} else {{
        /* a bad sample (or an earlier fault): the controller is not stepped with it; the
           latched block writes u = 0 whatever v is */
        for (i = 0; i < {P}_N_OUT; ++i)
            v[i] = 0.0;
    }}
    return qb_safety_limit_inline(&s->safety, {cfg}, v, u);"""
    return f"""\
/* One sample of the controller: v = Cu x + Du y, then x := A x + B y.  Every sum runs column
   by column from 0 (C x then D y; A x then B y), the order of the core's qb_ss_step.  The
   sizes are constants, so the compiler unrolls the loops; x[k+1] is built in a local array
   (registers) and replaces x when every row is done.  restrict: x is the state, y and v are
   the step's local arrays, so none overlaps another or the coefficients. */
static void {prefix}_controller({T} *restrict x, const {T} *restrict y, {T} *restrict v)
{{
    {T} x_next[{P}_N_STATES];
    int i, j;

    for (i = 0; i < {P}_N_OUT; ++i) {{
        {T} acc = {zero};
        for (j = 0; j < {P}_N_STATES; ++j)
            acc += {prefix}_C[i * {P}_N_STATES + j] * x[j];
        for (j = 0; j < {P}_N_IN; ++j)
            acc += {prefix}_D[i * {P}_N_IN + j] * y[j];
        v[i] = acc;
    }}
    for (i = 0; i < {P}_N_STATES; ++i) {{
        {T} acc = {zero};
        for (j = 0; j < {P}_N_STATES; ++j)
            acc += {prefix}_A[i * {P}_N_STATES + j] * x[j];
        for (j = 0; j < {P}_N_IN; ++j)
            acc += {prefix}_B[i * {P}_N_IN + j] * y[j];
        x_next[i] = acc;
    }}
    for (i = 0; i < {P}_N_STATES; ++i)
        x[i] = x_next[i];
}}

void {prefix}_init({prefix}_state *s)
{{
    int i;

    for (i = 0; i < {P}_WORK_LEN; ++i)
        s->work[i] = {zero};
    if (qb_safety_init(&s->safety, {cfg}) != 0) {{
        /* cannot happen (the limits were checked at export time); fail safe all the same:
           a tripped block outputs u = 0 */
        s->safety.cfg = {cfg};
        qb_safety_reset(&s->safety);
        qb_safety_trip(&s->safety, -1.0);
    }}
}}

void {prefix}_reset({prefix}_state *s)
{{
    {prefix}_init(s);
}}

const qb_safety *{prefix}_safety(const {prefix}_state *s)
{{
    return &s->safety;
}}

/* The checks are the safety block's inline forms (qbilateral/safety.h, the code of its
   qb_safety_check_sensors / qb_safety_limit) given this module's configuration as a
   constant: the step is one function without calls.  y is read once, before u is written,
   so y and u may share a buffer. */
unsigned {prefix}_step({prefix}_state *s, const {T} *y, {T} *u)
{{
{step_body}
}}
"""


def _source(prefix: str, mats: dict, float32: bool, lim: dict, ts: float) -> str:
    ctype = "float" if float32 else "double"
    includes = [f'#include "{prefix}.h"', "", "#include <math.h> /* INFINITY */"]
    arrays = [_array(prefix, k, mats[k], ctype, float32) for k in ("A", "B", "C", "D")]
    head = (
        f"/* {prefix}.c -- generated by qbilateral; coefficients, safety limits and step function, see {prefix}.h.\n"
        f" * C and D below are already negated (u = -C y). */"
    )
    return "\n\n".join([head, "\n".join(includes), *arrays, _safety_config(prefix, lim, ts), _step(prefix, float32)])


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _main(prefix: str, float32: bool, design) -> str:
    P = prefix.upper()
    ctype, scan, prec = ("float", "%f", 9) if float32 else ("double", "%lf", 17)
    ins = ", ".join(_c_string(n) for n in design.inputs)
    outs = ", ".join(_c_string(n) for n in design.outputs)
    return f"""\
/* main.c -- example use of {prefix}: reads samples of y from stdin ({P}_N_IN numbers per
 * sample, whitespace separated, order as in {prefix}.h) and prints, one line per sample,
 * u = [tau_m tau_s] [N m] and the safety status word (0: within every limit; bits
 * QB_SAFETY_SATURATED 1, QB_SAFETY_RATE_LIMITED 2, QB_SAFETY_FAULT 4).
 * On a fault it prints that sample's line (u = 0), one line on stderr naming the fault,
 * and stops: a real loop would keep sending u = 0 until an operator resets.
 * Exit status: 0 end of input, 1 bad input, 3 safety fault.
 * On a real-time target, call {prefix}_step once every {P}_TS s with the measured y and
 * send u to the drivers; the state is one plain struct. */
#include <stdio.h>

#include "{prefix}.h"

static const char *const input_names[{P}_N_IN] = {{{ins}}};
static const char *const output_names[{P}_N_OUT] = {{{outs}}};

static void report_fault(const qb_safety *f)
{{
    const char *what = "external", *signal = "code";
    if (f->fault == QB_FAULT_COMMAND_NONFINITE) {{
        what = "u";
        signal = output_names[f->fault_index];
    }} else if (f->fault != QB_FAULT_EXTERNAL) {{
        what = f->fault == QB_FAULT_SENSOR_STEP ? "step of y" : "y";
        signal = input_names[f->fault_index];
    }}
    fprintf(stderr, "safety fault %s at sample %llu: %s[%d] (%s) = %.17g; torques set to 0, stopping\\n",
            qb_safety_fault_name(f->fault), f->fault_sample, what, f->fault_index, signal, f->fault_value);
}}

int main(void)
{{
    {prefix}_state st;
    {ctype} y[{P}_N_IN], u[{P}_N_OUT];
    unsigned status;
    int i, got;

    {prefix}_init(&st);
    for (;;) {{
        for (i = 0; i < {P}_N_IN; ++i) {{
            got = scanf("{scan}", &y[i]);
            if (got != 1) {{
                if (got == EOF && i == 0)
                    return 0; /* clean end of input */
                fprintf(stderr, "bad or incomplete sample: expected {P}_N_IN = %d numbers\\n", {P}_N_IN);
                return 1;
            }}
        }}
        status = {prefix}_step(&st, y, u);
        for (i = 0; i < {P}_N_OUT; ++i)
            printf("%.{prec}g ", (double)u[i]);
        printf("%u\\n", status);
        if (status & QB_SAFETY_FAULT) {{
            fflush(stdout);
            report_fault({prefix}_safety(&st));
            return 3;
        }}
    }}
}}
"""


def _makefile(prefix: str, sources: list[str], headers: list[str]) -> str:
    return (
        f"# Builds the example of {prefix} (generated by qbilateral).  make CC=... CFLAGS=... to override.\n"
        "CC ?= cc\n"
        "CFLAGS ?= -std=c99 -O2 -Wall -Wextra -pedantic\n"
        "CPPFLAGS += -I.\n"
        f"SRCS = {' '.join(sources)}\n"
        f"HDRS = {' '.join(headers)}\n"
        "\n"
        ".PHONY: all clean\n"
        f"all: {prefix}_example\n"
        "\n"
        f"{prefix}_example: $(SRCS) $(HDRS)\n"
        "\t$(CC) $(CPPFLAGS) $(CFLAGS) -o $@ $(SRCS) $(LDFLAGS)\n"
        "\n"
        "clean:\n"
        f"\trm -f {prefix}_example\n"
    )


# ---------------------------------------------------------------------------------------
# entry point


def _discrete_matrices(design) -> tuple[dict, float]:
    sys = getattr(design, "discrete", None)
    if sys is None:
        raise ParameterError("ts", None, "> 0: export needs a discretized design")
    A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in ("A", "B", "C", "D"))
    n = A.shape[0]
    if n == 0:
        raise ParameterError("design.order", 0, ">= 1 (a pure-gain controller has no state to export)")
    m, p = B.shape[1], C.shape[0]
    if A.shape != (n, n) or B.shape != (n, m) or C.shape != (p, n) or D.shape != (p, m) or m != len(design.inputs):
        raise ParameterError("design.discrete", (A.shape, B.shape, C.shape, D.shape), "consistent with the design's inputs")
    if p != 2 or len(design.outputs) != 2:
        raise ParameterError("design.outputs", tuple(design.outputs), "two torque commands (tau_m, tau_s)")
    for name in (*design.inputs, *design.outputs):
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_ +\-.()]{1,64}", name):
            raise ParameterError("design.inputs", name, "signal names of letters, digits, '_', ' ', '+', '-', '.', '()' (at most 64)")
    ts = float(sys.dt)
    if not 1e-9 <= ts <= 1e3:  # also keeps every limit * ts of the safety block a normal number
        raise ParameterError("ts", ts, "a sample time in [1e-09, 1000] s")
    from ..sim._native import applied_output_matrices  # u = -C y, the sign applied in one place

    Cu, Du = applied_output_matrices(C, D)
    return {"A": A, "B": B, "C": Cu, "D": Du}, ts


def export_c(
    design,
    out_dir,
    name: str | None = None,
    float32: bool = False,
    *,
    tau_max=None,
    tau_rate_max=None,
    sensor_abs_max=None,
    sensor_step_max=None,
) -> list[Path]:
    """Write the discretized controller of ``design`` as a self-contained C99 module.

    Parameters
    ----------
    design : ControllerDesign
        A design with a discretization (``design.discrete``, sample time ``ts`` in s).
    out_dir : str or os.PathLike
        Directory to write into: an existing directory (files of the same names are replaced,
        others are left alone) or a new name in an existing directory.  All files or none:
        they are staged beside it and moved in only when every one was written.
    name : str, optional
        ``PREFIX`` of every generated identifier and of the file names; default
        :func:`default_name` (``"qb_2ch_miso"`` for ``"2ch-miso"``).  Macros use it in upper
        case (``QB_2CH_MISO_N_IN``).
    float32 : bool
        Generate ``float`` coefficients, state and signals instead of ``double``.
    tau_max : float or (float, float), optional
        Torque clamp of each actuator [N m], in [1e-6, 1e6]; default the design's
        ``parameters["tau_max"]`` (2.23 N m when absent).
    tau_rate_max : float or (float, float), optional
        Largest torque rate [N m/s], in [1e-3, 1e9], or ``math.inf``; default ``inf``: no rate
        limit (a rate limit inside the loop changes the closed loop's dynamics; set one to
        have the torque ramp in after init/reset).
    sensor_abs_max, sensor_step_max : float, sequence or mapping, optional
        Plausibility bounds of the inputs: ``|y_i|`` and ``|y_i[k] - y_i[k-1]|``, in the
        input's unit (rad, rad/s^2), in [1e-9, 1e12] or ``math.inf`` (check off).  One number
        (inputs of one unit only), one per input, or a mapping from input names or kinds
        (``"th"``, ``"acc"``) to bounds.  Defaults: |th| <= 20 rad, |acc| <= 1e5 rad/s^2
        (:data:`DEFAULT_SENSOR_ABS_MAX`); a position step <= 250 rad/s * ts = 0.05 rad at
        200 us (:data:`DEFAULT_SPEED_MAX`), no step check on accelerations (as the real-time
        runner's defaults).  Finiteness is always checked.

    Returns
    -------
    list of pathlib.Path
        The written files: ``PREFIX.h``, ``PREFIX.c``, the runtime files (under
        ``qbilateral/``: ``safety.h``, ``safety.c``), ``main.c``, ``Makefile``.

    Raises
    ------
    ParameterError
        For a ``name`` that is not a usable C identifier (see :func:`check_name`), a design
        without a sample time, non-finite coefficients, a limit out of its range, or an
        ``out_dir`` that is a file or in a missing directory (all before anything is written).
    FileNotFoundError
        When the core C sources cannot be found (see :func:`runtime_dir`).
    """
    prefix = check_name(default_name(design) if name is None else name)
    if not isinstance(float32, bool):
        raise ParameterError("float32", float32, "True or False")
    mats, ts = _discrete_matrices(design)
    lim = safety_limits(design, ts, float32, tau_max, tau_rate_max, sensor_abs_max, sensor_step_max)
    dims = (mats["A"].shape[0], mats["B"].shape[1], mats["C"].shape[0])
    ctype = "float" if float32 else "double"
    out = check_output_dir(out_dir, "out")

    root = runtime_dir()
    runtime = [(Path("qbilateral") / Path(f).name, (root / f).read_text(encoding="utf-8")) for f in RUNTIME_FILES]
    sources = ["main.c", f"{prefix}.c"] + [rel.as_posix() for rel, _ in runtime if rel.suffix == ".c"]
    headers = [f"{prefix}.h"] + [rel.as_posix() for rel, _ in runtime if rel.suffix == ".h"]
    texts = [
        (Path(f"{prefix}.h"), _header(prefix, design, dims, ts, ctype, lim)),
        (Path(f"{prefix}.c"), _source(prefix, mats, float32, lim, ts)),
        *runtime,
        (Path("main.c"), _main(prefix, float32, design)),
        (Path("Makefile"), _makefile(prefix, sources, headers)),
    ]
    with staged_output_dir(out, "out") as stage:
        for rel, text in texts:
            write_atomic(stage / rel, text, make_parents=True)
    return [out / rel for rel, _ in texts]
