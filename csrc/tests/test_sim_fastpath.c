/* Fast-path eligibility (sim_linear.c qbsim_fast_mode): one allowlist that asks each model
 * whether it is linear between events, so that a model kind it does not list never runs on
 * the precomputed RK4 maps.
 *   1. qbsim_fast_mode itself: the listed kinds choose their path; kinds it does not know
 *      (a value past the enums, a nonlinear kind, tanh beside the saturated-linear model,
 *      gravity, a plant block) choose none.
 *   2. Built with -DQB_TEST_UNLISTED_ENV and a copy of environment.h that adds the kind
 *      QB_ENV_UNLISTED before QB_ENV_N_TYPES (tests/sim/test_sim_fastpath.py): a kind added
 *      to the enum but not to the allowlist.  Its force law falls through to the
 *      Kelvin-Voigt formula (environment.h), so the run must equal the Kelvin-Voigt run to
 *      rounding, yet every sub-step of both sides counts on the general path, while the
 *      Kelvin-Voigt run takes the maps.
 * White-box (it includes the core's internal header).  Prints "ALL OK" when every check
 * passes. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "qbilateral/sim.h"

#include "../src/sim_internal.h"
#include "test_scenario.h" /* the closed loop every C test of the core runs */
#include "test_support.h" /* CHECK, the allocation counter */

#define N_SAMPLES 2000
#define WORK_LEN 8192

static double work[WORK_LEN];

/* Frictionless rotors, a press cycle into a Kelvin-Voigt wall (contacts and releases):
 * the shared scenario without what a linear fast path does not need (friction, delays,
 * noise, the no-pull clamp), so that the allowlist's answer is the linear maps. */
static void params(qb_sim_params *p)
{
    test_scenario(p, QB_INTEGRATOR_RK4, N_SAMPLES, 1);
    p->rotor[0].coulomb = p->rotor[1].coulomb = 0.0;
    p->actuator.delay_samples = 0;
    p->accel.noise_density_g = p->accel.bias_drift_g = 0.0;
    p->ff_coulomb = 0.0;
    p->op.damping_intended = 0.0;
    p->op.motion.t_approach = p->op.motion.t_hold = p->op.motion.t_release = 0.1;
    p->op.motion.t_rest = 0.05;
    p->env.no_pull = 0;
    p->nominal_damping[0] = p->nominal_damping[1] = 0.0;
}

static void test_allowlist(void)
{
    qb_sim_params p;
    params(&p);
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_LINEAR, "Kelvin-Voigt, no friction: the linear maps");
    CHECK(qbsim_fast_mode(&p, QBSIM_RUN_FORCE_GENERAL) == QBSIM_FAST_NONE, "the test flag forbids them");
    p.env.type = QB_ENV_NONE;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_LINEAR, "no environment: the linear maps");
    p.env.type = QB_ENV_HUNT_CROSSLEY;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "Hunt-Crossley (nonlinear): none");
    p.env.type = QB_ENV_N_TYPES; /* a kind the allowlist does not know */
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "an environment kind not listed: none");
    p.env.type = -1;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "environment kind -1: none");
    params(&p);
    p.rotor[0].coulomb = p.rotor[1].coulomb = 5e-3;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_SATURATED_TANH, "tanh friction: its saturated maps");
    p.rotor[1].friction_model = QB_FRICTION_LINEAR_SATURATED;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "tanh beside saturated-linear: none");
    p.rotor[0].friction_model = QB_FRICTION_LINEAR_SATURATED;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_LINEAR_SATURATED, "saturated-linear: its region maps");
    p.rotor[0].friction_model = 7; /* a friction model not listed */
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "a friction model not listed: none");
    p.rotor[0].coulomb = 0.0; /* ... but without friction its model does not matter */
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_LINEAR_SATURATED, "no friction on the master");
    params(&p);
    p.accel.gravity = 1;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "accelerometer gravity cos(th): none");
    params(&p);
    p.op.torque.type = 99; /* an operator signal kind not listed */
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "an operator signal not listed: none");
    params(&p);
    p.plant[1].n = 4; /* a device block of its own */
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "a plant block: none");
    params(&p);
    p.integrator = QB_INTEGRATOR_SEMI_IMPLICIT_EULER;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "not RK4: none");
}

#ifdef QB_TEST_UNLISTED_ENV
static double out_kv[QB_LOG_N_SIGNALS * N_SAMPLES], out_new[QB_LOG_N_SIGNALS * N_SAMPLES];

static void test_unlisted_kind_runs_the_general_path(void)
{
    qb_sim_params p;
    int64_t rows = 0, ng_kv[2] = {-1, -1}, ng_new[2] = {-1, -1}, total, j;
    double dmax = 0.0, scale = 0.0;
    int rc, contacts = 0;
    params(&p);
    total = p.n_samples * p.substeps;
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_LINEAR, "Kelvin-Voigt: the maps");
    rc = qb_sim_run_counted(&p, work, WORK_LEN, out_kv, N_SAMPLES, &rows, ng_kv);
    CHECK(rc == QB_OK && rows == N_SAMPLES, "Kelvin-Voigt run rc=%d rows=%lld", rc, (long long)rows);
    CHECK(ng_kv[0] == 0 && ng_kv[1] < total / 20, "Kelvin-Voigt on the maps (general %lld, %lld of %lld)",
          (long long)ng_kv[0], (long long)ng_kv[1], (long long)total);
    p.env.type = QB_ENV_UNLISTED; /* added to the enum, not to the allowlist */
    CHECK(qbsim_fast_mode(&p, 0u) == QBSIM_FAST_NONE, "the unlisted kind: no fast path");
    rc = qb_sim_run_counted(&p, work, WORK_LEN, out_new, N_SAMPLES, &rows, ng_new);
    CHECK(rc == QB_OK && rows == N_SAMPLES, "unlisted kind's run rc=%d rows=%lld", rc, (long long)rows);
    CHECK(ng_new[0] == total && ng_new[1] == total, "unlisted kind: every sub-step general (%lld, %lld of %lld)",
          (long long)ng_new[0], (long long)ng_new[1], (long long)total);
    for (j = 0; j < N_SAMPLES; ++j) { /* th_s: the same RK4 of the same force law */
        const double a = out_kv[QB_LOG_TH_S * N_SAMPLES + j], b = out_new[QB_LOG_TH_S * N_SAMPLES + j];
        dmax = fmax(dmax, fabs(a - b));
        scale = fmax(scale, fabs(a));
        contacts += j > 0 && out_kv[QB_LOG_CONTACT * N_SAMPLES + j] != out_kv[QB_LOG_CONTACT * N_SAMPLES + j - 1];
    }
    CHECK(contacts >= 2, "the run has contact changes (%d)", contacts);
    CHECK(scale > 0.04 && dmax <= 1e-12 * scale, "unlisted kind vs Kelvin-Voigt: th_s differs by %g of %g", dmax,
          scale);
}
#endif

int main(void)
{
    check_alloc_counter(); /* the shared support's counter works (test_support.h) */
    test_allowlist();
#ifdef QB_TEST_UNLISTED_ENV
    test_unlisted_kind_runs_the_general_path();
#endif
    if (failures == 0)
        printf("ALL OK\n");
    return failures == 0 ? 0 : 1;
}
