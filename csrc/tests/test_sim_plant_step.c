/* The plant alone (qb_sim_init_plant / qb_sim_plant_step / qb_sim_plant_sensors, sim.h):
 * driven with the commands a closed-loop qb_sim run computed, it reads the same sensors and
 * reaches the same states bit for bit, for the RK4 (fast paths with Coulomb friction and a
 * no-pull wall), semi-implicit Euler and adaptive integrators; it allocates nothing; calls
 * on a closed-loop state are refused.  Build with -Wl,--wrap=malloc,--wrap=calloc,
 * --wrap=realloc,--wrap=free (tests/sim/test_sim_hw_plant.py); prints "ALL OK". */
#include <stdio.h>
#include <string.h>

#include "qbilateral/sim.h"

#include "test_scenario.h" /* the closed loop every C test of the core runs */
#include "test_support.h" /* the allocation counter and CHECK */

#define N_SAMPLES 1500
#define WORK_LEN 8192

static double work[WORK_LEN], work2[WORK_LEN];
/* per sample k of the closed loop: enc m/s, acc m/s, tau_cmd m/s, th m/s */
static double ref[N_SAMPLES + 1][8];

static void params(qb_sim_params *p, int integrator)
{
    test_scenario(p, integrator, N_SAMPLES, 1); /* the noise streams must line up too */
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
