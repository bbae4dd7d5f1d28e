"""What ``import qbilateral`` and the CLI's start import, and that the lazy public names are
the objects they were (issue 13, "Speed": ``import qbilateral`` under 0.3 s).

No timing here (a loaded host would make it flaky): the tests assert on ``sys.modules`` of
fresh interpreters, which is what the time is made of (sympy alone imports in about 0.4 s;
benchmarks/import_speed.py measures the times).  Each check runs in its own subprocess, so
that nothing this test process imported hides an import.
"""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src" / "qbilateral"

#: libraries that a light start must not import (top-level package names); scipy covers
#: scipy.linalg and scipy.signal, dask covers distributed's dependency
HEAVY = ("numpy", "scipy", "sympy", "mpmath", "flint", "control", "matplotlib", "pyarrow", "dask", "distributed", "tqdm")

#: the packages whose public names are resolved on first use
LAZY_PACKAGES = ("qbilateral", "qbilateral.design", "qbilateral.analysis", "qbilateral.sim", "qbilateral.device", "qbilateral.sweep")


def _python(code: str, *args, timeout=120):
    """Run ``python -c code args`` in a fresh interpreter (this process's environment: the
    same qbilateral); returns the CompletedProcess."""
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout)


def _modules_after(statement: str) -> set:
    """The top-level names in sys.modules of a fresh interpreter after ``statement``."""
    code = f"{statement}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    p = _python(code)
    assert p.returncode == 0, p.stderr
    return {m.split(".")[0] for m in json.loads(p.stdout.splitlines()[-1])}


@pytest.mark.parametrize(
    "statement",
    [
        "import qbilateral",
        "import qbilateral.sim",
        "import qbilateral.design, qbilateral.analysis, qbilateral.device, qbilateral.sweep, qbilateral.schemas",
        "from qbilateral import ParameterError, __version__",
    ],
)
def test_import_loads_no_heavy_library(statement):
    assert not _modules_after(statement) & set(HEAVY)


#: runs ``python -m qbilateral ARGS`` and writes sys.modules at the process's exit to a file
#: (at the interpreter's exit, or at the os._exit with which ``design`` ends)
CLI_PROBE = """
import atexit, json, os, runpy, sys
out, args = sys.argv[1], sys.argv[2:]
write = lambda: open(out, "w").write(json.dumps(sorted(sys.modules)))
atexit.register(write)
real_exit = os._exit
def probe_exit(code):
    write()
    real_exit(code)
os._exit = probe_exit
sys.argv = ["qbilateral", *args]
runpy.run_module("qbilateral", run_name="__main__", alter_sys=True)
"""


def _cli_modules(tmp_path, *args) -> set:
    """Top-level names in sys.modules when ``qbilateral ARGS`` exits (status 0)."""
    out = tmp_path / "modules.json"
    p = _python(CLI_PROBE, str(out), *args)
    assert p.returncode == 0, p.stderr
    return {m.split(".")[0] for m in json.loads(out.read_text())}


@pytest.mark.parametrize("args", [("--version",), ("--help",), ("design", "--help")], ids=" ".join)
def test_cli_start_loads_no_heavy_library(tmp_path, args):
    """Building the parser (every subcommand with the design options' help, which reads the
    parameter table and the default DesignParameters) costs no numpy, sympy, scipy, ..."""
    assert not _cli_modules(tmp_path, *args) & set(HEAVY)


@pytest.mark.parametrize("preset", ["4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided"])
def test_design_command_imports_only_what_the_design_needs(tmp_path, preset):
    """``qbilateral design PRESET --json`` needs python-flint (the exact synthesis), numpy
    and scipy.linalg (balancing, the sampled-loop check); not sympy (0.3 s of import: the
    exact layer is FLINT's, sympy only makes the sympy forms, LaTeX), mpmath, python-control,
    matplotlib, scipy.signal, pyarrow, dask or tqdm.  Every preset (their exact paths differ)."""
    out = tmp_path / "modules.json"
    p = _python(CLI_PROBE, str(out), "design", preset, "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["preset"] == preset
    modules = set(json.loads(out.read_text()))
    tops = {m.split(".")[0] for m in modules}
    assert {"flint", "numpy"} <= tops  # the probe sees the imports (the design ran)
    assert not tops & {"sympy", "mpmath", "control", "matplotlib", "pyarrow", "dask", "distributed", "tqdm"}
    assert "scipy.signal" not in modules


def test_custom_q_and_unsampled_designs_import_no_sympy(tmp_path):
    """The other design paths: a --q-file Q (the parser builds the elements itself, never
    through sympy) and ``design(..., ts=None)`` (no discretization, no sampled-loop check)."""
    q = tmp_path / "q.json"
    qp = "(2*700**2*s + 700**3)/(s**3 + 1400*s**2 + 2*700**2*s + 700**3)"
    q.write_text(json.dumps({"Q": [[0, "-" + qp], ["-" + qp, 0]]}))
    out = tmp_path / "modules.json"
    p = _python(CLI_PROBE, str(out), "design", "2ch-miso", "--json", "--q-file", str(q))
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["controller"]["order"] == 2
    tops = {m.split(".")[0] for m in json.loads(out.read_text())}
    assert "flint" in tops and not tops & {"sympy", "mpmath"}
    tops = _modules_after("from qbilateral import design\nfor p in ('2ch-mimo', '2ch-miso-divided'): design(p, ts=None).to_dict()")
    assert "flint" in tops and not tops & {"sympy", "mpmath"}


def test_first_use_of_a_name_imports_its_module():
    """The other side of the laziness: the name works, and brings its library with it."""
    code = (
        "import sys, qbilateral\n"
        "assert 'sympy' not in sys.modules\n"
        "p = qbilateral.DesignParameters(wc=500.0)\n"
        "assert p.wc == 500.0 and 'qbilateral.design.presets' in sys.modules\n"
        "assert qbilateral.PRESETS is sys.modules['qbilateral.design.presets'].PRESETS\n"
    )
    p = _python(code)
    assert p.returncode == 0, p.stderr


def test_a_name_is_bound_when_its_module_loads():
    """As the eager ``from .core import simulate`` did: the package's name is the module's
    object as the module defined it, even when the module's attribute was replaced before
    the package's name was first used (a test's monkeypatch, undone later, must not leak)."""
    code = (
        "import qbilateral.sim.core as core\n"
        "real = core.simulate\n"
        "core.simulate = None\n"
        "import qbilateral.sim\n"
        "assert qbilateral.sim.simulate is real, qbilateral.sim.simulate\n"
    )
    p = _python(code)
    assert p.returncode == 0, p.stderr


# --- the public names are the objects of their modules, in every import order ----------

#: imports that bind a submodule whose name is also a public function of its package
#: (qbilateral.design, qbilateral.analysis.analyze / .stability), and others around them
ORDER_STEPS = (
    "import qbilateral.design.presets",
    "import qbilateral.analysis.analyze",
    "import qbilateral.analysis.stability",
    "from qbilateral.design import design as _d",
    "import qbilateral.cli",
    "import qbilateral.sim.core",
    "import qbilateral",
)

CHECK_NAMES = """
import inspect, sys
from qbilateral import design
from qbilateral.analysis import analyze, stability
import qbilateral, qbilateral.analysis
presets = sys.modules["qbilateral.design.presets"]
assert inspect.isfunction(design) and design is presets.design is qbilateral.design, design
assert qbilateral.design.__module__ == "qbilateral.design.presets"
assert analyze is sys.modules["qbilateral.analysis.analyze"].analyze is qbilateral.analysis.analyze, analyze
assert stability is sys.modules["qbilateral.analysis.stability"].stability is qbilateral.analysis.stability, stability
assert inspect.ismodule(sys.modules["qbilateral.design"]) and sys.modules["qbilateral.design"].design is design
"""


def _orders():
    """The steps rotated to start with a submodule whose name clashes (presets' package,
    analysis.analyze), with ``from qbilateral.design import design`` and with the CLI; and
    all reversed (``import qbilateral`` first).  (About a second of CPU each: sympy.)"""
    orders = [ORDER_STEPS[i:] + ORDER_STEPS[:i] for i in (0, 1, 3, 4)]
    return orders + [tuple(reversed(ORDER_STEPS))]


def test_public_functions_survive_every_import_order():
    """``from qbilateral import design`` is the function whichever module was imported first
    (the import system binds a loaded subpackage ``qbilateral.design`` over the function of
    the same name; see qbilateral._LazyPackage).  The orders run in parallel processes."""
    procs = [
        (order, subprocess.Popen([sys.executable, "-c", "\n".join(order) + "\n" + CHECK_NAMES], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True))  # fmt: skip
        for order in _orders()
    ]
    failed = []
    for order, proc in procs:
        _, err = proc.communicate(timeout=300)
        if proc.returncode != 0:
            failed.append((order, err.strip().splitlines()[-3:]))
    assert not failed, failed


def test_every_public_name_is_its_modules_object():
    """Each name of ``__all__`` of the lazy packages is the very object of the module the
    package takes it from (classes stay classes: isinstance and help() work), ``dir()`` lists
    it, and a name the package does not have is an AttributeError."""
    code = """
import importlib, inspect, pydoc, sys
failures = []
for pkg_name in sys.argv[1:]:
    pkg = importlib.import_module(pkg_name)
    for name in pkg.__all__:
        obj = getattr(pkg, name)
        where = pkg._EXPORTS.get(name)
        if where is not None:
            source = importlib.import_module(pkg_name + "." + where)
            if getattr(source, name) is not obj:
                failures.append((pkg_name, name, "not the object of " + source.__name__))
        if name not in dir(pkg):
            failures.append((pkg_name, name, "not in dir()"))
    try:
        pkg.no_such_name
        failures.append((pkg_name, "no_such_name", "resolved"))
    except AttributeError:
        pass
import qbilateral
p = qbilateral.DesignParameters()
assert isinstance(p, qbilateral.DesignParameters) and inspect.isclass(qbilateral.ControllerDesign)
assert "Design a preset controller" in pydoc.render_doc(qbilateral.design)
assert "DesignParameters" in pydoc.render_doc(qbilateral)
print(failures)
assert not failures
"""
    p = _python(code, *LAZY_PACKAGES, timeout=300)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]


def _type_checking_imports(path: Path) -> dict:
    """Public name -> relative module of the ``if TYPE_CHECKING:`` imports of an __init__.py."""
    names = {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom), ast.dump(imp)
                for alias in imp.names:
                    names[alias.asname or alias.name] = imp.module
    return names


@pytest.mark.parametrize("package", LAZY_PACKAGES)
def test_type_checkers_see_the_lazy_names(package):
    """The ``if TYPE_CHECKING:`` imports (what static checkers and IDEs read) name exactly
    the lazy table's names, each from the module the table resolves it from."""
    path = SRC.joinpath(*package.split(".")[1:], "__init__.py")
    tree = ast.parse(path.read_text())
    table = next(
        ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets)
    )
    assert _type_checking_imports(path) == table
