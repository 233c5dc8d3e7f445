/* Forward and inverse dynamics from (M, c + g) with the Cholesky solve of cosim/native/
 * spd_solve.h, and the fixed-step RK4 of cosim/simulate.py (_rk4) with the same arithmetic in
 * the same order. */
#include <math.h>
#include "dynamics.h"
#include "spd_solve.h" /* cosim/native/ */

int cosim_forward_dynamics(const cosim_model *m, int method, const double *q, const double *qd,
                           const double *tau, double *qdd)
{
    double M[NJ * NJ], bias[NJ], rhs[NJ];
    cosim_terms(m, method, q, qd, M, bias);
    for (int i = 0; i < NJ; i++) rhs[i] = tau[i] - bias[i];
    return cosim_solve_spd(M, rhs, qdd);
}

void cosim_inverse_dynamics(const cosim_model *m, int method, const double *q, const double *qd,
                            const double *qdd, double *tau)
{
    double M[NJ * NJ], bias[NJ];
    cosim_terms(m, method, q, qd, M, bias);
    for (int i = 0; i < NJ; i++) {
        double s = 0.0;
        for (int j = 0; j < NJ; j++) s += M[i * NJ + j] * qdd[j];
        tau[i] = s + bias[i];
    }
}

/* n states at once: q, qd, qdd, tau (n, 6) */
void cosim_inverse_dynamics_many(const cosim_model *m, int method, const double *q,
                                 const double *qd, const double *qdd, long n, double *tau)
{
    for (long k = 0; k < n; k++)
        cosim_inverse_dynamics(m, method, q + NJ * k, qd + NJ * k, qdd + NJ * k, tau + NJ * k);
}

/* An RK4 stage's state, h along the previous stage's slopes: x = q + h v, w = qd + h a. */
static void rk4_stage(const double *q, const double *qd, double h, const double *v, const double *a,
                      double *x, double *w)
{
    for (int i = 0; i < NJ; i++) {
        w[i] = qd[i] + h * a[i];
        x[i] = q[i] + h * v[i];
    }
}

/* tau_samples (2 n_steps + 1, 6): tau(0), then per step k tau(k dt + dt/2), tau(k dt + dt).
 * Writes q_out, qd_out (n_steps / every + 1, 6). Returns 0, or 1 + the step whose mass
 * matrix was not positive definite. */
long cosim_rk4(const cosim_model *m, int method, const double *tau_samples, const double *q0,
               const double *qd0, double dt, long n_steps, long every, double *q_out,
               double *qd_out)
{
    double q[NJ], qd[NJ], a1[NJ], a2[NJ], a3[NJ], a4[NJ], v2[NJ], v3[NJ], v4[NJ], x[NJ];
    const double half = 0.5 * dt, sixth = dt / 6.0;
    for (int i = 0; i < NJ; i++) {
        q[i] = q0[i];
        qd[i] = qd0[i];
        q_out[i] = q[i];
        qd_out[i] = qd[i];
    }
    for (long k = 0; k < n_steps; k++) {
        const double *tau_start = tau_samples + 2 * k * NJ;
        const double *tau_mid = tau_start + NJ, *tau_end = tau_start + 2 * NJ;
        if (cosim_forward_dynamics(m, method, q, qd, tau_start, a1)) return k + 1;
        rk4_stage(q, qd, half, qd, a1, x, v2);
        if (cosim_forward_dynamics(m, method, x, v2, tau_mid, a2)) return k + 1;
        rk4_stage(q, qd, half, v2, a2, x, v3);
        if (cosim_forward_dynamics(m, method, x, v3, tau_mid, a3)) return k + 1;
        rk4_stage(q, qd, dt, v3, a3, x, v4);
        if (cosim_forward_dynamics(m, method, x, v4, tau_end, a4)) return k + 1;
        for (int i = 0; i < NJ; i++) {
            q[i] = q[i] + sixth * (qd[i] + 2.0 * (v2[i] + v3[i]) + v4[i]);
            qd[i] = qd[i] + sixth * (a1[i] + 2.0 * (a2[i] + a3[i]) + a4[i]);
        }
        if ((k + 1) % every == 0) {
            long j = (k + 1) / every;
            for (int i = 0; i < NJ; i++) {
                q_out[j * NJ + i] = q[i];
                qd_out[j * NJ + i] = qd[i];
            }
        }
    }
    return 0;
}
