"""The plant alone (sim.h qb_sim_init_plant / qb_sim_plant_step / qb_sim_plant_sensors) and the
real-time runner's simulated plant (csrc/rt/hw_sim.c) built on it: the runner's plant is the
simulator's own plant blocks and integrator, not a copy of the physics, so it reproduces
an offline run bit for bit, in contact with the wall too."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np

from sim_support import CSRC, ROOT, build_c, cc  # noqa: F401 (fixture)
from test_sim_c_units import SIM_SOURCES, WRAP


def test_plant_only_run_equals_the_closed_loop(cc, tmp_path):
    # csrc/tests/test_sim_plant_step.c: driven with a closed-loop run's commands, the plant
    # reads the same sensors and states bit for bit (rk4 / semi-implicit Euler / adaptive),
    # allocates nothing, and refuses plant steps on a closed-loop state
    exe = build_c(cc, [CSRC / "tests" / "test_sim_plant_step.c", *(CSRC / "src" / s for s in SIM_SOURCES)],
                  tmp_path / "t", WRAP)  # fmt: skip
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "ALL OK" in res.stdout, res.stdout + res.stderr


def _code(path):
    return re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)


def test_runner_plant_has_no_physics_of_its_own():
    code = _code(CSRC / "rt" / "hw_sim.c")
    assert "qb_sim_plant_step" in code and "qb_sim_init_plant" in code
    own = [f for f in ("qb_rotor_torque", "qb_env_torque", "qb_operator_torque", "qb_accel_true_g",
                       "qb_actuator_output", "qb_signal_fill", "k1", "k4") if re.search(rf"\b{f}\b", code)]  # fmt: skip
    assert not own, f"hw_sim.c evaluates the physics itself: {own}"


def test_runner_plant_matches_offline_simulation_in_contact(tmp_path):
    # the runner against qbilateral.sim on the same scenario, the wall hit: every encoder
    # reading and torque equal (the old stand-in, without the split at contact and with the
    # filter as an RK4 state, agreed only within a few encoder counts)
    sys.path.insert(0, str(ROOT / "tests" / "rt"))
    from rt_support import rt_binary, write_coef

    from qbilateral.sim import ScenarioConfig, simulate

    preset = "2ch-mimo-divided"
    coef = write_coef(tmp_path / "c.coef", preset)
    trace = tmp_path / "trace.csv"
    args = ["--coef", coef, "--duration", 1, "--quiet", "--trace", trace, "--trace-every", 1, "--sim",
            "environment.type=kelvin_voigt", "--sim", "environment.position=0.1", "--sim",
            "accelerometer.noise_density_g=0"]  # fmt: skip
    r = subprocess.run([str(rt_binary()), *map(str, args)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    tr = np.genfromtxt(trace, delimiter=",", names=True)
    # the runner's simulated plant integrates with RK4 (csrc/rt/hw_sim.c), so the reference does
    cfg = ScenarioConfig.from_dict({"controller": {"preset": preset}, "timing": {"duration": 1.0, "integrator": "rk4"},
                                    "environment": {"type": "kelvin_voigt", "position": 0.1},
                                    "accelerometer": {"noise_density_g": 0.0}})  # fmt: skip
    ref = simulate(cfg)
    n = len(tr) - 1  # trace row k is sample k; the simulation's rows start at k = 1
    assert n == 4999 and np.max(ref["contact"]) == 1.0 and np.count_nonzero(np.diff(ref["contact"].astype(int))) >= 1
    for a, b in (("th_m", "enc_m"), ("th_s", "enc_s"), ("tau_m", "tau_fb_m"), ("tau_s", "tau_fb_s")):
        assert np.array_equal(tr[a][1:], ref[b][:n]), (a, float(np.max(np.abs(tr[a][1:] - ref[b][:n]))))
