"""One-command reproduction of the paper's experiments (Section V, Tables I and II,
Figs. 6 and 7) in simulation, with a claim-by-claim verdict.

Every method of each case runs in each environment (scenarios/case{1,2}_{aluminium,sponge}.toml);
the tables put the simulated RMS and maximum errors beside the paper's measurements.  The
paper's tables have one row per method and do not say which environment they come from;
the JSON's ``methods`` are those of the hard (aluminium) environment, and ``environments``
holds both.

Verdict rules (fixed before looking at the numbers; docs/paper-values.md: Claims):

- claim 1, per environment: for methods 2 and 3, every RMS force error (tau_e1, tau_e2,
  tau_e) is at most ``COMPARABLE`` = 1.25 times that of method 1 ("comparable or smaller"),
  and the RMS position error is larger than method 1's;
- claim 2, per environment: 6 vs 4 and 7 vs 5: RMS position error within ``SAME`` = 20 %,
  every RMS force error smaller, and the input oscillation smaller;
- claim 3: the DOB-form realization (qbilateral.design.dobform) of every 2ch method runs
  (its sampled loop is stable) and lowers the RMS position error by more than 5 %.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from .._errors import ParameterError, check_finite_document
from .._io import staged_output_dir, write_atomic
from .figures import plot_comparison
from .metrics import PAPER_UNITS, SIGNALS, metrics
from .paper import CASE_METHODS, CLAIMS, TABLE_I_RMS, TABLE_II_MAX
from .scenarios import load_experiment, method_config

__all__ = ["reproduce", "ENVIRONMENTS", "COMPARABLE", "SAME", "DOB_GAIN"]

ENVIRONMENTS = ("aluminium", "sponge")
PRIMARY_ENVIRONMENT = "aluminium"
COMPARABLE = 1.25
SAME = 0.20
DOB_GAIN = 0.05


def _scenario_dir() -> Path:
    """``./scenarios`` (a checkout), or the copy installed with the package."""
    here = Path(__file__).resolve()
    for cand in (Path.cwd() / "scenarios", here.parents[3] / "scenarios", here.parent / "scenarios"):
        if (cand / "paper_common.toml").is_file():
            return cand
    raise ParameterError("scenarios", str(Path.cwd() / "scenarios"), "a directory with the paper's scenario files (give --scenarios DIR)")


def _run(cfg, d):
    from ..sim import simulate
    from ..sim.core import METRIC_SIGNALS

    # the metrics' signals (the comparison figures draw a subset of them), whatever the
    # scenario's [log] chooses for its files
    run = simulate(cfg, d, signals=METRIC_SIGNALS)
    return run, metrics(run, cfg.timing.ts), cfg


def _fmt(x):
    return f"{x:.4g}"


def _table_md(case, env_results, which, paper) -> str:
    unit = "th_e [1e-2 rad], torques [1e-3 N m]"
    head = "| method | " + " | ".join(f"{s} sim | {s} paper" for s in SIGNALS) + " |"
    sep = "|---|" + "---|---|" * len(SIGNALS)
    lines = [f"{unit}", "", head, sep]
    for m in CASE_METHODS[case]:
        vals = env_results[m][which]
        cells = [f"{_fmt(vals[s] / PAPER_UNITS[s])} | {_fmt(paper[m][s])}" for s in SIGNALS]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: (method, reference method) pairs whose ratios the report compares with the paper's
RATIO_PAIRS = {1: ((2, 1), (3, 1)), 2: ((5, 4), (6, 4), (7, 5))}


def _ratio_md(case, res) -> str:
    """Simulated and measured ratios between methods: the trial (the operator's motion, the
    contact) is not specified in the paper, so ratios compare better than levels."""
    head = "| ratio (RMS) | " + " | ".join(f"{s} sim | {s} paper" for s in SIGNALS) + " |"
    lines = [head, "|---|" + "---|---|" * len(SIGNALS)]
    for a, b in RATIO_PAIRS[case]:
        cells = [f"{_fmt(res[a]['rms'][s] / res[b]['rms'][s])} | {_fmt(TABLE_I_RMS[a][s] / TABLE_I_RMS[b][s])}" for s in SIGNALS]
        lines.append(f"| {a} / {b} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _claim1(res) -> dict:
    m1 = res[1]["rms"]
    checks = {}
    for m in (2, 3):
        r = res[m]["rms"]
        checks[f"force errors of {m} <= {COMPARABLE} x method 1"] = all(r[k] <= COMPARABLE * m1[k] for k in ("tau_e1", "tau_e2", "tau_e"))
        checks[f"position error of {m} > method 1"] = r["theta_e"] > m1["theta_e"]
    return checks


def _claim2(res) -> dict:
    checks = {}
    for div, base in ((6, 4), (7, 5)):
        a, b = res[div], res[base]
        checks[f"position error of {div} within {SAME:.0%} of {base}"] = abs(a["rms"]["theta_e"] / b["rms"]["theta_e"] - 1) <= SAME
        checks[f"force errors of {div} < {base}"] = all(a["rms"][k] < b["rms"][k] for k in ("tau_e1", "tau_e2", "tau_e"))
        checks[f"input oscillation of {div} < {base}"] = a["input_oscillation"] < b["input_oscillation"]
        # not part of the verdict (the paper could only use RFOBs): the same with true torques
        checks[f"(true torques, informative) force errors of {div} < {base}"] = all(
            a["true_rms"][k] < b["true_rms"][k] for k in ("tau_e1", "tau_e2", "tau_e")
        )
    return checks


def _verdict(checks: dict) -> bool:
    return all(ok for name, ok in checks.items() if not name.startswith("(true torques"))


def _true_force_md(case, res) -> str:
    """The force errors with the true reaction torques, and the RFOB's own error."""
    head = "| method | tau_e1 true | tau_e2 true | tau_e true | RFOB error m | RFOB error s |"
    lines = [head, "|---|---|---|---|---|---|"]
    for m in CASE_METHODS[case]:
        t, e = res[m]["true_rms"], res[m]["rfob_error_rms"]
        lines.append(f"| {m} | {_fmt(t['tau_e1'] * 1e3)} | {_fmt(t['tau_e2'] * 1e3)} | {_fmt(t['tau_e'] * 1e3)} | {_fmt(e['m'] * 1e3)} | {_fmt(e['s'] * 1e3)} |")
    return "\n".join(lines)


def reproduce(cases=(1, 2), out_dir: str | None = None, progress: bool = True, scenario_dir=None) -> dict:
    """Run the reproduction; write tables, report and figures to ``out_dir`` if given.

    Returns
    -------
    dict
        ``{"case1": {"methods": {"1": {"rms": {...}, "max": {...}, "input_oscillation": x}, ...},
        "environment": "aluminium", "environments": {...}}, "case2": ..., "claims": [...],
        "dob_form": {...}}`` in SI units (rad, N m).
    """
    for c in cases:
        if isinstance(c, bool) or c not in (1, 2):
            raise ParameterError("case", c, "1, 2 or all")
    if not out_dir:
        return _reproduce(cases, None, progress, scenario_dir)
    # the staging directory is made first (an unusable --out fails before any simulation);
    # an error at any point leaves out_dir as it was
    with staged_output_dir(out_dir, "out") as stage:
        return _reproduce(cases, stage, progress, scenario_dir)


def _reproduce(cases, stage, progress, scenario_dir) -> dict:
    from tqdm import tqdm

    # every input is checked before the first simulation
    if scenario_dir is not None and "\x00" in str(scenario_dir):
        raise ParameterError("scenarios", str(scenario_dir), "a directory name without NUL characters")
    sdir = Path(scenario_dir) if scenario_dir else _scenario_dir()
    if not sdir.is_dir():
        raise ParameterError("scenarios", str(sdir), "an existing directory of case*_*.toml files")
    jobs = [(c, env, m) for c in cases for env in ENVIRONMENTS for m in CASE_METHODS[c]]
    # every 2ch method in DOB form (method 1 is the 4ch baseline, already a DOB design)
    dob_jobs = [(c, env, m) for c in cases for m in CASE_METHODS[c] if m != 1 for env in ENVIRONMENTS]
    exps = {(c, env): load_experiment(sdir / f"case{c}_{env}.toml") for c in cases for env in ENVIRONMENTS}
    configs = {(c, env, m): method_config(exps[(c, env)], m) for c, env, m in jobs}  # designs and validates
    results = {c: {env: {} for env in ENVIRONMENTS} for c in cases}
    runs = {c: {env: {} for env in ENVIRONMENTS} for c in cases}
    dob = {}
    bar = tqdm(total=len(jobs) + len(dob_jobs), desc="reproduce", unit="run", disable=not progress)
    try:  # the bar ends its line before any error or Ctrl-C message is printed
        _run_jobs(bar, jobs, dob_jobs, configs, exps, results, runs, dob)
    finally:
        bar.close()
    return _document(cases, results, runs, dob, dob_jobs, stage)


def _run_jobs(bar, jobs, dob_jobs, configs, exps, results, runs, dob) -> None:
    for c, env, m in jobs:
        bar.set_postfix_str(f"case {c} {env} method {m}")
        run, met, _ = _run(*configs[(c, env, m)])
        results[c][env][m] = met
        runs[c][env][m] = run
        bar.update()
    for c, env, m in dob_jobs:
        bar.set_postfix_str(f"DOB form, {env} method {m}")
        try:
            _, met, _ = _run(*method_config(exps[(c, env)], m, "dob"))
            dob[(env, m)] = {"ok": True, "metrics": met}
        except ParameterError as exc:  # e.g. the sampled DOB-form loop is not stable
            dob[(env, m)] = {"ok": False, "error": str(exc)}
        bar.update()


def _document(cases, results, runs, dob, dob_jobs, stage) -> dict:
    doc: dict = {}
    for c in cases:
        doc[f"case{c}"] = {
            "environment": PRIMARY_ENVIRONMENT,
            "methods": {str(m): results[c][PRIMARY_ENVIRONMENT][m] for m in CASE_METHODS[c]},
            "environments": {env: {str(m): results[c][env][m] for m in CASE_METHODS[c]} for env in ENVIRONMENTS},
        }
    claims = []
    for c, fn in ((1, _claim1), (2, _claim2)):
        if c in cases:
            per_env = {env: fn(results[c][env]) for env in ENVIRONMENTS}
            claims.append(
                {
                    "claim": c,
                    "text": CLAIMS[c],
                    "checks": per_env,
                    "supported": {env: _verdict(v) for env, v in per_env.items()},
                }
            )
    if dob_jobs:
        checks, detail = {}, {}
        for (env, m), entry in dob.items():
            c = next(cc for cc in cases if m in CASE_METHODS[cc])
            base = results[c][env][m]["rms"]["theta_e"]
            if entry["ok"]:
                new = entry["metrics"]["rms"]["theta_e"]
                checks[f"{env}, method {m}: DOB form lowers RMS position error by > {DOB_GAIN:.0%}"] = new < (1 - DOB_GAIN) * base
                detail[f"{env}/{m}"] = {"balanced_theta_e_rms": base, "dob_theta_e_rms": new, "dob": entry["metrics"]}
            else:
                checks[f"{env}, method {m}: DOB form runs"] = False
                detail[f"{env}/{m}"] = {"balanced_theta_e_rms": base, "error": entry["error"]}
        claims.append({"claim": 3, "text": CLAIMS[3], "checks": {"all": checks}, "supported": {"all": all(checks.values())}})
        doc["dob_form"] = detail
    doc["claims"] = claims
    check_finite_document("reproduce", doc)
    if stage is not None:
        _write_outputs(stage, cases, results, runs, doc)
    return doc


def _write_outputs(out: Path, cases, results, runs, doc):
    figs = out / "figures"
    figs.mkdir()
    md = ["# Reproduction of the paper's experiments (simulation)", ""]
    md += [
        "Simulated with qbilateral's C core; scenarios in `scenarios/` (every value sourced there).",
        "Tables: simulated value beside the paper's measured one, in the paper's units.",
        "Input oscillation: RMS of the 100 Hz high-passed torque commands [1e-3 N m] (not in the paper).",
        "",
        "Reading the comparison: the paper does not specify its trial (how the operator moved, how",
        "hard and how often the slave touched the block), so absolute levels are not expected to",
        "match; the ratios between methods are the comparable quantities.  The paper's Table II",
        "position maxima are 25 to 60 times its RMS values, far more than the press-and-release",
        "trials of its Figs. 6 and 7 suggest; its unit there may differ from Table I's.",
        "",
    ]
    rows = []
    for c in cases:
        for env in ENVIRONMENTS:
            res = results[c][env]
            md += [f"## Case {c}, {env}", "", "### Table I (RMS)", "", _table_md(c, res, "rms", TABLE_I_RMS), ""]
            md += ["### Table II (maximum)", "", _table_md(c, res, "max", TABLE_II_MAX), ""]
            md += ["### Ratios between methods", "", _ratio_md(c, res), ""]
            md += [
                "### Force errors with the true reaction torques (RMS, 1e-3 N m)",
                "",
                "The paper measures forces with RFOBs on the encoders; the simulation also knows the true",
                "torques.  The RFOB error columns are the evaluation's own error (RMS of rhat - tau_reac).",
                "",
                _true_force_md(c, res),
                "",
            ]
            md += ["| method | input oscillation [1e-3 N m] |", "|---|---|"]
            md += [f"| {m} | {_fmt(res[m]['input_oscillation'] * 1e3)} |" for m in CASE_METHODS[c]]
            md.append("")
            for m in CASE_METHODS[c]:
                for which, paper in (("rms", TABLE_I_RMS), ("max", TABLE_II_MAX)):
                    for s in SIGNALS:
                        rows.append([c, env, m, which, s, res[m][which][s] / PAPER_UNITS[s], paper[m][s], res[m][which][s]])
            fig_name = f"fig{6 if c == 1 else 7}_{env}.png"
            labels = {m: f"method {m}" for m in CASE_METHODS[c]}
            plot_comparison({labels[m]: runs[c][env][m] for m in CASE_METHODS[c]}, str(figs / fig_name), f"Case {c}, {env} (Fig. {6 if c == 1 else 7} layout)")
            md += [f"![case {c} {env}](figures/{fig_name})", ""]
    md += ["## The paper's claims", ""]
    for cl in doc["claims"]:
        md.append(f"**Claim {cl['claim']}.** {cl['text']}")
        md.append("")
        for env, checks in cl["checks"].items():
            verdict = "supported" if cl["supported"][env] else "NOT supported"
            md.append(f"- {env}: **{verdict}**")
            md += [f"  - {'yes' if ok else 'no'}: {name}" for name, ok in checks.items()]
        md.append("")
    if "dob_form" in doc:
        md += ["### DOB-form realization (claim 3)", ""]
        for key, d in doc["dob_form"].items():
            if "error" in d:
                md.append(f"- {key}: the DOB-form realization was rejected: {d['error']}")
            else:
                md.append(f"- {key}: RMS th_e balanced {_fmt(d['balanced_theta_e_rms'] / 1e-2)}e-2 rad, DOB form {_fmt(d['dob_theta_e_rms'] / 1e-2)}e-2 rad")
        md.append("")
    write_atomic(out / "report.md", "\n".join(md) + "\n")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["case", "environment", "method", "statistic", "signal", "simulated_paper_units", "paper", "simulated_si"])
    w.writerows(rows)
    write_atomic(out / "tables.csv", buf.getvalue())
    write_atomic(out / "reproduce.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
