/* The RK4 fast path with the saturated-linear friction model (rotor.h, docs/sim.md
 * "Integrators"; QBSIM_FAST_LINEAR_SATURATED): smooth_sign(om) = clamp(om / v_c, -1, 1) is
 * linear in each of the three regions om <= -v_c, |om| < v_c (the band: extra viscous damping tau_c / v_c),
 * om >= v_c (the constant +-tau_c).  Like the contact mode of the slave, the region is held
 * fixed inside an RK4 step and a step whose end lies in another region is split at the
 * crossing (qbsim_pwl_substep, sim_rk4.c), so that no RK4 step straddles the kink.  Then a
 * sub-step in a fixed (contact, region) mode is an affine map (qbsim_fast_init, sim_linear.c):
 * outside the band the maps of the linear fast path with -tau_c sigma added to the held
 * command, in the band the maps with damping B + tau_c / v_c.  Whether a sub-step stays in
 * its mode is decided exactly from its end state (the held-mode model does not look at the
 * stages), so a sub-step is taken by its map when its end is in the mode of its start, and
 * by the general path otherwise -- the two agree to rounding.
 *   The master uses its combined period map (sim_linear.c) only when the period cannot
 * cross |om| = v_c: outside the band, by the stage-derivative bound of the friction fast
 * path (sim_linear.c) with threshold v_c.  Otherwise it runs its sub-step maps, each
 * checked at its end (in the band the bound is useless: tau_c Ts / v_c > J). */
#include "sim_internal.h"

/* The general sub-step of a side, out of line (the loop below stays free of calls). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static void general_substep(qb_sim *s, int side, double *th, double *om, double *af, int i)
{
    const st2 y0 = {*th, *om};
    const st2 y1 = s->fric_lin[side] ? qbsim_pwl_substep(s, side, y0, af, i)
                                     : qbsim_rk4_slave_substep(s, y0, af, i);
    *th = y1.th;
    *om = y1.om;
}

/* The region used to pick a side's map: the friction region, or +1 without friction on the
 * side (tau_c = 0: its maps outside the band, with a zero friction input). */
static inline int region_of(const qb_sim *s, int side, double om)
{
    return s->fric_lin[side] ? fric_region(s, side, om) : 1;
}

/* 1 when the master's combined period map may be taken (no crossing of |om| = v_c in the
 * period, by the bound of qbsim_integrate_rk4_fric); *sigma: its friction region. */
static int master_period_ok(qb_sim *s, int *sigma)
{
    const qb_sim_params *p = s->p;
    const double thm = s->th[M], omm = s->om[M], ts = p->ts;
    const double am = s->act[M].u, bm = s->act[M].lag - am;
    const int fr = region_of(s, M, omm);
    double F, num, A;
    *sigma = fr;
    if (!s->fric_lin[M]) {
        qbsim_master_grid_terms(s);
        return 1;
    }
    if (fr == 0 || !(s->fric_iden[0] > 0.0))
        return 0;
    qbsim_master_grid_terms(s);
    F = qb_operator_torque(&p->op, thm, omm, s->thi[0], s->thid[0], s->tauh[0]);
    num = (((am + bm * s->decay[0]) + F) - s->B[M] * omm) - s->tau_c[M] * fr;
    A = (((fabs(num) + fabs(bm)) + s->op_var) + p->op.stiffness * ts * fabs(omm)) * s->fric_iden[0];
    return fr * omm >= s->fric_thr[M] + ts * A;
}

/* The slave's sub-steps from i in one mode (contact c, friction region with x = om / v_c in
 * [xlo, xhi]) while each end stays in it (and, pull, no stage force of the no-pull wall is
 * negative); returns the first sub-step it did not take.  pull and with_af (the
 * accelerometer filter is advanced) are constants at every call, so the compiler makes
 * one tight loop of each combination. */
/* nextafter(1.0, 0.0): the largest double below 1 */
#define BELOW_ONE 0x1.fffffffffffffp-1

typedef struct {
    const qb_sim_linstep *L;
    double A[3], F[3];
    double bs, W0, wall, ke, de, ivc, xlo, xhi;
    double pull_g; /* the no-pull pre-test's constant part for this period (below) */
    int c;
} slave_run_args;

/* The no-pull pre-test: with th = wall + d, a stage force of lin_pulls is
 *   f_k = f0 + (f_y[k][0] - Ke) d + (f_y[k][1] - De) om + (F_k + f_y[k][0] wall) + f_b[k] b,
 * f0 = Ke d + De om the force at the sub-step's start, so f0 >= pull_a |d| + pull_b |om| +
 * pull_g, pull_g = max_k (|F_k + f_y[k][0] wall| + max_i |f_b[k]| |b|) + a rounding margin,
 * means no stage force is negative, and the three stage forces need not be formed. */
static double pull_constant(const qb_sim_linstep *L, const double F[3], double wall, double b, double ke)
{
    double g = 0.0;
    int k;
    for (k = 0; k < 3; ++k) {
        const double v = fabs(F[k] + L->f_y[k][0] * wall) + L->pull_t[k] * fabs(b);
        g = v > g ? v : g;
    }
    /* the computed forces carry a few ulps of their largest term (~ Ke |wall|) */
    return g + 1e-12 * (ke * fabs(wall) + fabs(F[0]) + fabs(F[1]) + fabs(F[2]) + 1e-300);
}

#if defined(__GNUC__)
__attribute__((always_inline))
#endif
static inline int slave_run(const slave_run_args *a, int i, int n, double *pth, double *pom, double *paf,
                            const int pull, const int with_af)
{
    const qb_sim_linstep *L = a->L;
    const double bs = a->bs, wall = a->wall;
    double th = *pth, om = *pom, af = *paf;
    for (; i < n; ++i) {
        const double *t = L->b + 6 * i;
        double th1, om1, x;
        lin_state(L, a->A, t, bs, th, om, &th1, &om1);
        x = om1 * a->ivc;
        if ((th1 > wall) != a->c || !(x >= a->xlo && x <= a->xhi))
            break;
        if (pull) {
            const double d = th - wall, f0 = a->ke * d + a->de * om;
            if (!(f0 >= (L->pull_a * fabs(d) + L->pull_b * fabs(om)) + a->pull_g) &&
                lin_pulls(L, a->F, t, bs, th, om, f0))
                break;
        }
        if (with_af)
            af = lin_af(L, a->A, t, bs, a->W0, th, om, af);
        th = th1;
        om = om1;
    }
    *pth = th;
    *pom = om;
    *paf = af;
    return i;
}

/* The master in the band over a whole period, where its operator input is a polynomial
 * (sim_grid.c): its sub-step map there (lin_msub[1]) is one linear map of the parameters q =
 * (th, om, u[k], lag - u[k], e_0 .. e_5), since the sub-step input on the grid is w_j =
 * u[k] + (lag - u[k]) d_j + sum_n e_n v_j^n; running the sub-step recursion once per unit
 * parameter (the loop's own arithmetic) gives the coefficients of om at every sub-step's end
 * and of the state at the period's end.  A period is taken this way when every sub-step end
 * is in the band -- the test the sub-step loop makes -- and by the sub-steps otherwise. */
void qbsim_pwl_master_band_init(qb_sim *s)
{
    const double(*Q)[5] = (const double(*)[5])s->lin_msub[1];
    const double W0 = s->acc_weights[0];
    const int n = s->n_sub, ng = s->n_grid;
    int k, i, m;
    for (k = 0; k < QB_SIM_BAND_PARAMS; ++k) {
        double th = k == 0 ? 1.0 : 0.0, om = k == 1 ? 1.0 : 0.0, af = 0.0, w[3];
        for (i = 0; i < n; ++i) {
            double t1, o1;
            for (m = 0; m < 3; ++m) {
                const int j = 2 * i + m;
                w[m] = k == 2 ? 1.0 : (k == 3 ? s->decay[j] : (k >= 4 ? pow((double)j / (double)(ng - 1), (double)(k - 4)) : 0.0));
            }
            t1 = msub_row(Q[0], th, om, w[0], w[1], w[2]);
            o1 = msub_row(Q[1], th, om, w[0], w[1], w[2]);
            af = W0 * af + msub_row(Q[2], th, om, w[0], w[1], w[2]);
            th = t1;
            om = o1;
            s->mband_om[i * QB_SIM_BAND_PARAMS + k] = om;
        }
        s->mband_end[0][k] = th;
        s->mband_end[1][k] = om;
        s->mband_end[2][k] = af;
    }
    s->mband_end[0][QB_SIM_BAND_PARAMS] = s->mband_end[1][QB_SIM_BAND_PARAMS] = 0.0;
    s->mband_end[2][QB_SIM_BAND_PARAMS] = pow(W0, (double)n);
}

/* The master's period in the band by the tables above; 0 (nothing written) when a sub-step
 * end leaves the band. */
static int master_band_period(qb_sim *s, double u, double b, int with_af)
{
    double q[QB_SIM_BAND_PARAMS], z[3];
    const double ivc = s->inv_vc[M];
    /* a constant input (hold, rest): e_1..e_5 = 0, their columns need no products */
    const int np = s->op_const ? 5 : QB_SIM_BAND_PARAMS;
    int i, k, o;
    q[0] = s->th[M];
    q[1] = s->om[M];
    q[2] = u;
    q[3] = b;
    for (k = 0; k < QB_SIM_POLY_LEN; ++k)
        q[4 + k] = s->op_e[k];
    for (i = 0; i < s->n_sub; ++i) {
        const double *r = s->mband_om + i * QB_SIM_BAND_PARAMS;
        double om = 0.0, x;
        for (k = 0; k < np; ++k)
            om += r[k] * q[k];
        x = om * ivc;
        if (!(x > -1.0 && x < 1.0))
            return 0;
    }
    for (o = 0; o < (with_af ? 3 : 2); ++o) { /* th, om (and a_f) at the period's end */
        z[o] = o == 2 ? s->mband_end[2][QB_SIM_BAND_PARAMS] * s->af[M] : 0.0;
        for (k = 0; k < np; ++k)
            z[o] += s->mband_end[o][k] * q[k];
    }
    s->th[M] = z[0];
    s->om[M] = z[1];
    if (with_af)
        s->af[M] = z[2];
    return 1;
}

void qbsim_integrate_rk4_pwl(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    const double wall = s->wall, W0 = s->acc_weights[0];
    const int n = s->n_sub, no_pull = p->env.no_pull;
    const double ke = p->env.stiffness, de = p->env.damping;
    const double am = s->act[M].u, bm = s->act[M].lag - am;
    const double as = s->act[S].u, bs = s->act[S].lag - as;
    const double tcs = s->tau_c[S], tcm = s->tau_c[M];
    const qb_sim_linstep *LS[2][3];
    double th = s->th[S], om = s->om[S], af = s->af[S];
    double thm = s->th[M], omm = s->om[M], afm = s->af[M];
    const int with_af = !p->accel.absent;
    int i, r, sigma, master_sub = 0;
    /* the slave's maps by (contact, region + 1); their per-period constants are formed for
     * the modes the period visits (below) */
    for (r = 0; r < 3; ++r) {
        LS[0][r] = r == 1 ? &s->lin_free_band : &s->lin_free;
        LS[1][r] = r == 1 ? &s->lin_contact_band : &s->lin_contact;
    }
    if (master_period_ok(s, &sigma)) {
        double zm[3];
        master_period(&s->lin_m, thm, omm, afm, am - tcm * (double)sigma, bm, zm);
        s->th[M] = zm[0];
        s->om[M] = zm[1];
        s->af[M] = zm[2];
    } else if (s->fric_lin[M] && s->poly_ok && fric_region(s, M, omm) == 0 &&
               master_band_period(s, am, bm, with_af)) {
        /* the master's period in the band, by its tables (above) */
    } else { /* the master's state-free input on the grid: drive torque + operator */
        const double kh = p->op.stiffness, kd = p->op.damping * p->op.damping_intended;
        int j;
        qbsim_operator_grid(s);
        for (j = 0; j < s->n_grid; ++j)
            s->wgrid[j] = (am + bm * s->decay[j]) + ((kh * s->thi[j] + kd * s->thid[j]) + s->tauh[j]);
        master_sub = 1;
    }
    /* each side's sub-steps in runs of one mode (its map held in registers, the mode test a
     * predicted branch); the master first, it does not depend on the slave in the period */
    i = 0;
    while (master_sub && i < n) {
        const int fm = fric_region(s, M, omm);
        double(*Q)[5] = s->lin_msub[fm == 0]; /* read only */
        const double wc = fm == 0 ? 0.0 : tcm * (double)fm;
        for (; i < n; ++i) {
            const double *w = s->wgrid + 2 * i;
            const double w0 = w[0] - wc, wh = w[1] - wc, w1 = w[2] - wc;
            const double t1 = msub_row(Q[0], thm, omm, w0, wh, w1);
            const double o1 = msub_row(Q[1], thm, omm, w0, wh, w1);
            if (fric_region(s, M, o1) != fm)
                break;
            if (with_af)
                afm = W0 * afm + msub_row(Q[2], thm, omm, w0, wh, w1);
            thm = t1;
            omm = o1;
        }
        if (i < n) { /* the sub-step that crosses |om| = v_c */
            general_substep(s, M, &thm, &omm, &afm, i);
            s->n_general[M] += 1;
            ++i;
        }
    }
    i = 0;
    while (i < n) {
        const int c = th > wall, rs = region_of(s, S, om) + 1, pull = c && no_pull;
        const qb_sim_linstep *L = LS[c][rs];
        const double ue = rs == 1 ? as : as - tcs * (double)(rs - 1); /* u[k] - tau_c sigma */
        slave_run_args a;
        a.L = L;
        lin_consts(L, ue, a.A);
        if (pull) {
            lin_force_consts(L, ue, a.F);
            a.pull_g = pull_constant(L, a.F, wall, bs, ke);
        }
        a.bs = bs;
        a.W0 = W0;
        a.wall = wall;
        a.ke = ke;
        a.de = de;
        a.ivc = s->inv_vc[S];
        a.c = c;
        /* the region test of fric_region as one closed interval of x = om / v_c (the band is
         * open: its ends are the doubles next to -1 and 1 towards 0) */
        a.xlo = !s->fric_lin[S] ? -HUGE_VAL : (rs == 2 ? 1.0 : (rs == 1 ? -BELOW_ONE : -HUGE_VAL));
        a.xhi = !s->fric_lin[S] ? HUGE_VAL : (rs == 0 ? -1.0 : (rs == 1 ? BELOW_ONE : HUGE_VAL));
        if (pull)
            i = with_af ? slave_run(&a, i, n, &th, &om, &af, 1, 1) : slave_run(&a, i, n, &th, &om, &af, 1, 0);
        else
            i = with_af ? slave_run(&a, i, n, &th, &om, &af, 0, 1) : slave_run(&a, i, n, &th, &om, &af, 0, 0);
        if (i < n) { /* the sub-step the affine map may not take */
            general_substep(s, S, &th, &om, &af, i);
            s->n_general[S] += 1;
            ++i;
        }
    }
    if (master_sub) {
        s->th[M] = thm;
        s->om[M] = omm;
        s->af[M] = afm;
    }
    s->th[S] = th;
    s->om[S] = om;
    s->af[S] = af;
}
