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

    explicit Arm(const pinocchio::Model &m)
        : model(m), data(model), flange_joint(model.frames[model.getFrameId("flange")].parentJoint),
          flange_placement(model.frames[model.getFrameId("flange")].placement),
          armature(model.armature), J_flange(pinocchio::Data::Matrix6x::Zero(6, model.nv))
    {
    }
};

}  // namespace mechanics

#endif /* MECHANICS_ARM_IMPL_HPP */
