"""The UDP link under attack (issue 8, section 4): forged frames between good ones, a flood
of forged frames from the peer's address, pauses of the peer with the torque ramp after
each resume, and the key file rules.  Two qbilateral-rt processes on 127.0.0.1; every load
is bounded in count and time."""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from link_attack_support import can_spoof, flood, resume_windows, side, wait_statuses, wait_until  # noqa: E402
from rt_support import LOOPBACK, Proxy, frame, free_port, make_key, procs, rt_binary, write_coef  # noqa: E402,F401

TAU_MAX = 2.23  # N m: the paper's actuators, the design's default torque limit


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from qbilateral.rt import side_coef_text

    d = tmp_path_factory.mktemp("attacks")
    out = {"miso": write_coef(d / "miso.coef", "2ch-miso"), "key": make_key(d / "link.key")}
    for role in ("master", "slave"):
        out[f"4ch-{role}"] = d / f"4ch-{role}.coef"
        out[f"4ch-{role}"].write_text(side_coef_text(role))
    return out


# ------------------------------------------------------------ rejected frames ----


def test_one_forged_frame_per_nine_good_ones_does_not_keep_the_link_safe(procs, setup, tmp_path):
    """Issue 8: a frame failing its tag restarted the watchdog's resume count, so one forged
    frame (from the peer's address, a wrong key) per nine good ones kept both sides SAFE for
    ever (--wd-resume 10).  Rejected frames must change nothing but their counter: each side
    reaches RUNNING within 0.5 s, after exactly 10 good frames, and stays there; the slave
    tracks."""
    pm, ps = free_port(), free_port()
    sm, ss = tmp_path / "master.json", tmp_path / "slave.json"
    c, k = setup["miso"], setup["key"]
    with Proxy((LOOPBACK, pm), (LOOPBACK, ps), forge_every=9) as px:
        slave = procs.start(side("slave", c, k, ps, px.port_for_slave, ss, 2.5))
        master = procs.start(side("master", c, k, pm, px.port_for_master, sm, 2.5))
        d_s, d_m = wait_statuses(30, (slave, ss), (master, sm))
    for d, direction in ((d_s, "m2s"), (d_m, "s2m")):
        wd, link = d["watchdog"], d["link"]
        forged = px.count[direction]["forge"]
        assert forged > 1000 and link["dropped"]["bad_tag"] >= 0.8 * forged, (forged, link["dropped"])
        resumed = [e for e in wd["events"] if e["event"] == "resumed"]
        assert resumed and resumed[0]["good_frames"] == 10 and resumed[0]["t_s"] < 0.5, wd
        # RUNNING from then on (a loaded machine may cause a short timeout: < 2 % SAFE; the
        # side that ends last sees the other go away).  The SAFE steps before the first
        # resume are the peer's start-up (a loaded machine starts the second process late:
        # 685 steps once in a full suite run beside a build), not a kept-safe link
        before = resumed[0]["t_s"] * d["steps"] / 2.5 + 1
        assert wd["safe_steps"] - before < 0.02 * d["steps"], (wd, before)
    t = d_s["tracking"]  # samples: from 0.5 s after the last resume
    assert t["samples"] > 4000 and t["rms_error"] < 0.02 * t["rms_master"], t


# ---------------------------------------------------------------------- flood ----

# The flood: bursts of 400 forged frames every 4.37 ms (92k frames/s; not a multiple of the
# period, so the bursts do not lock to one phase of the loop) for 1.5 s, from the peer's
# address (so each one costs a system call and an HMAC, ~0.6-3 us here).  Drained to the
# end (the old runner, the kernel's default queue of ~200 frames), a burst costs one
# period 100-300 us; with the budget the slave takes 16 per period, the kernel drops what
# its 32 KiB queue cannot hold, and the genuine frame of each period still finds room
# often enough.
FLOOD = dict(bursts=343, burst=400, interval_s=4.37e-3)


def _flood_run(procs, setup, tmp_path, target):
    """3 s master -> slave; from t = 0.8 s the flood goes, from the master's address, to the
    slave (target "slave...") or, for the baseline with the same CPU load, to a sink socket
    nobody reads (target "sink...").  The flooder spoofs the master's address with a raw
    socket where permitted (the genuine frames then go straight from runner to runner);
    otherwise the master talks through a proxy whose socket the flooder shares.  With two
    CPUs or more the slave runs alone on the last one (--cpu) and everything else (master,
    proxy thread, flooder) on the first, so the slave's times measure its own work, not the
    test's load on a small machine."""
    pm, ps = free_port(), free_port()
    sm, ss = tmp_path / f"{target}-master.json", tmp_path / f"{target}-slave.json"
    c, k = setup["miso"], setup["key"]
    cpus = sorted(os.sched_getaffinity(0))
    pin = len(cpus) >= 2
    others = {cpus[0]} if pin else None
    cpu_s, cpu_m = (["--cpu", cpus[-1]], ["--cpu", cpus[0]]) if pin else ([], [])
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind((LOOPBACK, 0))
    port = ps if target.startswith("slave") else sink.getsockname()[1]
    try:
        if can_spoof():
            slave = procs.start(side("slave", c, k, ps, pm, ss, 3, *cpu_s))
            master = procs.start(side("master", c, k, pm, ps, sm, 3, *cpu_m))
            wait_until(time.monotonic(), 0.8)
            sent = flood(port, **FLOOD, src_port=pm, cpus=others)
            d_s, _ = wait_statuses(30, (slave, ss), (master, sm))
        else:
            if pin:  # the proxy thread inherits this thread's affinity when it starts
                os.sched_setaffinity(0, others)
            with Proxy((LOOPBACK, pm), (LOOPBACK, ps)) as px:
                if pin:
                    os.sched_setaffinity(0, set(cpus))
                slave = procs.start(side("slave", c, k, ps, px.port_for_slave, ss, 3, *cpu_s))
                master = procs.start(side("master", c, k, pm, px.port_for_master, sm, 3, *cpu_m))
                wait_until(time.monotonic(), 0.8)
                sent = flood(port, **FLOOD, sock=px.sock["s"], cpus=others)
                d_s, _ = wait_statuses(30, (slave, ss), (master, sm))
    finally:
        os.sched_setaffinity(0, set(cpus))
        sink.close()
    return sent, d_s


def _flood_problems(sent, base, d):
    """What a flood run (d) against its baseline (base) violates of the timing and link
    bounds (empty: none)."""
    out = []
    if d["overruns"] > base["overruns"] + 0.005 * d["steps"]:
        out.append(f"overruns {d['overruns']} vs baseline {base['overruns']}")
    p99, p99_base = d["compute_ns"]["p99"], base["compute_ns"]["p99"]
    if p99 > p99_base + 60_000 or p99 > 120_000:
        out.append(f"compute p99 {p99} ns vs baseline {p99_base} ns")
    wd, t = d["watchdog"], d["tracking"]
    if wd["safe_entries"] != 0 or wd["final_state"] != "running":
        out.append(f"watchdog {wd['safe_entries']} SAFE entries, final {wd['final_state']}")
    if d["link"]["accepted"] < 0.5 * d["steps"]:
        out.append(f"accepted {d['link']['accepted']} of {d['steps']}")
    if not t["rms_error"] < 0.02 * t["rms_master"]:
        out.append(f"tracking {t}")
    return out


def test_flood_of_forged_frames_keeps_the_period_and_the_link(procs, setup, tmp_path):
    """Issue 8: a flood of forged frames was drained to the end every period and pushed the
    loop past it.  With the receive budget (16 datagrams per period) the slave's overruns
    stay within 0.5 % of the periods of the baseline run's (the same flood sent elsewhere,
    so the same CPU load) and its compute time p99 within 60 us of the baseline's (16 x ~3
    us) and under 0.6 of the 200 us period (drained to the end: p99 +95..130 us and up to
    200 overruns); the genuine frames still get through (no SAFE, >= 50 % accepted,
    tracking within 2 %).  Timing on a shared 2-CPU machine is disturbed by other loads:
    the pair of runs is repeated up to 3 times and one must meet every bound (the drained
    runner misses them systematically).  The counters show the flood: every forged frame
    that reached the socket is dropped as bad_tag or by the kernel (kernel_drops; a few may
    be lost before, in the loopback device's backlog, invisible to the socket), and
    thousands waited for a later period (frames_deferred)."""
    tried = []
    for attempt in range(3):
        sent_base, base = _flood_run(procs, setup, tmp_path, f"sink{attempt}")
        sent, d = _flood_run(procs, setup, tmp_path, f"slave{attempt}")
        assert sent == sent_base == FLOOD["bursts"] * FLOOD["burst"]
        problems = _flood_problems(sent, base, d)
        tried.append(problems)
        if not problems:
            break
    assert not problems, tried
    link = d["link"]
    assert link["max_abs_remote_position"] < 0.55  # no forged 1000 rad reached the controller
    # the kernel may drop a few genuine frames too: the flood fills the queue they share
    lost = d["steps"] - link["accepted"]
    assert link["dropped"]["bad_tag"] <= sent and link["dropped"]["bad_tag"] + link["kernel_drops"] <= sent + lost, link
    assert link["dropped"]["bad_tag"] + link["kernel_drops"] >= 0.98 * sent, link
    assert link["kernel_drops"] > 0 and link["frames_deferred"] >= 0.05 * sent, link
    assert base["link"]["frames_deferred"] < 0.01 * sent and base["link"]["dropped"]["bad_tag"] == 0


def test_kernel_drops_and_deferred_frames_are_counted(procs, setup, tmp_path):
    """The master is stopped (its frames stop; the slave empties its queue), then the slave
    (SIGSTOP) while 400 forged frames from the peer's address fill its 32 KiB receive
    queue: the kernel drops the rest (SO_RXQ_OVFL: kernel_drops), and after SIGCONT the
    queued ones are taken 16 per period (frames_deferred); every one is accounted for as
    bad_tag or kernel drop, and the link resumes when the master continues."""
    pm, ps = free_port(), free_port()
    ss = tmp_path / "slave.json"
    c, k = setup["miso"], setup["key"]
    forged = [frame(b"not the key, 16+ bytes", 0, 2**62 + i, time.time_ns(), [1000.0]) for i in range(400)]
    with Proxy((LOOPBACK, pm), (LOOPBACK, ps)) as px:
        slave = procs.start(side("slave", c, k, ps, px.port_for_slave, ss, 2))
        master = procs.start(side("master", c, k, pm, px.port_for_master, sm := tmp_path / "m.json", 2))
        t0 = time.monotonic()
        wait_until(t0, 0.7)
        master.send_signal(signal.SIGSTOP)
        try:
            time.sleep(0.05)  # the slave takes the last genuine frames: its queue is empty
            slave.send_signal(signal.SIGSTOP)
            try:
                time.sleep(0.01)
                sent = 0
                for f in forged:  # from the proxy's socket: the slave's peer address
                    sent += px.sock["s"].sendto(f, (LOOPBACK, ps)) == len(f)
            finally:
                slave.send_signal(signal.SIGCONT)
        finally:
            master.send_signal(signal.SIGCONT)
        d, _ = wait_statuses(30, (slave, ss), (master, sm))
    link = d["link"]
    assert sent == 400
    assert link["kernel_drops"] >= 100, link  # the queue holds ~64 frames
    assert link["dropped"]["bad_tag"] >= 32 and link["dropped"]["bad_tag"] + link["kernel_drops"] >= 400, link
    assert link["frames_deferred"] >= 16, link  # the queue took >= 2 periods to empty
    assert link["frames_received"] + link["kernel_drops"] >= sent + link["accepted"]
    resumed = [e for e in d["watchdog"]["events"] if e["event"] == "resumed"]
    assert len(resumed) >= 2 and resumed[-1]["t_s"] > 0.75, d["watchdog"]["events"]


# --------------------------------------------------------- pauses and the ramp ----


def _paused_pair(procs, setup, tmp_path, layout, *extra):
    """3.2 s pair, slave traced every period; the master is stopped (SIGSTOP) for 100 ms at
    t = 1.0, 1.7 and 2.4 s, so the slave's watchdog goes SAFE (20 ms timeout) and resumes."""
    # A run whose clean window (RUNNING before the first pause) was not clean is not a trial
    # of the resume behaviour: a loaded host stalled a process past the 20 ms watchdog (seen
    # in CI with other jobs on the machine).  Up to three pairs; the last one is asserted.
    for attempt in range(3):
        d, tr, clean, windows = _one_paused_pair(procs, setup, tmp_path / f"try{attempt}", layout, *extra)
        if np.all(tr["state"][clean] == 1):
            break
    assert np.all(tr["state"][clean] == 1), "the pair was not RUNNING before the first pause in 3 tries"
    return d, tr, clean, windows


def _one_paused_pair(procs, setup, tmp_path, layout, *extra):
    tmp_path.mkdir(parents=True, exist_ok=True)
    pm, ps = free_port(), free_port()
    ss, trace = tmp_path / "slave.json", tmp_path / "slave.csv"
    k = setup["key"]
    cm, cs = (setup["4ch-master"], setup["4ch-slave"]) if layout == "4ch" else (setup["miso"], setup["miso"])
    slave = procs.start(side("slave", cs, k, ps, pm, ss, 3.2, "--trace", trace, "--trace-every", 1, *extra))
    master = procs.start(side("master", cm, k, pm, ps, sm := tmp_path / "master.json", 3.2, *extra))
    t0 = time.monotonic()
    for t in (1.0, 1.7, 2.4):
        wait_until(t0, t)
        master.send_signal(signal.SIGSTOP)
        time.sleep(0.1)
        master.send_signal(signal.SIGCONT)
    d, _ = wait_statuses(30, (slave, ss), (master, sm))
    tr = np.genfromtxt(trace, delimiter=",", names=True)
    clean = (tr["t"] > 0.4) & (tr["t"] < 0.98)  # RUNNING, before the first pause
    starts, windows = resume_windows(tr, d["watchdog"]["events"], 1500)  # 0.3 s from each resume
    return d, tr, clean, windows


def _check_ramp(tr, windows, bound, u_max=1.0):
    """In each window: zero torque in the resume period; under the ramp's envelope
    |tau[k]| <= g(k + 2) x u_max, g(k) = min(1, k / 500) (100 ms at 200 us; + 2 periods for
    late wake-ups, since the ramp runs on the clock); <= bound throughout."""
    for w in windows:
        idx = np.flatnonzero(w)
        tau = np.abs(tr["tau_s"][idx])
        g = np.minimum(1.0, (np.arange(len(tau)) + 2) / 500.0)
        assert tau[0] == 0.0, tau[:5]
        assert np.all(tau <= g * u_max), [(k, tau[k]) for k in np.flatnonzero(tau > g * u_max)[:5]]
        assert tau.max() <= bound, tau.max()


def test_torque_ramps_in_after_each_resume_2ch(procs, setup, tmp_path):
    """After each SAFE -> RUNNING the slave's torque ramps in over --resume-ramp-ms (default
    100 ms): zero torque in the resume period, under the ramp's envelope, and |tau_s| <= 0.1 x the 2.23 N m limit within 0.3 s of each resume
    (without the ramp the restarted controller commanded its largest torque at once, up to
    0.23 N m, 23x the clean run's)."""
    d, tr, clean, windows = _paused_pair(procs, setup, tmp_path, "2ch")
    # three pauses: three SAFE entries and resumes (more if a loaded machine adds a timeout)
    assert len(windows) >= 3 and d["watchdog"]["safe_entries"] >= 3, (d["exit"], d["watchdog"]["events"])
    _check_ramp(tr, windows, 0.1 * TAU_MAX)
    assert d["link"]["resume_ramp_s"] == pytest.approx(0.1)


@pytest.fixture(scope="module")
def paused_4ch(setup, tmp_path_factory):
    from rt_support import Procs

    ps = Procs()
    try:
        yield _paused_pair(ps, setup, tmp_path_factory.mktemp("paused4ch"), "4ch")
    finally:
        ps.close()


def test_torque_ramps_in_after_each_resume_4ch(paused_4ch):
    """The distributed 4ch pair (each side's DOB/RFOB): without the ramp the slave's torque
    reached 14-25 N m after a resume (6-11x the 2.23 N m limit, while the runner still
    reset the controller state on a resume); with it the torque ramps in as for 2ch and
    stays below a tenth of the limit after each of the three resumes."""
    d, tr, clean, windows = paused_4ch
    assert len(windows) >= 3, (d["exit"], d.get("fault"), d["watchdog"]["events"])
    _check_ramp(tr, windows, 0.1 * TAU_MAX)


def test_force_estimate_stays_bounded_after_each_resume_4ch(paused_4ch):
    """Issue 8 saw the 4ch force estimate at 13 N m after a resume.  The cause: the runner
    reset the controller state to 0 on RESUMED, so the restarted DOB/RFOB saw a step of the
    positions (measured here: ~28 N m, and the peer's safety layer then faulted on f_m);
    the runner now keeps the state.  Stated bound: the slave's force estimate (f_own, sent
    to the master) stays <= 0.1 x tau_max within 0.3 s of each resume (the three pauses', and
    any extra one a loaded machine adds), and the run is not ended by a fault."""
    d, tr, clean, windows = paused_4ch
    assert d["exit"] != "fault" and len(windows) >= 3, (d["exit"], d.get("fault"))
    for w in windows:
        assert np.abs(tr["f_own"][w]).max() <= 0.1 * TAU_MAX, np.abs(tr["f_own"][w]).max()


# ------------------------------------------------------------------- key files ----


def _start(args, timeout=20):
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout)


def _slave_with_key(setup, key, *extra):
    return _start([rt_binary(), "--coef", setup["miso"], "--role", "slave", "--bind", f"{LOOPBACK}:{free_port()}",
                   "--peer", f"{LOOPBACK}:{free_port()}", "--key-file", key, "--duration", 0.05, "--report-every", 0,
                   *extra])


def _key(path: Path, data: bytes, mode: int = 0o600) -> Path:
    path.write_bytes(data)
    os.chmod(path, mode)
    return path


RNG = random.Random(8)
GOOD = RNG.randbytes(32)


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o620, 0o602, 0o660, 0o601, 0o610], ids=lambda m: f"{m:04o}")
def test_key_file_accessible_to_group_or_others_is_refused(setup, tmp_path, mode):
    """OpenSSH-like: a key file readable or writable (or executable) by group or others is
    refused, not warned about: one line naming --key-file, the path and the mode, exit 2."""
    key = _key(tmp_path / "k.key", GOOD, mode)
    r = _slave_with_key(setup, key)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--key-file {key}" in lines[0] and f"mode {mode:04o}" in lines[0], r.stderr
    assert "group or others" in lines[0] and "chmod 600" in lines[0]


@pytest.mark.parametrize("name,data,rule", [pytest.param(*c, id=c[0]) for c in [
    ("all-zero", bytes(32), "1 distinct byte values"),
    ("aaaa", b"a" * 32, "1 distinct byte values"),
    ("abab", b"ab" * 16, "2 distinct byte values"),
    ("repeated-4-byte-pattern", RNG.randbytes(4) * 8, "distinct byte values"),
    ("repeated-16-byte-block", RNG.randbytes(16) * 2, "repeat every 16 bytes"),
    ("repeated-9-byte-block", (RNG.randbytes(9) * 4)[:32], "repeat every 9 bytes"),
    ("counter", bytes(range(32)), "repeat every 1 bytes"),
    ("counter-by-3", bytes((7 + 3 * i) % 256 for i in range(40)), "repeat every 1 bytes"),
    ("short", RNG.randbytes(15), "at least 16"),
    ("long", RNG.randbytes(1025), "at most 1024"),
]])
def test_low_entropy_and_bad_size_keys_are_refused(setup, tmp_path, name, data, rule):
    """All-zero, one or two repeated letters, a repeated short pattern or block, a counter,
    too short or too long: refused with one line naming --key-file, the path and the rule."""
    key = _key(tmp_path / f"{name}.key", data)
    r = _slave_with_key(setup, key)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--key-file {key}" in lines[0] and rule in lines[0], r.stderr


@pytest.mark.parametrize("kind", ["fifo", "directory", "device"])
def test_key_file_that_is_not_a_regular_file_is_refused(setup, tmp_path, kind):
    """A FIFO (opening it must not block), a directory or a device is refused at once."""
    if kind == "fifo":
        key = tmp_path / "k.fifo"
        os.mkfifo(key, 0o600)
        what = "a FIFO"
    elif kind == "directory":
        key = tmp_path / "kdir"
        key.mkdir(mode=0o700)
        what = "a directory"
    else:
        key, what = Path("/dev/null"), "a character device"
    r = _slave_with_key(setup, key)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--key-file {key}: not a regular file ({what})" in lines[0], r.stderr


def test_insecure_with_key_file_is_refused(setup, tmp_path):
    """A good key and --insecure (the publicly known key) together: a mistake, refused."""
    key = _key(tmp_path / "k.key", GOOD)
    r = _slave_with_key(setup, key, "--insecure")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--insecure and --key-file" in lines[0], r.stderr


@pytest.mark.parametrize("name,data,mode", [pytest.param(*c, id=c[0]) for c in [
    ("random-32", GOOD, 0o600),
    ("random-16", RNG.randbytes(16), 0o400),
    ("random-1024", RNG.randbytes(1024), 0o600),
    ("hex-text", RNG.randbytes(32).hex().encode(), 0o600),  # openssl rand -hex 32
    ("base64-text", __import__("base64").b64encode(RNG.randbytes(32)), 0o600),
]])
def test_good_keys_are_accepted(setup, tmp_path, name, data, mode):
    """Random keys of 16, 32 and 1024 bytes and random hex / base64 text, mode 0600 or 0400:
    no key error, the run starts (its first line names the link)."""
    key = _key(tmp_path / f"{name}.key", data, mode)
    r = _slave_with_key(setup, key)
    assert "--key-file" not in r.stderr and "error" not in r.stderr.split("\n")[0], r.stderr
    assert "qbilateral-rt[slave]: 2ch-miso" in r.stderr and ", link 127.0.0.1:" in r.stderr, r.stderr
