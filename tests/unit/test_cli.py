"""The CLI: JSON documents, LaTeX, figures, and one-line errors with exit status 2."""

import json
import os

import numpy as np
import pytest

from cli_support import run_cli

PRESETS = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")
INPUTS = {
    "4ch-dob": ["th_m", "th_s"],
    "2ch-miso": ["th_m - th_s"],
    "2ch-mimo": ["th_m", "th_s"],
    "2ch-miso-divided": ["acc_m - acc_s", "th_m - th_s"],
    "2ch-mimo-divided": ["acc_m", "acc_s", "th_m", "th_s"],
}


@pytest.mark.parametrize("preset", PRESETS)
def test_design_json_document(preset):
    r = run_cli("design", preset, "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    c = doc["controller"]
    assert doc["preset"] == preset and c["inputs"] == INPUTS[preset]
    assert c["outputs"] == ["tau_m", "tau_s"] and c["sign"] == "u = -C y"
    assert len(c["tf"]) == 2 and all(len(row) == len(c["inputs"]) for row in c["tf"])
    A, B, C, D = (np.array(c["ss"][k]) for k in "ABCD")
    assert A.shape == (c["order"], c["order"]) and B.shape == (c["order"], len(c["inputs"]))
    assert c["discrete"]["ts"] == 0.0002 and c["discrete"]["method"] == "tustin"
    # the state space and the tf describe the same controller (at s = 300j)
    sv = 300j
    G = C @ np.linalg.solve(sv * np.eye(len(A)) - A, B) + D
    for i in range(2):
        for j in range(len(c["inputs"])):
            t = c["tf"][i][j]
            assert np.isclose(np.polyval(t["num"], sv) / np.polyval(t["den"], sv), G[i, j], rtol=1e-8)


def test_design_miso_tf_is_39():
    doc = json.loads(run_cli("design", "2ch-miso", "--json").stdout)
    t = doc["controller"]["tf"][0][0]
    # wc^2 (J s + B)(2 s + wc) / (2 s (s + 2 wc)), monic denominator
    wc, J, B = 700.0, 5.1e-5, 1.77e-4
    num = np.polymul([J, B], [2, wc]) * wc**2 / 2
    assert np.allclose(t["num"], num, rtol=1e-14) and np.allclose(t["den"], [1, 2 * wc, 0], rtol=1e-14)
    assert doc["controller"]["tf"][1][0]["num"] == [-x for x in t["num"]]


def test_design_latex_lists_the_eight_divided_mimo_controllers():
    r = run_cli("design", "2ch-mimo-divided", "--latex")
    assert r.returncode == 0
    lines = [l for l in r.stdout.splitlines() if l.startswith("C^")]
    assert len(lines) == 8 and all("\\frac" in l for l in lines)


def test_analyze_json_and_plots(tmp_path):
    r = run_cli("analyze", "2ch-miso", "--json", "--plot", str(tmp_path))
    assert r.returncode == 0, r.stderr
    a = json.loads(r.stdout)
    for key in ("stable", "closed_loop_poles", "design_Q", "realized_Q", "max_realized_minus_design_Q", "dc_gains"):
        assert key in a
    assert a["stable"] is True
    assert a["dc_gains"]["bilateral"] == [[0.0, 0.0, -1.0], [0.5, 0.5, 0.0], [0.5, 0.5, 0.0]]
    assert a["bilateral_columns"] == ["d1", "d2", "xi[th_m - th_s]"]
    assert a["max_realized_minus_design_Q"] > 0.4
    pngs = sorted(os.listdir(tmp_path))
    assert "2ch-miso_bilateral.png" in pngs and "2ch-miso_q.png" in pngs
    assert all(os.path.getsize(tmp_path / f) > 5000 for f in pngs)


def test_analyze_with_wrong_plant_changes_the_realized_q():
    a = json.loads(run_cli("analyze", "2ch-mimo", "--json", "--no-grid", "--true-Jm", "8e-5").stdout)
    assert a["plant"]["Jm"] == 8e-5 and a["max_realized_minus_design_Q"] > 1e-3


@pytest.mark.parametrize(
    "args,needle",
    [
        (["design", "2ch-miso", "--Jm", "-1"], "Jm must be a real number in [1e-12, 1e6] kg m^2, got -1.0"),
        (["design", "2ch-miso", "--wc", "0"], "wc must be a real number in [1e-6, 1e9] rad/s, got 0.0"),
        (["design", "2ch-miso-divided", "--w2", "800"], "w2 must be < w1 (= 700 rad/s)"),
        (["design", "nope"], "invalid choice: 'nope'"),
        (["design", "2ch-miso", "--wc", "20000"], "wc must be < pi/ts = 15708 rad/s"),
        (["design", "2ch-miso", "--q-zero-multiplicity", "3"], "q_zero_multiplicity must be an integer in [1, 2], got 3"),
        (["design", "2ch-miso", "--discretize", "euler"], "discretize must be one of tustin, zoh"),
        (["design", "2ch-miso", "--ts=-1e-4"], "ts must be a real number in [1e-9, 1] s"),
        (["analyze", "2ch-miso", "--delay", "-1"], "delay must be an integer in [0, 100]"),
        (["design", "2ch-miso", "--wc", "abc"], "invalid float value: 'abc'"),
    ],
)
def test_bad_input_one_line_exit_2_no_traceback(args, needle):
    r = run_cli(*args)
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_design_from_a_q_file_equals_the_preset_with_that_cutoff(tmp_path):
    q = "(2*500**2*s + 500**3)/(s**3 + 1000*s**2 + 2*500**2*s + 500**3)"
    f = tmp_path / "q.json"
    f.write_text(json.dumps({"Q": [[0, f"-({q})"], [{"num": [-2 * 500**2, -(500**3)], "den": [1, 1000, 2 * 500**2, 500**3]}, 0]]}))
    mine = json.loads(run_cli("design", "2ch-mimo", "--q-file", str(f), "--json").stdout)
    ref = json.loads(run_cli("design", "2ch-mimo", "--wc", "500", "--json").stdout)
    assert mine["preset"] == "custom" and mine["controller"]["inputs"] == ref["controller"]["inputs"]
    assert mine["controller"]["tf"] == ref["controller"]["tf"]
    r = run_cli("design", "2ch-miso-divided", "--q-file", str(f))
    assert r.returncode == 2 and "q-file must be a JSON object with exactly the keys Q1, Q2" in r.stderr
    r = run_cli("design", "4ch-dob", "--q-file", str(f))
    assert r.returncode == 2 and "4ch-dob has no Q" in r.stderr


def test_export_safety_limits_from_the_command_line(tmp_path):
    """--tau-max (a design option), --tau-rate-max, --th-max, --th-step-max, --acc-max and
    --acc-step-max reach the exported module's qb_safety_config; a bad one names its option."""
    from qbilateral.cli import main

    out = tmp_path / "e"
    rc = main(["export", "2ch-miso-divided", "--out", str(out), "--tau-max", "1.5", "--tau-rate-max", "1000",
               "--th-max", "5", "--th-step-max", "0.01", "--acc-max", "2e4", "--acc-step-max", "inf"])  # fmt: skip
    assert rc == 0
    src = (out / "qb_2ch_miso_divided.c").read_text()
    assert ".sensor_abs_max = {20000.0, 5.0}" in src
    assert ".sensor_step_max = {INFINITY, 0.01}" in src
    assert ".tau_max = {1.5, 1.5}" in src and ".tau_rate_max = {1000.0, 1000.0}" in src
    for flag, bad in (("--th-max", "-1"), ("--tau-rate-max", "nan"), ("--acc-step-max", "0"), ("--tau-max", "0")):
        r = run_cli("export", "2ch-miso-divided", "--out", str(tmp_path / "x"), flag, bad)
        assert r.returncode == 2 and r.stderr.startswith(f"qbilateral export: error: {flag[2:].replace('-', '_') if flag == '--tau-max' else flag[2:]} must be"), r.stderr
        assert not (tmp_path / "x").exists()


def test_version_and_bare_usage():
    from qbilateral import __version__

    r = run_cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"qbilateral {__version__}"
    r = run_cli()
    assert r.returncode == 0 and r.stdout.startswith("usage: qbilateral") and "design" in r.stdout and not r.stderr


# --- options that do not apply to the chosen preset (issue 13, item 6) -------------------

_Q500 = "(2*500**2*s + 500**3)/(s**3 + 1000*s**2 + 2*500**2*s + 500**3)"


@pytest.mark.parametrize(
    "args, flag, users",
    [
        (("design", "4ch-dob", "--wc", "500", "--w1", "100"), "--wc", "2ch-miso, 2ch-mimo"),
        (("design", "2ch-miso", "--w1", "100"), "--w1", "2ch-miso-divided, 2ch-mimo-divided"),
        (("design", "2ch-mimo-divided", "--wc12", "600"), "--wc12", "2ch-miso, 2ch-mimo"),
        (("design", "2ch-miso-divided", "--kp", "5000"), "--kp", "4ch-dob"),
        (("analyze", "2ch-mimo", "--g-pd", "1000", "--no-grid"), "--g-pd", "4ch-dob"),
        (("export", "4ch-dob", "--q-order", "4", "--out", "never-made"), "--q-order", "2ch-miso, 2ch-mimo, 2ch-miso-divided"),
    ],
)
def test_an_option_the_preset_does_not_use_is_refused(args, flag, users):
    """Before: the option was silently ignored (exit 0).  Now one line, exit 2, naming the
    option, the preset and the presets that use it."""
    r = run_cli(*args)
    assert r.returncode == 2, r.stdout
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert f"{flag} must be left out with preset {args[1]}" in line and users in line
    assert not os.path.exists("never-made")


def test_filter_options_are_refused_with_a_q_file(tmp_path):
    """Your own Q replaces the Q' filter: --wc, --q-order, ... would be silently ignored."""
    f = tmp_path / "q.json"
    f.write_text(json.dumps({"Q": [[0, f"-({_Q500})"], [f"-({_Q500})", 0]]}))
    for opt in (("--wc", "300"), ("--q-order", "4"), ("--q-family", "binomial"), ("--q-zero-multiplicity", "1")):
        r = run_cli("design", "2ch-miso", "--q-file", str(f), *opt)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (opt, r.stderr)
        assert f"{opt[0]} must be left out with --q-file" in r.stderr


def test_options_every_preset_uses_stay_accepted(tmp_path):
    """The plant, the sampling and the torque limit apply to every preset and to a --q-file;
    --wc with --wc12 on a 2ch preset is used (wc21 defaults to wc)."""
    common = ("--Jm", "6e-5", "--Bm", "2e-4", "--Js", "6e-5", "--Bs", "2e-4", "--ts", "1e-4",
              "--discretize", "tustin", "--prewarp", "100", "--tau-max", "1.5")  # fmt: skip
    for preset in ("4ch-dob", "2ch-miso"):
        r = run_cli("design", preset, *common, "--json")
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["parameters"]["tau_max"] == 1.5
    r = run_cli("design", "2ch-mimo", "--wc", "500", "--wc12", "600", "--json")
    assert r.returncode == 0, r.stderr
    f = tmp_path / "q.json"
    f.write_text(json.dumps({"Q": [[0, f"-({_Q500})"], [f"-({_Q500})", 0]]}))
    r = run_cli("design", "2ch-miso", "--q-file", str(f), *common, "--json")
    assert r.returncode == 0, r.stderr
    # the torque limit reaches the design document (and so the exported clamp)
    assert json.loads(r.stdout)["parameters"]["tau_max"] == 1.5


def test_the_check_follows_design_parameters_as_dict():
    """One vocabulary: an option is accepted for a preset exactly when
    DesignParameters.as_dict(formulation) lists its field (in either cutoff configuration)."""
    from qbilateral.cli import _DESIGN_OPTIONS, _used_fields
    from qbilateral.design import PRESETS, DesignParameters

    for preset, (formulation, _, _) in PRESETS.items():
        listed = set(DesignParameters().as_dict(formulation)) | set(DesignParameters(wc12=1.0).as_dict(formulation))
        for _, dest, _, _ in _DESIGN_OPTIONS:
            assert (dest in _used_fields(preset)) == (dest in listed), (preset, dest)


# --- units on every option's help (issue 13, item 8) ---------------------------------------

#: The rule: every option's help states its unit in brackets ([rad/s], [kg m^2], ...), or
#: says in brackets what the value is when it has no unit: [unitless] (a count, an order, a
#: number), [name] (one of a set of words), [path] (a file or directory), [flag] (no value).
HELP_TAGS = {
    "rad/s", "rad", "rad/s^2", "s", "kg m^2", "N m s/rad", "N m/rad", "N m", "N m/s", "1/s^2", "1/s", "1/(kg m^2)",
    "samples", "unitless", "name", "path", "flag", "address",
}  # fmt: skip


def _all_actions():
    import argparse

    from qbilateral.cli import build_parser

    parser = build_parser()
    yield "qbilateral", parser
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield f"qbilateral {name}", sub


def test_every_option_help_states_a_unit_or_what_it_is():
    import argparse
    import re

    missing = []
    for prog, p in _all_actions():
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            tags = set(re.findall(r"\[([^\[\]]+)\]", a.help or ""))
            if not tags & HELP_TAGS:
                missing.append(f"{prog} {'/'.join(a.option_strings) or a.dest}: {a.help!r}")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize("command", ["analyze", "export"])
def test_help_prints_units(command):
    r = run_cli(command, "--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    assert "--true-Jm TRUE_JM true plant master inertia [kg m^2]" in text or command != "analyze"
    assert "--out DIR directory" in text or command != "export"
    assert "[flag]" in text and "[path]" in text


@pytest.mark.parametrize("float32", [False, True])
def test_export_help_names_every_file_export_writes(tmp_path, float32):
    """The export help listed PREFIX.h, PREFIX.c, main.c, Makefile but not the qbilateral/
    runtime files it also writes."""
    from qbilateral.cli import build_parser, main

    out = tmp_path / "e"
    assert main(["export", "2ch-miso", "--out", str(out), "--name", "ctl"] + (["--float32"] if float32 else [])) == 0
    written = sorted(str(p.relative_to(out)).replace(os.sep, "/") for p in out.rglob("*") if p.is_file())
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices["export"]
    help_out = " ".join(next(a for a in sub._actions if a.dest == "out").help.split())
    for rel in written:
        assert rel.replace("ctl.", "PREFIX.") in help_out, rel


def _run_program(tmp_path, handler_body: str):
    """``qbilateral design 2ch-mimo`` in a child process whose design handler is replaced by
    ``handler_body`` (the Ctrl-C situations below, without timing).  Run with ``-m`` as
    ``python -m qbilateral`` is: ``python -c`` leaves through another path of CPython's exit
    (it calls exit() from the SystemExit handler) that does not show the fault."""
    import subprocess
    import sys

    (tmp_path / "qb_program_probe.py").write_text(
        "import qbilateral.cli as cli\n"
        f"def handler(args):\n    {handler_body}\n"
        "cli._cmd_design = handler\n"
        "cli.program()\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p))
    return subprocess.run([sys.executable, "-m", "qb_program_probe", "design", "2ch-mimo"],
                          capture_output=True, text=True, timeout=120, env=env)  # fmt: skip


def test_ctrl_c_inside_exec_of_a_string_still_exits_130(tmp_path):
    """A Ctrl-C that lands in ``exec`` of a string (scipy.stats builds methods so while it is
    imported lazily mid-run) sets CPython's "unhandled KeyboardInterrupt" flag although the
    CLI handles it; ``sys.exit(main())`` then ended with SIGINT (status -2; seen in CI)."""
    p = _run_program(tmp_path, "exec('raise KeyboardInterrupt')")
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert p.stderr.strip().splitlines() == ["qbilateral design: interrupted; no output file was written"], p.stderr


def test_ctrl_c_inside_an_extension_import_is_an_interrupt_not_an_internal_error(tmp_path):
    """pybind11 turns a KeyboardInterrupt during a module's initialization into
    ``ImportError("initialization failed")`` caused by it: still a Ctrl-C (130), not status 1."""
    p = _run_program(tmp_path, "raise ImportError('initialization failed') from KeyboardInterrupt()")
    assert p.returncode == 130, (p.returncode, p.stderr)
    assert "interrupted" in p.stderr and "initialization failed" not in p.stderr, p.stderr
    p = _run_program(tmp_path, "raise ImportError('no module named x')")  # a real import error stays 1
    assert p.returncode == 1 and "no module named x" in p.stderr, (p.returncode, p.stderr)


def test_program_exit_statuses_are_mains(tmp_path):
    p = _run_program(tmp_path, "return 0")
    assert p.returncode == 0, p.stderr
    p = _run_program(tmp_path, "from qbilateral._errors import ParameterError; raise ParameterError('wc', -1, 'a value > 0')")
    assert p.returncode == 2 and "wc" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_analyze_plot_prints_the_files_it_wrote(tmp_path):
    out = tmp_path / "plots"
    r = run_cli("analyze", "2ch-miso", "--no-grid", "--plot", str(out))
    assert r.returncode == 0, r.stderr
    listed = r.stdout.split("written:")[1].split()
    assert listed and sorted(listed) == sorted(str(out / f) for f in os.listdir(out))
    for kind in ("bilateral", "q", "poles", "margins", "nyquist", "step"):  # issue 13 item 11
        assert str(out / f"2ch-miso_{kind}.png") in listed, kind


def test_design_exits_at_once_with_its_whole_output(tmp_path):
    """``design`` ends by os._exit once its output is flushed (cli._FAST_EXIT_COMMANDS): the
    JSON on stdout is complete and equal to the library's document, to a pipe and to a
    file, and the exit status is the command's (0, or 2 with the one-line error)."""
    import subprocess as _sp
    import sys as _sys

    from qbilateral import design as _design

    want = json.loads(json.dumps(_design("2ch-mimo-divided").to_dict()))
    cmd = [_sys.executable, "-m", "qbilateral", "design", "2ch-mimo-divided", "--json"]
    r = _sp.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == "" and json.loads(r.stdout) == want
    out = tmp_path / "d.json"
    with open(out, "w") as f:
        assert _sp.run(cmd, stdout=f, timeout=60).returncode == 0
    assert json.loads(out.read_text()) == want
    r = _sp.run([_sys.executable, "-m", "qbilateral", "design", "4ch-dob", "--wc", "500"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == "" and len(r.stderr.strip().splitlines()) == 1
