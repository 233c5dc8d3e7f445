/* Compiled direct kinematics (Eqs. 1-2) and closed-form inverse kinematics of the PUMA-type arm,
 * line by line the numpy reference cosim/kinematics.py (fk, ik_closed_form, ik); see its
 * docstrings for the derivation. Angles in rad, lengths in m, matrices row-major. */
#include <math.h>
#include <stddef.h>

#include "kinematics.h"
#include "spd_solve.h"

#define NJ 6
#define PI 3.141592653589793
#define TWO_PI 6.283185307179586
#define SINGULAR_SIN 1e-12
#define LIMIT_SLACK 1e-12

_Static_assert(NJ == COSIM_NJ, "six joints");

/* cosim.kinematics._ALPHA_PATTERN: the twists of the PUMA-type arm, rad */
static const double ALPHA_PATTERN[NJ] = {0.0, -0.5 * PI, 0.0, -0.5 * PI, 0.5 * PI, -0.5 * PI};

int cosim_arm_init(cosim_arm *g, const double *alpha, const double *a, const double *d,
                   const double *theta_offset, const double *q_lower, const double *q_upper)
{
    for (int i = 0; i < NJ; i++) { /* _dh_constants */
        g->cos_alpha[i] = cos(alpha[i]);
        g->sin_alpha[i] = sin(alpha[i]);
        g->a[i] = a[i];
        g->y_d[i] = -g->sin_alpha[i] * d[i];
        g->z_d[i] = g->cos_alpha[i] * d[i];
        g->theta_offset[i] = theta_offset[i];
        g->q_lower[i] = q_lower[i];
        g->q_upper[i] = q_upper[i];
    }
    g->a0 = a[0];
    g->d1 = d[0];
    g->a1 = a[1];
    g->a2 = a[2];
    g->d6 = d[5]; /* _arm_geometry */
    g->d_lat = d[1] + d[2];
    g->L = hypot(a[3], d[3]);
    g->phi = atan2(d[3], a[3]);
    for (int i = 0; i < NJ; i++)
        if (!(fabs(alpha[i] - ALPHA_PATTERN[i]) <= 1e-12)) return COSIM_ARM_NOT_PUMA_TWISTS;
    if (!(fabs(a[4]) <= 1e-12 && fabs(a[5]) <= 1e-12 && fabs(d[4]) <= 1e-12))
        return COSIM_ARM_NOT_SPHERICAL_WRIST;
    if (!(fabs(a[2]) > 0.0)) return COSIM_ARM_NO_UPPER_ARM;
    return COSIM_ARM_OK;
}

/* C = A B for homogeneous transforms (last row 0 0 0 1, kept) */
static void affine_mul(const double *A, const double *B, double *C)
{
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 4; j++)
            C[4 * i + j] = A[4 * i] * B[j] + A[4 * i + 1] * B[4 + j] + A[4 * i + 2] * B[8 + j];
        C[4 * i + 3] += A[4 * i + 3];
    }
    C[12] = 0.0;
    C[13] = 0.0;
    C[14] = 0.0;
    C[15] = 1.0;
}

/* the flange pose 0T6 = 0T1 1T2 ... 5T6 (Eq. 2) into T (16) and, unless z is NULL, frames
 * 1..6 in the base frame: z[i], o[i] (axis, origin of frame i+1) */
static void frames(const cosim_arm *g, const double *q, double z[NJ][3], double o[NJ][3], double *T)
{
    double link[16], acc[16], tmp[16];
    for (int i = 0; i < NJ; i++) {
        double theta = q[i] + g->theta_offset[i], ct = cos(theta), st = sin(theta);
        double ca = g->cos_alpha[i], sa = g->sin_alpha[i];
        double *L = (i == 0) ? acc : link; /* Eq. 1 multiplied out */
        L[0] = ct;
        L[1] = -st;
        L[2] = 0.0;
        L[3] = g->a[i];
        L[4] = st * ca;
        L[5] = ct * ca;
        L[6] = -sa;
        L[7] = g->y_d[i];
        L[8] = st * sa;
        L[9] = ct * sa;
        L[10] = ca;
        L[11] = g->z_d[i];
        L[12] = 0.0;
        L[13] = 0.0;
        L[14] = 0.0;
        L[15] = 1.0;
        if (i > 0) {
            affine_mul(acc, link, tmp);
            for (int k = 0; k < 16; k++) acc[k] = tmp[k];
        }
        for (int k = 0; z && k < 3; k++) {
            z[i][k] = acc[4 * k + 2];
            o[i][k] = acc[4 * k + 3];
        }
    }
    for (int k = 0; k < 16; k++) T[k] = acc[k];
}

/* flange pose 0T6 (Eq. 2), T (16) */
void cosim_fk(const cosim_arm *g, const double *q, double *T) { frames(g, q, NULL, NULL, T); }

static void rot_link(const cosim_arm *g, int i, double theta, double R[3][3])
{
    double c = cos(theta), s = sin(theta), ca = g->cos_alpha[i], sa = g->sin_alpha[i];
    R[0][0] = c;
    R[0][1] = -s;
    R[0][2] = 0.0;
    R[1][0] = ca * s;
    R[1][1] = ca * c;
    R[1][2] = -sa;
    R[2][0] = sa * s;
    R[2][1] = sa * c;
    R[2][2] = ca;
}

static void mat3_mul(double A[3][3], double B[3][3], double C[3][3])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[i][j] = A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j];
}

/* Both wrist solutions (_wrist_angles): out[w] = {theta4, theta5, theta6}; returns singular */
static int wrist_angles(double M[3][3], double theta4_seed, double out[2][3])
{
    double s5 = hypot(M[0][1], M[2][1]);
    int singular = s5 < SINGULAR_SIN;
    double theta4 = singular ? theta4_seed : atan2(M[2][1], -M[0][1]);
    double theta5 = atan2(s5, M[1][1]);
    for (int w = 0; w < 2; w++) {
        double th4 = w ? theta4 + PI : theta4, th5 = w ? -theta5 : theta5;
        double c4 = cos(th4), s4 = sin(th4), c5 = cos(th5), sn5 = sin(th5);
        double n00 = c5 * (c4 * M[0][0] - s4 * M[2][0]) + sn5 * M[1][0];
        double n02 = c5 * (c4 * M[0][2] - s4 * M[2][2]) + sn5 * M[1][2];
        out[w][0] = th4;
        out[w][1] = th5;
        out[w][2] = atan2(n02, n00);
    }
    return singular;
}

/* Every closed-form solution (ik_closed_form). T (16), seed (6). Per candidate c < 8:
 * q[6 c..], branch[c] = 4 shoulder + 2 elbow + wrist (the order of ALL_BRANCHES),
 * flags[c] = bit 0..5: joint j has no representation within its limits; bit 8/9/10:
 * shoulder/elbow/wrist singular. Returns the number of candidates (0: unreachable). */
int cosim_ik(const cosim_arm *g, const double *T, const double *seed, double *q, int *branch,
             int *flags)
{
    double R[3][3] = {{T[0], T[1], T[2]}, {T[4], T[5], T[6]}, {T[8], T[9], T[10]}};
    double wx = T[3] - g->d6 * R[0][2], wy = T[7] - g->d6 * R[1][2], wz = T[11] - g->d6 * R[2][2];
    wx = wx - g->a0;
    double Y = g->d1 - wz;
    double rho = hypot(wx, wy);
    double r2 = rho * rho - g->d_lat * g->d_lat;
    if (r2 < -1e-12) return 0;
    double r0 = sqrt(r2 > 0.0 ? r2 : 0.0);
    int shoulder_singular = rho < SINGULAR_SIN;
    double theta_seed0 = seed[0] + g->theta_offset[0], theta_seed3 = seed[3] + g->theta_offset[3];
    /* R @ Rx(+90 deg): columns (x, z, -y) of R */
    double R_rx90[3][3];
    for (int i = 0; i < 3; i++) {
        R_rx90[i][0] = R[i][0];
        R_rx90[i][1] = R[i][2];
        R_rx90[i][2] = -R[i][1];
    }
    int n = 0;
    for (int sh = 0; sh < 2; sh++) {
        double r = sh ? -r0 : r0;
        double theta1 =
            shoulder_singular ? theta_seed0 + (sh ? PI : 0.0) : atan2(wy, wx) - atan2(g->d_lat, r);
        double X = r - g->a1;
        double K = (X * X + Y * Y - g->a2 * g->a2 - g->L * g->L) / (2.0 * g->a2);
        if (fabs(K) > g->L * (1.0 + 1e-12)) continue;
        double prod = (g->L - K) * (g->L + K);
        double root = sqrt(prod > 0.0 ? prod : 0.0);
        int elbow_singular = root < SINGULAR_SIN * g->L;
        double R01[3][3];
        rot_link(g, 0, theta1, R01);
        for (int el = 0; el < 2; el++) {
            double s = ((el == 0) == (sh == 0)) ? root : -root;
            double theta3 = atan2(s, K) - g->phi;
            double theta2 = atan2(Y, X) - atan2(s, g->a2 + K);
            double R12[3][3], R23[3][3], R02[3][3], R03[3][3], M[3][3], wrist[2][3];
            rot_link(g, 1, theta2, R12);
            rot_link(g, 2, theta3, R23);
            mat3_mul(R01, R12, R02);
            mat3_mul(R02, R23, R03);
            for (int i = 0; i < 3; i++) /* M = R03^T R_rx90 */
                for (int j = 0; j < 3; j++)
                    M[i][j] = R03[0][i] * R_rx90[0][j] + R03[1][i] * R_rx90[1][j] +
                              R03[2][i] * R_rx90[2][j];
            int wrist_singular = wrist_angles(M, theta_seed3, wrist);
            for (int w = 0; w < 2; w++) {
                double theta[NJ] = {theta1, theta2, theta3, wrist[w][0], wrist[w][1], wrist[w][2]};
                int f = (shoulder_singular << 8) | (elbow_singular << 9) | (wrist_singular << 10);
                for (int j = 0; j < NJ; j++) { /* _into_limits */
                    double qj = theta[j] - g->theta_offset[j];
                    double lo = g->q_lower[j], hi = g->q_upper[j];
                    double k_lo = ceil((lo - LIMIT_SLACK - qj) / TWO_PI);
                    double k_hi = floor((hi + LIMIT_SLACK - qj) / TWO_PI);
                    double k = nearbyint((seed[j] - qj) / TWO_PI);
                    k = k > k_lo ? k : k_lo;
                    k = k < k_hi ? k : k_hi;
                    double v = qj + TWO_PI * k;
                    q[NJ * n + j] = v < lo ? lo : (v > hi ? hi : v);
                    if (!(k_lo <= k_hi)) f |= 1 << j;
                }
                branch[n] = 4 * sh + 2 * el + w;
                flags[n] = f;
                n++;
            }
        }
    }
    return n;
}

/* The solution within the limits nearest the seed in plain joint distance (ik(...).q):
 * writes q_best (6); returns its branch, or -1 when there is none. */
int cosim_ik_nearest(const cosim_arm *g, const double *T, const double *seed, double *q_best)
{
    double q[8 * NJ];
    int branch[8], flags[8];
    int n = cosim_ik(g, T, seed, q, branch, flags), best = -1;
    double best_d = INFINITY;
    for (int c = 0; c < n; c++) {
        if (flags[c] & 0xff) continue;
        double d = 0.0;
        for (int j = 0; j < NJ; j++) {
            double dq = q[NJ * c + j] - seed[j];
            d += dq * dq;
        }
        d = sqrt(d);
        if (d < best_d) {
            best_d = d;
            best = c;
        }
    }
    if (best < 0) return -1;
    for (int j = 0; j < NJ; j++) q_best[j] = q[NJ * best + j];
    return branch[best];
}

/* n poses at once (for timing without the caller's per-call cost): T (n, 16) from q (n, 6) */
void cosim_fk_many(const cosim_arm *g, const double *q, long n, double *T)
{
    for (long i = 0; i < n; i++) cosim_fk(g, q + NJ * i, T + 16 * i);
}

/* every candidate for n poses T (n, 16), seeds (n, 6): q (n, 8, 6), branch, flags (n, 8),
 * count (n) */
void cosim_ik_many(const cosim_arm *g, const double *T, const double *seed, long n, double *q,
                   int *branch, int *flags, int *count)
{
    for (long i = 0; i < n; i++)
        count[i] =
            cosim_ik(g, T + 16 * i, seed + NJ * i, q + 8 * NJ * i, branch + 8 * i, flags + 8 * i);
}

/* ---- iterative IK (ik_iterative): damped least squares on the 6D pose error ---------------- */

/* geometric Jacobian (6 x 6, row-major): column i = [z_i x (p - o_i); z_i] */
static void jacobian_of(double z[NJ][3], double o[NJ][3], const double *T, double *J)
{
    for (int i = 0; i < NJ; i++) {
        double r0 = T[3] - o[i][0], r1 = T[7] - o[i][1], r2 = T[11] - o[i][2];
        J[0 * NJ + i] = z[i][1] * r2 - z[i][2] * r1;
        J[1 * NJ + i] = z[i][2] * r0 - z[i][0] * r2;
        J[2 * NJ + i] = z[i][0] * r1 - z[i][1] * r0;
        J[3 * NJ + i] = z[i][0];
        J[4 * NJ + i] = z[i][1];
        J[5 * NJ + i] = z[i][2];
    }
}

/* rotation_log of a 3x3 R (row-major): the rotation vector, |w| in [0, pi] */
static void rotation_log(const double R[3][3], double *w)
{
    double v[3] = {0.5 * (R[2][1] - R[1][2]), 0.5 * (R[0][2] - R[2][0]), 0.5 * (R[1][0] - R[0][1])};
    double s = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    double c = 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0);
    double theta = atan2(s, c);
    if (theta < 1e-4) {
        double f = 1.0 + theta * theta / 6.0;
        for (int k = 0; k < 3; k++) w[k] = v[k] * f;
        return;
    }
    if (c >= 0.0) {
        for (int k = 0; k < 3; k++) w[k] = v[k] * (theta / s);
        return;
    }
    double B[3][3];
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) B[i][j] = 0.5 * (R[i][j] + R[j][i]) - (i == j ? c : 0.0);
    int k = 0;
    for (int i = 1; i < 3; i++)
        if (B[i][i] > B[k][k]) k = i;
    double norm = sqrt(B[k][k] * (1.0 - c)), u[3];
    for (int i = 0; i < 3; i++) u[i] = B[i][k] / norm;
    if (u[0] * v[0] + u[1] * v[1] + u[2] * v[2] < 0.0)
        for (int i = 0; i < 3; i++) u[i] = -u[i];
    for (int i = 0; i < 3; i++) w[i] = theta * u[i];
}

/* pose_error: [p_target - p; log(R_target R^T)]; returns its norm */
static double pose_error(const double *Tt, const double *T, double *e)
{
    double Re[3][3];
    for (int i = 0; i < 3; i++) {
        e[i] = Tt[4 * i + 3] - T[4 * i + 3];
        for (int j = 0; j < 3; j++)
            Re[i][j] =
                Tt[4 * i] * T[4 * j] + Tt[4 * i + 1] * T[4 * j + 1] + Tt[4 * i + 2] * T[4 * j + 2];
    }
    rotation_log(Re, e + 3);
    double s = 0.0;
    for (int i = 0; i < 6; i++) s += e[i] * e[i];
    return sqrt(s);
}

static void clip_limits(const cosim_arm *g, double *q)
{
    for (int j = 0; j < NJ; j++)
        q[j] = q[j] < g->q_lower[j] ? g->q_lower[j] : (q[j] > g->q_upper[j] ? g->q_upper[j] : q[j]);
}

/* ik_iterative from q0 (Nielsen's gain-ratio damping, iterates clipped into the limits).
 * Writes q (6), *iterations, *error. Returns 0 converged, 1 stalled, 2 no convergence in
 * max_iter iterations, 3 a singular normal matrix. */
int cosim_ik_iterative(const cosim_arm *g, const double *T_target, const double *q0, double tol,
                       int max_iter, double damping, double *q, int *iterations, double *error)
{
    double z[NJ][3], o[NJ][3], T[16], e[6], J[36];
    for (int j = 0; j < NJ; j++) q[j] = q0[j];
    clip_limits(g, q);
    frames(g, q, z, o, T);
    double err = pose_error(T_target, T, e);
    jacobian_of(z, o, T, J);
    double mu = 0.0;
    for (int j = 0; j < NJ; j++) {
        double s = 0.0;
        for (int i = 0; i < 6; i++) s += J[i * NJ + j] * J[i * NJ + j];
        if (s > mu) mu = s;
    }
    mu *= damping;
    double nu = 2.0;
    for (int it = 0; it < max_iter; it++) {
        *iterations = it;
        *error = err;
        if (err <= tol) return 0;
        double gvec[NJ], A[36], dq[NJ];
        for (int a = 0; a < NJ; a++) {
            double s = 0.0;
            for (int i = 0; i < 6; i++) s += J[i * NJ + a] * e[i];
            gvec[a] = s;
            for (int b = 0; b < NJ; b++) {
                double t = 0.0;
                for (int i = 0; i < 6; i++) t += J[i * NJ + a] * J[i * NJ + b];
                A[a * NJ + b] = t + (a == b ? mu : 0.0);
            }
        }
        if (cosim_solve_spd(A, gvec, dq)) return 3;
        double ndq = 0.0, nq = 0.0;
        for (int j = 0; j < NJ; j++) {
            ndq += dq[j] * dq[j];
            nq += q[j] * q[j];
        }
        if (sqrt(ndq) <= 1e-15 * (1.0 + sqrt(nq))) return 1;
        double q_new[NJ], z2[NJ][3], o2[NJ][3], T2[16], e_new[6];
        for (int j = 0; j < NJ; j++) q_new[j] = q[j] + dq[j];
        clip_limits(g, q_new);
        frames(g, q_new, z2, o2, T2);
        double err_new = pose_error(T_target, T2, e_new);
        double predicted = 0.0;
        for (int j = 0; j < NJ; j++) predicted += dq[j] * (mu * dq[j] + gvec[j]);
        predicted *= 0.5;
        double gain = predicted > 0.0 ? 0.5 * (err * err - err_new * err_new) / predicted : -1.0;
        if (gain > 0.0) {
            for (int j = 0; j < NJ; j++) q[j] = q_new[j];
            for (int i = 0; i < 6; i++) e[i] = e_new[i];
            err = err_new;
            jacobian_of(z2, o2, T2, J);
            double f = 1.0 - pow(2.0 * gain - 1.0, 3.0);
            mu *= f > 1.0 / 3.0 ? f : 1.0 / 3.0;
            nu = 2.0;
        } else {
            mu *= nu;
            nu *= 2.0;
        }
    }
    *iterations = max_iter;
    *error = err;
    return err <= tol ? 0 : 2;
}
