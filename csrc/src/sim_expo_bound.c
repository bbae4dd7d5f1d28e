/* The exact accelerator's excursion bound (sim_expo.c, docs/sim.md "Integrators",
 * *Accelerator*): per held mode, the rows that bound how far each event function can move
 * in one period, built at init from the mode's Van Loan matrix (sim_expo_maps.c build_mode). */
#include "sim_internal.h"

#include <string.h>

#define NX (QB_PLANT_MAX_STATES + 1)
#define ZMAX (NX + 3 + QBSIM_EXPO_NODES)

/* The excursion bound (the period's first test, qbsim_expo_period): per event function
 * g_k = d_k + c_k . X (c_k = cg[k], over the absolute X) a row W_k with
 * |g_k(t) - g_k(0)| <= sum_j W_kj |qt_j| for t in [0, Ts]; a mode whose every g_k(0) exceeds
 * its bound cannot reach an event in the period, and the check points are not needed.
 *
 * Coordinates.  Over q itself the bound would be loose where the state sits at an
 * equilibrium of large opposite terms (a slave pressed on the wall: Ke times the penetration
 * against the motor torque; a master held on the operator's spring: Kh th against Kh
 * th_int), each term's column bounded alone.  So qt is q about the equilibrium of the
 * period's constant inputs: xi = X0 - X_ref - K (1, u_k, e_0), K = -A^-1 [b_1, b_u, b_e]
 * (the plant part A of M; K = 0 where A is singular, a free rotor), and e_j - e_0 for the
 * nodes j > 0; qt's other entries are q's.  Then the constant inputs leave X(t) - X(0)
 * (their columns of W vanish up to rounding) and what is bounded is the motion's own size.
 * Any K gives a valid bound (qt is an exact change of coordinates); K decides its tightness.
 *
 * Rows.  With Delta_kj(t) the coefficient of qt_j in g_k(t) - g_k(0),
 * W_kj = max_i |Delta_kj(t_i)| + h max_i |Delta_kj'(t_i)| on the grid t_i = i h of
 * 4 nc intervals (the mode's check intervals, nc >= rho Ts / THETA).  That covers the
 * supremum between grid points (at most the larger end value plus h / 2 sup |Delta'|): with
 * rho h <= THETA / 4 = 1/4 the derivative changes by less than e^{1/4} - 1 = 28 % within an
 * interval, inside the factor 2 taken.  A row over z is propagated, not the matrix:
 * r(t + h) = r(t) e^{M h}.  Layout at md->bw: per
 * event k (N + P doubles) c_k, then W_k; after the NEV events, K by columns (3 N). */
int qbsim_expo_bound_rows(qbsim_expo_mode *md, int N, int P, int ne, double T, const double *M, const double *Tq,
                          double cg[QBSIM_EXPO_NEV][QB_PLANT_MAX_STATES + 1], const double *Eh_given)
{
    const int Z = P; /* z = [X, w] has q's length */
    const int steps = 4 * md->nc;
    const double h = T / (double)steps;
    const int ie = N + 3, cols[3] = {N, N + 1, N + 3};
    double MT[ZMAX * ZMAX], Eh[ZMAX * ZMAX], r[ZMAX], r1[ZMAX], dr[ZMAX], dmax[ZMAX], a[ZMAX], d[ZMAX];
    double *K = md->bw + (size_t)(QBSIM_EXPO_NEV * (N + P));
    int k, i, j, l, ip;
    { /* K = -A^-1 [b_1, b_u, b_e] (b_e: 0 without an operator input) */
        double A[NX * NX], B[NX * NX], kmax = 0.0;
        memset(B, 0, sizeof B);
        for (i = 0; i < N; ++i) {
            for (j = 0; j < N; ++j)
                A[i * N + j] = M[i * Z + j];
            for (j = 0; j < 3; ++j)
                B[i * N + j] = j < 2 || ne > 0 ? -M[i * Z + cols[j]] : 0.0;
        }
        if (N < 3 || qbsim_solve(N, A, B) != 0)
            memset(B, 0, sizeof B);
        for (i = 0; i < N * N; ++i)
            kmax = fmax(kmax, fabs(B[i]));
        if (!(kmax < 1e8)) /* (near-)singular: the bound about X_ref */
            memset(B, 0, sizeof B);
        for (i = 0; i < N; ++i)
            for (j = 0; j < 3; ++j)
                K[j * N + i] = B[i * N + j];
    }
    if (Eh_given != NULL) {
        memcpy(Eh, Eh_given, sizeof(double) * (size_t)(Z * Z));
    } else {
        for (i = 0; i < Z * Z; ++i)
            MT[i] = M[i] * h;
        if (qbsim_expm(Z, MT, Eh) != 0)
            return -1;
    }
    for (k = 0; k < md->nev; ++k) {
        double *row = md->bw + (size_t)(k * (N + P)), *W = row + N;
        memcpy(row, cg[k], sizeof(double) * (size_t)N);
        for (j = 0; j < Z; ++j)
            r[j] = j < N ? cg[k][j] : 0.0;
        for (j = 0; j < P; ++j)
            W[j] = dmax[j] = 0.0;
        for (ip = 0; ip <= steps; ++ip) {
            if (ip > 0) { /* r <- r e^{M h} */
                for (j = 0; j < Z; ++j) {
                    double acc = 0.0;
                    for (l = 0; l < Z; ++l)
                        acc += r[l] * Eh[l * Z + j];
                    r1[j] = acc;
                }
                memcpy(r, r1, sizeof(double) * (size_t)Z);
            }
            for (j = 0; j < Z; ++j) { /* the rate: r M */
                double acc = 0.0;
                for (l = 0; l < Z; ++l)
                    acc += r[l] * M[l * Z + j];
                dr[j] = acc;
            }
            for (j = 0; j < P; ++j) { /* over q: (r - c_k on X0) Tq, and its rate dr Tq */
                if (j < ie) { /* Tq is the identity on (X0, 1, u, lag - u) */
                    a[j] = r[j] - (j < N ? cg[k][j] : 0.0);
                    d[j] = dr[j];
                    continue;
                }
                a[j] = d[j] = 0.0;
                for (l = ie; l < Z; ++l) { /* and maps the nodes to the chain w */
                    a[j] += r[l] * Tq[l * P + j];
                    d[j] += dr[l] * Tq[l * P + j];
                }
            }
            for (j = 0; j < 3; ++j) /* over qt: X0 = xi + K (1, u, e_0) + X_ref ... */
                for (i = 0; i < N; ++i) {
                    a[cols[j]] += a[i] * K[j * N + i];
                    d[cols[j]] += d[i] * K[j * N + i];
                }
            for (j = ie + 1; ne > 0 && j < P; ++j) { /* ... and e_j = (e_j - e_0) + e_0 */
                a[ie] += a[j];
                d[ie] += d[j];
            }
            for (j = 0; j < P; ++j) {
                W[j] = fmax(W[j], fabs(a[j]));
                dmax[j] = fmax(dmax[j], fabs(d[j]));
            }
        }
        for (j = 0; j < P; ++j) {
            W[j] += h * dmax[j];
            if (!(W[j] < HUGE_VAL))
                return -1;
        }
    }
    return 0;
}
