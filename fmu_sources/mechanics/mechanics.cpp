/*
 * The mechanics unit's whole step in C++ on Pinocchio (docs/architecture.md, Coupling):
 * the same computation as cosim.mechanics.Mechanics.step plus MechanicsSlave.do_step/_publish
 * (fmu_sources/mechanics.py), one call per step.
 *
 * Over a step the joint torque is the drivetrain's linearisation about the state at the step's
 * start (q_s, qd_s):  tau(q, qd) = tau_j + K (q - q_s) + D (qd - qd_s),  K, D diagonal, and
 *
 *     M(q) qdd = tau(q, qd) - c(q, qd) - g(q) + J(q)^T f_ext                  (Eq. 5 / Eq. 30)
 *
 * is integrated by a Rosenbrock method whose Jacobian J_x = [[0, I], [A_q, A_v]] includes K and
 * D (A_q = d qdd/dq + M^-1 K, A_v = d qdd/dqd + M^-1 D, Pinocchio's analytical ABA
 * derivatives). The stage systems (I - h g J_x) k = r are solved by the n x n Schur complement
 * S = I - h g A_v - (h g)^2 A_q, factorised once per (sub)step.
 *
 * The slave's Real variables are one float64 array (fmu_sources/slave.py); the kernel reads its
 * inputs from there and writes its outputs there (offsets from mech_bind).
 * Friction inside the step (docs/architecture.md, Coupling): when the drivetrain also hands over
 * its joint friction law T_f (inputs friction_T_brk, friction_w_brk, friction_T_C, friction_f_v;
 * Eqs. 24-26; a joint with friction_w_brk = 0 has none), the torque over the step is
 *
 *     tau(q, qd) = tau_j + K (q - q_s) + D (qd - qd_s) - [T_f(qd) - T_f(qd_s) - T_f'(qd_s) (qd - qd_s)]
 *
 * (the linearisation with the friction's nonlinear remainder added back: exact for the rigid
 * gear, whose D is -T_f'(qd_s)), and the step is split into sub-steps of RODAS3 whose size
 * its embedded second-order solution controls (tolerance from mech_set_tolerance), so the
 * sticking/sliding switches within a 1 ms step are resolved. Without a law the step is as before.
 *
 * Status codes: MECH_OK, MECH_SINGULAR (a stage matrix with a zero pivot), MECH_NONFINITE (the
 * state became NaN/inf), MECH_STEP_UNDERFLOW (the error control asked for a sub-step below
 * 1e-12 of the step); on an error the state and the outputs are left as they were.
 */
#include <cmath>
#include <cstring>
#include <exception>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include "../pinocchio_common/model_from_arrays.hpp"

#define MECH_API extern "C" __attribute__((visibility("default")))

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using Vector6d = Eigen::Matrix<double, 6, 1>;
/* libpinocchio_default instantiates the algorithms for Eigen::Ref arguments: calling them with
 * these types links to the library instead of compiling Pinocchio's templates here */
using ConstRef = Eigen::Ref<const VectorXd>;

enum Status { MECH_OK = 0, MECH_SINGULAR = 1, MECH_NONFINITE = 2, MECH_STEP_UNDERFLOW = 3 };
enum Solver { ROS34PW2 = 0, ROS2 = 1, LINEAR_IMPLICIT_EULER = 2 };
/* where each variable starts in the slave's Real array (the order of VARIABLES in
 * fmu_sources/mechanics/kernel.py) */
enum Offset {
    OFF_TAU_J, OFF_DTAU_DQ, OFF_DTAU_DQD, OFF_F_EXT, OFF_Q, OFF_QD, OFF_QDD, OFF_EE_POS,
    OFF_EE_ZYZ, OFF_POSES, OFF_E_KIN, OFF_E_ROTOR, OFF_E_POT, OFF_W_JOINT, OFF_W_EXT,
    OFF_FRICTION_T_BRK, OFF_FRICTION_W_BRK, OFF_FRICTION_T_C, OFF_FRICTION_F_V, N_OFFSETS
};
constexpr int ABI_VERSION = 4;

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
const double SQRT_2E = std::sqrt(2.0 * std::exp(1.0));
/* ROS2 (Verwer et al., SIAM J. Sci. Comput. 20, 1999): gamma = 1 + 1/sqrt(2) */
const double GAMMA_ROS2 = 1.0 + 1.0 / std::sqrt(2.0);
const double PI = std::acos(-1.0);
constexpr double ZYZ_SINGULAR_SIN = 1e-14;  // cosim.kinematics._ZYZ_SINGULAR_SIN

/* The drivetrain's joint friction law T_f(w) (cosim/friction.py, Eqs. 24-26; Coulomb + viscous
 * is the case T_brk = T_C), as the drivetrain port evaluates it: value and slope per joint. */
struct FrictionLaw {
    VectorXd T_brk, w_brk, T_C, f_v;
    bool any = false;  // some joint has a law (friction_w_brk > 0)

    void resize(Eigen::Index n) { T_brk = w_brk = T_C = f_v = VectorXd::Zero(n); }

    void eval(const VectorXd &w, VectorXd &tau, VectorXd &slope) const
    {
        for (Eigen::Index i = 0; i < w.size(); i++) {
            if (!(w_brk[i] > 0.0)) {
                tau[i] = slope[i] = 0.0;
                continue;
            }
            const double w_st = w_brk[i] * std::sqrt(2.0);  // Eq. 26
            const double w_coul = w_brk[i] / 10.0;          // Eq. 26
            const double x = w[i] / w_st;
            const double bump = std::exp(-(x * x));
            const double peak = SQRT_2E * (T_brk[i] - T_C[i]);
            const double th = std::tanh(w[i] / w_coul);
            tau[i] = peak * bump * x + T_C[i] * th + f_v[i] * w[i];  // Eq. 25
            slope[i] = peak * bump * (1.0 - 2.0 * (x * x)) / w_st
                       + T_C[i] * (1.0 - th * th) / w_coul + f_v[i];
        }
    }
};

/* LU factorisation with partial (row) pivoting of a small dense matrix, as LAPACK's dgetrf;
 * written out because Eigen's blocked LU costs more compile time than this whole kernel */
struct SmallLU {
    MatrixXd lu;
    std::vector<Eigen::Index> pivot;

    void resize(Eigen::Index n)
    {
        lu = MatrixXd::Zero(n, n);
        pivot.assign(static_cast<std::size_t>(n), 0);
    }

    /* factorise a; false on an exactly zero pivot (a singular matrix) */
    bool factor(const MatrixXd &a)
    {
        lu = a;
        const Eigen::Index n = lu.rows();
        for (Eigen::Index k = 0; k < n; k++) {
            Eigen::Index p = k;
            for (Eigen::Index i = k + 1; i < n; i++)
                if (std::abs(lu(i, k)) > std::abs(lu(p, k))) p = i;
            pivot[static_cast<std::size_t>(k)] = p;
            if (lu(p, k) == 0.0) return false;
            if (p != k) lu.row(k).swap(lu.row(p));
            for (Eigen::Index i = k + 1; i < n; i++) {
                const double m = (lu(i, k) /= lu(k, k));
                for (Eigen::Index j = k + 1; j < n; j++) lu(i, j) -= m * lu(k, j);
            }
        }
        return true;
    }

    /* b := a^-1 b */
    void solve(VectorXd &b) const
    {
        const Eigen::Index n = lu.rows();
        for (Eigen::Index k = 0; k < n; k++) std::swap(b[k], b[pivot[static_cast<std::size_t>(k)]]);
        for (Eigen::Index i = 1; i < n; i++)
            for (Eigen::Index j = 0; j < i; j++) b[i] -= lu(i, j) * b[j];
        for (Eigen::Index i = n - 1; i >= 0; i--) {
            for (Eigen::Index j = i + 1; j < n; j++) b[i] -= lu(i, j) * b[j];
            b[i] /= lu(i, i);
        }
    }
};

struct Mechanics {
    pinocchio::Model model;
    std::unique_ptr<pinocchio::Data> data;  // by pointer: no copy/move code of Data compiled
    pinocchio::JointIndex flange_joint = 0;  // the flange frame: its joint and placement there
    pinocchio::SE3 flange_placement = pinocchio::SE3::Identity();
    Eigen::Index n = 0;

    // bound to the slave
    double *reals = nullptr;
    int off[N_OFFSETS] = {};
    int solver = ROS34PW2;
    int substeps = 1;
    double tolerance = 0.0;  // of the sub-steps with a friction law, per second of step: the
                             // unit sets its parameter (mech_set_tolerance); 0: fixed sub-steps
    double dt_proposal = 0.0;  // the error control's next sub-step (0: the whole step)
    long substep_count = 0;  // RODAS3 sub-steps tried under error control since the start

    // state
    VectorXd q, qd;
    double w_joint = 0.0, w_ext = 0.0;

    // interface of the current step: tau(q, qd) = tau_0 + K q + D qd
    VectorXd tau_0, K, D;
    FrictionLaw law;  // with law.any: tau(q, qd) = tau_0 + K q + D qd - T_f(qd)
    VectorXd f_law, df_law;  // T_f and T_f' at law_w (evaluated once per speed and law)
    VectorXd law_w;
    bool law_fresh = false;  // f_law, df_law hold the current law at law_w
    Vector6d f_ext = Vector6d::Zero();
    bool has_wrench = false;

    // workspaces
    pinocchio::Data::Matrix6x J_flange;
    VectorXd tau, jtf, a, a0;
    MatrixXd A_q, A_v, S;
    SmallLU lu;
    MatrixXd k_q, k_v;  // stage increments, one column per stage
    VectorXd y_q, y_v, w_q, w_v, r_q, r_v, rhs, q_new, qd_new, jtf_start, q_save, qd_save;

    explicit Mechanics(pinocchio::Model m) : model(std::move(m)) {}

    void allocate()
    {
        n = model.nv;
        data.reset(new pinocchio::Data(model));
        q = qd = tau_0 = K = D = tau = jtf = a = a0 = VectorXd::Zero(n);
        y_q = y_v = w_q = w_v = r_q = r_v = rhs = q_new = qd_new = jtf_start = VectorXd::Zero(n);
        J_flange = pinocchio::Data::Matrix6x::Zero(6, n);
        A_q = A_v = S = MatrixXd::Zero(n, n);
        lu.resize(n);
        k_q = k_v = MatrixXd::Zero(n, 4);
        law.resize(n);
        f_law = df_law = law_w = q_save = qd_save = VectorXd::Zero(n);
    }

    Eigen::Map<VectorXd> var(int which, Eigen::Index size)
    {
        return Eigen::Map<VectorXd>(reals + off[which], size);
    }

    /* the inputs held over the step, linearised about the state at its start */
    void read_interface()
    {
        const Eigen::Map<VectorXd> tau_j = var(OFF_TAU_J, n);
        K = var(OFF_DTAU_DQ, n);
        D = var(OFF_DTAU_DQD, n);
        f_ext = var(OFF_F_EXT, 6);
        has_wrench = (f_ext.array() != 0.0).any();
        read_friction_law();
        if (law.any) {  // D + T_f'(qd_s) and tau_j + T_f(qd_s): the law's part taken out
            friction_at(qd);
            D += df_law;
            tau_0 = tau_j + f_law - K.cwiseProduct(q) - D.cwiseProduct(qd);
            return;
        }
        tau_0 = tau_j - K.cwiseProduct(q) - D.cwiseProduct(qd);
    }

    /* the law handed over for this step (a changed law drops the values evaluated with the
     * last one) */
    void read_friction_law()
    {
        const auto T_brk = var(OFF_FRICTION_T_BRK, n), w_brk = var(OFF_FRICTION_W_BRK, n);
        const auto T_C = var(OFF_FRICTION_T_C, n), f_v = var(OFF_FRICTION_F_V, n);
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
    void friction_at(const VectorXd &w)
    {
        if (law_fresh && w == law_w) return;
        law.eval(w, f_law, df_law);
        law_w = w;
        law_fresh = true;
    }

    /* tau(q, qd); with a law its value and slope at qd_ are left in f_law, df_law */
    void torque(const VectorXd &q_, const VectorXd &qd_, VectorXd &out)
    {
        out = tau_0 + K.cwiseProduct(q_) + D.cwiseProduct(qd_);
        if (law.any) {
            friction_at(qd_);
            out -= f_law;
        }
    }

    /* jtf = J(q)^T f_ext: joint torques of the flange wrench [force; moment] in base axes */
    void generalized_wrench(const VectorXd &q_)
    {
        // = pinocchio::computeFrameJacobian(..., LOCAL_WORLD_ALIGNED), which is an inline
        // template (compiled here, ~15 s); these two are in libpinocchio_default or light
        pinocchio::computeJointJacobians(model, *data, ConstRef(q_));
        J_flange.setZero();
        pinocchio::getFrameJacobian(model, *data, flange_joint, flange_placement,
                                    pinocchio::LOCAL_WORLD_ALIGNED, J_flange);
        jtf.noalias() = J_flange.transpose() * f_ext;
    }

    /* a = qdd(q, qd) of Eq. 5 (leaves J^T f_ext at q in jtf when there is a wrench) */
    void acceleration(const VectorXd &q_, const VectorXd &qd_)
    {
        torque(q_, qd_, tau);
        if (has_wrench) {
            generalized_wrench(q_);
            tau += jtf;
        }
        // the WORLD convention (as cosim.mechanics): ~15 % faster than LOCAL here; the two
        // round differently (without armature M(q) is ill-conditioned enough that it shows in
        // qdd at 1e-10), so both paths use the same one
        pinocchio::aba(model, *data, ConstRef(q_), ConstRef(qd_), ConstRef(tau),
                       pinocchio::Convention::WORLD);
        a = data->ddq;
    }

    /* a0 and the Jacobian blocks A_q, A_v at (q, qd) including the interface slopes (J^T f_ext
     * held constant: ROS34PW2, a W-method, keeps its order with this inexact Jacobian; RODAS3
     * is first order in that term, and its error control sees it) */
    void derivatives(const VectorXd &q_, const VectorXd &qd_)
    {
        torque(q_, qd_, tau);
        if (has_wrench) {
            generalized_wrench(q_);
            tau += jtf;
        }
        pinocchio::computeABADerivatives(model, *data, ConstRef(q_), ConstRef(qd_), ConstRef(tau));
        // Minv: Pinocchio 4 fills both triangles, older versions the upper one only
        data->Minv.triangularView<Eigen::StrictlyLower>() =
            data->Minv.transpose().triangularView<Eigen::StrictlyLower>();
        a0 = data->ddq;
        A_q = data->ddq_dq + data->Minv * K.asDiagonal();
        if (law.any)
            A_v = data->ddq_dv + data->Minv * (D - df_law).asDiagonal();
        else
            A_v = data->ddq_dv + data->Minv * D.asDiagonal();
    }

    /* factorise S = I - gh A_v - gh^2 A_q; false on a zero pivot */
    bool factor(double gh)
    {
        S.setIdentity();
        S -= gh * A_v;
        S -= (gh * gh) * A_q;
        return lu.factor(S);
    }

    /* (I - gh J_x) k = r for J_x = [[0, I], [A_q, A_v]]: k_v = S^-1 (r_v + gh A_q r_q),
     * k_q = r_q + gh k_v (the factorised S of the same gh) */
    template <typename Out>
    void solve_stage(double gh, const VectorXd &rq, const VectorXd &rv, Out &&kq, Out &&kv)
    {
        rhs.noalias() = A_q * rq;
        rhs = rv + gh * rhs;
        lu.solve(rhs);
        kv = rhs;
        kq = rq + gh * kv;
    }

    /* one step of the Rosenbrock method m of (q, qd) over dt (a0, A_q, A_v from
     * derivatives()) */
    bool rosenbrock(const Tableau &m, VectorXd &q_, VectorXd &qd_, double dt)
    {
        const double gh = m.g * dt;
        if (!factor(gh)) return false;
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
        return true;
    }

    /* (w_q, w_v) = sum_{j < count} c_j K_j */
    void combine(const double *c, int count, VectorXd &wq, VectorXd &wv)
    {
        wq = c[0] * k_q.col(0);
        wv = c[0] * k_v.col(0);
        for (int j = 1; j < count; j++) {
            wq += c[j] * k_q.col(j);
            wv += c[j] * k_v.col(j);
        }
    }

    /* one ROS2 step: k1 = S^-1 f(x), k2 = S^-1 (f(x + dt k1) - 2 k1), x += dt (3/2 k1 + 1/2 k2) */
    bool ros2(VectorXd &q_, VectorXd &qd_, double dt)
    {
        const double gh = GAMMA_ROS2 * dt;
        if (!factor(gh)) return false;
        solve_stage(gh, qd_, a0, k_q.col(0), k_v.col(0));
        y_q = q_ + dt * k_q.col(0);
        y_v = qd_ + dt * k_v.col(0);
        acceleration(y_q, y_v);
        r_q = y_v - 2.0 * k_q.col(0);
        r_v = a - 2.0 * k_v.col(0);
        solve_stage(gh, r_q, r_v, k_q.col(1), k_v.col(1));
        q_ += dt * (1.5 * k_q.col(0) + 0.5 * k_q.col(1));
        qd_ += dt * (1.5 * k_v.col(0) + 0.5 * k_v.col(1));
        return true;
    }

    /* one linearly implicit Euler step: x += dt S^-1 f(x) */
    bool linear_implicit_euler(VectorXd &q_, VectorXd &qd_, double dt)
    {
        if (!factor(dt)) return false;
        solve_stage(dt, qd_, a0, k_q.col(0), k_v.col(0));
        q_ += dt * k_q.col(0);
        qd_ += dt * k_v.col(0);
        return true;
    }

    /* ZYZ Euler angles as cosim.kinematics.rotation_to_zyz (beta in [0, pi], alpha = 0 when
     * sin(beta) < 1e-14, alpha and gamma wrapped to (-pi, pi]) */
    static void rotation_to_zyz(const Eigen::Matrix3d &R, double *zyz)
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

    /* the state and the work at the current state */
    void publish_state()
    {
        var(OFF_Q, n) = q;
        var(OFF_QD, n) = qd;
        reals[off[OFF_W_JOINT]] = w_joint;
        reals[off[OFF_W_EXT]] = w_ext;
    }

    /* the outputs computed from the state and the step's interface (held in this object, not
     * read from the inputs, which a master may have set for the next step): qdd, the poses,
     * the energies */
    void publish_derived()
    {
        acceleration(q, qd);
        var(OFF_QDD, n) = a;
        pinocchio::forwardKinematics(model, *data, ConstRef(q), ConstRef(qd));
        double *pose = reals + off[OFF_POSES];
        for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)model.njoints; i++, pose += 7) {
            Eigen::Map<Eigen::Vector3d> position(pose);
            Eigen::Map<Eigen::Quaterniond> orientation(pose + 3);  // x y z w
            position = data->oMi[i].translation();
            orientation = data->oMi[i].rotation();
        }
        const pinocchio::SE3 flange_pose = data->oMi[flange_joint] * flange_placement;
        var(OFF_EE_POS, 3) = flange_pose.translation();
        rotation_to_zyz(flange_pose.rotation(), reals + off[OFF_EE_ZYZ]);
        pinocchio::computeMechanicalEnergy(model, *data);  // kinetic includes the armature
        const double e_rotor = 0.5 * model.armature.dot(qd.cwiseProduct(qd));  // Eq. 29
        reals[off[OFF_E_KIN]] = data->kinetic_energy - e_rotor;
        reals[off[OFF_E_ROTOR]] = e_rotor;
        reals[off[OFF_E_POT]] = data->potential_energy;
    }

    int start(const double *q0, const double *qd0)
    {
        q = Eigen::Map<const VectorXd>(q0, n);
        qd = Eigen::Map<const VectorXd>(qd0, n);
        w_joint = w_ext = 0.0;
        dt_proposal = 0.0;
        substep_count = 0;
        read_interface();
        publish_state();
        publish_derived();
        return MECH_OK;
    }

    /* the error estimate sum (b - b_hat) K of the last step of m (RODAS3), scaled by the tolerance:
     * RMS over q, qd, each relative to 1 + |x|. Not filtered by (I - g dt J_x)^-1 as Radau5
     * does, nor restricted to q: a creeping joint's speed after its torque changed is off by
     * up to 10 % after a 1 ms linearly implicit step (the friction's tanh bends within the
     * step), a real error that either would hide (docs/architecture.md, Coupling). */
    double error_norm(const Tableau &m, const VectorXd &q_, const VectorXd &qd_, double tol)
    {
        combine(m.e, 4, w_q, w_v);
        double sum = 0.0;
        for (Eigen::Index i = 0; i < n; i++) {
            const double eq = w_q[i] / (tol * (1.0 + std::abs(q_[i])));
            const double ev = w_v[i] / (tol * (1.0 + std::abs(qd_[i])));
            sum += eq * eq + ev * ev;
        }
        return std::sqrt(sum / (2.0 * n));
    }

    /* [0, h] in RODAS3 sub-steps under error control (the friction law's switches), to
     * tolerance * h per sub-step: error per unit of the communication step, so that the
     * co-simulation's error shrinks with its steps. The next sub-step is sized as if the
     * error were first order in it (0.9 / err, within [0.2, 4]): where the sub-steps are
     * controlled at all - a creeping or sticking joint - the estimate falls about linearly
     * with the sub-step, not as the third order of the smooth case (docs/architecture.md,
     * Coupling). A sub-step rejected a second time in a row shrinks by 10: its error did not
     * fall with the step even so (the fast relaxation of a sticking joint, resolved only by
     * steps near its microseconds). */
    int adaptive(double h)
    {
        double done = 0.0;
        double dt = dt_proposal > 0.0 ? std::min(dt_proposal, h) : h;
        int rejections = 0;
        while (done < h) {
            const bool last = dt >= h - done;
            const double this_dt = last ? h - done : dt;
            if (rejections == 0) {  // after a rejection a0, A_q, A_v are those of this start
                q_save = q_new;
                qd_save = qd_new;
                derivatives(q_new, qd_new);
                if (done == 0.0 && has_wrench) jtf_start = jtf;
            }
            if (!rosenbrock(RODAS3_TABLEAU, q_new, qd_new, this_dt)) return MECH_SINGULAR;
            const double err = error_norm(RODAS3_TABLEAU, q_save, qd_save, tolerance * h);
            substep_count++;
            if (!std::isfinite(err)) return MECH_NONFINITE;
            const double factor = std::min(4.0, std::max(0.2, 0.9 / std::max(err, 1e-12)));
            if (err > 1.0) {  // rejected: back to the sub-step's start, smaller
                q_new = q_save;
                qd_new = qd_save;
                rejections++;
                dt = this_dt * (rejections >= 2 ? 0.1 : factor);
                if (dt < 1e-12 * h) return MECH_STEP_UNDERFLOW;
                continue;
            }
            rejections = 0;
            done = last ? h : done + this_dt;
            if (!last || this_dt == dt) dt = this_dt * factor;
        }
        dt_proposal = dt;
        return MECH_OK;
    }

    int step(double h)
    {
        read_interface();
        q_new = q;
        qd_new = qd;
        if (law.any && solver == ROS34PW2 && tolerance > 0.0) {
            const int status = adaptive(h);
            if (status != MECH_OK) return status;
            return finish(h);
        }
        const double dt = h / substeps;
        for (int s = 0; s < substeps; s++) {
            derivatives(q_new, qd_new);
            if (s == 0 && has_wrench) jtf_start = jtf;
            bool ok = solver == ROS34PW2 ? rosenbrock(ROS34PW2_TABLEAU, q_new, qd_new, dt)
                      : solver == ROS2   ? ros2(q_new, qd_new, dt)
                                         : linear_implicit_euler(q_new, qd_new, dt);
            if (!ok) return MECH_SINGULAR;
        }
        return finish(h);
    }

    /* the end of a step: work, state and its outputs (publish_derived() writes the rest) */
    int finish(double h)
    {
        if (!std::isfinite(q_new.sum() + qd_new.sum())) return MECH_NONFINITE;
        // work of the interface torque and of the wrench, trapezoidal over the step
        const Eigen::Map<VectorXd> tau_j = var(OFF_TAU_J, n);
        torque(q_new, qd_new, tau);
        w_joint += 0.5 * h * (tau_j.dot(qd) + tau.dot(qd_new));
        if (has_wrench) {
            generalized_wrench(q_new);  // jtf = J(q_new)^T f_ext
            w_ext += 0.5 * h * (jtf_start.dot(qd) + jtf.dot(qd_new));
        }
        q = q_new;
        qd = qd_new;
        publish_state();
        return MECH_OK;
    }
};

void set_error(char *error, int size, const std::string &text)
{
    if (error && size > 0) {
        std::strncpy(error, text.c_str(), static_cast<std::size_t>(size) - 1);
        error[size - 1] = '\0';
    }
}

}  // namespace

MECH_API int mech_abi_version(void) { return ABI_VERSION; }

MECH_API int mech_n_offsets(void) { return N_OFFSETS; }

/* A kernel for the model in `arrays` (fmu_sources/pinocchio_common/model_arrays.py) with the
 * flange frame on joint `flange_joint` at `flange_placement` (rotation row-major 9,
 * translation 3). NULL with a message in `error` on bad input. */
MECH_API void *mech_create(const double *arrays, int size, int flange_joint,
                           const double *flange_placement, char *error, int error_size)
{
    try {
        pinocchio::Model model = pinocchio_common::model_from_arrays(arrays, (std::size_t)size);
        if (flange_joint < 1 || flange_joint >= model.njoints)
            throw std::invalid_argument("flange joint " + std::to_string(flange_joint)
                                        + ": expected 1.." + std::to_string(model.njoints - 1));
        const pinocchio::SE3 placement(pinocchio_common::matrix3_row_major(flange_placement),
                                       Eigen::Vector3d(flange_placement[9], flange_placement[10],
                                                       flange_placement[11]));
        auto *m = new Mechanics(std::move(model));
        m->flange_joint = (pinocchio::JointIndex)flange_joint;
        m->flange_placement = placement;
        m->allocate();
        return m;
    } catch (const std::exception &exc) {
        set_error(error, error_size, exc.what());
        return nullptr;
    }
}

MECH_API void mech_destroy(void *handle) { delete static_cast<Mechanics *>(handle); }

/* Bind the slave's Real array (it must outlive the kernel) and the variables' offsets in it
 * (N_OFFSETS of them, in the order of the Offset enum). */
MECH_API void mech_bind(void *handle, double *reals, const int *offsets, int solver,
                        int substeps)
{
    auto *m = static_cast<Mechanics *>(handle);
    m->reals = reals;
    std::memcpy(m->off, offsets, sizeof m->off);
    m->solver = solver;
    m->substeps = substeps;
}

/* The sub-steps tried under error control since the start (accepted and rejected). */
MECH_API long mech_substep_count(void *handle)
{
    return static_cast<Mechanics *>(handle)->substep_count;
}

/* The tolerance of the adaptive sub-steps taken when a friction law is handed over, per second
 * of communication step (times the step h: the RMS of the local error estimate per sub-step,
 * rad and rad/s relative to 1 + |x|); 0: fixed sub-steps as without a law. */
MECH_API void mech_set_tolerance(void *handle, double tolerance)
{
    static_cast<Mechanics *>(handle)->tolerance = tolerance;
}

/* Set the state (q0, qd0), zero the work and write the outputs at t_start. */
MECH_API int mech_start(void *handle, const double *q0, const double *qd0)
{
    return static_cast<Mechanics *>(handle)->start(q0, qd0);
}

/* One communication step of h seconds and all its outputs; MECH_OK or an error status (state
 * left as it was). */
MECH_API int mech_step(void *handle, double h)
{
    auto *m = static_cast<Mechanics *>(handle);
    const int status = m->step(h);
    if (status == MECH_OK) m->publish_derived();
    return status;
}

/* The step as the Python units' front end calls a compiled step (fmu_sources/shim: the step
 * from t, which the mechanics does not need, over h; no Python, no GIL). It writes q, qd and
 * the work; the other outputs when the front end asks for them (mech_outputs): a master that
 * reads none of them does not pay for them. */
MECH_API int mech_do_step(void *handle, double t, double h)
{
    (void)t;
    return static_cast<Mechanics *>(handle)->step(h);
}

/* The outputs mech_do_step leaves out (qdd, poses, flange pose, energies), at the state of the
 * last step with its inputs; 0 (it cannot fail on the finite state a step leaves). */
MECH_API int mech_outputs(void *handle)
{
    static_cast<Mechanics *>(handle)->publish_derived();
    return 0;
}
