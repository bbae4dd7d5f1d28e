"""Any device as the true plant (docs/sim.md "Models", "Integrators"): two-inertia and lti
sides run by the adaptive integrator over the core's plant blocks (plant.h), checked
against an exact sampled-data model built here independently of the core and of
qbilateral.device (matrix exponential of the continuous plant, drive lag and operator
intention, with the discrete controller and the delay in the loop)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from qbilateral import ParameterError
from qbilateral.sim import ScenarioConfig, simulate
from qbilateral.sim.core import design_for, run_stats

TS = 200e-6
#: a harmonic-drive-like joint referred to the motor (examples/devices/harmonic_drive_joint.toml)
JOINT = {"inertia": 5.43e-5, "damping": 1.77e-4, "load_inertia": 2.0e-6, "load_damping": 2.0e-5,
         "stiffness": 1.36, "shaft_damping": 1.6e-4}  # fmt: skip
KH, DH, AMP, FREQ, LAG_HZ = 2.0, 0.05, 0.3, 2.0, 1500.0


def _scenario(master, slave, duration=0.1, **timing):
    return {
        "timing": {"ts": TS, "duration": duration, "integrator": "adaptive", **timing},
        "controller": {"preset": "2ch-mimo"},
        "plant": {"master": master, "slave": slave},
        "actuator": {"delay_samples": 1, "lag_cutoff_hz": LAG_HZ, "torque_limit": 0.0},
        "encoder": {"counts_per_rev": 2**52},  # quantization below 2e-15 rad: a linear loop
        "accelerometer": {"enabled": False},
        "operator": {"model": "impedance", "stiffness": KH, "damping": DH, "damping_to": "intended",
                     "motion": {"type": "sine", "amplitude": AMP, "frequency": FREQ}},
        "environment": {"type": "none"},
    }  # fmt: skip


def _two_inertia_matrices(Jm, Bm, Jl, Bl, k, c):
    """The two-inertia equations of motion, written out here (states th_m, om_m, th_l, om_l):
    Jm th_m'' = tau - Bm om_m - k (th_m - th_l) - c (om_m - om_l),
    Jl th_l'' = tau_ext - Bl om_l + k (th_m - th_l) + c (om_m - om_l)."""
    A = np.array([[0, 1, 0, 0], [-k / Jm, -(Bm + c) / Jm, k / Jm, c / Jm], [0, 0, 0, 1],
                  [k / Jl, c / Jl, -k / Jl, -(Bl + c) / Jl]])  # fmt: skip
    b_tau = np.array([0, 1 / Jm, 0, 0])
    b_ext = np.array([0, 0, 0, 1 / Jl])
    return A, b_tau, b_ext


def _exact_run(design, n_samples, side_m, side_s):
    """The sampled-data loop, exactly: the continuous part (both plants, both drive lags and
    the operator's sine intention as an oscillator) is linear with the held commands as
    input, so one period is x <- Phi x + Gamma u; the controller and the one-sample delay
    run as the core's sampled part does (z = [acc_m, acc_s, enc_m, enc_s], u = -C y).
    side_* = (A, b_tau, b_ext, c_enc, c_contact, c_om); returns th_contact and tau_applied
    of both sides at t_k, k = 1..n_samples."""
    wl, w = 2 * np.pi * LAG_HZ, 2 * np.pi * FREQ
    nm, ns = side_m[0].shape[0], side_s[0].shape[0]
    n = nm + ns + 4  # x_m, x_s, tau_a_m, tau_a_s, (sin, cos) of the intention
    im, is_, ia, iw = slice(0, nm), slice(nm, nm + ns), nm + ns, nm + ns + 2
    Ac, Bc = np.zeros((n, n)), np.zeros((n, 2))
    Am, btm, bem, _, ccm, com = side_m
    As, bts, _, _, _, _ = side_s
    Ac[im, im] = Am - np.outer(bem, KH * ccm + DH * com)  # F = Kh (th_int - th_c) + Dh (th_int' - om_c)
    Ac[im, iw] += bem * KH * AMP  # th_int = A sin(w t)
    Ac[im, iw + 1] += bem * DH * AMP * w  # th_int' = A w cos(w t)
    Ac[im, ia] = btm
    Ac[is_, is_] = As
    Ac[is_, ia + 1] = bts
    Ac[ia, ia], Ac[ia + 1, ia + 1] = -wl, -wl
    Bc[ia, 0], Bc[ia + 1, 1] = wl, wl
    Ac[iw, iw + 1], Ac[iw + 1, iw] = w, -w
    big = np.zeros((n + 2, n + 2))
    big[:n, :n], big[:n, n:] = Ac, Bc
    E = expm(big * TS)
    Phi, Gam = E[:n, :n], E[:n, n:]
    sysd = design.discrete
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (sysd.A, sysd.B, sysd.C, sysd.D))
    sensors = ("acc_m", "acc_s", "th_m", "th_s")
    L = np.zeros((len(design.inputs), 4))
    for r, name in enumerate(design.inputs):
        parts = name.split(" - ")
        L[r, sensors.index(parts[0])] = 1.0
        if len(parts) == 2:
            L[r, sensors.index(parts[1])] = -1.0
    x = np.zeros(n)
    x[iw + 1] = 1.0  # cos(0)
    xc = np.zeros(Ak.shape[0])
    pending = np.zeros(2)  # the command of the previous sample (delay 1; zero before t = 0)
    out = np.zeros((n_samples, 4))
    for k in range(n_samples + 1):
        z = np.array([0.0, 0.0, side_m[3] @ x[im], side_s[3] @ x[is_]])
        y = L @ z
        v = -(Ck @ xc + Dk @ y)
        xc = Ak @ xc + Bk @ y
        if k > 0:
            out[k - 1] = [ccm @ x[im], side_s[4] @ x[is_], x[ia], x[ia + 1]]
        if k == n_samples:
            break
        u, pending = pending, v
        x = Phi @ x + Gam @ u
    return out


def _side(A, bt, be, enc, contact, om):
    return A, bt, be, np.asarray(enc, float), np.asarray(contact, float), np.asarray(om, float)


def test_two_inertia_slave_against_the_exact_sampled_model():
    """A rigid master and a two-inertia slave (encoder on the motor), no friction, no
    contact: the logged contact angles and drive torques equal the exact sampled model's
    to the stated tolerance, at two tolerances (the exact accelerator takes every period,
    so both are within 1e-10)."""
    slave = {"model": "two-inertia", **JOINT, "encoder_at": "motor", "accelerometer_at": "motor"}
    cfg = ScenarioConfig.from_dict(_scenario({}, slave, rtol=1e-10, atol=1e-13))
    des = design_for(cfg)
    J, B = 5.1e-5, 1.77e-4
    rigid = _side(np.array([[0, 1], [0, -B / J]]), np.array([0, 1 / J]), np.array([0, 1 / J]), [1, 0], [1, 0], [0, 1])
    At, bt, be = _two_inertia_matrices(*(JOINT[k] for k in ("inertia", "damping", "load_inertia", "load_damping", "stiffness", "shaft_damping")))
    two = _side(At, bt, be, [1, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1])
    n = cfg.timing.n_samples
    want = _exact_run(des, n, rigid, two)
    errs = []
    for rtol in (1e-7, 1e-10):
        res = simulate(ScenarioConfig.from_dict(_scenario({}, slave, rtol=rtol, atol=rtol * 1e-3)), des)
        got = np.column_stack([res["th_m"], res["th_s"], res["tau_applied_m"], res["tau_applied_s"]])
        errs.append(np.max(np.abs(got - want), axis=0) / np.max(np.abs(want), axis=0))
    assert np.max(np.abs(want[:, 1])) > 1e-3  # the slave really moves (not a trivial agreement)
    assert np.all(errs[1] < 1e-10), errs[1]
    assert np.all(errs[0] < 1e-7), errs[0]
    # exact at the loose tolerance too: every period of this linear loop is taken by the exact
    # accelerator's maps (measured 2e-12 at both tolerances; test_sim_accel.py counts them and
    # checks Dormand-Prince alone)
    assert np.all(errs[0] < 1e-10), errs[0]


def test_two_inertia_both_sides_encoder_on_the_load():
    """Both sides two-inertia, the encoder on the load (th_enc = th_l): the core reads the
    encoder port, not the first state."""
    side = {"model": "two-inertia", **JOINT, "encoder_at": "load", "accelerometer_at": "load"}
    cfg = ScenarioConfig.from_dict(_scenario(side, side, duration=0.06, rtol=1e-10, atol=1e-13))
    At, bt, be = _two_inertia_matrices(*(JOINT[k] for k in ("inertia", "damping", "load_inertia", "load_damping", "stiffness", "shaft_damping")))
    two = _side(At, bt, be, [0, 0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1])
    des = design_for(cfg)
    want = _exact_run(des, cfg.timing.n_samples, two, two)
    res = simulate(cfg, des)
    got = np.column_stack([res["th_m"], res["th_s"], res["tau_applied_m"], res["tau_applied_s"]])
    err = np.max(np.abs(got - want), axis=0) / np.max(np.abs(want), axis=0)
    assert np.all(err < 1e-8), err


def test_rigid_rotor_written_as_lti_runs_as_the_rigid_rotor():
    """The rigid rotor as an lti side (device schema's example) and the built-in rigid
    block (qb_plant_rigid) give the same run on the adaptive integrator."""
    J, B = 5.1e-5, 1.77e-4
    lti = {"model": "lti", "A": [[0, 1], [0, -B / J]], "B": [[0, 0], [1 / J, 1 / J]],
           "C": [[1, 0], [1, 0], [0, 1], [0, -B / J]], "D": [[0, 0], [0, 0], [0, 0], [1 / J, 1 / J]]}  # fmt: skip
    base = _scenario({}, {}, duration=0.05, rtol=1e-10, atol=1e-13)
    a = simulate(ScenarioConfig.from_dict(base))
    b = simulate(ScenarioConfig.from_dict({**base, "plant": {"master": lti, "slave": lti}}))
    for key in ("th_m", "th_s", "tau_applied_m", "tau_fb_s"):
        scale = np.max(np.abs(a[key]))
        assert scale > 0
        assert np.max(np.abs(a[key] - b[key])) <= 1e-9 * scale, key


def test_non_rigid_models_are_refused_by_the_fixed_step_integrators():
    """A fixed-step integrator never runs a two-inertia or lti plant as a rigid rotor: one
    line naming timing.integrator."""
    slave = {"model": "two-inertia", **JOINT, "encoder_at": "motor", "accelerometer_at": "motor"}
    doc = _scenario({}, slave)
    for integ in ("rk4", "semi_implicit_euler"):
        with pytest.raises(ParameterError) as exc:
            ScenarioConfig.from_dict({**doc, "timing": {**doc["timing"], "integrator": integ}})
        assert exc.value.name == "timing.integrator"
        assert "'adaptive'" in exc.value.valid and "plant.slave.model = 'two-inertia'" in exc.value.valid
        assert "\n" not in str(exc.value)
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({**doc, "accelerometer": {"enabled": True, "gravity": True}})
    assert exc.value.name == "accelerometer.gravity"


def test_device_tables_in_a_scenario_are_checked_by_the_device_schema():
    """[plant.*] with a model key: the device schema's checks and messages (dotted key)."""
    bad = {"model": "two-inertia", **JOINT, "stiffness": 0.0, "encoder_at": "motor", "accelerometer_at": "motor"}
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict(_scenario({}, bad))
    assert exc.value.name == "plant.slave.stiffness"
    # model = "rigid" written out is the rigid rotor (today's keys)
    cfg = ScenarioConfig.from_dict({"plant": {"master": {"model": "rigid", "inertia": 6e-5}}})
    assert cfg.plant.master.inertia == 6e-5
    with pytest.raises(ParameterError) as exc:
        ScenarioConfig.from_dict({"plant": {"master": {"model": "rigid", "stiffness": 1.0}}})
    assert exc.value.name == "plant.master.stiffness"


def test_two_inertia_friction_and_wall_run_with_events():
    """A two-inertia slave with saturated-linear Coulomb friction on its motor and a
    no-pull aluminium wall at its load: the run takes events (wall, clamp, friction
    regions), and its wall torque at rtol 1e-7 and 1e-9 is within the tolerance (10 rtol,
    and no tighter than 2e-9) of an independent integration: Dormand-Prince alone, the
    accelerator off (QBSIM_RUN_NO_ACCEL), at rtol 1e-12 (converged: within 1.6e-11 of
    rtol 1e-13).  Measured: 9.3e-10 at both; before the accelerator took the events'
    check intervals by sub-intervals, 1.2e-6 at rtol 1e-7."""
    from sim_support import RUN_NO_ACCEL, run_opts

    from qbilateral.sim import _native, build_params

    slave = {"model": "two-inertia", **JOINT, "encoder_at": "motor", "accelerometer_at": "motor",
             "coulomb": 6.7e-3, "coulomb_velocity": 2e-3, "friction_model": "linear_saturated"}  # fmt: skip
    doc = _scenario({}, slave, duration=0.6)
    doc["environment"] = {"type": "kelvin_voigt", "preset": "aluminium", "position": 0.1, "no_pull": True}
    doc["operator"]["motion"] = {"type": "press", "theta_start": 0.0, "theta_press": 0.2, "approach_time": 0.2,
                                 "hold_time": 0.1, "release_time": 0.2, "rest_time": 0.05}  # fmt: skip
    def config(rtol):
        return ScenarioConfig.from_dict({**doc, "timing": {**doc["timing"], "rtol": rtol, "atol": rtol * 1e-3}})

    cfg = config(1e-12)
    params, keep = build_params(cfg, design_for(cfg))  # keep: the arrays params points into
    rc, _, out, _ = run_opts(params, RUN_NO_ACCEL)
    assert rc == 0
    ref = out[_native.signal_names().index("tau_reac_s")]
    assert np.max(ref) > 0.02  # it presses on the wall (about 0.07 N m)
    for rtol in (1e-7, 1e-9):
        res, stats = run_stats(config(rtol))
        assert stats["events"][1] >= 3
        err = np.max(np.abs(res["tau_reac_s"] - ref)) / np.max(ref)
        assert err < max(10 * rtol, 2e-9), (rtol, err)


def _lti_side(a):
    """A rotor-like lti side whose speed obeys om' = a om + (tau + tau_ext) / J."""
    J = 5.1e-5
    return {"model": "lti", "A": [[0, 1], [0, a]], "B": [[0, 0], [1 / J, 1 / J]],
            "C": [[1, 0], [1, 0], [0, 1], [0, a]], "D": [[0, 0], [0, 0], [0, 0], [1 / J, 1 / J]]}  # fmt: skip


def test_a_plant_too_stiff_for_the_step_budget_is_refused_not_run_for_hours():
    """An lti mode at -1e10 1/s needs h < 3e-10 s from the explicit pair: more than the
    step budget per period (QB_ODE_MAX_STEPS), so the run stops with one line naming
    timing.rtol instead of running on."""
    from qbilateral.sim import _native

    doc = _scenario(_lti_side(-1e10), {}, duration=0.01)  # the operator moves the master
    with pytest.raises(ParameterError) as exc:
        simulate(ScenarioConfig.from_dict(doc))
    assert exc.value.name == "timing.rtol"
    assert f"more than {_native.ODE_MAX_STEPS} steps" in exc.value.valid
    assert "\n" not in str(exc.value)


def test_an_unstable_plant_diverges_with_the_usual_error():
    """An open-loop unstable lti slave (om' = 3000 om + ...) that the saturated drive cannot
    hold: the states overflow, the run stops with SimulationDiverged and its partial log
    (the adaptive integrator does not spin at its smallest step on a non-finite state)."""
    from qbilateral.sim import SimulationDiverged

    doc = _scenario({}, _lti_side(3000.0), duration=2.0)
    doc["actuator"]["torque_limit"] = 0.1
    with pytest.raises(SimulationDiverged) as exc:
        simulate(ScenarioConfig.from_dict(doc))
    assert 0.0 < exc.value.t < 2.0
    assert len(exc.value.partial["t"]) > 0
