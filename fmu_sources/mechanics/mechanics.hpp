/*
 * The mechanics unit's step (mechanics.cpp) as its FMI glue (mechanics_fmi.cpp) calls it.
 *
 * Everything a step needs to go on from is plain memory (StepData, in the instance's state
 * block, and q, qd, the work among the Real values), so fmi2Get/SetFMUstate copy it; the
 * Stepper - the arm's Pinocchio model and the workspaces - is made from the parameters and
 * holds nothing that a restored state would have to bring back.
 */
#ifndef MECHANICS_MECHANICS_HPP
#define MECHANICS_MECHANICS_HPP

#include <memory>
#include <string>
#include <vector>

#include "arm.hpp"
#include "../drivetrain/drivetrain_core.h"

namespace mechanics {

constexpr int N = 6;
/* the error control's bounds (cosim/mechanics.py MIN_SUBSTEP, MAX_ADAPTIVE_SUBSTEPS): a
 * sub-step below MIN_SUBSTEP of the communication step, or more than MAX_ADAPTIVE_SUBSTEPS
 * sub-steps tried in one, fail the step */
constexpr double MIN_SUBSTEP = 1e-12;
constexpr int MAX_ADAPTIVE_SUBSTEPS = 10000;
/* the error control's sub-steps reuse the arm's part of the Jacobian (d qdd/dq, d qdd/dqd,
 * M^-1) over at most JACOBIAN_MAX_AGE accepted sub-steps (cosim/mechanics.py) */
constexpr int JACOBIAN_MAX_AGE = 8;

enum Solver { ROS34PW2 = 1, ROS2 = 2, LINEAR_IMPLICIT_EULER = 3 };  // the Enumeration's values
enum Status { OK = 0, SINGULAR, NONFINITE, STEP_UNDERFLOW, TOO_MANY_SUBSTEPS };

/* The unit's own data (plain memory: the instance's state block). */
struct StepData {
    int solver;  // Solver
    int substeps;
    double tolerance;  // of the adaptive sub-steps, per second of communication step
    // the interface of the last step: tau(q, qd) = tau_0 + K q + D qd (- T_f(qd) with a law)
    double tau_0[N], K[N], D[N], f_ext[6];
    double T_brk[N], w_brk[N], T_C[N], f_v[N];
    double w_joint, w_ext;  // work of tau_j and of f_ext since the start, J
    double dt_proposal;     // the error control's next sub-step (0: the whole step), s
    long substep_count;     // sub-steps tried under error control since the start
    // the arm's part of the Jacobian kept for the error control's sub-steps (column-major
    // N x N: d qdd/dq, d qdd/dqd, M^-1 without the interface's slopes) and its age in
    // accepted sub-steps (-1: none kept)
    double kept_ddq_dq[N * N], kept_ddq_dv[N * N], kept_minv[N * N];
    int kept_age;
    // the end of the last step, evaluated there once with that step's interface
    // (Stepper::evaluate_end): the torque tau + J^T f_ext, qdd (the step's output) and what
    // the next step starts from, end_kind: one ABA, whose factors give M^-1 x, or the ABA
    // derivatives, kept above with age 0 (qdd not yet evaluated while END_DEFERRED)
    double end_tau[N], end_ddq[N];
    int end_kind;  // EndKind
};

/* what the end evaluation left: nothing yet; one ABA (its factors in the arm); the ABA
 * derivatives (kept); an ABA deferred until an output is read, for a next start that
 * evaluates its own derivatives */
enum EndKind { END_NONE = 0, END_ABA, END_DERIVATIVES, END_DEFERRED };

/* The drivetrain's joint friction law T_f(w) (Eqs. 24-26, drivetrain_core.c's
 * friction_torque; Coulomb + viscous is the case T_brk = T_C): value and slope per joint. */
struct FrictionLaw {
    VectorXd T_brk, w_brk, T_C, f_v;
    bool any = false;  // some joint has a law (friction_w_brk > 0)

    void resize(Eigen::Index n) { T_brk = w_brk = T_C = f_v = VectorXd::Zero(n); }
    void eval(const VectorXd &w, VectorXd &tau, VectorXd &slope) const;
};

/* the step's own algebra in fixed sizes (N joints: no loops over run-time sizes); what goes
 * to the arm (arm.hpp) stays VectorXd */
using VectorN = Eigen::Matrix<double, N, 1>;
using MatrixN = Eigen::Matrix<double, N, N>;

/* LU factorisation with partial (row) pivoting of a small dense matrix, as LAPACK's dgetrf;
 * written out because Eigen's blocked LU costs more compile time than this whole step */
struct SmallLU {
    MatrixN lu;
    Eigen::Index pivot[N];

    /* factorise a; the first zero pivot's index (a singular matrix), else -1 */
    Eigen::Index factor(const MatrixN &a);
    /* b := a^-1 b */
    void solve(VectorN &b) const;
};

struct Tableau;

class Stepper {
  public:
    Stepper(Arm *arm, const StepData &d);
    ~Stepper();
    Stepper(const Stepper &) = delete;
    Stepper &operator=(const Stepper &) = delete;

    /* the state and work at the start (q0, qd0 from the parameters), the interface read
     * there, every output written */
    void start(StepData &d, double *reals);
    /* one communication step of h seconds: the inputs in `reals` held and linearised about
     * the state there; q, qd and the work written (publish_derived() the rest). OK, or an
     * error status with `why` (the state, the data and the outputs left as they were) */
    int step(StepData &d, double *reals, double h, std::string &why);
    /* the outputs a step leaves out (qdd, the poses, the flange pose, the energies), at the
     * state in `reals`, of the end evaluation of the last step (in d; a deferred one is
     * evaluated now) */
    void publish_derived(StepData &d, double *reals);

  private:
    void load_interface(const StepData &d);
    void store_interface(StepData &d) const;
    void read_interface(const double *reals);
    void read_friction_law(const double *reals);
    using ConstVector = Eigen::Map<const VectorXd>;
    void set_friction_law(const ConstVector &T_brk, const ConstVector &w_brk,
                          const ConstVector &T_C, const ConstVector &f_v);
    void friction_at(const VectorXd &w);
    void torque(const VectorXd &q_, const VectorXd &qd_, VectorXd &out);
    void generalized_wrench(const VectorXd &q_);
    void total_torque(const VectorXd &q_, const VectorXd &qd_);
    void acceleration(const VectorXd &q_, const VectorXd &qd_);
    void derivatives(const VectorXd &q_, const VectorXd &qd_);
    void keep_arm_jacobian(StepData &d) const;
    bool fixed_substeps() const;
    void evaluate_end(StepData &d, const VectorXd &q_, const VectorXd &qd_,
                      const VectorXd &tau_total);
    void evaluate_end_again(StepData &d, const VectorXd &q_, const VectorXd &qd_);
    void start_from_end(StepData &d, const VectorXd &q_, const VectorXd &qd_);
    void jacobian_blocks(Eigen::Ref<const MatrixXd> ddq_dq, Eigen::Ref<const MatrixXd> ddq_dv,
                         Eigen::Ref<const MatrixXd> minv);
    bool start_substep(StepData &d, const VectorXd &q_, const VectorXd &qd_, bool fresh);
    Eigen::Index factor(double gh);
    template <typename Q, typename V, typename Out>
    void solve_stage(double gh, const Q &rq, const V &rv, Out &&kq, Out &&kv);
    Eigen::Index rosenbrock(const Tableau &m, VectorXd &q_, VectorXd &qd_, double dt);
    void combine(const double *c, int count, VectorN &wq, VectorN &wv);
    Eigen::Index ros2(VectorXd &q_, VectorXd &qd_, double dt);
    Eigen::Index linear_implicit_euler(VectorXd &q_, VectorXd &qd_, double dt);
    double error_norm(const Tableau &m, const VectorXd &q_, const VectorXd &qd_, double tol);
    std::string worst_component() const;
    int adaptive(StepData &d, double h, std::string &why);
    int finish(StepData &d, double *reals, double h, std::string &why);

    std::unique_ptr<Arm, void (*)(Arm *)> arm;
    Eigen::Index n;
    int solver, substeps;
    double tolerance;

    // state of the step
    VectorXd q, qd;

    // interface of the current step: tau(q, qd) = tau_0 + K q + D qd
    VectorXd tau_0, K, D;
    VectorXd q_lin, qd_lin;  // the joint state the interface was taken about
    FrictionLaw law;         // with law.any: tau(q, qd) = tau_0 + K q + D qd - T_f(qd)
    VectorXd f_law, df_law;  // T_f and T_f' at law_w (evaluated once per speed and law)
    VectorXd law_w;
    bool law_fresh = false;  // f_law, df_law hold the current law at law_w
    Vector6d f_ext = Vector6d::Zero();
    bool has_wrench = false;

    // workspaces
    AbaDerivatives aba_d;
    // the arm's workspace holds the joints, placements and velocities at (end_q, end_qd),
    // left by evaluate_end and not overwritten since (the poses and energies read them);
    // its ABA factors (arm_minv_times) are at that end
    bool workspace_at_end = false, factors_at_end = false;
    VectorXd end_q, end_qd, dtau, minv_dtau;
    VectorXd tau, jtf, a;
    VectorN a0;
    MatrixN A_q, A_v, S;
    SmallLU lu;
    Eigen::Matrix<double, N, 4> k_q, k_v;  // stage increments, one column per stage
    VectorN w_q, w_v, r_q, r_v, rhs;
    VectorXd y_q, y_v, q_new, qd_new, jtf_start, q_save, qd_save;
    Eigen::Index worst_index = 0;     // the error estimate's largest component (q then qd)
    double worst_value = 0.0;         // and its size relative to the tolerance
    Eigen::Index rejected_index = 0;  // the same of the last rejected sub-step of this step
    double rejected_value = -1.0;     // (< 0: none rejected)
};

}  // namespace mechanics

#endif /* MECHANICS_MECHANICS_HPP */
