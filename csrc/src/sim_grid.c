/* The operator's signals on the period's grid of half sub-steps (docs/sim.md "Integrators"),
 * for every integrator, and the master's operator part of the fast paths' period map. */
#include "sim_internal.h"

/* qb_signal_fill for PRESS, bit-identical to it (qb_signal_press_at, signal.c, the same
 * expressions): a grid wholly inside the hold or the rest segment is filled with that
 * constant (the grid times, fmod and the segment tests are monotone, so the grid's ends
 * decide for all its points), and otherwise fmod(t_j, P) is t_j itself for t_j in [0, P)
 * and t_j - P for t_j in [P, 2P) (exact: Sterbenz), so only later cycles call fmod. */
static int press_segment(const qb_signal_params *p, double tc)
{
    const double u = tc - p->t_approach;
    if (tc < p->t_approach)
        return 0;
    if (u < p->t_hold)
        return 1;
    return u - p->t_hold < p->t_release ? 2 : 3;
}

static double press_phase(double t, double P)
{
    double tc;
    if (t >= 0.0 && t < P)
        return t;
    if (t >= P && t < 2.0 * P)
        return t - P;
    tc = fmod(t, P);
    return tc < 0.0 ? tc + P : tc;
}

static void press_fill(const qb_signal *g, double t0, double *x, double *dx)
{
    const qb_signal_params *p = g->p;
    const double P = g->period;
    const double a = press_phase(t0, P), b = press_phase(t0 + (g->n_grid - 1) * g->dtau, P);
    const int sa = press_segment(p, a);
    int j;
    if (b >= a && (sa == 1 || sa == 3) && press_segment(p, b) == sa) {
        const double c = sa == 1 ? p->x1 : p->x0;
        for (j = 0; j < g->n_grid; ++j) {
            x[j] = c;
            dx[j] = 0.0;
        }
        return;
    }
    for (j = 0; j < g->n_grid; ++j)
        qb_signal_press_at(p, press_phase(t0 + j * g->dtau, P), &x[j], &dx[j]);
}

static void signal_fill(qb_signal *g, double t, double *x, double *dx)
{
    if (g->p->type == QB_SIGNAL_PRESS)
        press_fill(g, t, x, dx);
    else
        qb_signal_fill(g, t, x, dx);
}

/* The press cycle over the grid from t0 as a polynomial in v = (t - t0) / T_g, T_g the
 * grid's span (= Ts): where the whole grid lies in one segment, th_int is x_s + dx S(u) with
 * the quintic smoothstep S and u = u0 + r v (u0 the segment phase at t0 over the segment's
 * duration T, r = T_g / T), or a constant.  S is re-expanded about u0 exactly,
 *   S(u0 + w) = sum_n a_n w^n,  a_n = S^(n)(u0) / n!:
 *   a0 = u0^3 (10 - 15 u0 + 6 u0^2),  a1 = 30 u0^2 (1 - u0)^2,  a2 = 30 u0 (1 - u0)(1 - 2 u0),
 *   a3 = 10 - 60 u0 + 60 u0^2,        a4 = 30 u0 - 15,           a5 = 6,
 * so th_int(v) = sum_n c_n v^n with c_n = dx a_n r^n (+ x_s in c_0), and th_int'(v) =
 * (dx / T) sum_n (n + 1) a_{n+1} r^n v^n.  So e_n = K1_n a_n + K2_n a_{n+1} (+ kx x_s in e_0)
 * with the segment's constants K1_n = kx dx r^n, K2_n = kd (dx / T) (n + 1) r^n
 * (qbsim_press_poly_init).  Returns 2 for a constant (hold, rest), 1 for a quintic, 0 (grid needed) where the grid straddles a segment
 * boundary or a cycle's end; *x0, *dx0: the values at grid point 0 by press_fill's
 * expressions. */
void qbsim_press_poly_init(qb_sim *s)
{
    const qb_signal_params *p = &s->p->op.motion;
    const double kx = s->p->op.stiffness, kd = s->p->op.damping * s->p->op.damping_intended;
    const double Tg = (s->n_grid - 1) * (0.5 * s->h);
    int g, n;
    if (p->type != QB_SIGNAL_PRESS)
        return;
    for (g = 0; g < 2; ++g) { /* 0: approach, 1: release */
        const double T = g == 0 ? p->t_approach : p->t_release;
        const double dx = g == 0 ? p->x1 - p->x0 : p->x0 - p->x1, r = Tg / T;
        double rn = 1.0;
        for (n = 0; n < QB_SIM_POLY_LEN; ++n) {
            s->press_k[g][0][n] = kx * dx * rn;
            s->press_k[g][1][n] = kd * (dx / T) * (double)(n + 1) * rn;
            rn *= r;
        }
    }
}

static int press_poly(const qb_sim *s, double t0, double kx, double e[QB_SIM_POLY_LEN], double *x0,
                      double *dx0)
{
    const qb_signal *g = &s->motion;
    const qb_signal_params *p = g->p;
    const double P = g->period, Tg = (g->n_grid - 1) * g->dtau;
    const double a = press_phase(t0, P), b = press_phase(t0 + Tg, P);
    const int sa = press_segment(p, a);
    const double(*K)[QB_SIM_POLY_LEN];
    double u0, an[QB_SIM_POLY_LEN + 1];
    int n;
    if (!(b >= a) || press_segment(p, b) != sa)
        return 0;
    if (sa == 1 || sa == 3) {
        *x0 = sa == 1 ? p->x1 : p->x0;
        *dx0 = 0.0;
        for (n = 1; n < QB_SIM_POLY_LEN; ++n)
            e[n] = 0.0;
        e[0] = kx * *x0;
        return 2;
    }
    K = s->press_k[sa == 0 ? 0 : 1];
    { /* grid point 0 by qb_signal_press_at's ramp, at the segment's own time (without
       * its segment search and call: the segment is known here) */
        const double tc = sa == 0 ? a : (a - p->t_approach) - p->t_hold;
        const double T = sa == 0 ? p->t_approach : p->t_release;
        qb_signal_press_ramp(sa == 0 ? p->x0 : p->x1, sa == 0 ? p->x1 : p->x0, T, tc, x0, dx0);
        u0 = tc / T;
    }
    an[0] = u0 * u0 * u0 * (10.0 + u0 * (-15.0 + 6.0 * u0));
    an[1] = 30.0 * u0 * u0 * (1.0 - u0) * (1.0 - u0);
    an[2] = 30.0 * u0 * (1.0 - u0) * (1.0 - 2.0 * u0);
    an[3] = 10.0 + u0 * (-60.0 + 60.0 * u0);
    an[4] = 30.0 * u0 - 15.0;
    an[5] = 6.0;
    an[6] = 0.0;
    for (n = 0; n < QB_SIM_POLY_LEN; ++n)
        e[n] = K[0][n] * an[n] + K[1][n] * an[n + 1];
    e[0] += kx * (sa == 0 ? p->x0 : p->x1);
    return 1;
}

/* the explicit six-term sums in qbsim_operator_signals are written for this length */
typedef char qbsim_poly_len_is_6[QB_SIM_POLY_LEN == 6 ? 1 : -1];

/* max_j |e_j - e_0| of the operator input e = Kh th_int + Dh c th_int' + tau_h on the grid. */
static double operator_variation(const qb_sim *s)
{
    const qb_sim_params *p = s->p;
    const double kh = p->op.stiffness, kd = p->op.damping * p->op.damping_intended;
    const double e0 = (kh * s->thi[0] + kd * s->thid[0]) + s->tauh[0];
    double var = 0.0;
    int j;
    for (j = 1; j < s->n_grid; ++j) {
        const double d = fabs(((kh * s->thi[j] + kd * s->thid[j]) + s->tauh[j]) - e0);
        var = d > var ? d : var;
    }
    return var;
}

void qbsim_operator_grid(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    if (s->grid_ok)
        return;
    if (p->op.motion.type != QB_SIGNAL_ZERO)
        signal_fill(&s->motion, s->t_period, s->thi, s->thid);
    if (p->op.torque.type != QB_SIGNAL_ZERO)
        signal_fill(&s->torque, s->t_period, s->tauh, s->tauh_d);
    s->grid_ok = 1;
}

/* The operator's signals for the period starting at t.  Without a fast path: the grid.  On
 * a fast path, the master's operator part x of the period map and the bound op_var on the
 * input's variation (QBSIM_FAST_SATURATED_TANH; QBSIM_FAST_LINEAR_SATURATED on demand,
 * qbsim_master_grid_terms): from the
 * phasors (SINES: only grid point 0 is filled for the log, or the whole grid for the
 * friction paths), from the polynomial of a press segment (grid point 0 only; x = sum_n
 * mom_n e_n, op_var = sum_{n >= 1} |e_n| >= max_v |e(v) - e(0)|), or from the filled grid. */
void qbsim_operator_signals(qb_sim *s, double t)
{
    const qb_sim_params *p = s->p;
    qb_sim_linperiod *L = &s->lin_m;
    const int ng = s->n_grid;
    const double kh = p->op.stiffness, kdh = p->op.damping * p->op.damping_intended;
    double x[3] = {0.0, 0.0, 0.0};
    int g, o, i, j, poly;
    s->t_period = t;
    s->grid_ok = 0;
    if (s->adaptive) {
        /* the adaptive integrator evaluates the signals at its own stage times (sim_ode.c)
         * and its accelerator at its six nodes (sim_expo.c): only grid point 0 is read
         * (the log, the reaction at t_k), so the other 20 are not filled.  A press segment
         * over the whole period is its polynomial e(v) (op_e, poly_ok), from which the
         * accelerator forms its nodes; grid point 0 is then press_poly's, bit for bit
         * qb_signal_eval's */
        double unused;
        const int poly = p->op.motion.type == QB_SIGNAL_PRESS && p->op.torque.type == QB_SIGNAL_ZERO
                             ? press_poly(s, t, kh, s->op_e, &s->thi[0], &s->thid[0])
                             : 0;
        s->poly_ok = poly != 0;
        s->op_const = poly == 2;
        if (poly)
            return;
        if (p->op.motion.type != QB_SIGNAL_ZERO)
            qb_signal_eval(&s->motion, t, &s->thi[0], &s->thid[0]);
        if (p->op.torque.type != QB_SIGNAL_ZERO)
            qb_signal_eval(&s->torque, t, &s->tauh[0], &unused);
        return;
    }
    if (s->fast == QBSIM_FAST_NONE) {
        qbsim_operator_grid(s);
        return;
    }
    poly = p->op.motion.type == QB_SIGNAL_PRESS && p->op.torque.type == QB_SIGNAL_ZERO
               ? press_poly(s, t, kh, s->op_e, &s->thi[0], &s->thid[0])
               : 0;
    s->op_const = poly == 2;
    if (poly) {
        const double *e = s->op_e;
        if (s->op_const) { /* e_1 .. e_5 = 0 */
            for (o = 0; o < 3; ++o)
                L->x[o] = L->mom[o][0] * e[0];
            s->op_var = 0.0;
        } else {
            for (o = 0; o < 3; ++o) {
                const double *m = L->mom[o];
                L->x[o] = ((m[0] * e[0] + m[1] * e[1]) + (m[2] * e[2] + m[3] * e[3])) + (m[4] * e[4] + m[5] * e[5]);
            }
            s->op_var = ((fabs(e[1]) + fabs(e[2])) + (fabs(e[3]) + fabs(e[4]))) + fabs(e[5]);
        }
        s->poly_ok = 1;
        return;
    }
    s->poly_ok = 0;
    s->grid_ok = 1;
    for (g = 0; g < 2; ++g) {
        qb_signal *sig = g == 0 ? &s->motion : &s->torque;
        double *xs = g == 0 ? s->thi : s->tauh, *dxs = g == 0 ? s->thid : s->tauh_d;
        const double kx = g == 0 ? kh : 1.0;
        const double kd = g == 0 ? kdh : 0.0;
        if (sig->p->type == QB_SIGNAL_ZERO)
            continue;
        if (sig->p->type == QB_SIGNAL_SINES) {
            double s0[QB_SIGNAL_MAX_SINES], c0[QB_SIGNAL_MAX_SINES];
            const int ns = sig->p->n_sines;
            qb_signal_phasors(sig, t, s0, c0);
            /* friction fast paths: the whole grid (the general master may need it) */
            qb_signal_fill_phasors(sig, s0, c0, xs, dxs, s->fast != QBSIM_FAST_LINEAR ? ng : 1);
            for (o = 0; o < 3; ++o)
                for (i = 0; i < ns; ++i)
                    x[o] += L->fold_s[g][o][i] * s0[i] + L->fold_c[g][o][i] * c0[i];
        } else {
            signal_fill(sig, t, xs, dxs);
            /* QBSIM_FAST_LINEAR_SATURATED: only when the period map is taken (below) */
            if (s->fast != QBSIM_FAST_LINEAR_SATURATED)
                for (o = 0; o < 3; ++o)
                    for (j = 0; j < ng; ++j)
                        x[o] += L->G[o * ng + j] * (kx * xs[j] + kd * dxs[j]);
        }
    }
    for (o = 0; o < 3; ++o)
        L->x[o] = x[o];
    if (s->fast == QBSIM_FAST_SATURATED_TANH)
        s->op_var = operator_variation(s);
}

/* QBSIM_FAST_LINEAR_SATURATED, before the master's period map is considered: op_var, and
 * the grid signals' part of x (qbsim_operator_signals left it out; most periods do not need it).  Nothing to
 * do when the period's input is a polynomial (both are set). */
void qbsim_master_grid_terms(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    qb_sim_linperiod *L = &s->lin_m;
    const int ng = s->n_grid;
    int g, o, j;
    if (s->poly_ok)
        return;
    for (g = 0; g < 2; ++g) {
        const qb_signal *sig = g == 0 ? &s->motion : &s->torque;
        const double *xs = g == 0 ? s->thi : s->tauh, *dxs = g == 0 ? s->thid : s->tauh_d;
        const double kx = g == 0 ? p->op.stiffness : 1.0;
        const double kd = g == 0 ? p->op.damping * p->op.damping_intended : 0.0;
        if (sig->p->type == QB_SIGNAL_ZERO || sig->p->type == QB_SIGNAL_SINES)
            continue;
        for (o = 0; o < 3; ++o) {
            double x = 0.0;
            for (j = 0; j < ng; ++j)
                x += L->G[o * ng + j] * (kx * xs[j] + kd * dxs[j]);
            L->x[o] += x;
        }
    }
    s->op_var = operator_variation(s);
}
