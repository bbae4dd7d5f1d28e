/* Pseudo-derivative and RFOB, Tustin-discretized; see qbilateral/observer.h. */
#include "qbilateral/observer.h"

#include <float.h>
#include <math.h>
#include <stddef.h>

int qb_pseudo_derivative_init(qb_pseudo_derivative *pd, double cutoff, double ts)
{
    if (pd == NULL || !(cutoff > 0.0) || !(ts > 0.0))
        return -1;
    pd->a = (2.0 - cutoff * ts) / (2.0 + cutoff * ts);
    pd->c = 2.0 * cutoff / (2.0 + cutoff * ts);
    pd->x = pd->v = 0.0;
    pd->started = 0;
    return 0;
}

double qb_pseudo_derivative_step(qb_pseudo_derivative *pd, double x)
{
    if (!pd->started) {
        pd->x = x;
        pd->v = 0.0;
        pd->started = 1;
        return 0.0;
    }
    pd->v = pd->a * pd->v + pd->c * (x - pd->x);
    if (fabs(pd->v) < DBL_MIN) /* a decayed estimate: 0, not subnormal (observer.h) */
        pd->v = 0.0;
    pd->x = x;
    return pd->v;
}

int qb_rfob_init(qb_rfob *ob, double cutoff, double ts, double Jn, double Bn)
{
    if (ob == NULL || !(cutoff > 0.0) || !(ts > 0.0) || !(Jn > 0.0))
        return -1;
    ob->a = (2.0 - cutoff * ts) / (2.0 + cutoff * ts);
    ob->b = cutoff * ts / (2.0 + cutoff * ts);
    ob->g = cutoff;
    ob->Jn = Jn;
    ob->Bn = Bn;
    ob->w = ob->y = 0.0;
    ob->started = 0;
    return 0;
}

double qb_rfob_step(qb_rfob *ob, double tau, double v, double tau_ff)
{
    const double jgv = ob->Jn * ob->g * v;
    const double w = tau + jgv - ob->Bn * v - tau_ff;
    if (!ob->started) {
        ob->w = ob->y = w;
        ob->started = 1;
    } else {
        ob->y = ob->a * ob->y + ob->b * (w + ob->w);
        ob->w = w;
    }
    return ob->y - jgv;
}
