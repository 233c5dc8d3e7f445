/*
 * The controller's joint-space references, each the port of its Python function with the same
 * order of operations (see controller.hpp): Eq. 23 (cosim.trajectory.eq23_profile), theta0
 * held, and the excitation's Fourier series (cosim.excitation.FourierSeries).
 */
#include <cmath>

#include "controller.hpp"

namespace controller {

namespace {

/* cosim.trajectory._sine_blend_scalar (t0 = 0): the Eq. 3 / Eq. 23 profile and derivatives */
void sine_blend(double t, double T, double *b, double *db, double *ddb)
{
    const double s = t / T;
    if (s <= 0.0) {
        *b = *db = *ddb = 0.0;
        return;
    }
    if (s >= 1.0) {
        *b = 1.0;
        *db = *ddb = 0.0;
        return;
    }
    const double angle = TWO_PI * s;
    *b = s - std::sin(angle) / TWO_PI;
    *db = (1.0 - std::cos(angle)) / T;
    *ddb = TWO_PI * std::sin(angle) / (T * T);
}

}  // namespace

void joint_reference(const Settings &s, double t, Reference &r)
{
    double b, db, ddb;
    sine_blend(t, s.T_motion, &b, &db, &ddb); /* Eq. 23 */
    for (int i = 0; i < N; i++) {
        r.q[i] = s.theta0[i] + s.thetar[i] * b;
        r.qd[i] = s.thetar[i] * db;
        r.qdd[i] = s.thetar[i] * ddb;
    }
}

void hold_reference(const Settings &s, Reference &r)
{
    for (int i = 0; i < N; i++) {
        r.q[i] = s.theta0[i];
        r.qd[i] = 0.0;
        r.qdd[i] = 0.0;
    }
}

void fourier_offset(Fourier &f, const double *q_start)
{
    for (int i = 0; i < N; i++) { /* q_start + sum_l b_il / (w_f l) */
        double sum = 0.0;
        for (int l = 0; l < HARMONICS; l++) sum += f.b[i][l] / (f.w_f * (l + 1));
        f.q_offset[i] = q_start[i] + sum;
    }
}

/* q_i = q_offset_i + sum_l [a_il / w_l sin(w_l t) - b_il / w_l cos(w_l t)], qd_i, qdd_i its
 * derivatives, w_l = w_f l (Swevers et al. 1997, Eq. 9) */
void fourier_reference(const Fourier &f, double t, Reference &r)
{
    double w[HARMONICS], s[HARMONICS], c[HARMONICS];
    for (int l = 0; l < HARMONICS; l++) {
        w[l] = f.w_f * (l + 1);
        s[l] = std::sin(t * w[l]);
        c[l] = std::cos(t * w[l]);
    }
    for (int i = 0; i < N; i++) {
        double s_a = 0.0, c_b = 0.0, c_a = 0.0, s_b = 0.0, s_aw = 0.0, c_bw = 0.0;
        for (int l = 0; l < HARMONICS; l++) {
            const double a = f.a[i][l], b = f.b[i][l];
            s_a += s[l] * (a / w[l]);
            c_b += c[l] * (b / w[l]);
            c_a += c[l] * a;
            s_b += s[l] * b;
            s_aw += -s[l] * (a * w[l]);
            c_bw += c[l] * (b * w[l]);
        }
        r.q[i] = f.q_offset[i] + s_a - c_b;
        r.qd[i] = c_a + s_b;
        r.qdd[i] = s_aw + c_bw;
    }
}

}  // namespace controller
