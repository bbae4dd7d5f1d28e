/* The exact accelerator's maps (sim_expo.c has the model, the maps' construction and the
 * certification in its module comment; this file builds them at init): the allowlist of
 * held modes that are linear, the held-mode model as the plant block's functions evaluated
 * at unit states and inputs, the Van Loan generator of each mode and its exponential
 * (expm.c) over the period and over the check points, the event functionals' rows, the
 * spectral bound that sets the check density, and the workspace they take
 * (qbsim_expo_len).  Runs once, at init; nothing allocates. */
#include "sim_internal.h"

#include <float.h>
#include <string.h>

#define NX (QB_PLANT_MAX_STATES + 1)
#define ZMAX (NX + 3 + QBSIM_EXPO_NODES)
enum { MODE_CONTACT = 0, MODE_CLAMP = 1, MODE_REGION = 2 };

/* the interval map is the sub-interval map squared log2(NSUB) times (build_mode) */
typedef char qbsim_nsub_is_a_power_of_two[(QBSIM_EXPO_NSUB & (QBSIM_EXPO_NSUB - 1)) == 0 ? 1 : -1];

/* ------------------------------------------------------------------ sizes ---- */

static int mode_linear_params(const qb_sim_params *p, const qb_plant_params *pp, int side, int c, int r);

/* The side's plant parameters as the core builds them (sim.c): the block, or the rigid
 * rotor's 2-state instance. */
static void plant_params_of(const qb_sim_params *p, int side, qb_plant_params *pp)
{
    if (p->plant[side].n > 0)
        *pp = p->plant[side];
    else
        qb_plant_rigid(pp, &p->rotor[side], 0.0, 0.0, 0.0);
}

static int side_states(const qb_sim_params *p, int side)
{
    return (p->plant[side].n > 0 ? p->plant[side].n : 2) + 1;
}

/* 1 when the master's right-hand side has an operator input e(t). */
static int has_op_input(const qb_sim_params *p)
{
    const qb_operator_params *op = &p->op;
    return op->torque.type != QB_SIGNAL_ZERO ||
           (op->motion.type != QB_SIGNAL_ZERO && (op->stiffness != 0.0 || op->damping != 0.0));
}

static int side_params(const qb_sim_params *p, int side)
{
    return side_states(p, side) + 3 + (side == M && has_op_input(p) ? QBSIM_EXPO_NODES : 0);
}

/* The linear functionals of X that the side's event functions read (at most 3): the
 * contact angle and speed (slave with a wall; the speed for the no-pull force only) and the
 * friction's velocity (one of them when it is the same row).  fun[f] over X (the filter's
 * entry 0), idx = {th_contact, om_contact, v}: their index, or -1.  Returns how many. */
static int fun_list(const qb_sim_params *p, const qb_plant_params *pp, int side, double fun[3][NX], int idx[3])
{
    const int n = pp->n;
    int nf = 0, i;
    memset(fun, 0, sizeof(double) * 3 * NX);
    idx[0] = idx[1] = idx[2] = -1;
    if (side == S && p->env.type != QB_ENV_NONE) {
        for (i = 0; i < n; ++i)
            fun[nf][i] = pp->C[1 * n + i];
        idx[0] = nf++;
        if (p->env.no_pull) {
            for (i = 0; i < n; ++i)
                fun[nf][i] = pp->C[2 * n + i];
            idx[1] = nf++;
        }
    }
    if (pp->coulomb > 0.0 && pp->friction_row >= 0 && pp->friction_row < n) {
        int same = idx[1] >= 0;
        for (i = 0; i < n && same; ++i)
            same = fun[idx[1]][i] == (i == pp->friction_row ? 1.0 : 0.0);
        if (same) {
            idx[2] = idx[1];
        } else {
            fun[nf][pp->friction_row] = 1.0;
            idx[2] = nf++;
        }
    }
    return nf;
}

static int side_funs(const qb_sim_params *p, int side)
{
    qb_plant_params pp;
    double fun[3][NX];
    int idx[3];
    plant_params_of(p, side, &pp);
    return fun_list(p, &pp, side, fun, idx);
}

/* The held modes of the side that may be linear (the allowlist on the parameters): only
 * they get maps, so only they take workspace. */
static int side_modes(const qb_sim_params *p, int side)
{
    qb_plant_params pp;
    int c, r, n = 0;
    plant_params_of(p, side, &pp);
    for (c = 0; c < 3; ++c)
        for (r = 0; r < 3; ++r)
            n += mode_linear_params(p, &pp, side, c, r);
    return n;
}

/* Doubles per mode: the end map (N x P), the check points' rows of the functionals
 * ((nc + 1) nf 2 (P - 1): value and slope, the filter's column left out -- it does not act
 * back, so its coefficient is 0), the interval map e^{M h} (Z x Z, Z = P) and the event
 * rows over z (nev 2 Z), the kernel norms (N), the events' a and d (4 NEV) and the excursion
 * bound's rows and coordinates (NEV (N + P) + 3 N), the sub-interval map (Z x Z), the
 * states at the side's grid points over q ((NC_MAX + 1) N P), M itself (Z x Z). */
static int64_t mode_len(const qb_sim_params *p, int side)
{
    const int64_t N = side_states(p, side), P = side_params(p, side), nf = side_funs(p, side);
    return N * P + (int64_t)(QBSIM_EXPO_NC_MAX + 1) * nf * 2 * (P - 1) + P * P + QBSIM_EXPO_NEV * 2 * P +
           N + 4 * QBSIM_EXPO_NEV + QBSIM_EXPO_NEV * (N + P) + 3 * N + P * P +
           (int64_t)(QBSIM_EXPO_NC_MAX + 1) * N * P + P * P;
}

static int64_t side_len(const qb_sim_params *p, int side)
{
    return (int64_t)side_modes(p, side) * mode_len(p, side);
}

int64_t qbsim_expo_len(const qb_sim_params *p)
{
    if (p->integrator != QB_INTEGRATOR_ADAPTIVE)
        return 0;
    return side_len(p, M) + side_len(p, S);
}

/* ------------------------------------------------------- the allowlist ---- */

/* 1 when side `side` is linear in the held mode (contact slot c: 0 off the wall, 1 in
 * contact, 2 clamped; friction slot r = region + 1, tanh: 0 / 2 for saturated at -1 / +1).
 * Each model answers by a switch over the kinds it lists: a kind added later is not
 * linear until it is listed here on purpose. */
static int mode_linear_params(const qb_sim_params *p, const qb_plant_params *pp, int side, int c, int r)
{
    const int has_fric = pp->coulomb > 0.0 && pp->friction_row >= 0;
    if (p->accel.gravity) /* the accelerometer's gravity term cos(th + phi0) */
        return 0;
    if (side == M && c != 0)
        return 0;
    if (side == S) {
        switch (p->env.type) {
        case QB_ENV_NONE:
            if (c != 0)
                return 0;
            break;
        case QB_ENV_KELVIN_VOIGT:
            if (c == 2 && !p->env.no_pull)
                return 0;
            break;
        case QB_ENV_HUNT_CROSSLEY: /* delta^n (Ke + De om): linear off the wall and clamped */
            if (c == 1 || (c == 2 && !p->env.no_pull))
                return 0;
            break;
        default:
            return 0;
        }
    }
    if (!has_fric)
        return r == 1;
    switch (pp->friction_model) {
    case QB_FRICTION_LINEAR_SATURATED:
        return 1;
    case QB_FRICTION_TANH:
        return r != 1;
    default:
        return 0;
    }
}

static int mode_linear(const qb_sim *s, int side, int c, int r)
{
    return mode_linear_params(s->p, &s->plant_par[side], side, c, r);
}

/* 1 when the operator signal kind can be taken as a polynomial over a period (the residual
 * check decides per period). */
static int signal_listed(int type)
{
    switch (type) {
    case QB_SIGNAL_ZERO:
    case QB_SIGNAL_SINES:
    case QB_SIGNAL_PRESS:
    case QB_SIGNAL_SERIES:
        return 1;
    default:
        return 0;
    }
}

/* --------------------------------------------------- the held-mode model ---- */

/* d/dt X of side `side` in mode (c, r) at state X with drive torque tau and operator input
 * e: sim_ode.c's side_rhs with the held laws written out (all affine here). */
static void held_rhs(const qb_sim *s, int side, int c, int r, const double *X, double tau, double e,
                     double *dX)
{
    const qb_plant *b = &s->plant[side];
    const int n = b->n;
    double fric = 0.0, tau_net, tau_ext = 0.0, acc;
    if (b->has_fric) {
        if (b->p->friction_model == QB_FRICTION_TANH)
            fric = (r == 2 ? 1.0 : -1.0) * b->p->coulomb; /* tanh = +-1 exactly */
        else
            fric = qb_plant_friction(b, X, r - 1);
    }
    tau_net = tau - fric;
    if (side == M) {
        const double thc = qb_plant_output(b, X, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0);
        const double omc = qb_plant_output(b, X, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0);
        tau_ext = qb_plant_contact_torque(b, X, tau_net, qb_operator_torque(&s->p->op, thc, omc, 0.0, 0.0, e));
    } else if (c == 1) { /* Kelvin-Voigt in contact (mode_linear) */
        const qb_env_params *en = &s->p->env;
        const double thc = qb_plant_output(b, X, QB_PLANT_OUT_TH_CONTACT, 0.0, 0.0);
        const double omc = qb_plant_output(b, X, QB_PLANT_OUT_OM_CONTACT, 0.0, 0.0);
        tau_ext = -(en->stiffness * (thc - en->position) + en->damping * omc);
    }
    acc = qb_plant_output(b, X, QB_PLANT_OUT_ACC, tau_net, tau_ext);
    qb_plant_deriv(b, X, tau_net, tau_ext, dX);
    dX[n] = s->acc_w * (s->acc_k * acc - X[n]);
}

/* 1 when the block's contact speed is the contact angle's rate exactly (om_c = th_c':
 * the th_contact row times A is the om_contact row, times B zero), as for the rigid rotor
 * and the two-inertia joint.  Why: in contact with the no-pull Kelvin-Voigt wall the
 * force F = Ke p + De p' (p = th_c - wall > 0, De >= 0) then keeps the penetration:
 * (p e^{Ke t / De})' = e^{Ke t / De} F / De > 0 while F > 0 (De = 0: F > 0 is p > 0), so
 * the wall's own event cannot come before the force's zero, and event_rows leaves it out
 * of that mode (one event function fewer in the slave's every contact period). */
static int contact_rate(const qb_plant *b)
{
    const qb_plant_params *p = b->p;
    const int n = b->n;
    int i, j;
    for (j = 0; j < n; ++j) {
        double acc = 0.0;
        for (i = 0; i < n; ++i)
            acc += p->C[QB_PLANT_OUT_TH_CONTACT * n + i] * p->A[i * n + j];
        if (acc != p->C[QB_PLANT_OUT_OM_CONTACT * n + j])
            return 0;
    }
    for (j = 0; j < 2; ++j) {
        double acc = 0.0;
        for (i = 0; i < n; ++i)
            acc += p->C[QB_PLANT_OUT_TH_CONTACT * n + i] * p->B[2 * i + j];
        if (acc != 0.0)
            return 0;
    }
    return 1;
}

/* The event functions of mode (c, r): g = a . phi + d over the side's functionals phi
 * (fun_list), oriented so that g > 0 keeps the mode (natural_modes of sim_ode.c returns the
 * held mode).  Returns how many. */
static int event_rows(const qb_sim *s, int side, int c, int r, double a[QBSIM_EXPO_NEV][3],
                      double d[QBSIM_EXPO_NEV], int em[QBSIM_EXPO_NEV], int env[QBSIM_EXPO_NEV])
{
    const qbsim_expo_side *E = &s->expo[side];
    const qb_plant *b = &s->plant[side];
    const qb_env_params *en = &s->p->env;
    const int *ix = E->fidx;
    int k = 0;
    memset(a, 0, sizeof(double) * QBSIM_EXPO_NEV * 3);
    if (side == S && en->type != QB_ENV_NONE) {
        const double sg = c == 0 ? -1.0 : 1.0; /* off: wall - thc > 0 */
        if (!(c == 1 && en->no_pull && en->type == QB_ENV_KELVIN_VOIGT && en->damping >= 0.0 && contact_rate(b))) {
            a[k][ix[0]] = sg;
            em[k] = MODE_CONTACT; /* onto the wall, or off it */
            env[k] = c == 0;
            d[k++] = -sg * s->wall;
        } /* else implied by the no-pull force's (below: contact_rate) */
        if (c >= 1 && en->no_pull) { /* the no-pull force: >= 0 in contact, < 0 clamped */
            const double sc = c == 1 ? 1.0 : -1.0;
            em[k] = MODE_CLAMP; /* the force reaches zero (clamped), or the clamp lets go */
            env[k] = c == 1;
            if (en->type == QB_ENV_HUNT_CROSSLEY) { /* sign of Ke + De om */
                a[k][ix[1]] = sc * en->damping;
                d[k++] = sc * en->stiffness;
            } else {
                a[k][ix[0]] = sc * en->stiffness;
                a[k][ix[1]] = sc * en->damping;
                d[k++] = -sc * en->stiffness * en->position;
            }
        }
    }
    if (b->has_fric) {
        const double vc = b->p->coulomb_velocity;
        if (b->p->friction_model == QB_FRICTION_TANH) {
            em[k] = -1; /* off the saturation: not a mode of Dormand-Prince's */
            env[k] = 0;
            a[k][ix[2]] = r == 2 ? 1.0 : -1.0; /* sigma v - thr v_c > 0 */
            d[k++] = -E->fric_thr * vc;
        } else if (r == 1) { /* the band: v_c - v > 0, v + v_c > 0 (to region +1, -1) */
            em[k] = em[k + 1] = MODE_REGION;
            env[k] = 1;
            env[k + 1] = -1;
            a[k][ix[2]] = -1.0;
            d[k++] = vc;
            a[k][ix[2]] = 1.0;
            d[k++] = vc;
        } else { /* +-1: sigma v - v_c > 0 (v = sigma v_c is already region sigma; kept strict) */
            em[k] = MODE_REGION; /* back into the band */
            env[k] = 0;
            a[k][ix[2]] = r == 2 ? 1.0 : -1.0;
            d[k++] = -vc;
        }
    }
    return k;
}

/* ------------------------------------------------------------- init ---- */

/* out = row Tq (P entries) for a row over z (Z): Tq is the identity on (X0, 1, u, lag - u)
 * and maps the nodes to the chain alone, so its zero terms are left out (the same sums). */
static void row_tq(const double *row, const double *Tq, int Z, int P, int ie, double *out)
{
    int j, l;
    for (j = 0; j < P; ++j) {
        double a = j < ie ? row[j] : 0.0;
        for (l = ie; j >= ie && l < Z; ++l)
            a += row[l] * Tq[l * P + j];
        out[j] = a;
    }
}

/* Build mode (c, r) of side `side` on the side's check grid of nc intervals (work: its
 * mode_len doubles): 0, or -1 (not accelerated).  With work NULL only *need, the check
 * intervals this mode asks for (0: no event function), is set. */
static int build_mode(qb_sim *s, int side, int c, int r, qbsim_expo_mode *md, double *work,
                      double Vinv[QBSIM_EXPO_NODES][QBSIM_EXPO_NODES], int nc, int *need)
{
    qbsim_expo_side *E = &s->expo[side];
    const int N = E->N, P = E->P, ne = E->n_e, nch = ne > 0 ? QBSIM_EXPO_NODES : 0;
    const int Z = N + 3 + nch, iu = N + 1, ib = N + 2, ie = N + 3;
    const double T = s->p->ts, wl = s->p->actuator.lag_cutoff;
    double M[ZMAX * ZMAX], MT[ZMAX * ZMAX], Et[ZMAX * ZMAX], E1[ZMAX * ZMAX], X[NX], f0[NX], f[NX];
    double Tq[ZMAX * ZMAX]; /* z = Tq q */
    double cg[QBSIM_EXPO_NEV][NX], ea[QBSIM_EXPO_NEV][3], dg[QBSIM_EXPO_NEV], rho, rho_p;
    const int nf = E->nf, P1 = P - 1;
    int i, j, k, l, nev, fi;
    md->ok = 0;
    *need = 0;
    if (!mode_linear(s, side, c, r))
        return -1;
    memset(M, 0, sizeof M);
    /* in contact, the model about X_ref (X = X_ref + xi, xref_init); elsewhere about 0 (a
     * state far from the wall would lose digits to the shift instead) */
    md->xr = c == 1 ? E->xref : E->zero;
    memcpy(X, md->xr, sizeof X);
    held_rhs(s, side, c, r, X, 0.0, 0.0, f0);
    for (j = 0; j < N; ++j) { /* the state columns */
        X[j] = md->xr[j] + 1.0;
        held_rhs(s, side, c, r, X, 0.0, 0.0, f);
        X[j] = md->xr[j];
        for (i = 0; i < N; ++i)
            M[i * Z + j] = f[i] - f0[i];
    }
    for (i = 0; i < N; ++i)
        M[i * Z + N] = f0[i]; /* the constant input 1 */
    held_rhs(s, side, c, r, X, 1.0, 0.0, f);
    for (i = 0; i < N; ++i) {
        M[i * Z + iu] = f[i] - f0[i];                  /* u_k */
        M[i * Z + ib] = wl > 0.0 ? f[i] - f0[i] : 0.0; /* (lag - u_k) e^{-w_l t}; w_l = 0: no lag */
    }
    M[ib * Z + ib] = -wl;
    if (nch > 0) {
        held_rhs(s, side, c, r, X, 0.0, 1.0, f);
        for (i = 0; i < N; ++i)
            M[i * Z + ie] = f[i] - f0[i]; /* e(t) = w_0 */
        for (k = 0; k + 1 < nch; ++k)
            M[(ie + k) * Z + ie + k + 1] = 1.0 / T; /* w_k' = w_{k+1} / Ts */
    }
    for (i = 0; i < Z * Z; ++i)
        if (!(fabs(M[i]) < HUGE_VAL))
            return -1;
    /* z0 = Tq q: identity on (X0, 1, u, b), w_k(0) = k! c_k = k! sum_j Vinv[k][j] e_j */
    memset(Tq, 0, sizeof Tq);
    for (i = 0; i < N + 3; ++i)
        Tq[i * P + i] = 1.0;
    {
        double fact = 1.0;
        for (k = 0; k < nch; ++k) {
            if (k > 0)
                fact *= (double)k;
            for (j = 0; j < ne; ++j)
                Tq[(ie + k) * P + ie + j] = fact * Vinv[k][j];
        }
    }
    /* the check density from the fastest time scale of what the event functions read: the
     * plant and the inputs (the filter does not act back, and no event reads it) */
    {
        double Mp[ZMAX * ZMAX];
        int a2 = 0;
        for (i = 0; i < Z; ++i) {
            if (i == N - 1)
                continue;
            for (j = 0, l = 0; j < Z; ++j)
                if (j != N - 1)
                    Mp[a2 * (Z - 1) + l++] = M[i * Z + j];
            ++a2;
        }
        rho_p = qbsim_spectral_bound(Z - 1, Mp);
    }
    /* M is block triangular in the filter (it does not act back): its eigenvalues are the
     * plant part's and -w_filter */
    rho = fmax(rho_p, s->acc_w);
    /* a mode too stiff for the reference integrator's step budget (its explicit pair is
     * stable to rho h ~ 3.3): the reference refuses the run (QB_ESTEPS), and so the
     * accelerator leaves it to the reference rather than return what it would not */
    if (!(rho * T <= 3.3 * (double)QB_ODE_MAX_STEPS))
        return -1;
    nev = event_rows(s, side, c, r, ea, dg, md->em, md->env);
    for (k = 0; k < nev; ++k) /* each event function over X */
        for (i = 0; i < NX; ++i) {
            cg[k][i] = 0.0;
            for (fi = 0; fi < nf; ++fi)
                cg[k][i] += ea[k][fi] * E->fun[fi][i];
        }
    if (nev > 0) {
        const double want = ceil(rho_p * T / QBSIM_EXPO_THETA);
        if (!(want <= QBSIM_EXPO_NC_MAX))
            return -1;
        *need = want < QBSIM_EXPO_NC_MIN ? QBSIM_EXPO_NC_MIN : (int)want;
    }
    if (work == NULL)
        return 0;
    md->nev = nev;
    md->nc = *need; /* the whole period's check points: this mode's own density */
    md->end = work;
    md->ev = work + N * P;
    md->eh = md->ev + (size_t)(QBSIM_EXPO_NC_MAX + 1) * (size_t)(nf * 2 * P1);
    md->gz = md->eh + (size_t)(Z * Z);
    md->knorm = md->gz + (size_t)(QBSIM_EXPO_NEV * 2 * Z);
    md->a = md->knorm + N;
    md->d = md->a + 3 * QBSIM_EXPO_NEV;
    md->bw = md->d + QBSIM_EXPO_NEV;
    md->es = md->bw + (size_t)(QBSIM_EXPO_NEV * (N + P) + 3 * N);
    md->xg = md->es + (size_t)(Z * Z);
    md->mz = md->xg + (size_t)(QBSIM_EXPO_NC_MAX + 1) * N * P;
    for (i = 0; i < Z; ++i) /* M by columns, and its series' terms over a sub-interval */
        for (j = 0; j < Z; ++j)
            md->mz[j * Z + i] = M[i * Z + j];
    {
        const double rh = fmax(rho, wl) * T / (double)(nc * QBSIM_EXPO_NSUB);
        double term = 1.0;
        md->kt = 0;
        for (k = 1; k <= QBSIM_EVENT_KMAX; ++k) { /* the last kept term rh^(kt-1) / (kt-1)! <= 1e-17 */
            term *= rh / (double)k;
            if (term <= 1e-17) {
                md->kt = k + 1 <= QBSIM_EVENT_KMAX ? k + 1 : 0;
                break;
            }
        }
        /* and the operator's chain whole (nilpotent: its series ends after nch terms; the
         * spectral bound does not see it), so that only X's terms need the run-time check */
        if (md->kt > 0 && md->kt < nch + 1)
            md->kt = nch + 1;
    }
    for (k = 0; k < nev; ++k) {
        int used = 0;
        md->d[k] = dg[k];
        md->ef[2 * k] = 0;
        md->ef[2 * k + 1] = -1;
        for (fi = 0; fi < 3; ++fi) {
            md->a[3 * k + fi] = ea[k][fi];
            if (ea[k][fi] != 0.0 && fi < nf)
                md->ef[2 * k + (used++ ? 1 : 0)] = fi;
        }
        if (used > 2) /* event_rows builds none such */
            return -1;
    }
    for (i = 0; i < N; ++i)
        md->knorm[i] = 0.0;
    /* the event rows over z for the interval-by-interval path: g = cg . X + dg, h g' */
    for (k = 0; k < nev; ++k) {
        double *rg = md->gz + (size_t)(2 * k * Z), *rd = rg + Z;
        for (j = 0; j < Z; ++j) {
            double d = 0.0;
            for (i = 0; i < N; ++i)
                d += cg[k][i] * M[i * Z + j];
            rg[j] = j < N ? cg[k][j] : (j == N ? dg[k] + qbsim_dot(cg[k], md->xr, N) : 0.0);
            rd[j] = (T / (double)nc) * d;
        }
    }
    /* the end map, and the check points' rows (i = 0 .. nc; i = nc is the end) */
    {
        const int npts = md->nc > 0 ? md->nc : QBSIM_EXPO_NC_MIN; /* (also the kernel's quadrature) */
        int ip;
        int sq;
        /* the sub-interval map (an event's interval), then the interval map of the side's
         * grid from it: e^{M h} = (e^{M h / 8})^8 by three squarings, as the exponential's own
         * scaling and squaring would form it (one exponential instead of two) */
        for (i = 0; i < Z * Z; ++i)
            MT[i] = M[i] * (T / (double)(nc * QBSIM_EXPO_NSUB));
        if (qbsim_expm(Z, MT, md->es) != 0)
            return -1;
        memcpy(md->eh, md->es, sizeof(double) * (size_t)(Z * Z));
        for (sq = 1; sq < QBSIM_EXPO_NSUB; sq *= 2) {
            qbsim_matmul(Z, md->eh, md->eh, MT);
            memcpy(md->eh, MT, sizeof(double) * (size_t)(Z * Z));
        }
        for (ip = 0; ip <= npts; ++ip) {
            const double t = T * (double)ip / (double)npts;
            double Zq[NX * ZMAX]; /* rows 0..N-1 of e^{M t} Tq: X(t) over q */
            double Dq[NX * ZMAX]; /* rows 0..N-1 of M e^{M t} Tq: X'(t) over q */
            double EtTq[ZMAX * ZMAX]; /* e^{M t} Tq: z(t) over q */
            if (ip == 1 && npts == nc) { /* e^{M Ts / nc}: the interval map, just made */
                memcpy(Et, md->eh, sizeof(double) * (size_t)(Z * Z));
                memcpy(E1, Et, sizeof(double) * (size_t)(Z * Z));
            } else if (ip == 0) { /* e^0 = I (what the exponential returns for a zero matrix) */
                memset(Et, 0, sizeof(double) * (size_t)(Z * Z));
                for (i = 0; i < Z; ++i)
                    Et[i * Z + i] = 1.0;
            } else if (ip == 1 || ip == npts) { /* the end map directly (its accuracy) */
                for (i = 0; i < Z * Z; ++i)
                    MT[i] = M[i] * t;
                if (qbsim_expm(Z, MT, Et) != 0)
                    return -1;
                if (ip == 1)
                    memcpy(E1, Et, sizeof(double) * (size_t)(Z * Z));
            } else { /* the check points: e^{M t_ip} = e^{M t_(ip-1)} e^{M h} */
                memcpy(MT, Et, sizeof(double) * (size_t)(Z * Z));
                qbsim_matmul(Z, MT, E1, Et);
            }
            for (k = 0; k < Z; ++k) /* e^{M t} Tq, each entry once (the rates reuse it) */
                row_tq(Et + k * Z, Tq, Z, P, ie, EtTq + k * P);
            for (i = 0; i < N; ++i)
                for (j = 0; j < P; ++j) {
                    double d = 0.0;
                    for (k = 0; k < Z; ++k)
                        if (M[i * Z + k] != 0.0)
                            d += M[i * Z + k] * EtTq[k * P + j];
                    Zq[i * P + j] = EtTq[i * P + j];
                    Dq[i * P + j] = d;
                }
            if (ip == npts) /* column-major too */
                for (i = 0; i < N; ++i)
                    for (j = 0; j < P; ++j)
                        md->end[j * N + i] = Zq[i * P + j];
            if (nch > 0) { /* the operator input's kernel K(t) = e^{A t} b_e: trapezoid */
                const double wgt = (ip == 0 || ip == npts ? 0.5 : 1.0) * T / (double)npts;
                for (i = 0; i < N; ++i) {
                    double kv = 0.0;
                    for (l = 0; l < N; ++l)
                        kv += Et[i * Z + l] * M[l * Z + ie];
                    md->knorm[i] += wgt * fabs(kv);
                }
            }
            if (md->nc > 0) {
                const double h = T / (double)md->nc;
                /* the functionals' value and slope rows, column-major (column j' holds every
                 * row's coefficient of q'_j', q' = q without the filter's entry): the period
                 * evaluates all rows at once, as independent sums */
                const int nrows = (md->nc + 1) * nf * 2;
                for (fi = 0; fi < nf; ++fi) {
                    const int rv = (fi * 2) * (md->nc + 1) + ip, rs = rv + (md->nc + 1); /* value, slope */
                    for (j = 0; j < P; ++j) {
                        double a = 0.0, d = 0.0;
                        const int jj = j < N - 1 ? j : j - 1;
                        if (j == N - 1)
                            continue; /* the filter: its coefficient is 0 */
                        for (i = 0; i < N; ++i) {
                            a += E->fun[fi][i] * Zq[i * P + j];
                            d += E->fun[fi][i] * Dq[i * P + j];
                        }
                        if (j == N) /* phi(X) = phi(xi) + phi(X_ref), on the input 1 */
                            for (i = 0; i < N; ++i)
                                a += E->fun[fi][i] * md->xr[i];
                        md->ev[jj * nrows + rv] = a;
                        md->ev[jj * nrows + rs] = h * d; /* the Hermite slope over one interval */
                    }
                }
            }
        }
    }
    if (nev > 0) { /* its grid step Ts / (4 md->nc) is two sub-intervals when md->nc = nc */
        double E2[ZMAX * ZMAX];
        if (md->nc == nc)
            qbsim_matmul(Z, md->es, md->es, E2);
        if (qbsim_expo_bound_rows(md, N, P, ne, T, M, Tq, cg, md->nc == nc ? E2 : NULL) != 0)
            return -1;
    }
    { /* the states at the side's grid points: rows 0..N-1 of e^{M t_j} = (e^{M h})^j (each
       * row of a product is its row times the right factor: the rows alone go on), times Tq */
        double Ej[NX * ZMAX], Ek[NX * ZMAX];
        int jp;
        memset(Ej, 0, sizeof Ej);
        for (i = 0; i < N; ++i)
            Ej[i * Z + i] = 1.0;
        for (jp = 0; jp <= nc; ++jp) {
            double *blk = md->xg + (size_t)jp * N * P;
            if (jp > 0) {
                for (i = 0; i < N; ++i) /* Ek = Ej e^{M h}, by rows */
                    for (j = 0; j < Z; ++j) {
                        double acc = 0.0;
                        for (l = 0; l < Z; ++l)
                            acc += Ej[i * Z + l] * md->eh[l * Z + j];
                        Ek[i * Z + j] = acc;
                    }
                memcpy(Ej, Ek, sizeof(double) * (size_t)(N * Z));
            }
            for (i = 0; i < N; ++i) {
                double rq[ZMAX];
                row_tq(Ej + i * Z, Tq, Z, P, ie, rq);
                for (j = 0; j < P; ++j)
                    blk[j * N + i] = rq[j];
            }
        }
    }
    qbsim_transpose(Z, md->eh); /* by columns for the period (built by rows: the check points above) */
    qbsim_transpose(Z, md->es);
    /* the trapezoid's error on |K|: at most a factor; take twice the sum */
    for (i = 0; i < N; ++i)
        md->knorm[i] *= 2.0;
    for (i = 0; i < N * P; ++i)
        if (!(fabs(md->end[i]) < HUGE_VAL))
            return -1;
    md->ok = 1;
    return 0;
}

/* The reference state X_ref of the slave's maps: the plant at rest with its contact point
 * on the wall, xs with A xs = 0 (a rigid rotation of every angle: no force) and
 * th_contact(xs) = 1, times the wall angle.  The maps take X - X_ref: in contact the wall
 * force Ke (th_c - wall) is then formed from the small penetration, not as the difference
 * of Ke th_c and Ke wall (each ~1e4 x 0.2 against a torque of ~1: that cancellation cost 8
 * digits of the wall torque and of the filter at rtol 1e-10).  No such xs (an lti block
 * tied to ground): X_ref = 0. */
static void xref_init(qb_sim *s, int side)
{
    qbsim_expo_side *E = &s->expo[side];
    const qb_plant *b = &s->plant[side];
    const int n = b->n;
    double A[QB_PLANT_MAX_STATES * QB_PLANT_MAX_STATES], G[QB_PLANT_MAX_STATES * (QB_PLANT_MAX_STATES + 1)];
    double x[NX], dx[NX], anorm = 0.0, res = 0.0;
    int i, j, k;
    memset(E->xref, 0, sizeof E->xref);
    memset(x, 0, sizeof x);
    if (side != S || s->p->env.type == QB_ENV_NONE || !(fabs(s->wall) < HUGE_VAL))
        return;
    for (j = 0; j < n; ++j) { /* A by columns (qb_plant_deriv at unit states, no input) */
        memset(x, 0, sizeof x);
        x[j] = 1.0;
        qb_plant_deriv(b, x, 0.0, 0.0, dx);
        for (i = 0; i < n; ++i) {
            A[i * n + j] = dx[i];
            anorm = fmax(anorm, fabs(dx[i]));
        }
    }
    /* normal equations of [A; c] xs = [0; 1], c = th_contact's row, as [G | rhs] */
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            double acc = b->p->C[1 * n + i] * b->p->C[1 * n + j];
            for (k = 0; k < n; ++k)
                acc += A[k * n + i] * A[k * n + j] / (anorm * anorm > 0.0 ? anorm * anorm : 1.0);
            G[i * (n + 1) + j] = acc;
        }
        G[i * (n + 1) + n] = b->p->C[1 * n + i];
    }
    for (k = 0; k < n; ++k) { /* Gauss-Jordan, partial pivoting */
        int piv = k;
        for (i = k + 1; i < n; ++i)
            if (fabs(G[i * (n + 1) + k]) > fabs(G[piv * (n + 1) + k]))
                piv = i;
        if (!(fabs(G[piv * (n + 1) + k]) > 1e-300))
            return;
        for (j = 0; j <= n; ++j) {
            const double t = G[k * (n + 1) + j];
            G[k * (n + 1) + j] = G[piv * (n + 1) + j];
            G[piv * (n + 1) + j] = t;
        }
        for (i = 0; i < n; ++i) {
            const double l = G[i * (n + 1) + k] / G[k * (n + 1) + k];
            if (i == k || l == 0.0)
                continue;
            for (j = k; j <= n; ++j)
                G[i * (n + 1) + j] -= l * G[k * (n + 1) + j];
        }
    }
    for (i = 0; i < n; ++i)
        x[i] = G[i * (n + 1) + n] / G[i * (n + 1) + i];
    qb_plant_deriv(b, x, 0.0, 0.0, dx);
    for (i = 0; i < n; ++i)
        res = fmax(res, fabs(dx[i]));
    if (!(res <= 1e-12 * anorm && fabs(qbsim_dot(b->p->C + n, x, n) - 1.0) <= 1e-12))
        return; /* no rigid rotation: no reference state */
    for (i = 0; i < n; ++i)
        E->xref[i] = s->wall * x[i];
}

void qbsim_expo_init(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    static const double vn[QBSIM_EXPO_NODES] = {0.0, 0.2, 0.4, 0.6, 0.8, 1.0};
    static const double vr[QBSIM_EXPO_RCHK] = {0.1, 0.5, 0.9};
    double Vinv[QBSIM_EXPO_NODES][QBSIM_EXPO_NODES], *work = s->expo_work;
    double thr = 19.0;
    int side, c, r, j, k, n;
    /* the smallest bound (in steps of 1/64) above which tanh is +-1 exactly in this libm,
     * plus one step: checked here rather than assumed (19.0616 with glibc 2.36) */
    while (tanh(thr) != 1.0 && thr < 40.0)
        thr += 1.0 / 64.0;
    thr += 1.0 / 64.0;
    for (side = 0; side < 2; ++side) {
        qbsim_expo_side *E = &s->expo[side];
        memset(E, 0, sizeof *E);
        E->N = side_states(p, side);
        E->P = side_params(p, side);
        E->n_e = side == M && has_op_input(p) ? QBSIM_EXPO_NODES : 0;
        E->fric_thr = thr;
        E->fric_kind = !s->plant[side].has_fric ? 0 : (s->plant[side].p->friction_model == QB_FRICTION_TANH ? 1 : 2);
        E->fric_row = s->plant[side].p->friction_row;
        E->nf = fun_list(p, &s->plant_par[side], side, E->fun, E->fidx);
        xref_init(s, side);
        E->on = !(s->run_flags & QBSIM_RUN_NO_ACCEL) && E->N <= NX && work != NULL;
        if (side == M && (!signal_listed(p->op.motion.type) || !signal_listed(p->op.torque.type)))
            E->on = 0;
    }
    if (qbsim_vandermonde_inverse(vn, Vinv) != 0)
        s->expo[M].on = 0;
    {
        qbsim_expo_side *E = &s->expo[M];
        const int ng = s->n_grid;
        for (j = 0; j < QBSIM_EXPO_NODES; ++j) { /* a node on the operator grid: its index */
            const double x = vn[j] * (double)(ng - 1);
            E->node_j[j] = fabs(x - floor(x + 0.5)) < 1e-9 ? (int)floor(x + 0.5) : -1;
            E->node_v[j] = vn[j];
            for (n = 0; n < QB_SIM_POLY_LEN; ++n)
                E->vpow[n][j] = pow(vn[j], n);
        }
        E->on_grid = 1;
        for (j = 0; j < QBSIM_EXPO_NODES; ++j)
            E->on_grid &= E->node_j[j] >= 0;
        /* a press segment is a quintic in t, a CSV torque linear between its samples, a
         * zero signal zero: over a period without a join (the only ones that get here) the
         * quintic through the nodes is the input itself, no residual to check; only the
         * sines are approximated */
        E->exact_poly = p->op.motion.type != QB_SIGNAL_SINES && p->op.torque.type != QB_SIGNAL_SINES;
        for (k = 0; k < QBSIM_EXPO_RCHK; ++k) {
            const double x = vr[k] * (double)(ng - 1);
            E->chk_j[k] = fabs(x - floor(x + 0.5)) < 1e-9 ? (int)floor(x + 0.5) : -1;
            E->chk_v[k] = vr[k];
            for (j = 0; j < QBSIM_EXPO_NODES; ++j) { /* p(v_r) = sum_n v_r^n c_n */
                double acc = 0.0;
                for (n = 0; n < QBSIM_EXPO_NODES; ++n)
                    acc += pow(vr[k], n) * Vinv[n][j];
                E->lw[k][j] = acc;
            }
            {
                double sum = 1.0; /* the signal's own value, plus the weights */
                for (j = 0; j < QBSIM_EXPO_NODES; ++j)
                    sum += fabs(E->lw[k][j]);
                E->lsum = fmax(E->lsum, sum);
            }
        }
    }
    for (side = 0; side < 2; ++side) {
        qbsim_expo_side *E = &s->expo[side];
        const int64_t per = mode_len(p, side);
        int nc = QBSIM_EXPO_NC_MIN, need, any = 0;
        /* one check grid per side (the finest any mode asks for), so that the interval-by-
         * interval path can change mode at its points */
        for (c = 0; c < 3 && E->on; ++c)
            for (r = 0; r < 3; ++r)
                if (build_mode(s, side, c, r, &E->mode[3 * c + r], NULL, Vinv, 0, &need) == 0 && need > nc)
                    nc = need;
        E->nc = nc;
        for (c = 0; c < 3; ++c)
            for (r = 0; r < 3; ++r) {
                qbsim_expo_mode *md = &E->mode[3 * c + r];
                md->ok = 0;
                if (!mode_linear(s, side, c, r)) /* no workspace for it (side_modes) */
                    continue;
                if (E->on)
                    any |= build_mode(s, side, c, r, md, work, Vinv, nc, &need) == 0;
                work += per;
            }
        E->on = E->on && any;
        /* the inputs' generator over one interval, e^{S h} (for the intervals Dormand-Prince
         * takes: the inputs go on exactly) */
        {
            const int nw = E->P - E->N;
            double Sm[QBSIM_EXPO_MAXW * QBSIM_EXPO_MAXW], h = p->ts / (double)nc;
            int sub;
            for (sub = 0; sub < 2; ++sub, h /= QBSIM_EXPO_NSUB) { /* the interval, its sub-interval */
                memset(Sm, 0, sizeof Sm);
                Sm[2 * nw + 2] = -p->actuator.lag_cutoff * h;
                for (k = 0; k + 1 < nw - 3; ++k)
                    Sm[(3 + k) * nw + 4 + k] = h / p->ts;
                if (qbsim_expm(nw, Sm, sub ? E->sws : E->sw) != 0)
                    E->on = 0;
            }
        }
        qbsim_expo_patterns(E);
        for (k = 0; k < QBSIM_EXPO_NODES; ++k) /* w_k(0) = k! c_k */
            for (j = 0; j < QBSIM_EXPO_NODES; ++j) {
                double fact = 1.0;
                for (n = 2; n <= k; ++n)
                    fact *= (double)n;
                E->chain[k][j] = fact * Vinv[k][j];
            }
        E->n_acc = E->n_bound = E->n_exact = 0;
    }
}
