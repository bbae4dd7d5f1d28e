/* Internal declarations of the real-time runner (qbilateral-rt); not an installed API.
 * Every file of csrc/rt includes it after defining a POSIX feature macro (_POSIX_C_SOURCE
 * or _GNU_SOURCE): the runner's types use clockid_t and struct sockaddr_in. */
#ifndef QBILATERAL_RT_H
#define QBILATERAL_RT_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include <netinet/in.h>
#include <time.h>

#include "qbilateral/hw.h"
#include "qbilateral/link.h"
#include "qbilateral/safety.h"
#include "qbilateral/ss.h"

/* ------------------------------------------------------------------ coefficients ---- */

#define QB_RT_MAX_STATES 64
#define QB_RT_MAX_IN 8
#define QB_RT_N_OUT 2
#define QB_RT_MAX_NAME 64

/* signals z = [acc_m, acc_s, th_m, th_s] (analysis.SENSORS), then the force estimates
 * [f_m, f_s] that only a 4ch-side controller uses (the peer's comes over the link) */
enum { QB_Z_ACC_M = 0, QB_Z_ACC_S = 1, QB_Z_TH_M = 2, QB_Z_TH_S = 3, QB_Z_F_M = 4, QB_Z_F_S = 5, QB_Z_N = 6 };

/* role_layout: how the controller's outputs are used */
enum {
    QB_LAYOUT_CENTRAL = 0, /* outputs [tau_m, tau_s]; a link side applies its own row */
    QB_LAYOUT_4CH_SIDE = 1 /* one side's controller: inputs [th_own, th_peer, f_peer],
                              outputs [tau_own, f_own]; f_own is sent as payload slot 2 */
};

typedef struct {
    char preset[QB_RT_MAX_NAME];
    int layout;    /* QB_LAYOUT_*; default central */
    int side;      /* 4ch-side: QB_HW_MASTER or QB_HW_SLAVE, the side these coefficients are for */
    double ts;
    int n_states, n_in, n_out;
    char input_name[QB_RT_MAX_IN][QB_RT_MAX_NAME]; /* "th_m - th_s" */
    double L[QB_RT_MAX_IN * QB_Z_N];               /* y = L z */
    double A[QB_RT_MAX_STATES * QB_RT_MAX_STATES];
    double B[QB_RT_MAX_STATES * QB_RT_MAX_IN];
    double C[QB_RT_N_OUT * QB_RT_MAX_STATES]; /* NEGATED on load: u = -C y */
    double D[QB_RT_N_OUT * QB_RT_MAX_IN];     /* NEGATED on load */
    double tau_max;  /* actuator torque limit [N m] (keyword tau_max; QB_RT_DEFAULT_TAU_MAX when absent) */
    int have_tau_max; /* the file gave tau_max */
} qb_rt_coef;

/* The actuator limit of the paper's devices [N m]: a coefficient file without a tau_max line. */
#define QB_RT_DEFAULT_TAU_MAX 2.23

/** Read a coefficient file (format in docs/deploy.md); 0, or -1 with a message in err. */
int qb_rt_coef_load(const char *path, qb_rt_coef *c, char *err, size_t err_len);
/** The name of sensor QB_Z_k ("acc_m", "th_s", "f_m", ...). */
const char *qb_rt_z_name(int k);

/* -------------------------------------------------------------------- histograms ---- */

/* Log-linear histogram of non-negative int64 values [ns]: exact below 128, then 64
 * sub-buckets per power of two (relative resolution 1/64).  Fixed size, no allocation. */
#define QB_HIST_SUB 64
#define QB_HIST_BINS (2 * QB_HIST_SUB + 57 * QB_HIST_SUB)

typedef struct {
    uint64_t bins[QB_HIST_BINS];
    uint64_t count;
    int64_t min, max;
    double sum;
} qb_hist;

void qb_hist_reset(qb_hist *h);
void qb_hist_add(qb_hist *h, int64_t v);
/** Value at quantile q in [0, 1] (the middle of its bucket, clamped to [min, max]). */
int64_t qb_hist_quantile(const qb_hist *h, double q);
/** {"count": .., "min": .., "mean": .., "p50": .., "p99": .., "p99.9": .., "max": ..} */
void qb_hist_json(FILE *f, const qb_hist *h);

/* --------------------------------------------------------------- simulated plant ---- */

/** The built-in simulated plant (one instance per process). */
extern const qb_hw_ops qb_hw_sim_ops;
/** Names of the accepted KEY=VALUE settings, one per line, with defaults, to f. */
void qb_hw_sim_help(FILE *f);

/* ------------------------------------------------------------------ the runner ---- */

#define QB_RT_VERSION "0.1.0"
#define QB_RT_MAX_EVENTS 1024
#define QB_RT_MAX_ARGS_TEXT 8192
#define QB_RT_TRACE_COLS 10 /* t,th_m,th_s,acc_m,acc_s,tau_m,tau_s,state,wake_latency_ns,f_own */

enum { ROLE_LOCAL = 0, ROLE_MASTER = 1, ROLE_SLAVE = 2 };
/* Exit statuses (--help, docs/deploy.md "Exit statuses"):
 *   0  the run lasted --duration (a link side: the link was up at some time)
 *   2  bad usage: an option, a coefficient/key file, an output path (all checked before the
 *      run), or an output file that could not be written at the end
 *   3  the hardware failed: its qb_hw_open refused, or a read or write failed (a --hw path
 *      that is not a hardware library at all is a usage error, 2)
 *   4  the link: its setup failed (socket, bind), or it never came up during the run
 *   5  a safety fault stopped the run (zero torque; the stats JSON says why)
 *   128+N  stopped by signal N (SIGHUP 129, SIGINT 130, SIGTERM 143) after zero torque */
enum { EXIT_OK = 0, EXIT_USAGE = 2, EXIT_HW = 3, EXIT_LINK = 4, EXIT_FAULT = 5, EXIT_SIGNAL_BASE = 128 };

/* Safety defaults (docs/deploy.md "Safety layer"): far outside what the paper's device does
 * in normal use (|dtau/dt| < 60 N m/s, |dth| < 4e-4 rad per 200 us period, |acc| clipped at
 * 333 rad/s^2 by the accelerometer), so that only a broken sensor or a runaway trips them. */
#define QB_RT_DEFAULT_TAU_RATE_MAX 1000.0 /* [N m/s]: 0 -> 2.23 N m in 2.2 ms */
#define QB_RT_DEFAULT_TH_MAX 20.0         /* [rad] */
#define QB_RT_DEFAULT_TH_STEP_MAX 0.05    /* [rad per period] */
#define QB_RT_DEFAULT_ACC_MAX 1e5         /* [rad/s^2] */
#define QB_RT_DEFAULT_F_MAX 20.0          /* [N m]: the peer's force estimate (4ch side) */
#define QB_RT_MAX_TAU 1e4                 /* [N m]: bound of --tau-max */
#define QB_RT_MAX_DURATION 1e7            /* [s] */
#define QB_RT_TRACE_BUDGET (128 << 20)    /* [bytes] of trace memory */

/* ------------------------------------------------------------------------ options ---- */

/* The command line (options.c). */
typedef struct {
    const char *coef_path, *stats_path, *trace_path, *hw, *key_path, *bind, *peer;
    char hw_args[QB_RT_MAX_ARGS_TEXT];
    int role, insecure, no_rt, priority, cpu, quiet, resume_count, safe_hold, allow_ts_mismatch;
    long trace_every;
    double period_s, duration_s, report_every_s, wd_timeout_s, max_age_s, max_lead_s, settle_s;
    double resume_ramp_s; /* --resume-ramp-ms: torque ramp-in time after a watchdog resume [s]; 0: none */
    /* safety layer (INFINITY: that check off): torque limit [N m] (< 0: the coefficient
     * file's), rate limit [N m/s]; sensor bounds |z| and |z[k] - z[k-1]| per kind */
    double tau_max, tau_rate_max, th_max, th_step_max, acc_max, acc_step_max, f_max, f_step_max;
} qb_rt_options;

/* The runner's safety layer (safety_io.c): two qbilateral/safety.h blocks.  `dev` checks the
 * sensors read from the device and limits the torques written to it; `peer` checks the
 * peer's values from the link (own block: it is reset when the link resumes, because the
 * peer moved while the link was down and a step check across the gap means nothing). */
typedef struct {
    qb_safety_config dev_cfg, peer_cfg;
    qb_safety dev, peer;
    int dev_z[QB_SAFETY_MAX_SENSORS], peer_z[QB_SAFETY_MAX_SENSORS]; /* z index of each checked sensor */
    int act[QB_SAFETY_MAX_ACT];                                      /* QB_HW_* side of each actuator */
    uint64_t saturated, rate_limited; /* periods with the status bit (whole run) */
    int64_t peer_send_ns; /* the peer's send time of the value checked last (0: none yet) */
    uint64_t peer_seq;    /* and its sequence number (one per period of the peer's loop) */
    double peer_step_base[QB_SAFETY_MAX_SENSORS]; /* peer step limits per period of the peer's stream */
    /* the fault, when one stopped the run */
    int fault;          /* QB_FAULT_* */
    const char *where;  /* "device", "link" or "controller" */
    int fault_z;        /* z index of the sensor, or -1 (a command: fault_act) */
    int fault_act;      /* QB_HW_* side of a non-finite command, or -1 */
    double fault_value; /* the value (the step for a step fault) */
    uint64_t fault_step;
    double fault_zvec[QB_Z_N];  /* every sensor value of that period */
    double fault_v[QB_RT_N_OUT]; /* the controller's output (NaN: not stepped) */
    double fault_prev_tau[2];    /* the last torque written before the fault */
} qb_rt_safety;

/* One watchdog transition, logged for the stats file. */
typedef struct {
    int64_t t_ns, t_rel_ns; /* CLOCK_MONOTONIC; since the start of the loop */
    int event;
    int64_t since_good_ns;
    uint64_t good_frames;
    uint64_t step;
} qb_rt_event;

/* Everything of one run (one static instance in main.c; nothing in the loop allocates). */
typedef struct {
    qb_rt_options opt;
    qb_rt_coef coef;
    qb_ss ctrl;
    double ctrl_state[QB_SS_STATE_LEN(QB_RT_MAX_STATES)];
    /* hardware */
    qb_hw_ops hw;
    void *hw_handle, *dl;
    unsigned sides;
    /* link */
    int link, sock, own, peer_id, n_payload, uses_remote_acc;
    struct sockaddr_in bind_addr, peer_addr;
    qb_link_tx tx;
    qb_link_rx rx;
    qb_watchdog wd;
    uint8_t key[1024];
    size_t key_len;
    uint64_t frames_sent, send_errors, frames_received, wrong_source, recv_errors, safe_steps;
    uint64_t frames_deferred; /* datagrams left in the socket for a later period (cap per period; link_io.c) */
    int64_t drain_cut_rt;     /* CLOCK_REALTIME when the last drain stopped on its budget; 0: it emptied the socket */
    uint64_t kernel_drops;    /* datagrams the kernel dropped on a full receive queue (SO_RXQ_OVFL; link_io.c) */
    double remote[QB_LINK_MAX_PAYLOAD]; /* last accepted peer values */
    int64_t remote_send_ns;
    uint64_t remote_seq; /* the last accepted frame's sequence number */
    int have_remote, have_kernel_ts;
    double max_abs_remote, max_abs_remote_f;
    qb_rt_event events[QB_RT_MAX_EVENTS];
    uint64_t n_events, events_lost;
    int resumed; /* a RESUMED transition happened since the flag was cleared */
    /* statistics */
    qb_hist wake, jitter, compute, ctrl_time, latency, age;
    uint64_t steps, overruns, missed_periods;
    int64_t t_start, step_now;
    uint64_t step_index;
    double track_n, track_e2, track_r2, track_max_e, track_max_r;
    uint64_t track_from_step; /* tracking statistics from this step on */
    /* trace */
    double *trace;
    long trace_rows, trace_cap;
    /* safety */
    qb_rt_safety safety;
    double last_tau[2]; /* the torque written in the previous period */
    /* outcome */
    const char *exit_reason;
    int stop_signal;  /* the signal that stopped the run, 0: none */
    int exit_code;    /* the exit status (EXIT_*, 128 + signal), as the stats JSON reports it */
    int link_was_up;  /* the watchdog was RUNNING in some period */
    char rt_mlock[160], rt_sched[160], rt_cpu[160];
    int mlock_ok, sched_ok;
} qb_rt_runner;


/* ----------------------------------------------------------- runner modules' API ---- */

/* main.c: clocks, messages, names */
int64_t qb_rt_now_ns(clockid_t clk);
/** One line to stderr with a single write(2) (no stdio, no allocation; usable in the loop). */
void qb_rt_say(const char *fmt, ...);
const char *qb_rt_role_name(int role);

/* signals.c: every catchable terminating signal ends the run through the safe path */
void qb_rt_signals_install(void);
/** The first signal received since the install, 0 when none. */
int qb_rt_stop_signal(void);
const char *qb_rt_signal_name(int sig, char *buf, size_t len);

/* safety_io.c */
/** Configure the blocks from the options and the coefficients (which sensors the controller
 *  reads, own side or peer); 0, or EXIT_USAGE after a message. */
int qb_rt_safety_setup(qb_rt_runner *r);
/** Check this period's sensors z (device, then link); QB_FAULT_NONE, or the fault recorded.
 *  peer_continuous: the link was RUNNING (else the peer's values get no step check). */
int qb_rt_safety_sensors(qb_rt_runner *r, const double *z, int peer_continuous);
/** Limit the torques tau[2] in place (the sides this process drives); returns the status
 *  bits; a non-finite torque latches and records a fault (then tau = 0). */
unsigned qb_rt_safety_limit(qb_rt_runner *r, const double *z, const double *v, double *tau);
/** Zero torque at once, without the ramp down (entering the watchdog's zero-torque state). */
void qb_rt_safety_cut(qb_rt_runner *r);
/** "FAULT sensor_nonfinite: th_m = nan (device)" into buf. */
const char *qb_rt_fault_text(const qb_rt_runner *r, char *buf, size_t len);
/** The stats JSON's "safety" and "fault" members. */
void qb_rt_safety_json(FILE *f, const qb_rt_runner *r);

/* options.c */
/** Parse and check the command line into o (defaults first); -1 to continue, else an exit
 *  code (EXIT_OK after --help / --version / --sim-help, EXIT_USAGE after a message). */
int qb_rt_parse_options(int argc, char **argv, qb_rt_options *o);
/** The checks of the combination, output paths included; -1 to continue, else EXIT_USAGE. */
int qb_rt_check_options(qb_rt_options *o);

/* link_io.c: the UDP link (socket, key, transmitter, receiver, watchdog) */
/** Addresses, key, payload layout, link endpoints, watchdog, non-blocking socket; 0 or an exit code. */
int qb_rt_link_setup(qb_rt_runner *r);
/** Receive every waiting datagram; accept those of the peer (source, tag, age checks). */
void qb_rt_link_drain(qb_rt_runner *r, int64_t mono);
/** Send this side's frame: [own position, own acceleration] or, 4ch-side, [own position, force]. */
void qb_rt_link_send(qb_rt_runner *r, const qb_hw_sample *s, double force);

/* stats.c: the live line and the files written at the end (atomically: temp + rename) */
void qb_rt_live_report(const qb_rt_runner *r, int64_t mono);
/** opt's output path can be written (a regular file or a new name in an existing writable
 *  directory; a temporary is created and removed to prove it); 0, or -1 after a message. */
int qb_rt_check_output(const char *opt, const char *path);
/** 0, or -1 after a message on stderr. */
int qb_rt_write_stats(const qb_rt_runner *r, const char *path);
int qb_rt_write_trace(const qb_rt_runner *r, const char *path);

#endif /* QBILATERAL_RT_H */
