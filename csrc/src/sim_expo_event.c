/* The exact accelerator's events (sim_expo.c by_intervals, docs/sim.md "Integrators",
 * *Accelerator*): a sub-interval of a check interval whose held mode is linear but not
 * certified to hold over it, solved on the exact solution instead of by Dormand-Prince.
 *
 * Why.  Dormand-Prince lands on an event by retaking its step two or three times (Newton on
 * the step's length), and its steps there are held to its tolerance: an event cost it about
 * 26k instructions, the largest part of a period with an event.  Here the mode before the
 * event is linear, z' = M z (M the mode's Van Loan matrix, sim_expo_maps.c), so the state
 * over the span [0, H] is the entire function z(s H) = sum_j v_j s^j with
 * v_0 = z, v_{j+1} = H M v_j / (j + 1), and each event function g = rg . z (affine in X: its
 * constant rides on z's entry 1) is the polynomial p(s) = sum_j (rg . v_j) s^j.
 *
 * Terms.  The sub-interval has rho H <= QBSIM_EXPO_THETA / QBSIM_EXPO_NSUB = 1/8 (rho: the
 * mode's spectral bound, with its filter and the drive lag); the series is cut at the mode's
 * kt terms, the last of them (rho H)^(kt-1) / (kt-1)! <= 1e-17 (md->kt, at most
 * QBSIM_EVENT_KMAX, and at least the operator chain's length + 1: that nilpotent series is
 * then whole), and refused at run time when a state's last term is not below 2^-52 of the
 * largest term of that state.
 *
 * The first event.  Each p_k (> 0 keeps the mode) is scanned on 8 pieces of [0, 1]: a piece
 * whose end value is <= 0 brackets a root; a piece whose Hermite cubic (values and slopes
 * at its ends) does not clear the same margin as the check points' (QBSIM_EXPO_MARGIN) may
 * hold a graze, and its minimum (the root of p' inside, by bisection) decides.  The root
 * itself: Newton on p from the secant point, inside the bracket, to 1e-15 of the span (the
 * polynomial's tail below 2^-60 of its size left out).  The earliest root of all the mode's
 * events is the event; the state there is z(s*) exactly, the mode flips as
 * Dormand-Prince flips it (qbsim_flip_mode: the same function), and the rest of the span
 * goes on from there in the new mode, up to QBSIM_EVENT_MAX events.  An event function of
 * the new mode that starts at zero (the one just crossed) is taken as clear at s = 0 when
 * its slope points into the mode.
 *
 * Anything else -- a non-linear mode (tanh off its saturation), a series that has not
 * converged, a start outside the mode's region, an event that is not one of Dormand-Prince's
 * modes -- returns with the state and time reached, and Dormand-Prince takes the rest.
 * Nothing allocates. */
#include "sim_internal.h"

#include <float.h>
#include <math.h>
#include <string.h>

#define NX (QB_PLANT_MAX_STATES + 1)
#define ZMAX (NX + 3 + QBSIM_EXPO_NODES)
#define QBSIM_EVENT_MAX 4 /* events in one sub-interval, at most (else Dormand-Prince) */
#define PIECES 8

/* p(s) = sum_{j < n} c_j s^j and its derivative. */
static void poly_eval(const double *c, int n, double s, double *p, double *dp)
{
    double v = c[n - 1], d = 0.0;
    int j;
    for (j = n - 2; j >= 0; --j) {
        d = d * s + v;
        v = v * s + c[j];
    }
    *p = v;
    *dp = d;
}

/* The root of p in (a, b], given p(a) > 0 >= p(b): Newton from the secant point (a point
 * with p <= 0 within 1e-15, or the root itself to rounding). */
static double root_in(const double *c, int n, double a, double b, double fa, double fb)
{
    /* kept in the bracket (a step out of it is a bisection): p is smooth and its root simple
     * there, so a few steps reach the root to rounding */
    double s = qbsim_illinois_point(a, b, fa, fb);
    int it;
    for (it = 0; it < 100; ++it) {
        double f, df, sn;
        poly_eval(c, n, s, &f, &df);
        if (f <= 0.0)
            b = s;
        else
            a = s;
        if (b - a <= 1e-15)
            return b;
        sn = s - f / df;
        if (!(sn > a && sn < b))
            sn = 0.5 * (a + b); /* (also for df = 0) */
        else if (fabs(sn - s) <= 5e-16) /* converged: a point in the new mode, or the root */
            return f <= 0.0 ? s : sn;
        s = sn;
    }
    return b;
}

/* The first root of p in (0, 1] (p(0) > 0, or p(0) >= -tol0 with p'(0) > 0: the boundary
 * just crossed into the mode), or 2 when p stays > 0 on [0, 1]; -1 when p(0) is not
 * inside. */
static double first_root(const double *c, int n, double tol0)
{
    double s0 = 0.0, f0, d0;
    int i;
    poly_eval(c, n, 0.0, &f0, &d0);
    if (!(f0 > 0.0)) {
        if (!(f0 >= -tol0 && d0 > 0.0))
            return -1.0;
        f0 = 0.0; /* just crossed into the mode: clear at 0, moving in */
    }
    for (i = 1; i <= PIECES; ++i) {
        const double s1 = (double)i / PIECES, h = s1 - s0;
        double f1, d1;
        poly_eval(c, n, s1, &f1, &d1);
        if (!(f1 > 0.0)) {
            if (f0 > 0.0)
                return root_in(c, n, s0, s1, f0, f1);
            /* from a zero start: the root after the first positive point (a bounce), or none */
            {
                double a = s0, b = s1, fa = f0;
                int it;
                for (it = 0; it < 60 && !(fa > 0.0); ++it) { /* a point in (s0, s1) where p > 0 */
                    double dd;
                    a = 0.5 * (s0 + b);
                    poly_eval(c, n, a, &fa, &dd);
                    if (!(fa > 0.0))
                        b = a;
                }
                if (!(fa > 0.0))
                    return -1.0; /* p never rises into the mode: not ours to decide */
                return root_in(c, n, a, s1, fa, f1);
            }
        }
        {
            const double m0 = h * d0, m1 = h * d1;
            const double margin = QBSIM_EXPO_MARGIN * (fabs(f0) + fabs(f1) + fabs(m0) + fabs(m1));
            if (!(f0 + m0 / 3.0 > margin && f1 - m1 / 3.0 > margin) && d0 < 0.0 && d1 > 0.0) {
                /* a possible graze: p's minimum inside, where p' = 0 (bisection) */
                double a = s0, b = s1, sm, fm, dm;
                int it;
                for (it = 0; it < 60; ++it) {
                    double fx;
                    sm = 0.5 * (a + b);
                    poly_eval(c, n, sm, &fx, &dm);
                    if (dm < 0.0)
                        a = sm;
                    else
                        b = sm;
                }
                sm = 0.5 * (a + b);
                poly_eval(c, n, sm, &fm, &dm);
                if (!(fm > 0.0))
                    return f0 > 0.0 ? root_in(c, n, s0, sm, f0, fm) : -1.0;
            }
        }
        s0 = s1;
        f0 = f1;
        d0 = d1;
    }
    return 2.0;
}

QBSIM_KERNEL int exact_n(qb_sim *s, int side, double *z, double *t, double tb, int N, int Z, int zg, int Zr)
{
    qbsim_expo_side *E = &s->expo[side];
    int ev;
    for (ev = 0; ev <= QBSIM_EVENT_MAX; ++ev) {
        /* the held mode (a tanh mode's slot is chosen by the sign of its velocity: whether the
         * state is inside its region is decided by first_root below) */
        const qbsim_expo_mode *md = &E->mode[qbsim_expo_slot(s, side, z)];
        const double H = tb - *t;
        double v[QBSIM_EVENT_KMAX + 1][ZMAX], c[QBSIM_EVENT_KMAX + 1], smin = 2.0, big[ZMAX];
        int j, k, o, kfirst = -1, n;
        if (!md->ok || md->kt < 2 || !(H > 0.0))
            return H > 0.0 ? 0 : 1;
        n = md->kt;
        memcpy(v[0], z, sizeof(double) * (size_t)Z);
        for (o = 0; o < N; ++o)
            v[0][o] -= md->xr[o];
        for (o = 0; o < N; ++o)
            big[o] = fabs(v[0][o]);
        for (j = 0; j + 1 < n; ++j) { /* v_{j+1} = H M v_j / (j + 1) */
            const double f = H / (double)(j + 1);
            qbsim_gemv_x_rows(md->mz, Z, v[j], N, md->mx, v[j + 1]); /* X: M's rows of X */
            qbsim_sparse_apply(&E->wgen, md->mz, v[j] + N, Z - N, v[j + 1] + N); /* w: S w */
            for (o = 0; o < N; ++o) {
                const double a = fabs(v[j + 1][o] *= f);
                big[o] = a > big[o] ? a : big[o];
            }
            for (; o < Zr; ++o) /* (from Zr on: zero, sim_expo.c by_intervals) */
                v[j + 1][o] *= f;
        }
        /* the series' last term against its largest, for X (the inputs' own series is
         * complete within kt terms by construction, build_mode: the chain is nilpotent and
         * kt covers it, the lag's rate is in kt's bound) */
        for (o = 0; o < N; ++o)
            if (!(fabs(v[n - 1][o]) <= 0x1p-52 * big[o]))
                return 0;
        for (k = 0; k < md->nev; ++k) { /* the earliest root of the mode's events */
            const double *rg = md->gz + 2 * k * Z;
            double r, scale = 0.0;
            double csum = 0.0;
            int nk;
            for (j = 0; j < n; ++j) {
                c[j] = qbsim_dot(rg, v[j], zg);
                csum += fabs(c[j]);
            }
            /* the polynomial's tail below 2^-60 of its size on [0, 1] left out: the scan and
             * the root evaluate it often, and its terms fall as (rho H)^j / j! */
            for (nk = n; nk > 2 && fabs(c[nk - 1]) <= 0x1p-60 * csum; --nk)
                ;
            if (c[0] > (1.0 + 1e-9) * (csum - c[0])) {
                /* p(s) >= c_0 - sum_{j >= 1} |c_j| > 0 on [0, 1], with room for Horner's
                 * rounding (~2 nk ulps of csum): the scan would find no root (its every
                 * value, and a graze's minimum, > 0), so it is not run */
                continue;
            }
            for (o = 0; o < zg; ++o) /* g(0)'s rounding scale */
                scale += fabs(rg[o] * v[0][o]);
            /* after an event, the boundary just crossed starts the new mode at zero (to the
             * root's rounding: 1e-15 of the span times the slope, and g's own) */
            r = first_root(c, nk, ev > 0 ? 1e-12 * (scale + fabs(c[1])) : 0.0);
            if (r < 0.0)
                return 0;
            if (r < smin) {
                smin = r;
                kfirst = k;
            }
        }
        if (kfirst < 0) { /* none: the span's end */
            for (o = 0; o < N; ++o) {
                double acc = 0.0;
                for (j = n - 1; j >= 0; --j)
                    acc += v[j][o];
                z[o] = acc + md->xr[o];
            }
            ++s->n_ode[side][0];
            *t = tb;
            return 1;
        }
        if (md->em[kfirst] < 0 || ev == QBSIM_EVENT_MAX)
            return 0; /* not one of Dormand-Prince's modes (tanh's saturation), or too many */
        for (o = 0; o < Zr; ++o) { /* z at the event (the inputs too: the rest starts there) */
            double acc = v[n - 1][o];
            for (j = n - 2; j >= 0; --j)
                acc = acc * smin + v[j][o];
            z[o] = o < N ? acc + md->xr[o] : acc;
        }
        ++s->n_ode[side][0];
        ++s->n_ode[side][2];
        ++E->n_exact;
        *t = smin >= 1.0 ? tb : *t + smin * H;
        qbsim_flip_mode(s, side, s->ode_mode[side], md->em[kfirst], md->env[kfirst], z);
        if (*t >= tb)
            return 1;
    }
    return 0;
}

/* exact_n with the usual sides' sizes as constants (qbsim_expo_kernels, as sim_expo.c's map_interval). */
static int exact_306(qb_sim *s, int side, double *z, double *t, double tb)
{
    return exact_n(s, side, z, t, tb, 3, 6, 6, 6);
}
static int exact_312(qb_sim *s, int side, double *z, double *t, double tb)
{
    return exact_n(s, side, z, t, tb, 3, 12, 7, 12);
}
static int exact_508(qb_sim *s, int side, double *z, double *t, double tb)
{
    return exact_n(s, side, z, t, tb, 5, 8, 8, 8);
}
static int exact_514(qb_sim *s, int side, double *z, double *t, double tb)
{
    return exact_n(s, side, z, t, tb, 5, 14, 8, 14);
}
static int exact_312c(qb_sim *s, int side, double *z, double *t, double tb) /* a constant input */
{
    return exact_n(s, side, z, t, tb, 3, 12, 7, 7);
}
static int exact_514c(qb_sim *s, int side, double *z, double *t, double tb)
{
    return exact_n(s, side, z, t, tb, 5, 14, 8, 9);
}
static int exact_any(qb_sim *s, int side, double *z, double *t, double tb)
{
    const qbsim_expo_side *E = &s->expo[side];
    return exact_n(s, side, z, t, tb, E->N, E->P, E->zg, E->P);
}

int qbsim_expo_exact(qb_sim *s, int side, int kern, double *z, double *t, double tb)
{
    static int (*const by_sizes[7])(qb_sim *, int, double *, double *, double) = {
        exact_any, exact_306, exact_312, exact_508, exact_514, exact_312c, exact_514c};
    return by_sizes[kern](s, side, z, t, tb);
}
