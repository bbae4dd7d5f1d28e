/*
 * qbilateral/plant.h -- the TRUE plant of one side (master or slave) as a block of n states:
 * any device of docs/device-schema.md (rigid, two-inertia, lti).
 *
 * Ports (the device schema's, in its order; all SI):
 *   inputs   u[0] = tau      motor torque [N m]
 *            u[1] = tau_ext  external torque at the contact point [N m] (operator on the
 *                            master, environment on the slave), positive in the direction
 *                            of positive motion (the paper's d = -tau_ext)
 *   outputs  y[0] = th_enc      encoder angle [rad]
 *            y[1] = th_contact  contact point angle [rad]
 *            y[2] = om_contact  contact point speed [rad/s]
 *            y[3] = acc         accelerometer's angular acceleration [rad/s^2]
 * Equations (A, B, C, D row-major, n <= QB_PLANT_MAX_STATES):
 *     x' = A x + B [tau - f(x), tau_ext],      y = C x + D [tau - f(x), tau_ext]
 * with the nonlinear elements reached only through this block's functions:
 *   - Coulomb friction f(x) = tau_c smooth_sign(x[friction_row]) on one velocity state, a
 *     torque at the motor (it enters through the motor-torque column of B and D):
 *     smooth_sign = tanh(v / v_c) (QB_FRICTION_TANH) or clamp(v / v_c, -1, 1)
 *     (QB_FRICTION_LINEAR_SATURATED: three linear regions, qb_plant_friction_region);
 *     friction_row < 0 or tau_c = 0: none;
 *   - the contact point: an external force law F (the operator's impedance, the wall)
 *     acts there through tau_ext; a mass moving with the contact point (the operator's
 *     hand, contact_inertia Jh) is closed in exactly: tau_ext = F - Jh om_contact', solved
 *     for tau_ext because om_contact' depends on it (qb_plant_contact_torque);
 *   - gravity: the rigid rotor of this project has none in its dynamics (a vertical
 *     shaft); the accelerometer's gravity term belongs to the sensor (sensors.h), read
 *     at th_enc.
 * The rigid rotor of rotor.h is the 2-state instance (qb_plant_rigid): x = [th, om],
 *     A = [[0, 1], [0, -B/J]], B = [[0, 0], [1/J, 1/J]], C = [[1, 0], [1, 0], [0, 1],
 *     [0, -B/J]], D = [[0, 0], [0, 0], [0, 0], [1/J, 1/J]], friction on row 1.
 * A two-inertia side (states th_m, om_m, th_l, om_l) has its friction on row 1 (the motor).
 *
 * CMSIS style: const parameters (qb_plant_params), derived constants in qb_plant (filled by
 * qb_plant_init), the state vector x is the caller's.  No allocation, no globals, no I/O.
 */
#ifndef QBILATERAL_PLANT_H
#define QBILATERAL_PLANT_H

#include "qbilateral/rotor.h"

#define QB_PLANT_MAX_STATES 12
enum { QB_PLANT_IN_TAU = 0, QB_PLANT_IN_TAU_EXT = 1, QB_PLANT_N_IN = 2 };
enum {
    QB_PLANT_OUT_TH_ENC = 0,
    QB_PLANT_OUT_TH_CONTACT = 1,
    QB_PLANT_OUT_OM_CONTACT = 2,
    QB_PLANT_OUT_ACC = 3,
    QB_PLANT_N_OUT = 4
};
/** qb_plant_friction's region argument: evaluate the model itself (not a held region). */
#define QB_PLANT_REGION_FREE 2

typedef struct {
    int n;                                          /* states, 1..QB_PLANT_MAX_STATES (0: unused) */
    double A[QB_PLANT_MAX_STATES * QB_PLANT_MAX_STATES]; /* n x n, row-major (stride n) */
    double B[QB_PLANT_MAX_STATES * QB_PLANT_N_IN];  /* n x 2 */
    double C[QB_PLANT_N_OUT * QB_PLANT_MAX_STATES]; /* 4 x n */
    double D[QB_PLANT_N_OUT * QB_PLANT_N_IN];       /* 4 x 2; rows 0-2 zero (strictly proper) */
    double x0[QB_PLANT_MAX_STATES];                 /* initial state */
    double coulomb;                                 /* tau_c [N m], >= 0 */
    double coulomb_velocity;                        /* v_c [rad/s], > 0 */
    int friction_model;                             /* QB_FRICTION_* (rotor.h) */
    int friction_row;                               /* velocity state of the friction, -1: none */
    double contact_inertia;                         /* Jh [kg m^2] moving with the contact point, >= 0 */
} qb_plant_params;

/** The block: its parameters and the constants derived at init. */
typedef struct {
    const qb_plant_params *p;
    int n;
    double inv_vc;   /* 1 / v_c */
    int has_fric;    /* tau_c > 0 and a friction row */
    /* om_contact' = ca . x + cb[0] (tau - f) + cb[1] tau_ext (om_contact is strictly proper) */
    double ca[QB_PLANT_MAX_STATES], cb[2];
    double inv_mass; /* 1 / (1 + Jh cb[1]) */
    int out_state[QB_PLANT_N_OUT]; /* output o is the state x[out_state[o]] itself (its row
                                    * of C a unit vector, of D zero), else -1 */
} qb_plant;

/** Fill p with the rigid rotor J th'' = tau - B om - tau_c smooth_sign(om) + tau_ext (rotor.h),
 *  initial state (th0, om0), contact inertia Jh. */
void qb_plant_rigid(qb_plant_params *p, const qb_rotor_params *r, double th0, double om0, double Jh);
/** Check the parameters and derive the constants.  Returns 0 or -1 (invalid: n out of range,
 *  non-finite entries, a nonzero D in rows 0-2, v_c <= 0, tau_c < 0, a friction row out of
 *  range, or 1 + Jh cb[1] <= 0). */
int qb_plant_init(qb_plant *b, const qb_plant_params *p);
/** The friction region of the saturated-linear model at x: -1 (v <= -v_c), 0 (|v| < v_c),
 *  +1 (v >= v_c); 0 for the tanh model and without friction (one smooth region). */
int qb_plant_friction_region(const qb_plant *b, const double *x);
/** The friction torque f(x) [N m]: the model (region = QB_PLANT_REGION_FREE), or the linear
 *  formula of a held saturated-linear region (-1, 0, +1), continued past its bounds so that
 *  an integrator holding the region sees a smooth right-hand side. */
double qb_plant_friction(const qb_plant *b, const double *x, int region);
/** Output o (QB_PLANT_OUT_*) at state x with the net motor torque tau_net = tau - f(x). */
double qb_plant_output(const qb_plant *b, const double *x, int o, double tau_net, double tau_ext);
/** tau_ext when the force F [N m] acts at the contact point through the contact inertia Jh:
 *  tau_ext = (F - Jh (ca . x + cb[0] tau_net)) / (1 + Jh cb[1])  (= F when Jh = 0). */
double qb_plant_contact_torque(const qb_plant *b, const double *x, double tau_net, double F);
/** dx = A x + B [tau_net, tau_ext]. */
void qb_plant_deriv(const qb_plant *b, const double *x, double tau_net, double tau_ext, double *dx);

#endif /* QBILATERAL_PLANT_H */
