/*
 * The Eq. 3-4 circle as a joint reference: cosim.trajectory.Circle (the flange pose, velocity
 * and acceleration at t) and CircleJointReference (the closed-form IK solution nearest the
 * previous one, or on a fixed branch; qd and qdd through the flange Jacobian and the classical
 * acceleration), with the same order of operations. The IK is cosim/native/kinematics.c, held
 * to cosim.kinematics at 1e-12; why a pose cannot be reached is worded as cosim.kinematics
 * words it (ik_closed_form, select_branch).
 */
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>

#include <Eigen/LU>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include "controller.hpp"

namespace controller {

namespace {

using Matrix3 = double[3][3];

const char *const SHOULDERS[2] = {"front", "back"}; /* cosim.kinematics.SHOULDERS, ... */
const char *const ELBOWS[2] = {"up", "down"};
const char *const WRISTS[2] = {"noflip", "flip"};

/* cosim.trajectory.sine_blend (t0 = 0), the array version Circle.angle calls: s clipped */
void sine_blend_clipped(double t, double T, double *b, double *db, double *ddb)
{
    const double s = t / T;
    const bool inside = s > 0.0 && s < 1.0;
    const double s_c = s < 0.0 ? 0.0 : (s > 1.0 ? 1.0 : s);
    *b = s_c - std::sin(TWO_PI * s_c) / TWO_PI;
    *db = inside ? (1.0 - std::cos(TWO_PI * s_c)) / T : 0.0;
    *ddb = inside ? TWO_PI * std::sin(TWO_PI * s_c) / (T * T) : 0.0;
}

/* Circle.position: the flange position, velocity, acceleration (3 each) at t (Eq. 4) */
void circle_motion(const Circle &c, double t, double *p, double *v, double *a)
{
    double b, db, ddb;
    sine_blend_clipped(t, c.T, &b, &db, &ddb);
    const double th = TWO_PI * b, dth = TWO_PI * db, ddth = TWO_PI * ddb; /* Eq. 3 */
    const double cs = std::cos(th), sn = std::sin(th), r = c.radius;
    p[0] = c.center[0] + r * cs;
    p[1] = c.center[1] + r * sn;
    p[2] = c.center[2] + r * 0.0;
    const double r_dth = r * dth, r_ddth = r * ddth, r_dth2 = r * (dth * dth);
    v[0] = r_dth * -sn;
    v[1] = r_dth * cs;
    v[2] = r_dth * 0.0;
    a[0] = r_ddth * -sn - r_dth2 * cs;
    a[1] = r_ddth * cs - r_dth2 * sn;
    a[2] = r_ddth * 0.0 - r_dth2 * 0.0;
}

void mat3_mul(const Matrix3 A, const Matrix3 B, Matrix3 C)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            C[i][j] = A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j];
}

/* cosim.kinematics.zyz_to_rotation: Rz(alpha) Ry(beta) Rz(gamma) */
void zyz_to_rotation(const double *zyz, Matrix3 R)
{
    const double ca = std::cos(zyz[0]), sa = std::sin(zyz[0]);
    const double cb = std::cos(zyz[1]), sb = std::sin(zyz[1]);
    const double cg = std::cos(zyz[2]), sg = std::sin(zyz[2]);
    const Matrix3 rz_a = {{ca, -sa, 0.0}, {sa, ca, 0.0}, {0.0, 0.0, 1.0}};
    const Matrix3 ry_b = {{cb, 0.0, sb}, {0.0, 1.0, 0.0}, {-sb, 0.0, cb}};
    const Matrix3 rz_g = {{cg, -sg, 0.0}, {sg, cg, 0.0}, {0.0, 0.0, 1.0}};
    Matrix3 tmp;
    mat3_mul(rz_a, ry_b, tmp);
    mat3_mul(tmp, rz_g, R);
}

void append(char *out, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void append(char *out, const char *fmt, ...)
{
    const std::size_t used = std::strlen(out);
    if (used + 1 >= REASON_CAPACITY) return;
    va_list args;
    va_start(args, fmt);
    std::vsnprintf(out + used, REASON_CAPACITY - used, fmt, args);
    va_end(args);
}

/* cosim.kinematics._reach_reason: why no shoulder branch reaches the wrist centre of T */
void reach_reason(const cosim_arm &g, const double *T, char *out)
{
    double wx = T[3] - g.d6 * T[2], wy = T[7] - g.d6 * T[6];
    const double wz = T[11] - g.d6 * T[10];
    wx = wx - g.a0;
    const double Y = g.d1 - wz, rho = std::hypot(wx, wy);
    const double r2 = rho * rho - g.d_lat * g.d_lat;
    double distances[2] = {INFINITY, INFINITY};
    if (!(r2 < -1e-12)) {
        const double r0 = std::sqrt(r2 > 0.0 ? r2 : 0.0);
        distances[0] = std::hypot(r0 - g.a1, Y);
        distances[1] = std::hypot(-r0 - g.a1, Y);
    }
    if (rho < std::fabs(g.d_lat)) {
        append(out,
               "wrist centre %.4g m from the joint-1 axis, closer than the lateral "
               "offset %.4g m",
               rho, std::fabs(g.d_lat));
        return;
    }
    const double reach_max = std::fabs(g.a2) + g.L, reach_min = std::fabs(std::fabs(g.a2) - g.L);
    const double nearest = std::fmin(distances[0], distances[1]);
    if (nearest > reach_max)
        append(out, "wrist centre %.4g m from the shoulder (joint-2 axis), reach is %.4g m",
               nearest, reach_max);
    else
        append(out,
               "wrist centre %.4g m (front) and %.4g m (back) from the shoulder (joint-2 "
               "axis), outside the arm's %.4g..%.4g m",
               distances[0], distances[1], reach_min, reach_max);
}

/* ik_closed_form's reason when no candidate fits the limits: the joints each one violates */
void limits_reason(int n, const int *branch, const int *flags, char *out)
{
    append(out, "all %d solutions violate the joint limits (", n);
    for (int k = 0; k < n; k++) {
        const int b = branch[k];
        append(out, "%s%s/%s/%s: joint", k ? "; " : "", SHOULDERS[b / 4], ELBOWS[b / 2 % 2],
               WRISTS[b % 2]);
        for (int j = 0, first = 1; j < N; j++)
            if (flags[k] >> j & 1) {
                append(out, "%s %d", first ? "" : ",", j + 1);
                first = 0;
            }
    }
    append(out, ")");
}

}  // namespace

void circle_pose(const Circle &c, double t, double *T)
{
    double p[3], v[3], a[3];
    Matrix3 R;
    circle_motion(c, t, p, v, a);
    zyz_to_rotation(c.zyz, R);
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) T[4 * i + j] = R[i][j];
        T[4 * i + 3] = p[i];
    }
    T[12] = T[13] = T[14] = 0.0;
    T[15] = 1.0;
}

bool circle_ik(const Model &m, double t, const double *seed, double *q, char *reason)
{
    const Settings &s = m.settings;
    double T[16], q_all[COSIM_IK_MAX_SOLUTIONS * N];
    int branch[COSIM_IK_MAX_SOLUTIONS], flags[COSIM_IK_MAX_SOLUTIONS];
    circle_pose(s.circle, t, T);
    const int n = cosim_ik(&m.arm, T, seed, q_all, branch, flags);
    int chosen = -1, fitting = 0;
    double best = INFINITY;
    for (int k = 0; k < n; k++) { /* cosim.kinematics.ik: the fitting one nearest the seed */
        if (flags[k] & COSIM_IK_FITS_MASK) continue;
        fitting++;
        if (s.ik_branch != IK_NEAREST && branch[k] != s.ik_branch) continue;
        double d = 0.0;
        for (int j = 0; j < N; j++) {
            const double dq = q_all[N * k + j] - seed[j];
            d += dq * dq;
        }
        d = std::sqrt(d);
        if (d < best) {
            best = d;
            chosen = k;
        }
    }
    if (chosen >= 0) {
        std::memcpy(q, q_all + N * chosen, N * sizeof(double));
        return true;
    }
    reason[0] = '\0';
    append(reason, "circle at t = %.6g s unreachable: ", t);
    if (s.ik_branch != IK_NEAREST) {
        const int b = s.ik_branch;
        append(reason,
               "no solution with shoulder=%s, elbow=%s, wrist=%s within the joint "
               "limits",
               SHOULDERS[b / 4], ELBOWS[b / 2 % 2], WRISTS[b % 2]);
        if (fitting) return false;
        append(reason, " (");
    }
    if (n == 0)
        reach_reason(m.arm, T, reason);
    else
        limits_reason(n, branch, flags, reason);
    if (s.ik_branch != IK_NEAREST) append(reason, ")");
    return false;
}

bool circle_reference(Model &m, double t, const double *seed, Reference &r, char *reason)
{
    if (!circle_ik(m, t, seed, r.q, reason)) return false;
    double p[3], v[3], a[3];
    circle_motion(m.settings.circle, t, p, v, a);
    Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(r.q, N);
    pinocchio::Data::Matrix6x J(6, N);
    J.setZero();
    pinocchio::computeFrameJacobian(m.model, m.data, q, m.flange, pinocchio::LOCAL_WORLD_ALIGNED,
                                    J);
    const Eigen::PartialPivLU<Eigen::MatrixXd> lu(J);
    Eigen::VectorXd twist(6);
    twist << v[0], v[1], v[2], 0.0, 0.0, 0.0; /* the orientation is constant */
    const Eigen::VectorXd qd = lu.solve(twist);
    pinocchio::forwardKinematics(m.model, m.data, q, qd, Eigen::VectorXd::Zero(N));
    const Eigen::Matrix<double, 6, 1> bias =
        pinocchio::getFrameClassicalAcceleration(m.model, m.data, m.flange,
                                                 pinocchio::LOCAL_WORLD_ALIGNED)
            .toVector();
    Eigen::VectorXd accel(6);
    accel << a[0], a[1], a[2], 0.0, 0.0, 0.0;
    const Eigen::VectorXd qdd = lu.solve(accel - bias);
    if (!qd.allFinite() || !qdd.allFinite()) {
        std::snprintf(reason, REASON_CAPACITY,
                      "circle at t = %.6g s: the flange Jacobian is "
                      "singular",
                      t);
        return false;
    }
    for (int i = 0; i < N; i++) {
        r.qd[i] = qd[i];
        r.qdd[i] = qdd[i];
    }
    return true;
}

}  // namespace controller
