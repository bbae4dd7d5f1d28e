"""The seam between the public C API and the integrators' internals (docs/sim.md): the public
header documents parameters, ports, signals and functions only; the fast paths are private
accelerators (their data in csrc/src/sim_internal.h, their choice an internal enum), and the
test-only switch to the general path is an internal entry point, not a parameter."""

from __future__ import annotations

import ctypes
import re
import subprocess

import pytest

from qbilateral.experiments.scenarios import load_experiment, method_config
from qbilateral.sim import build_params
from qbilateral.sim import _native as N

from sim_support import CSRC, ROOT, RUN_FORCE_GENERAL, cc, native, run_opts  # noqa: F401 (fixtures)

SIM_H = CSRC / "include" / "qbilateral" / "sim.h"


def _code(path):
    """The C source without its comments."""
    src = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
    return re.sub(r"//[^\n]*", "", src)


#: Names of the integrators' internals (fast-path maps and modes, the adaptive integrator's
#: state, the test switch) that must not appear in the public header's code.
INTERNALS = ("qb_sim_linstep", "qb_sim_linperiod", "QB_SIM_POLY_LEN", "QB_SIM_BAND_PARAMS", "fast", "fric_thr",
             "fric_iden", "fric_lin", "lin_m", "lin_free", "lin_contact", "lin_tab", "lin_msub", "mband_om",
             "mband_end", "op_var", "op_e", "press_k", "ode_x", "ode_h", "ode_mode", "n_ode",
             "force_general", "wgrid")  # fmt: skip


def test_public_header_has_no_integrator_internals():
    code = _code(SIM_H)
    found = [name for name in INTERNALS if re.search(rf"\b{name}\b", code)]
    assert not found, f"sim.h exposes internals: {found}"
    assert re.search(r"typedef\s+struct\s+qb_sim\s+qb_sim\s*;", code)
    assert not re.search(r"struct\s+qb_sim\s*\{", code)


def test_qb_sim_is_opaque_and_its_storage_holds_it(cc, native, tmp_path):
    # sizeof of the opaque type does not compile against the public header ...
    bad = tmp_path / "bad.c"
    bad.write_text('#include "qbilateral/sim.h"\nint f(void) { return (int)sizeof(qb_sim); }\n')
    res = subprocess.run([cc, "-std=c99", f"-I{CSRC / 'include'}", "-c", str(bad), "-o", str(tmp_path / "bad.o")],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode != 0 and "incomplete" in res.stderr, res.stderr
    # ... and the public storage type is large enough for the library's state
    good = tmp_path / "good.c"
    good.write_text('#include <stdio.h>\n#include "qbilateral/sim.h"\n'
                    'int main(void) { printf("%d\\n", (int)sizeof(qb_sim_storage)); return 0; }\n')  # fmt: skip
    res = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", f"-I{CSRC / 'include'}", str(good),
                          "-o", str(tmp_path / "good")], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    storage = int(subprocess.run([str(tmp_path / "good")], capture_output=True, text=True).stdout)
    assert 0 < native.qb_sim_state_size() <= storage


@pytest.mark.parametrize("name", ["sim.c", "sim_linear.c", "sim_pwl.c", "sim_grid.c", "sim_rk4.c", "sim_ode.c", "sim_expo.c", "sim_expo_maps.c", "sim_expo_bound.c", "sim_expo_event.c"])
def test_fast_path_is_named_not_numbered(name):
    code = _code(CSRC / "src" / name)
    bare = re.findall(r"\bfast\s*(?:==|!=|>=|<=|>|<|=)\s*\d", code) + re.findall(r"!\s*s->fast\b", code)
    assert not bare, f"{name}: the fast path compared with a number: {bare}"


def test_force_general_is_not_a_parameter():
    assert "force_general" not in [f[0] for f in N.SimParams._fields_]
    assert "force_general" not in _code(SIM_H)


def test_internal_entry_point_forces_the_general_path(native):
    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 1)
    cfg = cfg.replace(**{"timing.duration": 0.2, "timing.integrator": "rk4"})  # RK4's fast paths
    p, keep = build_params(cfg, des)
    total = int(p.n_samples) * int(p.substeps)
    rc, rows, out, stats = run_opts(p, 0)
    assert rc == N.QB_OK and rows == int(native.qb_sim_n_rows(ctypes.byref(p)))
    assert stats[0] < total and stats[1] < total  # the fast path ran ...
    rc, rows, gen, stats = run_opts(p, RUN_FORCE_GENERAL)
    assert rc == N.QB_OK and stats[:2] == [total, total]  # ... and the flag forbids it
    assert abs(out[1] - gen[1]).max() < 1e-12  # th_m: the same RK4
    rc, *_ = run_opts(p, 1 << 7)  # a flag this core does not know
    assert rc == N.QB_EINVAL and keep is not None


def test_sign_u_minus_c_y_is_applied_in_one_place(native):
    # the core's controller gets -C, -D of the design, through N.applied_output_matrices only
    import numpy as np

    cfg, des = method_config(load_experiment(ROOT / "scenarios" / "case1_aluminium.toml"), 2)
    p, keep = build_params(cfg, des)
    C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (des.discrete.C, des.discrete.D))
    got_c = np.ctypeslib.as_array(p.ctrl.C, shape=C.shape)
    got_d = np.ctypeslib.as_array(p.ctrl.D, shape=D.shape)
    assert np.array_equal(got_c, -C) and np.array_equal(got_d, -D) and keep is not None
    Cn, Dn = N.applied_output_matrices(C, D)
    assert np.array_equal(Cn, -C) and np.array_equal(Dn, -D) and Cn.flags.c_contiguous
    # no second negation of a controller's output matrices in the simulator's modules
    assert _negations_of_c_d(ROOT / "src" / "qbilateral" / "sim") == [("_native.py", "applied_output_matrices")] * 2


def _negations_of_c_d(directory):
    """(file, innermost enclosing function) of every unary minus applied to C or D (a name,
    an attribute .C/.D, or a call whose first argument is one) in the modules' code."""
    import ast

    def is_cd(node):
        if isinstance(node, ast.Call) and node.args:
            node = node.args[0]
        return (isinstance(node, ast.Name) and node.id in ("C", "D")) or (
            isinstance(node, ast.Attribute) and node.attr in ("C", "D"))

    found = []

    def visit(node, fname, where):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            where = node.name
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub) and is_cd(node.operand):
            found.append((fname, where))
        for child in ast.iter_child_nodes(node):
            visit(child, fname, where)

    for path in sorted(directory.glob("*.py")):
        visit(ast.parse(path.read_text()), path.name, None)
    return found
