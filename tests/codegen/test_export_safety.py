"""The safety layer of the exported C module (issue 8, section 2, exported module).

For every preset, double and float32, built strict (-std=c99 -Werror -pedantic) and under
-fsanitize=address,undefined: a harness program drives two exports of the same design, one
with the default limits and one with a torque-rate limit, through stdin and prints per sample
the status word, u, the fault record and the controller state x (C99 %a: exact).

References share no code with the exporter: scipy.signal.dlsim (double) or the numpy float32
model (float) of the controller alone (codegen_support), then the clamp and the rate limit
written out here.  The controller never sees the clamp (the safety layer sits after it), so
the limited output is exactly the limit of the unlimited one.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import subprocess

import numpy as np
import pytest

from cc_support import SANITIZE
from codegen_support import (
    CC,
    PRESETS,
    STRICT,
    compile_c,
    dlsim_reference,
    float32_model,
    parse_example,
    preset_design,
    recorded_inputs,
    run,
    sanitizer_problem,
)
from qbilateral._errors import ParameterError
from qbilateral.codegen import export_c
from qbilateral.codegen import export as export_mod

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

SAT, RATE, FAULT = 1, 2, 4
F_NONFINITE, F_RANGE, F_STEP, F_COMMAND = 1, 2, 3, 4
TAU = 2.23  # the design's tau_max (DesignParameters default)
RATE_MAX = 100.0  # N m/s for the rate-limited export: 0.02 N m per 200 us sample
N = 300  # samples per fault case

_HARNESS = r"""
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "ctl.h"
#include "ctlr.h"

/* argv[1]: 0 = the export with default limits (ctl), 1 = the rate-limited one (ctlr).
   stdin: per line "reset" or CTL_N_IN numbers; stdout per sample:
   STATUS U0 U1 FAULT INDEX VALUE FAULT_SAMPLE X_0 .. X_{N_STATES-1} */
static REAL to_real(double d)
{
    if (IS_FLOAT && d > FLT_MAX)
        return (REAL)INFINITY; /* the float of an out-of-range double, without UB */
    if (IS_FLOAT && d < -FLT_MAX)
        return (REAL)-INFINITY;
    return (REAL)d;
}

int main(int argc, char **argv)
{
    ctl_state a;
    ctlr_state b;
    REAL y[CTL_N_IN], u[CTL_N_OUT];
    char line[4096];
    const int which = argc > 1 ? atoi(argv[1]) : 0;

    ctl_init(&a);
    ctlr_init(&b);
    while (fgets(line, sizeof line, stdin)) {
        char *p = line, *end;
        const qb_safety *f;
        const REAL *x;
        unsigned status;
        int i;
        if (strncmp(line, "reset", 5) == 0) {
            if (which) ctlr_reset(&b); else ctl_reset(&a);
            continue;
        }
        for (i = 0; i < CTL_N_IN; ++i) {
            double d = strtod(p, &end);
            if (end == p)
                return 2;
            y[i] = to_real(d);
            p = end;
        }
        status = which ? ctlr_step(&b, y, u) : ctl_step(&a, y, u);
        f = which ? ctlr_safety(&b) : ctl_safety(&a);
        x = which ? b.work : a.work;
        printf("%u %a %a %d %d %a %llu", status, (double)u[0], (double)u[1], f->fault, f->fault_index,
               f->fault_value, f->fault_sample);
        for (i = 0; i < CTL_N_STATES; ++i)
            printf(" %a", (double)x[i]);
        printf("\n");
    }
    return 0;
}
"""

PRECISIONS = [pytest.param(False, id="double"), pytest.param(True, id="float32")]
SANITIZED = [pytest.param(True, id="sanitized"), pytest.param(False, id="plain")]


@dataclasses.dataclass
class Harness:
    exe: object
    design: object
    float32: bool
    tau: float  # the clamp the export applies (float32: rounded down to a float)

    def run(self, segments, which=0):
        """Run segments of samples (arrays n x n_in), separated by resets; parsed rows per segment."""
        lines = []
        for s, Y in enumerate(segments):
            if s:
                lines.append("reset")
            lines += [" ".join(v.hex() if math.isfinite(v) else repr(v) for v in map(float, row)) for row in Y]
        r = run(self.exe, args=[which], input_text="\n".join(lines) + "\n")
        assert r.returncode == 0 and r.stderr == "", r.stderr[-2000:]
        rows = [ln.split() for ln in r.stdout.splitlines()]
        out, k = [], 0
        for Y in segments:
            seg = rows[k : k + len(Y)]
            k += len(Y)
            out.append(
                dict(
                    status=np.array([int(r[0]) for r in seg]),
                    u=np.array([[float.fromhex(r[1]), float.fromhex(r[2])] for r in seg]),
                    fault=np.array([int(r[3]) for r in seg]),
                    index=np.array([int(r[4]) for r in seg]),
                    value=np.array([float.fromhex(r[5]) for r in seg]),
                    fault_sample=np.array([int(r[6]) for r in seg]),
                    x=np.array([[float.fromhex(v) for v in r[7:]] for r in seg]),
                )
            )
        assert k == len(rows)
        return out


@pytest.fixture(scope="module", params=PRESETS)
def preset(request):
    return request.param


@pytest.fixture(scope="module", params=PRECISIONS)
def float32(request):
    return request.param


@pytest.fixture(scope="module", params=SANITIZED)
def harness(request, tmp_path_factory, preset, float32):
    sanitize = request.param
    if sanitize and sanitizer_problem():
        pytest.skip(sanitizer_problem())
    d = preset_design(preset)
    tmp = tmp_path_factory.mktemp("safety_export")
    a = export_c(d, tmp / "a", name="ctl", float32=float32)
    b = export_c(d, tmp / "b", name="ctlr", float32=float32, tau_rate_max=RATE_MAX)
    src = tmp / "harness.c"
    src.write_text(_HARNESS.replace("REAL", "float" if float32 else "double").replace("IS_FLOAT", "1" if float32 else "0"))
    # one copy of the runtime (the two exports ship the same files)
    sources = [src, *(f for f in a if f.suffix == ".c" and f.name != "main.c"), tmp / "b" / "ctlr.c"]
    flags = [*(SANITIZE if sanitize else ["-O2"]), *STRICT, "-I", str(tmp / "b")]
    exe = compile_c(sources, tmp / ("harness_san" if sanitize else "harness"), flags, cwd=tmp / "a")
    tau = float(np.float32(TAU)) if float32 else TAU
    if tau > TAU:
        tau = float(np.nextafter(np.float32(TAU), np.float32(0)))
    return Harness(exe, d, float32, tau)


def _reference(h, Y):
    """The controller's unlimited output v: dlsim (double) or the float32 model."""
    return float32_model(h.design, Y) if h.float32 else dlsim_reference(h.design, Y)


def _tolerance(h, v):
    return (1e-4 if h.float32 else 1e-12) * np.abs(v).max(axis=0)


def _bad_cases(h):
    """(input index, value, expected fault, expected recorded value or None = the step)."""
    big = 3e38 if h.float32 else 1e308  # finite in the export's precision
    cases = []
    for i, name in enumerate(h.design.inputs):
        for v, code in ((math.nan, F_NONFINITE), (math.inf, F_NONFINITE), (-math.inf, F_NONFINITE), (big, F_RANGE), (-big, F_RANGE)):
            cases.append((i, v, code))
        if name.startswith("th"):  # default step bound 250 rad/s * ts = 0.05 rad: a 1 rad jump
            cases.append((i, "jump", F_STEP))
    return cases


def test_a_bad_sample_gives_zero_torque_from_then_on(harness):
    """One NaN / +-inf / huge / jumping sample at k: u = +0.0 exactly and the fault status
    from k on (whatever follows), the reason, index, value and sample recorded, the controller
    state frozen at its last good value; before k, and after a reset, the same as a fresh
    instance bit for bit."""
    h = harness
    Y = recorded_inputs(h.design, n_steps=N, seed=3)
    cases = _bad_cases(h)
    segments, expect = [Y], []
    for c, (i, v, code) in enumerate(cases):
        k = 40 + (37 * c) % (N - 80)
        Yb = Y.copy()
        if v == "jump":
            Yb[k, i] = float(np.float32(Y[k, i] + 1.0))
            value = Yb[k, i] - Yb[k - 1, i]
        else:
            Yb[k, i] = v
            value = float(np.float32(v)) if h.float32 else v
        segments.append(Yb)
        expect.append((k, i, code, value))
    segments.append(Y)  # after the last fault and a reset: a fresh run again
    runs = h.run(segments)
    clean = runs[0]
    assert np.all(clean["status"] == 0) and np.all(clean["fault"] == 0)
    for field in ("u", "x", "status"):
        assert np.array_equal(runs[-1][field], clean[field]), f"after reset: {field} differs from a fresh instance"
    for r, (k, i, code, value) in zip(runs[1:-1], expect):
        ctx = f"input {i} value {value!r} at {k}"
        assert np.array_equal(r["u"][:k], clean["u"][:k]) and np.all(r["status"][:k] == 0), ctx
        assert np.all(r["u"][k:] == 0.0) and not np.any(np.signbit(r["u"][k:])), ctx
        assert np.all(r["status"][k:] == FAULT) and np.all(r["fault"][k:] == code), ctx
        assert np.all(r["index"][k:] == i) and np.all(r["fault_sample"][k:] == k), ctx
        assert np.all(np.isnan(r["value"][k:])) if math.isnan(value) else np.all(r["value"][k:] == value), ctx
        assert np.array_equal(r["x"][k:], np.repeat(clean["x"][k - 1 : k], N - k, axis=0)), f"{ctx}: state advanced"


def _ramp_inputs(d, n=2000):
    """Recorded inputs plus a position-error triangle of 5 rad from k = n/2 (0.01 rad per
    sample, within the 0.05 rad step bound): far beyond the torque limit, then back."""
    Y = recorded_inputs(d, n_steps=n, seed=5)
    k = np.arange(n)
    tri = np.clip(np.minimum(k - n // 2, n - k) * 0.01, 0.0, None)
    for i, name in enumerate(d.inputs):
        if name in ("th_m", "th_m - th_s"):
            Y[:, i] += tri
    return Y.astype(np.float32).astype(np.float64)


def test_a_large_error_saturates_at_tau_max(harness):
    h = harness
    Y = _ramp_inputs(h.design)
    (r,) = h.run([Y])
    v = _reference(h, Y)
    u = r["u"]
    assert np.all(r["fault"] == 0) and np.all(np.isfinite(u))
    assert np.all(np.abs(u) <= h.tau)
    margin = 1e-3 * TAU  # away from the boundary, where the reference may round the other way
    over, under = np.abs(v) > TAU + margin, np.abs(v) < TAU - margin
    assert over.sum(axis=0).min() > 50 and under.sum(axis=0).min() > 500, "the test signal must reach both regimes"
    assert np.array_equal(u[over], np.sign(v[over]) * h.tau)
    assert np.all(np.abs(u - v)[under] <= np.broadcast_to(_tolerance(h, v), u.shape)[under])
    sat = (r["status"] & SAT) != 0
    assert np.all(sat[over.any(axis=1)]) and not np.any(sat[under.all(axis=1)])
    assert np.all(r["status"] & ~SAT == 0)


def _limit(v, tau, step):
    """Clamp and rate limit, from u = 0 (safety.h), in float64; status bits per sample."""
    u, status, prev = np.empty_like(v), np.zeros(len(v), int), np.zeros(v.shape[1])
    for k in range(len(v)):
        c = np.clip(v[k], -tau, tau)
        status[k] |= SAT * bool(np.any(c != v[k]))
        lim = np.clip(c, prev - step, prev + step)
        status[k] |= RATE * bool(np.any(lim != c))
        u[k] = prev = lim
    return u, status


def test_the_rate_limit_holds_sample_to_sample(harness):
    h = harness
    Y = _ramp_inputs(h.design)
    (r,) = h.run([Y], which=1)
    ts = h.design.discrete.dt
    step = RATE_MAX * ts
    u = r["u"]
    assert np.all(r["fault"] == 0) and np.all(np.abs(u) <= h.tau)
    slack = step * 1e-9 + (2 * np.abs(u).max() * 2**-23 if h.float32 else 0.0)  # float: u rounded to a float
    assert np.all(np.abs(np.diff(np.vstack([np.zeros(2), u]), axis=0)) <= step + slack)
    want, want_status = _limit(_reference(h, Y), h.tau, step)
    # the limiter is non-expansive, so u is as close to the model as v is to its reference
    assert np.all(np.abs(u - want) <= 2 * _tolerance(h, _reference(h, Y)) + slack)
    assert np.mean(r["status"] == want_status) > 0.99
    assert (r["status"] & RATE).sum() > 100 and (r["status"] & SAT).sum() > 50
    # the first samples ramp in from zero
    assert r["status"][0] & RATE or np.all(np.abs(u[0]) <= step)


# ---------------------------------------------------------------------------------------
# the example program on a fault


@pytest.mark.parametrize("float32", PRECISIONS)
def test_example_stops_on_a_fault(tmp_path, float32):
    d = preset_design("2ch-mimo")
    files = export_c(d, tmp_path / "e", float32=float32)
    exe = compile_c([f for f in files if f.suffix == ".c"], tmp_path / "ex", ["-O2", *STRICT], cwd=tmp_path / "e")
    r = run(exe, input_text="1e-3 0\n2e-3 0\n3e-3 0\n4e-3 0\nnan 0\n5e-3 0\n")
    u, status = parse_example(r.stdout)
    assert r.returncode == 3 and list(status) == [0, 0, 0, 0, FAULT] and np.all(u[4] == 0.0) and np.all(u[:4] != 0)
    assert r.stderr.count("\n") == 1
    assert re.fullmatch(r"safety fault sensor_nonfinite at sample 4: y\[0\] \(th_m\) = nan; torques set to 0, stopping\n", r.stderr)
    r = run(exe, input_text="1e-3 0\n0.9 0\n")  # a 0.9 rad jump in one sample
    assert r.returncode == 3 and "sensor_step at sample 1: step of y[0] (th_m) = 0.89" in r.stderr


# ---------------------------------------------------------------------------------------
# the limits: defaults, overrides, bad values


def _cfg(out, prefix):
    text = (out / f"{prefix}.c").read_text()
    m = re.search(r"static const qb_safety_config \w+ = \{(.*?)\n\};", text, re.S)
    fields = dict(re.findall(r"\.(\w+) = ([^,{]+|\{[^}]*\}),", m.group(1)))
    return {k: [float(x) if x.strip() != "INFINITY" else math.inf for x in v.strip("{}").split(",")] if v.startswith("{") else v for k, v in fields.items()}


def test_default_limits_come_from_the_design(tmp_path):
    from qbilateral import design

    d = design("2ch-miso-divided", tau_max=1.5)
    export_c(d, tmp_path / "a")
    c = _cfg(tmp_path / "a", "qb_2ch_miso_divided")
    assert c["tau_max"] == [1.5, 1.5] and c["tau_rate_max"] == [math.inf, math.inf]
    assert c["sensor_abs_max"] == [1e5, 20.0]  # acc_m - acc_s, th_m - th_s
    assert c["sensor_step_max"] == [math.inf, 250.0 * d.discrete.dt]
    h = (tmp_path / "a" / "qb_2ch_miso_divided.h").read_text()
    assert "u[0] = tau_m:  |u| <= 1.5 N m,  rate <= off" in h and "y[1] = th_m - th_s:  |y| <= 20.0 rad,  step <= 0.05 rad per sample" in h
    # a design dict without tau_max: the paper's 2.23 N m
    d2 = preset_design("2ch-miso")
    params = {k: v for k, v in d2.parameters.items() if k != "tau_max"}
    export_c(dataclasses.replace(d2, parameters=params), tmp_path / "b")
    assert _cfg(tmp_path / "b", "qb_2ch_miso")["tau_max"] == [2.23, 2.23]


def test_limits_can_be_overridden(tmp_path):
    d = preset_design("2ch-mimo-divided")  # acc_m, acc_s, th_m, th_s
    export_c(d, tmp_path / "a", tau_max=(1.0, 2.0), tau_rate_max=50.0,
             sensor_abs_max={"acc": 5e3, "th_s": 3.0}, sensor_step_max=[1.0, 2.0, 0.01, math.inf])  # fmt: skip
    c = _cfg(tmp_path / "a", "qb_2ch_mimo_divided")
    assert c["tau_max"] == [1.0, 2.0] and c["tau_rate_max"] == [50.0, 50.0]
    assert c["sensor_abs_max"] == [5e3, 5e3, 20.0, 3.0] and c["sensor_step_max"] == [1.0, 2.0, 0.01, math.inf]
    h = (tmp_path / "a" / "qb_2ch_mimo_divided.h").read_text()
    assert "rate <= 50.0 N m/s (0.01 N m per sample)" in h and "step <= off" in h


BAD_LIMITS = [
    ("tau_max", 0.0), ("tau_max", -1.0), ("tau_max", math.nan), ("tau_max", math.inf), ("tau_max", True),
    ("tau_max", "2"), ("tau_max", 1e7), ("tau_max", [1.0]), ("tau_max", [1.0, math.nan]),
    ("tau_rate_max", 0.0), ("tau_rate_max", math.nan), ("tau_rate_max", -math.inf), ("tau_rate_max", 1e10),
    ("tau_rate_max", False),
    ("sensor_abs_max", 0.0), ("sensor_abs_max", math.nan), ("sensor_abs_max", -1.0), ("sensor_abs_max", True),
    ("sensor_abs_max", {"bogus": 1.0}), ("sensor_abs_max", [1.0, 2.0, 3.0]), ("sensor_abs_max", 1.0),
    ("sensor_abs_max", {"th": 1e13}), ("sensor_step_max", {"acc_m": -math.inf}), ("sensor_step_max", "0.1"),
    ("sensor_step_max", [1.0, 1.0, 1.0, None]),
]  # fmt: skip


@pytest.mark.parametrize("param,value", BAD_LIMITS, ids=repr)
def test_bad_limits_are_refused_before_anything_is_written(tmp_path, param, value):
    d = preset_design("2ch-mimo-divided")  # mixed units: a single sensor bound is refused
    with pytest.raises(ParameterError) as e:
        export_c(d, tmp_path / "out", **{param: value})
    assert e.value.name.split("[")[0] == param or e.value.name == param, e.value
    assert "\n" not in str(e.value)
    assert not (tmp_path / "out").exists() and os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "limits",
    [dict(tau_max=1e-6, tau_rate_max=1e-3, sensor_abs_max=1e-9, sensor_step_max=1e-9),
     dict(tau_max=1e6, tau_rate_max=1e9, sensor_abs_max=1e12, sensor_step_max=1e12)],
    ids=["smallest", "largest"],
)  # fmt: skip
def test_the_extreme_accepted_limits_are_accepted_by_the_c_block(tmp_path, limits):
    """Every configuration export_c accepts passes qb_safety_init too (else the module's init
    trips its block and the controller outputs only zeros)."""
    files = export_c(preset_design("2ch-miso"), tmp_path / "e", **limits)
    exe = compile_c([f for f in files if f.suffix == ".c"], tmp_path / "ex", STRICT, cwd=tmp_path / "e")
    r = run(exe, input_text="0\n0\n")
    assert r.returncode == 0 and parse_example(r.stdout)[1].tolist() == [0, 0], r.stdout + r.stderr


def test_a_tripped_init_is_what_the_previous_test_would_see(tmp_path):
    """Negative control: a config the C block refuses (edited by hand) gives the fault status."""
    files = export_c(preset_design("2ch-miso"), tmp_path / "e")
    src = tmp_path / "e" / "qb_2ch_miso.c"
    src.write_text(src.read_text().replace(".tau_max = {2.23, 2.23}", ".tau_max = {-1.0, 2.23}"))
    exe = compile_c([f for f in files if f.suffix == ".c"], tmp_path / "ex", STRICT, cwd=tmp_path / "e")
    r = run(exe, input_text="0\n")
    assert r.returncode == 3 and parse_example(r.stdout)[1].tolist() == [FAULT] and "external" in r.stderr


def test_a_design_without_tau_max_field_or_with_a_bad_one(tmp_path):
    d = preset_design("2ch-miso")
    bad = dataclasses.replace(d, parameters={**d.parameters, "tau_max": -2.0})
    with pytest.raises(ParameterError) as e:
        export_c(bad, tmp_path / "out")
    assert "tau_max" in e.value.name and not (tmp_path / "out").exists()
    export_c(bad, tmp_path / "out", tau_max=1.0)  # an explicit limit overrides the design's


# ---------------------------------------------------------------------------------------
# names that collide with the C library or the runtime

REFUSED_NAMES = [
    *"assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal stdarg stdbool "
    "stddef stdint stdio stdlib string tgmath time wchar wctype stdalign stdatomic stdnoreturn threads uchar "
    "unistd pthread fcntl sched semaphore strings".split(),
    "Stdio", "MATH", "Time", "ss", "SS", "safety", "Safety", "qbilateral", "qb_safety", "qb_safety_x", "qb_ss_ctl",
    "QB_SAFETY", "qb_fault", "qbilateral_ss", "qb", "mtx", "cnd", "sem", "pthread_mutex", "x" * 65,
]  # fmt: skip


@pytest.mark.parametrize("name", REFUSED_NAMES)
def test_refused_names(tmp_path, name):
    with pytest.raises(ParameterError) as e:
        export_c(preset_design("2ch-miso"), tmp_path / "out", name=name)
    assert e.value.name == "name" and e.value.value == name and "C identifier" in e.value.valid
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["stdio_ctl", "math2", "x", "_x", "A", "qb2", "ss2", "safety_ctl", "Main_ctl", "torque", "y" * 64])
def test_unusual_accepted_names_compile(tmp_path, name):
    files = export_c(preset_design("2ch-miso"), tmp_path / "e", name=name)
    exe = compile_c([f for f in files if f.suffix == ".c"], tmp_path / "ex", STRICT, cwd=tmp_path / "e")
    r = run(exe, input_text="1e-3\n")
    assert r.returncode == 0 and parse_example(r.stdout)[1].tolist() == [0]


def test_stdio_would_not_compile(tmp_path):
    """Why the rule exists: a module named stdio shadows <stdio.h> (written by hand here)."""
    files = export_c(preset_design("2ch-miso"), tmp_path / "e", name="stdio_ctl")
    for f in files:
        if f.suffix in (".c", ".h"):
            f.write_text(f.read_text().replace("stdio_ctl", "stdio").replace("STDIO_CTL", "STDIO"))
    (tmp_path / "e" / "stdio_ctl.h").rename(tmp_path / "e" / "stdio.h")
    (tmp_path / "e" / "stdio_ctl.c").rename(tmp_path / "e" / "stdio.c")
    srcs = [tmp_path / "e" / p for p in ("main.c", "stdio.c", "qbilateral/safety.c")]
    cmd = [CC, *STRICT, "-I", str(tmp_path / "e"), "-o", str(tmp_path / "ex"), *map(str, srcs)]
    assert subprocess.run(cmd, capture_output=True).returncode != 0


# ---------------------------------------------------------------------------------------
# all or nothing, checked before the work


def _snapshot(path):
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("fail_after", [1, 3, 5])  # 6 files: 5 fails the last one
def test_a_failure_midway_leaves_the_target_as_it_was(tmp_path, monkeypatch, fail_after):
    d = preset_design("2ch-miso")
    out = tmp_path / "out"
    out.mkdir()
    (out / "qb_2ch_miso.h").write_text("old header\n")
    (out / "notes.txt").write_text("mine\n")
    before = _snapshot(out)
    real, calls = export_mod.write_atomic, []

    def failing(path, data, **kw):
        if len(calls) == fail_after:
            raise OSError(28, "No space left on device")
        calls.append(path)
        return real(path, data, **kw)

    monkeypatch.setattr(export_mod, "write_atomic", failing)
    with pytest.raises(OSError):
        export_c(d, out)
    assert len(calls) == fail_after
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging directory left
    # and a new target is not created at all
    with pytest.raises(OSError):
        calls.clear()
        export_c(d, tmp_path / "new")
    assert not (tmp_path / "new").exists()


def test_an_existing_set_is_replaced_and_other_files_kept(tmp_path):
    d = preset_design("2ch-miso")
    out = tmp_path / "out"
    out.mkdir()
    (out / "qb_2ch_miso.h").write_text("old header\n")
    (out / "notes.txt").write_text("mine\n")
    files = export_c(d, out)
    assert (out / "notes.txt").read_text() == "mine\n" and "SAFETY LAYER" in (out / "qb_2ch_miso.h").read_text()
    assert all(f.is_file() for f in files) and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_bad_out_is_refused_before_the_work(tmp_path, monkeypatch):
    d = preset_design("2ch-miso")
    calls = []
    monkeypatch.setattr(export_mod, "_header", lambda *a: calls.append(a) or "")
    (tmp_path / "file").write_text("x")
    for bad in (tmp_path / "file", tmp_path / "missing" / "out", tmp_path / "file" / "out"):
        with pytest.raises(ParameterError) as e:
            export_c(d, bad)
        assert e.value.name == "out" and str(bad) in str(e.value)
    assert calls == [] and sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("dt", [1e-320, 1e-12, 1e4, math.inf])
def test_a_sample_time_out_of_range_is_refused(tmp_path, dt):
    d = preset_design("2ch-miso")
    bad = dataclasses.replace(d, discrete=dataclasses.replace(d.discrete, dt=dt))
    with pytest.raises(ParameterError) as e:
        export_c(bad, tmp_path / "out")
    assert e.value.name == "ts" and not (tmp_path / "out").exists()
