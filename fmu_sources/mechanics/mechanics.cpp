/*
 * The mechanics unit's step in C++ (docs/architecture.md, Coupling): the computation of
 * cosim.mechanics.Mechanics.step plus the work and the outputs of
 * fmu_sources/mechanics/reference.py (MechanicsSlave), on the arm of arm.hpp.
 *
 * Over a step the joint torque is the drivetrain's linearisation about the joint state it took
 * it at (q_s, qd_s: the inputs q_lin, qd_lin when lin_given = 1, else the state at the step's
 * start; the same under Gauss-Seidel):
 * tau(q, qd) = tau_j + K (q - q_s) + D (qd - qd_s),  K, D diagonal, and
 *
 *     M(q) qdd = tau(q, qd) - c(q, qd) - g(q) + J(q)^T f_ext                  (Eq. 5 / Eq. 30)
 *
 * is integrated by a Rosenbrock method whose Jacobian J_x = [[0, I], [A_q, A_v]] includes K and
 * D (A_q = d qdd/dq + M^-1 K, A_v = d qdd/dqd + M^-1 D, Pinocchio's analytical ABA
 * derivatives). The stage systems (I - h g J_x) k = r are solved by the n x n Schur complement
 * S = I - h g A_v - (h g)^2 A_q, factorised once per (sub)step.
 *
 * Friction inside the step (docs/architecture.md, Coupling): when the drivetrain also hands over
 * its joint friction law T_f (inputs friction_T_brk, friction_w_brk, friction_T_C, friction_f_v;
 * Eqs. 24-26; a joint with friction_w_brk = 0 has none), the torque over the step is
 *
 *     tau(q, qd) = tau_j + K (q - q_s) + D (qd - qd_s) - [T_f(qd) - T_f(qd_s) - T_f'(qd_s) (qd - qd_s)]
 *
 * (the linearisation with the friction's nonlinear remainder added back: exact for the rigid
 * gear, whose D is -T_f'(qd_s)), and the step is split into sub-steps of RODAS3 whose size
 * its embedded second-order solution controls (the tolerance parameter), so the
 * sticking/sliding switches within a 1 ms step are resolved. Without a law the step is
 * `substeps` equal sub-steps of the solver.
 *
 * The end of a step is evaluated once, with the step's interface (evaluate_end): qdd there is
 * the step's output, and the next step starts from it. Eq. 5 is linear in the torque,
 * qdd(tau') = qdd(tau) + M^-1 (tau' - tau) with M^-1 of q alone, so that start's f(x) is exact
 * from one product. Equal sub-steps evaluate the ABA derivatives at the end, and their M^-1
 * gives it; the next start's Jacobian then has the arm's d qdd/dq of the previous torque (d
 * qdd/dqd and M^-1 do not depend on it; K and D are the new step's), which ROS34PW2 and ROS2,
 * W-methods, keep their order with. The error control evaluates one ABA at the end, whose
 * own factors give it (arm_minv_times), and keeps evaluating its Jacobian where it uses it:
 * RODAS3 is not a W-method. A run that reads every output costs no ABA more than one that
 * reads none, and computes the same bits (docs/architecture.md, Coupling).
 *
 * Bounded: the fixed sub-steps are at most the substeps parameter's max; the error control
 * fails the step (STEP_UNDERFLOW, TOO_MANY_SUBSTEPS, naming the joint whose error estimate is
 * the worst) when it asks for a sub-step below MIN_SUBSTEP of the step or has tried
 * MAX_ADAPTIVE_SUBSTEPS; a zero pivot (SINGULAR) or a non-finite state (NONFINITE) fail it
 * too. A failed step leaves the state, the data and the outputs as they were.
 */
#include "mechanics.hpp"

#include <cfloat>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <utility>

#include "mechanics_vars.h"

namespace mechanics {

static_assert(VR_tau_j_6 == VR_tau_j_1 + 5 && VR_dtau_dq_6 == VR_dtau_dq_1 + 5 &&
                  VR_dtau_dqd_6 == VR_dtau_dqd_1 + 5 && VR_f_ext_6 == VR_f_ext_1 + 5 &&
                  VR_friction_T_brk_6 == VR_friction_T_brk_1 + 5 &&
                  VR_friction_w_brk_6 == VR_friction_w_brk_1 + 5 &&
                  VR_friction_T_C_6 == VR_friction_T_C_1 + 5 &&
                  VR_friction_f_v_6 == VR_friction_f_v_1 + 5 && VR_q_6 == VR_q_1 + 5 &&
                  VR_q_lin_6 == VR_q_lin_1 + 5 && VR_qd_lin_6 == VR_qd_lin_1 + 5 &&
                  VR_qd_6 == VR_qd_1 + 5 && VR_qdd_6 == VR_qdd_1 + 5 &&
                  VR_ee_pos_3 == VR_ee_pos_1 + 2 && VR_ee_zyz_3 == VR_ee_zyz_1 + 2 &&
                  VR_link6_quat_4 == VR_link1_pos_1 + 7 * N - 1,
              "array variables must have consecutive value references");

/* A four-stage Rosenbrock method in the form (the tableaus of cosim/mechanics.py)
 * (I - h g J) K_i = h f(x + sum_j a_ij K_j) + h J sum_j g_ij K_j,  x_new = x + sum_i b_i K_i,
 * with the error estimate sum_i e_i K_i (e = b - b_hat of an embedded solution). */
struct Tableau {
    double g;
    double a[4][3];
    double gamma[4][3];
    double b[4];
    double e[4];
};

namespace {

/* stage i's argument is x itself (a_ij = 0 for all j): its f is f(x) */
constexpr bool argument_is_x(const Tableau &m, int i)
{
    for (int j = 0; j < i; j++)
        if (m.a[i][j] != 0.0) return false;
    return true;
}

/* ROS34PW2 (Rang & Angermann, BIT 45, 2005, Table 4.1): third order, L-stable, stiffly
 * accurate, a W-method; its embedded second-order solution is not L-stable */
constexpr Tableau ROS34PW2_TABLEAU = {
    4.3586652150845900e-01,
    {{0.0, 0.0, 0.0},
     {8.7173304301691801e-01, 0.0, 0.0},
     {8.4457060015369423e-01, -1.1299064236484185e-01, 0.0},
     {0.0, 0.0, 1.0}},
    {{0.0, 0.0, 0.0},
     {-8.7173304301691801e-01, 0.0, 0.0},
     {-9.0338057013044082e-01, 5.4180672388095326e-02, 0.0},
     {2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01}},
    {2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00,
     4.3586652150845900e-01},
    {2.4212380706095346e-01 - 3.7810903145819369e-01,
     -1.2232505839045147e+00 + 9.6042292212423178e-02, 1.5452602553351020e+00 - 0.5,
     4.3586652150845900e-01 - 2.1793326075422950e-01}};

/* RODAS3 (Sandu et al., Atmos. Environ. 31, 1997), in the form above: third order with a
 * second-order embedded solution, both L-stable (stability functions 0 at infinity), so that
 * a stiff mode's fast decay - a sticking joint after its torque jumped - does not show in
 * the error estimate. The second stage's argument is x itself (a_2j = 0): f(x) is reused. */
constexpr Tableau RODAS3_TABLEAU = {
    0.5,
    {{0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {1.0, 0.0, 0.0}, {0.75, -0.25, 0.5}},
    {{0.0, 0.0, 0.0}, {1.0, 0.0, 0.0}, {-0.25, -0.25, 0.0}, {1.0 / 12.0, 1.0 / 12.0, -2.0 / 3.0}},
    {5.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0, 0.5},
    {5.0 / 6.0 - 0.75, -1.0 / 6.0 + 0.25, -1.0 / 6.0 - 0.5, 0.5}};
/* ROS2 (Verwer et al., SIAM J. Sci. Comput. 20, 1999): gamma = 1 + 1/sqrt(2) */
const double GAMMA_ROS2 = 1.0 + 1.0 / std::sqrt(2.0);
const double PI = std::acos(-1.0);
constexpr double ZYZ_SINGULAR_SIN = 1e-14;  // cosim.kinematics._ZYZ_SINGULAR_SIN

/* ZYZ Euler angles as cosim.kinematics.rotation_to_zyz (beta in [0, pi], alpha = 0 when
 * sin(beta) < 1e-14, alpha and gamma wrapped to (-pi, pi]) */
void rotation_to_zyz(const Eigen::Matrix3d &R, double *zyz)
{
    const double s_beta = std::hypot(R(0, 2), R(1, 2));
    const double beta = std::atan2(s_beta, R(2, 2));
    const double alpha = s_beta >= ZYZ_SINGULAR_SIN ? std::atan2(R(1, 2), R(0, 2)) : 0.0;
    // rest = Ry(beta)^T Rz(alpha)^T R = Rz(gamma): gamma from its first column
    const double ca = std::cos(alpha), sa = std::sin(alpha);
    const double cb = std::cos(beta), sb = std::sin(beta);
    const double rest00 = (cb * ca) * R(0, 0) + (cb * sa) * R(1, 0) - sb * R(2, 0);
    const double rest10 = -sa * R(0, 0) + ca * R(1, 0);
    const double gamma = std::atan2(rest10, rest00);
    zyz[0] = alpha > -PI ? alpha : alpha + 2.0 * PI;
    zyz[1] = beta;
    zyz[2] = gamma > -PI ? gamma : gamma + 2.0 * PI;
}

Eigen::Map<VectorXd> var(double *reals, int vr, Eigen::Index size)
{
    return Eigen::Map<VectorXd>(reals + vr, size);
}

Eigen::Map<const VectorXd> var(const double *reals, int vr, Eigen::Index size)
{
    return Eigen::Map<const VectorXd>(reals + vr, size);
}

/* the first joint (1-based) whose angle or speed is not finite, 0 when all are */
int non_finite_joint(const VectorXd &q, const VectorXd &qd)
{
    for (Eigen::Index i = 0; i < q.size(); i++)
        if (!std::isfinite(q[i]) || !std::isfinite(qd[i])) return static_cast<int>(i) + 1;
    return 0;
}

std::string format(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

std::string format(const char *fmt, ...)
{
    char text[512];
    va_list args;
    va_start(args, fmt);
    std::vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    return text;
}

}  // namespace

/* ---------------------------------------------------------------- friction -- */

void FrictionLaw::eval(const VectorXd &w, VectorXd &tau, VectorXd &slope) const
{
    for (Eigen::Index i = 0; i < w.size(); i++) {
        if (!(w_brk[i] > 0.0)) {
            tau[i] = slope[i] = 0.0;
            continue;
        }
        const Friction f = {T_brk[i], w_brk[i], T_C[i], f_v[i]};
        // Eqs. 25-26; without a Stribeck peak (T_brk = T_C) the Coulomb + viscous law of
        // Eq. 24, the same bits: the peak's term is then 0 and adds nothing (no exp)
        const int model = T_brk[i] == T_C[i] ? FRICTION_COULOMB_VISCOUS : FRICTION_STRIBECK;
        friction_torque(model, &f, w[i], &tau[i], &slope[i]);
    }
}

/* ---------------------------------------------------------------- LU -- */

Eigen::Index SmallLU::factor(const MatrixN &a)
{
    lu = a;
    constexpr Eigen::Index n = N;
    for (Eigen::Index k = 0; k < n; k++) {
        Eigen::Index p = k;
        for (Eigen::Index i = k + 1; i < n; i++)
            if (std::abs(lu(i, k)) > std::abs(lu(p, k))) p = i;
        pivot[k] = p;
        if (lu(p, k) == 0.0) return k;
        if (p != k) lu.row(k).swap(lu.row(p));
        for (Eigen::Index i = k + 1; i < n; i++) {
            const double m = (lu(i, k) /= lu(k, k));
            for (Eigen::Index j = k + 1; j < n; j++) lu(i, j) -= m * lu(k, j);
        }
    }
    return -1;
}

void SmallLU::solve(VectorN &b) const
{
    constexpr Eigen::Index n = N;
    for (Eigen::Index k = 0; k < n; k++) std::swap(b[k], b[pivot[k]]);
    for (Eigen::Index i = 1; i < n; i++)
        for (Eigen::Index j = 0; j < i; j++) b[i] -= lu(i, j) * b[j];
    for (Eigen::Index i = n - 1; i >= 0; i--) {
        for (Eigen::Index j = i + 1; j < n; j++) b[i] -= lu(i, j) * b[j];
        b[i] /= lu(i, i);
    }
}

/* ---------------------------------------------------------------- the step -- */

Stepper::Stepper(Arm *arm_, const StepData &d)
    : arm(arm_, arm_destroy), n(N), solver(d.solver), substeps(d.substeps), tolerance(d.tolerance)
{
    q = qd = tau_0 = K = D = tau = jtf = a = VectorXd::Zero(n);
    y_q = y_v = q_new = qd_new = jtf_start = end_q = end_qd = dtau = minv_dtau = VectorXd::Zero(n);
    a0 = w_q = w_v = r_q = r_v = rhs = VectorN::Zero();
    A_q = A_v = S = MatrixN::Zero();
    lu = SmallLU{};
    k_q = k_v = Eigen::Matrix<double, N, 4>::Zero();
    law.resize(n);
    f_law = df_law = law_w = q_save = qd_save = VectorXd::Zero(n);
    load_interface(d);
}

Stepper::~Stepper() = default;

/* the interface of the last step, from the unit's data */
void Stepper::load_interface(const StepData &d)
{
    tau_0 = Eigen::Map<const VectorXd>(d.tau_0, n);
    K = Eigen::Map<const VectorXd>(d.K, n);
    D = Eigen::Map<const VectorXd>(d.D, n);
    f_ext = Eigen::Map<const Vector6d>(d.f_ext);
    has_wrench = (f_ext.array() != 0.0).any();
    set_friction_law(ConstVector(d.T_brk, n), ConstVector(d.w_brk, n), ConstVector(d.T_C, n),
                     ConstVector(d.f_v, n));
}

void Stepper::store_interface(StepData &d) const
{
    Eigen::Map<VectorXd>(d.tau_0, n) = tau_0;
    Eigen::Map<VectorXd>(d.K, n) = K;
    Eigen::Map<VectorXd>(d.D, n) = D;
    Eigen::Map<Vector6d>(d.f_ext) = f_ext;
    Eigen::Map<VectorXd>(d.T_brk, n) = law.T_brk;
    Eigen::Map<VectorXd>(d.w_brk, n) = law.w_brk;
    Eigen::Map<VectorXd>(d.T_C, n) = law.T_C;
    Eigen::Map<VectorXd>(d.f_v, n) = law.f_v;
}

/* the inputs held over the step, linearised about the joint state the drivetrain took them
 * about (q_lin, qd_lin, with lin_given = 1), else about the state (q, qd) at the step's start:
 * the same under Gauss-Seidel, but a Jacobi master hands over tau_j of the previous
 * communication point, and adding the friction law back at another speed than the one it was
 * taken out at leaves an explicit friction term that diverges (docs/architecture.md, Coupling) */
void Stepper::read_interface(const double *reals)
{
    const auto tau_j = var(reals, VR_tau_j_1, n);
    K = var(reals, VR_dtau_dq_1, n);
    D = var(reals, VR_dtau_dqd_1, n);
    f_ext = var(reals, VR_f_ext_1, 6);
    has_wrench = (f_ext.array() != 0.0).any();
    read_friction_law(reals);
    if (reals[VR_lin_given] >= 0.5) {
        q_lin = var(reals, VR_q_lin_1, n);
        qd_lin = var(reals, VR_qd_lin_1, n);
    } else {
        q_lin = q;
        qd_lin = qd;
    }
    if (law.any) {  // D + T_f'(qd_lin) and tau_j + T_f(qd_lin): the law's part taken out
        friction_at(qd_lin);
        D += df_law;
        tau_0 = tau_j + f_law - K.cwiseProduct(q_lin) - D.cwiseProduct(qd_lin);
        return;
    }
    tau_0 = tau_j - K.cwiseProduct(q_lin) - D.cwiseProduct(qd_lin);
}

/* the law handed over for this step */
void Stepper::read_friction_law(const double *reals)
{
    set_friction_law(var(reals, VR_friction_T_brk_1, n), var(reals, VR_friction_w_brk_1, n),
                     var(reals, VR_friction_T_C_1, n), var(reals, VR_friction_f_v_1, n));
}

/* the friction law (T_brk, w_brk, T_C, f_v) for the coming steps; a changed law drops the values
 * evaluated with the last one */
void Stepper::set_friction_law(const ConstVector &T_brk, const ConstVector &w_brk,
                               const ConstVector &T_C, const ConstVector &f_v)
{
    if (law.T_brk != T_brk || law.w_brk != w_brk || law.T_C != T_C || law.f_v != f_v) {
        law.T_brk = T_brk;
        law.w_brk = w_brk;
        law.T_C = T_C;
        law.f_v = f_v;
        law.any = (law.w_brk.array() > 0.0).any();
        law_fresh = false;
    }
}

/* f_law, df_law = T_f(w), T_f'(w): evaluated unless they already are at this w (a step's
 * start is the previous step's end, a sub-step's start its stage 1) */
void Stepper::friction_at(const VectorXd &w)
{
    if (law_fresh && w == law_w) return;
    law.eval(w, f_law, df_law);
    law_w = w;
    law_fresh = true;
}

/* tau(q, qd); with a law its value and slope at qd_ are left in f_law, df_law */
void Stepper::torque(const VectorXd &q_, const VectorXd &qd_, VectorXd &out)
{
    out = tau_0 + K.cwiseProduct(q_) + D.cwiseProduct(qd_);
    if (law.any) {
        friction_at(qd_);
        out -= f_law;
    }
}

/* jtf = J(q)^T f_ext: joint torques of the flange wrench [force; moment] in base axes */
void Stepper::generalized_wrench(const VectorXd &q_) { arm_wrench_torque(*arm, q_, f_ext, jtf); }

/* tau = tau(q, qd) + J(q)^T f_ext, the torque of Eq. 5 (leaves J^T f_ext at q in jtf when
 * there is a wrench) */
void Stepper::total_torque(const VectorXd &q_, const VectorXd &qd_)
{
    torque(q_, qd_, tau);
    if (has_wrench) {
        generalized_wrench(q_);
        tau += jtf;
    }
}

/* a = qdd(q, qd) of Eq. 5 (leaves J^T f_ext at q in jtf when there is a wrench) */
void Stepper::acceleration(const VectorXd &q_, const VectorXd &qd_)
{
    total_torque(q_, qd_);
    a = arm_aba(*arm, q_, qd_, tau);
}

/* a0 and the Jacobian blocks A_q, A_v at (q, qd) including the interface slopes (J^T f_ext
 * held constant: ROS34PW2, a W-method, keeps its order with this inexact Jacobian; RODAS3
 * is first order in that term, and its error control sees it) */
void Stepper::derivatives(const VectorXd &q_, const VectorXd &qd_)
{
    total_torque(q_, qd_);
    arm_aba_derivatives(*arm, q_, qd_, tau, aba_d);
    a0 = aba_d.ddq;
    jacobian_blocks(aba_d.ddq_dq, aba_d.ddq_dv, aba_d.Minv);
}

/* the arm's part of the Jacobian the last derivatives() left, kept in d with age 0 */
void Stepper::keep_arm_jacobian(StepData &d) const
{
    using Matrix = Eigen::Map<MatrixXd>;
    Matrix(d.kept_ddq_dq, n, n) = aba_d.ddq_dq;
    Matrix(d.kept_ddq_dv, n, n) = aba_d.ddq_dv;
    Matrix(d.kept_minv, n, n) = aba_d.Minv;
    d.kept_age = 0;
}

/* whether the interface of this step takes equal sub-steps (not the error control) */
bool Stepper::fixed_substeps() const { return !(law.any && solver == ROS34PW2 && tolerance > 0.0); }

/* the end (q_, qd_) of a step with the torque tau + J^T f_ext there, evaluated once: qdd and
 * what the next start needs. Equal sub-steps (W-methods) start with the ABA derivatives
 * evaluated here (kept); the error control's RODAS3, not a W-method, evaluates them at the
 * torque it uses them with where its kept ones are due (this end's ABA is then deferred to
 * the first read of an output: the same ABA, the same bits), and else starts from one ABA
 * here, whose factors stay in the arm */
void Stepper::evaluate_end(StepData &d, const VectorXd &q_, const VectorXd &qd_,
                           const VectorXd &tau_total)
{
    Eigen::Map<VectorXd>(d.end_tau, n) = tau_total;
    end_q = q_;
    end_qd = qd_;
    const bool fixed = fixed_substeps();
    if (!fixed && (d.kept_age < 0 || d.kept_age >= JACOBIAN_MAX_AGE)) {
        d.end_kind = END_DEFERRED;
        workspace_at_end = factors_at_end = false;
        return;
    }
    if (fixed) {
        arm_aba_derivatives(*arm, q_, qd_, tau_total, aba_d);
        keep_arm_jacobian(d);
        Eigen::Map<VectorXd>(d.end_ddq, n) = aba_d.ddq;
        d.end_kind = END_DERIVATIVES;
        factors_at_end = false;
    } else {
        Eigen::Map<VectorXd>(d.end_ddq, n) = arm_aba_keeping_factors(*arm, q_, qd_, tau_total);
        d.end_kind = END_ABA;
        factors_at_end = true;
    }
    workspace_at_end = true;
}

/* the arm's workspace and ABA factors at the end (q_, qd_) again, where they are gone (a step
 * since, or fmi2SetFMUstate, which makes a new arm): the same ABA, the same bits */
void Stepper::evaluate_end_again(StepData &d, const VectorXd &q_, const VectorXd &qd_)
{
    dtau = ConstVector(d.end_tau, n);
    const VectorXd &qdd = arm_aba_keeping_factors(*arm, q_, qd_, dtau);
    if (d.end_kind == END_DEFERRED) {  // evaluated now: what the step would have
        Eigen::Map<VectorXd>(d.end_ddq, n) = qdd;
        d.end_kind = END_ABA;
    }
    end_q = q_;
    end_qd = qd_;
    workspace_at_end = factors_at_end = true;
}

/* a0, A_q, A_v at the start (q_, qd_) of a step from the last step's end there: a0 = qdd +
 * M^-1 (tau' - tau), exact (Eq. 5 is linear in the torque); the kept arm Jacobian, the
 * interface's slopes this step's */
void Stepper::start_from_end(StepData &d, const VectorXd &q_, const VectorXd &qd_)
{
    using ConstMatrix = Eigen::Map<const MatrixXd>;
    const bool at_end = end_q == q_ && end_qd == qd_;
    if (d.end_kind == END_ABA && !(factors_at_end && at_end)) evaluate_end_again(d, q_, qd_);
    total_torque(q_, qd_);
    dtau = tau - ConstVector(d.end_tau, n);
    const ConstMatrix minv(d.kept_minv, n, n);
    if (d.end_kind == END_DERIVATIVES)
        minv_dtau.noalias() = minv * dtau;
    else
        arm_minv_times(*arm, dtau, minv_dtau);
    a0 = ConstVector(d.end_ddq, n) + minv_dtau;
    jacobian_blocks(ConstMatrix(d.kept_ddq_dq, n, n), ConstMatrix(d.kept_ddq_dv, n, n), minv);
}

/* A_q, A_v of the arm's part (d qdd/dq, d qdd/dqd, M^-1) and the interface's slopes: K, D
 * and the law's T_f' where friction_at() last evaluated it */
void Stepper::jacobian_blocks(Eigen::Ref<const MatrixXd> ddq_dq, Eigen::Ref<const MatrixXd> ddq_dv,
                              Eigen::Ref<const MatrixXd> minv)
{
    A_q = ddq_dq + minv * K.asDiagonal();
    if (law.any)
        A_v = ddq_dv + minv * (D - df_law).asDiagonal();
    else
        A_v = ddq_dv + minv * D.asDiagonal();
}

/* a0, A_q, A_v at the start (q_, qd_) of an error-controlled sub-step: the arm's part of the
 * Jacobian kept in d while it is younger than JACOBIAN_MAX_AGE accepted sub-steps and not
 * `fresh` (a0 from one ABA, the interface's slopes at this start), else evaluated here and
 * kept. Whether it was evaluated here. */
bool Stepper::start_substep(StepData &d, const VectorXd &q_, const VectorXd &qd_, bool fresh)
{
    using ConstMatrix = Eigen::Map<const MatrixXd>;
    if (fresh || d.kept_age < 0 || d.kept_age >= JACOBIAN_MAX_AGE) {
        derivatives(q_, qd_);
        keep_arm_jacobian(d);
        return true;
    }
    acceleration(q_, qd_);
    a0 = a;
    jacobian_blocks(ConstMatrix(d.kept_ddq_dq, n, n), ConstMatrix(d.kept_ddq_dv, n, n),
                    ConstMatrix(d.kept_minv, n, n));
    return false;
}

/* factorise S = I - gh A_v - gh^2 A_q; the first zero pivot, else -1 */
Eigen::Index Stepper::factor(double gh)
{
    S.setIdentity();
    S -= gh * A_v;
    S -= (gh * gh) * A_q;
    return lu.factor(S);
}

/* (I - gh J_x) k = r for J_x = [[0, I], [A_q, A_v]]: k_v = S^-1 (r_v + gh A_q r_q),
 * k_q = r_q + gh k_v (the factorised S of the same gh) */
template <typename Q, typename V, typename Out>
void Stepper::solve_stage(double gh, const Q &rq, const V &rv, Out &&kq, Out &&kv)
{
    rhs.noalias() = A_q * rq;
    rhs = rv + gh * rhs;
    lu.solve(rhs);
    kv = rhs;
    kq = rq + gh * kv;
}

/* one step of the Rosenbrock method m of (q, qd) over dt (a0, A_q, A_v from
 * derivatives()); the first zero pivot of its stage matrix, else -1 */
Eigen::Index Stepper::rosenbrock(const Tableau &m, VectorXd &q_, VectorXd &qd_, double dt)
{
    const double gh = m.g * dt;
    if (const Eigen::Index pivot = factor(gh); pivot >= 0) return pivot;
    r_q = dt * qd_;
    r_v = dt * a0;
    solve_stage(gh, r_q, r_v, k_q.col(0), k_v.col(0));
    for (int i = 1; i < 4; i++) {
        combine(m.a[i], i, w_q, w_v);  // y = x + sum_j a_ij K_j
        y_q = q_ + w_q;
        y_v = qd_ + w_v;
        if (argument_is_x(m, i))
            a = a0;
        else
            acceleration(y_q, y_v);
        combine(m.gamma[i], i, w_q, w_v);  // w = sum_j g_ij K_j
        // r = dt (f(y) + J_x w),  J_x w = (w_v, A_q w_q + A_v w_v)
        r_q = dt * (y_v + w_v);
        r_v = a;
        r_v.noalias() += A_q * w_q;
        r_v.noalias() += A_v * w_v;
        r_v *= dt;
        solve_stage(gh, r_q, r_v, k_q.col(i), k_v.col(i));
    }
    combine(m.b, 4, w_q, w_v);
    q_ += w_q;
    qd_ += w_v;
    return -1;
}

/* (w_q, w_v) = sum_{j < count} c_j K_j */
void Stepper::combine(const double *c, int count, VectorN &wq, VectorN &wv)
{
    wq = c[0] * k_q.col(0);
    wv = c[0] * k_v.col(0);
    for (int j = 1; j < count; j++) {
        wq += c[j] * k_q.col(j);
        wv += c[j] * k_v.col(j);
    }
}

/* one ROS2 step: k1 = S^-1 f(x), k2 = S^-1 (f(x + dt k1) - 2 k1), x += dt (3/2 k1 + 1/2 k2) */
Eigen::Index Stepper::ros2(VectorXd &q_, VectorXd &qd_, double dt)
{
    const double gh = GAMMA_ROS2 * dt;
    if (const Eigen::Index pivot = factor(gh); pivot >= 0) return pivot;
    solve_stage(gh, qd_, a0, k_q.col(0), k_v.col(0));
    y_q = q_ + dt * k_q.col(0);
    y_v = qd_ + dt * k_v.col(0);
    acceleration(y_q, y_v);
    r_q = y_v - 2.0 * k_q.col(0);
    r_v = a - 2.0 * k_v.col(0);
    solve_stage(gh, r_q, r_v, k_q.col(1), k_v.col(1));
    q_ += dt * (1.5 * k_q.col(0) + 0.5 * k_q.col(1));
    qd_ += dt * (1.5 * k_v.col(0) + 0.5 * k_v.col(1));
    return -1;
}

/* one linearly implicit Euler step: x += dt S^-1 f(x) */
Eigen::Index Stepper::linear_implicit_euler(VectorXd &q_, VectorXd &qd_, double dt)
{
    if (const Eigen::Index pivot = factor(dt); pivot >= 0) return pivot;
    solve_stage(dt, qd_, a0, k_q.col(0), k_v.col(0));
    q_ += dt * k_q.col(0);
    qd_ += dt * k_v.col(0);
    return -1;
}

/* the error estimate sum (b - b_hat) K of the last step of m (RODAS3), scaled by the tolerance:
 * RMS over q, qd, each relative to 1 + |x|. Not filtered by (I - g dt J_x)^-1 as Radau5
 * does, nor restricted to q: a creeping joint's speed after its torque changed is off by
 * up to 10 % after a 1 ms linearly implicit step (the friction's tanh bends within the
 * step), a real error that either would hide (docs/architecture.md, Coupling). Its largest
 * component is left in worst_index, worst_value. */
double Stepper::error_norm(const Tableau &m, const VectorXd &q_, const VectorXd &qd_, double tol)
{
    combine(m.e, 4, w_q, w_v);
    double sum = 0.0;
    worst_value = -1.0;
    for (Eigen::Index i = 0; i < n; i++) {
        const double eq = w_q[i] / (tol * (1.0 + std::abs(q_[i])));
        const double ev = w_v[i] / (tol * (1.0 + std::abs(qd_[i])));
        sum += eq * eq + ev * ev;
        if (!(std::abs(eq) <= worst_value)) worst_value = std::abs(eq), worst_index = i;
        if (!(std::abs(ev) <= worst_value)) worst_value = std::abs(ev), worst_index = n + i;
    }
    return std::sqrt(sum / (2.0 * n));
}

/* 'joint k angle|speed error x of its tolerance': the largest component of the last rejected
 * sub-step's error estimate (of the last one when none was rejected) */
std::string Stepper::worst_component() const
{
    const bool rejected = rejected_value >= 0.0;
    const Eigen::Index i = rejected ? rejected_index : worst_index;
    return format("%s: joint %d %s error %.3g x its tolerance",
                  rejected ? "last rejected sub-step" : "last sub-step",
                  static_cast<int>(i % n) + 1, i < n ? "angle" : "speed",
                  rejected ? rejected_value : worst_value);
}

/* [0, h] in RODAS3 sub-steps under error control (the friction law's switches), to
 * tolerance * h per sub-step: error per unit of the communication step, so that the
 * co-simulation's error shrinks with its steps. The next sub-step is sized as if the
 * error were first order in it (0.9 / err, within [0.2, 4]): where the sub-steps are
 * controlled at all - a creeping or sticking joint - the estimate falls about linearly
 * with the sub-step, not as the third order of the smooth case (docs/architecture.md,
 * Coupling). A sub-step rejected a second time in a row shrinks by 10: its error did not
 * fall with the step even so (the fast relaxation of a sticking joint, resolved only by
 * steps near its microseconds). Bounded by MIN_SUBSTEP and MAX_ADAPTIVE_SUBSTEPS. */
int Stepper::adaptive(StepData &d, double h, std::string &why)
{
    double done = 0.0;
    double dt = d.dt_proposal > 0.0 ? std::min(d.dt_proposal, h) : h;
    int rejections = 0;
    long tried = 0;
    bool fresh = false;  // a0, A_q, A_v all evaluated at this sub-step's start
    rejected_value = -1.0;
    while (done < h) {
        if (tried == MAX_ADAPTIVE_SUBSTEPS) {
            why = format("%ld sub-steps reached only %.6g s of the %g s step (%s)", tried, done, h,
                         worst_component().c_str());
            return TOO_MANY_SUBSTEPS;
        }
        tried++;
        const bool last = dt >= h - done;
        const double this_dt = last ? h - done : dt;
        if (rejections == 0) {
            q_save = q_new;
            qd_save = qd_new;
            if (done == 0.0 && d.end_kind != END_NONE && d.kept_age >= 0 &&
                d.kept_age < JACOBIAN_MAX_AGE) {  // from the last step's end
                start_from_end(d, q_new, qd_new);
                fresh = d.end_kind == END_DERIVATIVES;
            } else {
                fresh = start_substep(d, q_new, qd_new, false);
            }
            if (done == 0.0 && has_wrench) jtf_start = jtf;
        } else if (!fresh) {  // rejected with the kept Jacobian: this start's own
            fresh = start_substep(d, q_new, qd_new, true);
        }  // (rejected with this start's own: a0, A_q, A_v as they are)
        if (const Eigen::Index pivot = rosenbrock(RODAS3_TABLEAU, q_new, qd_new, this_dt);
            pivot >= 0) {
            why = format("the stage matrix is singular (zero pivot at joint %d) at %.6g s into "
                         "the step",
                         static_cast<int>(pivot) + 1, done);
            return SINGULAR;
        }
        double err = error_norm(RODAS3_TABLEAU, q_save, qd_save, tolerance * h);
        d.substep_count++;
        if (const int joint = non_finite_joint(q_new, qd_new)) {
            why = format("the state became non-finite (joint %d) at %.6g s into the step", joint,
                         done);
            return NONFINITE;
        }
        if (!(err <= DBL_MAX)) err = DBL_MAX;  // a finite estimate beyond any tolerance
        const double factor = std::min(4.0, std::max(0.2, 0.9 / std::max(err, 1e-12)));
        if (err > 1.0) {  // rejected: back to the sub-step's start, smaller
            q_new = q_save;
            qd_new = qd_save;
            rejected_index = worst_index;
            rejected_value = worst_value;
            rejections++;
            dt = this_dt * (rejections >= 2 ? 0.1 : factor);
            if (dt < MIN_SUBSTEP * h) {
                why = format("the error control asked for a sub-step of %.3g s, below %g of "
                             "the step, at %.6g s into it (%s)",
                             dt, MIN_SUBSTEP, done, worst_component().c_str());
                return STEP_UNDERFLOW;
            }
            continue;
        }
        rejections = 0;
        d.kept_age++;
        done = last ? h : done + this_dt;
        if (!last || this_dt == dt) dt = this_dt * factor;
    }
    d.dt_proposal = dt;
    return OK;
}

void Stepper::start(StepData &d, double *reals)
{
    q = var(reals, VR_q0_1, n);
    qd = var(reals, VR_qd0_1, n);
    d.w_joint = d.w_ext = 0.0;
    d.dt_proposal = 0.0;
    d.substep_count = 0;
    d.kept_age = -1;
    read_interface(reals);
    store_interface(d);
    total_torque(q, qd);
    evaluate_end(d, q, qd, tau);
    var(reals, VR_q_1, n) = q;
    var(reals, VR_qd_1, n) = qd;
    reals[VR_w_joint] = d.w_joint;
    reals[VR_w_ext] = d.w_ext;
    publish_derived(d, reals);
}

int Stepper::step(StepData &d, double *reals, double h, std::string &why)
{
    q = var(reals, VR_q_1, n);
    qd = var(reals, VR_qd_1, n);
    read_interface(reals);
    q_new = q;
    qd_new = qd;
    const StepData before = d;
    workspace_at_end = false;  // the step's own evaluations overwrite the arm's workspace
    int status = OK;
    if (law.any && solver == ROS34PW2 && tolerance > 0.0) {
        status = adaptive(d, h, why);
    } else {
        const double dt = h / substeps;
        for (int s = 0; s < substeps && status == OK; s++) {
            if (s == 0 && d.end_kind == END_DERIVATIVES)
                start_from_end(d, q_new, qd_new);
            else
                derivatives(q_new, qd_new);
            if (s == 0 && has_wrench) jtf_start = jtf;
            const Eigen::Index pivot = solver == ROS34PW2
                                           ? rosenbrock(ROS34PW2_TABLEAU, q_new, qd_new, dt)
                                       : solver == ROS2 ? ros2(q_new, qd_new, dt)
                                                        : linear_implicit_euler(q_new, qd_new, dt);
            if (pivot >= 0) {
                why = format("the stage matrix is singular (zero pivot at joint %d) in sub-step "
                             "%d of %d",
                             static_cast<int>(pivot) + 1, s + 1, substeps);
                status = SINGULAR;
            }
        }
    }
    if (status == OK) status = finish(d, reals, h, why);
    if (status != OK) d = before;  // the data as they were (a restored state repeats)
    return status;
}

/* the end of a step: work, state and its outputs (publish_derived() writes the rest) */
int Stepper::finish(StepData &d, double *reals, double h, std::string &why)
{
    if (const int joint = non_finite_joint(q_new, qd_new)) {
        why = format("the state became non-finite (joint %d)", joint);
        return NONFINITE;
    }
    // work of the interface torque and of the wrench, trapezoidal over the step
    const auto tau_j = var(reals, VR_tau_j_1, n);
    torque(q_new, qd_new, tau);
    d.w_joint += 0.5 * h * (tau_j.dot(qd) + tau.dot(qd_new));
    if (has_wrench) {
        generalized_wrench(q_new);  // jtf = J(q_new)^T f_ext
        d.w_ext += 0.5 * h * (jtf_start.dot(qd) + jtf.dot(qd_new));
        tau += jtf;
    }
    evaluate_end(d, q_new, qd_new, tau);
    q = q_new;
    qd = qd_new;
    store_interface(d);
    var(reals, VR_q_1, n) = q;
    var(reals, VR_qd_1, n) = qd;
    reals[VR_w_joint] = d.w_joint;
    reals[VR_w_ext] = d.w_ext;
    return OK;
}

void Stepper::publish_derived(StepData &d, double *reals)
{
    q = var(reals, VR_q_1, n);
    qd = var(reals, VR_qd_1, n);
    if (!(workspace_at_end && end_q == q && end_qd == qd)) evaluate_end_again(d, q, qd);
    var(reals, VR_qdd_1, n) = ConstVector(d.end_ddq, n);  // of the end's evaluation
    ArmPoses out{reals + VR_link1_pos_1, reals + VR_ee_pos_1, Eigen::Matrix3d::Identity(), 0.0,
                 0.0};
    arm_poses_and_energies(*arm, out);  // of the last evaluation at (q, qd)
    rotation_to_zyz(out.flange_rotation, reals + VR_ee_zyz_1);
    const double e_rotor = 0.5 * arm_armature(*arm).dot(qd.cwiseProduct(qd));  // Eq. 29
    reals[VR_e_kin] = out.kinetic_energy - e_rotor;
    reals[VR_e_rotor] = e_rotor;
    reals[VR_e_pot] = out.potential_energy;
}

}  // namespace mechanics
