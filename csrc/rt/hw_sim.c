/*
 * The simulated plant of the runner (--hw sim): the hardware-in-the-loop stand-in.
 *
 * The plant is the simulator's own (docs/sim.md), run plant-only (sim.h qb_sim_init_plant /
 * qb_sim_plant_step / qb_sim_plant_sensors): the same rigid rotors, drives with delay,
 * saturation and lag, encoders and accelerometers (with the same noise streams), the
 * operator on the master and the environment on the slave, and the same integrator (RK4
 * with `timing.substeps` steps per period: its fast paths, the split at wall contact, the
 * accelerometer filter's exact update), so that there is no second copy of the physics
 * here: this file maps the settings to qb_sim_params and the hardware ABI to the plant
 * calls.  Driven with the commands an offline run computes (timing.integrator = "rk4"), it
 * reads that run's sensors bit for bit.  RK4, not the simulator's default adaptive
 * integrator: in a real-time loop the stand-in needs the same bounded work every period.  Both sides are integrated; only the sides in cfg->sides are read and
 * commanded (the other side's drive gets 0 N m and its readings are 0).
 *
 * Settings: "key=value" items separated by commas or blanks, keys as in the scenario
 * schema (docs/scenario-schema.md); qb_hw_sim_help lists them with their defaults.
 * No allocation: one static instance (the qb_sim state and its workspace included).
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qbilateral/sim.h"
#include "rt.h"

#define MAX_SUBSTEPS 64
#define MAX_DELAY 64
/* Doubles of qb_sim workspace: enough for MAX_SUBSTEPS, MAX_DELAY and one sine (the
 * largest settings), checked against qb_sim_workspace_len at open. */
#define WORK_LEN 16384

enum { M = QB_HW_MASTER, S = QB_HW_SLAVE };

typedef struct {
    /* settings */
    double inertia[2], damping[2], coulomb[2], coulomb_velocity[2], theta0[2], omega0[2];
    double act_delay, lag_cutoff_hz, torque_limit;
    double counts_per_rev;
    double acc_radius, acc_noise, acc_bias, acc_drift, acc_bw, acc_range, acc_bits, acc_gravity,
        acc_phi0;
    double op_stiffness, op_damping, op_inertia, op_damping_intended;
    double mo_type, mo_amplitude, mo_frequency, mo_offset, mo_start, mo_press, mo_approach,
        mo_hold, mo_release, mo_rest;
    double env_type, env_position, env_stiffness, env_damping, env_exponent, env_no_pull;
    double substeps, seed;
    /* the simulator's parameters and its plant-only state (sim.h) */
    unsigned sides;
    qb_sim_params par;
    qb_sim_storage state;
    double work[WORK_LEN];
    int open;
} sim_plant;

/* The controller qb_sim_params must hold: a plant-only run does not use it. */
static const double NO_CTRL_D[2] = {0.0, 0.0}, NO_CTRL_L[4] = {0.0, 0.0, 0.0, 0.0};

static sim_plant plant;

/* ------------------------------------------------------------------------ settings ---- */

typedef struct {
    const char *key;
    size_t off;       /* offsetof(sim_plant, field) */
    double def;
    const char *choices; /* NULL: a number; else "a|b|c" mapping to 0, 1, 2 */
    const char *help;
    double lo, hi;    /* valid range of a number (the bounds of qbilateral._errors.QUANTITIES) */
    int zero_ok;      /* 0 is valid too (it means "none"), below lo */
    const char *unit; /* of the range, for the message */
} setting;

/* The ranges: those of the scenario keys (qbilateral._errors.QUANTITIES, checked by
 * qbilateral.sim.config), physical ones with decades of margin, chosen so that no product
 * the plant forms overflows or loses every digit (J = 1e-320 or B = 1e308 did). */
#define R_INERTIA 1e-12, 1e6, 0, "kg m^2"
#define R_INERTIA0 1e-12, 1e6, 1, "kg m^2"
#define R_DAMPING 1e-12, 1e6, 1, "N m s/rad"
#define R_STIFF 1e-12, 1e12, 0, "N m/rad"
#define R_STIFF0 1e-12, 1e12, 1, "N m/rad"
#define R_TORQUE0 1e-9, 1e6, 1, "N m"
#define R_TLIMIT 0.0, 1e6, 0, "N m"
#define R_SPEEDSCALE 1e-9, 1e9, 0, "rad/s"
#define R_ANGLE -1e6, 1e6, 0, "rad"
#define R_SPEED -1e9, 1e9, 0, "rad/s"
#define R_HZ 1e-6, 1e8, 0, "Hz"
#define R_HZ0 1e-6, 1e8, 1, "Hz"
#define R_LENGTH 1e-6, 1e3, 0, "m"
#define R_G -1e3, 1e3, 0, "g"
#define R_GPOS 1e-6, 1e12, 0, "g"
#define R_GDENS 1e-15, 1e3, 1, "g"
#define R_DURATION 1e-9, 1e6, 0, "s"
#define R_TIME0 1e-9, 1e6, 1, "s"
#define R_EXPONENT 1e-3, 10.0, 0, ""
#define R_COUNT(lo, hi) lo, hi, 0, INTEGER
#define R_NONE 0.0, 0.0, 0, ""
static const char INTEGER[] = "(an integer)";

#define F(field) offsetof(sim_plant, field)
static const setting SETTINGS[] = {
    {"plant.master.inertia", F(inertia[0]), 5.1e-5, NULL, "[kg m^2] J, rotor inertia", R_INERTIA},
    {"plant.master.damping", F(damping[0]), 1.77e-4, NULL, "[N m s/rad] B, viscous friction", R_DAMPING},
    {"plant.master.coulomb", F(coulomb[0]), 0.0, NULL, "[N m] tau_c, Coulomb friction", R_TORQUE0},
    {"plant.master.coulomb_velocity", F(coulomb_velocity[0]), 1e-3, NULL, "[rad/s] v_c, Coulomb step width", R_SPEEDSCALE},
    {"plant.master.theta0", F(theta0[0]), 0.0, NULL, "[rad] initial angle", R_ANGLE},
    {"plant.master.omega0", F(omega0[0]), 0.0, NULL, "[rad/s] initial speed", R_SPEED},
    {"plant.slave.inertia", F(inertia[1]), 5.1e-5, NULL, "[kg m^2] J, rotor inertia", R_INERTIA},
    {"plant.slave.damping", F(damping[1]), 1.77e-4, NULL, "[N m s/rad] B, viscous friction", R_DAMPING},
    {"plant.slave.coulomb", F(coulomb[1]), 0.0, NULL, "[N m] tau_c, Coulomb friction", R_TORQUE0},
    {"plant.slave.coulomb_velocity", F(coulomb_velocity[1]), 1e-3, NULL, "[rad/s] v_c, Coulomb step width", R_SPEEDSCALE},
    {"plant.slave.theta0", F(theta0[1]), 0.0, NULL, "[rad] initial angle", R_ANGLE},
    {"plant.slave.omega0", F(omega0[1]), 0.0, NULL, "[rad/s] initial speed", R_SPEED},
    {"actuator.delay_samples", F(act_delay), 1, NULL, "[samples] d, 0..64", R_COUNT(0, MAX_DELAY)},
    {"actuator.lag_cutoff_hz", F(lag_cutoff_hz), 1500.0, NULL, "[Hz] first-order lag cutoff; 0 = no lag", R_HZ0},
    {"actuator.torque_limit", F(torque_limit), 2.23, NULL, "[N m] saturation; 0 = none", R_TLIMIT},
    {"encoder.counts_per_rev", F(counts_per_rev), 1048576, NULL, "[counts/rev] 0 = ideal", R_COUNT(0, 9007199254740992.0)},
    {"accelerometer.radius", F(acc_radius), 0.05, NULL, "[m] r, mounting radius", R_LENGTH},
    {"accelerometer.noise_density_g", F(acc_noise), 110e-6, NULL, "[g/sqrt(Hz)] noise density", R_GDENS},
    {"accelerometer.bias_g", F(acc_bias), 0.0, NULL, "[g] constant bias", R_G},
    {"accelerometer.bias_drift_g", F(acc_drift), 0.0, NULL, "[g/sqrt(s)] bias random walk", R_GDENS},
    {"accelerometer.bandwidth_hz", F(acc_bw), 2500.0, NULL, "[Hz] bandwidth", R_HZ},
    {"accelerometer.range_g", F(acc_range), 1.7, NULL, "[g] full-scale range", R_GPOS},
    {"accelerometer.adc_bits", F(acc_bits), 12, NULL, "[bits] ADC resolution; 0 = no ADC", R_COUNT(0, 52)},
    {"accelerometer.gravity", F(acc_gravity), 0, NULL, "[unitless] 1: adds G cos(th + phi0)", R_COUNT(0, 1)},
    {"accelerometer.phi0", F(acc_phi0), 0.0, NULL, "[rad] phi0, mounting angle (gravity term)", R_ANGLE},
    {"operator.stiffness", F(op_stiffness), 2.0, NULL, "[N m/rad] Kh", R_STIFF0},
    {"operator.damping", F(op_damping), 0.05, NULL, "[N m s/rad] Dh", R_DAMPING},
    {"operator.inertia", F(op_inertia), 0.0, NULL, "[kg m^2] Jh", R_INERTIA0},
    {"operator.damping_to", F(op_damping_intended), 1, "ground|intended", "[name] Dh acts on", R_NONE},
    {"operator.motion.type", F(mo_type), 0, "sine|press|none", "[name] the motion", R_NONE},
    {"operator.motion.amplitude", F(mo_amplitude), 0.5, NULL, "[rad] sine: amplitude", R_ANGLE},
    {"operator.motion.frequency", F(mo_frequency), 0.5, NULL, "[Hz] sine: frequency", R_HZ0},
    {"operator.motion.offset", F(mo_offset), 0.0, NULL, "[rad] sine: offset", R_ANGLE},
    {"operator.motion.theta_start", F(mo_start), 0.0, NULL, "[rad] press: start angle", R_ANGLE},
    {"operator.motion.theta_press", F(mo_press), 0.3, NULL, "[rad] press: pressed angle", R_ANGLE},
    {"operator.motion.approach_time", F(mo_approach), 1.0, NULL, "[s] press: approach", R_DURATION},
    {"operator.motion.hold_time", F(mo_hold), 1.0, NULL, "[s] press: hold", R_TIME0},
    {"operator.motion.release_time", F(mo_release), 1.0, NULL, "[s] press: release", R_DURATION},
    {"operator.motion.rest_time", F(mo_rest), 0.5, NULL, "[s] press: rest", R_TIME0},
    {"environment.type", F(env_type), 1, "none|kelvin_voigt|hunt_crossley", "[name] the wall's law", R_NONE},
    {"environment.position", F(env_position), 0.2, NULL, "[rad] th_w, wall position", R_ANGLE},
    {"environment.stiffness", F(env_stiffness), 50.0, NULL, "[N m/rad] Ke (hunt_crossley: N m/rad^n)", R_STIFF},
    {"environment.damping", F(env_damping), 0.1, NULL, "[N m s/rad] De (hunt_crossley: N m s/rad^(n+1))", R_DAMPING},
    {"environment.exponent", F(env_exponent), 1.5, NULL, "[unitless] n, hunt_crossley exponent", R_EXPONENT},
    {"environment.no_pull", F(env_no_pull), 1, NULL, "[unitless] 1: never pulls", R_COUNT(0, 1)},
    {"timing.substeps", F(substeps), 10, NULL, "[unitless] RK4 steps per period, 1..64", R_COUNT(1, MAX_SUBSTEPS)},
    {"noise.seed", F(seed), 1, NULL, "[unitless] accelerometer noise seed", R_COUNT(0, 1.8e19)},
};
#undef F
#define N_SETTINGS (sizeof SETTINGS / sizeof SETTINGS[0])

/* The default of a setting as text: a choice by its name, an integer-valued default as an
 * integer (1048576, not %g's 1.04858e+06), any other number in the fewest digits that read
 * back as exactly that double (what the user would type to get the default). */
static void format_default(const setting *s, char *buf, size_t len)
{
    int prec;
    if (s->choices != NULL) {
        const char *c = s->choices;
        int idx = (int)s->def;
        size_t n;
        while (idx-- > 0 && strchr(c, '|') != NULL)
            c = strchr(c, '|') + 1;
        n = strchr(c, '|') != NULL ? (size_t)(strchr(c, '|') - c) : strlen(c);
        snprintf(buf, len, "%.*s", (int)n, c);
        return;
    }
    if (s->def == floor(s->def) && fabs(s->def) < 9007199254740992.0) { /* exact below 2^53 */
        snprintf(buf, len, "%.0f", s->def);
        return;
    }
    for (prec = 1; prec < 17; ++prec) {
        snprintf(buf, len, "%.*g", prec, s->def);
        if (strtod(buf, NULL) == s->def)
            return;
    }
    snprintf(buf, len, "%.17g", s->def);
}

/* Prints one line per setting: key, default, "[unit] meaning" (choices: their list), in
 * columns as wide as the longest key and default (two passes over the table, no allocation). */
void qb_hw_sim_help(FILE *f)
{
    char val[40];
    size_t i, wkey = 0, wval = 0;
    for (i = 0; i < N_SETTINGS; ++i) {
        format_default(&SETTINGS[i], val, sizeof val);
        if (strlen(SETTINGS[i].key) > wkey)
            wkey = strlen(SETTINGS[i].key);
        if (strlen(val) > wval)
            wval = strlen(val);
    }
    for (i = 0; i < N_SETTINGS; ++i) {
        const setting *s = &SETTINGS[i];
        format_default(s, val, sizeof val);
        if (s->choices != NULL)
            fprintf(f, "  %-*s  %-*s  %s: %s\n", (int)wkey, s->key, (int)wval, val, s->help, s->choices);
        else
            fprintf(f, "  %-*s  %-*s  %s\n", (int)wkey, s->key, (int)wval, val, s->help);
    }
}

static int choice_index(const char *choices, const char *v)
{
    int idx = 0;
    const char *c = choices;
    size_t len = strlen(v);
    for (;;) {
        const char *bar = strchr(c, '|');
        size_t n = bar != NULL ? (size_t)(bar - c) : strlen(c);
        if (n == len && strncmp(c, v, n) == 0)
            return idx;
        if (bar == NULL)
            return -1;
        c = bar + 1;
        ++idx;
    }
}

static int apply_setting(const char *item, char *err, size_t err_len)
{
    char key[128];
    const char *eq = strchr(item, '=');
    size_t i, klen;
    if (eq == NULL || eq == item || (klen = (size_t)(eq - item)) >= sizeof key) {
        snprintf(err, err_len, "simulated plant: '%s' is not KEY=VALUE", item);
        return -1;
    }
    memcpy(key, item, klen);
    key[klen] = '\0';
    for (i = 0; i < N_SETTINGS; ++i) {
        const setting *s = &SETTINGS[i];
        double *dst = (double *)((char *)&plant + s->off);
        if (strcmp(s->key, key) != 0)
            continue;
        if (s->choices != NULL) {
            int idx = choice_index(s->choices, eq + 1);
            if (idx < 0) {
                snprintf(err, err_len, "simulated plant: %s must be one of %s, not '%s'", key, s->choices,
                         eq + 1);
                return -1;
            }
            *dst = idx;
        } else {
            char *end;
            double v;
            errno = 0;
            v = strtod(eq + 1, &end);
            if (s->unit == INTEGER && (end == eq + 1 || *end != '\0' || !(v >= s->lo && v <= s->hi) || v != floor(v))) {
                snprintf(err, err_len, "simulated plant: --sim %s must be an integer in [%.17g, %.17g], got '%.40s'", key,
                         s->lo, s->hi, eq + 1);
                return -1;
            }
            if (end == eq + 1 || *end != '\0' || !isfinite(v) || errno == ERANGE ||
                !((s->zero_ok && v == 0.0) || (v >= s->lo && v <= s->hi))) {
                snprintf(err, err_len, "simulated plant: --sim %s must be %sa number in [%g, %g]%s%s, got '%.40s'", key,
                         s->zero_ok ? "0 or " : "", s->lo, s->hi, s->unit[0] ? " " : "", s->unit, eq + 1);
                return -1;
            }
            *dst = v + 0.0; /* -0.0 -> 0.0 */
        }
        return 0;
    }
    snprintf(err, err_len, "simulated plant: unknown setting '%s' (qbilateral-rt --sim-help lists them)", key);
    return -1;
}

static int parse_settings(const char *args, char *err, size_t err_len)
{
    size_t i;
    char item[256];
    for (i = 0; i < N_SETTINGS; ++i)
        *(double *)((char *)&plant + SETTINGS[i].off) = SETTINGS[i].def;
    while (args != NULL && *args != '\0') {
        size_t n = strcspn(args, ", \t\n");
        if (n > 0) {
            if (n >= sizeof item) {
                snprintf(err, err_len, "simulated plant: setting too long");
                return -1;
            }
            memcpy(item, args, n);
            item[n] = '\0';
            if (apply_setting(item, err, err_len) != 0)
                return -1;
        }
        args += n;
        if (*args != '\0')
            ++args;
    }
    return 0;
}

static int is_int_in(double v, double lo, double hi) { return v == floor(v) && v >= lo && v <= hi; }

/* ------------------------------------------------------------------------- the ABI ---- */

static int sim_open(const qb_hw_config *cfg, void **handle, char *err, size_t err_len)
{
    sim_plant *p = &plant;
    const double pi = 3.141592653589793238462643383279;
    qb_sim_params *q;
    int64_t len;
    int i;
    if (p->open) {
        snprintf(err, err_len, "simulated plant: already open");
        return -1;
    }
    if (cfg == NULL || !(cfg->period > 0.0) || (cfg->sides & 3u) == 0) {
        snprintf(err, err_len, "simulated plant: bad configuration");
        return -1;
    }
    if (parse_settings(cfg->args, err, err_len) != 0)
        return -1;
    for (i = 0; i < 2; ++i) {
        if (!(p->inertia[i] > 0.0) || !(p->damping[i] >= 0.0) || !(p->coulomb[i] >= 0.0) ||
            !(p->coulomb_velocity[i] > 0.0)) {
            snprintf(err, err_len, "simulated plant: plant.%s needs inertia > 0, damping >= 0, coulomb >= 0, "
                     "coulomb_velocity > 0", i == M ? "master" : "slave");
            return -1;
        }
    }
    if (!is_int_in(p->act_delay, 0, MAX_DELAY) || !(p->lag_cutoff_hz >= 0.0) || !(p->torque_limit >= 0.0)) {
        snprintf(err, err_len, "simulated plant: actuator.delay_samples in 0..%d, lag_cutoff_hz >= 0, "
                 "torque_limit >= 0", MAX_DELAY);
        return -1;
    }
    if (!is_int_in(p->substeps, 1, MAX_SUBSTEPS) || !is_int_in(p->counts_per_rev, 0, 9007199254740992.0) ||
        !is_int_in(p->acc_bits, 0, 52) || !is_int_in(p->seed, 0, 1.8e19) ||
        !(p->op_stiffness >= 0.0) || !(p->op_damping >= 0.0) || !(p->op_inertia >= 0.0) ||
        !(p->mo_approach > 0.0) || !(p->mo_release > 0.0) || !(p->mo_hold >= 0.0) || !(p->mo_rest >= 0.0) ||
        !(p->env_exponent > 0.0) || !(p->mo_frequency >= 0.0)) {
        snprintf(err, err_len, "simulated plant: a setting is out of range (timing.substeps 1..%d, "
                 "integer counts, adc_bits 0..52, non-negative operator values, positive times)",
                 MAX_SUBSTEPS);
        return -1;
    }
    p->sides = cfg->sides & 3u;
    q = &p->par;
    memset(q, 0, sizeof *q);
    q->ts = cfg->period;
    q->n_samples = INT64_MAX; /* the runner decides when to stop */
    q->substeps = (int)p->substeps;
    q->integrator = QB_INTEGRATOR_RK4;
    q->log_every = 1;
    for (i = 0; i < 2; ++i) {
        q->rotor[i].inertia = p->inertia[i];
        q->rotor[i].damping = p->damping[i];
        q->rotor[i].coulomb = p->coulomb[i];
        q->rotor[i].coulomb_velocity = p->coulomb_velocity[i];
        q->rotor[i].friction_model = QB_FRICTION_TANH;
        q->theta0[i] = p->theta0[i];
        q->omega0[i] = p->omega0[i];
        q->nominal_inertia[i] = p->inertia[i]; /* (the unused observers need valid values) */
    }
    q->actuator.delay_samples = (int)p->act_delay;
    q->actuator.lag_cutoff = 2.0 * pi * p->lag_cutoff_hz;
    q->actuator.torque_limit = p->torque_limit;
    q->encoder.q = p->counts_per_rev > 0 ? 2.0 * pi / p->counts_per_rev : 0.0;
    q->accel.radius = p->acc_radius;
    q->accel.noise_density_g = p->acc_noise;
    q->accel.bias_g = p->acc_bias;
    q->accel.bias_drift_g = p->acc_drift;
    q->accel.bandwidth_hz = p->acc_bw;
    q->accel.range_g = p->acc_range;
    q->accel.adc_bits = (int)p->acc_bits;
    q->accel.gravity = p->acc_gravity != 0.0;
    q->accel.phi0 = p->acc_phi0;
    q->pd_cutoff = q->rfob_cutoff = 1.0; /* unused observers */
    q->op.stiffness = p->op_stiffness;
    q->op.damping = p->op_damping;
    q->op.inertia = p->op_inertia;
    q->op.damping_intended = p->op_damping_intended;
    q->op.torque.type = QB_SIGNAL_ZERO;
    if (p->mo_type == 0) {
        q->op.motion.type = QB_SIGNAL_SINES;
        q->op.motion.n_sines = 1;
        q->op.motion.amplitude[0] = p->mo_amplitude;
        q->op.motion.omega[0] = 2.0 * pi * p->mo_frequency;
        q->op.motion.phase[0] = 0.0;
        q->op.motion.offset = p->mo_offset;
    } else if (p->mo_type == 1) {
        q->op.motion.type = QB_SIGNAL_PRESS;
        q->op.motion.x0 = p->mo_start;
        q->op.motion.x1 = p->mo_press;
        q->op.motion.t_approach = p->mo_approach;
        q->op.motion.t_hold = p->mo_hold;
        q->op.motion.t_release = p->mo_release;
        q->op.motion.t_rest = p->mo_rest;
    } else {
        q->op.motion.type = QB_SIGNAL_ZERO;
    }
    q->env.type = (int)p->env_type;
    q->env.no_pull = p->env_no_pull != 0.0;
    q->env.position = p->env_position;
    q->env.stiffness = p->env_stiffness;
    q->env.damping = p->env_damping;
    q->env.exponent = p->env_exponent;
    q->ctrl.n_states = 0;
    q->ctrl.n_in = 1;
    q->ctrl.D = NO_CTRL_D;
    q->ctrl.L = NO_CTRL_L;
    q->seed = (uint64_t)p->seed; /* the accelerometer noise streams of qb_sim */
    len = qb_sim_workspace_len(q);
    if (len < 0 || len > WORK_LEN) {
        snprintf(err, err_len, "simulated plant: the settings need %lld doubles of workspace (at most %d)",
                 (long long)len, WORK_LEN);
        return -1;
    }
    if (qb_sim_init_plant((qb_sim *)&p->state, q, p->work, WORK_LEN) != QB_OK) {
        snprintf(err, err_len, "simulated plant: a block refused its parameters");
        return -1;
    }
    p->open = 1;
    *handle = p;
    return 0;
}

static int sim_read(void *handle, int64_t t_ns, qb_hw_sample *out)
{
    sim_plant *p = (sim_plant *)handle;
    double enc[2], acc[2];
    int i;
    (void)t_ns;
    qb_sim_plant_sensors((const qb_sim *)&p->state, enc, acc);
    for (i = 0; i < 2; ++i) {
        const int mine = (p->sides & (1u << i)) != 0;
        out->th[i] = mine ? enc[i] : 0.0;
        out->acc[i] = mine ? acc[i] : 0.0;
    }
    return 0;
}

static int sim_write(void *handle, int64_t t_ns, const double tau[2])
{
    sim_plant *p = (sim_plant *)handle;
    double cmd[2];
    int i;
    (void)t_ns;
    for (i = 0; i < 2; ++i) /* a side this process does not drive gets no torque */
        cmd[i] = (p->sides & (1u << i)) ? tau[i] : 0.0;
    return qb_sim_plant_step((qb_sim *)&p->state, cmd) == QB_OK ? 0 : -2; /* -2: diverged */
}

static void sim_close(void *handle)
{
    sim_plant *p = (sim_plant *)handle;
    if (p != NULL)
        p->open = 0;
}

const qb_hw_ops qb_hw_sim_ops = {sim_open, sim_read, sim_write, sim_close};
