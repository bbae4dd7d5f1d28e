/*
 * qbilateral/safety.h -- the safety layer between a controller and the actuators.
 *
 * Every torque that qbilateral sends to a drive passes through one of these blocks: in the
 * real-time runner (qbilateral-rt) and in every exported controller module.  The block sits
 * on both sides of the controller of one period:
 *
 *     sensors z --> qb_safety_check_sensors --(ok)--> controller step --> v
 *                          | (fault)                                      |
 *                          v                                              v
 *                   controller NOT stepped       qb_safety_limit(v) --> u --> actuators
 *
 * Sensor checks, per sensor i (qb_safety_check_sensors), in this order:
 *   1. z_i finite                                      else QB_FAULT_SENSOR_NONFINITE
 *   2. |z_i| <= sensor_abs_max[i]                      else QB_FAULT_SENSOR_RANGE
 *   3. |z_i[k] - z_i[k-1]| <= sensor_step_max[i]       else QB_FAULT_SENSOR_STEP
 *      (from the second accepted sample after init/reset on)
 * A limit of +INFINITY disables that check for that sensor (finiteness is always checked).
 *
 * Command limits, per actuator j (qb_safety_limit), applied to the controller output v:
 *   1. v_j finite                                      else QB_FAULT_COMMAND_NONFINITE
 *   2. u_j = clamp(v_j, -tau_max[j], +tau_max[j])                  (status QB_SAFETY_SATURATED)
 *   3. |u_j[k] - u_j[k-1]| <= tau_rate_max[j] * ts                  (status QB_SAFETY_RATE_LIMITED)
 *      u_j[-1] = 0 after init/reset, so a command is ramped in from zero at the rate limit.
 *
 * FAULT.  The first failing check latches a fault: from that sample on qb_safety_limit writes
 * u = 0 exactly (no ramp down: zero torque is the safe state of a torque-controlled drive),
 * qb_safety_check_sensors returns the fault code and does not update the stored previous
 * sensor values, and the caller must not step the controller with the bad sample (its state
 * stays the last good one).  The reason, the index of the sensor or actuator, the offending
 * value and the sample index are kept in the block (fields fault, fault_index, fault_value,
 * fault_sample; qb_safety_fault_name gives the reason's name).  The sensors are checked in
 * index order and the first failing check of the first failing sensor is the one recorded.  Only
 * qb_safety_reset clears a fault; it also forgets the previous sensor values and sets the
 * previous command to zero (so the torque ramps in again at the rate limit).
 *
 * Units: sensors in their own SI units (rad, rad/s^2, N m), limits in the same units;
 * tau_max [N m], tau_rate_max [N m/s], ts [s].
 *
 * Memory: the configuration is const data owned by the caller (it may live in flash); the
 * instance is caller-owned plain data of fixed size.  Nothing here allocates, keeps globals
 * or does I/O.  All functions are O(n_sensors + n_act).
 *
 * Inline forms: the two per-sample functions are implemented once, as the static inline
 * qb_safety_check_sensors_inline and qb_safety_limit_inline at the end of this header;
 * safety.c's qb_safety_check_sensors and qb_safety_limit are those calls with
 * cfg = blk->cfg.  A caller that wants the checks in its own translation unit (every
 * exported controller module) calls the inline forms with the address of its own static
 * const configuration: the compiler then sees the counts and the limits as constants, and
 * the controller's step becomes one function without calls.  Same code, same results.
 */
#ifndef QBILATERAL_SAFETY_H
#define QBILATERAL_SAFETY_H

#include <math.h> /* isfinite, fabs: used by the inline forms */

#ifdef __cplusplus
extern "C" {
#endif

#define QB_SAFETY_MAX_SENSORS 8
#define QB_SAFETY_MAX_ACT 2

/** Fault reasons (qb_safety.fault); 0 is "no fault". */
enum {
    QB_FAULT_NONE = 0,
    QB_FAULT_SENSOR_NONFINITE = 1,
    QB_FAULT_SENSOR_RANGE = 2,
    QB_FAULT_SENSOR_STEP = 3,
    QB_FAULT_COMMAND_NONFINITE = 4,
    QB_FAULT_EXTERNAL = 5 /* latched by the caller (qb_safety_trip): a lost link, a hw error */
};

/** Status bits returned by qb_safety_limit (of the period just limited). */
#define QB_SAFETY_SATURATED 1u    /* some |v_j| > tau_max[j]: clamped */
#define QB_SAFETY_RATE_LIMITED 2u /* some command step exceeded tau_rate_max[j] * ts */
#define QB_SAFETY_FAULT 4u        /* a fault is latched: u = 0 */

typedef struct {
    int n_sensors;                 /* 0 <= n_sensors <= QB_SAFETY_MAX_SENSORS */
    int n_act;                     /* 1 <= n_act <= QB_SAFETY_MAX_ACT */
    double ts;                     /* sample time [s], > 0 and finite */
    double sensor_abs_max[QB_SAFETY_MAX_SENSORS];  /* > 0, or +INFINITY (unchecked) */
    double sensor_step_max[QB_SAFETY_MAX_SENSORS]; /* > 0, or +INFINITY (unchecked) */
    double tau_max[QB_SAFETY_MAX_ACT];             /* > 0 and finite [N m] */
    double tau_rate_max[QB_SAFETY_MAX_ACT];        /* > 0 [N m/s], or +INFINITY (no rate limit) */
} qb_safety_config;

typedef struct {
    const qb_safety_config *cfg;
    double prev_z[QB_SAFETY_MAX_SENSORS];
    double prev_u[QB_SAFETY_MAX_ACT];
    int have_prev_z;
    int fault;          /* QB_FAULT_* of the latched fault, QB_FAULT_NONE when running */
    int fault_index;    /* sensor or actuator index of the fault (-1 for QB_FAULT_EXTERNAL) */
    double fault_value; /* the offending value (the step for QB_FAULT_SENSOR_STEP) */
    unsigned long long fault_sample; /* sample index of the fault: the value of `sample` when
                                        it was latched, i.e. the number of qb_safety_limit
                                        calls before the faulty sample's own */
    unsigned long long sample;       /* qb_safety_limit calls since init/reset (faulted ones too) */
    unsigned long long saturated_samples, rate_limited_samples;
} qb_safety;

/** Return codes of init (the same values as qb_ss: QB_OK 0, QB_EINVAL -1). */

/**
 * Bind a configuration and reset.  Returns -1 (QB_EINVAL), leaving *blk untouched, when a
 * count or a limit is out of the ranges above (NaN included) or a pointer is NULL; else 0.
 * Only the first n_sensors / n_act entries of the limit arrays are read.  A finite
 * tau_rate_max whose step tau_rate_max * ts underflows to 0 is refused too (it would hold
 * the command at zero for ever).  cfg must stay valid while the block is used.
 */
int qb_safety_init(qb_safety *blk, const qb_safety_config *cfg);

/** Clear a latched fault, forget the previous sensor values, previous command := 0,
 *  sample and the saturated/rate-limited counters := 0 (the configuration stays bound). */
void qb_safety_reset(qb_safety *blk);

/**
 * Check one sample of the n_sensors sensor values.  Returns QB_FAULT_NONE when every check
 * passes (the values become the previous sample), else the latched fault's code: the one
 * latched now, or the one latched earlier (a faulted block fails every sample).
 */
int qb_safety_check_sensors(qb_safety *blk, const double *z);

/**
 * Limit the controller output v[n_act] into the actuator command u[n_act] (v and u may be
 * the same array).  Latches QB_FAULT_COMMAND_NONFINITE on a non-finite v_j.  When a fault
 * is latched, u = 0 (and the status is QB_SAFETY_FAULT alone).  Returns the QB_SAFETY_*
 * status bits of this sample; saturated_samples / rate_limited_samples count the samples
 * with that bit.  Call it once per sample, after qb_safety_check_sensors (it counts them).
 */
unsigned qb_safety_limit(qb_safety *blk, const double *v, double *u);

/** Latch QB_FAULT_EXTERNAL (value: a caller's code) unless a fault is latched already. */
void qb_safety_trip(qb_safety *blk, double value);

/** A short constant name of a fault code ("sensor_nonfinite", ...; "none"; "unknown"). */
const char *qb_safety_fault_name(int fault);

/* ---------------------------------------------------------------------------------------
 * Inline forms: the implementation of qb_safety_check_sensors and qb_safety_limit.
 * cfg must be the configuration the block is bound to (blk->cfg); it is a parameter of its
 * own so that a caller passing the address of a static const configuration lets the
 * compiler read the counts and limits at compile time (a load through blk->cfg it could
 * not fold).  Neither function calls anything but isfinite/fabs (compiler builtins).
 */

/** Record a fault (reason, index, value) at the sample being processed. */
static inline void qb_safety_latch(qb_safety *blk, int fault, int index, double value)
{
    blk->fault = fault;
    blk->fault_index = index;
    blk->fault_value = value;
    blk->fault_sample = blk->sample; /* the sample being processed: qb_safety_limit counts it */
}

/** qb_safety_check_sensors with the bound configuration given (cfg == blk->cfg). */
static inline int qb_safety_check_sensors_inline(qb_safety *blk, const qb_safety_config *cfg, const double *z)
{
    int i;

    if (blk->fault != QB_FAULT_NONE)
        return blk->fault;
    for (i = 0; i < cfg->n_sensors; ++i) {
        const double zi = z[i];
        if (!isfinite(zi)) {
            qb_safety_latch(blk, QB_FAULT_SENSOR_NONFINITE, i, zi);
            return blk->fault;
        }
        /* fabs(zi) is finite here, so "<= +INFINITY" always holds: the check is off */
        if (!(fabs(zi) <= cfg->sensor_abs_max[i])) {
            qb_safety_latch(blk, QB_FAULT_SENSOR_RANGE, i, zi);
            return blk->fault;
        }
        if (blk->have_prev_z) {
            /* may overflow to +-inf for two huge values of opposite sign: then it is
             * refused by a finite bound and accepted by +INFINITY, as it should */
            const double step = zi - blk->prev_z[i];
            if (!(fabs(step) <= cfg->sensor_step_max[i])) {
                qb_safety_latch(blk, QB_FAULT_SENSOR_STEP, i, step);
                return blk->fault;
            }
        }
    }
    /* every sensor passed: only now does the sample become the reference of the next */
    for (i = 0; i < cfg->n_sensors; ++i)
        blk->prev_z[i] = z[i];
    blk->have_prev_z = 1;
    return QB_FAULT_NONE;
}

/** qb_safety_limit with the bound configuration given (cfg == blk->cfg); v and u may be the
 *  same array. */
static inline unsigned qb_safety_limit_inline(qb_safety *blk, const qb_safety_config *cfg, const double *v, double *u)
{
    const int n = cfg->n_act;
    unsigned status = 0u;
    int j;

    /* every v_j is checked before any u_j is written: v and u may be the same array */
    if (blk->fault == QB_FAULT_NONE)
        for (j = 0; j < n; ++j)
            if (!isfinite(v[j])) {
                qb_safety_latch(blk, QB_FAULT_COMMAND_NONFINITE, j, v[j]);
                break;
            }
    if (blk->fault != QB_FAULT_NONE) {
        for (j = 0; j < n; ++j) {
            u[j] = 0.0; /* exactly zero, no ramp down: the drive's safe state */
            blk->prev_u[j] = 0.0;
        }
        ++blk->sample;
        return QB_SAFETY_FAULT;
    }
    for (j = 0; j < n; ++j) {
        const double tmax = cfg->tau_max[j];
        const double dmax = cfg->tau_rate_max[j] * cfg->ts; /* +inf: no rate limit */
        const double prev = blk->prev_u[j];
        double uj = v[j];
        if (uj > tmax) {
            uj = tmax;
            status |= QB_SAFETY_SATURATED;
        } else if (uj < -tmax) {
            uj = -tmax;
            status |= QB_SAFETY_SATURATED;
        }
        /* prev and uj both lie in [-tmax, tmax], so prev +- dmax stays in it too */
        if (uj - prev > dmax) {
            uj = prev + dmax;
            status |= QB_SAFETY_RATE_LIMITED;
        } else if (prev - uj > dmax) {
            uj = prev - dmax;
            status |= QB_SAFETY_RATE_LIMITED;
        }
        u[j] = uj;
        blk->prev_u[j] = uj;
    }
    if (status & QB_SAFETY_SATURATED)
        ++blk->saturated_samples;
    if (status & QB_SAFETY_RATE_LIMITED)
        ++blk->rate_limited_samples;
    ++blk->sample;
    return status;
}

#ifdef __cplusplus
}
#endif
#endif /* QBILATERAL_SAFETY_H */
