/*
 * qbilateral/environment.h -- the environment the slave touches.
 *
 * Ports: in th, om (slave angle [rad], speed [rad/s]); out tau_reac_s [N m] (the torque the
 * environment takes from the slave: J th'' = tau - ... - tau_reac_s).
 * Contact when th > th_w (the wall angle); out of contact tau_reac_s = 0.  In contact,
 * with the penetration delta = th - th_w:
 *     Kelvin-Voigt:  f = Ke delta + De om
 *     Hunt-Crossley: f = delta^n (Ke + De om)   (Ke [N m/rad^n], De [N m s/rad^(n+1)])
 *     no_pull:       f = max(f, 0)  (a wall can push, not pull)
 * Kelvin-Voigt without no_pull is the reference problem's wall (its damping term pulls
 * during separation).  Hunt-Crossley's force is continuous at contact onset (zero at
 * delta = 0); Kelvin-Voigt's jumps by De om, which is why the RK4 integrator splits the
 * sub-step at the crossing (sim_rk4.c).
 * Presets (values within the estimates of docs/paper-values.md: Environment, reasons there):
 *     aluminium  Ke = 1e4 N m/rad, De = 0.05 N m s/rad
 *     sponge     Ke = 3 N m/rad,   De = 0.015 N m s/rad
 * (the preset values are filled in by the Python configuration, not here).
 */
#ifndef QBILATERAL_ENVIRONMENT_H
#define QBILATERAL_ENVIRONMENT_H

#include <math.h>

/* QB_ENV_N_TYPES counts the kinds (a new kind goes before it).  The simulator's fast paths
 * take only the kinds listed in their allowlist (sim_linear.c qbsim_fast_mode): a new kind
 * runs the general integrators until it is listed there. */
enum { QB_ENV_NONE = 0, QB_ENV_KELVIN_VOIGT = 1, QB_ENV_HUNT_CROSSLEY = 2, QB_ENV_N_TYPES };

typedef struct {
    int type;         /* QB_ENV_* */
    int no_pull;      /* 1: clamp f >= 0 */
    double position;  /* th_w [rad] */
    double stiffness; /* Ke */
    double damping;   /* De */
    double exponent;  /* n > 0 (Hunt-Crossley) */
} qb_env_params;

/** The wall angle that decides contact: +inf for QB_ENV_NONE (never in contact). */
static inline double qb_env_wall(const qb_env_params *p)
{
    return p->type == QB_ENV_NONE ? INFINITY : p->position;
}

/** f in contact (the caller decides contact, so an integrator can hold the mode fixed). */
static inline double qb_env_torque(const qb_env_params *p, double th, double om)
{
    double f;
    if (p->type == QB_ENV_HUNT_CROSSLEY) {
        /* clamp: an RK4 stage inside a contact step may sit just outside the wall */
        const double d = th - p->position;
        f = pow(d > 0.0 ? d : 0.0, p->exponent) * (p->stiffness + p->damping * om);
    } else {
        f = p->stiffness * (th - p->position) + p->damping * om;
    }
    if (p->no_pull && f < 0.0)
        f = 0.0;
    return f;
}

#endif /* QBILATERAL_ENVIRONMENT_H */
