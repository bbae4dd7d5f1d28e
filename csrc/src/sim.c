/* The closed bilateral loop; the order of one period and the models are in qbilateral/sim.h
 * and docs/sim.md.  Everything here runs on caller-owned memory: qb_sim_init() partitions
 * one workspace, and the step path (qb_sim_step, qb_sim_log) only reads and writes it.
 * The integrators: the general RK4 path in sim_rk4.c, the precomputed fast paths in
 * sim_linear.c, the semi-implicit Euler here; shared declarations in sim_internal.h. */
#include "sim_internal.h"

#include <stddef.h>
#include <string.h>

/* ---------------------------------------------------------------- workspace layout ---- */

/* One function computes the layout for both the size query (s == NULL) and the binding, so
 * the two can never disagree. */
static int64_t layout(const qb_sim_params *p, double *w, qb_sim *s, double **ctrl_state,
                      double **act_ring, double **chan_state, double **sig_state)
{
    const int n_grid = 2 * p->substeps + 1;
    const int n_mot = p->op.motion.type == QB_SIGNAL_SINES ? p->op.motion.n_sines : 0;
    const int n_tor = p->op.torque.type == QB_SIGNAL_SINES ? p->op.torque.n_sines : 0;
    int64_t off = 0;
#define TAKE(dst, n)                 \
    do {                             \
        if (s != NULL)               \
            (dst) = w + off;         \
        off += (int64_t)(n);         \
    } while (0)
    TAKE(ctrl_state[0], QB_SS_STATE_LEN(p->ctrl.n_states));
    TAKE(ctrl_state[1], QB_SS_STATE_LEN(p->ctrl.n_states));
    TAKE(act_ring[0], QB_ACTUATOR_STATE_LEN(p->actuator.delay_samples));
    TAKE(act_ring[1], QB_ACTUATOR_STATE_LEN(p->actuator.delay_samples));
    TAKE(chan_state[0], QB_CHANNEL_STATE_LEN(p->link.delay_samples, 2));
    TAKE(chan_state[1], QB_CHANNEL_STATE_LEN(p->link.delay_samples, 2));
    TAKE(sig_state[0], QB_SIGNAL_STATE_LEN(n_mot, n_grid));
    TAKE(sig_state[1], QB_SIGNAL_STATE_LEN(n_tor, n_grid));
    if (s != NULL) {
        TAKE(s->tauh_d, n_grid); /* derivative of tau_h: unused, but fill() writes it */
        TAKE(s->decay, n_grid);
        TAKE(s->thi, n_grid);
        TAKE(s->thid, n_grid);
        TAKE(s->tauh, n_grid);
        TAKE(s->y, 2 * p->ctrl.n_in);
        TAKE(s->v, 2 * 2);
        TAKE(s->lin_m.G, 3 * n_grid);
        TAKE(s->lin_tab, 24 * p->substeps);
        TAKE(s->wgrid, n_grid);
        TAKE(s->mband_om, QB_SIM_BAND_PARAMS * p->substeps);
    } else {
        off += 9 * (int64_t)n_grid + (24 + QB_SIM_BAND_PARAMS) * (int64_t)p->substeps + 2 * p->ctrl.n_in + 4;
    }
    TAKE(s->expo_work, qbsim_expo_len(p)); /* the adaptive integrator's accelerator maps */
#undef TAKE
    return off;
}

static int valid_signal(const qb_signal_params *g)
{
    if (g->type == QB_SIGNAL_SINES)
        return g->n_sines >= 1 && g->n_sines <= QB_SIGNAL_MAX_SINES;
    return g->type >= QB_SIGNAL_ZERO && g->type <= QB_SIGNAL_SERIES;
}

/* The log_mask with every signal for 0 (sim.h), or 0 when it names no signal of the core. */
static uint64_t log_mask_of(const qb_sim_params *p)
{
    const uint64_t all = ((uint64_t)1 << QB_LOG_N_SIGNALS) - 1u;
    if (p->log_mask == 0u)
        return all;
    return (p->log_mask & ~all) != 0u ? 0u : p->log_mask;
}

static int valid_params(const qb_sim_params *p)
{
    int i;
    if (p == NULL || !(p->ts > 0.0) || p->n_samples < 1 || p->substeps < 1 || p->log_every < 1)
        return 0;
    if (log_mask_of(p) == 0u)
        return 0;
    if (p->integrator != QB_INTEGRATOR_RK4 && p->integrator != QB_INTEGRATOR_SEMI_IMPLICIT_EULER &&
        p->integrator != QB_INTEGRATOR_ADAPTIVE)
        return 0;
    if (p->integrator == QB_INTEGRATOR_ADAPTIVE && !(p->rtol > 0.0 && p->atol > 0.0 && p->rtol < 1.0))
        return 0;
    for (i = 0; i < 2; ++i) { /* a plant block of its own runs only on the adaptive integrator */
        qb_plant b;
        if (p->plant[i].n == 0)
            continue;
        if (p->integrator != QB_INTEGRATOR_ADAPTIVE || qb_plant_init(&b, &p->plant[i]) != 0)
            return 0;
    }
    for (i = 0; i < 2; ++i) {
        const qb_rotor_params *r = &p->rotor[i];
        if (!(r->inertia > 0.0) || !(r->damping >= 0.0) || !(r->coulomb >= 0.0) ||
            !(r->coulomb_velocity > 0.0) || !(p->nominal_inertia[i] > 0.0) ||
            (r->friction_model != QB_FRICTION_TANH && r->friction_model != QB_FRICTION_LINEAR_SATURATED))
            return 0;
    }
    if (p->actuator.delay_samples < 0 || !(p->actuator.lag_cutoff >= 0.0) ||
        !(p->actuator.torque_limit >= 0.0) || !(p->encoder.q >= 0.0))
        return 0;
    if (!(p->ff_coulomb >= 0.0) || !(p->pd_cutoff > 0.0) || !(p->rfob_cutoff > 0.0) ||
        (p->ff_model != QB_FRICTION_TANH && p->ff_model != QB_FRICTION_LINEAR_SATURATED))
        return 0;
    if (!(p->op.inertia >= 0.0) || !valid_signal(&p->op.motion) || !valid_signal(&p->op.torque))
        return 0;
    if (p->env.type < QB_ENV_NONE || p->env.type >= QB_ENV_N_TYPES ||
        (p->env.type == QB_ENV_HUNT_CROSSLEY && !(p->env.exponent > 0.0)))
        return 0;
    if (p->ctrl.n_in < 1 || p->ctrl.n_states < 0 || p->ctrl.D == NULL || p->ctrl.L == NULL)
        return 0;
    for (i = 0; p->accel.absent && i < p->ctrl.n_in; ++i) /* no accelerometer to read */
        if (p->ctrl.L[i * 4 + 0] != 0.0 || p->ctrl.L[i * 4 + 1] != 0.0)
            return 0;
    return 1;
}

int64_t qb_sim_workspace_len(const qb_sim_params *p)
{
    double *unused[3];
    if (!valid_params(p))
        return QB_EINVAL;
    return layout(p, NULL, NULL, unused, unused, unused, unused);
}

int64_t qb_sim_n_rows(const qb_sim_params *p) { return p->n_samples / p->log_every; }

int qb_sim_n_logged(const qb_sim_params *p)
{
    const uint64_t m = p == NULL ? 0u : log_mask_of(p);
    int i, n = 0;
    for (i = 0; i < QB_LOG_N_SIGNALS; ++i)
        n += (int)((m >> i) & 1u);
    return m == 0u ? QB_EINVAL : n;
}

/* 1 when something reads the accelerometers (sim.h step 4): a controller row with a
 * non-zero acc weight, a logged acc_meas_* signal, or a plant-only caller (its own
 * controller reads qb_sim_plant_sensors).  Otherwise the core does not simulate them: the
 * controller's sum L z gets 0 * 0 instead of 0 * acc (+0 either way), and their noise
 * streams (QB_RNG_ACC_*) feed nothing else, so every other signal is unchanged bit for bit. */
static int accel_read(const qb_sim_params *p, unsigned flags)
{
    const uint64_t m = log_mask_of(p);
    int i;
    if (p->accel.absent)
        return 0;
    if ((flags & QBSIM_RUN_PLANT_ONLY) || ((m >> QB_LOG_ACC_MEAS_M) & 1u) || ((m >> QB_LOG_ACC_MEAS_S) & 1u))
        return 1;
    for (i = 0; i < p->ctrl.n_in; ++i)
        if (p->ctrl.L[i * 4 + 0] != 0.0 || p->ctrl.L[i * 4 + 1] != 0.0)
            return 1;
    return 0;
}

/* ------------------------------------------------------- semi-implicit Euler ---- */

/* Semi-implicit (symplectic) Euler, exactly as the reference problem: every input at the
 * sub-step's start, om first, then th with the new om:
 *   om += h (tau - tau_reac - B om) / J;  th += h om
 * (the expression's order is the contract: h num / J is (h num) / J, a division).  The
 * accelerometer filter takes the exact one-pole update with the sub-step's acceleration
 * num / J, when the accelerometers are simulated (acc: s->acc_on; otherwise the filter
 * feeds nothing and is not run).  The operator's signals are on the grid of spacing h
 * (point i at the start of sub-step i, qbsim_init_opts), the drive's decay on the half
 * grid (point 2i).  The state is kept in locals over the period, so that the loop stores
 * nothing and the compiler keeps the parameters in registers; both sides in one loop, so
 * that their two dependency chains (one division each) overlap. */
/* sie_period is instantiated per combination of its flags (constant arguments): inlined
 * into each caller, so that every instance's loop has no tests of them */
#if defined(__GNUC__)
#define SIE_INLINE static inline __attribute__((always_inline))
#else
#define SIE_INLINE static inline
#endif
SIE_INLINE void sie_period(qb_sim *s, const int acc, const int fric, const int op_short)
{
    const qb_sim_params *p = s->p;
    const double h = s->h, Jm = s->J_eff[M], Js = s->J_eff[S], wall = s->wall;
    const double gain = s->sie_acc_gain, acc_k = s->acc_k, grav = s->grav, phi0 = s->phi0;
    const double *decay = s->decay, *thi = s->thi, *thid = s->thid, *tauh = s->tauh;
    double thm = s->th[M], omm = s->om[M], afm = s->af[M];
    double ths = s->th[S], oms = s->om[S], afs = s->af[S];
    int i;
    for (i = 0; i < s->n_sub; ++i) {
        const double taum = applied(&s->act[M], decay, 2 * i);
        const double taus = applied(&s->act[S], decay, 2 * i);
        /* op_short: the operator damps against ground (damping_intended = 0) and applies no
         * torque (tau_h = 0): tau_reac_m = -(Kh (th_int - th) - Dh om), the reference
         * problem's own expression; qb_operator_torque's (Kh (th_int - th) + Dh (0 th_int'
         * - om)) + 0 is the same number (only an exact zero's sign may differ) */
        const double trm = op_short ? -(p->op.stiffness * (thi[i] - thm) - p->op.damping * omm)
                                    : -qb_operator_torque(&p->op, thm, omm, thi[i], thid[i], tauh[i]);
        const double trs = ths > wall ? qb_env_torque(&p->env, ths, oms) : 0.0;
        /* fric = 0: neither side has Coulomb friction, where rotor_num is this expression */
        const double numm = fric ? rotor_num(s, M, taum, trm, omm) : (taum - trm) - s->B[M] * omm;
        const double nums = fric ? rotor_num(s, S, taus, trs, oms) : (taus - trs) - s->B[S] * oms;
        const double thm0 = thm, ths0 = ths;
        omm = omm + h * numm / Jm;
        thm = thm + h * omm;
        oms = oms + h * nums / Js;
        ths = ths + h * oms;
        if (acc) {
            afm += gain * (qb_accel_true_g(acc_k, grav, phi0, numm / Jm, thm0) - afm);
            afs += gain * (qb_accel_true_g(acc_k, grav, phi0, nums / Js, ths0) - afs);
        }
    }
    s->th[M] = thm;
    s->om[M] = omm;
    s->af[M] = afm;
    s->th[S] = ths;
    s->om[S] = oms;
    s->af[S] = afs;
}

static void integrate_sie(qb_sim *s)
{
    /* instances without the tests inside their loops: the reference problem has neither */
    const int fric = s->tau_c[M] > 0.0 || s->tau_c[S] > 0.0;
    const int op_short = s->p->op.damping_intended == 0.0 && s->p->op.torque.type == QB_SIGNAL_ZERO;
    if (s->acc_on)
        sie_period(s, 1, 1, 0);
    else if (fric || !op_short)
        sie_period(s, 0, 1, 0);
    else
        sie_period(s, 0, 0, 1);
}

/* -------------------------------------------------------------- sampled part (1-3) ---- */

static void controller_output(qb_sim *s, const double *z, int inst, double *v)
{
    const qb_controller_params *c = &s->p->ctrl;
    double *y = s->y + inst * c->n_in;
    int i, j;
    if (s->y_picks) { /* the presets' L: each input one sensor */
        for (i = 0; i < c->n_in; ++i)
            y[i] = z[s->y_pick[i]];
        qb_ss_step(&s->ctrl[inst], y, v);
        return;
    }
    for (i = 0; i < c->n_in; ++i) {
        double acc = 0.0;
        for (j = 0; j < 4; ++j)
            acc += c->L[i * 4 + j] * z[j];
        y[i] = acc;
    }
    qb_ss_step(&s->ctrl[inst], y, v);
}

static void sample(qb_sim *s)
{
    const qb_sim_params *p = s->p;
    const double t = (double)s->k * p->ts;
    int i;
    /* the prescribed signals on this period's grid first (constant ones were filled at
     * init): they do not depend on the state, so the processor fills them while the
     * period's last sub-step and the encoder readings below are still in flight */
    qbsim_operator_signals(s, t);
    if (s->run_flags & QBSIM_RUN_PLANT_ONLY) { /* the sensors; the commands come from outside */
        for (i = 0; i < 2; ++i) {
            s->enc[i] = qb_encoder_read(&p->encoder, s->th[i]);
            s->acc_meas[i] = s->acc_on ? qb_accel_read(&s->acc[i], s->af[i]) : 0.0;
        }
        return;
    }
    for (i = 0; i < 2; ++i) {
        s->enc[i] = qb_encoder_read(&p->encoder, s->th[i]);
        s->acc_meas[i] = s->acc_on ? qb_accel_read(&s->acc[i], s->af[i]) : 0.0;
        s->v_est[i] = s->pd_on ? qb_pseudo_derivative_step(&s->pd[i], s->enc[i]) : 0.0;
    }
    if (s->n_ctrl == 1) {
        const double z[4] = {s->acc_meas[M], s->acc_meas[S], s->enc[M], s->enc[S]};
        controller_output(s, z, 0, s->v);
        s->tau_fb[M] = s->v[0];
        s->tau_fb[S] = s->v[1];
    } else {
        /* Each side sees its own sensors now and the other's through the channel. */
        const double pm[2] = {s->acc_meas[M], s->enc[M]}, ps[2] = {s->acc_meas[S], s->enc[S]};
        double at_s[2], at_m[2];
        const double lossy = p->link.loss_probability > 0.0;
        if (s->k == 0) {
            qb_channel_prefill(&s->chan[0], pm);
            qb_channel_prefill(&s->chan[1], ps);
        }
        qb_channel_transfer(&s->chan[0], pm, lossy ? qb_rng_uniform(&s->rng[QB_RNG_LOSS_M2S]) : 1.0,
                            at_s);
        qb_channel_transfer(&s->chan[1], ps, lossy ? qb_rng_uniform(&s->rng[QB_RNG_LOSS_S2M]) : 1.0,
                            at_m);
        {
            const double zm[4] = {s->acc_meas[M], at_m[0], s->enc[M], at_m[1]};
            const double zs[4] = {at_s[0], s->acc_meas[S], at_s[1], s->enc[S]};
            controller_output(s, zm, 0, s->v);
            controller_output(s, zs, 1, s->v + 2);
            s->tau_fb[M] = s->v[0];
            s->tau_fb[S] = s->v[3];
        }
    }
    for (i = 0; i < 2; ++i) {
        if (p->ff_coulomb > 0.0)
            s->tau_ff[i] = p->ff_coulomb * (p->ff_model == QB_FRICTION_LINEAR_SATURATED
                                                 ? qb_sat_sign(s->v_est[i], s->inv_vc[i])
                                                 : qb_smooth_sign(s->v_est[i], s->inv_vc[i]));
        else
            s->tau_ff[i] = 0.0;
        s->tau_cmd[i] = s->tau_fb[i] + s->tau_ff[i];
        s->rfob_est[i] = s->rfob_on ? qb_rfob_step(&s->rfob[i], s->tau_cmd[i], s->v_est[i], s->tau_ff[i]) : 0.0;
        (void)qb_actuator_command(&s->act[i], s->tau_cmd[i]);
    }
}

/* ---------------------------------------------------------------------- public API ---- */

int qb_sim_init(qb_sim *s, const qb_sim_params *p, double *work, int64_t work_len)
{
    return qbsim_init_opts(s, p, work, work_len, 0u);
}

int qbsim_init_opts(qb_sim *s, const qb_sim_params *p, double *work, int64_t work_len, unsigned flags)
{
    double *ctrl_state[2], *act_ring[2], *chan_state[2], *sig_state[2];
    const double pi = 3.141592653589793238462643383279;
    int i, j, rc = 0;
    if (s == NULL || work == NULL || !valid_params(p))
        return QB_EINVAL;
    /* the adaptive integrator's accelerator maps (sim_expo.c) are the workspace's last
     * qbsim_expo_len doubles and optional: qb_sim_workspace_len counts them, a workspace
     * without room for them runs every period on Dormand-Prince (the reference itself) */
    if (work_len < layout(p, NULL, NULL, ctrl_state, act_ring, chan_state, sig_state) - qbsim_expo_len(p))
        return QB_ESIZE;
    s->p = p;
    s->run_flags = flags;
    if (layout(p, work, s, ctrl_state, act_ring, chan_state, sig_state) > work_len)
        s->expo_work = NULL;
    s->n_sub = p->substeps;
    s->n_grid = 2 * p->substeps + 1;
    s->h = p->ts / p->substeps;
    s->n_ctrl = (p->link.delay_samples == 0 && p->link.loss_probability == 0.0) ? 1 : 2;
    s->y_picks = p->ctrl.n_in <= 4;
    for (i = 0; i < p->ctrl.n_in && s->y_picks; ++i) {
        int nz = 0;
        for (j = 0; j < 4; ++j)
            if (p->ctrl.L[i * 4 + j] != 0.0) {
                nz += p->ctrl.L[i * 4 + j] == 1.0 ? 1 : 2;
                s->y_pick[i] = (signed char)j;
            }
        s->y_picks = nz == 1;
    }
    s->k = 0;
    s->acc_on = accel_read(p, flags);
    {
        /* the evaluation's observers feed back nothing but the feed-forward's v_est: run
         * them only when read (a logged rfob_* / v_est_*, or ff_coulomb > 0); each has its
         * own state, so the others' values do not change */
        const uint64_t m = log_mask_of(p);
        s->rfob_on = ((m >> QB_LOG_RFOB_M) & 1u) || ((m >> QB_LOG_RFOB_S) & 1u);
        s->pd_on = s->rfob_on || ((m >> QB_LOG_V_EST_M) & 1u) || ((m >> QB_LOG_V_EST_S) & 1u) ||
                   p->ff_coulomb > 0.0;
    }
    s->n_log = 0;
    {
        const uint64_t m = log_mask_of(p);
        for (i = 0; i < QB_LOG_N_SIGNALS; ++i)
            if ((m >> i) & 1u)
                s->log_sig[s->n_log++] = (signed char)i;
    }
    /* the semi-implicit Euler reads the operator's signals at the sub-steps' starts only:
     * its grid has spacing h and n_sub points (point i at t_k + i h: the same values as
     * point 2i of the half grid, since i h = (2 i) (h / 2) exactly; the period's end is the
     * next period's point 0) */
    s->sie_ngrid = p->integrator == QB_INTEGRATOR_SEMI_IMPLICIT_EULER ? p->substeps : 0;
    for (i = 0; i < QB_RNG_N_STREAMS; ++i)
        qb_rng_seed(&s->rng[i], p->seed, (unsigned)i);
    for (i = 0; i < 2; ++i) {
        const qb_rotor_params *r = &p->rotor[i];
        s->J_eff[i] = r->inertia + (i == M ? p->op.inertia : 0.0);
        s->inv_J[i] = 1.0 / s->J_eff[i];
        s->B[i] = r->damping;
        s->tau_c[i] = r->coulomb;
        s->inv_vc[i] = 1.0 / r->coulomb_velocity;
        s->fric_lin[i] = r->friction_model == QB_FRICTION_LINEAR_SATURATED && r->coulomb > 0.0;
        s->th[i] = p->theta0[i];
        s->om[i] = p->omega0[i];
        rc |= qb_actuator_init(&s->act[i], &p->actuator, act_ring[i]);
        if (s->acc_on)
            rc |= qb_accel_init(&s->acc[i], &p->accel, p->ts, &s->rng[QB_RNG_ACC_NOISE_M + i],
                                &s->rng[QB_RNG_ACC_DRIFT_M + i]);
        rc |= qb_ss_init(&s->ctrl[i], p->ctrl.n_states, p->ctrl.n_in, 2, p->ctrl.A, p->ctrl.B,
                         p->ctrl.C, p->ctrl.D, ctrl_state[i]);
        rc |= qb_channel_init(&s->chan[i], &p->link, 2, chan_state[i]);
        rc |= qb_pseudo_derivative_init(&s->pd[i], p->pd_cutoff, p->ts);
        rc |= qb_rfob_init(&s->rfob[i], p->rfob_cutoff, p->ts, p->nominal_inertia[i],
                           p->nominal_damping[i]);
    }
    if (s->sie_ngrid > 0) {
        rc |= qb_signal_init(&s->motion, &p->op.motion, s->h, s->sie_ngrid, sig_state[0]);
        rc |= qb_signal_init(&s->torque, &p->op.torque, s->h, s->sie_ngrid, sig_state[1]);
    } else {
        rc |= qb_signal_init(&s->motion, &p->op.motion, 0.5 * s->h, s->n_grid, sig_state[0]);
        rc |= qb_signal_init(&s->torque, &p->op.torque, 0.5 * s->h, s->n_grid, sig_state[1]);
    }
    if (rc != 0)
        return QB_EINVAL;
    s->acc_k = p->accel.radius / QB_G0;
    s->acc_w = 2.0 * pi * p->accel.bandwidth_hz;
    s->grav = p->accel.gravity ? 1.0 : 0.0;
    s->phi0 = p->accel.phi0;
    s->sie_acc_gain = -expm1(-s->acc_w * s->h);
    qbsim_filter_weights(s->acc_w * s->h, s->acc_weights);
    s->wall = qb_env_wall(&p->env);
    for (i = 0; i < 2; ++i) /* the filter starts settled on gravity (rotors at rest) */
        s->af[i] = qb_accel_true_g(s->acc_k, s->grav, s->phi0, 0.0, s->th[i]);
    for (j = 0; j < s->n_grid; ++j) {
        s->decay[j] = qb_actuator_decay(&p->actuator, j * 0.5 * s->h);
        s->thi[j] = s->thid[j] = s->tauh[j] = s->tauh_d[j] = 0.0;
    }
    s->adaptive = p->integrator == QB_INTEGRATOR_ADAPTIVE;
    if (s->adaptive) {
        for (i = 0; i < 2; ++i) {
            if (p->plant[i].n > 0)
                s->plant_par[i] = p->plant[i];
            else /* the rigid rotor is the 2-state instance of the block */
                qb_plant_rigid(&s->plant_par[i], &p->rotor[i], p->theta0[i], p->omega0[i], 0.0);
            s->plant_par[i].contact_inertia = i == M ? p->op.inertia : 0.0;
            if (qb_plant_init(&s->plant[i], &s->plant_par[i]) != 0)
                return QB_EINVAL;
        }
        qbsim_adaptive_init(s);
        qbsim_expo_init(s);
        s->fast = QBSIM_FAST_NONE; /* the fixed-step fast paths are not used */
        s->n_general[M] = s->n_general[S] = 0;
    } else {
        qbsim_fast_init(s);
    }
    qbsim_press_poly_init(s);
    sample(s);
    return QB_OK;
}

int qb_sim_init_plant(qb_sim *s, const qb_sim_params *p, double *work, int64_t work_len)
{
    const int rc = qbsim_init_opts(s, p, work, work_len, QBSIM_RUN_PLANT_ONLY);
    if (rc == QB_OK) { /* the sampled part's outputs are not computed in this mode */
        int i;
        for (i = 0; i < 2; ++i)
            s->v_est[i] = s->tau_fb[i] = s->tau_ff[i] = s->tau_cmd[i] = s->rfob_est[i] = 0.0;
    }
    return rc;
}

int qb_sim_plant_step(qb_sim *s, const double tau[2])
{
    int i;
    if (s == NULL || tau == NULL || !(s->run_flags & QBSIM_RUN_PLANT_ONLY))
        return QB_EINVAL;
    for (i = 0; i < 2; ++i) {
        s->tau_cmd[i] = tau[i];
        (void)qb_actuator_command(&s->act[i], tau[i]);
    }
    return qb_sim_step(s);
}

void qb_sim_plant_sensors(const qb_sim *s, double enc[2], double acc[2])
{
    int i;
    for (i = 0; i < 2; ++i) {
        enc[i] = s->enc[i];
        acc[i] = s->acc_meas[i];
    }
}

int qb_sim_step(qb_sim *s)
{
    int i;
    if (s->adaptive) {
        if (qbsim_integrate_adaptive(s) != QB_OK)
            return QB_ESTEPS;
    } else if (s->fast == QBSIM_FAST_LINEAR) {
        qbsim_integrate_rk4_fast(s);
    } else if (s->fast == QBSIM_FAST_SATURATED_TANH) {
        qbsim_integrate_rk4_fric(s);
    } else if (s->fast == QBSIM_FAST_LINEAR_SATURATED) {
        qbsim_integrate_rk4_pwl(s);
    } else if (s->p->integrator == QB_INTEGRATOR_RK4) {
        qbsim_integrate_rk4(s);
        s->n_general[M] += s->n_sub;
        s->n_general[S] += s->n_sub;
    } else {
        integrate_sie(s);
    }
    for (i = 0; i < 2; ++i)
        qb_actuator_advance(&s->act[i], s->decay[s->n_grid - 1]);
    s->k += 1;
    if (!(fabs(s->th[M]) + fabs(s->om[M]) + fabs(s->th[S]) + fabs(s->om[S]) <= 1e300))
        return QB_EDIVERGED;
    for (i = 0; s->adaptive && i < 2; ++i) { /* every state of a block, not only its outputs */
        int j;
        for (j = 0; j <= s->plant[i].n; ++j)
            if (!(fabs(s->ode_x[i][j]) <= 1e300))
                return QB_EDIVERGED;
    }
    sample(s);
    return QB_OK;
}

#define QBSIM_LOG_STAGE 8 /* rows a run stages before it stores them (log_store) */

/* The values of every signal at the current sample into v (QB_LOG_* order).  The torques
 * derived at t_k+ are computed only when a logged signal needs them (torques:
 * tau_applied_*, tau_reac_*). */
static void log_values(qb_sim *s, double v[QB_LOG_N_SIGNALS])
{
    const qb_sim_params *p = s->p;
    const uint64_t m = log_mask_of(p);
    const uint64_t torque_bits = ((uint64_t)1 << QB_LOG_TAU_APPLIED_M) | ((uint64_t)1 << QB_LOG_TAU_APPLIED_S) |
                                 ((uint64_t)1 << QB_LOG_TAU_REAC_M) | ((uint64_t)1 << QB_LOG_TAU_REAC_S);
    double tau_a[2] = {0.0, 0.0}, F = 0.0, thdd_m = 0.0;
    int contact, i;
    if (m & torque_bits) {
        for (i = 0; i < 2; ++i)
            tau_a[i] = applied(&s->act[i], s->decay, 0);
        if (!s->adaptive) { /* true reaction torques at t_k+ (with the torque that now acts) */
            F = qb_operator_torque(&p->op, s->th[M], s->om[M], s->thi[0], s->thid[0], s->tauh[0]);
            thdd_m = rotor_num(s, M, tau_a[M], -F, s->om[M]) * s->inv_J[M];
        } /* (the adaptive path's are its blocks' outputs, below) */
    }
    contact = s->th[S] > s->wall;
    {
        /* the contact points (= the rotors for a rigid side), where operator and wall act */
        double th_c[2], om_c[2];
        for (i = 0; i < 2; ++i) { /* (the adaptive slave's also decides contact) */
            th_c[i] = s->adaptive ? s->thc[i] : s->th[i];
            om_c[i] = s->om[i];
        }
        v[QB_LOG_TH_M] = th_c[M];
        v[QB_LOG_TH_S] = th_c[S];
        v[QB_LOG_OM_M] = om_c[M];
        v[QB_LOG_OM_S] = om_c[S];
        if (s->adaptive)
            contact = th_c[S] > s->wall;
    }
    v[QB_LOG_T] = (double)s->k * p->ts;
    v[QB_LOG_ENC_M] = s->enc[M];
    v[QB_LOG_ENC_S] = s->enc[S];
    v[QB_LOG_ACC_MEAS_M] = p->accel.absent ? NAN : s->acc_meas[M];
    v[QB_LOG_ACC_MEAS_S] = p->accel.absent ? NAN : s->acc_meas[S];
    v[QB_LOG_V_EST_M] = s->v_est[M];
    v[QB_LOG_V_EST_S] = s->v_est[S];
    v[QB_LOG_TAU_FB_M] = s->tau_fb[M];
    v[QB_LOG_TAU_FB_S] = s->tau_fb[S];
    v[QB_LOG_TAU_FF_M] = s->tau_ff[M];
    v[QB_LOG_TAU_FF_S] = s->tau_ff[S];
    v[QB_LOG_TAU_APPLIED_M] = tau_a[M];
    v[QB_LOG_TAU_APPLIED_S] = tau_a[S];
    if (s->adaptive) { /* the block's outputs: only when logged */
        v[QB_LOG_TAU_REAC_M] = ((m >> QB_LOG_TAU_REAC_M) & 1u) ? qbsim_adaptive_reaction(s, M) : 0.0;
        v[QB_LOG_TAU_REAC_S] = ((m >> QB_LOG_TAU_REAC_S) & 1u) ? qbsim_adaptive_reaction(s, S) : 0.0;
    } else {
        v[QB_LOG_TAU_REAC_M] = -F + p->op.inertia * thdd_m;
        v[QB_LOG_TAU_REAC_S] = contact && ((m >> QB_LOG_TAU_REAC_S) & 1u) ? qb_env_torque(&p->env, s->th[S], s->om[S]) : 0.0;
    }
    v[QB_LOG_RFOB_M] = s->rfob_est[M];
    v[QB_LOG_RFOB_S] = s->rfob_est[S];
    v[QB_LOG_TH_INT] = s->thi[0];
    v[QB_LOG_TAU_OP] = s->tauh[0];
    v[QB_LOG_CONTACT] = contact ? 1.0 : 0.0;
}

/* Rows row0 .. row0 + n - 1 of the signal-major out (n_rows rows) from the staged values
 * v[r] (log_values), only the logged signals: column c at out[c * n_rows + row].  Why
 * staged: one row's columns are n_rows apart, so a row alone is a store into every column's
 * stream; QBSIM_LOG_STAGE rows at once are a run of consecutive doubles per column. */
static void log_store(const qb_sim *s, double (*v)[QB_LOG_N_SIGNALS], int n, double *out, int64_t row0, int64_t n_rows)
{
    int i, r;
    for (i = 0; i < s->n_log; ++i) {
        const int sig = s->n_log == QB_LOG_N_SIGNALS ? i : s->log_sig[i];
        double *col = out + i * n_rows + row0;
        for (r = 0; r < n; ++r)
            col[r] = v[r][sig];
    }
}

/* This sample as row `row` of out (n_rows rows), staged: stored with the rows before it once
 * QBSIM_LOG_STAGE wait (the run stores the rest, log_store, when it ends or pauses). */
static void log_row(qb_sim *s, double (*stage)[QB_LOG_N_SIGNALS], int *staged, double *out, int64_t row,
                    int64_t n_rows)
{
    log_values(s, stage[(*staged)++]);
    if (*staged == QBSIM_LOG_STAGE) {
        log_store(s, stage, *staged, out, row + 1 - *staged, n_rows);
        *staged = 0;
    }
}

void qb_sim_log(qb_sim *s, double *out, int64_t row, int64_t n_rows)
{
    double v[1][QB_LOG_N_SIGNALS];
    log_values(s, v[0]);
    log_store(s, v, 1, out, row, n_rows);
}

int qb_sim_run(const qb_sim_params *p, double *work, int64_t work_len, double *out, int64_t n_rows,
               int64_t *rows_done)
{
    return qb_sim_run_counted(p, work, work_len, out, n_rows, rows_done, NULL);
}

int qb_sim_run_counted(const qb_sim_params *p, double *work, int64_t work_len, double *out,
                       int64_t n_rows, int64_t *rows_done, int64_t *n_general)
{
    int64_t stats[QB_SIM_N_STATS];
    const int rc = qb_sim_run_stats(p, work, work_len, out, n_rows, rows_done, stats);
    if (n_general != NULL) {
        n_general[0] = stats[0];
        n_general[1] = stats[1];
    }
    return rc;
}

int qb_sim_run_stats(const qb_sim_params *p, double *work, int64_t work_len, double *out,
                     int64_t n_rows, int64_t *rows_done, int64_t *stats)
{
    return qbsim_run_opts(p, work, work_len, out, n_rows, rows_done, stats, 0u);
}

int qbsim_run_opts(const qb_sim_params *p, double *work, int64_t work_len, double *out, int64_t n_rows,
                   int64_t *rows_done, int64_t *stats, unsigned flags)
{
    qb_sim s;
    double stage[QBSIM_LOG_STAGE][QB_LOG_N_SIGNALS]; /* rows not yet stored (log_row) */
    int64_t row = 0, countdown;
    int rc, staged = 0;
    if (rows_done != NULL)
        *rows_done = 0;
    if (stats != NULL)
        memset(stats, 0, QB_SIM_N_STATS * sizeof *stats);
    if (out == NULL || (flags & ~QBSIM_RUN_KNOWN_FLAGS) != 0u)
        return QB_EINVAL;
    rc = qbsim_init_opts(&s, p, work, work_len, flags);
    if (rc != QB_OK)
        return rc;
    if (n_rows < qb_sim_n_rows(p))
        return QB_ESIZE;
    countdown = p->log_every;
    while (s.k < p->n_samples) {
        rc = qb_sim_step(&s);
        if (rc != QB_OK)
            break;
        if (--countdown == 0) { /* a counter, not k % log_every: no division per sample */
            log_row(&s, stage, &staged, out, row++, n_rows);
            countdown = p->log_every;
        }
    }
    log_store(&s, stage, staged, out, row - staged, n_rows);
    if (rows_done != NULL)
        *rows_done = row;
    if (stats != NULL)
        qb_sim_stats(&s, stats);
    return rc;
}

void qb_sim_stats(const qb_sim *s, int64_t *stats)
{
    int i;
    memset(stats, 0, QB_SIM_N_STATS * sizeof *stats);
    stats[0] = s->n_general[M];
    stats[1] = s->n_general[S];
    for (i = 0; s->adaptive && i < 3; ++i) {
        stats[2 + 2 * i] = s->n_ode[M][i];
        stats[3 + 2 * i] = s->n_ode[S][i];
    }
    if (s->adaptive) { /* periods the exact accelerator took (sim_expo.c) */
        stats[8] = s->expo[M].n_acc;
        stats[9] = s->expo[S].n_acc;
        stats[10] = s->expo[M].n_bound;
        stats[11] = s->expo[S].n_bound;
        stats[12] = s->expo[M].n_exact;
        stats[13] = s->expo[S].n_exact;
    }
}

/* A compile-time check (C99 has no static_assert): the public bound QB_SIM_STATE_MAX_BYTES
 * holds the state, so a caller's qb_sim_storage is always large enough. */
typedef char qbsim_state_fits_storage[sizeof(struct qb_sim) <= QB_SIM_STATE_MAX_BYTES ? 1 : -1];

int64_t qb_sim_state_size(void) { return (int64_t)sizeof(qb_sim); }

int64_t qb_sim_samples_done(const qb_sim *s) { return s->k; }

int qb_sim_run_chunk(qb_sim *s, double *out, int64_t max_rows, int64_t *rows_done)
{
    const qb_sim_params *p;
    double stage[QBSIM_LOG_STAGE][QB_LOG_N_SIGNALS]; /* rows not yet stored (log_row) */
    int64_t row = 0, countdown;
    int rc = QB_OK, staged = 0;
    if (rows_done != NULL)
        *rows_done = 0;
    if (s == NULL || out == NULL || max_rows < 1)
        return QB_EINVAL;
    p = s->p;
    /* the loop of qb_sim_run_stats, resumed at sample k: its countdown there is the periods
     * to the next multiple of log_every (one division per chunk, none per sample) */
    countdown = p->log_every - s->k % p->log_every;
    while (s->k < p->n_samples) {
        rc = qb_sim_step(s);
        if (rc != QB_OK)
            break;
        if (--countdown == 0) {
            log_row(s, stage, &staged, out, row++, max_rows);
            countdown = p->log_every;
            if (row == max_rows) /* pause after the row: the next chunk starts here */
                break;
        }
    }
    log_store(s, stage, staged, out, row - staged, max_rows);
    if (rows_done != NULL)
        *rows_done = row;
    return rc;
}

static const char *const SIGNAL_NAMES[QB_LOG_N_SIGNALS] = {
    "t", "th_m", "th_s", "om_m", "om_s", "enc_m", "enc_s", "acc_meas_m", "acc_meas_s",
    "v_est_m", "v_est_s", "tau_fb_m", "tau_fb_s", "tau_ff_m", "tau_ff_s", "tau_applied_m",
    "tau_applied_s", "tau_reac_m", "tau_reac_s", "rfob_m", "rfob_s", "th_int", "tau_op",
    "contact"};

const char *qb_sim_signal_name(int i)
{
    return i >= 0 && i < QB_LOG_N_SIGNALS ? SIGNAL_NAMES[i] : NULL;
}

/* (qb_sim_abi and the binding description: sim_abi.c) */
