/* Discrete state-space block; equations and layout in qbilateral/ss.h. */
#include "qbilateral/ss.h"

#include <stddef.h>

int qb_ss_init(qb_ss *blk, int n_states, int n_in, int n_out,
               const double *A, const double *B, const double *C, const double *D,
               double *state)
{
    if (blk == NULL || n_states < 0 || n_in < 1 || n_out < 1 || D == NULL)
        return QB_EINVAL;
    if (n_states > 0 && (A == NULL || B == NULL || C == NULL || state == NULL))
        return QB_EINVAL;
    blk->n_states = n_states;
    blk->n_in = n_in;
    blk->n_out = n_out;
    blk->A = A;
    blk->B = B;
    blk->C = C;
    blk->D = D;
    blk->state = state;
    qb_ss_reset(blk);
    return QB_OK;
}

void qb_ss_reset(qb_ss *blk)
{
    int i;
    for (i = 0; i < QB_SS_STATE_LEN(blk->n_states); ++i)
        blk->state[i] = 0.0;
}

void qb_ss_step(qb_ss *blk, const double *y, double *v)
{
    /* Local restrict pointers: the outputs (v, the scratch) never overlap the coefficients
     * or the inputs, and saying so lets the compiler keep the row pointers and x, y in
     * registers instead of reloading them after every store. */
    const int n = blk->n_states, m = blk->n_in, p = blk->n_out;
    const double *restrict A = blk->A, *restrict B = blk->B;
    const double *restrict C = blk->C, *restrict D = blk->D;
    double *restrict x = blk->state;
    double *restrict x_next = blk->state + n; /* scratch: x stays intact until all rows are done */
    int i, j;

    for (i = 0; i < p; ++i) {
        const double *restrict c = C + i * n, *restrict d = D + i * m;
        double acc = 0.0;
        for (j = 0; j < n; ++j)
            acc += c[j] * x[j];
        for (j = 0; j < m; ++j)
            acc += d[j] * y[j];
        v[i] = acc;
    }
    for (i = 0; i < n; ++i) {
        const double *restrict a = A + i * n, *restrict b = B + i * m;
        double acc = 0.0;
        for (j = 0; j < n; ++j)
            acc += a[j] * x[j];
        for (j = 0; j < m; ++j)
            acc += b[j] * y[j];
        x_next[i] = acc;
    }
    for (i = 0; i < n; ++i)
        x[i] = x_next[i];
}

void qb_ss_process(qb_ss *blk, const double *y, double *v, long n_samples)
{
    long k;
    for (k = 0; k < n_samples; ++k)
        qb_ss_step(blk, y + k * blk->n_in, v + k * blk->n_out);
}
