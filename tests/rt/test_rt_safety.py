"""qbilateral-rt's safety layer (issue 8, section 2; docs/deploy.md "Safety layer"): a bad
sensor sample or a non-finite command latches a FAULT (zero torque from that sample on, the
controller not stepped with the bad sample, exit status 5, the reason in the stats JSON),
torques are limited in size and rate, and an unstable design is refused by the launcher.

The hardware is tests/rt/hw_example.c: it injects NaN / inf / 1e308 / a jump into one
sensor at a chosen read and records every torque the runner writes (torques=PATH), so the
tests see exactly what a drive would have received.
"""

from __future__ import annotations

import copy
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rt_support import build_hw_example, CC, CSRC, HERE, LOOPBACK, frame, free_port, load_json, make_key, procs, rt_binary, wait_status  # noqa: E402,F401

TS = 200e-6
TAU_MAX = 2.23  # the paper's actuators: the default limit


@pytest.fixture(scope="module")
def hw_lib(tmp_path_factory):
    return build_hw_example(tmp_path_factory.mktemp("hw"))


@pytest.fixture(scope="module")
def docs():
    from qbilateral.rt import design_document

    return {p: design_document(p) for p in ("2ch-miso", "2ch-mimo-divided")}


@pytest.fixture(scope="module")
def coefs(tmp_path_factory, docs):
    from qbilateral.rt import coef_text

    d = tmp_path_factory.mktemp("coef")
    out = {}
    for p, doc in docs.items():
        out[p] = d / f"{p}.coef"
        out[p].write_text(coef_text(doc))
    return out


def run(args, timeout=60, **kw):
    return subprocess.run([str(rt_binary()), *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def torques(path) -> np.ndarray:
    """Every torque the device received: rows [k, tau_m, tau_s] (k = write number)."""
    return np.loadtxt(path, ndmin=2)


def hw_log(path) -> dict:
    return {k: float(v) for k, v in (line.split() for line in Path(path).read_text().splitlines())}


INJECT = [  # (kind, signal, preset, reason, stats value)
    ("nan", "th_m", "2ch-miso", "sensor_nonfinite", "nan"),
    ("inf", "th_s", "2ch-miso", "sensor_nonfinite", "inf"),
    ("-inf", "th_m", "2ch-miso", "sensor_nonfinite", "-inf"),
    ("big", "th_s", "2ch-miso", "sensor_range", 1e308),
    ("jump", "th_m", "2ch-miso", "sensor_step", None),
    ("nan", "acc_s", "2ch-mimo-divided", "sensor_nonfinite", "nan"),
]


@pytest.mark.parametrize("kind,sig,preset,reason,value", INJECT, ids=[f"{k}-{s}-{p}" for k, s, p, *_ in INJECT])
def test_one_bad_sensor_sample_latches_a_fault(tmp_path, hw_lib, coefs, kind, sig, preset, reason, value):
    """One bad sample at read K: the device receives zero torque from write K on (and never
    a non-finite one), the controller is not stepped with it, the runner stops with exit
    status 5 and the stats JSON records why, where and when, with the sensor values."""
    K = 400
    tq, log, stats = tmp_path / "tau.txt", tmp_path / "hw.log", tmp_path / "s.json"
    r = run(["--coef", coefs[preset], "--hw", hw_lib, "--duration", 5, "--report-every", 0.05,
             "--hw-args", f"log={log},torques={tq},push=0.002,inject={kind},inject_at={K},inject_signal={sig}",
             "--stats-json", stats])
    assert r.returncode == 5, r.stderr
    t = torques(tq)
    assert np.all(np.isfinite(t)) and hw_log(log)["nonfinite_writes"] == 0
    assert len(t) == K + 2  # K good periods, the faulted one (zero), the final zero write
    assert np.any(t[:K, 1:] != 0.0)  # the device was being driven before the fault
    assert np.all(t[K:, 1:] == 0.0)
    s = load_json(stats)
    f = s["fault"]
    assert s["exit"] == "fault" and s["exit_status"] == 5 and s["steps"] == K + 1
    assert f["reason"] == reason and f["signal"] == sig and f["where"] == "device" and f["step"] == K
    assert f["controller_stepped"] is False and f["controller_output"] is None
    assert f["torque_after"] == [0, 0] and f["last_torque"] == list(t[K - 1, 1:])
    if value is not None:
        assert f["value"] == value and f["sensors"][sig] == value
    else:  # the jump: the step it made, about 1 rad
        assert 0.9 < f["value"] < 1.1
    assert f"FAULT {reason}: {sig}" in r.stderr and "exit status 5" in r.stderr


def test_a_sensor_the_controller_does_not_read_is_not_checked(tmp_path, hw_lib, coefs):
    """2ch-miso reads th_m - th_s only: a NaN accelerometer (a device without one may report
    anything there) neither reaches the controller nor stops the run."""
    stats = tmp_path / "s.json"
    r = run(["--coef", coefs["2ch-miso"], "--hw", hw_lib, "--duration", 0.2, "--quiet", "--stats-json", stats,
             "--hw-args", "inject=nan,inject_at=10,inject_count=100000,inject_signal=acc_m"])
    assert r.returncode == 0, r.stderr
    s = load_json(stats)
    assert s["fault"] is None and s["safety"]["checked_device"] == ["th_m", "th_s"]


def test_torque_and_rate_limits(tmp_path, hw_lib, coefs):
    """--tau-max and --tau-rate-max bound every torque the device receives, per side; the
    stats count the periods they acted in."""
    tq, stats = tmp_path / "tau.txt", tmp_path / "s.json"
    tau_max, rate = 1e-3, 0.01  # unlimited, this run reaches 2e-3 N m and 0.019 N m/s
    r = run(["--coef", coefs["2ch-miso"], "--hw", hw_lib, "--hw-args", f"torques={tq},push=0.004", "--duration", 1,
             "--quiet", "--stats-json", stats, "--tau-max", tau_max, "--tau-rate-max", rate])
    assert r.returncode == 0, r.stderr
    t = torques(tq)[:, 1:]
    assert np.max(np.abs(t)) <= tau_max and np.max(np.abs(t)) == tau_max  # it was reached
    steps = np.abs(np.diff(t[:-1], axis=0))  # the final zero write is outside the loop
    assert np.max(steps) <= rate * TS * (1 + 1e-12)
    sf = load_json(stats)["safety"]
    assert sf["tau_max"] == tau_max and sf["tau_max_source"] == "--tau-max" and sf["tau_rate_max"] == rate
    assert sf["saturated_samples"] > 100 and sf["rate_limited_samples"] > 0
    assert sf["limited"] == ["tau_m", "tau_s"]


def test_tau_max_from_the_coefficient_file(tmp_path, hw_lib, coefs, docs):
    """The coefficient file's tau_max line (written by the launcher from the design's
    parameters.tau_max) is the default limit; a file without it gets 2.23 N m."""
    from qbilateral.rt import coef_text

    doc = copy.deepcopy(docs["2ch-miso"])
    doc["parameters"]["tau_max"] = 3e-4
    text = coef_text(doc)
    assert "tau_max 0.0003\n" in text
    assert "tau_max 2.23\n" in Path(coefs["2ch-miso"]).read_text()
    c = tmp_path / "c.coef"
    c.write_text(text)
    tq, stats = tmp_path / "tau.txt", tmp_path / "s.json"
    r = run(["--coef", c, "--hw", hw_lib, "--hw-args", f"torques={tq},push=0.004", "--duration", 0.5, "--quiet",
             "--stats-json", stats])
    assert r.returncode == 0, r.stderr
    assert np.max(np.abs(torques(tq)[:, 1:])) == 3e-4
    sf = load_json(stats)["safety"]
    assert sf["tau_max"] == 3e-4 and sf["tau_max_source"] == "coefficient file"
    c.write_text("".join(line + "\n" for line in text.splitlines() if not line.startswith("tau_max")))
    r = run(["--coef", c, "--duration", 0.01, "--quiet", "--stats-json", stats])
    assert r.returncode == 0, r.stderr
    sf = load_json(stats)["safety"]
    assert sf["tau_max"] == 2.23 and sf["tau_max_source"].startswith("default")
    c.write_text(text.replace("tau_max 0.0003", "tau_max -1"))
    r = run(["--coef", c, "--duration", 0.01])
    assert r.returncode == 2 and "tau_max needs a number of N m in [1e-06, 10000]" in r.stderr


def test_a_diverging_controller_never_reaches_the_device(tmp_path, hw_lib):
    """A controller with a pole at z = 1.5 (its output doubles every ~2 periods): the device
    receives at most tau_max, never inf or NaN; when the output overflows the runner latches
    command_nonfinite (sensor checks off here, so that the command is what trips)."""
    c = tmp_path / "div.coef"
    c.write_text("format qbilateral-rt-coef 1\npreset diverging\nts 0.0002\nsign u=-Cy\nn_states 1\nn_in 1\n"
                 "n_out 2\ninput th_m - th_s\nA 1.5\nB 1\nC 1 -1\nD 0 0\n")
    tq, stats = tmp_path / "tau.txt", tmp_path / "s.json"
    r = run(["--coef", c, "--hw", hw_lib, "--hw-args", f"torques={tq},push=0.002", "--duration", 2, "--quiet",
             "--stats-json", stats, "--th-max", "off", "--th-step-max", "off"])
    assert r.returncode == 5, r.stderr
    t = torques(tq)
    assert np.all(np.isfinite(t)) and np.max(np.abs(t[:, 1:])) <= TAU_MAX
    assert np.max(np.abs(t[:, 1:])) == TAU_MAX  # it saturated on the way
    s = load_json(stats)
    f = s["fault"]
    assert f["reason"] == "command_nonfinite" and f["where"] == "controller" and f["controller_stepped"] is True
    assert f["signal"] in ("tau_m", "tau_s") and f["value"] in ("inf", "-inf", "nan")
    assert 1000 < f["step"] < 2500 and np.all(t[f["step"]:, 1:] == 0.0)
    assert s["safety"]["saturated_samples"] > 100


def _unstable_design(doc):
    """The design with the feedback sign flipped: its sampled closed loop is unstable."""
    bad = copy.deepcopy(doc)
    for k in "CD":
        bad["controller"]["discrete"][k] = (-np.asarray(bad["controller"]["discrete"][k])).tolist()
    return bad


def test_unstable_design_is_refused_unless_allowed(tmp_path, hw_lib, docs):
    """The launcher refuses a design whose discrete controller is not stable in the sampled
    closed loop with its nominal plant (and says which check); with --allow-unstable it
    runs, and the safety layer keeps the device within tau_max until it stops on a fault."""
    dj = tmp_path / "unstable.json"
    dj.write_text(json.dumps(_unstable_design(docs["2ch-miso"])))
    launcher = [sys.executable, "-m", "qbilateral.rt"]
    env = {**os.environ, "QBILATERAL_RT_BIN": str(rt_binary())}
    tq, stats = tmp_path / "tau.txt", tmp_path / "s.json"
    args = ["--design", dj, "--hw", hw_lib, "--hw-args", f"torques={tq},push=0.002", "--duration", 2, "--quiet",
            "--stats-json", stats]
    r = subprocess.run([*launcher, *map(str, args)], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "sampled closed loop of the controller with the design's nominal plant" in r.stderr
    assert "--allow-unstable" in r.stderr and not stats.exists()
    r = subprocess.run([*launcher, *map(str, args), "--allow-unstable"], capture_output=True, text=True, timeout=60,
                       env=env)
    assert r.returncode == 5, r.stderr
    t = torques(tq)
    assert np.all(np.isfinite(t)) and np.max(np.abs(t[:, 1:])) <= TAU_MAX
    s = load_json(stats)
    assert s["exit"] == "fault" and s["fault"]["reason"] in ("sensor_step", "sensor_range", "command_nonfinite")
    # the presets themselves pass the check, and --write-coef is checked the same way
    out = tmp_path / "c.coef"
    r = subprocess.run([*launcher, "--design", str(dj), "--write-coef", str(out)], capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 2 and "not stable" in r.stderr and not out.exists()
    from qbilateral.rt import check_sampled_stability

    for doc in docs.values():
        check_sampled_stability(doc)


def _slave_fed_by(tmp_path, send):
    """A 5 s slave runner (2ch-miso, no environment) whose peer is this test: send(emit)
    emits the frames, emit(seq, send_ns, th) one authenticated frame of the master's
    position.  Returns (exit status, stderr, the stats JSON)."""
    key = make_key(tmp_path / "k.key")
    kb = key.read_bytes()
    ps, peer = free_port(), free_port()
    stats = tmp_path / "s.json"
    p = subprocess.Popen([str(rt_binary()), "--coef", str(_coef(tmp_path)), "--role", "slave", "--bind",
                          f"{LOOPBACK}:{ps}", "--peer", f"{LOOPBACK}:{peer}", "--key-file", str(key), "--duration", "5",
                          "--quiet", "--stats-json", str(stats), "--sim", "environment.type=none"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((LOOPBACK, peer))
        time.sleep(0.2)
        send(lambda seq, send_ns, th: sock.sendto(frame(kb, 0, seq, send_ns, [th]), (LOOPBACK, ps)))
        out, err = p.communicate(timeout=20)
    finally:
        sock.close()
        if p.poll() is None:
            p.kill()
            p.communicate()
    return p.returncode, err, load_json(stats)


def test_link_values_are_checked_too(tmp_path):
    """The peer's position from the link passes the same checks: authenticated frames that
    bring the slave to RUNNING (the first jump from "no value" to the peer's position, while
    SAFE, is no step fault), then one whose position jumps by 5 rad: FAULT (where: link),
    exit status 5, zero torque.  The frames come every 2 ms (10 periods), so the step limit
    (0.05 rad per period of the peer's stream) allows about 0.5 rad between them.  The slave
    resumes at least once (from SAFE on the first frames); a sender that stalls past the
    watchdog (this test's Python loop on a loaded machine: CI saw 3) makes it go SAFE and
    resume again, which is the watchdog doing its job, not a failure of the check."""

    def send(emit):
        seq = time.time_ns()
        for _ in range(100):
            seq += 1
            emit(seq, time.time_ns(), 0.3)
            time.sleep(0.002)
        emit(seq + 1, time.time_ns(), 5.3)

    rc, err, s = _slave_fed_by(tmp_path, send)
    assert rc == 5, err
    f = s["fault"]
    assert f["reason"] == "sensor_step" and f["where"] == "link" and f["signal"] == "th_m"
    assert abs(f["value"] - 5.0) < 1e-12 and f["sensors"]["th_m"] == 5.3
    assert s["safety"]["checked_link"] == ["th_m"] and s["safety"]["checked_device"] == ["th_s"]
    assert s["watchdog"]["resumes"] >= 1 and "FAULT sensor_step: th_m changed by" in err


def test_link_step_limit_counts_the_peer_periods(tmp_path):
    """A frame whose sequence number is n past the one checked last spans n periods of the
    peer's loop, also when its send time is within one period of the last one (a loop that
    catches up on late periods samples several within one period of wall time; by the send
    times alone that was n = 1, and a genuine lossy run faulted): its position may move n
    step limits.  Here the frames come in pairs 1 ms apart, the second claiming a send time
    100 us after the first and a sequence number 8 on, and moving 0.3 rad (6 limits of
    0.05 rad per period, under 8): no fault, every frame accepted.  Then one frame 8 on
    that moves 1.0 rad (20 limits): FAULT sensor_step (link) with that value, exit status 5
    -- the periods' count loosens the limit only as far as the periods go."""
    pairs = 40

    def send(emit):
        seq, pos = time.time_ns(), 0.3
        for _ in range(pairs):
            t_a = time.time_ns()
            emit(seq + 1, t_a, pos)
            time.sleep(0.001)
            seq += 9
            pos = 0.6 if pos == 0.3 else 0.3
            emit(seq, t_a + 100_000, pos)
            time.sleep(0.002)
        t_a = time.time_ns()
        emit(seq + 1, t_a, pos)
        time.sleep(0.001)
        emit(seq + 9, t_a + 100_000, pos + 1.0)

    rc, err, s = _slave_fed_by(tmp_path, send)
    assert rc == 5, err
    f = s["fault"]
    assert f["reason"] == "sensor_step" and f["where"] == "link" and f["signal"] == "th_m", f
    assert abs(f["value"] - 1.0) < 1e-12, f
    assert s["link"]["accepted"] == 2 * pairs + 2, s["link"]


def _coef(tmp_path):
    from qbilateral.rt import coef_text, design_document

    c = tmp_path / "miso.coef"
    c.write_text(coef_text(design_document("2ch-miso")))
    return c


@pytest.mark.parametrize("path,value,words", [
    (("parameters", "Jm"), True, "parameters.Jm must be a real number in [1e-12, 1e6] kg m^2, got True"),
    (("parameters", "Jm"), 1e-320, "parameters.Jm must be a real number"),
    (("parameters", "Bs"), -1.0, "parameters.Bs must be 0 or a real number"),
    (("parameters", "tau_max"), True, "parameters.tau_max must be a number of N m"),
    (("parameters", "tau_max"), 1e308, "parameters.tau_max must be a number of N m"),
    (("controller", "discrete", "D"), [[True], [0.0]], "is not a number"),
    (("controller", "discrete", "A"), [[1e300, 0.0], [0.0, 1.0]], "is not stable"),
    (("controller", "discrete", "ts"), -1.0, "controller.discrete.ts must be a positive number"),
    (("preset",), "a b", "preset must be a name without spaces"),
])
def test_design_documents_with_bad_values_are_refused(tmp_path, capsys, docs, path, value, words):
    """The launcher's --design: booleans are not numbers, plant parameters and tau_max in
    their ranges, coefficients that make the sampled loop unstable refused; one line, exit 2."""
    from qbilateral.rt import main

    doc = copy.deepcopy(docs["2ch-miso"])
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    dj = tmp_path / "d.json"
    dj.write_text(json.dumps(doc))
    capsys.readouterr()
    rc = main(["--design", str(dj), "--write-coef", str(tmp_path / "c.coef")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "c.coef").exists()
