/* x = A^-1 b for a symmetric positive definite 6x6 A (row-major), by Cholesky; nonzero when A
 * is not positive definite. Shared by the compiled kinematics (the iterative IK's damped
 * normal equations) and dynamics (M qdd = tau - c - g). */
#ifndef COSIM_SPD_SOLVE_H
#define COSIM_SPD_SOLVE_H

#include <math.h>

static inline int cosim_solve_spd(const double *A, const double *b, double *x)
{
    enum { N = 6 };
    double L[N][N], y[N];
    for (int j = 0; j < N; j++) {
        double d = A[j * N + j];
        for (int k = 0; k < j; k++) d -= L[j][k] * L[j][k];
        if (!(d > 0.0)) return 1;
        L[j][j] = sqrt(d);
        for (int i = j + 1; i < N; i++) {
            double s = A[i * N + j];
            for (int k = 0; k < j; k++) s -= L[i][k] * L[j][k];
            L[i][j] = s / L[j][j];
        }
    }
    for (int i = 0; i < N; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (int i = N - 1; i >= 0; i--) {
        double s = y[i];
        for (int k = i + 1; k < N; k++) s -= L[k][i] * x[k];
        x[i] = s / L[i][i];
    }
    return 0;
}

#endif
