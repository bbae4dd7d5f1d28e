"""qbilateral-rt alone: the simulated plant, the stats and trace files, the coefficient
file and the launcher, the real-time setup that may fail, and the dlopen hardware path."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rt_support import build_hw_example, CC, CSRC, HERE, load_json, procs, rt_binary, wait_ok, write_coef  # noqa: E402,F401

HIST_KEYS = {"count", "min", "mean", "p50", "p99", "p99.9", "max"}
FREE = ["--sim", "environment.type=none"]  # free motion: the slave follows the master


@pytest.fixture(scope="module")
def coefs(tmp_path_factory):
    d = tmp_path_factory.mktemp("coef")
    return {p: write_coef(d / f"{p}.coef", p) for p in ("2ch-miso", "2ch-mimo-divided")}


def run(args, timeout=30, **kw):
    return subprocess.run([str(rt_binary()), *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def test_local_run_stats_and_tracking(tmp_path, coefs):
    """2 s against the simulated plant: the stats JSON is complete and consistent, written
    atomically (no temporary left), and the slave follows the master in free motion."""
    stats = tmp_path / "stats.json"
    r = run(["--coef", coefs["2ch-miso"], "--duration", 2, "--stats-json", stats, "--report-every", 0.5, *FREE])
    assert r.returncode == 0, r.stderr
    s = load_json(stats)
    assert [p.name for p in tmp_path.iterdir()] == ["stats.json"]
    assert s["role"] == "local" and s["exit"] == "duration" and s["steps"] == 10000
    assert s["period_ns"] == 200000 and s["link"] is None
    for k in ("wake_latency_ns", "period_jitter_ns", "compute_ns", "controller_ns"):
        h = s[k]
        assert set(h) == HIST_KEYS, k
        assert h["count"] >= 9999
        assert 0 <= h["min"] <= h["p50"] <= h["p99"] <= h["p99.9"] <= h["max"], (k, h)
    assert s["compute_ns"]["p50"] >= s["controller_ns"]["p50"] > 0
    assert 0 <= s["overruns"] <= s["steps"] and s["missed_periods"] >= 0
    assert (s["missed_periods"] > 0) <= (s["overruns"] > 0)  # a skipped period comes from an overrun
    assert s["controller"]["inputs"] == ["th_m - th_s"] and s["controller"]["n_states"] == 2
    # live lines: at 0.5, 1.0, 1.5, 2.0 s
    assert r.stderr.count("wake p50") == 4, r.stderr
    t = s["tracking"]
    assert t["samples"] == 10000 - 2500  # the first 0.5 s (settle, 2500 periods) are not counted
    assert 0.3 < t["rms_master"] < 0.4 and 0.45 < t["max_abs_master"] < 0.55  # 0.5 rad sine at 0.5 Hz
    assert t["rms_error"] < 0.01 * t["rms_master"], t


@pytest.mark.parametrize("preset,env,tol_th,tol_tau", [("2ch-miso", "none", 0.0, 0.0),
                                                       ("2ch-mimo-divided", "kelvin_voigt", 0.0, 0.0)])
def test_simulated_plant_matches_offline_simulation(tmp_path, coefs, preset, env, tol_th, tol_tau):
    """The runner's plant and controller against qbilateral.sim on the same scenario (no
    accelerometer noise): the encoder readings and torques are the same, bit for bit, for
    2ch-miso out of contact and for 2ch-mimo-divided hitting a wall at 0.1 rad (the runner's
    `--hw sim` is the simulator's own plant and integrator, the split at contact included)."""
    from qbilateral.sim import ScenarioConfig, simulate

    trace = tmp_path / "trace.csv"
    r = run(["--coef", coefs[preset], "--duration", 1, "--quiet", "--trace", trace, "--trace-every", 1,
             "--sim", f"environment.type={env}", "--sim", "environment.position=0.1",
             "--sim", "accelerometer.noise_density_g=0"])
    assert r.returncode == 0, r.stderr
    tr = np.genfromtxt(trace, delimiter=",", names=True)
    assert len(tr) == 5000 and np.all(tr["state"] == -1)
    # the runner's simulated plant integrates with RK4 (csrc/rt/hw_sim.c), so the reference does
    cfg = ScenarioConfig.from_dict({"controller": {"preset": preset}, "timing": {"duration": 1.0, "integrator": "rk4"},
                                    "environment": {"type": env, "position": 0.1},
                                    "accelerometer": {"noise_density_g": 0.0}})
    ref = simulate(cfg)
    n = len(tr) - 1  # trace row k is sample k; the simulation's rows start at k = 1
    assert np.max(np.abs(ref["enc_m"])) > 0.09
    for a, b in (("th_m", "enc_m"), ("th_s", "enc_s"), ("tau_m", "tau_fb_m"), ("tau_s", "tau_fb_s")):
        err = np.max(np.abs(tr[a][1:] - ref[b][:n]))
        scale = np.max(np.abs(ref[b][:n]))
        assert err <= (tol_th if a.startswith("th") else tol_tau * scale), (a, err, scale)
    if env == "kelvin_voigt":
        assert np.max(ref["contact"]) == 1.0  # the wall was really hit


def test_coefficients_are_loaded_exactly(tmp_path, designs):
    """The launcher's coefficient text reads back as the design's exact binary values."""
    from qbilateral.rt import coef_text

    d = designs["2ch-mimo-divided"].to_dict()
    text = coef_text(d)
    toks = [t for t in text.split() if not t.startswith("#")]
    for key in "ABCD":
        M = np.array(d["controller"]["discrete"][key], dtype=float)
        i = toks.index(key)
        got = np.array([float(x) for x in toks[i + 1:i + 1 + M.size]]).reshape(M.shape)
        assert np.array_equal(got, M), key
    assert "input acc_m" in text and "input th_s" in text and "sign u=-Cy" in text


BAD_COEF = {
    "no_format": ("ts 0.0002\n", "must start with"),
    "bad_sign": ("format qbilateral-rt-coef 1\nsign u=Cy\n", "sign"),
    "short_matrix": ("format qbilateral-rt-coef 1\nts 0.0002\nsign u=-Cy\nn_states 1\nn_in 1\nn_out 2\n"
                     "input th_m - th_s\nA 1\nB 1\nC 1 2\nD 1\n", "matrix D needs 2 x 1"),
    "bad_sensor": ("format qbilateral-rt-coef 1\nn_in 1\ninput th_x\n", "input 0"),
    "nan": ("format qbilateral-rt-coef 1\nts 0.0002\nsign u=-Cy\nn_states 0\nn_in 1\nn_out 2\n"
            "input th_m\nD nan 1\n", "finite"),
    "missing_input": ("format qbilateral-rt-coef 1\nts 0.0002\nsign u=-Cy\nn_states 0\nn_in 2\nn_out 2\n"
                      "input th_m\nD 1 1 1 1\n", "1 input lines for n_in = 2"),
}


@pytest.mark.parametrize("name", sorted(BAD_COEF))
def test_bad_coefficient_files_are_refused(tmp_path, name):
    text, msg = BAD_COEF[name]
    f = tmp_path / "c.coef"
    f.write_text(text)
    r = run(["--coef", f, "--duration", 0.1])
    assert r.returncode == 2 and msg in r.stderr, r.stderr


def test_refusals(tmp_path, coefs):
    """A period the controller was not made for, a link without a key, a bad sim setting."""
    c = coefs["2ch-miso"]
    r = run(["--coef", c, "--period-us", 100, "--duration", 0.1])
    assert r.returncode == 2 and "discretized for ts = 0.0002" in r.stderr
    r = run(["--coef", c, "--role", "slave", "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9", "--duration", 0.1])
    assert r.returncode == 2 and "--key-file" in r.stderr and "--insecure" in r.stderr
    short = tmp_path / "short.key"
    short.write_bytes(b"x" * 15)
    os.chmod(short, 0o600)
    r = run(["--coef", c, "--role", "slave", "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9",
             "--key-file", short, "--duration", 0.1])
    assert r.returncode == 2 and "at least 16" in r.stderr
    r = run(["--coef", c, "--sim", "plant.master.inertia=-1", "--duration", 0.1])
    assert r.returncode == 2 and "--sim plant.master.inertia must be a number in [1e-12, 1e+06] kg m^2, got '-1'" in r.stderr
    r = run(["--coef", c, "--sim", "operator.nonsense=1", "--duration", 0.1])
    assert r.returncode == 2 and "unknown setting" in r.stderr
    # --insecure starts (and warns) even though no peer answers; a link that never came up
    # is not a successful run: exit status 4
    stats = tmp_path / "s.json"
    r = run(["--coef", c, "--role", "slave", "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9", "--insecure",
             "--duration", 0.2, "--quiet", "--stats-json", stats])
    assert r.returncode == 4 and "publicly known" in r.stderr and "the link never came up" in r.stderr, r.stderr
    s = load_json(stats)
    assert s["link"]["insecure"] is True and s["watchdog"]["final_state"] == "safe"
    assert s["link_was_up"] is False and s["exit"] == "duration" and s["exit_status"] == 4


def _unprivileged():
    """preexec_fn: no real-time rights (RLIMIT_RTPRIO, RLIMIT_MEMLOCK 0; root drops to nobody)."""
    import resource

    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    resource.setrlimit(resource.RLIMIT_MEMLOCK, (0, 0))
    if os.geteuid() == 0:
        os.setgroups([])
        os.setgid(65534)
        os.setuid(65534)


def test_without_rt_privileges_it_warns_and_runs(coefs):
    """mlockall and SCHED_FIFO refused (no RLIMIT_RTPRIO / RLIMIT_MEMLOCK, not root): two
    warnings, a normal run, and the stats say so."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        os.chmod(tmp, 0o777)  # nobody writes the stats here
        # a copy nobody can execute (the repository may not be readable by nobody), with
        # the core library where the rpath ($ORIGIN/..) looks for it
        exe = tmp / "_native" / "bin" / "qbilateral-rt"
        exe.parent.mkdir(parents=True)
        shutil.copy2(rt_binary(), exe)
        lib = rt_binary().parent.parent / "libqbcore.so"
        if lib.is_file():
            shutil.copy2(lib, tmp / "_native" / "libqbcore.so")
        for d in (tmp / "_native", exe.parent):
            os.chmod(d, 0o755)
        coef = tmp / "c.coef"
        coef.write_text(Path(coefs["2ch-miso"]).read_text())
        os.chmod(coef, 0o644)
        stats = tmp / "s.json"
        r = subprocess.run([str(exe), "--coef", str(coef), "--duration", "0.5", "--quiet", "--stats-json", str(stats)],
                           capture_output=True, text=True, timeout=30, preexec_fn=_unprivileged)
        assert r.returncode == 0, r.stderr
        s = load_json(stats)
    assert "WARNING: mlockall failed" in r.stderr and "WARNING: SCHED_FIFO priority 80 not permitted" in r.stderr
    assert s["rt"]["mlockall_ok"] is False and s["rt"]["sched_fifo"] is False and s["steps"] == 2500


def test_launcher_preset_and_design_json(tmp_path):
    """`qbilateral-rt --preset` / `--design` through the Python launcher (exec, coefficients
    through a pipe), and --write-coef."""
    stats = tmp_path / "s.json"
    launcher = [sys.executable, "-m", "qbilateral.rt"]
    env = {**os.environ, "QBILATERAL_RT_BIN": str(rt_binary())}
    r = subprocess.run([*launcher, "--preset", "2ch-mimo", "--duration", "0.3", "--quiet", "--stats-json", stats],
                       capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    s = load_json(stats)
    assert s["controller"]["preset"] == "2ch-mimo" and s["controller"]["inputs"] == ["th_m", "th_s"]
    assert s["controller"]["file"].startswith("/dev/fd/")
    dj = tmp_path / "d.json"
    r = subprocess.run([sys.executable, "-m", "qbilateral", "design", "2ch-miso-divided", "--json"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    dj.write_text(r.stdout)
    out = tmp_path / "c.coef"
    r = subprocess.run([*launcher, "--design", dj, "--write-coef", out], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert "input acc_m - acc_s" in out.read_text() and "n_states 5" in out.read_text()
    r = subprocess.run([*launcher, "--preset", "no-such-preset"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "no-such-preset" in r.stderr


@pytest.fixture(scope="module")
def hw_lib(tmp_path_factory):
    return build_hw_example(tmp_path_factory.mktemp("hw"))


def _read_log(path):
    return {k: float(v) for k, v in (line.split() for line in Path(path).read_text().splitlines())}


def test_dlopen_hardware_library(tmp_path, coefs, hw_lib):
    """The runner drives a user library through qbilateral/hw.h: one read and one write per
    period with increasing deadlines, a final zero-torque write, close; and the loop closes
    through it (the slave follows the pushed master)."""
    log = tmp_path / "hw.log"
    stats = tmp_path / "s.json"
    r = run(["--coef", coefs["2ch-miso"], "--hw", hw_lib, "--hw-args", f"log={log},push=0.002",
             "--duration", 1, "--quiet", "--stats-json", stats])
    assert r.returncode == 0, r.stderr
    h = _read_log(log)
    assert h["reads"] == 5000 and h["writes"] == 5001 and h["sides"] == 3
    assert h["sequence_errors"] == 0 and h["t_ns_errors"] == 0
    assert h["last_tau_m"] == 0.0 and h["last_tau_s"] == 0.0
    s = load_json(stats)
    assert s["hw"] == str(hw_lib) and s["steps"] == 5000
    assert h["max_th_m"] > 0.5
    assert abs(h["th_m"] - h["th_s"]) < 0.01 * h["max_th_m"]
    assert s["tracking"]["max_abs_error"] < 0.01 * s["tracking"]["max_abs_master"]


def test_dlopen_failures(tmp_path, coefs, hw_lib):
    """A failing read stops the runner with status 3 after zero torque, and so does a library
    that refuses to open (bad arguments); a path that is not a hardware library (missing,
    not a shared object, without the ABI symbols) is a bad --hw value: status 2."""
    log = tmp_path / "hw.log"
    stats = tmp_path / "s.json"
    r = run(["--coef", coefs["2ch-miso"], "--hw", hw_lib, "--hw-args", f"log={log},fail_read_at=100",
             "--duration", 1, "--quiet", "--stats-json", stats])
    assert r.returncode == 3 and "hardware read failed at step 100" in r.stderr
    s = load_json(stats)
    h = _read_log(log)
    assert s["exit"] == "hw_error" and s["steps"] == 100
    assert h["reads"] == 100 and h["writes"] == 101 and h["last_tau_m"] == 0.0
    r = run(["--coef", coefs["2ch-miso"], "--hw", hw_lib, "--hw-args", "bogus=1", "--duration", 0.1])
    assert r.returncode == 3 and "unknown argument 'bogus=1'" in r.stderr
    libm = tmp_path / "nosyms.so"
    src = tmp_path / "nosyms.c"
    src.write_text("int qb_hw_abi_version(void) { return 1; }\n")
    subprocess.run([CC, "-shared", "-fPIC", "-o", str(libm), str(src)], check=True)
    r = run(["--coef", coefs["2ch-miso"], "--hw", libm, "--duration", 0.1])
    assert r.returncode == 2 and "does not export" in r.stderr  # not a hardware library: a bad --hw value
    for bad in (tmp_path / "nope.so", "/dev/null", src):
        r = run(["--coef", coefs["2ch-miso"], "--hw", bad, "--duration", 0.1])
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert f"--hw must be 'sim' or a hardware library (qbilateral/hw.h), got '{bad}'" in r.stderr


BAD_OPTIONS = [  # (arguments, words the one-line message must contain)
    (["--period-us", "0"], "--period-us must be a number in [10, 1e+06] us, got '0'"),
    (["--period-us", "-1"], "got '-1'"),
    (["--period-us", "nan"], "got 'nan'"),
    (["--period-us", "inf"], "got 'inf'"),
    (["--period-us", "1e308"], "got '1e308'"),
    (["--period-us", "1e-320"], "got '1e-320'"),
    (["--period-us", "200us"], "got '200us'"),
    (["--period-us="], "--period-us must be a number"),
    (["--duration", "0"], "--duration must be a number in (0, 1e+07] s, got '0'"),
    (["--duration", "-5"], "got '-5'"),
    (["--duration", "1e308"], "got '1e308'"),
    (["--duration", "1e-320"], "got '1e-320'"),
    (["--duration", "1e-5"], "--duration must be at least one period (0.0002 s)"),
    (["--report-every", "-1"], "--report-every must be a number in [0, 1e+07] s"),
    (["--report-every", "1e-320"], "--report-every must be a number in [0, 1e+07] s, got '1e-320'"),
    (["--report-every", "5e-5"], "--report-every must be 0 (off) or at least one period"),
    (["--settle", "1e308"], "--settle must be a number in [0, 1e+07] s, got '1e308'"),
    (["--wd-timeout-ms", "0"], "--wd-timeout-ms must be a number in (0, 60000] ms, got '0'"),
    (["--wd-timeout-ms", "1e-3"], "--wd-timeout-ms must be at least one period (0.2 ms)"),
    (["--max-age-ms", "-1"], "--max-age-ms must be a number in [0, 60000] ms, got '-1'"),
    (["--max-lead-ms", "1e9"], "--max-lead-ms must be a number in [0, 60000] ms, got '1e9'"),
    (["--resume-ramp-ms", "nan"], "--resume-ramp-ms must be a number in [0, 60000] ms, got 'nan'"),
    (["--resume-ramp-ms", "-1"], "got '-1'"),
    (["--tau-max", "0"], "--tau-max must be a number in [1e-06, 10000] N m, got '0'"),
    (["--tau-max", "1e308"], "got '1e308'"),
    (["--tau-max", "1e-320"], "got '1e-320'"),
    (["--tau-max", "off"], "got 'off'"),
    (["--tau-rate-max", "-5"], "--tau-rate-max must be a number in [0.001, 1e+09] N m/s or 'off', got '-5'"),
    (["--tau-rate-max", "inf"], "got 'inf'"),
    (["--th-max", "0"], "--th-max must be a number in [1e-06, 1e+09] rad or 'off', got '0'"),
    (["--th-step-max", "-0.1"], "--th-step-max must be a number"),
    (["--acc-max", "nan"], "--acc-max must be a number"),
    (["--acc-step-max", "0"], "--acc-step-max must be a number"),
    (["--f-max", "1e308"], "--f-max must be a number"),
    (["--f-step-max", "x"], "--f-step-max must be a number"),
    (["--trace-every", "0"], "--trace-every must be an integer in [1, 1000000000], got '0'"),
    (["--trace-every", "1e3"], "got '1e3'"),
    (["--trace-every", "99999999999999999999"], "got '99999999999999999999'"),
    (["--priority", "100"], "--priority must be an integer in [1, 99], got '100'"),
    (["--cpu", "-1"], "--cpu must be an integer in [0, "),
    (["--wd-resume", "0"], "--wd-resume must be an integer in [1, 1000000], got '0'"),
    (["--duration", "1e6", "--trace", "TRACE", "--trace-every", "1"], "above the trace budget of 128 MiB"),
    (["--role", "boss"], "--role must be local, master or slave, got 'boss'"),
    (["--safe", "maybe"], "--safe must be zero or hold, got 'maybe'"),
    (["--hw", ""], "--hw must be 'sim' or the path of a hardware library"),
    (["--role", "slave", "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9", "--insecure", "--key-file", "KEY"],
     "--insecure and --key-file exclude each other"),
    (["--key-file", "KEY"], "--key-file/--insecure need --role master or slave"),
    (["--bogus"], "unknown option '--bogus'"),
    (["--bogus", "1"], "unknown option '--bogus'"),
    (["--quiet=1"], "unknown option '--quiet=1'"),
    (["--duration"], "--duration: a value is missing"),
    (["--coef"], "--coef: a value is missing"),
]


@pytest.mark.parametrize("args,words", BAD_OPTIONS, ids=[" ".join(a)[:40] for a, _ in BAD_OPTIONS])
def test_bad_option_values(tmp_path, coefs, args, words):
    """Every option value is range-checked where it enters: one line naming the option, the
    valid range and the value, exit status 2, before anything runs."""
    from rt_support import make_key

    key = make_key(tmp_path / "k.key")
    args = [str(key) if a == "KEY" else str(tmp_path / "t.csv") if a == "TRACE" else a for a in args]
    head = [] if args[0] == "--coef" else ["--coef", coefs["2ch-miso"]]
    r = run([*head, *args])
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("qbilateral-rt: error: "), r.stderr
    assert words in r.stderr, r.stderr
    assert not (tmp_path / "t.csv").exists()


BAD_SIM = [  # the simulated plant's settings: the ranges of the scenario keys (qbilateral._errors.QUANTITIES)
    ("plant.master.inertia=1e-320", "--sim plant.master.inertia must be a number in [1e-12, 1e+06] kg m^2"),
    ("plant.slave.inertia=0", "--sim plant.slave.inertia must be a number in [1e-12"),
    ("plant.master.damping=1e308", "--sim plant.master.damping must be 0 or a number in [1e-12, 1e+06] N m s/rad"),
    ("plant.slave.coulomb_velocity=1e-320", "--sim plant.slave.coulomb_velocity must be a number in [1e-09"),
    ("environment.stiffness=1e308", "--sim environment.stiffness must be a number in [1e-12, 1e+12] N m/rad"),
    ("environment.exponent=0", "--sim environment.exponent must be a number in [0.001, 10]"),
    ("operator.motion.frequency=1e308", "--sim operator.motion.frequency must be 0 or a number in [1e-06, 1e+08] Hz"),
    ("operator.motion.approach_time=0", "--sim operator.motion.approach_time must be a number in [1e-09, 1e+06] s"),
    ("accelerometer.noise_density_g=-1", "--sim accelerometer.noise_density_g must be 0 or a number"),
    ("accelerometer.range_g=nan", "--sim accelerometer.range_g must be a number"),
    ("encoder.counts_per_rev=1e308", "--sim encoder.counts_per_rev must be an integer in [0, 9007199254740992]"),
    ("timing.substeps=123456789", "--sim timing.substeps must be an integer in [1, 64], got '123456789'"),
    ("timing.substeps=2.5", "--sim timing.substeps must be an integer in [1, 64], got '2.5'"),
    ("actuator.delay_samples=1e9", "--sim actuator.delay_samples must be an integer in [0, 64]"),
    ("plant.master.inertia=true", "--sim plant.master.inertia must be a number"),
    ("environment.type=true", "environment.type must be one of none|kelvin_voigt|hunt_crossley"),
]


@pytest.mark.parametrize("item,words", BAD_SIM, ids=[i for i, _ in BAD_SIM])
def test_bad_simulated_plant_settings(coefs, item, words):
    """--sim values are range-checked like the scenario keys they mirror: one line naming
    the key, the range and the value, exit 2 (J = 1e-320 used to stop the run with a
    'hardware write failed' and status 3; a negative noise density ran)."""
    r = run(["--coef", coefs["2ch-miso"], "--duration", 0.05, "--quiet", "--sim", item])
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert r.stderr.count("\n") == 1 and words in r.stderr, r.stderr


def test_help_states_the_exit_statuses():
    r = run(["--help"])
    assert r.returncode == 0
    text = r.stdout[r.stdout.index("exit status:"):]
    for line in ("0 the run lasted --duration", "2 bad usage", "3 the hardware failed", "4 the link", "5 a safety FAULT",
                 "128+N stopped by signal N (SIGINT 130"):
        assert line in " ".join(text.split()), line
