/* Internal to the simulation core (sim.c, sim_rk4.c, sim_linear.c, sim_pwl.c, sim_grid.c):
 * the declarations the files share.  Not public API -- it lives beside the sources, not in include/, and
 * its functions are hidden from the shared library's exports.  The order of one period and
 * the models are in qbilateral/sim.h and docs/sim.md.
 *   sim.c        parameters, workspace, init, the sampled part, step/run loop and logging,
 *                the semi-implicit Euler integrator;
 *   sim_rk4.c    the general (stage-by-stage) RK4 path: contact splitting at the wall and
 *                the accelerometer filter's exact update;
 *   sim_linear.c the precomputed affine-map fast path and its friction-saturated variant;
 *   sim_pwl.c    the fast path of the saturated-linear friction model (rotor.h);
 *   sim_grid.c   the operator's signals on the grid of half sub-steps;
 *   sim_ode.c    the adaptive reference integrator (Dormand-Prince 5(4), events) over the
 *                plant blocks of plant.h;
 *   sim_expo.c   its exact-exponential accelerator (held linear modes, certified periods);
 *   sim_expo_maps.c  the accelerator's maps, built at init (allowlist, Van Loan exponentials);
 *   sim_expo_bound.c the rows of its excursion bound (the period's first test);
 *   expm.c       the matrix exponential it builds its maps with.
 * The small helpers below are static inline so that every file's hot loops inline them as
 * the single file did. */
#ifndef QBILATERAL_SIM_INTERNAL_H
#define QBILATERAL_SIM_INTERNAL_H

#include "qbilateral/sim.h"

#include <math.h>

#if defined(__GNUC__) && !defined(_WIN32)
#define QBSIM_INTERNAL __attribute__((visibility("hidden")))
#else
#define QBSIM_INTERNAL
#endif

enum { M = 0, S = 1 };

/* ------------------------------------------------------------ the state (qb_sim) ---- */

/* The RK4 fast path (private accelerators of the fixed-step RK4: the same RK4, precomputed
 * as affine maps where the model is linear; docs/sim.md "Integrators"), chosen once at init
 * by qbsim_fast_init (sim_linear.c).  Every fast path falls back to the general path
 * (sim_rk4.c) sub-step by sub-step where its maps may not be taken. */
typedef enum {
    QBSIM_FAST_NONE = 0,             /* none: the general path, or not the RK4 integrator */
    QBSIM_FAST_LINEAR = 1,           /* both sides linear between events (sim_linear.c) */
    QBSIM_FAST_SATURATED_TANH = 2,   /* tanh Coulomb friction: the maps where tanh = +-1
                                      * exactly at every stage (sim_linear.c) */
    QBSIM_FAST_LINEAR_SATURATED = 3  /* saturated-linear friction: the maps of each friction
                                      * region, split at |om| = v_c (sim_pwl.c) */
} qbsim_fast;

/* Internal to sim_linear.c (the RK4 fast path, docs/sim.md "Integrators"): when both sides are
 * linear between events, one RK4 sub-step is an affine map of the state and the stage
 * inputs, and the master's whole period is one (it has no events). */

/** One slave sub-step in one contact mode: (th, om, a_f) at its end =
 *  p . (th, om) (+ W0 a_f) + a u[k] + b_i (lag - u[k]) + c, with u[k], lag the drive's held
 *  command and lag state; f_*: the wall force at RK4 stages 2..4 (no-pull check). */
typedef struct {
    double p_th[2], p_om[2], p_af[2];
    double a_th, a_om, a_af, c_th, c_om, c_af;
    double f_y[3][2], f_a[3], f_c[3];
    /* bound of the stage forces' distance from the start force (sim_pwl.c, no-pull test):
     * max_k |f_y[k][0] - Ke|, max_k |f_y[k][1] - De|, max_i |f_b[k]| per stage k */
    double pull_a, pull_b, pull_t[3];
    const double *b; /* workspace, 6 per sub-step i: b_th, b_om, b_af, f_b[3] */
} qb_sim_linstep;

/** Coefficients of a polynomial operator input over one period, e(v) = sum_n e_n v^n,
 *  v = (t - t_k) / Ts in [0, 1] (the press cycle's quintic segments, sim_grid.c). */
#define QB_SIM_POLY_LEN 6
/** The master's band-period parameters: th, om, u[k], lag - u[k], e_0 .. e_5. */
#define QB_SIM_BAND_PARAMS (4 + QB_SIM_POLY_LEN)

/** The master over one period: (th, om, a_f) at its end = P (th, om, a_f) + ga u[k] +
 *  gb (lag - u[k]) + gc + x, where x = sum_j G_j e_j is the operator's part (e_j = Kh th_int
 *  + Dh c th_int' + tau_h on the grid), from the signals' phasors (SINES: fold_*) or from
 *  the filled grid (other types). */
typedef struct {
    double P[3][3], ga[3], gb[3], gc[3], x[3];
    double *G; /* workspace, 3 x n_grid */
    double mom[3][QB_SIM_POLY_LEN]; /* sum_j G_j v_j^n, v_j = j / (n_grid - 1): polynomial e */
    double fold_s[2][3][QB_SIGNAL_MAX_SINES], fold_c[2][3][QB_SIGNAL_MAX_SINES]; /* motion, torque */
} qb_sim_linperiod;

/* Internal to sim_expo.c (the adaptive integrator's exact accelerator, docs/sim.md
 * "Integrators"): per side and held mode (contact slot c: off / contact / clamped, times
 * friction slot r: region + 1, or the tanh saturation's sign), the period's end map over
 * q = (X0, 1, u[k], lag - u[k], the operator input at QBSIM_EXPO_NODES nodes) and the
 * event functions' rows at the check points. */
#define QBSIM_EXPO_MODES 9
#define QBSIM_EXPO_NEV 4      /* event functions of one mode, at most */
#define QBSIM_EXPO_NODES 6    /* the operator input's interpolation nodes v = 0, 0.2, .., 1 */
#define QBSIM_EXPO_RCHK 3     /* its residual check points v = 0.1, 0.5, 0.9 */
#define QBSIM_EXPO_NC_MIN 4   /* check intervals per period, at least */
#define QBSIM_EXPO_NC_MAX 32  /* and at most (a stiffer mode is not accelerated) */
#define QBSIM_EXPO_THETA 1.0  /* rho(plant part of M) x check interval, at most */
#define QBSIM_EXPO_NSUB 8     /* sub-intervals of a check interval where an event is */
#define QBSIM_EVENT_KMAX 24   /* terms of the exact events' series, at most (sim_expo_event.c) */
/* the Hermite check's margin per unit of |g0| + |g1| + |h g0'| + |h g1'|: twice the cubic's
 * interpolation error (rho h)^4 / 384 at rho h = QBSIM_EXPO_THETA */
#define QBSIM_EXPO_MARGIN (2.0 * QBSIM_EXPO_THETA * QBSIM_EXPO_THETA * QBSIM_EXPO_THETA * QBSIM_EXPO_THETA / 384.0)
#define QBSIM_EXPO_MAXW (3 + QBSIM_EXPO_NODES) /* the inputs' generator: 1, u, lag, chain */
/* The nonzeros of an n x n block by rows (qbsim_sparse_apply): nonzero t, of row row[t], at
 * offset off[t] of the matrix's storage, multiplies x[idx[t]]. */
typedef struct {
    int nnz;
    short off[QBSIM_EXPO_MAXW * QBSIM_EXPO_MAXW];
    signed char row[QBSIM_EXPO_MAXW * QBSIM_EXPO_MAXW], idx[QBSIM_EXPO_MAXW * QBSIM_EXPO_MAXW];
} qbsim_sparse_rows;
typedef struct qbsim_expo_mode_s {
    int ok;      /* the mode is linear and its maps are built */
    int nc, nev; /* check intervals (0: no event functions), event functions */
    double *end; /* workspace, N x P by columns: X(Ts) = end . q */
    double *ev;  /* workspace, the functionals phi (value, h phi') at the nc + 1 check
                  * points over q without its filter entry, column-major */
    double *eh;  /* workspace, Z x Z (Z = P) by columns: z(t + h) = eh z(t), z = [X, w], h = Ts / nc */
    double *es;  /* workspace, Z x Z by columns: the same over h / QBSIM_EXPO_NSUB */
    double *xg;  /* workspace, X(t_j) - xr over q at the side's grid points t_j = j Ts / nc,
                  * j = 0 .. nc: per j a block like end's (N x P by columns) */
    double *gz;  /* workspace, nev x {g, h g'} x Z rows over z */
    double *knorm; /* workspace, N: int_0^Ts |K_i|, K = e^{A s} b_e (x2) */
    double *a, *d; /* workspace, event k = a[3k..3k+2] . phi + d[k] */
    double *bw;  /* workspace, per event k at bw + k (N + P): its row over X (g = d[k] + row . X)
                  * and the excursion bound's row W over q: |g(t) - g(0)| <= W . |q| on [0, Ts] */
    int ef[2 * QBSIM_EXPO_NEV]; /* the (at most two) functionals event k reads (-1: none) */
    double *mz;  /* workspace, Z x Z by columns: M itself (the exact events' series) */
    int mx;      /* the columns of M's rows of X up to its last nonzero (the rest are zero) */
    int kt;      /* terms of that series over a sub-interval (0: no exact events) */
    int em[QBSIM_EXPO_NEV], env[QBSIM_EXPO_NEV]; /* event k flips Dormand-Prince's mode em[k]
                  * (sim_ode.c MODE_*; -1: none of its modes, tanh's saturation) to env[k] */
    const double *xr; /* the maps act on X - xr (the side's xref in contact, else zero) */
} qbsim_expo_mode;
typedef struct {
    int on;       /* this side may be accelerated */
    int N, P, n_e; /* states (plant + filter), length of q, operator nodes in q (0 or 6) */
    int nc;       /* check intervals per period (the finest any mode of the side asks for) */
    int on_grid, exact_poly; /* the nodes are grid points; the input is a polynomial itself */
    double sw[QBSIM_EXPO_MAXW * QBSIM_EXPO_MAXW]; /* e^{S h}: the inputs w over an interval */
    double sws[QBSIM_EXPO_MAXW * QBSIM_EXPO_MAXW]; /* e^{S h / QBSIM_EXPO_NSUB} */
    qbsim_sparse_rows wmap; /* the nonzeros of sw and sws (row-major nw x nw) */
    qbsim_sparse_rows wgen; /* those of S, the rows and columns of w in any mode's mz */
    int zg; /* the event rows over z (md->gz) are zero from entry zg on, in every mode */
    double chain[QBSIM_EXPO_NODES][QBSIM_EXPO_NODES]; /* w_k(0) = chain[k] . e_nodes */
    int node_j[QBSIM_EXPO_NODES], chk_j[QBSIM_EXPO_RCHK]; /* grid index, or -1: evaluate */
    double node_v[QBSIM_EXPO_NODES], chk_v[QBSIM_EXPO_RCHK];
    double lw[QBSIM_EXPO_RCHK][QBSIM_EXPO_NODES]; /* the interpolant at the check points */
    double vpow[QB_SIM_POLY_LEN][QBSIM_EXPO_NODES]; /* [n][k] = node_v[k]^n: the nodes from e(v)'s
                                                     * coefficients, by columns */
    double lsum; /* 1 + max_k sum_j |lw[k][j]|: the residual's rounding scale */
    double fric_thr; /* |v| / v_c from which tanh is +-1 exactly (checked at init) */
    int fric_kind, fric_row; /* the block's friction: 0 none, 1 tanh, 2 saturated-linear; its velocity state */
    int nf, fidx[3]; /* the functionals the events read: th_contact, om_contact, v (-1: none) */
    double xref[QB_PLANT_MAX_STATES + 1]; /* the contact maps act on X - xref (xref_init) */
    double zero[QB_PLANT_MAX_STATES + 1];
    double fun[3][QB_PLANT_MAX_STATES + 1];
    qbsim_expo_mode mode[QBSIM_EXPO_MODES];
    int64_t n_acc;   /* periods accelerated whole (counter) */
    int64_t n_split; /* periods taken interval by interval (maps and Dormand-Prince) */
    int64_t n_bound; /* periods of n_acc certified by the excursion bound alone (counter) */
    int64_t n_exact; /* events located on the exact solution (sim_expo_event.c; counter) */
    /* sim_expo.c: the period's kernel for this side's sizes (chosen once, at init), and the
     * usual sizes (N, P, zg) the interval and event kernels are inlined for: 1 .. 4 (3, 6, 6;
     * 3, 12, 7; 5, 8, 8; 5, 14, 8), 0 none of them (qbsim_expo_patterns) */
    int (*period)(qb_sim *s, int side, const struct qbsim_expo_mode_s *md);
    int sizes;
} qbsim_expo_side;

/** The whole simulation state, struct qb_sim of sim.h (opaque there; caller-owned, large
 *  tables live in the workspace). */
struct qb_sim {
    const qb_sim_params *p;
    int n_sub, n_grid, n_ctrl;
    double h;
    int64_t k;
    double th[2], om[2], af[2];  /* rotor and accelerometer-filter states */
    /* per-side constants of the right-hand side */
    double inv_J[2], J_eff[2], B[2], tau_c[2], inv_vc[2];
    double acc_k, acc_w, grav, phi0, sie_acc_gain, wall;
    double acc_weights[4];       /* exact filter step over h (sim_rk4.c) */
    qb_actuator act[2];
    qb_accel acc[2];
    qb_ss ctrl[2];
    qb_channel chan[2];          /* [0] master -> slave, [1] slave -> master */
    qb_pseudo_derivative pd[2];
    qb_rfob rfob[2];
    qb_signal motion, torque;
    qb_rng rng[QB_RNG_N_STREAMS];
    double *decay, *thi, *thid, *tauh, *tauh_d; /* per-grid-point tables (n_grid each) */
    double *y, *v;                      /* controller input/output scratch */
    /* y = L z when every row of L picks one sensor (a single entry 1.0): y_i = z[y_pick[i]]
     * (the same value as the row's dot product, up to the sign of a zero); else 0 */
    int y_picks;
    signed char y_pick[4];
    /* the signals of the current sample */
    double enc[2], acc_meas[2], v_est[2], tau_fb[2], tau_ff[2], tau_cmd[2], rfob_est[2];
    /* internal to sim_linear.c: the RK4 fast path chosen at init (qbsim_fast_init), and the
     * QBSIM_RUN_* flags of qbsim_init_opts that may forbid it */
    qbsim_fast fast;
    unsigned run_flags;
    qb_sim_linperiod lin_m;
    qb_sim_linstep lin_free, lin_contact; /* slave off / on the wall */
    double *lin_tab;                      /* workspace of the b tables (4 x 6 n_sub) */
    /* internal to sim_linear.c: the RK4 fast path with Coulomb friction where it is saturated
     * (QBSIM_FAST_SATURATED_TANH; docs/sim.md "Integrators") */
    double fric_thr[2];  /* |om| above which tanh(om / v_c) is exactly +-1, with margin */
    double fric_iden[3]; /* 1 / (J - L_th dt^2 - L_om dt): master period, slave free, contact */
    double op_var;       /* max_j |e_j - e_0| of the operator input on this period's grid */
    int64_t n_general[2]; /* RK4 sub-steps integrated stage by stage, per side (counter) */
    /* the saturated-linear friction model (rotor.h; QBSIM_FAST_LINEAR_SATURATED, sim_pwl.c):
     * fric_lin[i] = side i has it with tau_c > 0; its maps in the band |om| < v_c (damping
     * B + tau_c / v_c) beside the maps above, and the master's sub-step maps
     * ([0] outside the band, friction as an input; [1] in the band), rows th, om, a_f
     * increment: p_th, p_om, q_0, q_h, q_1 (q over J) */
    int fric_lin[2];
    qb_sim_linstep lin_free_band, lin_contact_band;
    double lin_msub[2][3][5];
    double *wgrid; /* workspace (n_grid): the master's state-free input on the grid */
    /* the master's period in the band with a polynomial operator input (sim_pwl.c): om at
     * the end of sub-step i = mband_om[i][.] . q and the state at the period's end =
     * mband_end[.] . q (+ mband_end[2][10] a_f for a_f), q = (th, om, u[k], lag - u[k],
     * e_0 .. e_5) at the period's start */
    double *mband_om; /* workspace (QB_SIM_BAND_PARAMS x n_sub) */
    double mband_end[3][QB_SIM_BAND_PARAMS + 1];
    /* the operator's signals of the current period (sim_grid.c): grid_ok = 0 when only grid
     * point 0 of thi/thid/tauh is filled (the fast paths then have the polynomial op_e of
     * the operator input and fill the grid on demand, qbsim_operator_grid) */
    int grid_ok, poly_ok;            /* poly_ok: op_e holds this period's input */
    int op_const;                    /* 1: and it is a constant (e_1 .. e_5 = 0) */
    double t_period;                 /* t_k of the current period [s] */
    double op_e[QB_SIM_POLY_LEN];    /* e(v) = Kh th_int + Dh c th_int' + tau_h [N m] */
    double press_k[2][2][QB_SIM_POLY_LEN]; /* approach, release: K1, K2 (sim_grid.c) */
    /* QB_INTEGRATOR_ADAPTIVE (sim_ode.c): the plant blocks, their states [x, a_f], the held
     * modes (contact, no-pull clamp, friction region), the step-size proposal, and the
     * counters n_ode[side] = {steps tried, steps rejected, events located}.  On this path
     * th[i] = th_enc, om[i] = om_contact, thc[i] = th_contact and af[i] mirror the block
     * after each period (the log and the reaction read them, not the block again). */
    int adaptive;
    double thc[2];
    qb_plant_params plant_par[2];
    qb_plant plant[2];
    double ode_x[2][QB_PLANT_MAX_STATES + 1];
    double ode_h[2];
    double join_abs; /* the master input's next join after t_k [s] (sim_ode.c master_join_inside) */
    int ode_mode[2][3];
    int64_t n_ode[2][3];
    /* sim_expo.c: the exact accelerator of the adaptive integrator, per side; its maps in
     * the workspace (qbsim_expo_len doubles from expo_work) */
    qbsim_expo_side expo[2];
    double *expo_work; /* NULL: the caller's workspace has no room for them (accelerator off) */
    /* sim.c: acc_on = the accelerometers are simulated (not absent, and read by a controller
     * row, by a logged acc_meas_* signal or by a plant-only caller; sim.h step 4); the
     * output's columns: log_sig[c] = the QB_LOG_* signal of column c, n_log of them
     * (log_mask); sie_ngrid = points of the semi-implicit Euler's operator grid (n_sub at
     * spacing h: it reads the inputs at the sub-steps' starts only); rfob_on, pd_on: the RFOBs and the
     * pseudo-derivatives are run (something reads them) */
    int acc_on, n_log, sie_ngrid, rfob_on, pd_on;
    signed char log_sig[QB_LOG_N_SIGNALS];
};

/* 1 when side `side` has the operator's input and this period's is a constant (a press
 * hold or rest: sim_grid.c qbsim_operator_signals).  Then by_intervals (sim_expo.c) starts
 * z's chain past e_0 at exactly zero, where it stays, and the interval and event kernels
 * run over z's first N + 4 entries. */
static inline int qbsim_expo_const_input(const qb_sim *s, int side)
{
    return s->expo[side].n_e > 0 && s->poly_ok && s->op_const;
}

/* The interval and event kernels of side `side` in the period now (the index of the tables
 * of sim_expo.c map_interval and sim_expo_event.c qbsim_expo_exact, which by_intervals
 * passes them): the side's usual sizes
 * (E->sizes), or with a constant input the master's over N + 4 entries: 5 for sizes 2
 * (N = 3, P = 12), 6 for sizes 4 (N = 5, P = 14). */
static inline int qbsim_expo_kernels(const qb_sim *s, int side)
{
    const int k = s->expo[side].sizes;
    if (!qbsim_expo_const_input(s, side))
        return k;
    return k == 2 ? 5 : (k == 4 ? 6 : k);
}

/* Swap rows r and p of two n-column row-major matrices A, B (the row exchange of a pivoted
 * elimination on [A | B]: expm.c's LU solve, sim_expo_maps.c's Gauss-Jordan inverse). */
static inline void qbsim_swap_rows(double *A, double *B, int n, int r, int p)
{
    int j;
    for (j = 0; j < n; ++j) {
        double t = A[r * n + j];
        A[r * n + j] = A[p * n + j];
        A[p * n + j] = t;
        t = B[r * n + j];
        B[r * n + j] = B[p * n + j];
        B[p * n + j] = t;
    }
}

/* The accelerator's kernels are inlined where their sizes are constants (sim_expo.c
 * qbsim_expo_period's switch), so that the compiler unrolls them for the usual sides. */
#if defined(__GNUC__)
#define QBSIM_KERNEL static inline __attribute__((always_inline))
#else
#define QBSIM_KERNEL static inline
#endif

/* y = A x for A stored by columns (column j: the nr coefficients of x_j): independent sums,
 * which the compiler vectorizes (the rows of a dot product would be one dependency chain). */
QBSIM_KERNEL void qbsim_gemv_cols_ld(const double *A, int lda, const double *x, int nr, int nc, double *y)
{
    /* each row's sum in two halves (even and odd columns), added at the end: the adds of a
     * row are one dependency chain, and its latency, not the arithmetic, sets the time */
    int r = 0, j;
    for (; r + 4 <= nr; r += 4) { /* four rows at a time */
        double y0 = 0.0, y1 = 0.0, y2 = 0.0, y3 = 0.0, z0 = 0.0, z1 = 0.0, z2 = 0.0, z3 = 0.0;
        const double *a = A + r;
        for (j = 0; j + 2 <= nc; j += 2, a += 2 * lda) {
            const double xj = x[j], xk = x[j + 1];
            const double *b = a + lda;
            y0 += a[0] * xj;
            y1 += a[1] * xj;
            y2 += a[2] * xj;
            y3 += a[3] * xj;
            z0 += b[0] * xk;
            z1 += b[1] * xk;
            z2 += b[2] * xk;
            z3 += b[3] * xk;
        }
        if (j < nc) {
            y0 += a[0] * x[j];
            y1 += a[1] * x[j];
            y2 += a[2] * x[j];
            y3 += a[3] * x[j];
        }
        y[r] = y0 + z0;
        y[r + 1] = y1 + z1;
        y[r + 2] = y2 + z2;
        y[r + 3] = y3 + z3;
    }
    for (; r < nr; ++r) { /* the last rows one at a time, in four quarters */
        double y0 = 0.0, y1 = 0.0, y2 = 0.0, y3 = 0.0;
        const double *a = A + r;
        for (j = 0; j + 4 <= nc; j += 4, a += 4 * lda) {
            y0 += a[0] * x[j];
            y1 += a[lda] * x[j + 1];
            y2 += a[2 * lda] * x[j + 2];
            y3 += a[3 * lda] * x[j + 3];
        }
        for (; j < nc; ++j, a += lda)
            y0 += a[0] * x[j];
        y[r] = (y0 + y1) + (y2 + y3);
    }
}

/* The same with the leading dimension nr (A exactly nr rows by columns). */
QBSIM_KERNEL void qbsim_gemv_cols(const double *A, const double *x, int nr, int nc, double *y)
{
    qbsim_gemv_cols_ld(A, nr, x, nr, nc, y);
}

/* y = A x over a fixed sparsity pattern of A (qbsim_sparse_rows, found at init): y[o] is
 * the sum of row o's nonzeros A[off] x[idx], in the order stored.  Why: the accelerator's
 * inputs w of z = [X, w] move by the inputs' own generator S (1 and u constant, the lag's
 * decay, the operator's chain a shift), so e^{S h} is mostly zeros and S at most one entry
 * a row; a dense product over them was most of an event's arithmetic. */
QBSIM_KERNEL void qbsim_sparse_apply(const qbsim_sparse_rows *sp, const double *A, const double *x, int n, double *y)
{
    int o, t;
    for (o = 0; o < n; ++o)
        y[o] = 0.0;
    for (t = 0; t < sp->nnz; ++t)
        y[sp->row[t]] += A[sp->off[t]] * x[sp->idx[t]];
}

/* The rows of X of a map over z = [X, w] (the first N of Z rows, by columns, leading
 * dimension Z): qbsim_gemv_cols_ld over rows 0 .. min(Z, 4 ceil(N / 4)) - 1, its blocks of
 * four rows; the rows of w it adds (y[N] ..) are the caller's to overwrite. */
QBSIM_KERNEL void qbsim_gemv_x_rows(const double *A, int Z, const double *x, int N, int nc, double *y)
{
    const int nr = (N + 3) / 4 * 4;
    qbsim_gemv_cols_ld(A, Z, x, nr < Z ? nr : Z, nc, y);
}

/* Regula falsi with the Illinois modification on a bracket [a, b] whose end b satisfies the
 * sought condition (an event's new mode, sim_ode.c locate): the next point (the secant's
 * root, or the middle when that falls outside; also sim_expo_event.c root_in's first), and
 * the update with its value fu, at_b when the condition holds there; an end kept twice has
 * its value halved, so that the bracket closes from both sides. */
static inline double qbsim_illinois_point(double a, double b, double fa, double fb)
{
    const double u = (a * fb - b * fa) / (fb - fa);
    return u > a && u < b ? u : 0.5 * (a + b);
}
static inline void qbsim_illinois_update(double *a, double *b, double *fa, double *fb, int *last, double u, double fu,
                                         int at_b)
{
    if (at_b) {
        *b = u;
        *fb = fu;
        if (*last == 1)
            *fa *= 0.5;
        *last = 1;
    } else {
        *a = u;
        *fa = fu;
        if (*last == -1)
            *fb *= 0.5;
        *last = -1;
    }
}

/* a . b over n entries (sim_expo.c, sim_expo_maps.c) */
static inline double qbsim_dot(const double *a, const double *b, int n)
{
    double a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0; /* four dependency chains (qbsim_gemv_cols_ld) */
    int i;
    for (i = 0; i + 4 <= n; i += 4) {
        a0 += a[i] * b[i];
        a1 += a[i + 1] * b[i + 1];
        a2 += a[i + 2] * b[i + 2];
        a3 += a[i + 3] * b[i + 3];
    }
    for (; i < n; ++i)
        a0 += a[i] * b[i];
    return (a0 + a1) + (a2 + a3);
}

/* ---------------------------------------------------------------- right-hand sides ---- */

typedef struct {
    double th, om;
} st2;

static inline st2 st2_axpy(st2 y, double a, st2 k)
{
    st2 r;
    r.th = y.th + a * k.th;
    r.om = y.om + a * k.om;
    return r;
}

/* d/dt (th, om) of side i, given the reaction torque tr already evaluated at y. */
static inline st2 rhs(const qb_sim *s, int i, st2 y, double tau, double tr)
{
    st2 d;
    d.th = y.om;
    d.om = qb_rotor_torque(tau, tr, y.om, s->B[i], s->tau_c[i], s->inv_vc[i]) * s->inv_J[i];
    return d;
}

/* Master: the reaction is the operator's torque at grid point j: tau_reac = -F (+ Jh th'',
 * which is in J_eff). */
static inline st2 rhs_master(const qb_sim *s, st2 y, double tau, int j)
{
    const double F = qb_operator_torque(&s->p->op, y.th, y.om, s->thi[j], s->thid[j], s->tauh[j]);
    return rhs(s, M, y, tau, -F);
}

/* Slave: the environment in a contact mode fixed by the caller. */
static inline st2 rhs_slave(const qb_sim *s, st2 y, double tau, int contact)
{
    return rhs(s, S, y, tau, contact ? qb_env_torque(&s->p->env, y.th, y.om) : 0.0);
}

static inline double applied(const qb_actuator *a, const double *decay, int j)
{
    return qb_actuator_output(a, decay[j]);
}

/* ----------------------------------------------------------- RK4 stages (shared) ---- */

static inline double filter_step(const double W[4], double af, double x0, double xm, double x1)
{
    return W[0] * af + W[1] * x0 + W[2] * xm + W[3] * x1;
}

/* The filter input x = (r/g0) th'' (+ cos(th + phi0)) at a stage. */
static inline double acc_in(const qb_sim *s, st2 y, st2 d)
{
    return qb_accel_true_g(s->acc_k, s->grav, s->phi0, d.om, y.th);
}

typedef struct {
    st2 y;             /* state at the end of the step */
    double x0, xm, x1; /* accelerometer-filter input at start, middle, end */
} rk4_out;

static inline rk4_out rk4_combine(const qb_sim *s, st2 y, double h, st2 k1, st2 k2, st2 k3, st2 k4,
                                  st2 y2, st2 y3, st2 y4)
{
    const double c = h / 6.0;
    rk4_out r;
    r.y.th = y.th + c * (k1.th + 2.0 * (k2.th + k3.th) + k4.th);
    r.y.om = y.om + c * (k1.om + 2.0 * (k2.om + k3.om) + k4.om);
    r.x0 = acc_in(s, y, k1);
    r.xm = 0.5 * (acc_in(s, y2, k2) + acc_in(s, y3, k3));
    r.x1 = acc_in(s, y4, k4);
    return r;
}

/* One RK4 step of the master over sub-step i (grid points 2i, 2i+1, 2i+2). */
static inline rk4_out rk4_master(const qb_sim *s, st2 y, int i)
{
    const int j = 2 * i;
    const double h = s->h, ta = applied(&s->act[M], s->decay, j),
                 tb = applied(&s->act[M], s->decay, j + 1), tc = applied(&s->act[M], s->decay, j + 2);
    const st2 k1 = rhs_master(s, y, ta, j);
    const st2 y2 = st2_axpy(y, 0.5 * h, k1);
    const st2 k2 = rhs_master(s, y2, tb, j + 1);
    const st2 y3 = st2_axpy(y, 0.5 * h, k2);
    const st2 k3 = rhs_master(s, y3, tb, j + 1);
    const st2 y4 = st2_axpy(y, h, k3);
    const st2 k4 = rhs_master(s, y4, tc, j + 2);
    return rk4_combine(s, y, h, k1, k2, k3, k4, y2, y3, y4);
}

/* One RK4 step of the master over sub-step i with its filter update (*af); the general
 * path for the master, in qbsim_integrate_rk4 and in the friction fast path. */
static inline st2 rk4_master_substep(const qb_sim *s, st2 y, double *af, int i)
{
    const rk4_out r = rk4_master(s, y, i);
    *af = filter_step(s->acc_weights, *af, r.x0, r.xm, r.x1);
    return r.y;
}

/* ------------------------------------------- saturated-linear friction (rotor.h) ---- */

/* The rotor's numerator with side i's friction model, not held (semi-implicit Euler, log). */
static inline double rotor_num(const qb_sim *s, int i, double tau, double tr, double om)
{
    if (s->fric_lin[i])
        return ((tau - tr) - s->B[i] * om) - s->tau_c[i] * qb_sat_sign(om, s->inv_vc[i]);
    return qb_rotor_torque(tau, tr, om, s->B[i], s->tau_c[i], s->inv_vc[i]);
}

/* The friction region of om: -1 (om <= -v_c), 0 (the band |om| < v_c), +1 (om >= v_c).  The
 * RK4 paths hold it fixed in a step and split a step whose end is in another region. */
static inline int fric_region(const qb_sim *s, int i, double om)
{
    const double x = om * s->inv_vc[i];
    return x >= 1.0 ? 1 : (x <= -1.0 ? -1 : 0);
}

/* The friction torque in the held region fr (its linear formula, continued). */
static inline double fric_held(const qb_sim *s, int i, double om, int fr)
{
    return fr == 0 ? s->tau_c[i] * (om * s->inv_vc[i]) : (double)fr * s->tau_c[i];
}

/* ------------------------------------------ the affine maps, applied (sim_linear.c) ---- */

/* The per-period constants a u + c of a sub-step map (th, om, a_f increment) for the held
 * input u (the friction path passes u[k] - tau_c sigma). */
static inline void lin_consts(const qb_sim_linstep *L, double u, double A[3])
{
    A[0] = L->a_th * u + L->c_th;
    A[1] = L->a_om * u + L->c_om;
    A[2] = L->a_af * u + L->c_af;
}

/* The same for the wall force at stages 2-4 (contact map). */
static inline void lin_force_consts(const qb_sim_linstep *L, double u, double F[3])
{
    int o;
    for (o = 0; o < 3; ++o)
        F[o] = L->f_a[o] * u + L->f_c[o];
}

/* One sub-step by the map L from (th, om): constants A, drive-table row t (6 per sub-step),
 * lag - u = b; th, om at its end. */
static inline void lin_state(const qb_sim_linstep *L, const double A[3], const double *t, double b,
                             double th, double om, double *th1, double *om1)
{
    *th1 = (L->p_th[0] * th + L->p_th[1] * om) + (A[0] + t[0] * b);
    *om1 = (L->p_om[0] * th + L->p_om[1] * om) + (A[1] + t[1] * b);
}

/* The same sub-step's accelerometer-filter update from (th, om, af) at its start. */
static inline double lin_af(const qb_sim_linstep *L, const double A[3], const double *t, double b,
                            double W0, double th, double om, double af)
{
    return W0 * af + ((L->p_af[0] * th + L->p_af[1] * om) + (A[2] + t[2] * b));
}

/* Both: the whole sub-step. */
static inline void lin_step(const qb_sim_linstep *L, const double A[3], const double *t, double b,
                            double W0, double th, double om, double af, double *th1, double *om1,
                            double *af1)
{
    lin_state(L, A, t, b, th, om, th1, om1);
    *af1 = lin_af(L, A, t, b, W0, th, om, af);
}

/* One sub-step row of the master's sub-step map Q[o] (sim_pwl.c: p_th, p_om, q_0, q_h, q_1)
 * from (th, om) and the grid inputs w0, wh, w1 at its start, middle and end. */
static inline double msub_row(const double q[5], double th, double om, double w0, double wh, double w1)
{
    return (q[0] * th + q[1] * om) + ((q[2] * w0 + q[3] * wh) + q[4] * w1);
}

/* 1 when the wall force is negative at a stage of the contact map's sub-step (no-pull wall):
 * f0 at the start, given; f1..f3 at the later stages from the map. */
static inline int lin_pulls(const qb_sim_linstep *L, const double F[3], const double *t, double b,
                            double th, double om, double f0)
{
    const double f1 = (L->f_y[0][0] * th + L->f_y[0][1] * om) + (F[0] + t[3] * b);
    const double f2 = (L->f_y[1][0] * th + L->f_y[1][1] * om) + (F[1] + t[4] * b);
    const double f3 = (L->f_y[2][0] * th + L->f_y[2][1] * om) + (F[2] + t[5] * b);
    return f0 < 0.0 || f1 < 0.0 || f2 < 0.0 || f3 < 0.0;
}

/* The master's period map from (thm, omm, afm) with the held input u and lag - u = b. */
static inline void master_period(const qb_sim_linperiod *Lm, double thm, double omm, double afm,
                                 double u, double b, double zm[3])
{
    int o;
    for (o = 0; o < 3; ++o)
        zm[o] = ((Lm->P[o][0] * thm + Lm->P[o][1] * omm) + Lm->P[o][2] * afm) +
                ((Lm->ga[o] * u + Lm->gb[o] * b) + (Lm->gc[o] + Lm->x[o]));
}

/* ------------------------------------------------------ cross-file functions ---- */

/* Flags of the internal entry points below (not part of the parameters, so not of the ABI
 * that callers fill in): QBSIM_RUN_FORCE_GENERAL never takes the RK4 fast paths (every
 * sub-step stage by stage), for the tests that compare a fast path with the general one. */
enum { QBSIM_RUN_FORCE_GENERAL = 1u, QBSIM_RUN_NO_ACCEL = 2u, QBSIM_RUN_NO_BOUND = 4u, QBSIM_RUN_NO_EXACT_EVENTS = 8u };
/* QBSIM_RUN_NO_ACCEL: the adaptive integrator never takes its exact accelerator
 * (sim_expo.c): every period by Dormand-Prince, for the tests that compare the two.
 * QBSIM_RUN_NO_BOUND: the accelerator without its excursion bound (every period to the
 * check points), for the tests of the bound.
 * QBSIM_RUN_NO_EXACT_EVENTS: an event's sub-interval by Dormand-Prince, not on the exact
 * solution (sim_expo_event.c), for the tests of the exact events.
 * Flags this core knows (qbsim_run_opts refuses others with QB_EINVAL). */
#define QBSIM_RUN_KNOWN_FLAGS 15u
/* Set by qb_sim_init_plant (sim.h, not a flag of qbsim_run_opts): the plant alone, its
 * drive commands from qb_sim_plant_step; the sampled part reads the sensors only. */
#define QBSIM_RUN_PLANT_ONLY 0x100u

/* sim.c: qb_sim_init with QBSIM_RUN_* flags (qb_sim_init: flags 0). */
QBSIM_INTERNAL int qbsim_init_opts(qb_sim *s, const qb_sim_params *p, double *work, int64_t work_len,
                                   unsigned flags);
/* sim.c: qb_sim_run_stats with QBSIM_RUN_* flags.  Exported from the shared library (not
 * hidden, though internal) because the Python tests reach it through ctypes
 * (tests/sim/sim_support.py); no public header declares it. */
int qbsim_run_opts(const qb_sim_params *p, double *work, int64_t work_len, double *out, int64_t n_rows,
                   int64_t *rows_done, int64_t *stats, unsigned flags);

/* sim_rk4.c: the accelerometer filter's exact-update weights for l = w dt (W[0] = e^-l). */
QBSIM_INTERNAL void qbsim_filter_weights(double l, double W[4]);
/* sim_rk4.c: RK4 sub-step i of the slave, split at a contact change. */
QBSIM_INTERNAL st2 qbsim_rk4_slave_substep(const qb_sim *s, st2 y, double *af, int i);
/* sim_rk4.c: RK4 sub-step i of side i (saturated-linear friction) in held modes, split at
 * every crossing of |om| = v_c (and, slave, of the wall). */
QBSIM_INTERNAL st2 qbsim_pwl_substep(qb_sim *s, int side, st2 y, double *af, int i);
/* sim_rk4.c: RK4 over the period, stage by stage (the general path). */
QBSIM_INTERNAL void qbsim_integrate_rk4(qb_sim *s);

/* sim_linear.c: the fast path the parameters may take, decided by one allowlist that asks
 * each model (friction, environment, operator, accelerometer, plant) whether it is linear
 * between events: a model kind it does not list runs the general path (QBSIM_FAST_NONE). */
QBSIM_INTERNAL qbsim_fast qbsim_fast_mode(const qb_sim_params *p, unsigned flags);
/* sim_linear.c: choose the fast path (s->fast, qbsim_fast_mode) and precompute its maps. */
QBSIM_INTERNAL void qbsim_fast_init(qb_sim *s);
/* sim_grid.c: the operator's signals for the period starting at t. */
QBSIM_INTERNAL void qbsim_operator_signals(qb_sim *s, double t);
/* sim_linear.c: RK4 over the period on the linear fast path (QBSIM_FAST_LINEAR). */
QBSIM_INTERNAL void qbsim_integrate_rk4_fast(qb_sim *s);
/* sim_linear.c: RK4 over the period where the tanh friction is saturated
 * (QBSIM_FAST_SATURATED_TANH). */
QBSIM_INTERNAL void qbsim_integrate_rk4_fric(qb_sim *s);
/* sim_grid.c: the press segments' polynomial constants (at init). */
QBSIM_INTERNAL void qbsim_press_poly_init(qb_sim *s);
/* sim_grid.c: fill this period's operator grid (thi, thid, tauh) if it is not filled yet. */
QBSIM_INTERNAL void qbsim_operator_grid(qb_sim *s);
/* sim_grid.c: QBSIM_FAST_LINEAR_SATURATED, the master's op_var and grid part of its period
 * map, on demand. */
QBSIM_INTERNAL void qbsim_master_grid_terms(qb_sim *s);
/* sim_pwl.c: the master's band-period tables (QBSIM_FAST_LINEAR_SATURATED, after its
 * sub-step maps). */
QBSIM_INTERNAL void qbsim_pwl_master_band_init(qb_sim *s);
/* sim_pwl.c: RK4 over the period with the saturated-linear friction model
 * (QBSIM_FAST_LINEAR_SATURATED). */
QBSIM_INTERNAL void qbsim_integrate_rk4_pwl(qb_sim *s);
/* expm.c: E = e^A for an n x n row-major A (n <= QBSIM_EXPM_MAX), scaling and squaring
 * with Pade approximants (Higham 2005).  Returns 0, or -1 (n out of range, a non-finite
 * entry or result, a singular Pade denominator).  For init-time use only (O(n^3)). */
#define QBSIM_EXPM_MAX 24
QBSIM_INTERNAL int qbsim_expm(int n, const double *A, double *E);
/* expm.c: C = A B (n x n row-major, C aliasing neither) and the solution of P X = Q (n x n
 * each; LU with partial pivoting, P overwritten, X into Q; -1 on a zero pivot), for the
 * accelerator's maps at init. */
QBSIM_INTERNAL void qbsim_matmul(int n, const double *A, const double *B, double *C);
QBSIM_INTERNAL int qbsim_solve(int n, double *P, double *Q);
/* expm.c: an upper bound of the spectral radius of the Z x Z row-major M (Z <=
 * QBSIM_EXPM_MAX), ||M^k||_1^(1/k) at k = 2^8; and A (n x n) by rows -> by columns in place. */
QBSIM_INTERNAL double qbsim_spectral_bound(int Z, const double *M);
QBSIM_INTERNAL void qbsim_transpose(int n, double *A);
/* The inverse of the Vandermonde matrix V[j][n] = v_j^n of the operator input's nodes
 * (expm.c): c_n = sum_j Vinv[n][j] e_j; 0, or -1 (singular). */
QBSIM_INTERNAL int qbsim_vandermonde_inverse(const double *v, double Vinv[QBSIM_EXPO_NODES][QBSIM_EXPO_NODES]);
/* sim_expo.c: the workspace doubles of the accelerator's maps (0 unless adaptive). */
QBSIM_INTERNAL int64_t qbsim_expo_len(const qb_sim_params *p);
/* sim_expo.c: build the accelerator's maps (after qbsim_adaptive_init). */
QBSIM_INTERNAL void qbsim_expo_init(qb_sim *s);
/* sim_expo_bound.c: the excursion bound's rows of mode md (its nev event functions
 * g_k = d_k + cg[k] . X) from its Van Loan matrix M (Z = P rows), z0 = Tq q, at build: 0, or
 * -1 (not finite).  Eh: e^{M Ts / (4 md->nc)} (row-major) when the caller has it, else NULL. */
QBSIM_INTERNAL int qbsim_expo_bound_rows(qbsim_expo_mode *md, int N, int P, int ne, double T, const double *M,
                                         const double *Tq, double cg[QBSIM_EXPO_NEV][QB_PLANT_MAX_STATES + 1],
                                         const double *Eh);
/* sim_expo.c: side `side` over the period [t_k, t_k + Ts] by the exact maps, when its held
 * modes at t_k are linear (and the operator input is a polynomial within the tolerance):
 * whole when no event function can change sign in it, else interval by interval with
 * Dormand-Prince over the intervals the maps cannot take.  1, the state advanced; 0,
 * nothing changed (Dormand-Prince takes the period); -1, the step budget ran out.  The
 * caller has checked that the period has no input join. */
QBSIM_INTERNAL int qbsim_expo_period(qb_sim *s, int side);
/* sim_ode.c: Dormand-Prince over [t0, t1] of the period (from t_k) from X (NX doubles,
 * updated) in the held modes, which it flips at the events: 0, or -1 (the step budget). */
QBSIM_INTERNAL int qbsim_ode_span(qb_sim *s, int side, double *X, double t0, double t1);
/* Flip Dormand-Prince's mode m (MODE_*) of the held modes `mode` to nv at the state X, as
 * its event handling does (sim_ode.c). */
QBSIM_INTERNAL void qbsim_flip_mode(const qb_sim *s, int side, int *mode, int m, int nv, const double *X);
/* sim_expo.c: the side's sparsity patterns (wmap, wgen, zg, each mode's mx), from its
 * built modes and input maps, and its period kernel for its sizes (E->period). */
QBSIM_INTERNAL void qbsim_expo_patterns(qbsim_expo_side *E);
/* The accelerator's mode slot of the side's held modes at z (sim_expo.c). */
QBSIM_INTERNAL int qbsim_expo_slot(const qb_sim *s, int side, const double *z);
/* The exact events of a sub-interval [*t, tb] from z (sim_expo_event.c) by the kernel
 * kern (qbsim_expo_kernels of the period): 1 when z is the state at tb, 0 when
 * Dormand-Prince must take [*t, tb] from z (*t, z: as far as it got). */
QBSIM_INTERNAL int qbsim_expo_exact(qb_sim *s, int side, int kern, double *z, double *t, double tb);
/* sim_ode.c: the adaptive integrator's initial state and modes (after the plant blocks). */
QBSIM_INTERNAL void qbsim_adaptive_init(qb_sim *s);
/* sim_ode.c: both sides over the period, Dormand-Prince 5(4) with events; QB_OK or
 * QB_ESTEPS (the step budget QB_ODE_MAX_STEPS ran out). */
QBSIM_INTERNAL int qbsim_integrate_adaptive(qb_sim *s);
/* sim_ode.c: the true reaction torque tau_reac of a side at t_k+ (the log). */
QBSIM_INTERNAL double qbsim_adaptive_reaction(qb_sim *s, int side);

#endif /* QBILATERAL_SIM_INTERNAL_H */
