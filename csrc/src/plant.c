/* The plant block of one side (qbilateral/plant.h): an n-state linear part with the
 * friction and contact-point elements.  Matrices are row-major with stride n. */
#include "qbilateral/plant.h"

#include <math.h>
#include <string.h>

void qb_plant_rigid(qb_plant_params *p, const qb_rotor_params *r, double th0, double om0, double Jh)
{
    const double iJ = 1.0 / r->inertia, a = -r->damping * iJ;
    memset(p, 0, sizeof *p);
    p->n = 2;
    p->A[1] = 1.0;         /* th' = om */
    p->A[3] = a;           /* om' = -B/J om + (tau - f + tau_ext) / J */
    p->B[2] = p->B[3] = iJ;
    p->C[0] = 1.0;         /* th_enc = th */
    p->C[2] = 1.0;         /* th_contact = th */
    p->C[5] = 1.0;         /* om_contact = om */
    p->C[7] = a;           /* acc = om' */
    p->D[6] = p->D[7] = iJ;
    p->x0[0] = th0;
    p->x0[1] = om0;
    p->coulomb = r->coulomb;
    p->coulomb_velocity = r->coulomb_velocity;
    p->friction_model = r->friction_model;
    p->friction_row = 1;
    p->contact_inertia = Jh;
}

static int finite_all(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

int qb_plant_init(qb_plant *b, const qb_plant_params *p)
{
    int n, i, j;
    if (b == NULL || p == NULL || p->n < 1 || p->n > QB_PLANT_MAX_STATES)
        return -1;
    n = p->n;
    if (!finite_all(p->A, n * n) || !finite_all(p->B, 2 * n) || !finite_all(p->C, 4 * n) ||
        !finite_all(p->D, 8) || !finite_all(p->x0, n))
        return -1;
    for (i = 0; i < 6; ++i) /* th_enc, th_contact, om_contact: strictly proper */
        if (p->D[i] != 0.0)
            return -1;
    if (!(p->coulomb >= 0.0) || !(p->coulomb_velocity > 0.0) || p->friction_row >= n ||
        (p->friction_model != QB_FRICTION_TANH && p->friction_model != QB_FRICTION_LINEAR_SATURATED) ||
        !(p->contact_inertia >= 0.0))
        return -1;
    b->p = p;
    b->n = n;
    b->inv_vc = 1.0 / p->coulomb_velocity;
    b->has_fric = p->coulomb > 0.0 && p->friction_row >= 0;
    for (j = 0; j < QB_PLANT_N_OUT; ++j) { /* the outputs that are a state (a rigid rotor's) */
        int unit = -1, ok = p->D[2 * j] == 0.0 && p->D[2 * j + 1] == 0.0;
        for (i = 0; i < n && ok; ++i)
            if (p->C[j * n + i] == 1.0 && unit < 0)
                unit = i;
            else
                ok = p->C[j * n + i] == 0.0;
        b->out_state[j] = ok ? unit : -1;
    }
    /* om_contact' = c2 x' = (c2 A) x + (c2 B) u */
    for (j = 0; j < n; ++j) {
        double s = 0.0;
        for (i = 0; i < n; ++i)
            s += p->C[2 * n + i] * p->A[i * n + j];
        b->ca[j] = s;
    }
    for (j = 0; j < 2; ++j) {
        double s = 0.0;
        for (i = 0; i < n; ++i)
            s += p->C[2 * n + i] * p->B[i * 2 + j];
        b->cb[j] = s;
    }
    /* a contact inertia needs the contact point to respond to tau_ext (1 + Jh cb1 > 0) */
    if (!(1.0 + p->contact_inertia * b->cb[1] > 0.0))
        return -1;
    b->inv_mass = 1.0 / (1.0 + p->contact_inertia * b->cb[1]);
    return 0;
}

int qb_plant_friction_region(const qb_plant *b, const double *x)
{
    double v;
    if (!b->has_fric || b->p->friction_model != QB_FRICTION_LINEAR_SATURATED)
        return 0;
    v = x[b->p->friction_row] * b->inv_vc;
    return v >= 1.0 ? 1 : (v <= -1.0 ? -1 : 0);
}

double qb_plant_friction(const qb_plant *b, const double *x, int region)
{
    const qb_plant_params *p = b->p;
    double v;
    if (!b->has_fric)
        return 0.0;
    v = x[p->friction_row];
    if (p->friction_model == QB_FRICTION_TANH)
        return p->coulomb * qb_smooth_sign(v, b->inv_vc);
    if (region == QB_PLANT_REGION_FREE)
        return p->coulomb * qb_sat_sign(v, b->inv_vc);
    return region == 0 ? p->coulomb * (v * b->inv_vc) : (double)region * p->coulomb;
}

/* s0 + sum_i c_i x_i over n terms, in order.  Called with n a constant for the usual
 * blocks (a rigid rotor: 2 states, a two-inertia joint: 4), which the compiler unrolls:
 * these rows are called every period and at every stage, and a loop of two terms is
 * mostly its own overhead. */
static inline double row_dot(double s0, const double *c, const double *x, int n)
{
    double s = s0;
    int i;
    for (i = 0; i < n; ++i)
        s += c[i] * x[i];
    return s;
}

static inline double row_dot_sized(double s0, const double *c, const double *x, int n)
{
    switch (n) {
    case 2: return row_dot(s0, c, x, 2);
    case 4: return row_dot(s0, c, x, 4);
    default: return row_dot(s0, c, x, n);
    }
}

double qb_plant_output(const qb_plant *b, const double *x, int o, double tau_net, double tau_ext)
{
    const int n = b->n;
    if (b->out_state[o] >= 0) /* the row's sum itself (up to the sign of a zero) */
        return x[b->out_state[o]];
    return row_dot_sized(0.0, b->p->C + o * n, x, n) + (b->p->D[2 * o] * tau_net + b->p->D[2 * o + 1] * tau_ext);
}

double qb_plant_contact_torque(const qb_plant *b, const double *x, double tau_net, double F)
{
    const double Jh = b->p->contact_inertia;
    if (Jh == 0.0)
        return F;
    return (F - Jh * (row_dot_sized(0.0, b->ca, x, b->n) + b->cb[0] * tau_net)) * b->inv_mass;
}

void qb_plant_deriv(const qb_plant *b, const double *x, double tau_net, double tau_ext, double *dx)
{
    const qb_plant_params *p = b->p;
    const int n = b->n;
    int i;
    for (i = 0; i < n; ++i)
        dx[i] = row_dot_sized(p->B[2 * i] * tau_net + p->B[2 * i + 1] * tau_ext, p->A + i * n, x, n);
}
