/* The arm's kinematics: the flange wrench's joint torques, the poses, the energies (see
 * arm.hpp). */
#include <pinocchio/algorithm/energy.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

#include "arm_impl.hpp"

namespace mechanics {

void arm_wrench_torque(Arm &arm, const VectorXd &q, const Vector6d &f_ext, VectorXd &jtf)
{
    // = pinocchio::computeFrameJacobian(..., LOCAL_WORLD_ALIGNED) at the flange
    pinocchio::Data::Matrix6x &J_flange = arm.J_flange;
    J_flange.setZero();
    pinocchio::computeJointJacobians(arm.model, arm.data, q);
    pinocchio::getFrameJacobian(arm.model, arm.data, arm.flange_joint, arm.flange_placement,
                                pinocchio::LOCAL_WORLD_ALIGNED, J_flange);
    jtf.noalias() = J_flange.transpose() * f_ext;
}

void arm_poses_and_energies(Arm &arm, ArmPoses &out)
{
    // the last arm_aba (WORLD convention) or arm_aba_derivatives left each joint evaluated
    // at its (q, qd) and the placements liMi and oMi; the bodies' velocities in their own axes follow as
    // forwardKinematics computes them, without evaluating the joints a second time
    const pinocchio::Model &model = arm.model;
    pinocchio::Data &data = arm.data;
    for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)model.njoints; i++) {
        const pinocchio::JointIndex parent = model.parents[i];
        data.v[i] = data.joints[i].v();
        if (parent > 0) data.v[i] += data.liMi[i].actInv(data.v[parent]);
    }
    double *pose = out.poses;
    for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)model.njoints; i++, pose += 7) {
        Eigen::Map<Eigen::Vector3d> position(pose);
        Eigen::Map<Eigen::Quaterniond> orientation(pose + 3);  // x y z w
        position = data.oMi[i].translation();
        orientation = data.oMi[i].rotation();
    }
    const pinocchio::SE3 flange_pose = data.oMi[arm.flange_joint] * arm.flange_placement;
    Eigen::Map<Eigen::Vector3d>(out.flange_position) = flange_pose.translation();
    out.flange_rotation = flange_pose.rotation();
    pinocchio::computeMechanicalEnergy(model, data);  // kinetic includes the armature
    out.kinetic_energy = data.kinetic_energy;
    out.potential_energy = data.potential_energy;
}

}  // namespace mechanics
