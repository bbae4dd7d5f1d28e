"""The distributed four-channel controller (4ch-dob, role_layout 4ch-side) as two
qbilateral-rt processes on loopback: each side runs its own DOB/RFOB controller and sends
its position and its force estimate."""

from __future__ import annotations

import math
import struct
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rt_support import LOOPBACK, Proxy, free_port, load_json, make_key, procs, rt_binary, wait_ok  # noqa: E402,F401

FREE = ["--sim", "environment.type=none"]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from qbilateral.rt import side_coef_text

    d = tmp_path_factory.mktemp("link4ch")
    out = {"key": make_key(d / "link.key")}
    for role in ("master", "slave"):
        out[role] = d / f"{role}.coef"
        out[role].write_text(side_coef_text(role))
    return out


def side(role, setup, bind, peer, stats, duration, *extra):
    return [rt_binary(), "--coef", setup[role], "--role", role, "--bind", f"{LOOPBACK}:{bind}",
            "--peer", f"{LOOPBACK}:{peer}", "--key-file", setup["key"], "--duration", duration,
            "--stats-json", stats, "--report-every", 1, *extra]


def test_4ch_two_processes_track_and_send_position_and_force(procs, setup, tmp_path):
    """3 s, master and slave each with its own 4ch-side controller: frames carry 2 values
    (th, f), every frame sent while both ran is accepted, none dropped, and the slave follows
    the master's 0.5 rad sine within 2 % (rms) on both sides' view."""
    pm, ps = free_port(), free_port()
    sm, ss = tmp_path / "master.json", tmp_path / "slave.json"
    slave = procs.start(side("slave", setup, ps, pm, ss, 3, *FREE))
    master = procs.start(side("master", setup, pm, ps, sm, 3, *FREE))
    err_m, err_s = wait_ok(master, 30), wait_ok(slave, 30)
    for role, d, err in (("master", load_json(sm), err_m), ("slave", load_json(ss), err_s)):
        own, peer = ("m", "s") if role == "master" else ("s", "m")
        ctrl, link, wd, t = d["controller"], d["link"], d["watchdog"], d["tracking"]
        assert ctrl["role_layout"] == f"4ch-side {role}" and ctrl["preset"] == "4ch-dob"
        assert ctrl["inputs"] == [f"th_{own}", f"th_{peer}", f"f_{peer}"] and ctrl["n_out"] == 2
        assert f"[{role}]: 4ch-dob, {ctrl['n_states']} states, inputs 3" in err
        assert link["n_payload"] == 2 and link["payload"] == ["th", "f"]
        assert link["frames_sent"] == d["steps"] == 15000
        assert link["dropped"] == dict.fromkeys(link["dropped"], 0), link["dropped"]
        assert link["accepted"] == link["frames_received"] > 14000
        assert wd["resumes"] >= 1 and "RUNNING after 10 good frames" in err
        # the peer's force estimate arrived and is a torque of the motion's size (N m), not 0
        assert 1e-4 < link["max_abs_remote_force"] < 1.0, link
        assert link["max_abs_remote_position"] < 0.55
        # every RUNNING period after each resume's settle is tracked (how many are RUNNING
        # depends on the machine: the other process starts later on a loaded one), and
        # enough of them for the rms
        settle = round(t["settle_s"] * 1e9 / d["period_ns"])
        assert t["samples"] >= d["steps"] - wd["safe_steps"] - wd["resumes"] * settle, (t, wd)
        assert t["samples"] > 2000 and t["rms_master"] > 0.25
        assert t["rms_error"] < 0.02 * t["rms_master"], t


def test_4ch_frames_on_the_wire_carry_position_and_force(procs, setup, tmp_path):
    """Through a transparent proxy (no impairment): every frame is 20 + 2*8 + 16 bytes with
    n_payload 2; slot 1 is the sender's position (within the motion), slot 2 its force
    estimate (finite, not identically 0)."""
    pm, ps = free_port(), free_port()
    sm, ss = tmp_path / "master.json", tmp_path / "slave.json"
    with Proxy((LOOPBACK, pm), (LOOPBACK, ps)) as px:
        slave = procs.start(side("slave", setup, ps, px.port_for_slave, ss, 2, *FREE))
        master = procs.start(side("master", setup, pm, px.port_for_master, sm, 2, *FREE))
        wait_ok(master, 30)
        wait_ok(slave, 30)
    for direction, sender in (("m2s", 0), ("s2m", 1)):
        hist = px.history[direction]
        assert px.count[direction]["frames"] > 8000 and len(hist) == 200
        forces = []
        for data in hist:
            assert len(data) == 52 and data[0] == 1 and data[1] == 2 and data[2] == sender
            th, f = struct.unpack_from("<2d", data, 20)
            assert abs(th) < 0.55 and math.isfinite(f)
            forces.append(f)
        assert max(abs(f) for f in forces) > 1e-5, forces[:5]
    for p in (sm, ss):
        d = load_json(p)
        assert d["link"]["n_payload"] == 2 and d["tracking"]["rms_error"] < 0.03 * d["tracking"]["rms_master"]


def _run(args, timeout=20):
    return subprocess.run([str(a) for a in args], capture_output=True, text=True, timeout=timeout)


def test_4ch_side_file_is_refused_for_the_wrong_role_and_bad_layouts(setup, tmp_path):
    """A side's coefficients run only as that side; a 4ch-side file needs exactly the inputs
    [th_own, th_peer, f_peer]; force-estimate inputs need role_layout 4ch-side."""
    key = setup["key"]
    link = ["--bind", f"{LOOPBACK}:{free_port()}", "--peer", f"{LOOPBACK}:{free_port()}", "--key-file", key,
            "--duration", 0.1]
    r = _run([rt_binary(), "--coef", setup["master"], "--role", "slave", *link])
    assert r.returncode == 2 and "4ch-side controller of the master; run it with --role master" in r.stderr
    r = _run([rt_binary(), "--coef", setup["slave"], "--duration", 0.1])
    assert r.returncode == 2 and "run it with --role slave" in r.stderr
    text = Path(setup["master"]).read_text()
    bad = tmp_path / "bad.coef"
    bad.write_text(text.replace("input th_m\ninput th_s", "input th_s\ninput th_m"))
    r = _run([rt_binary(), "--coef", bad, "--role", "master", *link])
    assert r.returncode == 2 and "needs the inputs th_m, th_s, f_s in this order" in r.stderr
    bad.write_text(text.replace("role_layout 4ch-side master\n", ""))
    r = _run([rt_binary(), "--coef", bad, "--role", "master", *link])
    assert r.returncode == 2 and "f_m, f_s are inputs only with role_layout 4ch-side" in r.stderr
    bad.write_text(text.replace("role_layout 4ch-side master", "role_layout 4ch-side both"))
    r = _run([rt_binary(), "--coef", bad, "--role", "master", *link])
    assert r.returncode == 2 and "needs the side: master or slave" in r.stderr


def test_launcher_builds_the_side_for_the_role(tmp_path):
    """`--preset 4ch-dob --role master|slave --write-coef` writes the side's file (the same
    text as side_coef_text); without a link role 4ch-dob stays the folded controller."""
    from qbilateral.rt import coef_text, design_document, side_coef_text

    for role in ("master", "slave"):
        out = tmp_path / f"{role}.coef"
        r = _run([sys.executable, "-m", "qbilateral.rt", "--preset", "4ch-dob", "--role", role, "--write-coef", out], 60)
        assert r.returncode == 0, r.stderr
        assert out.read_text() == side_coef_text(role)
        assert f"role_layout 4ch-side {role}" in out.read_text()
    out = tmp_path / "folded.coef"
    r = _run([sys.executable, "-m", "qbilateral.rt", "--preset", "4ch-dob", "--write-coef", out], 60)
    assert r.returncode == 0, r.stderr
    assert out.read_text() == coef_text(design_document("4ch-dob")) and "role_layout" not in out.read_text()
