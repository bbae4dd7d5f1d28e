/*
 * Unit tests of the simulation blocks, compiled and run by tests/sim/test_sim_c_units.py
 * (cc -std=c99 ... -Wl,--wrap=malloc,...).
 *
 * Every allocation call made by the core's objects goes through the __wrap_ functions below
 * (the linker redirects the references of the objects it links), so the counters prove that
 * qb_sim_init / qb_sim_run allocate nothing.  The PRNG outputs are printed for the Python
 * side to compare with an independent implementation.  Exit status 0 = all passed.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qbilateral/sim.h"

#include "test_support.h" /* the allocation counter and CHECK */

/* ------------------------------------------------------------------------- blocks ---- */

static void test_actuator(void)
{
    qb_actuator_params p = {2, 0.0, 1.5};
    qb_actuator a;
    double ring[QB_ACTUATOR_STATE_LEN(2)];
    double cmd[6] = {1.0, 2.0, -3.0, 0.5, 4.0, -0.25};
    double want[6] = {0.0, 0.0, 1.0, 1.5, -1.5, 0.5}; /* delayed by 2, clipped at 1.5 */
    int k;
    CHECK(qb_actuator_init(&a, &p, ring) == 0, "actuator init");
    for (k = 0; k < 6; ++k) {
        double u = qb_actuator_command(&a, cmd[k]);
        CHECK(u == want[k], "actuator delay/saturation at k=%d: %g != %g", k, u, want[k]);
        /* no lag: the output is u from the sample instant on (decay 0 even at s = 0) */
        CHECK(qb_actuator_output(&a, qb_actuator_decay(&p, 0.0)) == u, "no-lag output");
    }
    p.delay_samples = 0;
    p.lag_cutoff = 1000.0;
    p.torque_limit = 0.0;
    CHECK(qb_actuator_init(&a, &p, ring) == 0, "actuator init 2");
    (void)qb_actuator_command(&a, 2.0);
    {
        const double d = qb_actuator_decay(&p, 1e-3), y = qb_actuator_output(&a, d);
        CHECK(fabs(y - 2.0 * (1.0 - exp(-1.0))) < 1e-15, "lag step response %g", y);
        CHECK(qb_actuator_output(&a, qb_actuator_decay(&p, 0.0)) == 0.0, "lag is continuous");
    }
}

static void test_channel(void)
{
    qb_channel_params p = {1, 0.5};
    qb_channel ch;
    double st[QB_CHANNEL_STATE_LEN(1, 2)], out[2];
    const double init[2] = {-1.0, -2.0};
    /* packets k = 0..4 carry (k, 10k); loss draws u: < 0.5 is lost */
    const double u[5] = {0.9, 0.1, 0.9, 0.9, 0.1};
    const double want[5] = {-1.0, 0.0, 0.0, 2.0, 3.0}; /* k-1 if it arrived, else held */
    int k;
    CHECK(qb_channel_init(&ch, &p, 2, st) == 0, "channel init");
    qb_channel_prefill(&ch, init);
    for (k = 0; k < 5; ++k) {
        const double pk[2] = {(double)k, 10.0 * k};
        qb_channel_transfer(&ch, pk, u[k], out);
        CHECK(out[0] == want[k] && out[1] == (want[k] < 0 ? -2.0 : 10.0 * want[k]),
              "channel at k=%d: (%g, %g), want %g", k, out[0], out[1], want[k]);
    }
    p.delay_samples = 0;
    p.loss_probability = 0.0;
    CHECK(qb_channel_init(&ch, &p, 2, st) == 0, "channel init 2");
    qb_channel_prefill(&ch, init);
    {
        const double pk[2] = {7.0, 8.0};
        qb_channel_transfer(&ch, pk, 0.0, out);
        CHECK(out[0] == 7.0 && out[1] == 8.0, "a wire passes the packet of the same sample");
    }
}

static void test_encoder_and_observers(void)
{
    const qb_encoder_params e = {0.25};
    qb_pseudo_derivative pd;
    qb_rfob ob;
    double v = 0.0, r = 0.0;
    int k;
    CHECK(qb_encoder_read(&e, 0.3) == 0.25 && qb_encoder_read(&e, -0.1) == -0.25 &&
              qb_encoder_read(&e, 0.5) == 0.5,
          "encoder floor");
    CHECK(qb_pseudo_derivative_init(&pd, 2000.0, 200e-6) == 0, "pd init");
    for (k = 0; k < 400; ++k)
        v = qb_pseudo_derivative_step(&pd, 3.0 * k * 200e-6); /* a ramp of 3 rad/s */
    CHECK(fabs(v - 3.0) < 1e-9, "pseudo-derivative of a ramp: %.12g", v);
    /* RFOB: a rotor at constant speed w against a constant reaction T needs tau = B w + T;
       the estimate converges to T. */
    CHECK(qb_rfob_init(&ob, 700.0, 200e-6, 5e-5, 2e-4) == 0, "rfob init");
    for (k = 0; k < 2000; ++k)
        r = qb_rfob_step(&ob, 2e-4 * 3.0 + 0.01 + 0.002, 3.0, 0.002);
    CHECK(fabs(r - 0.01) < 1e-12, "rfob steady state: %.15g", r);
}

static void test_signal(void)
{
    qb_signal_params p;
    qb_signal s;
    double tab[QB_SIGNAL_STATE_LEN(2, 21)], x[21], dx[21], xe, dxe, x0, dx0;
    int j;
    memset(&p, 0, sizeof p);
    p.type = QB_SIGNAL_SINES;
    p.n_sines = 2;
    p.amplitude[0] = 0.5;
    p.omega[0] = 3.0;
    p.amplitude[1] = -0.2;
    p.omega[1] = 40.0;
    p.phase[1] = 0.3;
    p.offset = 0.1;
    CHECK(qb_signal_init(&s, &p, 1e-5, 21, tab) == 0, "sines init");
    qb_signal_fill(&s, 1234.5678, x, dx);
    for (j = 0; j < 21; ++j) {
        qb_signal_eval(&s, 1234.5678 + j * 1e-5, &xe, &dxe);
        /* eval rounds t0 + j dtau (ulp(1234) = 2e-13, times w = 40); fill does not */
        CHECK(fabs(x[j] - xe) < 1e-10 && fabs(dx[j] - dxe) < 1e-8, "sines fill vs eval at j=%d", j);
    }
    memset(&p, 0, sizeof p);
    p.type = QB_SIGNAL_PRESS;
    p.x0 = 0.0;
    p.x1 = 0.3;
    p.t_approach = 1.0;
    p.t_hold = 0.5;
    p.t_release = 2.0;
    p.t_rest = 0.25;
    CHECK(qb_signal_init(&s, &p, 1e-5, 1, NULL) == 0, "press init");
    {   /* continuity at every segment boundary, and the values of the plateaus */
        const double edges[5] = {1.0, 1.5, 3.5, 3.75, 3.75 + 1.0};
        for (j = 0; j < 5; ++j) {
            qb_signal_eval(&s, edges[j] - 1e-9, &x0, &dx0);
            qb_signal_eval(&s, edges[j] + 1e-9, &xe, &dxe);
            CHECK(fabs(x0 - xe) < 1e-8 && fabs(dx0 - dxe) < 1e-6, "press continuity at %g", edges[j]);
        }
        qb_signal_eval(&s, 1.25, &xe, &dxe);
        CHECK(xe == 0.3 && dxe == 0.0, "press hold");
        qb_signal_eval(&s, 3.6, &xe, &dxe);
        CHECK(xe == 0.0 && dxe == 0.0, "press rest");
        qb_signal_eval(&s, 0.5, &xe, &dxe);
        CHECK(fabs(xe - 0.15) < 1e-15 && fabs(dxe - 0.3 * 1.875) < 1e-14, "press midpoint");
    }
}

static void print_prng(void)
{
    qb_rng r;
    int i;
    qb_rng_seed(&r, 42, 0);
    printf("PRNG seed42 stream0");
    for (i = 0; i < 4; ++i)
        printf(" %llu", (unsigned long long)qb_rng_next(&r));
    printf("\n");
    qb_rng_seed(&r, 42, 2);
    printf("PRNG seed42 stream2");
    for (i = 0; i < 4; ++i)
        printf(" %llu", (unsigned long long)qb_rng_next(&r));
    printf("\n");
    qb_rng_seed(&r, 7, 0);
    printf("NORMAL seed7 stream0");
    for (i = 0; i < 4; ++i)
        printf(" %.17g", qb_rng_normal(&r));
    printf("\n");
}

/* ------------------------------------------------------ whole run: no allocation ---- */

/* The public step/log loop (qb_sim_init, qb_sim_step, qb_sim_log) into out. */
static int64_t run_stepwise(const qb_sim_params *p, double *work, int64_t len, double *out, int64_t n_rows)
{
    qb_sim_storage st; /* the state is opaque (sim.h): caller-owned storage */
    qb_sim *const s = (qb_sim *)&st;
    int64_t row = 0, k;
    if (qb_sim_init(s, p, work, len) != QB_OK)
        return -1;
    for (k = 1; k <= p->n_samples; ++k) {
        if (qb_sim_step(s) != QB_OK)
            return -2;
        if (k % p->log_every == 0)
            qb_sim_log(s, out, row++, n_rows);
    }
    return row;
}

static void test_run_allocates_nothing(void)
{
    /* a 2-state controller on th_m - th_s (arbitrary, stable) */
    static const double A[4] = {0.9, 0.05, -0.02, 0.8}, B[2] = {1.0, 0.5};
    static const double C[4] = {-0.3, 0.1, 0.3, -0.1}, D[2] = {-2.0, 2.0};
    static const double L[4] = {0.0, 0.0, 1.0, -1.0};
    static double work[4096], out[2][QB_LOG_N_SIGNALS * 100];
    qb_sim_params p;
    int64_t need, rows = 0;
    int rc, pass;
    memset(&p, 0, sizeof p);
    p.ts = 200e-6;
    p.n_samples = 1000;
    p.substeps = 10;
    p.integrator = QB_INTEGRATOR_RK4;
    p.log_every = 10;
    p.rotor[0].inertia = p.rotor[1].inertia = 5.1e-5;
    p.rotor[0].damping = p.rotor[1].damping = 1.77e-4;
    p.rotor[0].coulomb = p.rotor[1].coulomb = 5e-3;
    p.rotor[0].coulomb_velocity = p.rotor[1].coulomb_velocity = 1e-3;
    p.actuator.delay_samples = 1;
    p.actuator.lag_cutoff = 2 * 3.141592653589793 * 1500.0;
    p.actuator.torque_limit = 2.23;
    p.encoder.q = 2 * 3.141592653589793 / 12000.0;
    p.accel.radius = 0.05;
    p.accel.noise_density_g = 110e-6;
    p.accel.bias_drift_g = 1e-4;
    p.accel.bandwidth_hz = 2500.0;
    p.accel.range_g = 1.7;
    p.accel.adc_bits = 12;
    p.ff_coulomb = 4e-3;
    p.pd_cutoff = 2000.0;
    p.op.stiffness = 2.0;
    p.op.damping = 0.05;
    p.op.damping_intended = 1.0;
    p.op.motion.type = QB_SIGNAL_PRESS;
    p.op.motion.x1 = 0.3;
    p.op.motion.t_approach = 0.05;
    p.op.motion.t_hold = 0.05;
    p.op.motion.t_release = 0.05;
    p.op.motion.t_rest = 0.01;
    p.env.type = QB_ENV_KELVIN_VOIGT;
    p.env.no_pull = 1;
    p.env.position = 0.05;
    p.env.stiffness = 1e4;
    p.env.damping = 0.05;
    p.link.delay_samples = 3; /* two controller instances and the channels */
    p.link.loss_probability = 0.1;
    p.rfob_cutoff = 700.0;
    p.nominal_inertia[0] = p.nominal_inertia[1] = 5.1e-5;
    p.nominal_damping[0] = p.nominal_damping[1] = 1.77e-4;
    p.ctrl.n_states = 2;
    p.ctrl.n_in = 1;
    p.ctrl.A = A;
    p.ctrl.B = B;
    p.ctrl.C = C;
    p.ctrl.D = D;
    p.ctrl.L = L;
    p.seed = 5;
    check_alloc_counter(); /* the counter itself works (the test could fail) */
    need = qb_sim_workspace_len(&p);
    CHECK(need > 0 && need <= 4096, "workspace length %lld", (long long)need);
    for (pass = 0; pass < 2; ++pass) {
        n_alloc = 0;
        rc = qb_sim_run(&p, work, 4096, out[pass], 100, &rows);
        CHECK(rc == QB_OK && rows == 100, "run rc=%d rows=%lld", rc, (long long)rows);
        CHECK(n_alloc == 0, "qb_sim_run made %ld allocation calls", n_alloc);
    }
    CHECK(memcmp(out[0], out[1], sizeof out[0]) == 0, "two runs of the same parameters differ");
    CHECK(qb_sim_run(&p, work, need - 1, out[0], 100, &rows) == QB_ESIZE, "short workspace refused");
    /* qb_sim_run against the public step/log loop: bit for bit, with delays and loss (two
     * controller instances), and with no delay at all */
    for (pass = 0; pass < 2; ++pass) {
        if (pass == 1) {
            p.actuator.delay_samples = 0;
            p.link.delay_samples = 0;
            p.link.loss_probability = 0.0;
            p.log_every = 1;
            p.n_samples = 100;
        }
        memset(out, 0, sizeof out);
        rc = qb_sim_run(&p, work, 4096, out[0], 100, &rows);
        CHECK(rc == QB_OK && rows == 100, "run rc=%d rows=%lld (pass %d)", rc, (long long)rows, pass);
        CHECK(run_stepwise(&p, work, 4096, out[1], 100) == 100, "stepwise run (pass %d)", pass);
        CHECK(memcmp(out[0], out[1], sizeof out[0]) == 0, "qb_sim_run differs from step/log (pass %d)", pass);
    }
    p.substeps = 0;
    CHECK(qb_sim_workspace_len(&p) == QB_EINVAL, "bad parameters refused");
}

int main(void)
{
    test_actuator();
    test_channel();
    test_encoder_and_observers();
    test_signal();
    test_run_allocates_nothing();
    print_prng();
    if (failures == 0)
        printf("ALL OK\n");
    return failures == 0 ? 0 : 1;
}
