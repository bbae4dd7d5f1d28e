"""Command-line interface: ``qbilateral design|analyze|transparency|margins|export|simulate|reproduce|rt|report|sweep|tune ...``.

Bad input prints one line naming the parameter, its value and the valid range, and exits
with status 2 (no traceback); so does a file that cannot be read or written (with its
path).  Exit status 1 is an internal error (a missing C core).  Files are written
atomically, output sets (simulate, reproduce, report, analyze --plot) all or nothing, and
every output location is checked before the work starts.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import sys
import warnings

from ._errors import ParameterError, check_finite_document
from ._io import staged_output_dir, write_atomic

__all__ = ["main", "program", "build_parser"]

PRESET_NAMES = ("4ch-dob", "2ch-miso", "2ch-mimo", "2ch-miso-divided", "2ch-mimo-divided")

# (flag, DesignParameters field, type, help)
_DESIGN_OPTIONS = [
    ("--wc", "wc", float, "cutoff of Q' for the non-divided 2ch presets [rad/s] (700)"),
    ("--wc12", "wc12", float, "cutoff of Q'12 [rad/s] (default: wc)"),
    ("--wc21", "wc21", float, "cutoff of Q'21 [rad/s] (default: wc)"),
    ("--w1", "w1", float, "cutoff of Q1, divided plant [rad/s] (700)"),
    ("--w2", "w2", float, "cutoff of Q2, divided plant [rad/s] (300), < w1"),
    ("--Jm", "Jm", float, "master nominal inertia [kg m^2] (5.10e-5)"),
    ("--Bm", "Bm", float, "master nominal viscous friction [N m s/rad] (1.77e-4)"),
    ("--Js", "Js", float, "slave nominal inertia [kg m^2] (5.10e-5)"),
    ("--Bs", "Bs", float, "slave nominal viscous friction [N m s/rad] (1.77e-4)"),
    ("--q-family", "q_family", str, "Q' denominator family [name]: butterworth (paper) or binomial"),
    ("--q-order", "q_order", int, "order n of the Q' denominator [unitless] (3), 2..8; at most 4 for 2ch-miso-divided, 3 for 2ch-mimo-divided (the exact design's cost)"),
    ("--q-zero-multiplicity", "q_zero_multiplicity", int, "multiplicity k of the zero of 1 - Q' at s = 0 [unitless] (2), 1 <= k <= n-1"),
    ("--kp", "kp", float, "4ch position gain Kp [1/s^2] (7000)"),
    ("--kd", "kd", float, "4ch velocity gain Kd [1/s] (300)"),
    ("--kf", "kf", float, "4ch force gain Kf [1/(kg m^2)] (5000)"),
    ("--w-dob", "w_dob", float, "4ch DOB cutoff [rad/s] (700)"),
    ("--w-rfob", "w_rfob", float, "4ch RFOB cutoff [rad/s] (700)"),
    ("--g-pd", "g_pd", float, "4ch pseudo-derivative cutoff [rad/s] (2000)"),
    ("--ts", "ts", float, "sample time [s] (200e-6)"),
    ("--discretize", "discretize", str, "discretization method [name]: tustin (default) or zoh"),
    ("--prewarp", "prewarp", float, "Tustin prewarp frequency [rad/s] (none)"),
    ("--tau-max", "tau_max", float, "actuator torque limit of the deployed safety layer [N m] (2.23)"),
    ("--position-scale", "position_scale", float, "position scale alpha of scaled bilateral control: th_m - alpha th_s -> 0 [unitless] (1)"),
    ("--force-scale", "force_scale", float, "force scale beta of scaled bilateral control: tau_reac_m + beta tau_reac_s -> 0 [unitless] (1)"),
]


#: (flag, help with unit, default) of the exported module's safety limits
_EXPORT_LIMITS = [
    ("--tau-rate-max", "largest torque rate of each actuator [N m/s]", "inf: no rate limit"),
    ("--th-max", "plausibility bound |th| of position inputs [rad]", "20"),
    ("--th-step-max", "largest change of a position input between samples [rad]", "250 rad/s x ts = 0.05 at 200 us"),
    ("--acc-max", "plausibility bound |acc| of accelerometer inputs [rad/s^2]", "1e5"),
    ("--acc-step-max", "largest change of an accelerometer input between samples [rad/s^2]", "inf"),
]


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as for every bad input
        self.exit(2, f"{self.prog}: error: {message}\n")


@functools.lru_cache(maxsize=None)  # parser building asks 110 times: keep the CLI's start fast
def _used_fields(preset: str, q_file: bool = False) -> frozenset:
    """The DesignParameters fields the design of ``preset`` uses.

    Derived from :meth:`DesignParameters.as_dict` (the one vocabulary of which parameter a
    formulation uses), in both cutoff configurations of :meth:`DesignParameters.cutoffs`
    (one ``wc``, or ``wc12``/``wc21`` defaulting to ``wc``).  With ``q_file`` the user's Q
    replaces the Q' filters, so only the fields every formulation uses remain (the plant,
    the sampling, the torque limit: those of 4ch and 2ch alike).
    """
    from .design import PRESETS, DesignParameters

    formulation = PRESETS[preset][0]
    p = DesignParameters()
    split = DesignParameters(wc12=p.wc, wc21=p.wc)
    used = set(p.as_dict(formulation)) | set(split.as_dict(formulation))
    if q_file:
        used &= set(p.as_dict("4ch")) & set(p.as_dict("miso"))
    return frozenset(used)


def _presets_using(dest: str) -> list:
    """The presets whose design uses the DesignParameters field ``dest``."""
    return [name for name in PRESET_NAMES if dest in _used_fields(name)]


def _check_options_apply(args) -> None:
    """Refuse a design option the chosen preset (or its --q-file) does not use.

    Silently ignoring ``design 4ch-dob --wc 500`` would let a user believe the cutoff took
    effect; the refusal names the option and the presets that use it.
    """
    q_file = getattr(args, "q_file", None) is not None
    used = _used_fields(args.preset, q_file)
    for flag, dest, _, _ in _DESIGN_OPTIONS:
        value = getattr(args, dest)
        if value is None or dest in used:
            continue
        users = ", ".join(_presets_using(dest))
        if q_file and dest in _used_fields(args.preset):
            raise ParameterError(flag, value, f"left out with --q-file (your Q replaces the Q' filter it sets; it applies to {users} without --q-file)")
        raise ParameterError(flag, value, f"left out with preset {args.preset} (it applies to {users} only)")


def _add_design_options(p, preset_optional: bool = False):
    from ._errors import QUANTITIES
    from .design.presets import FIELD_KINDS

    p.add_argument("preset", choices=PRESET_NAMES, metavar="PRESET", nargs="?" if preset_optional else None,
                   help=f"preset controller [name]: one of {', '.join(PRESET_NAMES)}"
                   + (" (or --design FILE.json instead)" if preset_optional else ""))  # fmt: skip
    for flag, dest, typ, hlp in _DESIGN_OPTIONS:
        kind = FIELD_KINDS.get(dest)  # the range, from the one table of bounds
        users = _presets_using(dest)
        where = "" if len(users) == len(PRESET_NAMES) else f"; presets {', '.join(users)}"  # the check's own table
        p.add_argument(flag, dest=dest, type=typ, default=None, help=(hlp if kind is None else f"{hlp}; {QUANTITIES[kind].describe()}") + where)
    p.add_argument(
        "--device",
        metavar="FILE.toml",
        default=None,
        help="nominal plant from a device file [path]: its [plant.master] and [plant.slave] tables, rigid, two-inertia "
        "or lti sides (docs/device-schema.md; a scenario file works too); replaces --Jm --Bm --Js --Bs",
    )
    p.add_argument(
        "--q-file",
        metavar="FILE.json",
        default=None,
        help='your own Q for the preset\'s formulation (2ch presets) [path]: {"Q": [[q11, q12], [q21, q22]]}, '
        'or {"Q1": ..., "Q2": ...} for the divided plant; each entry a rational function of s as a string '
        '("-(2*700**2*s + 700**3)/(s**3 + ...)") or {"num": [...], "den": [...]} in descending powers',
    )


def _add_true_plant_options(p):
    """The true plant of an analysis: --true-J/B of rigid sides, or --true-device FILE."""
    for side, who in (("m", "master"), ("s", "slave")):
        for q, what, unit in (("J", f"{who} inertia", "kg m^2"), ("B", f"{who} viscous friction", "N m s/rad")):
            flag, name = f"--true-{q}{side}", f"true_{q}{side}"
            p.add_argument(flag, dest=name, type=float, default=None, help=f"true plant {what} [{unit}] (default: the nominal value; a rigid nominal side only)")
    p.add_argument("--true-device", metavar="FILE.toml", default=None,
                   help="true plant from a device file [path] (any sides, docs/device-schema.md) instead of the nominal one; "
                   "replaces --true-Jm --true-Bm --true-Js --true-Bs")  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(prog="qbilateral", description="Q-parameterized two-channel bilateral control")
    parser.add_argument("--version", action="version", version=f"qbilateral {__version__}", help="print the version and exit [flag]")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("design", help="design a preset controller and print it")
    _add_design_options(p)
    p.add_argument("--json", action="store_true", help="print the design as JSON [flag]")
    p.add_argument("--latex", action="store_true", help="print every controller element in LaTeX [flag]")
    p = sub.add_parser("analyze", help="closed-loop analysis of a preset")
    _add_design_options(p)
    _add_true_plant_options(p)
    p.add_argument("--delay", type=int, default=0, help="computation delay of the sampled loop [samples] (0), 0..100")
    p.add_argument("--no-grid", action="store_true", help="skip the robust-stability grid [flag]")
    p.add_argument("--json", action="store_true", help="print the analysis as JSON [flag]")
    p.add_argument("--plot", metavar="DIR", default=None, help="write figures (PNG) to DIR [path]")
    from .analysis.perf_cli import add_parsers as add_performance_parsers

    add_performance_parsers(sub, lambda q: (_add_design_options(q), _add_true_plant_options(q)))
    p = sub.add_parser("export", help="write the discretized controller as a self-contained C99 module")
    _add_design_options(p, preset_optional=True)
    p.add_argument("--design", metavar="FILE.json", default=None, dest="design_file",
                   help="export a `design --json` document (e.g. tune's best_design.json) instead of designing a PRESET [path]; "
                   "checked as qbilateral-rt --design checks it, its sampled loop included")  # fmt: skip
    p.add_argument("--out", metavar="DIR", required=True, help="directory to write PREFIX.h, PREFIX.c, qbilateral/safety.h, qbilateral/safety.c, "
                   "main.c and Makefile into [path]")
    p.add_argument("--name", metavar="PREFIX", default=None, help="identifier prefix of the C module [name] (default qb_<preset with - as _>)")
    p.add_argument("--float32", action="store_true", help="float instead of double coefficients and signals [flag]")
    # the exported safety layer (docs/safety.md); --tau-max is a design option (the clamp)
    for flag, unit, default in _EXPORT_LIMITS:
        p.add_argument(flag, type=float, default=None, metavar="X",
                       help=f"{unit}; inf turns the check off (default {default})")  # fmt: skip
    p = sub.add_parser("simulate", help="simulate a scenario file in the C core")
    p.add_argument("scenario", metavar="SCENARIO.toml", help="scenario file (docs/scenario-schema.md) [path]")
    p.add_argument("--method", type=int, default=None, help="paper method 1-7 (sets the controller preset) [unitless]")
    p.add_argument("--realization", choices=("balanced", "dob"), default=None, help="discrete realization of the controller [name]")
    p.add_argument("--out", metavar="DIR", required=True, help="write signals (CSV, Parquet, .npz; streamed), metrics.json and plots to DIR [path]")
    p = sub.add_parser("reproduce", help="reproduce the paper's experiments (Tables I, II, Figs. 6, 7)")
    p.add_argument("--case", choices=("1", "2", "all"), default="all", help="which case [name] (default all)")
    p.add_argument("--out", metavar="DIR", required=True, help="write report.md, tables.csv, reproduce.json, figures/ to DIR [path]")
    p.add_argument("--scenarios", metavar="DIR", default=None, help="directory of case*_*.toml [path] (default: ./scenarios, else the installed copy)")
    p.add_argument("--json", action="store_true", help="print the results as JSON (SI units) [flag]")
    p.add_argument("--full", action="store_true", help="print the whole report (report.md) instead of the one-screen summary [flag]")
    # listed for --help only: main() hands everything after "rt" to the runner unparsed
    sub.add_parser("rt", help="run a controller at a fixed rate (the qbilateral-rt runner; rt --help)", add_help=False)
    p = sub.add_parser("report", help="design and analysis report of every paper method")
    p.add_argument("--out", metavar="DIR", default=None, help="also write report.md, report.json and figures to DIR [path]")
    from .sweep import cli as sweep_cli  # light: the sweep's heavy imports wait for its run

    sweep_cli.add_parser(sub)
    sweep_cli.add_tune_parser(sub)
    return parser


def _read_q_file(path: str, divided: bool):
    """The Q matrices of a --q-file, as user_q_matrix entries.

    The file is read as data only: a regular file of at most 1 MiB
    (:func:`qbilateral._io.read_input_file`), JSON, entries parsed by the safe grammar of
    :mod:`qbilateral.design._exprparse` (nothing in the file is ever evaluated).
    """
    from ._io import read_input_file

    text = read_input_file(path, "q-file")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ParameterError("q-file", path, f"valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise ParameterError("q-file", path, "JSON nested less deeply") from None
    keys = ("Q1", "Q2") if divided else ("Q",)
    if not isinstance(doc, dict) or set(doc) != set(keys):
        raise ParameterError("q-file", path, f"a JSON object with exactly the keys {', '.join(keys)}")

    def entry(e, label):
        if isinstance(e, dict):
            if set(e) != {"num", "den"}:
                raise ParameterError(label, sorted(e), 'a string or an object with exactly the keys "num" and "den"')
            return (e["num"], e["den"])
        if isinstance(e, (str, int, float)) and not isinstance(e, bool):
            return e
        raise ParameterError(label, e, 'a string, a number or {"num": [...], "den": [...]}')

    def matrix(k):
        rows = doc[k]
        if not isinstance(rows, list) or not rows or not all(isinstance(r, list) and len(r) == len(rows) for r in rows):
            raise ParameterError(f"q-file {k}", rows if not isinstance(rows, list) else f"{len(rows)} rows", "a square matrix (a list of rows, each a list)")
        return [[entry(e, f"{k}[{i}][{j}]") for j, e in enumerate(r)] for i, r in enumerate(rows)]

    return [matrix(k) for k in keys]


def _design_from_args(args):
    from .design import PRESETS, DesignParameters, custom_design, design

    from ._budget import work_budget

    _check_options_apply(args)
    overrides = {dest: getattr(args, dest) for _, dest, _, _ in _DESIGN_OPTIONS if getattr(args, dest) is not None}
    device = _device_option(args, overrides)
    params = DesignParameters(**overrides)
    if getattr(args, "q_file", None) is None:
        # the static limits (Q_ORDER_MAX, the bounds) keep a preset design under about half a
        # minute even with 17-digit parameters; the work budget is the last guard
        with work_budget("design parameters", args.preset, exit_prog=f"qbilateral {args.command}"):
            return design(args.preset, params, device=device)
    formulation = PRESETS[args.preset][0]
    if formulation == "4ch":
        raise ParameterError("q-file", args.q_file, "used with a 2ch preset (4ch-dob has no Q)")
    qs = _read_q_file(args.q_file, formulation.endswith("divided"))
    # a user's Q bounds the work only loosely (see _budget); the hard deadline ends the
    # process where one compiled call outlasts the alarm
    with work_budget("q-file", args.q_file, exit_prog=f"qbilateral {args.command}"):
        return custom_design(formulation, *qs, params=params, device=device)


def _device_option(args, overrides):
    """The ``--device`` file's Device (None without it); refused with a rigid shorthand."""
    if getattr(args, "device", None) is None:
        return None
    from .device import load_device

    for key in ("Jm", "Bm", "Js", "Bs"):
        if key in overrides:
            raise ParameterError(f"--{key}", overrides[key], "left out with --device (the device file holds the nominal plant)")
    return load_device(args.device, "--device")


def _cmd_design(args) -> int:
    d = _design_from_args(args)
    if args.json:
        print(json.dumps(check_finite_document("design", d.to_dict()), indent=1, allow_nan=False))
    elif args.latex:
        print(d.latex())
    else:
        from .report import format_design

        print(format_design(d))
    return 0


def _cmd_analyze(args) -> int:
    from ._errors import check_int_range
    from .analysis import analyze
    from .analysis.analyze import MAX_DELAY_SAMPLES

    # every value is checked before any work: the delay, the true plant, then the plot
    # directory (its staging directory is made before the design)
    delay = check_int_range("delay", args.delay, 0, MAX_DELAY_SAMPLES)
    true_plant = _true_plant_reader(args)  # checked before any work
    with staged_output_dir(args.plot, "plot") if args.plot is not None else contextlib.nullcontext() as stage:
        d = _design_from_args(args)
        true_device = true_plant(d)
        a = analyze(d, delay=delay, robust_grid=not args.no_grid, plot_dir=stage, device=true_device)
    if args.json:
        print(json.dumps(check_finite_document("analysis", a), indent=1, allow_nan=False))
    else:
        from .report import format_analysis

        print(format_analysis(d, a))
    if args.plot is not None and not args.json:  # with --json stdout is the document alone
        print("written:")
        for name in a.get("figures", []):
            print(f"  {os.path.join(args.plot, name)}")
    return 0


def _true_plant_reader(args):
    """Check the true-plant options now; return ``design -> Device`` (the --true-device
    file, or the design's nominal device with the --true-J/B values on its rigid sides)."""
    from ._errors import check_quantity

    true = {}
    for side in ("m", "s"):
        for q, kind in (("J", "inertia"), ("B", "damping")):
            v = getattr(args, f"true_{q}{side}")
            true[q + side] = None if v is None else check_quantity(f"true-{q}{side}", v, kind)
    if args.true_device is not None:
        from .device import load_device

        given = [k for k, v in true.items() if v is not None]
        if given:
            raise ParameterError(f"--true-{given[0]}", true[given[0]], "left out with --true-device (the device file holds the true plant)")
        device = load_device(args.true_device, "--true-device")
        return lambda d: device
    pick = lambda v, nominal: nominal if v is None else v  # noqa: E731  (0 is a value, not "nominal")
    return lambda d: _true_rigid_sides(d, true, pick)


def _cmd_performance(args) -> int:
    """``transparency`` and ``margins``: the options of ``analyze`` (design and true plant)
    and their own, every one checked before the design."""
    from .analysis import perf_cli

    perf_cli.check_args(args)
    true_plant = _true_plant_reader(args)
    d = _design_from_args(args)
    run = perf_cli.run_transparency if args.command == "transparency" else perf_cli.run_margins
    return run(args, d, true_plant(d))


def _true_rigid_sides(d, true: dict, pick):
    """The design's nominal device with the --true-J/B values on its rigid sides
    (:func:`qbilateral.analysis.closedloop.true_device` puts them in place)."""
    from .analysis.closedloop import true_device
    from .design import Actuator

    acts = []
    for tag, side in zip("ms", d.device.sides()):
        given = [k for k in (f"J{tag}", f"B{tag}") if true[k] is not None]
        if given and side.model != "rigid":
            raise ParameterError(f"--true-{given[0]}", true[given[0]], f"left out with a {side.model} nominal side (give the true plant as --true-device FILE)")
        acts.append(Actuator(pick(true[f"J{tag}"], side.inertia), pick(true[f"B{tag}"], side.damping), f"{tag} (true)") if given else None)
    return true_device(d, *acts)


def _cmd_export(args) -> int:
    from .codegen import export_c

    d = _export_design(args)
    def per_kind(th, acc):
        given = {k: v for k, v in (("th", th), ("acc", acc)) if v is not None}
        return given or None

    limits = dict(
        tau_rate_max=args.tau_rate_max,
        sensor_abs_max=per_kind(args.th_max, args.acc_max),
        sensor_step_max=per_kind(args.th_step_max, args.acc_step_max),
    )
    flags = {"tau_rate_max": "tau-rate-max", "sensor_abs_max['th']": "th-max", "sensor_abs_max['acc']": "acc-max",
             "sensor_step_max['th']": "th-step-max", "sensor_step_max['acc']": "acc-step-max"}  # fmt: skip
    try:
        paths = export_c(d, args.out, name=args.name, float32=args.float32, **limits)
    except ParameterError as exc:  # name the option the user typed
        if exc.name in flags:
            raise ParameterError(flags[exc.name], exc.value, exc.valid) from None
        raise
    for path in paths:
        print(path)
    return 0


def _export_design(args):
    """The controller to export: designed from PRESET and its options, or read from
    --design FILE.json (then no PRESET and no design option)."""
    if args.design_file is None:
        if args.preset is None:
            raise ParameterError("PRESET", None, f"one of {', '.join(PRESET_NAMES)}, or --design FILE.json")
        return _design_from_args(args)
    given = [flag for flag, dest, _, _ in _DESIGN_OPTIONS if getattr(args, dest) is not None]
    given += ["PRESET"] * (args.preset is not None) + [o for o in ("--device", "--q-file") if getattr(args, o[2:].replace("-", "_"), None)]
    if given:
        raise ParameterError(given[0], "given with --design", "left out with --design FILE.json (the document is the design)")
    from .codegen.document import load_design_document

    return load_design_document(args.design_file, "--design")


def _cmd_simulate(args) -> int:
    from .experiments.simulate import simulate_to_dir

    paths = simulate_to_dir(args.scenario, args.out, method=args.method, realization=args.realization)
    metrics_file = next((p for p in paths if os.path.basename(p) == "metrics.json"), None)
    if metrics_file is not None:
        with open(metrics_file, encoding="utf-8") as f:
            m = json.load(f)
        print(f"simulated {m['duration']:g} s of {m['preset']} ({m['realization']} realization)")
        units = m["units"]
        print(f"  {'signal':10}{'RMS':>12}{'max':>12}  unit")
        for key in m["rms"]:
            print(f"  {key:10}{m['rms'][key]:12.4g}{m['max'][key]:12.4g}  {units[key]}")
        print(f"  {'input oscillation (RMS, 100 Hz high-pass)':40} {m['input_oscillation']:.4g} {units['input_oscillation']}")
    print("written:")
    for line in paths:
        print(f"  {line}")
    return 0


def _cmd_reproduce(args) -> int:
    from .experiments.reproduce import reproduce

    cases = (1, 2) if args.case == "all" else (int(args.case),)
    doc = reproduce(cases, out_dir=args.out, progress=True, scenario_dir=args.scenarios)
    if args.json:
        print(json.dumps(doc, indent=1, allow_nan=False))
    elif args.full:
        with open(os.path.join(args.out, "report.md"), encoding="utf-8") as f:
            print(f.read())
    else:
        from .experiments.summary import summary_text

        print(summary_text(doc, args.out))
    return 0


def _cmd_report(args) -> int:
    from .report import paper_report

    if not args.out:
        text, _ = paper_report(progress=True)
        print(text)
        return 0
    # the staging directory is made before the work (an unusable --out fails at once), and
    # the set moves into place only when every file of it was written
    with staged_output_dir(args.out, "out") as stage:
        text, doc = paper_report(plot_dir=str(stage / "figures"), progress=True)
        write_atomic(stage / "report.md", text + "\n")
        write_atomic(stage / "report.json", json.dumps(check_finite_document("report", doc), indent=1, allow_nan=False) + "\n")
    print(text)
    print(f"\nwritten: {os.path.join(args.out, 'report.md')}, report.json, figures/")
    return 0


def _cmd_sweep(args) -> int:
    from .sweep.cli import run  # prints its own one-line errors and Ctrl-C line (a sweep keeps its finished points)

    return run(args)


def _cmd_tune(args) -> int:
    from .sweep.cli import run_tune

    return run_tune(args)


def _os_error_line(exc: OSError) -> str:
    """An OS error as one line that names the path (exit status 2)."""
    where = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
    reason = exc.strerror or str(exc)
    return f"{where}: {reason}" if where else reason


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["rt"]:  # everything after "rt" belongs to the runner, --help included
        from .rt import main as rt_main

        return rt_main(argv[1:])
    parser = build_parser()
    if not argv:  # bare `qbilateral`: the usage, not an error
        parser.print_help()
        return 0
    args = parser.parse_args(argv)
    handlers = {
        "design": _cmd_design,
        "analyze": _cmd_analyze,
        "transparency": _cmd_performance,
        "margins": _cmd_performance,
        "sweep": _cmd_sweep,
        "tune": _cmd_tune,
        "export": _cmd_export,
        "simulate": _cmd_simulate,
        "reproduce": _cmd_reproduce,
        "report": _cmd_report,
    }
    # exit statuses: 0 done; 2 the input cannot be used (a bad value, a file that cannot be
    # read or written, a run that diverged with these values), one line naming it; 1 an
    # internal error (a missing or mismatched C core): a bug or an installation problem; 130
    # interrupted (Ctrl-C), after one line
    # Numerical warnings of the libraries (an ill-conditioned Lyapunov solve at extreme
    # values) are collected: after a refusal they would break the one-line error, and after
    # a success each distinct one is printed as one line.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code = _run(handlers[args.command], args)
    if code == 0:
        seen = set()
        for w in caught:
            line = f"{w.category.__name__}: {str(w.message).strip().splitlines()[0] if str(w.message).strip() else ''}"
            if line not in seen:
                seen.add(line)
                print(f"qbilateral {args.command}: warning: {line}", file=sys.stderr)
    return code


def _run(handler, args) -> int:
    """One command, its errors turned into one line and an exit status."""
    try:
        return handler(args)
    except ParameterError as exc:
        print(f"qbilateral {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except _simulation_diverged() as exc:  # evaluated when an exception gets here
        print(f"qbilateral {args.command}: error: {exc}; the closed loop is unstable with these values", file=sys.stderr)
        return 2
    except OSError as exc:  # a file system error: the path and the reason
        print(f"qbilateral {args.command}: error: {_os_error_line(exc)}", file=sys.stderr)
        return 2
    except (RuntimeError, ImportError) as exc:  # a missing C core, an internal check
        if _caused_by_interrupt(exc):  # Ctrl-C inside an extension module's import
            return _interrupted(args.command)
        print(f"qbilateral {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C: output sets are staged, so nothing partial is left
        return _interrupted(args.command)


def _simulation_diverged():
    """``SimulationDiverged`` once qbilateral.sim.core is loaded (a run that diverged loaded
    it), else ``()``, which matches nothing: importing the module (concurrent.futures, the
    C core's wrappers) only to name the class would cost every command, design --json too."""
    core = sys.modules.get("qbilateral.sim.core")
    return core.SimulationDiverged if core is not None else ()


def _interrupted(command: str) -> int:
    print(f"qbilateral {command}: interrupted; no output file was written", file=sys.stderr)
    return 130


def _caused_by_interrupt(exc: BaseException) -> bool:
    """True when a KeyboardInterrupt is in ``exc``'s chain: a Ctrl-C that arrived while a
    pybind11 extension was being imported (lazily, mid-run) comes out as
    ``ImportError("initialization failed")`` caused by it, and is still a Ctrl-C."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def program() -> None:
    """The ``qbilateral`` command (console script and ``python -m qbilateral``): :func:`main`
    as the process's exit status.

    Interrupted (status 130), the process ends with :func:`os._exit` after flushing its
    streams.  A Ctrl-C that lands inside ``exec`` of a string (scipy.stats builds methods that
    way while it is imported) sets CPython 3.11's "unhandled KeyboardInterrupt" flag even
    though the interrupt is handled here, and the interpreter would then end itself with
    SIGINT at exit (status -2) instead of 130.  The output sets are already removed by then,
    so nothing is skipped that matters.  ``design`` ends the same way once its output is
    flushed (:data:`_FAST_EXIT_COMMANDS`: the interpreter's teardown cost more than the design).

    pyarrow (the streamed Parquet logs) allocates from the system allocator in this process
    unless ``ARROW_DEFAULT_MEMORY_POOL`` says otherwise: its default mimalloc pool keeps
    ~15 MB of freed encoder buffers resident, which a long ``simulate`` pays in peak memory
    (benchmarks/sim_memory.py).  It must be set before pyarrow is loaded, hence here.
    """
    os.environ.setdefault("ARROW_DEFAULT_MEMORY_POOL", "system")
    try:
        code = main()
    except KeyboardInterrupt:  # before a command started (while its arguments were read)
        print("qbilateral: interrupted", file=sys.stderr)
        code = 130
    if code == 130:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(130)
    if len(sys.argv) > 1 and sys.argv[1] in _FAST_EXIT_COMMANDS:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError):  # a closed pipe: the ordinary exit reports it
            sys.exit(code)
        os._exit(code)
    sys.exit(code)


#: Commands whose whole effect is their standard output: the process ends with os._exit
#: once it is flushed, skipping the interpreter's teardown -- freeing numpy, scipy and
#: python-flint's modules took 80-90 ms of a 0.45 s `design --json` (measured: 0.45 s ->
#: 0.36 s), more than the design itself.  No file, thread or child is left to finish.
_FAST_EXIT_COMMANDS = frozenset({"design"})


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
