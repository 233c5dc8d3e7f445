/* Recursive Newton-Euler (paper Eqs. 17-21) in the link frames, as the numpy reference
 * cosim/dynamics/newton_euler.py states them (Craig, ch. 6). R = i-1 R_i, r = i-1 r_{i-1,i}:
 *   w_i   = R^T w_{i-1} + qd_i z                                             (Eq. 18)
 *   dw_i  = R^T dw_{i-1} + (R^T w_{i-1}) x qd_i z + qdd_i z
 *   a_i   = R^T (a_{i-1} + dw_{i-1} x r + w_{i-1} x (w_{i-1} x r))
 *   ac_i  = a_i + dw_i x r_ci + w_i x (w_i x r_ci)
 * from w_0 = dw_0 = 0, a_0 = -gamma (Eq. 17); backward (Eqs. 19-20), R' = i R_{i+1},
 * r' = i r_{i,i+1}:
 *   f_i   = R' f_{i+1} + m_i ac_i
 *   n_i   = I dw_i + w_i x (I w_i) + R' n_{i+1} + r_ci x m_i ac_i + r' x (R' f_{i+1})
 * and u_i = n_i . z (Eq. 21). */
#include <math.h>
#include "dynamics.h"

static void cross(const double *a, const double *b, double *out)
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

static void rot_t(const double R[3][3], const double *v, double *out) /* R^T v */
{
    for (int k = 0; k < 3; k++) out[k] = R[0][k] * v[0] + R[1][k] * v[1] + R[2][k] * v[2];
}

static void rot(const double R[3][3], const double *v, double *out) /* R v */
{
    for (int k = 0; k < 3; k++) out[k] = R[k][0] * v[0] + R[k][1] * v[1] + R[k][2] * v[2];
}

static void mat_vec(const double A[3][3], const double *v, double *out) { rot(A, v, out); }

void ne_rotations(const cosim_model *m, const double *q, double R[NJ][3][3])
{
    for (int i = 0; i < NJ; i++) { /* Rx(alpha_{i-1}) Rz(theta_i), Eq. 1 */
        double theta = q[i] + m->theta_offset[i];
        double ct = cos(theta), st = sin(theta), ca = m->cos_alpha[i], sa = m->sin_alpha[i];
        R[i][0][0] = ct;
        R[i][0][1] = -st;
        R[i][0][2] = 0.0;
        R[i][1][0] = ca * st;
        R[i][1][1] = ca * ct;
        R[i][1][2] = -sa;
        R[i][2][0] = sa * st;
        R[i][2][1] = sa * ct;
        R[i][2][2] = ca;
    }
}

void ne_rnea(const cosim_model *m, const double R[NJ][3][3], const double *qd, const double *qdd,
             const double *a0, int with_velocity, int first, double *tau)
{
    double w[NJ][3], dw[NJ][3], f[NJ][3], n[NJ][3];
    double w_prev[3] = {0, 0, 0}, dw_prev[3] = {0, 0, 0};
    double a_prev[3] = {a0[0], a0[1], a0[2]};
    double t1[3], t2[3], t3[3];
    for (int i = 0; i < first; i++) /* links that do not move: no wrench of their own */
        for (int k = 0; k < 3; k++) f[i][k] = n[i][k] = 0.0;
    for (int i = first; i < NJ; i++) { /* forward recursion, Eq. 18 */
        const double *r = m->r_prev[i];
        double acc[3];
        cross(dw_prev, r, t1);
        for (int k = 0; k < 3; k++) acc[k] = a_prev[k] + t1[k];
        if (with_velocity) {
            cross(w_prev, r, t1);
            cross(w_prev, t1, t2);
            for (int k = 0; k < 3; k++) acc[k] += t2[k];
        }
        double a[3], wr[3];
        rot_t(R[i], acc, a);
        rot_t(R[i], w_prev, wr);
        rot_t(R[i], dw_prev, dw[i]);
        double qdi = with_velocity ? qd[i] : 0.0;
        w[i][0] = wr[0];
        w[i][1] = wr[1];
        w[i][2] = wr[2] + qdi;
        dw[i][0] += wr[1] * qdi; /* (R^T w_{i-1}) x qd_i z = qd_i [w_y, -w_x, 0] */
        dw[i][1] -= wr[0] * qdi;
        dw[i][2] += qdd[i];
        /* CoM acceleration and the link's force and moment about its CoM (Eq. 19) */
        const double *c = m->com[i];
        double ac[3];
        cross(dw[i], c, t1);
        for (int k = 0; k < 3; k++) ac[k] = a[k] + t1[k];
        if (with_velocity) {
            cross(w[i], c, t1);
            cross(w[i], t1, t2);
            for (int k = 0; k < 3; k++) ac[k] += t2[k];
        }
        for (int k = 0; k < 3; k++) f[i][k] = m->mass[i] * ac[k];
        mat_vec(m->inertia[i], dw[i], n[i]);
        if (with_velocity) {
            mat_vec(m->inertia[i], w[i], t1);
            cross(w[i], t1, t2);
            for (int k = 0; k < 3; k++) n[i][k] += t2[k];
        }
        cross(c, f[i], t1);
        for (int k = 0; k < 3; k++) n[i][k] += t1[k];
        for (int k = 0; k < 3; k++) {
            w_prev[k] = w[i][k];
            dw_prev[k] = dw[i][k];
            a_prev[k] = a[k];
        }
    }
    for (int i = NJ - 1; i >= 0; i--) { /* backward recursion, Eq. 20 */
        if (i < NJ - 1) {
            rot(R[i + 1], f[i + 1], t1); /* R' f_{i+1} */
            rot(R[i + 1], n[i + 1], t2); /* R' n_{i+1} */
            cross(m->r_prev[i + 1], t1, t3);
            for (int k = 0; k < 3; k++) {
                f[i][k] += t1[k];
                n[i][k] += t2[k] + t3[k];
            }
        }
        tau[i] = n[i][2]; /* Eq. 21 */
    }
}

/* M: column j = RNEA with qdd = e_j, no velocity, no gravity (links before j stay at rest, so
 * the forward recursion starts at j); bias: RNEA with qdd = 0 */
static void ne_terms(const cosim_model *m, const double *q, const double *qd, double *M,
                     double *bias)
{
    double R[NJ][3][3], e[NJ] = {0}, col[NJ];
    static const double zero3[3] = {0, 0, 0};
    ne_rotations(m, q, R);
    for (int j = 0; j < NJ; j++) {
        e[j] = 1.0;
        ne_rnea(m, R, qd, e, zero3, 0, j, col);
        e[j] = 0.0;
        for (int i = 0; i < NJ; i++) M[i * NJ + j] = col[i];
    }
    ne_rnea(m, R, qd, e, m->base_acceleration, 1, 0, bias);
}

void cosim_terms(const cosim_model *m, int method, const double *q, const double *qd, double *M,
                 double *bias)
{
    if (method == COSIM_LAGRANGE)
        el_terms(q, qd, M, bias);
    else
        ne_terms(m, q, qd, M, bias);
    for (int i = 0; i < NJ; i++) M[i * NJ + i] += m->armature[i]; /* Eq. 30 */
}
