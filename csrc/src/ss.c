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

/* Row r of [M N] [x; y] (M: nx columns, N: ny columns, row-major) and row r + 1 when two:
 * each row's sum in the order of the one-row form (x's terms, then y's), so the pair is
 * bit for bit two single rows; together they share the loads of x and y and their loop,
 * and the two sums are independent chains (the rows are short: the loop's overhead and the
 * adds' latency, not the multiplies, set the time). */
static inline void rows_times(const double *restrict M, const double *restrict N, int r, int two, int nx, int ny,
                       const double *restrict x, const double *restrict y, double *restrict out)
{
    const double *restrict a0 = M + r * nx, *restrict b0 = N + r * ny;
    double acc0 = 0.0, acc1 = 0.0;
    int j;
    if (two) {
        const double *restrict a1 = a0 + nx, *restrict b1 = b0 + ny;
        for (j = 0; j < nx; ++j) {
            acc0 += a0[j] * x[j];
            acc1 += a1[j] * x[j];
        }
        for (j = 0; j < ny; ++j) {
            acc0 += b0[j] * y[j];
            acc1 += b1[j] * y[j];
        }
        out[r + 1] = acc1;
    } else {
        for (j = 0; j < nx; ++j)
            acc0 += a0[j] * x[j];
        for (j = 0; j < ny; ++j)
            acc0 += b0[j] * y[j];
    }
    out[r] = acc0;
}

/* The step with the sizes as arguments: inlined below with constants for the sizes the
 * controller presets make, so that the compiler unrolls the short rows. */
static inline void step_sized(qb_ss *blk, const double *y, double *v, int n, int m, int p)
{
    /* Local restrict pointers: the outputs (v, the scratch) never overlap the coefficients
     * or the inputs, and saying so lets the compiler keep the row pointers and x, y in
     * registers instead of reloading them after every store. */
    double *restrict x = blk->state;
    double *restrict x_next = blk->state + n; /* scratch: x stays intact until all rows are done */
    int i;

    for (i = 0; i < p; i += 2) /* v = C x + D y, two rows at a time */
        rows_times(blk->C, blk->D, i, i + 1 < p, n, m, x, y, v);
    for (i = 0; i < n; i += 2) /* x_next = A x + B y */
        rows_times(blk->A, blk->B, i, i + 1 < n, n, m, x, y, x_next);
    for (i = 0; i < n; ++i)
        x[i] = x_next[i];
}

void qb_ss_step(qb_ss *blk, const double *y, double *v)
{
    const int n = blk->n_states, m = blk->n_in, p = blk->n_out;
    /* the presets' controllers (two outputs: the two torques): 2ch-miso 2 states on one
     * input, 4ch-dob 4 on two, 2ch-mimo 5 on two, 2ch-mimo-divided 11 on four; bit for bit
     * the general form (the same sums in the same order) */
    switch (p == 2 ? n * 100 + m : -1) {
    case 201: step_sized(blk, y, v, 2, 1, 2); break;
    case 402: step_sized(blk, y, v, 4, 2, 2); break;
    case 502: step_sized(blk, y, v, 5, 2, 2); break;
    case 1104: step_sized(blk, y, v, 11, 4, 2); break;
    default: step_sized(blk, y, v, n, m, p); break;
    }
}

void qb_ss_process(qb_ss *blk, const double *y, double *v, long n_samples)
{
    long k;
    for (k = 0; k < n_samples; ++k)
        qb_ss_step(blk, y + k * blk->n_in, v + k * blk->n_out);
}
