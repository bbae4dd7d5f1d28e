/*
 * The closed loop the C tests of the core run (one copy, included by each test program):
 * the paper's rotors (J = 5.1e-5 kg m^2, B = 1.77e-4 N m s/rad) with Coulomb friction, a
 * drive with one sample of delay, a 1500 Hz lag and the 2.23 N m limit, a 12000-count
 * encoder, noisy accelerometers, a press cycle of the operator into a stiff Kelvin-Voigt
 * wall without pull (contacts, releases, the no-pull clamp), the RFOB, and a stable
 * 2-state MISO-like controller on th_m - th_s (A, B, C, D given with the sign u = -C y
 * applied).  Every feature a fast path must reproduce is on; a test switches off what it
 * does not want after calling test_scenario().
 */
#ifndef QBILATERAL_TEST_SCENARIO_H
#define QBILATERAL_TEST_SCENARIO_H

#include <stdint.h>
#include <string.h>

#include "qbilateral/sim.h"

static const double test_ctrl_A[4] = {0.9, 0.05, -0.02, 0.8}, test_ctrl_B[2] = {1.0, 0.5};
static const double test_ctrl_C[4] = {-0.3, 0.1, 0.3, -0.1}, test_ctrl_D[2] = {-2.0, 2.0};
static const double test_ctrl_L[4] = {0.0, 0.0, 1.0, -1.0}; /* y = th_m - th_s (encoders) */

static void test_scenario(qb_sim_params *p, int integrator, int64_t n_samples, int64_t log_every)
{
    memset(p, 0, sizeof *p);
    p->ts = 200e-6;
    p->n_samples = n_samples;
    p->substeps = 10;
    p->integrator = integrator;
    p->log_every = log_every;
    p->rtol = 1e-8;
    p->atol = 1e-10;
    p->rotor[0].inertia = p->rotor[1].inertia = 5.1e-5;
    p->rotor[0].damping = p->rotor[1].damping = 1.77e-4;
    p->rotor[0].coulomb = p->rotor[1].coulomb = 5e-3;
    p->rotor[0].coulomb_velocity = p->rotor[1].coulomb_velocity = 1e-3;
    p->actuator.delay_samples = 1;
    p->actuator.lag_cutoff = 2 * 3.141592653589793 * 1500.0;
    p->actuator.torque_limit = 2.23;
    p->encoder.q = 2 * 3.141592653589793 / 12000.0;
    p->accel.radius = 0.05;
    p->accel.noise_density_g = 110e-6;
    p->accel.bias_drift_g = 1e-4;
    p->accel.bandwidth_hz = 2500.0;
    p->accel.range_g = 1.7;
    p->accel.adc_bits = 12;
    p->ff_coulomb = 4e-3;
    p->pd_cutoff = 2000.0;
    p->op.stiffness = 2.0;
    p->op.damping = 0.05;
    p->op.damping_intended = 1.0;
    p->op.motion.type = QB_SIGNAL_PRESS;
    p->op.motion.x1 = 0.3;
    p->op.motion.t_approach = 0.05;
    p->op.motion.t_hold = 0.05;
    p->op.motion.t_release = 0.05;
    p->op.motion.t_rest = 0.01;
    p->env.type = QB_ENV_KELVIN_VOIGT;
    p->env.no_pull = 1;
    p->env.position = 0.05;
    p->env.stiffness = 1e4;
    p->env.damping = 0.05;
    p->rfob_cutoff = 700.0;
    p->nominal_inertia[0] = p->nominal_inertia[1] = 5.1e-5;
    p->nominal_damping[0] = p->nominal_damping[1] = 1.77e-4;
    p->ctrl.n_states = 2;
    p->ctrl.n_in = 1;
    p->ctrl.A = test_ctrl_A;
    p->ctrl.B = test_ctrl_B;
    p->ctrl.C = test_ctrl_C;
    p->ctrl.D = test_ctrl_D;
    p->ctrl.L = test_ctrl_L;
    p->seed = 5;
}

#endif
