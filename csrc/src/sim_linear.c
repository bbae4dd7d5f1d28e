/* The RK4 fast paths (docs/sim.md "Integrators"): where both sides are linear between
 * events, one RK4 sub-step is an affine map precomputed at init (qbsim_fast_init), and the
 * master's whole period is one map; with Coulomb friction the same maps serve wherever the
 * friction is saturated at every stage.  A sub-step the maps may not take falls back to the
 * general path (sim_rk4.c). */
#include "sim_internal.h"

/* Friction fast path: |om| / v_c at least this at every RK4 stage (tanh is exactly +-1 from
 * 19.0616; the margin covers rounding in the bound and in the stage states). */
#define FRIC_SAT 25.0

/* ------------------------------------------------- RK4 as an affine map (fast path) ---- */

/* When both sides are linear between events -- no Coulomb friction, no gravity term in the
 * accelerometer, a Kelvin-Voigt wall or none -- each side's right-hand side in a fixed
 * contact mode is y' = A y + (0, u(t)), A = [[0, 1], [a, b]], with u(t) the state-free part
 * of th'' (drive torque, operator intention, the wall's preload) over J.  One classical RK4
 * step with the stage inputs u0, uh (both middle stages), u1 is then an affine function of
 * (th, om, u0, uh, u1) -- the same arithmetic as the stage-by-stage form, reassociated --
 * and so are the accelerometer-filter update through the stage accelerations (filter_step)
 * and the wall force at the stage points.  The coefficients are found once, by running the
 * stage formulas on unit inputs.  The drive torque on the grid is u[k] + (lag - u[k]) d_j
 * with the fixed decay table d_j, so its part folds into per-sub-step coefficients of
 * (lag - u[k]); the operator's signals fold into coefficients of their phasors (SINES).
 *   Slave: one short dependency chain per sub-step (two products, two sums) instead of
 * four sequential stage evaluations; a sub-step whose end changes the contact mode, or
 * (no-pull wall, in contact) whose wall force is negative at a stage, is redone by the
 * general path (qbsim_rk4_slave_substep, sim_rk4.c: split at the crossing, clamp at the stages).
 *   Master (no events): the composition of its n sub-step maps is one affine map of the
 * period, evaluated once per sample.  Results equal the stage-by-stage RK4 to rounding. */
typedef struct {
    double y[2];     /* th, om at the end of the step */
    double kom[4];   /* om' at the four stages */
    double st[4][2]; /* the four stage states */
} lin_eval;

static void rk4_lin_eval(double a, double b, double h, const double in[5], lin_eval *o)
{
    const double th = in[0], om = in[1], u0 = in[2], uh = in[3], u1 = in[4];
    const double k1t = om, k1o = (a * th + b * om) + u0;
    const double y2t = th + 0.5 * h * k1t, y2o = om + 0.5 * h * k1o;
    const double k2t = y2o, k2o = (a * y2t + b * y2o) + uh;
    const double y3t = th + 0.5 * h * k2t, y3o = om + 0.5 * h * k2o;
    const double k3t = y3o, k3o = (a * y3t + b * y3o) + uh;
    const double y4t = th + h * k3t, y4o = om + h * k3o;
    const double k4t = y4o, k4o = (a * y4t + b * y4o) + u1;
    const double c = h / 6.0;
    o->y[0] = th + c * (k1t + 2.0 * (k2t + k3t) + k4t);
    o->y[1] = om + c * (k1o + 2.0 * (k2o + k3o) + k4o);
    o->kom[0] = k1o;
    o->kom[1] = k2o;
    o->kom[2] = k3o;
    o->kom[3] = k4o;
    o->st[0][0] = th;
    o->st[0][1] = om;
    o->st[1][0] = y2t;
    o->st[1][1] = y2o;
    o->st[2][0] = y3t;
    o->st[2][1] = y3o;
    o->st[3][0] = y4t;
    o->st[3][1] = y4o;
}

/* One RK4 step as an affine map: out_o = p[o] . (th, om) + q[o] . (u0, uh, u1) + c[o] for
 * o = th, om, a_f increment (without the W0 a_f term); f_*: the wall force ke th + de om -
 * ke wall at the four stages, the same way. */
typedef struct {
    double p[3][2], q[3][3], c[3];
    double f_y[4][2], f_u[4][3], f_c[4];
} lin_raw;

/* For A = [[0, 1], [a, b]], sub-step h, the constant input u_c added at every stage. */
static void lin_raw_build(lin_raw *m, double a, double b, double h, double u_c, double acc_k,
                          const double W[4], double ke, double de, double wall)
{
    int j, k;
    lin_eval o;
    for (j = 0; j <= 5; ++j) { /* j < 5: unit input j; j = 5: the constant input alone */
        double in[5] = {0.0, 0.0, 0.0, 0.0, 0.0}, out[3];
        if (j < 5)
            in[j] = 1.0;
        else
            in[2] = in[3] = in[4] = u_c;
        rk4_lin_eval(a, b, h, in, &o);
        out[0] = o.y[0];
        out[1] = o.y[1];
        out[2] = acc_k * (W[1] * o.kom[0] + W[2] * (0.5 * (o.kom[1] + o.kom[2])) + W[3] * o.kom[3]);
        for (k = 0; k < 3; ++k) {
            if (j < 2)
                m->p[k][j] = out[k];
            else if (j < 5)
                m->q[k][j - 2] = out[k];
            else
                m->c[k] = out[k];
        }
        for (k = 0; k < 4; ++k) {
            const double f = ke * o.st[k][0] + de * o.st[k][1];
            if (j < 2)
                m->f_y[k][j] = f;
            else if (j < 5)
                m->f_u[k][j - 2] = f;
            else
                m->f_c[k] = f - ke * wall;
        }
    }
}

/* ------------------------------------------- fast-path eligibility: one allowlist ---- */

/* How a model behaves between events, as the affine maps need it:
 *   LIN_AFFINE     affine in the state (a constant-coefficient linear law plus inputs);
 *   LIN_PIECEWISE  affine in each of a few regions with known bounds (the maps of each
 *                  region, a sub-step split where the region changes: sim_pwl.c);
 *   LIN_SATURATED  affine only where it is saturated (tanh = +-1 exactly: sim_linear.c);
 *   LIN_NO         none of these: never on the maps.
 * Every model is asked by a switch over its kinds that lists the kinds the maps were built
 * for; any other kind (a model added later, a value not known here) answers LIN_NO, so a
 * new nonlinear element runs the general path until it is listed on purpose. */
typedef enum { LIN_NO = 0, LIN_AFFINE, LIN_PIECEWISE, LIN_SATURATED } lin_class;

/* Coulomb friction of rotor r (rotor.h). */
static lin_class friction_linearity(const qb_rotor_params *r)
{
    if (r->coulomb == 0.0) /* no friction term at all, whatever its model */
        return LIN_AFFINE;
    switch (r->friction_model) {
    case QB_FRICTION_LINEAR_SATURATED:
        return LIN_PIECEWISE;
    case QB_FRICTION_TANH:
        return LIN_SATURATED;
    default:
        return LIN_NO;
    }
}

/* The environment on the slave (environment.h), in a contact mode held by the integrator;
 * ke, de: its force's coefficients f = ke (th - th_w) + de om on the maps (0 for none).
 * Kelvin-Voigt's no-pull clamp is checked at the stages of every contact sub-step
 * (lin_pulls), so the clamped force never runs on the maps. */
static lin_class environment_linearity(const qb_env_params *e, double *ke, double *de)
{
    *ke = *de = 0.0;
    switch (e->type) {
    case QB_ENV_NONE:
        return LIN_AFFINE;
    case QB_ENV_KELVIN_VOIGT:
        *ke = e->stiffness;
        *de = e->damping;
        return LIN_AFFINE;
    default: /* Hunt-Crossley (delta^n), and any kind not listed here */
        return LIN_NO;
    }
}

/* A prescribed operator signal (signal.h): an input of the maps (a function of t only). */
static lin_class signal_linearity(const qb_signal_params *g)
{
    switch (g->type) {
    case QB_SIGNAL_ZERO:
    case QB_SIGNAL_SINES:
    case QB_SIGNAL_PRESS:
    case QB_SIGNAL_SERIES:
        return LIN_AFFINE;
    default:
        return LIN_NO;
    }
}

/* The operator on the master (operator.h): its impedance F = Kh (th_int - th) + Dh (c th_int'
 * - om) + tau_h is affine in (th, om) with the signals as inputs, and its inertia joins J. */
static lin_class operator_linearity(const qb_operator_params *op)
{
    return signal_linearity(&op->motion) == LIN_AFFINE && signal_linearity(&op->torque) == LIN_AFFINE
               ? LIN_AFFINE
               : LIN_NO;
}

/* The accelerometer's filter input (sensors.h): (r / g0) th'' is linear, the gravity term
 * cos(th + phi0) is not. */
static lin_class accelerometer_linearity(const qb_accel_params *a)
{
    return a->gravity ? LIN_NO : LIN_AFFINE;
}

/* Side i's plant: the maps are built for the rigid rotor of rotor[i] (a plant block of its
 * own, plant[i].n > 0, is any device and runs on the adaptive integrator only). */
static lin_class plant_linearity(const qb_sim_params *p, int side)
{
    return p->plant[side].n == 0 ? LIN_AFFINE : LIN_NO;
}

qbsim_fast qbsim_fast_mode(const qb_sim_params *p, unsigned flags)
{
    lin_class fr[2];
    double ke, de;
    int i, piecewise = 0, saturated = 0;
    if (p->integrator != QB_INTEGRATOR_RK4 || (flags & QBSIM_RUN_FORCE_GENERAL))
        return QBSIM_FAST_NONE;
    if (environment_linearity(&p->env, &ke, &de) != LIN_AFFINE || operator_linearity(&p->op) != LIN_AFFINE ||
        accelerometer_linearity(&p->accel) != LIN_AFFINE)
        return QBSIM_FAST_NONE;
    for (i = 0; i < 2; ++i) {
        if (plant_linearity(p, i) != LIN_AFFINE)
            return QBSIM_FAST_NONE;
        fr[i] = friction_linearity(&p->rotor[i]);
        if (fr[i] == LIN_NO)
            return QBSIM_FAST_NONE;
        piecewise |= fr[i] == LIN_PIECEWISE;
        saturated |= fr[i] == LIN_SATURATED;
    }
    if (!piecewise && !saturated)
        return QBSIM_FAST_LINEAR;
    if (!saturated) /* each side piecewise linear or without friction */
        return QBSIM_FAST_LINEAR_SATURATED;
    if (!piecewise) /* each side tanh or without friction */
        return QBSIM_FAST_SATURATED_TANH;
    return QBSIM_FAST_NONE; /* tanh beside the saturated-linear model: no path has both */
}

/* The slave's sub-step map of one mode with the drive folded in (tab: 6 per sub-step). */
static void slave_fold(const qb_sim *s, qb_sim_linstep *L, double *tab, const lin_raw *r)
{
    const double ij = s->inv_J[S];
    int i, k;
    L->p_th[0] = r->p[0][0];
    L->p_th[1] = r->p[0][1];
    L->p_om[0] = r->p[1][0];
    L->p_om[1] = r->p[1][1];
    L->p_af[0] = r->p[2][0];
    L->p_af[1] = r->p[2][1];
    L->a_th = ij * ((r->q[0][0] + r->q[0][1]) + r->q[0][2]);
    L->a_om = ij * ((r->q[1][0] + r->q[1][1]) + r->q[1][2]);
    L->a_af = ij * ((r->q[2][0] + r->q[2][1]) + r->q[2][2]);
    L->c_th = r->c[0];
    L->c_om = r->c[1];
    L->c_af = r->c[2];
    for (k = 0; k < 3; ++k) {
        L->f_y[k][0] = r->f_y[k + 1][0];
        L->f_y[k][1] = r->f_y[k + 1][1];
        L->f_a[k] = ij * ((r->f_u[k + 1][0] + r->f_u[k + 1][1]) + r->f_u[k + 1][2]);
        L->f_c[k] = r->f_c[k + 1];
    }
    for (i = 0; i < s->n_sub; ++i) {
        const double *d = s->decay + 2 * i;
        for (k = 0; k < 3; ++k)
            tab[6 * i + k] = ij * ((r->q[k][0] * d[0] + r->q[k][1] * d[1]) + r->q[k][2] * d[2]);
        for (k = 0; k < 3; ++k)
            tab[6 * i + 3 + k] =
                ij * ((r->f_u[k + 1][0] * d[0] + r->f_u[k + 1][1] * d[1]) + r->f_u[k + 1][2] * d[2]);
    }
    L->b = tab;
    { /* the no-pull pre-test's constants (sim_pwl.c) */
        double ke, de;
        (void)environment_linearity(&s->p->env, &ke, &de);
        L->pull_a = L->pull_b = 0.0;
        for (k = 0; k < 3; ++k) {
            const double da = fabs(L->f_y[k][0] - ke), db = fabs(L->f_y[k][1] - de);
            L->pull_a = da > L->pull_a ? da : L->pull_a;
            L->pull_b = db > L->pull_b ? db : L->pull_b;
            L->pull_t[k] = 0.0;
            for (i = 0; i < s->n_sub; ++i) {
                const double t = fabs(tab[6 * i + 3 + k]);
                L->pull_t[k] = t > L->pull_t[k] ? t : L->pull_t[k];
            }
        }
    }
}

/* The master's period map: the n sub-step maps composed (backwards, so O(n)). */
static void master_fold(qb_sim *s, const lin_raw *r)
{
    const qb_sim_params *p = s->p;
    qb_sim_linperiod *L = &s->lin_m;
    const int n = s->n_sub, ng = s->n_grid;
    const double W0 = s->acc_weights[0], ij = s->inv_J[M];
    const double Kh = p->op.stiffness, Dhc = p->op.damping * p->op.damping_intended;
    const double Pz[3][3] = {{r->p[0][0], r->p[0][1], 0.0}, {r->p[1][0], r->p[1][1], 0.0},
                             {r->p[2][0], r->p[2][1], W0}};
    double Mx[3][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}, e0 = 0.0;
    int i, j, k, o, l, g;
    double *G = L->G;
    for (j = 0; j < 3 * ng; ++j)
        G[j] = 0.0;
    for (i = n - 1; i >= 0; --i) { /* Mx = the map from the end of sub-step i to the period's */
        double T[3][3];
        for (k = 0; k < 3; ++k)
            for (o = 0; o < 3; ++o)
                G[o * ng + 2 * i + k] +=
                    (Mx[o][0] * r->q[0][k] + Mx[o][1] * r->q[1][k]) + Mx[o][2] * r->q[2][k];
        for (o = 0; o < 3; ++o)
            for (l = 0; l < 3; ++l)
                T[o][l] = (Mx[o][0] * Pz[0][l] + Mx[o][1] * Pz[1][l]) + Mx[o][2] * Pz[2][l];
        for (o = 0; o < 3; ++o)
            for (l = 0; l < 3; ++l)
                Mx[o][l] = T[o][l];
    }
    if (p->op.motion.type == QB_SIGNAL_SINES)
        e0 += Kh * p->op.motion.offset;
    if (p->op.torque.type == QB_SIGNAL_SINES)
        e0 += p->op.torque.offset;
    for (o = 0; o < 3; ++o) {
        double ga = 0.0, gb = 0.0;
        for (l = 0; l < 3; ++l)
            L->P[o][l] = Mx[o][l];
        for (j = 0; j < ng; ++j) {
            G[o * ng + j] *= ij;
            ga += G[o * ng + j];
            gb += G[o * ng + j] * s->decay[j];
        }
        for (k = 0; k < QB_SIM_POLY_LEN; ++k) { /* moments for a polynomial input (sim_grid.c) */
            double m = 0.0;
            for (j = 0; j < ng; ++j)
                m += G[o * ng + j] * pow((double)j / (double)(ng - 1), (double)k);
            L->mom[o][k] = m;
        }
        L->ga[o] = ga;
        L->gb[o] = gb;
        L->gc[o] = e0 * ga;
        L->x[o] = 0.0;
        for (g = 0; g < 2; ++g) { /* phasor coefficients of the motion (0) and torque (1) sines */
            const qb_signal *sig = g == 0 ? &s->motion : &s->torque;
            const double kx = g == 0 ? Kh : 1.0, kd = g == 0 ? Dhc : 0.0;
            const int ns = sig->p->type == QB_SIGNAL_SINES ? sig->p->n_sines : 0;
            for (i = 0; i < ns; ++i) {
                const double w = sig->p->omega[i];
                double gc = 0.0, gs = 0.0;
                for (j = 0; j < ng; ++j) {
                    gc += G[o * ng + j] * sig->cos_tab[i * ng + j];
                    gs += G[o * ng + j] * sig->sin_tab[i * ng + j];
                }
                L->fold_s[g][o][i] = kx * gc - kd * w * gs;
                L->fold_c[g][o][i] = kx * gs + kd * w * gc;
            }
        }
    }
}

/* The master's sub-step map (QBSIM_FAST_LINEAR_SATURATED) from its raw map: rows th, om,
 * a_f increment. */
static void master_sub_store(qb_sim *s, int band, const lin_raw *r)
{
    int o, k;
    for (o = 0; o < 3; ++o) {
        s->lin_msub[band][o][0] = r->p[o][0];
        s->lin_msub[band][o][1] = r->p[o][1];
        for (k = 0; k < 3; ++k)
            s->lin_msub[band][o][2 + k] = s->inv_J[M] * r->q[o][k];
    }
}

void qbsim_fast_init(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    const qb_env_params *e = &p->env;
    const double h = s->h, Jm = s->J_eff[M], Js = s->J_eff[S];
    double ke, de;
    lin_raw r;
    int i;
    (void)environment_linearity(e, &ke, &de); /* the wall's map coefficients */
    s->fast = qbsim_fast_mode(p, s->run_flags);
    for (i = 0; i < 2; ++i) {
        s->fric_thr[i] = -HUGE_VAL; /* no friction on this side: always "saturated" */
        s->n_general[i] = 0;
    }
    s->fric_iden[0] = s->fric_iden[1] = s->fric_iden[2] = 0.0;
    s->op_var = 0.0;
    if (s->fast == QBSIM_FAST_NONE)
        return;
    if (s->fast == QBSIM_FAST_LINEAR_SATURATED) {
        /* saturated-linear friction (sim_pwl.c): linear in every region */
        const double ts = p->ts, kh = p->op.stiffness, dh = p->op.damping;
        const double den = Jm - kh * ts * ts - (s->B[M] + dh) * ts;
        if (s->fric_lin[M])
            s->fric_thr[M] = (1.0 + 1e-9) * p->rotor[M].coulomb_velocity;
        s->fric_iden[0] = den > 0.0 ? 1.0 / den : 0.0;
    } else if (s->fast == QBSIM_FAST_SATURATED_TANH) {
        /* linear but for the Coulomb term: the friction fast path (qbsim_integrate_rk4_fric) */
        const double ts = p->ts, kh = p->op.stiffness, dh = p->op.damping;
        const double den[3] = {Jm - kh * ts * ts - (s->B[M] + dh) * ts, Js - s->B[S] * h,
                               Js - ke * h * h - (s->B[S] + de) * h};
        for (i = 0; i < 2; ++i)
            if (s->tau_c[i] > 0.0)
                s->fric_thr[i] = FRIC_SAT * p->rotor[i].coulomb_velocity;
        for (i = 0; i < 3; ++i) /* 0: no bound, that map is never taken with friction */
            s->fric_iden[i] = den[i] > 0.0 ? 1.0 / den[i] : 0.0;
    }
    lin_raw_build(&r, -p->op.stiffness / Jm, -(s->B[M] + p->op.damping) / Jm, h, 0.0, s->acc_k,
                  s->acc_weights, 0.0, 0.0, 0.0);
    master_fold(s, &r);
    if (s->fast == QBSIM_FAST_LINEAR_SATURATED) { /* the master's sub-step maps */
        const double cb = s->fric_lin[M] ? s->tau_c[M] * s->inv_vc[M] : 0.0;
        master_sub_store(s, 0, &r);
        lin_raw_build(&r, -p->op.stiffness / Jm, -((s->B[M] + p->op.damping) + cb) / Jm, h, 0.0,
                      s->acc_k, s->acc_weights, 0.0, 0.0, 0.0);
        master_sub_store(s, 1, &r);
        qbsim_pwl_master_band_init(s);
    }
    lin_raw_build(&r, 0.0, -s->B[S] / Js, h, 0.0, s->acc_k, s->acc_weights, 0.0, 0.0, 0.0);
    slave_fold(s, &s->lin_free, s->lin_tab, &r);
    lin_raw_build(&r, -ke / Js, -(s->B[S] + de) / Js, h, ke * e->position / Js, s->acc_k,
                  s->acc_weights, ke, de, e->position);
    slave_fold(s, &s->lin_contact, s->lin_tab + 6 * s->n_sub, &r);
    if (s->fast == QBSIM_FAST_LINEAR_SATURATED) { /* slave band maps: B + tau_c / v_c */
        const double cb = s->fric_lin[S] ? s->tau_c[S] * s->inv_vc[S] : 0.0;
        lin_raw_build(&r, 0.0, -(s->B[S] + cb) / Js, h, 0.0, s->acc_k, s->acc_weights, 0.0, 0.0, 0.0);
        slave_fold(s, &s->lin_free_band, s->lin_tab + 12 * s->n_sub, &r);
        lin_raw_build(&r, -ke / Js, -((s->B[S] + de) + cb) / Js, h, ke * e->position / Js, s->acc_k,
                      s->acc_weights, ke, de, e->position);
        slave_fold(s, &s->lin_contact_band, s->lin_tab + 18 * s->n_sub, &r);
    }
}

/* (qbsim_operator_signals, the operator's signals on the grid: sim_grid.c) */

/* ------------------------------------------- the affine maps, applied (both paths) ---- */

/* (lin_consts, lin_step, lin_pulls, master_period: sim_internal.h, shared with sim_pwl.c) */

/* The general RK4 sub-step i of the slave from z (kept out of line: the fast loop below
 * stays free of calls, so its state lives in registers). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static void slave_general_substep(const qb_sim *s, double *th, double *om, double *af, int i)
{
    const st2 y0 = {*th, *om};
    const st2 y1 = qbsim_rk4_slave_substep(s, y0, af, i);
    *th = y1.th;
    *om = y1.om;
}

/* RK4 over the period on the fast path (see above). */
void qbsim_integrate_rk4_fast(qb_sim *s)
{
    const qb_sim_linperiod *Lm = &s->lin_m;
    const qb_sim_linstep *Lf = &s->lin_free, *Lc = &s->lin_contact;
    const double wall = s->wall, W0 = s->acc_weights[0];
    const int n = s->n_sub, no_pull = s->p->env.no_pull;
    const double ke = s->p->env.stiffness, de = s->p->env.damping;
    const double am = s->act[M].u, bm = s->act[M].lag - am;
    const double as = s->act[S].u, bs = s->act[S].lag - as;
    /* per-period constants of the slave's maps: a u[k] + c */
    double Af[3], Ac[3], Fc[3];
    double th = s->th[S], om = s->om[S], af = s->af[S];
    int i;
    double zm[3];
    lin_consts(Lf, as, Af);
    lin_consts(Lc, as, Ac);
    lin_force_consts(Lc, as, Fc);
    master_period(Lm, s->th[M], s->om[M], s->af[M], am, bm, zm);
    i = 0;
    while (i < n) {
        for (; i < n; ++i) {
            double th1, om1, af1;
            if (th > wall) {
                const double *t = Lc->b + 6 * i;
                lin_step(Lc, Ac, t, bs, W0, th, om, af, &th1, &om1, &af1);
                if (!(th1 > wall))
                    break;
                if (no_pull && lin_pulls(Lc, Fc, t, bs, th, om, ke * (th - wall) + de * om))
                    break;
            } else {
                lin_step(Lf, Af, Lf->b + 6 * i, bs, W0, th, om, af, &th1, &om1, &af1);
                if (th1 > wall)
                    break;
            }
            th = th1;
            om = om1;
            af = af1;
        }
        if (i < n) { /* the sub-step the affine map may not take */
            slave_general_substep(s, &th, &om, &af, i);
            s->n_general[S] += 1;
            ++i;
        }
    }
    s->th[M] = zm[0];
    s->om[M] = zm[1];
    s->af[M] = zm[2];
    s->th[S] = th;
    s->om[S] = om;
    s->af[S] = af;
}

/* RK4 over the period with Coulomb friction (QBSIM_FAST_SATURATED_TANH).  In IEEE double
 * tanh(x) is exactly +-1 for |x| >= 19.0616 (glibc 2.36; checked by a test), so while |om| / v_c >= FRIC_SAT
 * (25, a margin) at every RK4 stage the friction term is the constant -tau_c sigma and the
 * affine maps of the linear fast path apply, with -tau_c sigma added to the held command
 * u[k] (it enters every stage like u[k]).  The stages are not formed, so their velocities
 * are bounded: over an interval of length T from (th0, om0), with the drive torque within
 * |lag - u| of its start value, the operator input e within op_var, and the reaction
 * Lipschitz in (th, om) with constants (L_th, L_om), every RK4 stage derivative |k| (by
 * induction over the stages, each stage state being the start plus at most T times earlier
 * stage derivatives) is at most
 *     A = (|num0| + |lag - u| + op_var + L_th T |om0|) / (J - L_th T^2 - (B + L_om) T),
 * num0 the torque at the start, so every stage velocity is within T A of om0.  The master
 * (T = Ts, no events, L = (Kh, Dh)) is checked once per period, the slave (T = h, the wall's
 * (Ke, De) in contact) per sub-step; where the check fails that side takes the stage-by-stage
 * path (master: the whole period, its sub-steps inside the slave's loop so that the two
 * dependency chains overlap; slave: that sub-step).  The comparison fails on NaN. */
void qbsim_integrate_rk4_fric(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    const qb_sim_linperiod *Lm = &s->lin_m;
    const qb_sim_linstep *Lf = &s->lin_free, *Lc = &s->lin_contact;
    const double wall = s->wall, W0 = s->acc_weights[0], h = s->h, ts = p->ts;
    const int n = s->n_sub, no_pull = p->env.no_pull;
    const double ke = p->env.stiffness, de = p->env.damping;
    const double am = s->act[M].u, bm = s->act[M].lag - am;
    const double as = s->act[S].u, bs = s->act[S].lag - as, abs_bs = fabs(bs);
    const double tcs = s->tau_c[S], Bs = s->B[S], thr_s = s->fric_thr[S];
    const double iden_f = s->fric_iden[1], iden_c = s->fric_iden[2];
    double Af[2][3], Ac[2][3], Fc[2][3];
    double th = s->th[S], om = s->om[S], af = s->af[S];
    st2 ym = {s->th[M], s->om[M]};
    double afm_g = s->af[M];
    int i, g, master_general = 0;
    /* the slave's per-period constants for sigma = -1 (0) and +1 (1): a (u[k] - tau_c sigma) + c */
    for (g = 0; g < 2; ++g) {
        const double ue = as - tcs * (g ? 1.0 : -1.0);
        lin_consts(Lf, ue, Af[g]);
        lin_consts(Lc, ue, Ac[g]);
        lin_force_consts(Lc, ue, Fc[g]);
    }
    { /* master: one bound for the period */
        const double thm = s->th[M], omm = s->om[M], afm = s->af[M];
        const double sg = omm > 0.0 ? 1.0 : -1.0, tcm = s->tau_c[M];
        const double F = qb_operator_torque(&p->op, thm, omm, s->thi[0], s->thid[0], s->tauh[0]);
        const double num = (((am + bm * s->decay[0]) + F) - s->B[M] * omm) - tcm * sg;
        const double A = (((fabs(num) + fabs(bm)) + s->op_var) + p->op.stiffness * ts * fabs(omm)) *
                         s->fric_iden[0];
        if (tcm == 0.0 || (s->fric_iden[0] > 0.0 && sg * omm >= s->fric_thr[M] + ts * A)) {
            const double ue = am - tcm * sg; /* the friction joins the held command */
            double zm[3];
            master_period(Lm, thm, omm, afm, ue, bm, zm);
            s->th[M] = zm[0];
            s->om[M] = zm[1];
            s->af[M] = zm[2];
        } else {
            master_general = 1;
            s->n_general[M] += n;
            qbsim_operator_grid(s);
        }
    }
    for (i = 0; i < n; ++i) {
        const int sgi = om > 0.0;
        const double sg = sgi ? 1.0 : -1.0;
        double th1, om1, af1;
        if (master_general) { /* in the slave's loop: the two dependency chains overlap */
            ym = rk4_master_substep(s, ym, &afm_g, i);
        }
        if (th > wall) {
            const double *t = Lc->b + 6 * i;
            const double f0 = ke * (th - wall) + de * om;
            const double num = (((as + bs * s->decay[2 * i]) - f0) - Bs * om) - tcs * sg;
            const double A = ((fabs(num) + abs_bs) + ke * h * fabs(om)) * iden_c;
            if (!(tcs == 0.0 || (iden_c > 0.0 && sg * om >= thr_s + h * A)))
                goto general;
            lin_step(Lc, Ac[sgi], t, bs, W0, th, om, af, &th1, &om1, &af1);
            if (!(th1 > wall))
                goto general;
            if (no_pull && lin_pulls(Lc, Fc[sgi], t, bs, th, om, f0))
                goto general;
        } else {
            const double *t = Lf->b + 6 * i;
            const double num = ((as + bs * s->decay[2 * i]) - Bs * om) - tcs * sg;
            const double A = (fabs(num) + abs_bs) * iden_f;
            if (!(tcs == 0.0 || (iden_f > 0.0 && sg * om >= thr_s + h * A)))
                goto general;
            lin_step(Lf, Af[sgi], t, bs, W0, th, om, af, &th1, &om1, &af1);
            if (th1 > wall)
                goto general;
        }
        th = th1;
        om = om1;
        af = af1;
        continue;
    general: /* the sub-step the affine map may not take */
        slave_general_substep(s, &th, &om, &af, i);
        s->n_general[S] += 1;
    }
    if (master_general) {
        s->th[M] = ym.th;
        s->om[M] = ym.om;
        s->af[M] = afm_g;
    }
    s->th[S] = th;
    s->om[S] = om;
    s->af[S] = af;
}
