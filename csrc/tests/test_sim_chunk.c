/* Chunked runs (qb_sim_run_chunk, sim.h): bit for bit one qb_sim_run of the same parameters
 * for any chunk sizes (the "two halves" test, and odd sizes that pause between logged rows),
 * for the RK4 (general and fast paths), semi-implicit Euler and adaptive integrators, with
 * zero allocation calls.  Build with -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,
 * --wrap=free (tests/sim/test_sim_chunked.py); prints "ALL OK" when every check passes. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qbilateral/sim.h"

#include "test_scenario.h" /* the closed loop every C test of the core runs */
#include "test_support.h" /* the allocation counter and CHECK */

#define N_SAMPLES 1003 /* not a multiple of log_every = 10: three trailing unlogged periods */
#define MAX_ROWS 1003
#define WORK_LEN 32768

static double work[WORK_LEN];
static double whole[QB_LOG_N_SIGNALS * MAX_ROWS], chunked[QB_LOG_N_SIGNALS * MAX_ROWS];
static double chunk[QB_LOG_N_SIGNALS * MAX_ROWS];

static void params(qb_sim_params *p, int integrator, int64_t log_every)
{
    test_scenario(p, integrator, N_SAMPLES, log_every);
    p->link.delay_samples = 3; /* two controller instances, the channels and their PRNG */
    p->link.loss_probability = 0.1;
}

/* The run in chunks of `size` rows, each chunk copied into chunked[] at its place (the
 * caller's consumption of a chunk).  Returns the rows, or -1 on an error. */
static int64_t run_in_chunks(const qb_sim_params *p, int64_t size, int64_t n_rows, int64_t *stats, long *allocs)
{
    qb_sim_storage st; /* the state is opaque (sim.h): caller-owned storage */
    qb_sim *const s = (qb_sim *)&st;
    int64_t total = 0, got = 0;
    int sig, calls = 0;
    n_alloc = 0;
    if (qb_sim_init(s, p, work, WORK_LEN) != QB_OK)
        return -1;
    while (qb_sim_samples_done(s) < p->n_samples) {
        if (qb_sim_run_chunk(s, chunk, size, &got) != QB_OK || got > size || total + got > n_rows)
            return -1;
        for (sig = 0; sig < QB_LOG_N_SIGNALS; ++sig)
            memcpy(chunked + sig * n_rows + total, chunk + sig * size, (size_t)got * sizeof(double));
        total += got;
        if (++calls > N_SAMPLES + 1)
            return -1;
    }
    *allocs = n_alloc;
    qb_sim_stats(s, stats);
    return total;
}

static void test_chunks_equal_one_run(int integrator, int64_t log_every, const char *what)
{
    static const int64_t sizes[] = {0, 1, 7, 0, 1000}; /* 0: half the rows, 1000 > rows */
    qb_sim_params p;
    int64_t rows = 0, n_rows, stats_run[QB_SIM_N_STATS], stats_chunk[QB_SIM_N_STATS];
    long allocs = -1;
    int i, rc, sig, r;
    params(&p, integrator, log_every);
    n_rows = qb_sim_n_rows(&p);
    CHECK(qb_sim_workspace_len(&p) > 0 && qb_sim_workspace_len(&p) <= WORK_LEN, "%s: workspace", what);
    rc = qb_sim_run_stats(&p, work, WORK_LEN, whole, n_rows, &rows, stats_run);
    CHECK(rc == QB_OK && rows == n_rows, "%s: whole run rc=%d rows=%lld", what, rc, (long long)rows);
    for (i = 0; i < (int)(sizeof sizes / sizeof sizes[0]); ++i) {
        const int64_t size = sizes[i] > 0 ? sizes[i] : (i == 0 ? (n_rows + 1) / 2 : n_rows);
        memset(chunked, 0, sizeof chunked);
        r = (int)run_in_chunks(&p, size, n_rows, stats_chunk, &allocs);
        CHECK(r == n_rows, "%s, chunks of %lld: %d rows, not %lld", what, (long long)size, r, (long long)n_rows);
        CHECK(allocs == 0, "%s, chunks of %lld: %ld allocation calls", what, (long long)size, allocs);
        for (sig = 0; sig < QB_LOG_N_SIGNALS; ++sig)
            CHECK(memcmp(whole + sig * n_rows, chunked + sig * n_rows, (size_t)n_rows * sizeof(double)) == 0,
                  "%s, chunks of %lld: signal %s differs from qb_sim_run", what, (long long)size,
                  qb_sim_signal_name(sig));
        CHECK(memcmp(stats_run, stats_chunk, sizeof stats_run) == 0, "%s, chunks of %lld: counters differ", what,
              (long long)size);
    }
}

static void test_bad_calls(void)
{
    qb_sim_params p;
    qb_sim_storage st; /* the state is opaque (sim.h): caller-owned storage */
    qb_sim *const s = (qb_sim *)&st;
    int64_t got = 99;
    params(&p, QB_INTEGRATOR_RK4, 10);
    CHECK(qb_sim_state_size() > 0 && qb_sim_state_size() <= (int64_t)sizeof(qb_sim_storage), "state size");
    CHECK(qb_sim_init(s, &p, work, WORK_LEN) == QB_OK, "init");
    CHECK(qb_sim_run_chunk(s, chunk, 0, &got) == QB_EINVAL && got == 0, "max_rows 0 refused");
    CHECK(qb_sim_run_chunk(s, NULL, 5, &got) == QB_EINVAL, "NULL out refused");
    CHECK(qb_sim_run_chunk(NULL, chunk, 5, &got) == QB_EINVAL, "NULL state refused");
    CHECK(qb_sim_samples_done(s) == 0, "refused calls do not step");
    /* every row written: the trailing 3 periods still run, with no row */
    CHECK(qb_sim_run_chunk(s, chunk, 100, &got) == QB_OK && got == 100, "all rows in one chunk (%lld)", (long long)got);
    CHECK(qb_sim_samples_done(s) == 1000, "paused after the last row (k = %lld)", (long long)qb_sim_samples_done(s));
    CHECK(qb_sim_run_chunk(s, chunk, 100, &got) == QB_OK && got == 0, "trailing periods");
    CHECK(qb_sim_samples_done(s) == N_SAMPLES, "finished (k = %lld)", (long long)qb_sim_samples_done(s));
}

int main(void)
{
    check_alloc_counter(); /* the counter itself works (the test could fail) */
    test_chunks_equal_one_run(QB_INTEGRATOR_RK4, 10, "rk4 (Coulomb friction, no-pull wall)");
    test_chunks_equal_one_run(QB_INTEGRATOR_RK4, 1, "rk4, every sample");
    test_chunks_equal_one_run(QB_INTEGRATOR_SEMI_IMPLICIT_EULER, 3, "semi-implicit Euler");
    test_chunks_equal_one_run(QB_INTEGRATOR_ADAPTIVE, 7, "adaptive");
    test_bad_calls();
    if (failures == 0)
        printf("ALL OK\n");
    return failures == 0 ? 0 : 1;
}
