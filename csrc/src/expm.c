/* The matrix exponential of a small dense matrix (internal helper of the simulation core:
 * the adaptive integrator's exact accelerator, sim_expo.c, builds its period maps with it at
 * init; never called per period).
 *
 * Method: scaling and squaring with the diagonal Pade approximants r_m, m in {3, 5, 7, 9,
 * 13}, as in N. J. Higham, "The scaling and squaring method for the matrix exponential
 * revisited", SIAM J. Matrix Anal. Appl. 26(4), 2005, Algorithm 2.3, after a balancing
 * (below), and with the degree and scaling decided by alpha_p = max(||A^p||^(1/p),
 * ||A^(p+1)||^(1/(p+1))) as in Al-Mohy & Higham, SIAM J. Matrix Anal. Appl. 31(3), 2009:
 * the smallest m whose theta_m bounds min_p alpha_p (else m = 13 and A / 2^s with
 * min_p alpha_p(A / 2^s) <= theta_13), so that
 * r_m(A / 2^s)^(2^s) = e^(A + E) with ||E|| <= u ||A|| (u = 2^-53, the backward error bound
 * the theta_m are derived from, in exact arithmetic; rounding in the evaluation and the
 * squarings adds the usual condition-dependent terms).  r_m = (V - U)^-1 (V + U) with U, V
 * the odd and even parts of the numerator; the system is solved by LU with partial
 * pivoting.  Tested against scipy.linalg.expm (tests/sim/test_sim_accel_expm.py).
 *
 * Also here, for the same builder: the spectral bound, a transpose, and the inverse of the
 * operator input's 6 x 6 Vandermonde matrix.
 *
 * Nothing allocates: the work matrices live on the stack (n <= QBSIM_EXPM_MAX). */
#include "sim_internal.h"

#include <string.h>

#define NM QBSIM_EXPM_MAX

static double norm1(int n, const double *A)
{
    double best = 0.0;
    int i, j;
    for (j = 0; j < n; ++j) {
        double c = 0.0;
        for (i = 0; i < n; ++i)
            c += fabs(A[i * n + j]);
        if (c > best || c != c)
            best = c != c ? HUGE_VAL : c;
    }
    return best;
}

/* C = A B (n x n, row-major; C may not alias A or B).  Also the accelerator's (sim_internal.h). */
void qbsim_matmul(int n, const double *A, const double *B, double *C)
{
    int i, j, k;
    for (i = 0; i < n; ++i) {
        double *c = C + i * n;
        for (j = 0; j < n; ++j)
            c[j] = 0.0;
        for (k = 0; k < n; ++k) {
            const double a = A[i * n + k];
            const double *b = B + k * n;
            for (j = 0; j < n; ++j)
                c[j] += a * b[j];
        }
    }
}

/* Solve P X = Q for X (n x n each) by LU with partial pivoting; P is overwritten, X into Q.
 * Returns 0, or -1 when P is singular to working precision (a zero pivot).  Also the
 * accelerator's (sim_internal.h). */
int qbsim_solve(int n, double *P, double *Q)
{
    int i, j, k;
    for (k = 0; k < n; ++k) {
        int piv = k;
        double big = fabs(P[k * n + k]);
        for (i = k + 1; i < n; ++i)
            if (fabs(P[i * n + k]) > big) {
                big = fabs(P[i * n + k]);
                piv = i;
            }
        if (!(big > 0.0))
            return -1;
        if (piv != k)
            qbsim_swap_rows(P, Q, n, k, piv);
        for (i = k + 1; i < n; ++i) {
            const double l = P[i * n + k] / P[k * n + k];
            if (l == 0.0)
                continue;
            for (j = k + 1; j < n; ++j)
                P[i * n + j] -= l * P[k * n + j];
            for (j = 0; j < n; ++j)
                Q[i * n + j] -= l * Q[k * n + j];
        }
    }
    for (k = n - 1; k >= 0; --k)
        for (j = 0; j < n; ++j) {
            double acc = Q[k * n + j];
            for (i = k + 1; i < n; ++i)
                acc -= P[k * n + i] * Q[i * n + j];
            Q[k * n + j] = acc / P[k * n + k];
        }
    return 0;
}

/* Balance A in place by a diagonal similarity of powers of two, A <- D^-1 A D (Parlett &
 * Reinsch 1969, radix 2, as LAPACK's dgebal 'S'): exact in floating point, and e^A =
 * D e^(D^-1 A D) D^-1.  The accelerator's generators are badly scaled (rad against rad/s,
 * Ke / J ~ 1e8 beside 1), so that ||A|| is far above its spectral radius; balancing brings
 * ||A|| (and the squarings) down. */
static void balance(int n, double *A, double *d)
{
    int i, j, done = 0, sweeps = 0;
    for (i = 0; i < n; ++i)
        d[i] = 1.0;
    while (!done && sweeps++ < 100) {
        done = 1;
        for (i = 0; i < n; ++i) {
            double c = 0.0, r = 0.0, f = 1.0, g, sum;
            for (j = 0; j < n; ++j)
                if (j != i) {
                    c += fabs(A[j * n + i]);
                    r += fabs(A[i * n + j]);
                }
            if (c == 0.0 || r == 0.0)
                continue;
            sum = c + r;
            g = r / 2.0;
            while (c < g && f < 0x1p500) {
                f *= 2.0;
                c *= 4.0;
            }
            g = r * 2.0;
            while (c > g && f > 0x1p-500) {
                f /= 2.0;
                c /= 4.0;
            }
            if ((c + r) / f < 0.95 * sum) {
                done = 0;
                d[i] *= f;
                for (j = 0; j < n; ++j) {
                    A[i * n + j] /= f;
                    A[j * n + i] *= f;
                }
            }
        }
    }
}

int qbsim_expm(int n, const double *A0, double *E)
{
    /* Higham (2005) Table 2.3: theta_m for m = 3, 5, 7, 9, 13 */
    static const double theta[5] = {1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                                    2.097847961257068e0, 5.371920351148152e0};
    static const int degree[5] = {3, 5, 7, 9, 13};
    static const double b[14] = {64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                                 1187353796428800.0,  129060195264000.0,   10559470521600.0,
                                 670442572800.0,      33522128640.0,       1323241920.0,
                                 40840800.0,          960960.0,            16380.0,
                                 182.0,               1.0};
    /* the lower-degree approximants' numerator coefficients (Higham 2005, eq. 2.7 scaled) */
    static const double b3[4] = {120.0, 60.0, 12.0, 1.0};
    static const double b5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
    static const double b7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0};
    static const double b9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0,
                                  2162160.0,     110880.0,     3960.0,       90.0,        1.0};
    double X[NM * NM], A2[NM * NM], A4[NM * NM], A6[NM * NM], U[NM * NM], V[NM * NM], T[NM * NM];
    double A[NM * NM], D[NM], d[7], alpha[6];
    const int nn = n * n;
    int s = 0, m = 13, i, j, q;
    if (n < 1 || n > NM)
        return -1;
    for (i = 0; i < nn; ++i)
        if (!(fabs(A0[i]) < HUGE_VAL))
            return -1;
    memcpy(A, A0, sizeof(double) * (size_t)nn);
    balance(n, A, D);
    /* The degree and the scaling from alpha_p = max(||A^p||^(1/p), ||A^(p+1)||^(1/(p+1)))
     * instead of ||A||: Al-Mohy & Higham (2009, Theorem 4.2) show that the backward error
     * series of r_m (its terms from degree 2m + 1 on) is bounded through alpha_p for every p
     * with p (p - 1) <= 2m + 1, so theta_m may bound min_p alpha_p; for a non-normal A this
     * avoids the overscaling (needless squarings and their rounding) of ||A||. */
    memcpy(X, A, sizeof(double) * (size_t)nn);
    qbsim_matmul(n, X, X, A2);
    qbsim_matmul(n, A2, A2, A4);
    qbsim_matmul(n, A4, A2, A6);
    qbsim_matmul(n, A2, X, U); /* A^3 */
    qbsim_matmul(n, A4, X, V); /* A^5 */
    d[1] = norm1(n, X);
    d[2] = sqrt(norm1(n, A2));
    d[3] = cbrt(norm1(n, U));
    d[4] = pow(norm1(n, A4), 0.25);
    d[5] = pow(norm1(n, V), 0.2);
    d[6] = pow(norm1(n, A6), 1.0 / 6.0);
    for (q = 1; q <= 5; ++q)
        alpha[q] = fmax(d[q], d[q + 1]);
    for (q = 0; q < 4; ++q) {
        /* the p allowed for m: p (p - 1) <= 2m + 1 (m = 3, 5: p <= 3; m = 7, 9: p <= 4) */
        const int pmax = degree[q] <= 5 ? 3 : 4;
        double a = d[1];
        int p;
        for (p = 1; p <= pmax; ++p)
            a = fmin(a, alpha[p]);
        if (a <= theta[q]) {
            m = degree[q];
            break;
        }
    }
    if (m == 13) {
        double a = d[1];
        for (q = 1; q <= 5; ++q) /* m = 13: p <= 5 */
            a = fmin(a, alpha[q]);
        if (a > theta[4]) {
            s = (int)ceil(log2(a / theta[4]));
            if (s < 0)
                s = 0;
        }
        if (s > 0) { /* scaled powers: exact (powers of two) */
            for (i = 0; i < nn; ++i) {
                X[i] = ldexp(X[i], -s);
                A2[i] = ldexp(A2[i], -2 * s);
                A4[i] = ldexp(A4[i], -4 * s);
                A6[i] = ldexp(A6[i], -6 * s);
            }
        }
        for (i = 0; i < nn; ++i) {
            U[i] = b[13] * A6[i] + b[11] * A4[i] + b[9] * A2[i];
            V[i] = b[12] * A6[i] + b[10] * A4[i] + b[8] * A2[i];
        }
        qbsim_matmul(n, A6, U, T);
        for (i = 0; i < nn; ++i)
            T[i] += b[7] * A6[i] + b[5] * A4[i] + b[3] * A2[i];
        qbsim_matmul(n, A6, V, U); /* U holds V's high part */
        for (i = 0; i < nn; ++i)
            V[i] = U[i] + b[6] * A6[i] + b[4] * A4[i] + b[2] * A2[i];
        for (i = 0; i < n; ++i) {
            T[i * n + i] += b[1];
            V[i * n + i] += b[0];
        }
    } else {
        const double *c = m == 3 ? b3 : (m == 5 ? b5 : (m == 7 ? b7 : b9));
        double P[NM * NM]; /* the current even power A^(2k) */
        for (i = 0; i < nn; ++i) {
            T[i] = 0.0;
            V[i] = 0.0;
        }
        for (i = 0; i < n; ++i) {
            T[i * n + i] = c[1];
            V[i * n + i] = c[0];
        }
        memcpy(P, A2, sizeof(double) * (size_t)nn);
        for (q = 2; q < m; q += 2) {
            double W[NM * NM];
            for (i = 0; i < nn; ++i) {
                T[i] += c[q + 1] * P[i];
                V[i] += c[q] * P[i];
            }
            if (q + 2 < m) {
                qbsim_matmul(n, P, A2, W);
                memcpy(P, W, sizeof(double) * (size_t)nn);
            }
        }
    }
    qbsim_matmul(n, X, T, U); /* U = A (odd part / A) */
    for (i = 0; i < nn; ++i) {
        T[i] = V[i] - U[i]; /* denominator q_m(A) = V - U */
        E[i] = V[i] + U[i]; /* numerator   p_m(A) = V + U */
    }
    if (qbsim_solve(n, T, E) != 0)
        return -1;
    for (j = 0; j < s; ++j) {
        qbsim_matmul(n, E, E, T);
        memcpy(E, T, sizeof(double) * (size_t)nn);
    }
    for (i = 0; i < n; ++i) /* undo the balancing: e^A = D e^(D^-1 A D) D^-1 */
        for (j = 0; j < n; ++j)
            E[i * n + j] *= D[i] / D[j];
    for (i = 0; i < nn; ++i)
        if (!(fabs(E[i]) < HUGE_VAL))
            return -1;
    return 0;
}

/* An upper bound of the spectral radius of the Z x Z matrix M: ||M^k||_1^(1/k), k = 2^8,
 * by repeated squaring with renormalization (>= rho for every k; -> rho: a non-normal M's
 * condition kappa inflates it by kappa^(1/k), 1.07 for kappa = 1e8). */
double qbsim_spectral_bound(int Z, const double *M)
{
    double B[NM * NM], C[NM * NM], logn = 0.0, nrm = 0.0;
    int it, i, j;
    memcpy(B, M, sizeof(double) * (size_t)(Z * Z));
    for (it = 0; it <= 8; ++it) {
        nrm = 0.0;
        for (j = 0; j < Z; ++j) {
            double cs = 0.0;
            for (i = 0; i < Z; ++i)
                cs += fabs(B[i * Z + j]);
            nrm = fmax(nrm, cs);
        }
        if (!(nrm > 0.0))
            return 0.0; /* nilpotent */
        logn += log(nrm) / (double)(1 << it); /* ||M^(2^it)|| = exp(2^it logn) */
        for (i = 0; i < Z * Z; ++i)
            B[i] /= nrm;
        if (it == 8)
            break;
        qbsim_matmul(Z, B, B, C);
        memcpy(B, C, sizeof(double) * (size_t)(Z * Z));
    }
    /* after the loop: ||M^(2^8)||^(1/2^8) = exp(logn) with the renormalizations folded */
    return exp(logn);
}

/* A (n x n) by rows -> by columns, in place. */
void qbsim_transpose(int n, double *A)
{
    int i, j;
    for (i = 0; i < n; ++i)
        for (j = i + 1; j < n; ++j) {
            const double t = A[i * n + j];
            A[i * n + j] = A[j * n + i];
            A[j * n + i] = t;
        }
}

/* Solve the 6 x 6 Vandermonde system of the nodes: Vinv[n][j], c_n = sum_j Vinv[n][j] e_j. */
int qbsim_vandermonde_inverse(const double *v, double Vinv[QBSIM_EXPO_NODES][QBSIM_EXPO_NODES])
{
    enum { K = QBSIM_EXPO_NODES };
    double A[K * K], I[K * K];
    int i, j, n;
    /* Gauss-Jordan with partial pivoting on [V | I], V[j][n] = v_j^n (6 x 6, at init) */
    for (j = 0; j < K; ++j)
        for (n = 0; n < K; ++n) {
            A[j * K + n] = pow(v[j], n);
            I[j * K + n] = j == n ? 1.0 : 0.0;
        }
    for (i = 0; i < K; ++i) {
        int piv = i, c;
        for (j = i + 1; j < K; ++j)
            if (fabs(A[j * K + i]) > fabs(A[piv * K + i]))
                piv = j;
        if (!(fabs(A[piv * K + i]) > 0.0))
            return -1;
        qbsim_swap_rows(A, I, K, i, piv);
        for (j = 0; j < K; ++j) {
            const double l = A[j * K + i] / A[i * K + i];
            if (j == i || l == 0.0)
                continue;
            for (c = 0; c < K; ++c) {
                A[j * K + c] -= l * A[i * K + c];
                I[j * K + c] -= l * I[i * K + c];
            }
        }
    }
    /* A is diagonal now: V^-1 = diag(A)^-1 I, whose row n holds c_n's weights */
    for (n = 0; n < K; ++n)
        for (j = 0; j < K; ++j)
            Vinv[n][j] = I[n * K + j] / A[n * K + n];
    return 0;
}
