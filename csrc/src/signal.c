/* Prescribed signals (sines, press cycle, time series); see qbilateral/signal.h. */
#include "qbilateral/signal.h"

#include <math.h>
#include <stddef.h>

int qb_signal_init(qb_signal *s, const qb_signal_params *p, double dtau, int n_grid, double *state)
{
    int i, j;
    if (s == NULL || p == NULL || n_grid < 1 || !(dtau > 0.0))
        return -1;
    s->p = p;
    s->n_grid = n_grid;
    s->dtau = dtau;
    s->cos_tab = s->sin_tab = NULL;
    s->hint = 0;
    s->period = 0.0;
    switch (p->type) {
    case QB_SIGNAL_ZERO:
        return 0;
    case QB_SIGNAL_SINES:
        if (p->n_sines < 1 || p->n_sines > QB_SIGNAL_MAX_SINES || state == NULL)
            return -1;
        for (i = 0; i < p->n_sines; ++i)
            for (j = 0; j < n_grid; ++j) {
                state[i * n_grid + j] = cos(p->omega[i] * (j * dtau));
                state[(p->n_sines + i) * n_grid + j] = sin(p->omega[i] * (j * dtau));
            }
        s->cos_tab = state;
        s->sin_tab = state + p->n_sines * n_grid;
        return 0;
    case QB_SIGNAL_PRESS:
        if (!(p->t_approach > 0.0) || !(p->t_release > 0.0) || p->t_hold < 0.0 || p->t_rest < 0.0)
            return -1;
        s->period = p->t_approach + p->t_hold + p->t_release + p->t_rest;
        return 0;
    case QB_SIGNAL_SERIES:
        if (p->series_n < 1 || p->series_t == NULL || p->series_x == NULL)
            return -1;
        for (i = 1; i < p->series_n; ++i)
            if (!(p->series_t[i] > p->series_t[i - 1]))
                return -1;
        return 0;
    default:
        return -1;
    }
}

void qb_signal_press_at(const qb_signal_params *p, double tc, double *x, double *dx)
{
    if (tc < p->t_approach) {
        qb_signal_press_ramp(p->x0, p->x1, p->t_approach, tc, x, dx);
        return;
    }
    tc -= p->t_approach;
    if (tc < p->t_hold) {
        *x = p->x1;
        *dx = 0.0;
        return;
    }
    tc -= p->t_hold;
    if (tc < p->t_release) {
        qb_signal_press_ramp(p->x1, p->x0, p->t_release, tc, x, dx);
        return;
    }
    *x = p->x0;
    *dx = 0.0;
}

static void press_eval(const qb_signal *s, double t, double *x, double *dx)
{
    double tc = fmod(t, s->period);
    if (tc < 0.0)
        tc += s->period;
    qb_signal_press_at(s->p, tc, x, dx);
}

static void series_eval(qb_signal *s, double t, double *x, double *dx)
{
    const qb_signal_params *p = s->p;
    const double *T = p->series_t, *X = p->series_x;
    const int64_t n = p->series_n;
    int64_t i = s->hint;
    double slope;
    if (n == 1 || t <= T[0]) {
        *x = X[0];
        *dx = 0.0;
        return;
    }
    if (t >= T[n - 1]) {
        *x = X[n - 1];
        *dx = 0.0;
        return;
    }
    /* T[0] < t < T[n-1]: find i with T[i] <= t < T[i+1], starting from the last segment
       (time only moves forward by small steps, so this is O(1) amortized). */
    if (i > n - 2)
        i = n - 2;
    while (i > 0 && T[i] > t)
        --i;
    while (T[i + 1] <= t)
        ++i;
    s->hint = i;
    slope = (X[i + 1] - X[i]) / (T[i + 1] - T[i]);
    *x = X[i] + slope * (t - T[i]);
    *dx = slope;
}

void qb_signal_eval(qb_signal *s, double t, double *x, double *dx)
{
    const qb_signal_params *p = s->p;
    int i;
    switch (p->type) {
    case QB_SIGNAL_SINES:
        *x = p->offset;
        *dx = 0.0;
        for (i = 0; i < p->n_sines; ++i) {
            const double a = p->omega[i] * t + p->phase[i];
            *x += p->amplitude[i] * sin(a);
            *dx += p->amplitude[i] * p->omega[i] * cos(a);
        }
        return;
    case QB_SIGNAL_PRESS:
        press_eval(s, t, x, dx);
        return;
    case QB_SIGNAL_SERIES:
        series_eval(s, t, x, dx);
        return;
    default:
        *x = 0.0;
        *dx = 0.0;
        return;
    }
}

/* PRESS: the first join after t.  The cycle index from floor(t / P) may be off by one
 * where t is a multiple of P up to rounding, so the joins of the cycles around it are all
 * tried, in increasing order, against t itself (no phase subtraction that could round a
 * join onto the wrong side of t). */
static double press_next_kink(const qb_signal *s, double t)
{
    const qb_signal_params *p = s->p;
    const double P = s->period;
    const double b[4] = {p->t_approach, p->t_approach + p->t_hold,
                         p->t_approach + p->t_hold + p->t_release, P};
    const double c0 = floor(t / P) - 1.0;
    int c, i;
    for (c = 0; c < 3; ++c)
        for (i = 0; i < 4; ++i) {
            const double tj = (c0 + c) * P + b[i];
            if (tj > t)
                return tj;
        }
    return HUGE_VAL; /* not reached for finite t */
}

/* SERIES: the first t_j > t (binary search over the strictly increasing t_j). */
static double series_next_kink(const qb_signal_params *p, double t)
{
    const double *T = p->series_t;
    int64_t lo = 0, hi = p->series_n; /* the answer's index is in [lo, hi] */
    if (p->series_n == 1) /* a constant */
        return HUGE_VAL;
    while (lo < hi) {
        const int64_t mid = lo + (hi - lo) / 2;
        if (T[mid] > t)
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo < p->series_n ? T[lo] : HUGE_VAL;
}

double qb_signal_next_kink(const qb_signal *s, double t)
{
    switch (s->p->type) {
    case QB_SIGNAL_PRESS:
        return press_next_kink(s, t);
    case QB_SIGNAL_SERIES:
        return series_next_kink(s->p, t);
    default:
        return HUGE_VAL;
    }
}

void qb_signal_phasors(const qb_signal *s, double t0, double *s0, double *c0)
{
    const qb_signal_params *p = s->p;
    int i;
    for (i = 0; i < p->n_sines; ++i) {
        const double a = p->omega[i] * t0 + p->phase[i];
        s0[i] = p->amplitude[i] * sin(a);
        c0[i] = p->amplitude[i] * cos(a);
    }
}

void qb_signal_fill_phasors(const qb_signal *s, const double *s0, const double *c0, double *x,
                            double *dx, int n)
{
    const qb_signal_params *p = s->p;
    const int ng = s->n_grid;
    int i, j;
    for (j = 0; j < n; ++j) {
        x[j] = p->offset;
        dx[j] = 0.0;
    }
    for (i = 0; i < p->n_sines; ++i) {
        const double w = p->omega[i], si = s0[i], ci = c0[i];
        const double *C = s->cos_tab + i * ng, *S = s->sin_tab + i * ng;
        for (j = 0; j < n; ++j) {
            x[j] += si * C[j] + ci * S[j];
            dx[j] += w * (ci * C[j] - si * S[j]);
        }
    }
}

void qb_signal_fill(qb_signal *s, double t0, double *x, double *dx)
{
    const qb_signal_params *p = s->p;
    const int n = s->n_grid;
    int j;
    if (p->type == QB_SIGNAL_SINES) {
        double s0[QB_SIGNAL_MAX_SINES], c0[QB_SIGNAL_MAX_SINES];
        qb_signal_phasors(s, t0, s0, c0);
        qb_signal_fill_phasors(s, s0, c0, x, dx, n);
        return;
    }
    for (j = 0; j < n; ++j)
        qb_signal_eval(s, t0 + j * s->dtau, &x[j], &dx[j]);
}
