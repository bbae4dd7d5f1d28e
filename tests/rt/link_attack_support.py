"""Helpers of tests/rt/test_rt_link_attacks.py: a bounded flooder of forged frames that
sends from a given socket (so the frames come from the link peer's address), master/slave
pairs with or without a proxy in between, and trace windows around watchdog resumes.

Every load is bounded in count and time and goes only to 127.0.0.1.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from rt_support import LOOPBACK, load_json, rt_binary  # noqa: E402

FREE = ["--sim", "environment.type=none"]

# Runs as `python -c FLOODER MODE SRC DST_PORT BURSTS BURST INTERVAL_S`: every INTERVAL_S,
# BURST frames with the peer's header (version 1, n_payload 1, sender master, a fresh seq
# above any the runner uses, payload 1000 rad) and a random tag, to 127.0.0.1:DST_PORT,
# from the link peer's address: MODE "raw" spoofs the UDP source port SRC through a raw
# socket (as an attacker on the network would; needs CAP_NET_RAW), MODE "fd" sends through
# the inherited socket SRC (a proxy's, bound to the peer address).  Prints the number sent.
FLOODER = r"""
import os, socket, struct, sys, time
mode, src, port = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
bursts, burst, interval = int(sys.argv[4]), int(sys.argv[5]), float(sys.argv[6])
frames = [struct.pack("<BBBBQqd", 1, 1, 0, 0, 2**62 + i, time.time_ns(), 1000.0) + os.urandom(16) for i in range(1024)]
lo = socket.inet_aton("127.0.0.1")
if mode == "raw":
    s = socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW)
    def packet(f):  # IPv4 header (length and checksum filled in by the kernel) + UDP (no checksum)
        udp = struct.pack("!HHHH", src, port, 8 + len(f), 0) + f
        return struct.pack("!BBHHHBBH4s4s", 0x45, 0, 20 + len(udp), 0, 0, 64, socket.IPPROTO_UDP, 0, lo, lo) + udp
    frames = [packet(f) for f in frames]
    dest = ("127.0.0.1", 0)
else:
    s = socket.socket(fileno=src)
    dest = ("127.0.0.1", port)
sent, k = 0, 0
t_next = time.monotonic()
for b in range(bursts):
    for i in range(burst):
        try:
            s.sendto(frames[k & 1023], dest)
            sent += 1
        except OSError:
            pass
        k += 1
    t_next += interval
    delay = t_next - time.monotonic()
    if delay > 0:
        time.sleep(delay)
print(sent)
"""


def can_spoof() -> bool:
    """Raw IPv4 sockets are permitted (CAP_NET_RAW): the flooder can spoof the peer's address."""
    try:
        socket.socket(socket.AF_INET, socket.SOCK_RAW, socket.IPPROTO_RAW).close()
        return True
    except OSError:
        return False


def flood(port: int, bursts: int, burst: int, interval_s: float, sock=None, src_port=None, cpus=None) -> int:
    """Run the flooder in a child process (on `cpus` if given), from the peer address: spoofed
    as UDP source port `src_port` (raw socket), or through `sock` (its fd is passed to the
    child, so a Python proxy thread that owns it keeps forwarding meanwhile); the number of
    frames sent."""
    pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    if sock is not None:
        args, fds = ["fd", sock.fileno()], (sock.fileno(),)
    else:
        args, fds = ["raw", src_port], ()
    r = subprocess.run([sys.executable, "-c", FLOODER, *map(str, args), str(port), str(bursts), str(burst),
                        str(interval_s)], pass_fds=fds, capture_output=True, text=True, timeout=60, preexec_fn=pin)
    assert r.returncode == 0, r.stderr
    return int(r.stdout)


def side(role, coef, key, bind, peer, stats, duration, *extra):
    return [rt_binary(), "--coef", coef, "--role", role, "--bind", f"{LOOPBACK}:{bind}", "--peer", f"{LOOPBACK}:{peer}",
            "--key-file", key, "--duration", duration, "--stats-json", stats, "--report-every", 0, *FREE, *extra]


def wait_done(p: subprocess.Popen, timeout: float) -> str:
    """Wait for p to end (exit status not asserted: the runner's statuses are tested by
    their owner); its stderr."""
    _, err = p.communicate(timeout=timeout)
    return err


def wait_statuses(timeout: float, *runs) -> list:
    """Wait for each (process, --stats-json path) of runs to end; their status documents.
    A process that wrote none fails here with its exit code and the end of its stderr (a
    runner that stopped early says why there; a bare missing file said nothing)."""
    errs = [wait_done(p, timeout) for p, _ in runs]
    docs = []
    for (p, path), err in zip(runs, errs):
        assert Path(path).exists(), f"{Path(path).name} not written (exit {p.returncode}): {(err or '')[-2000:]}"
        docs.append(load_json(path))
    return docs


def wait_until(t0: float, t: float) -> None:
    while time.monotonic() - t0 < t:
        time.sleep(0.002)


def resume_windows(trace, events, length: int):
    """Boolean masks over the trace rows (one row per period) of the `length` periods from
    each RESUMED event after the first (the start)."""
    steps = np.arange(len(trace))
    starts = [e["step"] for e in events if e["event"] == "resumed"][1:]
    return starts, [(steps >= s) & (steps < s + length) for s in starts]
