/* Safety layer between a controller and the actuators; contract in qbilateral/safety.h. */
#include "qbilateral/safety.h"

#include <math.h>
#include <stddef.h>

/* A limit that may be +INFINITY (check disabled): > 0, not NaN. */
static int limit_ok(double x)
{
    return x > 0.0; /* false for NaN and for every x <= 0 */
}

int qb_safety_init(qb_safety *blk, const qb_safety_config *cfg)
{
    int i;

    if (blk == NULL || cfg == NULL)
        return -1;
    if (cfg->n_sensors < 0 || cfg->n_sensors > QB_SAFETY_MAX_SENSORS)
        return -1;
    if (cfg->n_act < 1 || cfg->n_act > QB_SAFETY_MAX_ACT)
        return -1;
    if (!(cfg->ts > 0.0) || !isfinite(cfg->ts))
        return -1;
    for (i = 0; i < cfg->n_sensors; ++i)
        if (!limit_ok(cfg->sensor_abs_max[i]) || !limit_ok(cfg->sensor_step_max[i]))
            return -1;
    for (i = 0; i < cfg->n_act; ++i) {
        if (!limit_ok(cfg->tau_max[i]) || !isfinite(cfg->tau_max[i]))
            return -1;
        /* the per-sample step tau_rate_max * ts must not underflow to 0: a zero step
         * would hold the command at 0 for ever while reporting "rate limited" */
        if (!limit_ok(cfg->tau_rate_max[i]) || !(cfg->tau_rate_max[i] * cfg->ts > 0.0))
            return -1;
    }
    blk->cfg = cfg;
    qb_safety_reset(blk);
    return 0;
}

void qb_safety_reset(qb_safety *blk)
{
    int i;

    for (i = 0; i < QB_SAFETY_MAX_SENSORS; ++i)
        blk->prev_z[i] = 0.0;
    for (i = 0; i < QB_SAFETY_MAX_ACT; ++i)
        blk->prev_u[i] = 0.0; /* the first command ramps in from zero */
    blk->have_prev_z = 0;
    blk->fault = QB_FAULT_NONE;
    blk->fault_index = -1;
    blk->fault_value = 0.0;
    blk->fault_sample = 0;
    blk->sample = 0;
    blk->saturated_samples = 0;
    blk->rate_limited_samples = 0;
}

/* The per-sample functions are the header's inline forms (one implementation, also inlined
 * by every exported module), called with the block's bound configuration. */
int qb_safety_check_sensors(qb_safety *blk, const double *z)
{
    return qb_safety_check_sensors_inline(blk, blk->cfg, z);
}

unsigned qb_safety_limit(qb_safety *blk, const double *v, double *u)
{
    return qb_safety_limit_inline(blk, blk->cfg, v, u);
}

void qb_safety_trip(qb_safety *blk, double value)
{
    if (blk->fault == QB_FAULT_NONE)
        qb_safety_latch(blk, QB_FAULT_EXTERNAL, -1, value);
}

const char *qb_safety_fault_name(int fault)
{
    switch (fault) {
    case QB_FAULT_NONE:
        return "none";
    case QB_FAULT_SENSOR_NONFINITE:
        return "sensor_nonfinite";
    case QB_FAULT_SENSOR_RANGE:
        return "sensor_range";
    case QB_FAULT_SENSOR_STEP:
        return "sensor_step";
    case QB_FAULT_COMMAND_NONFINITE:
        return "command_nonfinite";
    case QB_FAULT_EXTERNAL:
        return "external";
    default:
        return "unknown";
    }
}
