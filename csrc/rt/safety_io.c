/*
 * qbilateral-rt: the safety layer of the loop (docs/deploy.md "Safety layer"), built from
 * two qbilateral/safety.h blocks (the checks themselves are the block's, csrc/src/safety.c):
 *
 *   device sensors --> [dev block: finite, |z| <= max, |dz| <= step max] --+
 *   peer values ----> [peer block: the same, from the link] ---------------+--> controller
 *   controller v --> watchdog output --> [dev block: finite, clamp tau_max,
 *                                          rate limit] --> hardware write
 *
 * Only the sensors the controller reads are checked (a device without accelerometers may
 * report anything there; the controller never sees it).  Limits per kind: th (rad),
 * acc (rad/s^2), f (the peer's force estimate, N m).  The torque of each side this process
 * drives is limited to +-tau_max [N m] and its change to tau_rate_max * period.
 *
 * Why the limit comes after the link watchdog's output: the hardware must never receive an
 * unlimited command, also not the watchdog's switch from zero back to the controller's
 * output at a resume; limited after it, that switch ramps in at the rate limit.  Entering
 * the watchdog's zero-torque state cuts the torque at once (qb_rt_safety_cut) instead of
 * ramping it down: zero is the safe state.
 *
 * The peer's values: while the watchdog is RUNNING they are checked like the device's.
 * While it is SAFE there is no continuous stream to compare a step with (frames were lost,
 * the peer moved): the peer block is reset before each check, so the values get the
 * finiteness and range checks only, and the step check restarts from the last SAFE period.
 *
 * A failing check latches the fault (the peer block's trips the device block, so the torque
 * is zero either way), and it is recorded here with the period's sensor values, the
 * controller output (NaN when the controller was not stepped) and the last torque written.
 * Nothing here allocates or does I/O except qb_rt_safety_json (after the loop).
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "qbilateral/safety.h"
#include "rt.h"

enum { KIND_ACC = 0, KIND_TH = 1, KIND_F = 2 };

static int z_kind(int k) { return k == QB_Z_ACC_M || k == QB_Z_ACC_S ? KIND_ACC : k == QB_Z_F_M || k == QB_Z_F_S ? KIND_F : KIND_TH; }
static int z_side(int k) { return k == QB_Z_ACC_M || k == QB_Z_TH_M || k == QB_Z_F_M ? QB_HW_MASTER : QB_HW_SLAVE; }

int qb_rt_safety_setup(qb_rt_runner *r)
{
    qb_rt_safety *S = &r->safety;
    const qb_rt_options *o = &r->opt;
    const int link = o->role != ROLE_LOCAL;
    const double abs_max[3] = {o->acc_max, o->th_max, o->f_max};
    const double step_max[3] = {o->acc_step_max, o->th_step_max, o->f_step_max};
    const double tau_max = o->tau_max > 0.0 ? o->tau_max : r->coef.tau_max;
    int k, i, j;
    memset(S, 0, sizeof *S);
    S->fault_z = S->fault_act = -1;
    S->dev_cfg.ts = S->peer_cfg.ts = o->period_s;
    for (k = 0; k < QB_Z_N; ++k) {
        int used = 0;
        for (i = 0; i < r->coef.n_in; ++i)
            used |= r->coef.L[i * QB_Z_N + k] != 0.0;
        if (used) {
            const int peer = link && z_side(k) != r->own;
            qb_safety_config *c = peer ? &S->peer_cfg : &S->dev_cfg;
            int *idx = peer ? S->peer_z : S->dev_z;
            idx[c->n_sensors] = k;
            c->sensor_abs_max[c->n_sensors] = abs_max[z_kind(k)];
            c->sensor_step_max[c->n_sensors] = step_max[z_kind(k)];
            c->n_sensors++;
        }
    }
    S->dev_cfg.n_act = link ? 1 : 2;
    S->act[0] = link ? r->own : QB_HW_MASTER;
    S->act[1] = QB_HW_SLAVE;
    for (j = 0; j < QB_SAFETY_MAX_ACT; ++j) {
        S->dev_cfg.tau_max[j] = S->peer_cfg.tau_max[j] = tau_max;
        S->dev_cfg.tau_rate_max[j] = S->peer_cfg.tau_rate_max[j] = o->tau_rate_max;
    }
    S->peer_cfg.n_act = 1; /* the peer block limits nothing; the count must be valid */
    for (i = 0; i < S->peer_cfg.n_sensors; ++i)
        S->peer_step_base[i] = S->peer_cfg.sensor_step_max[i];
    if (qb_safety_init(&S->dev, &S->dev_cfg) != 0 || qb_safety_init(&S->peer, &S->peer_cfg) != 0) {
        qb_rt_say("qbilateral-rt: error: the safety block refused its limits (tau_max %g N m, tau_rate_max %g N m/s "
                  "at a period of %g s)", tau_max, o->tau_rate_max, o->period_s);
        return EXIT_USAGE;
    }
    return 0;
}

static void record(qb_rt_runner *r, int fault, const char *where, int z_index, int act, double value,
                   const double *z, const double *v)
{
    qb_rt_safety *S = &r->safety;
    int k;
    if (S->fault != QB_FAULT_NONE)
        return;
    S->fault = fault;
    S->where = where;
    S->fault_z = z_index;
    S->fault_act = act;
    S->fault_value = value;
    S->fault_step = r->step_index;
    for (k = 0; k < QB_Z_N; ++k)
        S->fault_zvec[k] = z[k];
    S->fault_v[0] = v != NULL ? v[0] : NAN;
    S->fault_v[1] = v != NULL ? v[1] : NAN;
    S->fault_prev_tau[0] = r->last_tau[0];
    S->fault_prev_tau[1] = r->last_tau[1];
}

int qb_rt_safety_sensors(qb_rt_runner *r, const double *z, int peer_continuous)
{
    qb_rt_safety *S = &r->safety;
    double zz[QB_SAFETY_MAX_SENSORS];
    int i, f;
    for (i = 0; i < S->dev_cfg.n_sensors; ++i)
        zz[i] = z[S->dev_z[i]];
    f = qb_safety_check_sensors(&S->dev, zz);
    if (f != QB_FAULT_NONE) {
        record(r, f, "device", S->dev.fault_index >= 0 ? S->dev_z[S->dev.fault_index] : -1, -1, S->dev.fault_value,
               z, NULL);
        return f;
    }
    if (S->peer_cfg.n_sensors == 0)
        return QB_FAULT_NONE;
    /* The step limit holds per period of the peer's stream: a frame after lost or late ones
     * spans n periods since the value checked last and may move n times as far (a genuine
     * 16 ms gap under the watchdog's timeout moved th by 0.05 rad and faulted a good run).
     * n is the larger of two counts: the peer's clock, ceil(dt / period) of the send times
     * (a device moves in wall time, also while the peer's loop stalls), and the peer's
     * periods, the sequence numbers' difference (one frame per period of its loop: a loop
     * that catches up on late periods samples several within one period of wall time, and a
     * simulated device moves one period per sample; by the clock alone 4 such periods after a
     * lost frame were n = 1 and faulted a good run).  The periods' count is capped at the
     * watchdog's timeout in periods: a gap longer than that is a new start (SAFE first,
     * below), not a span of the stream.  The block reads its configuration at each check,
     * so the runner scales the limits it owns; n = 1 when no new frame came. */
    {
        double n = 1.0;
        if (r->have_remote && S->peer_send_ns != 0 && r->remote_send_ns > S->peer_send_ns)
            n = ceil((double)(r->remote_send_ns - S->peer_send_ns) / (1e9 * r->opt.period_s) - 1e-6);
        if (r->have_remote && S->peer_send_ns != 0 && r->remote_seq > S->peer_seq) {
            const double np = fmin((double)(r->remote_seq - S->peer_seq), ceil(r->opt.wd_timeout_s / r->opt.period_s));
            n = fmax(n, np);
        }
        if (n < 1.0)
            n = 1.0;
        if (r->have_remote) {
            S->peer_send_ns = r->remote_send_ns;
            S->peer_seq = r->remote_seq;
        }
        for (i = 0; i < S->peer_cfg.n_sensors; ++i)
            S->peer_cfg.sensor_step_max[i] = S->peer_step_base[i] * n; /* inf stays inf */
    }
    if (!peer_continuous && S->peer.fault == QB_FAULT_NONE)
        qb_safety_reset(&S->peer);
    for (i = 0; i < S->peer_cfg.n_sensors; ++i)
        zz[i] = z[S->peer_z[i]];
    f = qb_safety_check_sensors(&S->peer, zz);
    if (f != QB_FAULT_NONE) {
        record(r, f, "link", S->peer.fault_index >= 0 ? S->peer_z[S->peer.fault_index] : -1, -1,
               S->peer.fault_value, z, NULL);
        qb_safety_trip(&S->dev, (double)f); /* zero torque from the device block too */
    }
    return f;
}

unsigned qb_rt_safety_limit(qb_rt_runner *r, const double *z, const double *v, double *tau)
{
    qb_rt_safety *S = &r->safety;
    double u[QB_SAFETY_MAX_ACT];
    unsigned st;
    int j;
    for (j = 0; j < S->dev_cfg.n_act; ++j)
        u[j] = tau[S->act[j]];
    st = qb_safety_limit(&S->dev, u, u);
    if (st & QB_SAFETY_SATURATED)
        S->saturated++;
    if (st & QB_SAFETY_RATE_LIMITED)
        S->rate_limited++;
    if (S->dev.fault == QB_FAULT_COMMAND_NONFINITE)
        record(r, QB_FAULT_COMMAND_NONFINITE, "controller", -1,
               S->dev.fault_index >= 0 ? S->act[S->dev.fault_index] : -1, S->dev.fault_value, z, v);
    tau[0] = tau[1] = 0.0;
    for (j = 0; j < S->dev_cfg.n_act; ++j)
        tau[S->act[j]] = u[j];
    return st;
}

void qb_rt_safety_cut(qb_rt_runner *r)
{
    if (r->safety.dev.fault == QB_FAULT_NONE) /* never clears a fault */
        qb_safety_reset(&r->safety.dev);
}

static void num_text(char *buf, size_t len, double v)
{
    if (isnan(v))
        snprintf(buf, len, "nan");
    else if (isinf(v))
        snprintf(buf, len, v > 0 ? "inf" : "-inf");
    else
        snprintf(buf, len, "%.17g", v); /* exact: the record is evidence */
}

const char *qb_rt_fault_text(const qb_rt_runner *r, char *buf, size_t len)
{
    const qb_rt_safety *S = &r->safety;
    char val[40];
    num_text(val, sizeof val, S->fault_value);
    if (S->fault_z >= 0)
        snprintf(buf, len, "FAULT %s: %s %s %s (%s)", qb_safety_fault_name(S->fault), qb_rt_z_name(S->fault_z),
                 S->fault == QB_FAULT_SENSOR_STEP ? "changed by" : "=", val, S->where);
    else if (S->fault_act >= 0)
        snprintf(buf, len, "FAULT %s: %s = %s (%s)", qb_safety_fault_name(S->fault),
                 S->fault_act == QB_HW_MASTER ? "tau_m" : "tau_s", val, S->where);
    else
        snprintf(buf, len, "FAULT %s (%s)", qb_safety_fault_name(S->fault), S->where ? S->where : "?");
    return buf;
}

/* A number, or the string "nan" / "inf" / "-inf" (JSON has no non-finite numbers, and the
 * fault's values are the point of the record). */
static void jval(FILE *f, double v)
{
    char t[40];
    num_text(t, sizeof t, v);
    if (isfinite(v))
        fputs(t, f);
    else
        fprintf(f, "\"%s\"", t);
}

static void jlimit(FILE *f, const char *name, double v)
{
    fprintf(f, "\"%s\": ", name);
    if (isfinite(v))
        fprintf(f, "%.9g", v);
    else
        fprintf(f, "\"off\"");
}

void qb_rt_safety_json(FILE *f, const qb_rt_runner *r)
{
    const qb_rt_safety *S = &r->safety;
    const qb_rt_options *o = &r->opt;
    int i, k;
    fprintf(f, " \"safety\": {");
    jlimit(f, "tau_max", S->dev_cfg.tau_max[0]);
    fprintf(f, ", \"tau_max_source\": \"%s\", ", o->tau_max > 0.0 ? "--tau-max"
                                                 : r->coef.have_tau_max ? "coefficient file" : "default (2.23 N m)");
    jlimit(f, "tau_rate_max", o->tau_rate_max);
    fprintf(f, ", ");
    jlimit(f, "th_max", o->th_max);
    fprintf(f, ", ");
    jlimit(f, "th_step_max", o->th_step_max);
    fprintf(f, ", ");
    jlimit(f, "acc_max", o->acc_max);
    fprintf(f, ", ");
    jlimit(f, "acc_step_max", o->acc_step_max);
    fprintf(f, ", ");
    jlimit(f, "f_max", o->f_max);
    fprintf(f, ", ");
    jlimit(f, "f_step_max", o->f_step_max);
    fprintf(f, ",\n  \"checked_device\": [");
    for (i = 0; i < S->dev_cfg.n_sensors; ++i)
        fprintf(f, "%s\"%s\"", i ? ", " : "", qb_rt_z_name(S->dev_z[i]));
    fprintf(f, "], \"checked_link\": [");
    for (i = 0; i < S->peer_cfg.n_sensors; ++i)
        fprintf(f, "%s\"%s\"", i ? ", " : "", qb_rt_z_name(S->peer_z[i]));
    fprintf(f, "], \"limited\": [");
    for (i = 0; i < S->dev_cfg.n_act; ++i)
        fprintf(f, "%s\"%s\"", i ? ", " : "", S->act[i] == QB_HW_MASTER ? "tau_m" : "tau_s");
    fprintf(f, "],\n  \"saturated_samples\": %llu, \"rate_limited_samples\": %llu},\n",
            (unsigned long long)S->saturated, (unsigned long long)S->rate_limited);
    if (S->fault == QB_FAULT_NONE) {
        fprintf(f, " \"fault\": null,\n");
        return;
    }
    fprintf(f, " \"fault\": {\"reason\": \"%s\", \"where\": \"%s\", \"signal\": ", qb_safety_fault_name(S->fault),
            S->where);
    if (S->fault_z >= 0)
        fprintf(f, "\"%s\"", qb_rt_z_name(S->fault_z));
    else if (S->fault_act >= 0)
        fprintf(f, "\"%s\"", S->fault_act == QB_HW_MASTER ? "tau_m" : "tau_s");
    else
        fprintf(f, "null");
    fprintf(f, ", \"value\": ");
    jval(f, S->fault_value);
    fprintf(f, ", \"step\": %llu, \"t_s\": %.9g,\n  \"sensors\": {", (unsigned long long)S->fault_step,
            (double)S->fault_step * o->period_s);
    for (k = 0; k < QB_Z_N; ++k) {
        fprintf(f, "%s\"%s\": ", k ? ", " : "", qb_rt_z_name(k));
        jval(f, S->fault_zvec[k]);
    }
    fprintf(f, "},\n  \"controller_output\": ");
    if (isnan(S->fault_v[0]) && isnan(S->fault_v[1]) && S->fault != QB_FAULT_COMMAND_NONFINITE) {
        fprintf(f, "null, \"controller_stepped\": false");
    } else {
        fprintf(f, "[");
        jval(f, S->fault_v[0]);
        fprintf(f, ", ");
        jval(f, S->fault_v[1]);
        fprintf(f, "], \"controller_stepped\": true");
    }
    fprintf(f, ", \"last_torque\": [");
    jval(f, S->fault_prev_tau[0]);
    fprintf(f, ", ");
    jval(f, S->fault_prev_tau[1]);
    fprintf(f, "], \"torque_after\": [0, 0]},\n");
}
