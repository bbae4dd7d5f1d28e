/* The plant alone (qb_sim_init_plant / qb_sim_plant_step / qb_sim_plant_sensors, sim.h):
 * driven with the commands a closed-loop qb_sim run computed, it reads the same sensors and
 * reaches the same states bit for bit, for the RK4 (fast paths with Coulomb friction and a
 * no-pull wall), semi-implicit Euler and adaptive integrators; it allocates nothing; calls
 * on a closed-loop state are refused.  Build with -Wl,--wrap=malloc,--wrap=calloc,
 * --wrap=realloc,--wrap=free (tests/sim/test_sim_hw_plant.py); prints "ALL OK". */
#include <stdio.h>
#include <string.h>

#include "qbilateral/sim.h"

#include "test_support.h" /* the allocation counter and CHECK */

#define N_SAMPLES 1500
#define WORK_LEN 8192

static const double A[4] = {0.9, 0.05, -0.02, 0.8}, B[2] = {1.0, 0.5};
static const double C[4] = {-0.3, 0.1, 0.3, -0.1}, D[2] = {-2.0, 2.0};
static const double L[4] = {0.0, 0.0, 1.0, -1.0};
static double work[WORK_LEN], work2[WORK_LEN];
/* per sample k of the closed loop: enc m/s, acc m/s, tau_cmd m/s, th m/s */
static double ref[N_SAMPLES + 1][8];

static void params(qb_sim_params *p, int integrator)
{
    memset(p, 0, sizeof *p);
    p->ts = 200e-6;
    p->n_samples = N_SAMPLES;
    p->substeps = 10;
    p->integrator = integrator;
    p->log_every = 1;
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
    p->accel.noise_density_g = 110e-6; /* the noise streams must line up too */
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
    p->ctrl.A = A;
    p->ctrl.B = B;
    p->ctrl.C = C;
    p->ctrl.D = D;
    p->ctrl.L = L;
    p->seed = 5;
}

/* The closed loop, one row per sample k = 0..N_SAMPLES through qb_sim_log. */
static int closed_loop(const qb_sim_params *p)
{
    qb_sim_storage st;
    qb_sim *const s = (qb_sim *)&st;
    double row[QB_LOG_N_SIGNALS];
    int k;
    if (qb_sim_init(s, p, work, WORK_LEN) != QB_OK)
        return -1;
    for (k = 0; k <= N_SAMPLES; ++k) {
        if (k > 0 && qb_sim_step(s) != QB_OK)
            return -1;
        qb_sim_log(s, row, 0, 1);
        ref[k][0] = row[QB_LOG_ENC_M];
        ref[k][1] = row[QB_LOG_ENC_S];
        ref[k][2] = row[QB_LOG_ACC_MEAS_M];
        ref[k][3] = row[QB_LOG_ACC_MEAS_S];
        ref[k][4] = row[QB_LOG_TAU_FB_M] + row[QB_LOG_TAU_FF_M]; /* tau_cmd, as sim.c forms it */
        ref[k][5] = row[QB_LOG_TAU_FB_S] + row[QB_LOG_TAU_FF_S];
        ref[k][6] = row[QB_LOG_TH_M];
        ref[k][7] = row[QB_LOG_TH_S];
    }
    return 0;
}

static void test_plant_equals_closed_loop(int integrator, const char *what)
{
    qb_sim_params p;
    qb_sim_storage st;
    qb_sim *const s = (qb_sim *)&st;
    double enc[2], acc[2], row[QB_LOG_N_SIGNALS];
    int k, bad = -1, contact = 0;
    params(&p, integrator);
    CHECK(closed_loop(&p) == 0, "%s: closed loop", what);
    n_alloc = 0;
    CHECK(qb_sim_init_plant(s, &p, work2, WORK_LEN) == QB_OK, "%s: init_plant", what);
    for (k = 0; k <= N_SAMPLES && bad < 0; ++k) {
        qb_sim_plant_sensors(s, enc, acc);
        qb_sim_log(s, row, 0, 1);
        if (enc[0] != ref[k][0] || enc[1] != ref[k][1] || acc[0] != ref[k][2] || acc[1] != ref[k][3] ||
            row[QB_LOG_TH_M] != ref[k][6] || row[QB_LOG_TH_S] != ref[k][7])
            bad = k;
        contact += row[QB_LOG_CONTACT] != 0.0;
        if (k < N_SAMPLES)
            CHECK(qb_sim_plant_step(s, &ref[k][4]) == QB_OK, "%s: plant step %d", what, k);
    }
    CHECK(bad < 0, "%s: the plant differs from the closed loop at sample %d", what, bad);
    CHECK(contact > 10, "%s: the run touches the wall (%d samples)", what, contact);
    CHECK(n_alloc == 0, "%s: %ld allocation calls", what, n_alloc);
}

static void test_refusals(void)
{
    qb_sim_params p;
    qb_sim_storage st;
    qb_sim *const s = (qb_sim *)&st;
    const double tau[2] = {0.0, 0.0};
    params(&p, QB_INTEGRATOR_RK4);
    CHECK(qb_sim_init(s, &p, work, WORK_LEN) == QB_OK, "init");
    CHECK(qb_sim_plant_step(s, tau) == QB_EINVAL, "a closed-loop state refuses plant steps");
    CHECK(qb_sim_plant_step(NULL, tau) == QB_EINVAL, "NULL state refused");
    CHECK(qb_sim_init_plant(s, &p, work, WORK_LEN) == QB_OK, "init_plant");
    CHECK(qb_sim_plant_step(s, NULL) == QB_EINVAL, "NULL torques refused");
    p.ts = 0.0;
    CHECK(qb_sim_init_plant(s, &p, work, WORK_LEN) == QB_EINVAL, "bad parameters refused");
}

int main(void)
{
    check_alloc_counter();
    test_plant_equals_closed_loop(QB_INTEGRATOR_RK4, "rk4");
    test_plant_equals_closed_loop(QB_INTEGRATOR_SEMI_IMPLICIT_EULER, "semi-implicit Euler");
    test_plant_equals_closed_loop(QB_INTEGRATOR_ADAPTIVE, "adaptive");
    test_refusals();
    if (failures == 0)
        printf("ALL OK\n");
    return failures == 0 ? 0 : 1;
}
