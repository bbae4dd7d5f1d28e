/* Test driver of qbsim_expm (csrc/src/expm.c; tests/sim/test_sim_accel_expm.py): reads n and
 * an n x n row-major matrix as text from stdin, prints e^A with 17 significant digits (or
 * "FAIL" when qbsim_expm refuses it). */
#include <stdio.h>

#include "../src/sim_internal.h"

int main(void)
{
    double A[QBSIM_EXPM_MAX * QBSIM_EXPM_MAX], E[QBSIM_EXPM_MAX * QBSIM_EXPM_MAX];
    int n, i;
    while (scanf("%d", &n) == 1) {
        if (n < 1 || n > QBSIM_EXPM_MAX)
            return 2;
        for (i = 0; i < n * n; ++i)
            if (scanf("%lf", &A[i]) != 1)
                return 2;
        if (qbsim_expm(n, A, E) != 0) {
            printf("FAIL\n");
            continue;
        }
        for (i = 0; i < n * n; ++i)
            printf("%.17g\n", E[i]);
    }
    return 0;
}
