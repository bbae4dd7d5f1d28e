"""The exported step's structure: what makes it run within 1.5x of a hand-written step of
the same state space with the same checks (the speed itself is measured by
benchmarks/export_step_ns.py, not asserted here: timings are not tests).

* The step is one function: the module's object file calls nothing of the safety block's
  per-sample functions or of the core's generic state-space block (its only external
  references are qb_safety_init / _reset / _trip, used by init and reset), and on x86-64
  the disassembled ``PREFIX_step`` calls nothing (a compiler's memcpy/memset aside), not
  even a static function of its own file (a negative control at -O0 sees those calls).
* A double export computes what the core's block computes (``qb_ss_step``, what
  ``qbilateral-rt`` runs) bit for bit: same sums in the same order.
"""

from __future__ import annotations

import platform
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from codegen_support import CC, PRESETS, STRICT, compile_c, preset_design, recorded_inputs, run
from qbilateral.codegen import default_name, export_c

pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on PATH")

ROOT = Path(__file__).resolve().parents[2]
PRECISIONS = [pytest.param(False, id="double"), pytest.param(True, id="float32")]

#: What init/reset may call (the step itself calls nothing).
_INIT_CALLS = {"qb_safety_init", "qb_safety_reset", "qb_safety_trip"}


def _module_object(tmp_path, preset, float32):
    d = preset_design(preset)
    files = export_c(d, tmp_path / "e", float32=float32)
    src = next(f for f in files if f.name == f"{default_name(d)}.c")
    return d, compile_c([src], tmp_path / "m.o", ["-c", "-O2", *STRICT], cwd=tmp_path / "e")


def _called_from(obj, function) -> set:
    """The symbols ``function`` of the x86-64 object ``obj`` calls or tail-calls (objdump -dr)."""
    asm = subprocess.run(["objdump", "-dr", "--no-show-raw-insn", str(obj)], capture_output=True, text=True, check=True).stdout
    body = re.search(rf"<{function}>:\n(.*?)(?:\n\n|\Z)", asm, re.S)
    assert body, f"{function} not found in the disassembly"
    lines = body.group(1).splitlines()
    targets = set()
    for k, ln in enumerate(lines):
        if re.search(r"R_X86_64_PLT32\s", ln):  # a call or tail call to a symbol the linker resolves
            targets.add(re.search(r"R_X86_64_PLT32\s+([A-Za-z_.][\w.]*)", ln).group(1))
        elif re.search(r"\scallq?\s", ln) and not (k + 1 < len(lines) and "R_X86_64" in lines[k + 1]):
            targets.add(re.search(r"<([^>+]+)", ln).group(1))  # resolved by the assembler: a static function
    return targets


_X86 = platform.machine() in ("x86_64", "AMD64") and shutil.which("objdump") is not None


@pytest.mark.skipif(not shutil.which("nm"), reason="nm not on PATH")
@pytest.mark.parametrize("float32", PRECISIONS)
@pytest.mark.parametrize("preset", PRESETS)
def test_the_step_is_one_function(tmp_path, preset, float32):
    d, obj = _module_object(tmp_path, preset, float32)
    nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout
    undefined = {ln.split()[-1] for ln in nm.splitlines() if ln.split()[-2] == "U"}
    assert undefined <= _INIT_CALLS | {"memcpy", "memset"}, f"the module calls {sorted(undefined - _INIT_CALLS)}"
    if _X86:
        step = f"{default_name(d)}_step"
        calls = _called_from(obj, step)
        assert calls <= {"memcpy", "memset", "memmove"}, f"{step} calls {sorted(calls)}"


@pytest.mark.skipif(not _X86, reason="the disassembly check reads x86-64 objdump output")
def test_the_call_check_sees_calls(tmp_path):
    """Negative control: at -O0 nothing is inlined, and the check above does see the step call
    the controller and the safety block's inline forms."""
    d = preset_design("2ch-miso")
    files = export_c(d, tmp_path / "e")
    src = next(f for f in files if f.name == "qb_2ch_miso.c")
    obj = compile_c([src], tmp_path / "m.o", ["-c", "-O0", *STRICT], cwd=tmp_path / "e")
    assert {"qb_2ch_miso_controller", "qb_safety_check_sensors_inline", "qb_safety_limit_inline"} <= _called_from(obj, "qb_2ch_miso_step")


_CORE_HARNESS = r"""
#include <stdio.h>
#include <string.h>
#include "PREFIX.h"
#include "qbilateral/ss.h"

/* The same coefficients as PREFIX.c, given to the core's generic block. */
COEFFICIENTS

int main(void)
{
    PREFIX_state st;
    qb_ss blk;
    double state[2 * NX], y[NIN], u[2], v[2];
    long k = 0, differ = 0;
    int i;

    if (qb_ss_init(&blk, NX, NIN, 2, A, B, C, D, state) != QB_OK)
        return 2;
    PREFIX_init(&st);
    for (;;) {
        for (i = 0; i < NIN; ++i)
            if (scanf("%lf", &y[i]) != 1)
                goto done;
        if (PREFIX_step(&st, y, u) != 0u)
            return 3; /* the recorded inputs stay within every limit */
        qb_ss_step(&blk, y, v);
        differ += memcmp(u, v, sizeof u) != 0;
        ++k;
    }
done:
    printf("samples=%ld differ=%ld\n", k, differ);
    return 0;
}
"""


def test_a_double_export_computes_what_the_core_block_computes(tmp_path):
    """Bit for bit, over 5000 recorded samples of 2ch-mimo-divided (11 states, 4 inputs):
    the unrolled loop keeps the core block's order of operations."""
    d = preset_design("2ch-mimo-divided")
    files = export_c(d, tmp_path / "e")
    s = d.discrete
    A, B, C, D = (np.atleast_2d(np.asarray(getattr(s, k), dtype=float)) for k in ("A", "B", "C", "D"))
    lit = lambda M: ", ".join("%.17g" % v for v in M.ravel())  # noqa: E731
    coef = "\n".join([f"#define NX {A.shape[0]}", f"#define NIN {B.shape[1]}",
                      *(f"static const double {k}[] = {{{lit(M)}}};" for k, M in (("A", A), ("B", B), ("C", -C), ("D", -D)))])  # fmt: skip
    prefix = default_name(d)
    src = tmp_path / "core_harness.c"
    src.write_text(_CORE_HARNESS.replace("PREFIX", prefix).replace("COEFFICIENTS", coef))
    module = [f for f in files if f.suffix == ".c" and f.name not in ("main.c", "ss.c")]  # (older exports shipped ss.c)
    sources = [src, *module, ROOT / "csrc" / "src" / "ss.c"]
    exe = compile_c(sources, tmp_path / "h", ["-O2", *STRICT, "-I", str(ROOT / "csrc" / "include")], cwd=tmp_path / "e")
    Y = recorded_inputs(d)
    r = run(exe, input_text="".join(" ".join(repr(float(v)) for v in row) + "\n" for row in Y))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.split() == [f"samples={len(Y)}", "differ=0"]
