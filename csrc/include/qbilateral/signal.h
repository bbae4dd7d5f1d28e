/*
 * qbilateral/signal.h -- prescribed time signals: the operator's intended motion and torque.
 *
 * Port: out x(t), x'(t) for any t >= 0 (units of the signal: rad or N m).
 * Types:
 *   ZERO    x = 0.
 *   SINES   x = offset + sum_i A_i sin(w_i t + phi_i)       (w_i [rad/s], phi_i [rad])
 *   PRESS   a repeated press cycle of period T1 + T2 + T3 + T4, from x0 to x1:
 *             approach  [0, T1):      x = x0 + (x1 - x0) S(t / T1)
 *             hold      [T1, T1+T2):  x = x1
 *             release   next T3:      x = x1 + (x0 - x1) S(t' / T3)
 *             rest      next T4:      x = x0
 *           S(u) = u^3 (10 - 15 u + 6 u^2) (quintic smoothstep: position, velocity and
 *           acceleration are continuous, so a human-like approach has no jerk impulse;
 *           and it costs no transcendental function).
 *   SERIES  piecewise-linear through (t_j, x_j) (t_j strictly increasing), held constant
 *           outside [t_0, t_last]; x' is the slope of the segment.
 *
 * Non-smooth points (qb_signal_next_kink): PRESS at the segment joins k P + {T1, T1 + T2,
 * T1 + T2 + T3, P} (P the period; S''' jumps there: x is C2); SERIES at every t_j (the
 * slope jumps; at t_0 and t_last the hold begins or ends); ZERO and SINES have none.  An
 * error-controlled integrator makes them step ends (docs/sim.md "Integrators").
 *
 * Fast path: the integrators need x at the fixed grid t_k + j dtau (j < n_grid) of every
 * sample.  For SINES, qb_signal_fill() uses sin(a + b) = sin a cos b + cos a sin b with
 * cos/sin(w_i j dtau) tabulated once (caller-owned table), so one sin/cos pair per
 * component and sample replaces 2 n_grid of them.  The other types are cheap to evaluate.
 *
 * Memory: QB_SIGNAL_STATE_LEN(n_sines, n_grid) caller-owned doubles for the tables.
 */
#ifndef QBILATERAL_SIGNAL_H
#define QBILATERAL_SIGNAL_H

#include <stdint.h>

enum { QB_SIGNAL_ZERO = 0, QB_SIGNAL_SINES = 1, QB_SIGNAL_PRESS = 2, QB_SIGNAL_SERIES = 3 };

#define QB_SIGNAL_MAX_SINES 16
#define QB_SIGNAL_STATE_LEN(n_sines, n_grid) (2 * (n_sines) * (n_grid))

typedef struct {
    int type;
    int n_sines;                              /* SINES: 1..QB_SIGNAL_MAX_SINES */
    double amplitude[QB_SIGNAL_MAX_SINES];    /* A_i */
    double omega[QB_SIGNAL_MAX_SINES];        /* w_i [rad/s] */
    double phase[QB_SIGNAL_MAX_SINES];        /* phi_i [rad] */
    double offset;                            /* SINES */
    double x0, x1;                            /* PRESS: start and press values */
    double t_approach, t_hold, t_release, t_rest; /* PRESS [s]; approach, release > 0 */
    const double *series_t, *series_x;        /* SERIES */
    int64_t series_n;                         /* >= 1 */
} qb_signal_params;

typedef struct {
    const qb_signal_params *p;
    int n_grid;
    double dtau;
    const double *cos_tab, *sin_tab; /* [i * n_grid + j] = cos/sin(w_i j dtau) */
    int64_t hint;                    /* SERIES: segment of the last lookup */
    double period;                   /* PRESS */
} qb_signal;

/** Bind, validate and tabulate.  state may be NULL when the type is not SINES. */
int qb_signal_init(qb_signal *s, const qb_signal_params *p, double dtau, int n_grid, double *state);
/** x(t) and x'(t) at any t (direct evaluation). */
void qb_signal_eval(qb_signal *s, double t, double *x, double *dx);

/** PRESS: one smooth segment from xa to xb over T [s]: the quintic smoothstep S(u),
 *  u = tc / T, x = xa + (xb - xa) S(u), and its time derivative x' (qb_signal_press_at's
 *  ramps; inline for the simulation's per-period polynomial, sim_grid.c). */
static inline void qb_signal_press_ramp(double xa, double xb, double T, double tc, double *x, double *dx)
{
    const double u = tc / T, u2 = u * u;
    const double S = u2 * u * (10.0 + u * (-15.0 + 6.0 * u));
    const double dS = 30.0 * u2 * (1.0 - u) * (1.0 - u);
    *x = xa + (xb - xa) * S;
    *dx = (xb - xa) * dS / T;
}
/** PRESS: x(t) and x'(t) at the cycle phase tc in [0, period) (what qb_signal_eval takes
 *  after reducing t modulo the period). */
void qb_signal_press_at(const qb_signal_params *p, double tc, double *x, double *dx);
/** The first time > t [s] at which x(t) is not smooth (above), or +HUGE_VAL when there is
 *  none.  SERIES: a binary search (O(log n)); PRESS: O(1).  No state is changed. */
double qb_signal_next_kink(const qb_signal *s, double t);
/** x, x' at t0 + j dtau for j < n_grid. */
void qb_signal_fill(qb_signal *s, double t0, double *x, double *dx);
/** SINES only, the two halves of qb_signal_fill: the phasors s0_i = A_i sin(w_i t0 + phi_i),
 *  c0_i = A_i cos(w_i t0 + phi_i) (n_sines each), and x, x' at t0 + j dtau for j < n
 *  (n <= n_grid) from them, so that x_j = offset + sum_i (s0_i cos_ij + c0_i sin_ij) and
 *  x'_j = sum_i w_i (c0_i cos_ij - s0_i sin_ij); the same arithmetic as qb_signal_fill.  A
 *  caller that needs only a few grid points (or linear functionals of x on the grid, from
 *  the phasors) avoids filling the whole grid. */
void qb_signal_phasors(const qb_signal *s, double t0, double *s0, double *c0);
void qb_signal_fill_phasors(const qb_signal *s, const double *s0, const double *c0, double *x,
                            double *dx, int n);

#endif /* QBILATERAL_SIGNAL_H */
