/*
 * qbilateral/sim.h -- the closed bilateral loop: two rotors, their drives and sensors, the
 * operator, the environment, the link between the sides and the sampled controller.
 *
 * One controller period k (t_k = k Ts), in this order (docs/sim.md has the figure):
 *  1. sample:  enc = encoder(th), acc = accelerometer(a_f) on each side        (sensors.h)
 *              v_est = pseudo-derivative(enc)                                 (observer.h)
 *  2. control: z = [acc_m, acc_s, enc_m, enc_s]; y = L z; tau' = output of qb_ss (ss.h)
 *              with the NEGATED design matrices (u = -C y), row 0 -> master, row 1 -> slave.
 *              With a link delay or loss each side runs its own instance (same
 *              coefficients) on its own sensors undelayed and the remote ones through
 *              the channel (channel.h); otherwise one instance serves both (identical).
 *  3. torque:  tau_ff = ff_coulomb smooth_sign(v_est) (tanh or clamp, ff_model); tau_cmd = tau' + tau_ff;
 *              rfob = RFOB(tau_cmd, v_est, tau_ff)                            (observer.h)
 *              u = actuator(tau_cmd): delay, saturation; lag on the interval (actuator.h)
 *  4. log:     when k > 0 and k % log_every == 0, one row of the logged signals at t_k
 *              (log_mask; sensors and commands of step 1-3, state at t_k, torques at t_k+).
 *              The accelerometers are simulated only when something reads them: a
 *              controller row with a non-zero acc weight (ctrl.L), a logged acc_meas_*
 *              signal, or a plant-only run; otherwise their readings are not computed
 *              (their noise streams are their own, so nothing else changes).
 *  5. plant:   integrate both rotors (rotor.h), operator (operator.h), environment
 *              (environment.h) and the accelerometer filters over [t_k, t_k+1] with
 *              `substeps` fixed steps of h = Ts / substeps:
 *              RK4 (default): classical 4-stage; the slave's contact mode is held fixed
 *                inside a step, and a step whose end changes the mode is split at the
 *                crossing (cubic Hermite root, then Newton on the RK4 solution).
 *                When both sides are linear between events (no Coulomb friction, no
 *                gravity, Kelvin-Voigt wall or none) the same RK4 runs as precomputed
 *                affine maps (slave per sub-step, master per period); docs/sim.md.
 *                With Coulomb friction the same maps run wherever a bound on the
 *                velocity change shows tanh(om / v_c) == +-1 exactly at every stage
 *                (friction then a constant input); elsewhere the stage-by-stage path.
 *                With the saturated-linear friction (rotor.h) every region is linear: the
 *                maps of each region, a sub-step crossing |om| = v_c split there.
 *              SEMI_IMPLICIT_EULER (the reference problem, bit-exact):
 *                om += h (tau - tau_reac - B om) / J;  th += h om, every input at the
 *                sub-step's start.
 *              ADAPTIVE (the reference integrator, sim_ode.c; substeps unused): each side
 *                as a plant block (plant.h: the rigid rotor, or any device in plant[i])
 *                plus its accelerometer filter, Dormand-Prince 5(4) with error control
 *                (rtol, atol), every period a step end, and events located on the dense
 *                output at the wall crossing, the no-pull force zero and the
 *                saturated-linear friction's region changes (docs/sim.md).
 * k runs 0..n_samples: n_samples periods are integrated, the last sample is only read.
 *
 * Memory: the caller provides one workspace of qb_sim_workspace_len(p) doubles and the
 * output buffer; qb_sim_init() partitions the workspace, after which nothing allocates.
 * No globals, no I/O: every run is independent and thread-safe.
 */
#ifndef QBILATERAL_SIM_H
#define QBILATERAL_SIM_H

#include <stdint.h>

#include "qbilateral/actuator.h"
#include "qbilateral/channel.h"
#include "qbilateral/environment.h"
#include "qbilateral/observer.h"
#include "qbilateral/operator.h"
#include "qbilateral/plant.h"
#include "qbilateral/prng.h"
#include "qbilateral/rotor.h"
#include "qbilateral/sensors.h"
#include "qbilateral/signal.h"
#include "qbilateral/ss.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ADAPTIVE: the reference integrator (sim_ode.c): Dormand-Prince 5(4) with error control
 * (rtol, atol) and event location, over the plant blocks (plant.h) of any device. */
enum { QB_INTEGRATOR_RK4 = 0, QB_INTEGRATOR_SEMI_IMPLICIT_EULER = 1, QB_INTEGRATOR_ADAPTIVE = 2 };
/* Return codes besides QB_OK / QB_EINVAL (ss.h). */
enum { QB_EDIVERGED = -2, QB_ESIZE = -3, QB_ESTEPS = -4 };
/** QB_ESTEPS: the adaptive integrator took more than QB_ODE_MAX_STEPS steps on one side in
 *  one sample period (a plant too stiff for the explicit pair, or a tolerance too tight):
 *  the run stops there instead of running on for hours. */
#define QB_ODE_MAX_STEPS 100000

/** The sampled controller: y = L z (n_in x 4, row-major), v = qb_ss(A, B, C, D) of y.
 *  C and D must already carry the sign (u = -C y: pass -C, -D), v[0] = tau'_m, v[1] = tau'_s. */
typedef struct {
    int n_states, n_in;
    const double *A, *B, *C, *D, *L;
} qb_controller_params;

typedef struct {
    double ts;          /* controller sample time [s], > 0 */
    int64_t n_samples;  /* periods to integrate, >= 1 */
    int substeps;       /* >= 1 */
    int integrator;     /* QB_INTEGRATOR_* */
    int64_t log_every;  /* >= 1 */
    qb_rotor_params rotor[2];   /* [0] master, [1] slave: the TRUE plant */
    double theta0[2], omega0[2];
    qb_actuator_params actuator;
    qb_encoder_params encoder;
    qb_accel_params accel;
    double ff_coulomb;        /* Coulomb feed-forward [N m], >= 0 */
    int ff_model;             /* its smooth_sign: QB_FRICTION_* (rotor.h), with side i's v_c */
    double pd_cutoff;         /* pseudo-derivative cutoff [rad/s], > 0 */
    qb_operator_params op;
    qb_env_params env;
    qb_channel_params link;
    double rfob_cutoff;       /* [rad/s], > 0 */
    double nominal_inertia[2], nominal_damping[2]; /* J_n, B_n of the RFOB */
    qb_controller_params ctrl;
    uint64_t seed;
    /* QB_INTEGRATOR_ADAPTIVE: local error per step and state component
     * |e_i| <= atol + rtol max(|x_i|), both > 0 (unused by the fixed-step integrators) */
    double rtol, atol;
    /* The true plant of each side as a plant block (plant.h); n = 0 (e.g. after memset):
     * the rigid rotor of rotor[i], theta0[i], omega0[i] (qb_plant_rigid).  A block with
     * n > 0 (any device) needs QB_INTEGRATOR_ADAPTIVE; its contact_inertia is ignored (the
     * master's is op.inertia, the slave's 0). */
    qb_plant_params plant[2];
    /* The logged signals: bit i set logs signal i (QB_LOG_*, enum below), 0 (e.g. after
     * memset) logs every signal.  The output then has one column per logged signal, in
     * QB_LOG_* order (qb_sim_n_logged columns): a run logging 3 signals writes 3 x n_rows
     * doubles and computes nothing for the others' columns.  Bits >= QB_LOG_N_SIGNALS are
     * refused (QB_EINVAL). */
    uint64_t log_mask;
} qb_sim_params;

/** Logged signals (column order of the output).  Names: qb_sim_signal_name(). */
enum {
    QB_LOG_T, QB_LOG_TH_M, QB_LOG_TH_S, QB_LOG_OM_M, QB_LOG_OM_S, QB_LOG_ENC_M, QB_LOG_ENC_S,
    QB_LOG_ACC_MEAS_M, QB_LOG_ACC_MEAS_S, QB_LOG_V_EST_M, QB_LOG_V_EST_S, QB_LOG_TAU_FB_M,
    QB_LOG_TAU_FB_S, QB_LOG_TAU_FF_M, QB_LOG_TAU_FF_S, QB_LOG_TAU_APPLIED_M,
    QB_LOG_TAU_APPLIED_S, QB_LOG_TAU_REAC_M, QB_LOG_TAU_REAC_S, QB_LOG_RFOB_M, QB_LOG_RFOB_S,
    QB_LOG_TH_INT, QB_LOG_TAU_OP, QB_LOG_CONTACT, QB_LOG_N_SIGNALS
};

/** Random streams of one seed (prng.h), one per noise source. */
enum { QB_RNG_ACC_NOISE_M, QB_RNG_ACC_NOISE_S, QB_RNG_ACC_DRIFT_M, QB_RNG_ACC_DRIFT_S,
       QB_RNG_LOSS_M2S, QB_RNG_LOSS_S2M, QB_RNG_N_STREAMS };

/**
 * The simulation state: opaque.  Its layout (the integrators' tables, their held modes and
 * counters) is internal to the core (csrc/src/sim_internal.h) and changes without notice;
 * callers hold it in caller-owned memory of qb_sim_state_size() bytes (bindings), or in a
 * qb_sim_storage (C callers that allocate nothing: a static or automatic object), and reach
 * it only through the functions below.
 */
typedef struct qb_sim qb_sim;

/** An upper bound of qb_sim_state_size() [bytes]; the core refuses to compile when its
 *  state outgrows it (sim.c), so a qb_sim_storage always holds a qb_sim. */
#define QB_SIM_STATE_MAX_BYTES 20480
/** Storage for one qb_sim, aligned for any of its members: `qb_sim_storage st;
 *  qb_sim *s = (qb_sim *)&st;` (as struct sockaddr_storage is used). */
typedef union {
    long double align_ld;
    double align_d;
    int64_t align_i;
    void *align_p;
    unsigned char bytes[QB_SIM_STATE_MAX_BYTES];
} qb_sim_storage;

/** Doubles of workspace the parameters need, or a negative QB_E* code if invalid. */
int64_t qb_sim_workspace_len(const qb_sim_params *p);
/** Number of output rows: n_samples / log_every. */
int64_t qb_sim_n_rows(const qb_sim_params *p);
/** Number of output columns: the signals log_mask selects (QB_LOG_N_SIGNALS for 0), or
 *  QB_EINVAL for a mask with bits >= QB_LOG_N_SIGNALS.  The output buffers of qb_sim_run
 *  and qb_sim_run_chunk have this many columns. */
int qb_sim_n_logged(const qb_sim_params *p);
/** Validate, bind the workspace, set the initial state and read sample 0. */
int qb_sim_init(qb_sim *s, const qb_sim_params *p, double *work, int64_t work_len);
/** Integrate the current period and read the next sample (steps 5, then 1-3). */
int qb_sim_step(qb_sim *s);
/** Write the current sample as row `row` of a signal-major buffer with n_rows rows and
 *  qb_sim_n_logged columns (the logged signals in QB_LOG_* order). */
void qb_sim_log(qb_sim *s, double *out, int64_t row, int64_t n_rows);
/**
 * The whole run: out has qb_sim_n_logged(p) x n_rows doubles (signal-major:
 * out[c * n_rows + row], c the column of the c-th logged signal in QB_LOG_* order; with
 * log_mask = 0 c is the signal's QB_LOG_* index).  *rows_done gets the rows written (fewer on QB_EDIVERGED, when
 * a state turned non-finite, and on QB_ESTEPS).  Returns QB_OK or a QB_E* code.
 */
int qb_sim_run(const qb_sim_params *p, double *work, int64_t work_len, double *out, int64_t n_rows,
               int64_t *rows_done);
/** qb_sim_run, also reporting in n_general[0..1] (may be NULL) the RK4 sub-steps of the
 *  master and the slave that the general stage-by-stage path integrated (the rest took a
 *  fast path; the split sub-steps at contact changes count as general).  For tests. */
int qb_sim_run_counted(const qb_sim_params *p, double *work, int64_t work_len, double *out,
                       int64_t n_rows, int64_t *rows_done, int64_t *n_general);
/** qb_sim_run, also reporting QB_SIM_N_STATS counters in stats (may be NULL): RK4 sub-steps
 *  of the general path (master, slave), then for the adaptive integrator steps tried
 *  (Dormand-Prince steps, and the exact accelerator's: a whole period or one check interval
 *  by its maps is one step), steps rejected and events located (master, slave each; an
 *  event is a located crossing or a join of the operator's input made a step end,
 *  sim_ode.c), then the sample periods its exact accelerator integrated whole, without
 *  Dormand-Prince steps (master, slave; a linear held mode certified not to change in the
 *  period, sim_expo.c), then how many of those its excursion bound certified alone, without
 *  check points (master, slave), then the events of those counted that the accelerator
 *  located on the exact solution, without Dormand-Prince (master, slave;
 *  sim_expo_event.c).  For tests and benchmarks. */
#define QB_SIM_N_STATS 14
int qb_sim_run_stats(const qb_sim_params *p, double *work, int64_t work_len, double *out,
                     int64_t n_rows, int64_t *rows_done, int64_t *stats);
/*
 * Chunked runs: the caller owns a qb_sim (qb_sim_state_size() bytes, for bindings that do
 * not see the struct), calls qb_sim_init() once and then qb_sim_run_chunk() until
 * qb_sim_samples_done() reaches n_samples, consuming each chunk's rows before the next call.
 * The rows are bit for bit those of one qb_sim_run() of the same parameters, for any chunk
 * sizes: the chunk only decides where the loop of qb_sim_run() pauses (the log decimation
 * is recomputed from s->k, so nothing but the qb_sim and its workspace carries over).  The
 * parameters, the workspace and the arrays they point into must outlive the run.
 */
/** sizeof(qb_sim) [bytes]. */
int64_t qb_sim_state_size(void);
/**
 * Integrate on from the current sample until max_rows (>= 1) rows are written into out
 * (qb_sim_n_logged x max_rows doubles, signal-major: out[c * max_rows + row]) or the
 * run's n_samples periods are integrated.  A chunk that fills its rows stops right after
 * the last row's sample; once every row is written, the next call integrates the trailing
 * unlogged periods (n_samples not a multiple of log_every) and writes none.
 * *rows_done (may be NULL) gets this chunk's rows.  Returns QB_OK, or QB_EDIVERGED /
 * QB_ESTEPS as qb_sim_run (the rows before the failure written; do not run on after that),
 * or QB_EINVAL (NULL s/out, max_rows < 1).  Allocates nothing.
 */
int qb_sim_run_chunk(qb_sim *s, double *out, int64_t max_rows, int64_t *rows_done);
/** Controller periods integrated so far (k of the current sample, 0 .. n_samples). */
int64_t qb_sim_samples_done(const qb_sim *s);
/** The QB_SIM_N_STATS counters of qb_sim_run_stats for the run so far (stats not NULL). */
void qb_sim_stats(const qb_sim *s, int64_t *stats);
/*
 * The plant alone (a hardware-in-the-loop stand-in, csrc/rt/hw_sim.c): the same rotors,
 * drives, sensors, operator, environment and integrator as qb_sim_run, with the drive
 * commands given from outside instead of by the sampled controller.  qb_sim_init_plant()
 * is qb_sim_init() without the controller, feed-forward and observers (p->ctrl must still
 * be valid; its output is not used; n_samples bounds the periods qb_sim_plant_step may
 * run).  Each period: qb_sim_plant_sensors() reads the sensors of sample k (encoder angles
 * [rad], accelerometers [rad/s^2], as the controller would), then qb_sim_plant_step()
 * commands the drives with tau[0] (master), tau[1] (slave) [N m] through their delay,
 * saturation and lag, integrates [t_k, t_k+1] and reads sample k+1.  A plant-only run
 * equals qb_sim_run bit for bit when tau is the command qb_sim_run's controller computed
 * (csrc/tests/test_sim_plant_step.c).  Allocates nothing.
 */
/** qb_sim_init for a plant-only run; QB_OK or a QB_E* code. */
int qb_sim_init_plant(qb_sim *s, const qb_sim_params *p, double *work, int64_t work_len);
/** Command the drives with tau [N m] and integrate one period; QB_OK, QB_EDIVERGED,
 *  QB_ESTEPS, or QB_EINVAL (NULL arguments, or s not initialized by qb_sim_init_plant). */
int qb_sim_plant_step(qb_sim *s, const double tau[2]);
/** The sensors of the current sample: encoder angles enc [rad] and accelerometer readings
 *  acc [rad/s^2] (0 with accel.absent) of the master [0] and the slave [1]. */
void qb_sim_plant_sensors(const qb_sim *s, double enc[2], double acc[2]);
/** Name of logged signal i (NULL when out of range). */
const char *qb_sim_signal_name(int i);
/** sizeof of the parameter structs, for binding checks: [sim, rotor, actuator, encoder, accel,
 *  signal, operator, env, link, controller, plant]; returns the number written (<= n). */
int qb_sim_abi(int64_t *sizes, int n);

/*
 * Bindings (sim_abi.c): the description a binding checks its mirror against, field by field.
 * qb_sim_abi_field(i), i = 0, 1, ... until NULL: for every parameter struct above (and those
 * it contains: rotor, plant, actuator, encoder, accel, signal, operator, env, channel,
 * controller) one row with field NULL and size = sizeof(struct), then one row per field with
 * its offsetof and sizeof [bytes].  qb_sim_abi_const(i): the named constants a binding
 * mirrors (return codes, limits, and every value of the integrator, signal, environment
 * and friction enums), name as in the headers.  Static tables: valid for the process.
 */
typedef struct {
    const char *struct_name; /* the C typedef name, e.g. "qb_sim_params" */
    const char *field;       /* the member's name; NULL in the struct's own row */
    int64_t offset, size;    /* offsetof, sizeof [bytes] (struct row: 0, sizeof the struct) */
} qb_abi_field;
typedef struct {
    const char *name; /* e.g. "QB_ENV_KELVIN_VOIGT" */
    int64_t value;
} qb_abi_const;
/** Row i of the field table, NULL past its end. */
const qb_abi_field *qb_sim_abi_field(int i);
/** Row i of the constants table, NULL past its end. */
const qb_abi_const *qb_sim_abi_const(int i);

/**
 * Controller-parity helper: run the ss block over n samples of y (sample-major) into v,
 * starting from the caller's state (QB_SS_STATE_LEN(n_states) doubles), zeroed first if
 * reset != 0.  Returns QB_OK or QB_EINVAL.
 */
int qb_ss_filter(int n_states, int n_in, int n_out, const double *A, const double *B,
                 const double *C, const double *D, double *state, int reset, const double *y,
                 double *v, int64_t n);

#ifdef __cplusplus
}
#endif
#endif /* QBILATERAL_SIM_H */
