/* Pinocchio's ABA on the arm, and M(q)^-1 x from the factors it leaves: see arm.hpp. */
#include <pinocchio/algorithm/aba.hpp>

#include "arm_impl.hpp"

namespace mechanics {

namespace {

/* a one-axis joint's U D^-1 and D^-1 from its own data type (the generic JointData's
 * accessors return copies on the heap) */
struct FactorsOf : boost::static_visitor<void> {
    double *u_dinv;  // 6
    double *d_inv;

    FactorsOf(double *u_dinv_, double *d_inv_) : u_dinv(u_dinv_), d_inv(d_inv_) {}
    template <typename JointData> void operator()(const JointData &joint) const
    {
        const pinocchio::JointDataBase<JointData> &base = joint;
        Eigen::Map<Eigen::Matrix<double, 6, 1>> out(u_dinv);
        out = base.UDinv().col(0);
        *d_inv = base.Dinv()(0, 0);
    }
};

}  // namespace

const VectorXd &arm_aba(Arm &arm, const VectorXd &q, const VectorXd &qd, const VectorXd &tau)
{
    // the WORLD convention (as cosim.mechanics): ~15 % faster than LOCAL here; the two
    // round differently (without armature M(q) is ill-conditioned enough that it shows in
    // qdd at 1e-10), so both paths use the same one
    return pinocchio::aba(arm.model, arm.data, q, qd, tau, pinocchio::Convention::WORLD);
}

const VectorXd &arm_aba_keeping_factors(Arm &arm, const VectorXd &q, const VectorXd &qd,
                                        const VectorXd &tau)
{
    const VectorXd &qdd = arm_aba(arm, q, qd, tau);
    // the backward pass left each joint's U D^-1 and D^-1 (of the articulated-body inertia
    // in world axes, armature included) and its axis in data.J
    for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)arm.model.njoints; i++) {
        const int k = arm.model.joints[i].idx_v();
        arm.axis.col(k) = arm.data.J.col(k);
        const FactorsOf factors(arm.u_dinv.col(k).data(), &arm.d_inv[k]);
        boost::apply_visitor(factors, arm.data.joints[i].toVariant());
    }
    return qdd;
}

void arm_minv_times(Arm &arm, const VectorXd &x, VectorXd &out)
{
    // the ABA with x for the torque, no velocity and no gravity: qdd = M(q)^-1 x exactly, as
    // the ABA is linear in the torque and its factors depend on q alone. Backward, the
    // joint's force u = x - S^T f and the parent feels f + U D^-1 u; forward,
    // qdd = D^-1 u - (U D^-1)^T a_parent, a = a_parent + S qdd
    const pinocchio::Model &model = arm.model;
    const auto last = (pinocchio::JointIndex)model.njoints - 1;
    arm.force.setZero();
    for (pinocchio::JointIndex i = last; i > 0; i--) {
        const int k = model.joints[i].idx_v();
        arm.u[k] = x[k] - arm.axis.col(k).dot(arm.force.col(i));
        const pinocchio::JointIndex parent = model.parents[i];
        if (parent > 0) arm.force.col(parent) += arm.force.col(i) + arm.u_dinv.col(k) * arm.u[k];
    }
    arm.accel.col(0).setZero();
    for (pinocchio::JointIndex i = 1; i <= last; i++) {
        const int k = model.joints[i].idx_v();
        const pinocchio::JointIndex parent = model.parents[i];
        out[k] = arm.d_inv[k] * arm.u[k] - arm.u_dinv.col(k).dot(arm.accel.col(parent));
        arm.accel.col(i) = arm.accel.col(parent) + arm.axis.col(k) * out[k];
    }
}

}  // namespace mechanics
