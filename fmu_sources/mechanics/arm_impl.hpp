/*
 * What arm.hpp's Arm is: the Pinocchio model of the robot parameters and its data. Included
 * by the arm_*.cpp files only (each with the one Pinocchio algorithm it instantiates).
 */
#ifndef MECHANICS_ARM_IMPL_HPP
#define MECHANICS_ARM_IMPL_HPP

#include <pinocchio/multibody.hpp>

#include "arm.hpp"

namespace mechanics {

struct Arm {
    pinocchio::Model model;
    pinocchio::Data data;
    pinocchio::JointIndex flange_joint;  // the flange frame: its joint and placement there
    pinocchio::SE3 flange_placement;
    VectorXd armature;
    pinocchio::Data::Matrix6x J_flange;  // the flange's Jacobian (arm_wrench_torque)
    // the articulated-body factors of M(q) the last arm_aba_keeping_factors left (WORLD
    // axes, one column per joint): the joint axis S, U D^-1 and D^-1 (arm_minv_times)
    pinocchio::Data::Matrix6x axis, u_dinv;
    VectorXd d_inv;
    pinocchio::Data::Matrix6x force, accel;  // arm_minv_times' workspaces, per joint index
    VectorXd u;

    explicit Arm(const pinocchio::Model &m)
        : model(m), data(model), flange_joint(model.frames[model.getFrameId("flange")].parentJoint),
          flange_placement(model.frames[model.getFrameId("flange")].placement),
          armature(model.armature), J_flange(pinocchio::Data::Matrix6x::Zero(6, model.nv)),
          axis(pinocchio::Data::Matrix6x::Zero(6, model.nv)), u_dinv(axis),
          d_inv(VectorXd::Zero(model.nv)), force(pinocchio::Data::Matrix6x::Zero(6, model.njoints)),
          accel(force), u(VectorXd::Zero(model.nv))
    {
    }
};

}  // namespace mechanics

#endif /* MECHANICS_ARM_IMPL_HPP */
