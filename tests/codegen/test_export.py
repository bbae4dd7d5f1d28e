"""Tests of qbilateral.codegen.export_c: the exported C99 module, for every preset.

Bounds asserted (u per output channel, ``scale`` = max |u_ref| of that channel over the run):

* double: max |u_C - u_ref| <= 1e-12 * scale, u_ref from scipy.signal.dlsim (observed: up
  to 7e-15; the controllers have integrators, so rounding accumulates over the 5000 steps).
* float32: max |u_C - u_ref| <= 2 * max |u_f32 - u_ref|, with u_f32 an independent numpy
  float32 simulation of the same recursion (its error is the honest float32 error of this
  realization: coefficient rounding plus accumulated rounding, observed 4e-7 .. 1.7e-5 of
  scale); and that model error itself must stay below 1e-4 * scale, so the bound is not
  vacuous.  The C result must also be closer to the model than the model is to the truth.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from cc_support import SANITIZE
from codegen_support import (
    CC,
    N_STEPS,
    PRESETS,
    STRICT,
    compile_c,
    dlsim_reference,
    float32_model,
    parse_example,
    parse_outputs,
    preset_design,
    recorded_inputs,
    run,
    sanitizer_problem,
    write_inputs,
)
from qbilateral._errors import ParameterError
from qbilateral.codegen import RUNTIME_FILES, default_name, export_c, runtime_dir

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

PRECISIONS = [pytest.param(False, id="double"), pytest.param(True, id="float32")]


@pytest.fixture(params=PRESETS)
def preset(request):
    return request.param


def _export(tmp_path, preset, float32, name=None):
    d = preset_design(preset)
    out = tmp_path / "export"
    files = export_c(d, out, name=name, float32=float32)
    return d, out, files


def _sources(files):
    return [f for f in files if f.suffix == ".c"]


def _check_against_reference(d, u, float32, Y):
    ref = dlsim_reference(d, Y)
    assert u.shape == ref.shape == (N_STEPS, 2)
    scale = np.abs(ref).max(axis=0)
    assert np.all(scale > 0)
    err = np.abs(u - ref).max(axis=0)
    if not float32:
        assert np.all(err <= 1e-12 * scale), f"relative error {err / scale}"
        return
    model = float32_model(d, Y)
    err_model = np.abs(model - ref).max(axis=0)
    assert np.all(err_model <= 1e-4 * scale), f"float32 model error {err_model / scale} of scale"
    assert np.all(err <= 2 * err_model), f"C float error {err} vs float32 model error {err_model}"
    assert np.all(np.abs(u - model).max(axis=0) <= 0.5 * err_model)


def _outputs(text, float32):
    u, status = parse_example(text)
    assert np.all(status == 0), "the test signal must stay within every safety limit (status 0)"
    # %.9g round-trips a float: read it back as the float the C code computed
    return u.astype(np.float32).astype(np.float64) if float32 else u


# ---------------------------------------------------------------------------------------
# compile, match, sanitize


@pytest.mark.parametrize("float32", PRECISIONS)
def test_compiles_strict_and_matches_dlsim(tmp_path, preset, float32):
    d, out, files = _export(tmp_path, preset, float32)
    names = {f.relative_to(out).as_posix() for f in files}
    prefix = default_name(d)
    assert {f"{prefix}.h", f"{prefix}.c", "main.c", "Makefile"} <= names
    assert "qbilateral/safety.c" in names and "qbilateral/ss.c" not in names  # the loop is in PREFIX.c
    exe = compile_c(_sources(files), tmp_path / "example", ["-O2", *STRICT], cwd=out)
    Y = recorded_inputs(d)
    r = run(exe, write_inputs(tmp_path / "y.txt", Y))
    assert r.returncode == 0 and r.stderr == ""
    _check_against_reference(d, _outputs(r.stdout, float32), float32, Y)


@pytest.mark.parametrize("float32", PRECISIONS)
def test_runs_clean_under_sanitizers(tmp_path, preset, float32):
    reason = sanitizer_problem()
    if reason:
        pytest.skip(reason)
    d, out, files = _export(tmp_path, preset, float32)
    flags = [*SANITIZE, *STRICT]
    exe = compile_c(_sources(files), tmp_path / "example_san", flags, cwd=out)
    Y = recorded_inputs(d, seed=1)
    r = run(exe, write_inputs(tmp_path / "y.txt", Y))
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""
    _check_against_reference(d, _outputs(r.stdout, float32), float32, Y)


def test_makefile_builds_example(tmp_path):
    make = shutil.which("make")
    if make is None:
        pytest.skip("make not on PATH")
    d, out, _ = _export(tmp_path, "2ch-mimo", False)
    r = subprocess.run([make, "-C", str(out), f"CC={CC}", "CFLAGS=" + " ".join(["-O2", *STRICT])], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    exe = out / f"{default_name(d)}_example"
    Y = recorded_inputs(d, n_steps=N_STEPS)
    r = run(exe, write_inputs(tmp_path / "y.txt", Y))
    assert r.returncode == 0, r.stderr
    _check_against_reference(d, _outputs(r.stdout, False), False, Y)


def test_example_rejects_incomplete_sample(tmp_path):
    d, out, files = _export(tmp_path, "2ch-mimo", False)  # 2 inputs per sample
    exe = compile_c(_sources(files), tmp_path / "example", STRICT, cwd=out)
    (tmp_path / "bad.txt").write_text("0.1 0.2\n0.3\n")
    r = run(exe, tmp_path / "bad.txt")
    assert r.returncode == 1 and len(parse_outputs(r.stdout)) == 1 and "N_IN" in r.stderr


# ---------------------------------------------------------------------------------------
# no heap, no mutable globals, plain-data state

_HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "PREFIX.h"

/* -Wl,--wrap=malloc,...: every call from the objects linked here is counted. */
static long heap_calls;
void *__real_malloc(size_t n);
void *__real_calloc(size_t k, size_t n);
void *__real_realloc(void *p, size_t n);
void __real_free(void *p);
void *__wrap_malloc(size_t n) { ++heap_calls; return __real_malloc(n); }
void *__wrap_calloc(size_t k, size_t n) { ++heap_calls; return __real_calloc(k, n); }
void *__wrap_realloc(void *p, size_t n) { ++heap_calls; return __real_realloc(p, n); }
void __wrap_free(void *p) { ++heap_calls; __real_free(p); }

#define MAX_SAMPLES 20000
static REAL ybuf[MAX_SAMPLES][PFX_N_IN];

int main(int argc, char **argv)
{
    PREFIX_state st, copy;
    REAL u[PFX_N_OUT], u_copy[PFX_N_OUT];
    long n = 0, k, before, mismatches = 0;
    int i;
    FILE *f = fopen(argv[argc - 1], "r");
    double v;

    if (f == NULL) return 2;
    while (n < MAX_SAMPLES) {
        for (i = 0; i < PFX_N_IN; ++i) {
            if (fscanf(f, "%lf", &v) != 1) goto done;
            ybuf[n][i] = (REAL)v;
        }
        ++n;
    }
done:
    fclose(f);
    before = heap_calls;
    PREFIX_init(&st);
    PREFIX_init(&copy);
    for (k = 0; k < n; ++k) {
        if (k == n / 2)
            copy = st; /* a plain struct copy must carry the whole controller state */
        PREFIX_step(&st, ybuf[k], u);
        if (k >= n / 2) {
            PREFIX_step(&copy, ybuf[k], u_copy);
            mismatches += memcmp(u, u_copy, sizeof u) != 0;
        }
    }
    printf("samples=%ld heap_calls=%ld copy_mismatches=%ld\n", n, heap_calls - before, mismatches);
    return 0;
}
"""


def _harness(tmp_path, d, float32):
    prefix = default_name(d)
    text = _HARNESS.replace("PREFIX", prefix).replace("PFX", prefix.upper()).replace("REAL", "float" if float32 else "double")
    src = tmp_path / "harness.c"
    src.write_text(text)
    return src


def _run_harness(tmp_path, out, d, float32, sources):
    src = _harness(tmp_path, d, float32)
    wrap = "-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free"
    exe = compile_c([src, *sources], tmp_path / "harness", ["-O2", "-std=c99", "-Wall", "-Wextra", wrap], cwd=out)
    r = run(exe, args=[write_inputs(tmp_path / "y.txt", recorded_inputs(d, n_steps=2000))])
    assert r.returncode == 0, r.stderr
    return dict(kv.split("=") for kv in r.stdout.split())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="-Wl,--wrap needs the GNU/LLVM ELF linker")
@pytest.mark.parametrize("float32", PRECISIONS)
def test_step_uses_no_heap_and_state_is_plain_data(tmp_path, preset, float32):
    d, out, files = _export(tmp_path, preset, float32)
    res = _run_harness(tmp_path, out, d, float32, [f for f in _sources(files) if f.name != "main.c"])
    assert res == {"samples": "2000", "heap_calls": "0", "copy_mismatches": "0"}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="-Wl,--wrap needs the GNU/LLVM ELF linker")
def test_heap_counter_detects_an_allocating_step(tmp_path):
    """Negative control: the harness does see a step that allocates."""
    d, out, _ = _export(tmp_path, "2ch-miso", False)
    p = default_name(d)
    bad = tmp_path / "bad_step.c"
    bad.write_text(
        f'#include <stdlib.h>\n#include "{p}.h"\n'
        f"void {p}_init({p}_state *s) {{ int i; for (i = 0; i < {p.upper()}_WORK_LEN; ++i) s->work[i] = 0.0; }}\n"
        f"unsigned {p}_step({p}_state *s, const double *y, double *u)\n"
        f"{{ static double *keep; free(keep); keep = malloc(sizeof *keep); *keep = y[0];\n"
        f"  u[0] = *keep + s->work[0]; u[1] = -u[0]; return 0u; }}\n"
    )
    # 2000 samples + 1000 on the copy, one free and one malloc each
    assert _run_harness(tmp_path, out, d, False, [bad])["heap_calls"] == "6000"


@pytest.mark.skipif(not shutil.which("nm"), reason="nm not on PATH")
@pytest.mark.parametrize("float32", PRECISIONS)
def test_objects_hold_only_code_and_const_data(tmp_path, preset, float32):
    """nm of every exported object at -O2: no writable data (D/d/B/b/C/G/g/S/s), and no
    reference to anything outside the module but the compiler's memcpy/memset."""
    _, out, files = _export(tmp_path, preset, float32)
    defined, undefined = set(), set()
    for src in _sources(files):
        if src.name == "main.c":
            continue
        obj = compile_c([src], tmp_path / (src.stem + ".o"), ["-c", "-O2", *STRICT], cwd=out)
        for line in subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.splitlines():
            parts = line.split()
            kind, sym = parts[-2], parts[-1]
            assert kind not in "DdBbCGgSs", f"{src.name}: writable data symbol {sym} ({kind})"
            (undefined if kind == "U" else defined).add(sym)
    assert undefined - defined <= {"memcpy", "memset", "memmove"}, undefined - defined


# ---------------------------------------------------------------------------------------
# content of the files


def _c_array(text, name):
    m = re.search(rf"static const (?:double|float) {name}\[(\d+)\] = \{{(.*?)\}};", text, re.S)
    assert m, name
    vals = [v.strip() for v in m.group(2).split(",") if v.strip()]
    assert len(vals) == int(m.group(1))
    return vals


@pytest.mark.parametrize("float32", PRECISIONS)
def test_coefficients_round_trip_exactly(tmp_path, preset, float32):
    d, out, _ = _export(tmp_path, preset, float32)
    p = default_name(d)
    text = (out / f"{p}.c").read_text()
    s = d.discrete
    for key, sign in (("A", 1), ("B", 1), ("C", -1), ("D", -1)):
        M = sign * np.asarray(getattr(s, key), dtype=float)
        vals = _c_array(text, f"{p}_{key}")
        if float32:
            assert all(v.endswith("f") for v in vals)
            got = np.array([np.float32(v[:-1]) for v in vals])
            assert np.array_equal(got, M.astype(np.float32).ravel()), key
        else:
            assert np.array_equal(np.array([float(v) for v in vals]), M.ravel()), key  # row-major, bit-exact


def test_header_documents_signals_units_ts_and_parameters(tmp_path, preset):
    d, out, _ = _export(tmp_path, preset, False)
    p = default_name(d)
    h = (out / f"{p}.h").read_text()
    P = p.upper()
    assert re.search(rf"#define {P}_N_IN {len(d.inputs)}\b", h)
    assert re.search(rf"#define {P}_N_OUT 2\b", h)
    assert re.search(rf"#define {P}_N_STATES {d.discrete.A.shape[0]}\b", h)
    ts = float(re.search(rf"#define {P}_TS (\S+)", h).group(1))
    assert ts == float(d.discrete.dt) == d.parameters["ts"]
    for i, name in enumerate(d.inputs):
        unit = "rad/s^2" if name.startswith("acc") else "rad"
        assert f"y[{i}] = {name}  [{unit}]" in h
    assert "u[0] = tau_m  [N m]" in h and "u[1] = tau_s  [N m]" in h
    assert "u = -C y" in h
    for key in d.parameters:
        assert re.search(rf"^ \*     {re.escape(key)} = ", h, re.M), key
    assert "Jm = 5.1e-05  [kg m^2]" in h
    assert f"unsigned {p}_step({p}_state *s, const double *y, double *u);" in h


def test_float32_api_uses_float(tmp_path):
    d, out, files = _export(tmp_path, "2ch-miso", True)
    h = (out / "qb_2ch_miso.h").read_text()
    assert "unsigned qb_2ch_miso_step(qb_2ch_miso_state *s, const float *y, float *u);" in h
    assert "float work[QB_2CH_MISO_WORK_LEN];" in h
    src = (out / "qb_2ch_miso.c").read_text()
    # the controller is all float; double appears only at the safety block's boundary
    assert "static const double" not in src and "static const float qb_2ch_miso_A[" in src
    assert "double" not in src.split("qb_2ch_miso_controller(")[1].split("\n}\n")[0]


def test_export_is_deterministic_and_copies_the_core(tmp_path):
    d = preset_design("2ch-mimo-divided")
    a = export_c(d, tmp_path / "a")
    b = export_c(d, tmp_path / "b")
    assert [f.relative_to(tmp_path / "a") for f in a] == [f.relative_to(tmp_path / "b") for f in b]
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(a, b))
    core = runtime_dir()
    for rel in RUNTIME_FILES:
        name = rel.split("/")[-1]
        assert (tmp_path / "a" / "qbilateral" / name).read_bytes() == (core / rel).read_bytes()


def test_custom_name(tmp_path):
    d = preset_design("2ch-miso")
    files = export_c(d, tmp_path / "x", name="ctrl")
    assert {f.name for f in files} >= {"ctrl.h", "ctrl.c"}
    h = (tmp_path / "x" / "ctrl.h").read_text()
    assert "#define CTRL_N_IN 1" in h and "void ctrl_init(ctrl_state *s);" in h
    compile_c(_sources(files), tmp_path / "ex", STRICT, cwd=tmp_path / "x")


# ---------------------------------------------------------------------------------------
# bad input

BAD_NAMES = ["", "2ch", "a-b", "a b", "x.y", "int", "float", "main", "Main", "__x", "_Upper", "qb_ss", "ünï", 3, ["a"]]


@pytest.mark.parametrize("bad", BAD_NAMES, ids=repr)
def test_rejects_bad_names(tmp_path, bad):
    with pytest.raises(ParameterError) as e:
        export_c(preset_design("2ch-miso"), tmp_path / "out", name=bad)
    assert e.value.name == "name" and e.value.value == bad and "C identifier" in e.value.valid
    assert not (tmp_path / "out").exists()  # nothing written


def test_rejects_design_without_sample_time(tmp_path):
    d = dataclasses.replace(preset_design("2ch-miso"), discrete=None)
    with pytest.raises(ParameterError) as e:
        export_c(d, tmp_path / "out")
    assert e.value.name == "ts"


def test_export_of_a_design_document_is_the_presets_export(tmp_path):
    """``qbilateral export --design FILE.json`` (tune's best_design.json, any design --json)
    writes the same files as exporting the preset; refusals are one line, exit 2."""
    import subprocess
    import sys

    run = lambda *a: subprocess.run([sys.executable, "-m", "qbilateral", *a], capture_output=True, text=True, timeout=300)  # noqa: E731
    doc = tmp_path / "d.json"
    r = run("design", "2ch-miso-divided", "--w2", "250", "--json")
    assert r.returncode == 0, r.stderr
    doc.write_text(r.stdout)
    assert run("export", "--design", str(doc), "--out", str(tmp_path / "a")).returncode == 0
    assert run("export", "2ch-miso-divided", "--w2", "250", "--out", str(tmp_path / "b")).returncode == 0
    for f in sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file()):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    unstable = json.loads(doc.read_text())
    unstable["controller"]["discrete"]["D"] = [[-50 * x for x in row] for row in unstable["controller"]["discrete"]["D"]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(unstable))
    for argv, text in ((["export", "--design", str(bad), "--out", str(tmp_path / "c")], "is not stable"),
                       (["export", "2ch-miso", "--design", str(doc), "--out", str(tmp_path / "c")], "PRESET must be left out with --design"),
                       (["export", "--design", str(doc), "--wc", "500", "--out", str(tmp_path / "c")], "--wc must be left out with --design"),
                       (["export", "--out", str(tmp_path / "c")], "PRESET must be one of")):  # fmt: skip
        r = run(*argv)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and text in r.stderr, (argv, r.stderr)
    assert not (tmp_path / "c").exists()
