"""Bad values (issue 8, section 6): every value is range-checked where it enters; a bad one
gets one line naming the parameter, its value and the valid range, exit status 2, never a
traceback and never a hang.  Each case below was observed as a traceback, a silent wrong
result or a hang before; the work-bound cases are checked *before* any algebra or any
allocation (the expensive step is replaced by one that fails the test if it is reached).

The CLI runs in this process (:func:`run_main`) so that the cases stay fast.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import traceback
from pathlib import Path

import pytest

import qbilateral.cli as cli
from qbilateral import ParameterError
from qbilateral.design import DesignParameters
from qbilateral.design.fourchannel import FourChannelGains
from qbilateral.experiments.scenarios import load_experiment, method_config
from qbilateral.sim import ScenarioConfig

ROOT = Path(__file__).resolve().parents[2]


def run_main(*args):
    """``qbilateral ARGS`` in this process: (exit status, stdout, stderr).  An exception
    escaping ``main`` is a traceback: status None and the formatted traceback as stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main([str(a) for a in args])
        except SystemExit as exc:  # argparse
            code = exc.code
        except BaseException:  # noqa: BLE001 - the point is to see it
            return None, out.getvalue(), err.getvalue() + traceback.format_exc()
    return code, out.getvalue(), err.getvalue()


def assert_one_line_exit_2(result, *needles):
    code, _, err = result
    assert code == 2, f"exit {code}: {err[-2000:]}"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def no_algebra(monkeypatch):
    """Fail the test if the exact synthesis starts (the refusal must come first)."""
    import importlib

    presets = importlib.import_module("qbilateral.design.presets")

    def boom(*a, **k):
        raise AssertionError("the exact synthesis started: the value was not refused before the algebra")

    monkeypatch.setattr(presets, "_synthesize", boom)


# ------------------------------------------------------------------ design options ----


@pytest.mark.parametrize(
    "args, needles",
    [
        (["design", "2ch-miso", "--ts", "1e-320"], ["ts must be", "[1e-9, 1] s", "1e-320"]),
        (["design", "2ch-miso", "--Jm", "1e-320"], ["Jm must be", "[1e-12, 1e6] kg m^2"]),
        (["design", "2ch-miso", "--Bm", "1e308"], ["Bm must be", "N m s/rad", "1e+308"]),
        (["design", "4ch-dob", "--kf", "1e308"], ["kf must be", "1/(kg m^2)"]),
        (["design", "2ch-miso", "--wc", "1e10"], ["wc must be", "[1e-6, 1e9] rad/s"]),
        (["design", "2ch-miso", "--tau-max", "1e-320"], ["tau_max must be", "N m"]),
        (["design", "2ch-miso", "--prewarp", "1e308"], ["prewarp must be", "rad/s"]),
        (["design", "2ch-miso", "--q-order", "100"], ["q_order must be an integer in [2, 8]", "100"]),
        (["design", "2ch-mimo-divided", "--q-order", "4"], ["q_order must be an integer in [2, 3] for the mimo-divided"]),
        (["design", "2ch-miso-divided", "--q-order", "5"], ["q_order must be an integer in [2, 4] for the miso-divided"]),
    ],
)
def test_design_option_out_of_range_is_refused_before_the_algebra(no_algebra, args, needles):
    assert_one_line_exit_2(run_main(*args), *needles)


def test_q_order_limits_still_design():
    """The largest allowed order of each formulation designs (the limits are not too tight)."""
    assert run_main("design", "2ch-miso", "--q-order", "8", "--q-zero-multiplicity", "7")[0] == 0
    assert run_main("design", "2ch-miso-divided", "--q-order", "4", "--q-zero-multiplicity", "2")[0] == 0


@pytest.mark.parametrize("field, value", [("wc", "700"), ("wc", True), ("Jm", "5e-5"), ("tau_max", True), ("w1", "500"), ("kp", [1.0])])
def test_design_parameters_refuse_booleans_and_strings(field, value):
    with pytest.raises(ParameterError) as exc:
        DesignParameters(**{field: value})
    assert exc.value.name == field


def test_design_parameters_store_floats():
    import numpy as np

    p = DesignParameters(wc=np.float64(500), Jm=1, q_order=np.int64(4), q_zero_multiplicity=3.0)
    assert type(p.wc) is float and type(p.Jm) is float and type(p.q_order) is int and p.q_zero_multiplicity == 3


@pytest.mark.parametrize("field", ["kp", "kd", "kf", "w_dob"])
def test_four_channel_gains_refuse_booleans_and_huge_values(field):
    for bad in (True, "7000", 1e308):
        with pytest.raises(ParameterError, match=f"^{field} must be"):
            FourChannelGains(**{field: bad})


def test_bounds_table_is_consistent():
    from qbilateral._errors import QUANTITIES, check_quantity

    for kind, b in QUANTITIES.items():
        assert 0 <= b.lo < b.hi < 1e30 or b.lo < 0 < b.hi, kind
        assert check_quantity("x", b.hi, kind) == b.hi
        with pytest.raises(ParameterError):
            check_quantity("x", b.hi * 10 if b.hi > 0 else 1.0, kind)
        for bad in (math.nan, math.inf, True, "1"):
            with pytest.raises(ParameterError):
                check_quantity("x", bad, kind)


# ---------------------------------------------------------------- analyze options ----


@pytest.mark.parametrize(
    "args, needles",
    [
        (["--true-Jm", "1e-320"], ["true-Jm must be", "kg m^2"]),
        (["--true-Jm", "0"], ["true-Jm must be", "got 0.0"]),  # was: silently the nominal value
        (["--true-Js", "-1"], ["true-Js must be"]),
        (["--true-Bs", "1e308"], ["true-Bs must be"]),
        (["--delay", "1000000"], ["delay must be an integer in [0, 100]"]),
    ],
)
def test_analyze_true_plant_and_delay_checked(no_algebra, args, needles):
    assert_one_line_exit_2(run_main("analyze", "2ch-miso", "--no-grid", *args), *needles)


def test_analyze_true_damping_zero_is_used_not_the_nominal():
    code, out, err = run_main("analyze", "2ch-miso", "--no-grid", "--json", "--true-Bm", "0", "--true-Jm", "7e-5")
    assert code == 0, err
    assert json.loads(out)["plant"]["Bm"] == 0.0 and json.loads(out)["plant"]["Jm"] == 7e-5


# ------------------------------------------------------------------ scenario values ----


def _nested(dotted, value):
    d: dict = {}
    *path, last = dotted.split(".")
    cur = d
    for p in path:
        cur = cur.setdefault(p, {})
    cur[last] = value
    return d


SCENARIO_BAD = [
    ("controller.wc", "1e3", "controller.wc must be a real number in [1e-6, 1e9] rad/s"),
    ("controller.wc", True, "controller.wc must be"),
    ("controller.Jm", "5.1e-5", "controller.Jm must be"),
    ("controller.q_order", 100, "controller.q_order must be an integer in [2, 8]"),
    ("timing.ts", 1e-320, "timing.ts must be a real number in [1e-9, 1] s"),
    ("timing.duration", 1e5, "work budget"),
    ("timing.duration", "10", "timing.duration must be"),
    ("timing.substeps", 123456789, "timing.substeps must be an integer in [1, 10000]"),
    ("timing.log_every", 10**6, "timing.log_every must be an integer in [1, 1000]"),
    ("plant.master.coulomb_velocity", 1e-320, "plant.master.coulomb_velocity must be"),
    ("plant.slave.inertia", 1e308, "plant.slave.inertia must be"),
    ("plant.master.omega0", 1e300, "plant.master.omega0 must be"),
    ("encoder.counts_per_rev", 1e308, "encoder.counts_per_rev must be an integer in [1, 9007199254740992]"),
    ("encoder.counts_per_rev", 2**60, "encoder.counts_per_rev must be"),
    ("evaluation.rfob_cutoff", 1e308, "evaluation.rfob_cutoff must be"),
    ("actuator.delay_samples", 10**9, "actuator.delay_samples must be an integer in [0, 100000]"),
    ("link.delay_samples", 10**9, "link.delay_samples must be an integer in [0, 100000]"),
    ("actuator.lag_cutoff_hz", 1e-320, "actuator.lag_cutoff_hz must be 0 or"),
    ("environment.stiffness", 1e308, "environment.stiffness must be"),
    ("environment.exponent", 1e3, "environment.exponent must be"),
    ("accelerometer.radius", 1e-320, "accelerometer.radius must be"),
    ("operator.motion.amplitude", 1e300, "operator.motion.amplitude must be"),
    ("operator.torque.amplitudes", [1e300], "operator.torque.amplitudes[0] must be"),
    ("feedforward.pseudo_derivative_cutoff", 1e308, "feedforward.pseudo_derivative_cutoff must be"),
]


@pytest.mark.parametrize("key, value, needle", SCENARIO_BAD, ids=[f"{k}={v!r}" for k, v, _ in SCENARIO_BAD])
def test_scenario_value_refused_where_it_enters(key, value, needle):
    """Checked when the scenario is read, before any design or simulation (nothing runs
    here: on the old code some of these allocated 16-51 GB or wrote Infinity)."""
    doc = {"timing": {"duration": 0.2}}
    top = _nested(key, value)
    for section, body in top.items():
        doc.setdefault(section, {}).update(body) if isinstance(body, dict) else doc.update(top)
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict(doc)
    assert needle in str(exc.value) and str(exc.value).startswith(key)


def test_log_memory_budget_names_log_every():
    """5e7 samples logged every sample: 9.6 GB of log, refused; every 10th: accepted."""
    big = {"timing": {"ts": 2e-4, "duration": 1e4, "substeps": 1}}
    with pytest.raises(ParameterError, match=r"^timing.log_every must be >= 5 .*memory budget of 2 GiB"):
        ScenarioConfig.from_dict(big)
    big["timing"]["log_every"] = 10
    assert ScenarioConfig.from_dict(big).timing.n_rows == 5_000_000


def test_nul_in_a_file_name_is_refused(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[operator]\nmodel = "torque"\n[operator.torque]\ntype = "csv"\nfile = "a\\u0000b.csv"\n')
    with pytest.raises(ParameterError, match="operator.torque.file must be a file name without NUL"):
        method_config(load_experiment(f))
    f.write_text('[experiment]\nbase = "a\\u0000b.toml"\n')
    with pytest.raises(ParameterError, match="experiment.base must be a file name"):
        load_experiment(f)
    with pytest.raises(ParameterError, match="scenario must be a file name"):
        load_experiment(str(tmp_path / "a\x00b.toml"))


def test_experiment_table_refuses_booleans_and_wrong_types(tmp_path):
    f = tmp_path / "e.toml"
    for text, needle in (
        ("[experiment]\nmethods = [true]\n", "experiment.methods"),
        ("[experiment]\ncase = true\n", "experiment.case"),
        ("[experiment]\nmethods = [{}]\n", "experiment.methods"),
        ("[experiment]\nbase = 3\n", "experiment.base"),
        ("controller = 5\n", "controller must be a table"),
    ):
        f.write_text(text)
        with pytest.raises(ParameterError, match=needle):
            method_config(load_experiment(f))


def test_operator_torque_csv_values_bounded(tmp_path):
    (tmp_path / "tq.csv").write_text("0,0\n1,1e300\n")
    f = tmp_path / "s.toml"
    f.write_text('[operator]\nmodel = "torque"\n[operator.torque]\ntype = "csv"\nfile = "tq.csv"\n')
    with pytest.raises(ParameterError, match=r"operator.torque.file \(torque column\) must be"):
        method_config(load_experiment(f))


# --------------------------------------------------------------- the command line ----


def _scenario(tmp_path, text):
    f = tmp_path / "s.toml"
    f.write_text("[timing]\nduration = 0.1\n" + text)
    return f


@pytest.mark.parametrize(
    "text, needle",
    [
        ('[controller]\nwc = "1e3"\n', "controller.wc must be"),  # was a TypeError traceback
        ("[controller]\nwc = true\n", "controller.wc must be"),  # was run as wc = 1 rad/s
        ("[evaluation]\nrfob_cutoff = 1e308\n", "evaluation.rfob_cutoff must be"),  # wrote Infinity
        ("[plant.master]\ncoulomb = 0.01\ncoulomb_velocity = 1e-320\n", "plant.master.coulomb_velocity must be"),
        ("[encoder]\ncounts_per_rev = 1e308\n", "encoder.counts_per_rev must be"),  # was accepted
    ],
)
def test_simulate_bad_scenario_one_line(tmp_path, monkeypatch, text, needle):
    import qbilateral.sim.core as core

    def no_run():
        raise AssertionError("the simulation started")

    monkeypatch.setattr(core.N, "lib", no_run)
    f = _scenario(tmp_path, text)
    assert_one_line_exit_2(run_main("simulate", f, "--out", tmp_path / "out"), needle)
    assert not (tmp_path / "out").exists()


def test_simulate_log_every_beyond_the_run_one_line(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text("[timing]\nduration = 0.1\nlog_every = 100000\n")  # was a ValueError traceback
    assert_one_line_exit_2(run_main("simulate", f, "--out", tmp_path / "out"), "timing.log_every must be an integer in [1, 500]")


def test_diverged_simulation_is_exit_2_one_line(tmp_path):
    """An unstable loop (a true inertia far below the nominal one): one line, exit 2.  With
    RK4 the state diverges; the adaptive integrator (the default) refuses the step count
    that the stiff plant (J = 1e-12) would need first: one line too."""
    f = tmp_path / "s.toml"
    f.write_text('[timing]\nduration = 0.1\nintegrator = "rk4"\n[plant.master]\ninertia = 1e-12\n')
    line = assert_one_line_exit_2(run_main("simulate", f, "--out", tmp_path / "out"), "diverged")
    assert "unstable" in line and not (tmp_path / "out").exists()
    f = _scenario(tmp_path, "[plant.master]\ninertia = 1e-12\n")
    assert_one_line_exit_2(run_main("simulate", f, "--out", tmp_path / "out"), "timing.rtol")
    assert not (tmp_path / "out").exists()


def test_file_system_errors_exit_2_with_the_path(monkeypatch, tmp_path):
    """An OSError anywhere in a command: exit 2, one line with the path (was exit 1)."""

    def denied(args):
        raise PermissionError(13, "Permission denied", str(tmp_path / "locked" / "x.png"))

    monkeypatch.setattr(cli, "_cmd_design", denied)
    line = assert_one_line_exit_2(run_main("design", "2ch-miso"), str(tmp_path / "locked" / "x.png"), "Permission denied")
    assert line.startswith("qbilateral design: error:")


def test_internal_error_is_exit_1(monkeypatch):
    def broken(args):
        raise RuntimeError("internal error: the C core refused parameters that passed the scenario checks (code -1)")

    monkeypatch.setattr(cli, "_cmd_design", broken)
    assert run_main("design", "2ch-miso")[0] == 1


def test_core_never_sees_an_overflowing_layout():
    """The workspace of the largest accepted delays and sub-steps stays a small positive size
    (the old '(code -2589934035)' was an int overflow of a 1e9-sample delay buffer)."""
    import ctypes

    from qbilateral.sim import build_params, design_for
    from qbilateral.sim import _native as N

    cfg = ScenarioConfig.from_dict({"timing": {"duration": 0.01, "substeps": 10_000},
                                    "actuator": {"delay_samples": 100_000}, "link": {"delay_samples": 100_000}})  # fmt: skip
    p, keep = build_params(cfg, design_for(cfg))
    n = N.lib().qb_sim_workspace_len(ctypes.byref(p))
    assert 0 < n < 2**27
    del keep


def test_numerical_warnings_do_not_break_the_one_line_error():
    """At extreme accepted values scipy warns (an ill-conditioned Lyapunov solve) before the
    sampled-loop check refuses the design: the refusal is still exactly one line.  (A
    subprocess: pytest would capture the warnings of an in-process run.)"""
    from cli_support import run_cli

    p = run_cli("design", "4ch-dob", "--kp", "1e18", "--Bs", "1e6", "--Bm", "1e-12")
    line = assert_one_line_exit_2((p.returncode, p.stdout, p.stderr), "ts must be a sample time at which the sampled loop is stable")
    assert "Warning" not in line


def test_numerical_warnings_after_a_success_are_one_line_each(monkeypatch):
    import warnings

    def warn_twice(args):
        for _ in range(2):
            warnings.warn("an ill-conditioned matrix\nsecond line", RuntimeWarning)
        return 0

    monkeypatch.setattr(cli, "_cmd_design", warn_twice)
    code, _, err = run_main("design", "2ch-miso")
    assert code == 0 and err.splitlines() == ["qbilateral design: warning: RuntimeWarning: an ill-conditioned matrix"]


def test_library_analyze_bounds_the_delay():
    from qbilateral.analysis import analyze

    with pytest.raises(ParameterError, match=r"^delay must be an integer in \[0, 100\]"):
        analyze(None, delay=10**6)  # refused before the design is even looked at


def test_design_help_states_the_ranges_from_the_bounds_table():
    code, out, _ = run_main("design", "--help")
    assert code == 0 and "[1e-12, 1e6] kg m^2" in out and "[1e-9, 1] s" in out and "2..8" in out



def test_errors_module_examples_hold():
    """The docstring examples of qbilateral._errors (the bounds messages) are what it does."""
    import doctest

    import qbilateral._errors as E

    res = doctest.testmod(E, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 2 and res.failed == 0


def test_non_finite_results_are_refused_not_written(monkeypatch):
    """A result that overflowed is one line and exit 2, never NaN/Infinity in a JSON document."""
    from qbilateral.design.result import ControllerDesign

    real = ControllerDesign.to_dict
    monkeypatch.setattr(ControllerDesign, "to_dict", lambda self: {**real(self), "x": [1.0, math.inf]})
    assert_one_line_exit_2(run_main("design", "2ch-miso", "--json"), "design must be a document of finite numbers", "x[1] = inf")


def test_preset_design_runs_within_the_work_budget(monkeypatch):
    """The last guard against a long exact design of a preset: the CLI's work budget
    (QBILATERAL_WORK_BUDGET_S) stops it with one line and exit 2."""
    import importlib
    import time

    presets = importlib.import_module("qbilateral.design.presets")
    real = presets._synthesize

    def slow(*a, **k):
        time.sleep(3)  # stands for algebra that runs long (interruptible, as sympy's is)
        return real(*a, **k)

    monkeypatch.setattr(presets, "_synthesize", slow)
    monkeypatch.setenv("QBILATERAL_WORK_BUDGET_S", "0.5")
    t0 = time.perf_counter()
    assert_one_line_exit_2(run_main("design", "2ch-miso"), "design parameters must be", "work budget of 0.5 s")
    assert time.perf_counter() - t0 < 2.5


@pytest.mark.parametrize("J, B", [(1e-320, 1e-4), (0.0, 1e-4), (1e7, 1e-4), (5e-5, 1e308), (5e-5, -1.0), (True, 1e-4)])
def test_actuator_from_python_checks_the_physical_ranges(J, B):
    """Library callers get the CLI's ranges too (J = 1e-320 reached numpy errors before)."""
    from qbilateral.design import Actuator

    with pytest.raises(ParameterError) as exc:
        Actuator(J, B, "m")
    assert exc.value.name in ("Jm", "Bm")


def test_custom_design_keeps_the_torque_limit():
    """A custom design carries tau_max into its parameters (an export then clamps at the
    limit asked for, not at the default 2.23 N m)."""
    from qbilateral.design import DesignParameters, custom_design, lowpass

    q = lowpass(700.0, 3, 2)
    d = custom_design("mimo", [[q, 0], [0, q]], params=DesignParameters(tau_max=1.5))
    assert d.parameters["tau_max"] == 1.5
