/* The reference integrator (docs/sim.md "Integrators", integrator = QB_INTEGRATOR_ADAPTIVE):
 * Dormand-Prince 5(4) with error control and its quartic dense output, over the plant
 * blocks of both sides (plant.h), with every non-smooth point located as an event:
 *   - the wall crossing th_contact = th_w (the Kelvin-Voigt force jumps by De om there);
 *   - the no-pull force zero (f = 0 inside the contact, where max(f, 0) has its kink);
 *   - the saturated-linear friction's region changes |v| = v_c;
 *   - the ZOH sample instants: every period [t_k, t_k+1] ends a step (the command jumps);
 *   - the operator's input's non-smooth points inside a period (the press cycle's segment
 *     joins, a CSV torque's samples: qb_signal_next_kink): known in advance, so they are
 *     step ends, like the sample instants (no root finding), counted with the events.
 * The two sides are independent inside a period (they are coupled only through the sampled
 * controller), so each side is integrated on its own with its own step size.  Inside a step
 * every mode (contact, clamp, friction region) is held, so the right-hand side is smooth
 * (each held law is continued past its bound); a step whose end has another natural mode
 * is cut at the first event, located on the dense output, and retaken to that point, where
 * the mode flips.  The state is the plant's x and the accelerometer filter a_f (the filter
 * does not act back; it is integrated with the rest so that its input is exact at every
 * stage).  Error per component: |e_i| <= atol + rtol max(|y0_i|, |y1_i|), max norm.
 * Nothing allocates: the stages live on the stack (at most 7 x 13 doubles). */
#include "sim_internal.h"

#include <string.h>

#define NX (QB_PLANT_MAX_STATES + 1)
/* Events per side and period beyond which modes follow the state unlocated (a grazing
 * contact that would otherwise flip back and forth at one point). */
#define MAX_EVENTS 64
/* Points of each accepted step (fractions q / N_SUB_CHECK of the dense output) where the
 * modes are checked for an event. */
#define N_SUB_CHECK 4
enum { MODE_CONTACT = 0, MODE_CLAMP = 1, MODE_REGION = 2, N_MODES = 3 };

/* Dormand-Prince 5(4) (Dormand & Prince 1980), FSAL; dense output of Shampine (1986) with
 * the coefficients SciPy's RK45 uses. */
static const double DP_C[7] = {0.0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1.0, 1.0};
static const double DP_A[7][6] = {
    {0, 0, 0, 0, 0, 0},
    {1.0 / 5, 0, 0, 0, 0, 0},
    {3.0 / 40, 9.0 / 40, 0, 0, 0, 0},
    {44.0 / 45, -56.0 / 15, 32.0 / 9, 0, 0, 0},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729, 0, 0},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656, 0},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84}};
static const double DP_E[7] = {-71.0 / 57600, 0, 71.0 / 16695, -71.0 / 1920, 17253.0 / 339200,
                               -22.0 / 525, 1.0 / 40};
static const double DP_P[7][4] = {
    {1, -8048581381.0 / 2820520608, 8663915743.0 / 2820520608, -12715105075.0 / 11282082432},
    {0, 0, 0, 0},
    {0, 131558114200.0 / 32700410799, -68118460800.0 / 10900136933, 87487479700.0 / 32700410799},
    {0, -1754552775.0 / 470086768, 14199869525.0 / 1410260304, -10690763975.0 / 1880347072},
    {0, 127303824393.0 / 49829197408, -318862633887.0 / 49829197408, 701980252875.0 / 199316789632},
    {0, -282668133.0 / 205662961, 2019193451.0 / 616988883, -1453857185.0 / 822651844},
    {0, 40617522.0 / 29380423, -110615467.0 / 29380423, 69997945.0 / 29380423}};

/* The wall force law without the no-pull clamp (the clamp is a held mode here). */
static double env_force(const qb_env_params *e, double th, double om)
{
    const double d = th - e->position;
    if (e->type == QB_ENV_HUNT_CROSSLEY)
        return pow(d > 0.0 ? d : 0.0, e->exponent) * (e->stiffness + e->damping * om);
    return e->stiffness * d + e->damping * om;
}

/* The no-pull event function: its sign is the sign of the force in contact (Hunt-Crossley:
 * of Ke + De om, since delta^n > 0 there). */
static double clamp_g(const qb_env_params *e, double th, double om)
{
    if (e->type == QB_ENV_HUNT_CROSSLEY)
        return e->stiffness + e->damping * om;
    return e->stiffness * (th - e->position) + e->damping * om;
}

/* The master's tau_ext from the operator's signals th_int [rad], th_int' [rad/s], tau_h [N m]. */
static double operator_ext(const qb_sim *s, const double *x, double tau_net, double thi, double thid, double tauh)
{
    const qb_plant *b = &s->plant[M];
    const double thc = qb_plant_output(b, x, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0);
    const double omc = qb_plant_output(b, x, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0);
    return qb_plant_contact_torque(b, x, tau_net, qb_operator_torque(&s->p->op, thc, omc, thi, thid, tauh));
}

/* tau_ext of side `side` at time t (from t_k) with the modes held, given tau_net. */
static double ext_torque(qb_sim *s, int side, const int *mode, double t, const double *x, double tau_net)
{
    const qb_plant *b = &s->plant[side];
    if (side == S && (!mode[MODE_CONTACT] || mode[MODE_CLAMP])) /* off the wall, or clamped */
        return 0.0;
    if (side == M) {
        const double tk = (double)s->k * s->p->ts;
        double thi = 0.0, thid = 0.0, tauh = 0.0, unused;
        if (s->p->op.motion.type != QB_SIGNAL_ZERO)
            qb_signal_eval(&s->motion, tk + t, &thi, &thid);
        if (s->p->op.torque.type != QB_SIGNAL_ZERO)
            qb_signal_eval(&s->torque, tk + t, &tauh, &unused);
        return operator_ext(s, x, tau_net, thi, thid, tauh);
    }
    return -env_force(&s->p->env, qb_plant_output(b, x, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0),
                      qb_plant_output(b, x, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0));
}

/* d/dt [x, a_f] of one side at time t (from t_k), modes held. */
static void side_rhs(qb_sim *s, int side, const int *mode, double t, const double *X, double *dX)
{
    const qb_plant *b = &s->plant[side];
    const int n = b->n;
    const double tau = qb_actuator_output(&s->act[side], qb_actuator_decay(&s->p->actuator, t));
    const double tau_net = tau - qb_plant_friction(b, X, mode[MODE_REGION]);
    const double tau_ext = ext_torque(s, side, mode, t, X, tau_net);
    const double acc = qb_plant_output(b, X, QB_PLANT_OUT_ACC, tau_net, tau_ext);
    const double th = s->grav != 0.0 ? qb_plant_output(b, X, QB_PLANT_OUT_TH_ENC, 0.0, 0.0) : 0.0;
    qb_plant_deriv(b, X, tau_net, tau_ext, dX);
    dX[n] = s->acc_w * (qb_accel_true_g(s->acc_k, s->grav, s->phi0, acc, th) - X[n]);
}

/* The modes the state X itself has (the held ones where a mode is undefined). */
static void natural_modes(const qb_sim *s, int side, const int *held, const double *X, int *nat)
{
    const qb_plant *b = &s->plant[side];
    const qb_env_params *e = &s->p->env;
    nat[MODE_CONTACT] = held[MODE_CONTACT];
    nat[MODE_CLAMP] = held[MODE_CLAMP];
    if (side == S && e->type != QB_ENV_NONE) {
        const double thc = qb_plant_output(b, X, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0);
        nat[MODE_CONTACT] = thc > s->wall;
        if (e->no_pull && held[MODE_CONTACT] && nat[MODE_CONTACT])
            nat[MODE_CLAMP] = clamp_g(e, thc, qb_plant_output(b, X, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0)) < 0.0;
    }
    nat[MODE_REGION] = qb_plant_friction_region(b, X);
}

/* The event function of mode m going from held value hv to nv: < 0 before, >= 0 after. */
static double event_phi(const qb_sim *s, int side, int m, int hv, int nv, const double *X)
{
    const qb_plant *b = &s->plant[side];
    if (m == MODE_CONTACT)
        return (nv ? 1.0 : -1.0) * (qb_plant_output(b, X, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0) - s->wall);
    if (m == MODE_CLAMP) {
        const double g = clamp_g(&s->p->env, qb_plant_output(b, X, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0),
                                 qb_plant_output(b, X, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0));
        return nv ? -g : g;
    } else {
        const double v = X[b->p->friction_row], vc = b->p->coulomb_velocity;
        if (nv > hv)
            return v - (hv == -1 ? -vc : vc);
        return (hv == 1 ? vc : -vc) - v;
    }
}

/* One Dormand-Prince step of length h from (t, X) with K[0] = f(t, X): K[1..6], the
 * 5th-order result Y, and the error norm (returned). */
static double dp_step(qb_sim *s, int side, const int *mode, double t, double h, const double *X,
                      double K[7][NX], double *Y)
{
    const int N = s->plant[side].n + 1;
    const double rtol = s->p->rtol, atol = s->p->atol;
    double Z[NX], err = 0.0;
    int st, j, i;
    for (st = 1; st < 7; ++st) {
        for (i = 0; i < N; ++i) {
            double acc = 0.0;
            for (j = 0; j < st; ++j)
                acc += DP_A[st][j] * K[j][i];
            Z[i] = X[i] + h * acc;
        }
        side_rhs(s, side, mode, t + DP_C[st] * h, Z, K[st]);
    }
    for (i = 0; i < N; ++i) { /* stage 7 was evaluated at the result (FSAL): Z = Y */
        double e = 0.0, sc;
        Y[i] = Z[i];
        for (j = 0; j < 7; ++j)
            e += DP_E[j] * K[j][i];
        sc = atol + rtol * fmax(fabs(X[i]), fabs(Z[i]));
        e = fabs(h * e) / sc;
        if (e > err || e != e)
            err = e != e ? HUGE_VAL : e;
    }
    return err;
}

/* The dense output's weights at fraction u: out = X + h sum_j q_j K_j. */
static void dense_weights(double u, double q[7])
{
    int j;
    for (j = 0; j < 7; ++j)
        q[j] = u * (DP_P[j][0] + u * (DP_P[j][1] + u * (DP_P[j][2] + u * DP_P[j][3])));
}

/* The dense output with the weights q (dense_weights) of the step h from X, stages K. */
static void dense_at(int N, double h, const double q[7], const double *X, double K[7][NX], double *out)
{
    int i, j;
    for (i = 0; i < N; ++i) {
        double acc = 0.0;
        for (j = 0; j < 7; ++j)
            acc += q[j] * K[j][i];
        out[i] = X[i] + h * acc;
    }
}

/* The dense output at fraction u of the step (t, h) from X with the stages K. */
static void dense(int N, double h, double u, const double *X, double K[7][NX], double *out)
{
    double q[7];
    dense_weights(u, q);
    dense_at(N, h, q, X, K, out);
}

/* 1 when a mode of this side can change: the slave with a wall (contact, clamp), a
 * saturated-linear friction (its regions).  Otherwise natural_modes always returns the
 * held modes, so the steps need no check. */
static int has_modes(const qb_sim *s, int side)
{
    const qb_plant *b = &s->plant[side];
    return (side == S && s->p->env.type != QB_ENV_NONE) ||
           (b->has_fric && b->p->friction_model == QB_FRICTION_LINEAR_SATURATED);
}

/* The first u in [a, b] where mode m's event function reaches 0 on the dense output
 * (Illinois regula falsi; phi(b) >= 0 is known: the mode differs there). */
static double locate(const qb_sim *s, int side, int m, int hv, int nv, double h, const double *X,
                     double K[7][NX], double a, double b)
{
    const int N = s->plant[side].n; /* the event functions read the plant's states only */
    double fa, fb, Z[NX];
    int it, last = 0;
    dense(N, h, a, X, K, Z);
    fa = event_phi(s, side, m, hv, nv, Z);
    if (fa >= 0.0)
        return a;
    dense(N, h, b, X, K, Z);
    fb = event_phi(s, side, m, hv, nv, Z);
    if (!(fb >= 0.0))
        return b;
    for (it = 0; it < 100 && b - a > 1e-14; ++it) {
        const double u = qbsim_illinois_point(a, b, fa, fb);
        double fu;
        dense(N, h, u, X, K, Z);
        fu = event_phi(s, side, m, hv, nv, Z);
        qbsim_illinois_update(&a, &b, &fa, &fb, &last, u, fu, fu >= 0.0);
    }
    return b;
}

/* Flip mode m at the event to its next value (the friction region by one step). */
static void flip(const qb_sim *s, int side, int *mode, int m, int nv, const double *X)
{
    if (m == MODE_CONTACT) {
        const qb_plant *b = &s->plant[side];
        mode[MODE_CONTACT] = nv;
        mode[MODE_CLAMP] = nv && s->p->env.no_pull &&
                           clamp_g(&s->p->env, qb_plant_output(b, X, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0),
                                   qb_plant_output(b, X, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0)) < 0.0;
    } else if (m == MODE_CLAMP) {
        mode[MODE_CLAMP] = nv;
    } else {
        mode[MODE_REGION] += nv > mode[MODE_REGION] ? 1 : -1;
    }
}

/* The first non-smooth point of signal g more than eps after t_k + t [s, absolute].  A CSV
 * logged at the sample rate has its kinks on the sample instants only up to its own
 * rounding (a logger's t += Ts drifts by 5.5e-10 Ts in 6500 samples, where k Ts does not),
 * so a join that rounding puts just after t_k is skipped here rather than taken as a
 * step of a few ulps. */
static double kink_at(const qb_signal *g, double tk, double t, double eps)
{
    double tj = qb_signal_next_kink(g, tk + t);
    while (tj - tk <= t + eps) /* at most a few: t_j strictly increase */
        tj = qb_signal_next_kink(g, tj);
    return tj; /* absolute */
}

/* The master's first input join after t_k + t + eps, absolute (HUGE_VAL: none): the first
 * non-smooth point of the signals that reach the operator's torque (the motion only
 * through Kh, Dh). */
static double join_at(const qb_sim *s, double tk, double t, double eps)
{
    const qb_operator_params *op = &s->p->op;
    double tj = HUGE_VAL;
    if (op->motion.type != QB_SIGNAL_ZERO && (op->stiffness != 0.0 || op->damping != 0.0))
        tj = fmin(tj, kink_at(&s->motion, tk, t, eps));
    if (op->torque.type != QB_SIGNAL_ZERO)
        tj = fmin(tj, kink_at(&s->torque, tk, t, eps));
    return tj;
}

/* The master's next input join after t (from t_k), or HUGE_VAL when the period has no
 * further one.  A join within 1e-9 T of t or of T is taken as passed or as the sample
 * instant (moving a kink by 1e-9 T changes the solution by about (1e-9 T)^2 times the
 * slope's jump: below rounding). */
static double next_join(qb_sim *s, int side, double t, double T)
{
    const double tk = (double)s->k * s->p->ts, eps = 1e-9 * T;
    double tj;
    if (side != M)
        return HUGE_VAL;
    tj = join_at(s, tk, t, eps) - tk;
    return tj < T - eps ? tj : HUGE_VAL;
}

static double grow(double err)
{
    if (err == 0.0)
        return 5.0;
    return fmin(5.0, fmax(0.2, 0.9 * pow(err, -0.2)));
}

/* One side over [t0, T] of the period (from t_k; the whole period: 0, Ts) from the state
 * Xio (updated), the held modes s->ode_mode and the step proposal s->ode_h: 0, or -1 when
 * the step budget ran out.  T ends the last step like the sample instant (the accelerator,
 * sim_expo.c, hands over the check intervals it cannot take). */
static int dp_span(qb_sim *s, int side, double *Xio, double t0, double T)
{
    const int N = s->plant[side].n + 1;
    const double Ts = s->p->ts, hmin = 1e-12 * Ts;
    double X[NX], Y[NX], K[7][NX], t = t0, h = s->ode_h[side];
    int *mode = s->ode_mode[side], have_k1 = 0, n_ev = 0, rejected = 0, rc = 0;
    int64_t *count = s->n_ode[side], n_steps = 0;
    double t_join = next_join(s, side, t0, T);
    /* the interior check points' dense weights, once per span */
    const int modal = has_modes(s, side);
    double qc[N_SUB_CHECK - 1][7];
    int qi;
    for (qi = 1; qi < N_SUB_CHECK; ++qi)
        dense_weights((double)qi / N_SUB_CHECK, qc[qi - 1]);
    memcpy(X, Xio, sizeof X);
    while (t < T) {
        double hh = h, err;
        int last = 0, at_join = 0, nat[N_MODES], first = -1, m;
        double u_first = 2.0;
        if (!have_k1) {
            side_rhs(s, side, mode, t, X, K[0]);
            have_k1 = 1;
        }
        if (t + hh >= T * (1.0 - 1e-12)) { /* the sample instant ends the step */
            hh = T - t;
            last = 1;
        }
        if (t_join < T && t + hh >= t_join - 1e-12 * T) { /* so does an input join */
            hh = t_join - t;
            last = 0;
            at_join = 1;
        }
        err = dp_step(s, side, mode, t, hh, X, K, Y);
        ++count[0];
        if (++n_steps > QB_ODE_MAX_STEPS) {
            rc = -1;
            break;
        }
        if (!(err < HUGE_VAL)) { /* a non-finite state: end the period, qb_sim_step reports it */
            int i, finite = 1;
            for (i = 0; i < N; ++i)
                finite &= fabs(Y[i]) <= 1e300;
            if (!finite) {
                memcpy(X, Y, sizeof(double) * (size_t)N);
                break;
            }
        }
        if (err > 1.0 && hh > hmin) {
            ++count[1];
            rejected = 1;
            h = fmax(hh * fmax(0.2, 0.9 * pow(err, -0.2)), hmin);
            continue;
        }
        if (modal)
            natural_modes(s, side, mode, Y, nat);
        else
            memcpy(nat, mode, sizeof nat);
        if (modal && n_ev < MAX_EVENTS) {
            /* the modes at the step's end and at 3 interior points of the dense output, so
             * that a crossing and its return inside one step (a short bounce) are seen */
            int q, natq[N_MODES];
            for (q = 1; q <= N_SUB_CHECK && first < 0; ++q) {
                const double ua = (double)(q - 1) / N_SUB_CHECK, ub = (double)q / N_SUB_CHECK;
                if (q < N_SUB_CHECK) {
                    double Z[NX];
                    dense_at(N - 1, hh, qc[q - 1], X, K, Z); /* the plant's states: */
                    natural_modes(s, side, mode, Z, natq);  /* all the modes read */
                } else {
                    memcpy(natq, nat, sizeof nat);
                }
                for (m = 0; m < N_MODES; ++m)
                    if (natq[m] != mode[m]) {
                        const double u = locate(s, side, m, mode[m], natq[m], hh, X, K, ua, ub);
                        if (u < u_first) {
                            u_first = u;
                            first = m;
                            nat[m] = natq[m];
                        }
                    }
            }
        }
        if (first >= 0) { /* retake the step up to the event, then flip that mode */
            double hs = u_first * hh;
            ++count[2];
            ++n_ev;
            if (hs > 0.0) {
                /* Newton on the retaken step's end: phi is affine in the state, so its rate
                 * along the flow is phi(Y + f(Y)) - phi(Y), f(Y) = K[6] (FSAL stage) */
                int it;
                for (it = 0;; ++it) {
                    double ph, dph, Z[NX], hn;
                    int i;
                    (void)dp_step(s, side, mode, t, hs, X, K, Y);
                    if (it == 3)
                        break;
                    ph = event_phi(s, side, first, mode[first], nat[first], Y);
                    for (i = 0; i < N; ++i)
                        Z[i] = Y[i] + K[6][i];
                    dph = event_phi(s, side, first, mode[first], nat[first], Z) - ph;
                    if (ph == 0.0 || !(dph != 0.0))
                        break;
                    hn = hs - ph / dph;
                    if (!(hn > 0.0 && hn <= hh) || fabs(hn - hs) <= 1e-15 * Ts)
                        break;
                    hs = hn;
                }
                memcpy(X, Y, sizeof(double) * (size_t)N);
                if (hs >= hh && (last || at_join)) /* the event is the step's end */
                    t = last ? T : t_join;
                else
                    t = t + hs;
            }
            flip(s, side, mode, first, nat[first], X);
            have_k1 = 0;
            if (t >= t_join) {
                ++count[2];
                t_join = next_join(s, side, t, T);
            }
            continue;
        }
        memcpy(X, Y, sizeof(double) * (size_t)N);
        memcpy(K[0], K[6], sizeof(double) * (size_t)N); /* FSAL */
        if (memcmp(nat, mode, sizeof nat) != 0) {        /* MAX_EVENTS reached: follow */
            memcpy(mode, nat, sizeof nat);
            have_k1 = 0;
        }
        t = last ? T : (at_join ? t_join : t + hh);
        if (at_join) {
            /* a join: the input's derivative jumps there, so the FSAL stage (evaluated at
             * the join from the step's side) is not the next step's first stage in general */
            ++count[2];
            have_k1 = 0;
            t_join = next_join(s, side, t, T);
        }
        if (!(last || at_join) || hh >= h) /* a step cut short by a step end keeps its proposal */
            h = hh * (rejected ? fmin(1.0, grow(err)) : grow(err));
        h = fmin(fmax(h, hmin), Ts);
        rejected = 0;
    }
    memcpy(Xio, X, sizeof X);
    s->ode_h[side] = h;
    return rc;
}

void qbsim_flip_mode(const qb_sim *s, int side, int *mode, int m, int nv, const double *X)
{
    flip(s, side, mode, m, nv, X);
}

int qbsim_ode_span(qb_sim *s, int side, double *X, double t0, double t1)
{
    return dp_span(s, side, X, t0, t1);
}

/* 1 when the master's input has a join inside this period (next_join(s, M, 0, Ts) <
 * HUGE_VAL), from the next join after t_k remembered across periods: it is looked up again
 * only once t_k has passed it (joins are a few per press cycle; the lookup costs two
 * phase reductions and segment searches per signal).  The same decision as next_join's:
 * the remembered join is the first one after t_k + eps as long as it lies beyond that. */
static int master_join_inside(qb_sim *s)
{
    const double T = s->p->ts, tk = (double)s->k * T, eps = 1e-9 * T;
    if (!(s->join_abs - tk > eps))
        s->join_abs = join_at(s, tk, 0.0, eps);
    return s->join_abs - tk < T - eps;
}

/* One side over the period [t_k, t_k + Ts]: 0, or -1 when the step budget ran out. */
static int side_period(qb_sim *s, int side)
{
    /* the exact accelerator (sim_expo.c): the period by its maps where the held modes are
     * linear and certified to hold, Dormand-Prince only over the check intervals where they
     * are not; it needs the operator input smooth over the period (no join) */
    if (side == S || !master_join_inside(s)) {
        const int r = qbsim_expo_period(s, side);
        if (r != 0)
            return r > 0 ? 0 : -1;
    }
    return dp_span(s, side, s->ode_x[side], 0.0, s->p->ts);
}

/* th, om, thc and af of the side from its block's state (the mirror, sim_internal.h). */
static void mirror(qb_sim *s, int side)
{
    const qb_plant *b = &s->plant[side];
    const double *x = s->ode_x[side];
    s->th[side] = qb_plant_output(b, x, QB_PLANT_OUT_TH_ENC, 0.0, 0.0);
    s->om[side] = qb_plant_output(b, x, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0);
    s->thc[side] = qb_plant_output(b, x, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0);
    s->af[side] = x[b->n];
}

int qbsim_integrate_adaptive(qb_sim *s)
{
    int side, rc = 0;
    for (side = 0; side < 2; ++side) {
        rc |= side_period(s, side);
        mirror(s, side);
    }
    return rc != 0 ? QB_ESTEPS : QB_OK;
}

void qbsim_adaptive_init(qb_sim *s)
{
    int side;
    s->join_abs = -HUGE_VAL; /* none looked up yet */
    for (side = 0; side < 2; ++side) {
        const qb_plant *b = &s->plant[side];
        int nat[N_MODES];
        const int held[N_MODES] = {0, 0, 0};
        memset(s->ode_x[side], 0, sizeof s->ode_x[side]);
        memcpy(s->ode_x[side], s->plant_par[side].x0, sizeof(double) * (size_t)b->n);
        /* the filter starts settled on gravity (at rest), as on the fixed-step paths */
        mirror(s, side);
        s->af[side] = qb_accel_true_g(s->acc_k, s->grav, s->phi0, 0.0, s->th[side]);
        s->ode_x[side][b->n] = s->af[side];
        natural_modes(s, side, held, s->ode_x[side], nat);
        s->ode_mode[side][MODE_CONTACT] = nat[MODE_CONTACT];
        s->ode_mode[side][MODE_CLAMP] = 0;
        if (nat[MODE_CONTACT]) /* starting in contact: the clamp's own state */
            natural_modes(s, side, nat, s->ode_x[side], s->ode_mode[side]);
        s->ode_mode[side][MODE_REGION] = nat[MODE_REGION];
        s->ode_h[side] = 0.1 * s->p->ts; /* the error control adapts it from the first step */
        s->n_ode[side][0] = s->n_ode[side][1] = s->n_ode[side][2] = 0;
    }
}

/* The true reaction torque of side `side` at t_k+ (the log), modes as the state has them. */
double qbsim_adaptive_reaction(qb_sim *s, int side)
{
    const qb_plant *b = &s->plant[side];
    const double *x = s->ode_x[side];
    double tau_net;
    if (side == S) /* the environment's torque on the slave, the clamp included (the mirror) */
        return s->thc[S] > s->wall ? qb_env_torque(&s->p->env, s->thc[S], s->om[S]) : 0.0;
    /* tau_reac_m = -F + Jh th'' = -tau_ext: ext_torque's at t_k, with the operator's signals
     * of grid point 0 (sample() evaluated them at t_k = k Ts, as ext_torque would) */
    /* (the net torque acts on the contact point only through a contact inertia:
     * qb_plant_contact_torque does not read it without one) */
    tau_net = b->p->contact_inertia != 0.0
                  ? qb_actuator_output(&s->act[side], s->decay[0]) - qb_plant_friction(b, x, QB_PLANT_REGION_FREE)
                  : 0.0;
    {
        const int mo = s->p->op.motion.type != QB_SIGNAL_ZERO, to = s->p->op.torque.type != QB_SIGNAL_ZERO;
        return -operator_ext(s, x, tau_net, mo ? s->thi[0] : 0.0, mo ? s->thid[0] : 0.0, to ? s->tauh[0] : 0.0);
    }
}
