"""The C unit tests of the simulation blocks (csrc/tests/test_sim_core.c), compiled with the
system cc and run from here, plus checks of the C sources themselves."""

from __future__ import annotations

import re
import subprocess

import pytest

from sim_support import CSRC, build_c, build_prng_driver, c_normals, cc  # noqa: F401 (fixture)

#: The sources of the simulator (ss.c is the controller block it reuses).
SIM_SOURCES = ["prng.c", "actuator.c", "sensors.c", "observer.c", "signal.c", "channel.c", "sim.c", "sim_rk4.c", "sim_linear.c", "sim_pwl.c", "sim_grid.c", "sim_ode.c", "expm.c", "sim_expo.c", "sim_expo_maps.c", "sim_expo_bound.c", "sim_expo_event.c", "plant.c", "ss_filter.c", "ss.c", "sim_abi.c"]
WRAP = ["-Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free"]


@pytest.fixture(scope="module")
def c_output(cc, tmp_path_factory):
    exe = tmp_path_factory.mktemp("ctest") / "test_sim_core"
    build_c(cc, [CSRC / "tests" / "test_sim_core.c", *(CSRC / "src" / s for s in SIM_SOURCES)], exe, WRAP)
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    return res


def test_c_unit_tests_pass(c_output):
    # actuator delay/saturation/lag, channel delay/loss/hold, encoder floor, pseudo-derivative,
    # RFOB steady state, signal fill vs eval, press continuity, a whole run twice (identical)
    # and with zero allocation calls, short-workspace and bad-parameter refusal.
    assert c_output.returncode == 0, c_output.stdout + c_output.stderr
    assert "ALL OK" in c_output.stdout


# ---- an independent Python implementation of the documented PRNG (prng.h) ----
MASK = (1 << 64) - 1


def _rotl(x, k):
    return ((x << k) | (x >> (64 - k))) & MASK


def _splitmix(x):
    x = (x + 0x9E3779B97F4A7C15) & MASK
    z = x
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return x, z ^ (z >> 31)


class _Xoshiro:
    JUMP = (0x180EC6D33CFD0ABA, 0xD5A61266F0C9392C, 0xA9582618E03FC9AA, 0x39ABDC4529B1661C)

    def __init__(self, seed, stream):
        x, s = seed, []
        for _ in range(4):
            x, z = _splitmix(x)
            s.append(z)
        self.s = s
        for _ in range(stream):
            self.jump()

    def next(self):
        s = self.s
        result = (_rotl((s[1] * 5) & MASK, 7) * 9) & MASK
        t = (s[1] << 17) & MASK
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = _rotl(s[3], 45)
        return result

    def jump(self):
        acc = [0, 0, 0, 0]
        for word in self.JUMP:
            for b in range(64):
                if word >> b & 1:
                    acc = [a ^ v for a, v in zip(acc, self.s)]
                self.next()
        self.s = acc


@pytest.fixture(scope="module")
def prng_driver(cc, tmp_path_factory):
    return build_prng_driver(cc, tmp_path_factory.mktemp("prng"))


def _c_normals(exe, seed, stream, n):
    return c_normals(exe, seed, stream, n).tolist()


def _ziggurat_tables():
    """K, W, F and R parsed from the generated header (byte-checked against its generator in
    test_prng_normal.py)."""
    text = (CSRC / "src" / "prng_ziggurat_tables.h").read_text()

    def body(name):
        return re.search(rf"{name}\[256\] = \{{(.*?)\}};", text, flags=re.S).group(1)

    k = [int(h, 16) for h in re.findall(r"UINT64_C\((0x[0-9a-f]+)\)", body("QB_ZIG_K"))]
    w = [float(x) for x in body("QB_ZIG_W").replace("\n", " ").split(",")]
    f = [float(x) for x in body("QB_ZIG_F").replace("\n", " ").split(",")]
    r = float(re.search(r"#define QB_ZIG_R (\S+)", text).group(1))
    assert len(k) == len(w) == len(f) == 256
    return k, w, f, r


class _Ziggurat:
    """qb_rng_normal as prng.h documents it, on the independent xoshiro above; counts the
    paths taken."""

    def __init__(self, seed, stream):
        self.rng = _Xoshiro(seed, stream)
        self.k, self.w, self.f, self.r = _ziggurat_tables()
        self.count = {"fast": 0, "tail": 0, "tail_retry": 0, "wedge_accept": 0, "wedge_reject": 0}

    def _u_pos(self):
        return ((self.rng.next() >> 11) + 1) * 2.0**-53

    def normal(self):
        import math

        while True:
            b = self.rng.next()
            i, s, m = b & 0xFF, (b >> 8) & 1, (b >> 9) & ((1 << 52) - 1)
            x = float(m) * self.w[i]
            if m < self.k[i]:
                self.count["fast"] += 1
                return -x if s else x
            if i == 0:
                while True:
                    t = -math.log(self._u_pos()) / self.r
                    y = -math.log(self._u_pos())
                    if y + y > t * t:
                        self.count["tail"] += 1
                        return -(self.r + t) if s else self.r + t
                    self.count["tail_retry"] += 1
            u = (self.rng.next() >> 11) * 2.0**-53
            y = self.f[i] + u * (self.f[i - 1] - self.f[i])
            if y < math.exp(-0.5 * x * x):
                self.count["wedge_accept"] += 1
                return -x if s else x
            self.count["wedge_reject"] += 1


def test_prng_matches_documented_algorithm(c_output, prng_driver):
    lines = {ln.split()[1] + ln.split()[2]: ln.split()[3:] for ln in c_output.stdout.splitlines() if ln.startswith(("PRNG", "NORMAL"))}
    for key, (seed, stream) in {"seed42stream0": (42, 0), "seed42stream2": (42, 2)}.items():
        r = _Xoshiro(seed, stream)
        assert [int(v) for v in lines[key]] == [r.next() for _ in range(4)], key
    # the ziggurat as documented, bit for bit: the 4 values of test_sim_core.c, then long
    # runs of the driver, long enough that every path (tail, its retry, wedge accept and
    # reject) is taken
    z = _Ziggurat(7, 0)
    assert [float(v) for v in lines["seed7stream0"]] == [z.normal() for _ in range(4)]
    total = dict.fromkeys(z.count, 0)
    for seed, stream, n in ((7, 0, 100_000), (2024, 3, 100_000)):
        z = _Ziggurat(seed, stream)
        want = [z.normal() for _ in range(n)]
        got = _c_normals(prng_driver, seed, stream, n)
        bad = [j for j in range(n) if got[j] != want[j]]
        assert not bad, f"seed {seed} stream {stream}: first mismatch at {bad[0]}: {got[bad[0]]!r} != {want[bad[0]]!r}"
        assert z.count["fast"] + z.count["tail"] + z.count["wedge_accept"] == n
        total = {key: total[key] + z.count[key] for key in total}
    # (these seeds: fast 198 394, tail 46 with 2 retries, wedge 1 560 accepted, 1 362 rejected)
    assert all(v > 0 for v in total.values()), total


def _strip_comments(src: str) -> str:
    src = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
    return re.sub(r"//[^\n]*", "", src)


@pytest.mark.parametrize("name", SIM_SOURCES)
def test_no_allocation_globals_or_io_in_core_sources(name):
    """The core is CMSIS-DSP style: no malloc, no mutable globals, no I/O in any source."""
    src = _strip_comments((CSRC / "src" / name).read_text())
    assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\s*\(", src), f"{name} allocates"
    assert not re.search(r"\b(printf|fprintf|puts|fopen|fwrite|getenv)\s*\(", src), f"{name} does I/O"
    # file-scope variables must be const (tables): no 'static <type> name' without const
    for m in re.finditer(r"^static\s+(?!const|inline|void|int|double|uint64_t|st2|rk4_out|int64_t|lin_class)\w+", src, flags=re.M):
        pytest.fail(f"{name}: suspicious file-scope declaration {m.group(0)!r}")
    for m in re.finditer(r"^(?:static\s+)?(?:double|int|long|uint64_t)\s+\w+\s*(?:\[[^\]]*\])?\s*(?:=|;)", src, flags=re.M):
        pytest.fail(f"{name}: mutable global {m.group(0)!r}")
