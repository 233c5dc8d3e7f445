/*
 * The arm's Pinocchio model behind a small interface of Eigen types (arm_*.cpp), so that the
 * mechanics' step (mechanics.cpp) and its FMI glue (mechanics_fmi.cpp) compile without
 * Pinocchio's headers, and each Pinocchio algorithm - header-only, instantiated in this
 * unit's binary - compiles in a file of its own, in parallel.
 */
#ifndef MECHANICS_ARM_HPP
#define MECHANICS_ARM_HPP

#include <string>

#include <Eigen/Core>

namespace mechanics {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using Vector6d = Eigen::Matrix<double, 6, 1>;

/* The model and its workspace (arm_impl.hpp). */
struct Arm;

/* arm_model.cpp: the first problem of the robot parameters in `reals` (the unit's Real
 * values by value reference; "" when none), naming the parameter */
std::string arm_problem(const double *reals);
/* the arm of the robot parameters (check arm_problem first), the rotor armature J_m n^2 when
 * `armature` */
Arm *arm_create(const double *reals, bool armature);
void arm_destroy(Arm *arm);
/* the joints' armature (kg m^2, 0 without) */
const VectorXd &arm_armature(const Arm &arm);

/* arm_aba.cpp: qdd of M(q) qdd = tau - c(q, qd) - g(q) (Pinocchio's ABA, WORLD convention) */
const VectorXd &arm_aba(Arm &arm, const VectorXd &q, const VectorXd &qd, const VectorXd &tau);
/* the same qdd, keeping the articulated-body factors of M(q) for arm_minv_times (until the
 * next call of this function: no other call overwrites them) */
const VectorXd &arm_aba_keeping_factors(Arm &arm, const VectorXd &q, const VectorXd &qd,
                                        const VectorXd &tau);
/* out = M(q)^-1 x at the q of the last arm_aba_keeping_factors, from its factors (the ABA's
 * second and third passes with x for the torque, no velocity, no gravity) */
void arm_minv_times(Arm &arm, const VectorXd &x, VectorXd &out);

/* arm_derivatives.cpp: qdd and its derivatives d qdd/dq, d qdd/dqd and M(q)^-1 (both
 * triangles), Pinocchio's analytical ABA derivatives */
struct AbaDerivatives {
    VectorXd ddq;
    MatrixXd ddq_dq, ddq_dv, Minv;
};
void arm_aba_derivatives(Arm &arm, const VectorXd &q, const VectorXd &qd, const VectorXd &tau,
                         AbaDerivatives &out);

/* arm_kinematics.cpp: J(q)^T f_ext, the joint torques of a flange wrench [force; moment] in
 * base axes */
void arm_wrench_torque(Arm &arm, const VectorXd &q, const Vector6d &f_ext, VectorXd &jtf);

/* the outputs of the state of the last arm_aba or arm_aba_derivatives call: the DH frames' poses (poses[7 k..]: position, quaternion x y z w,
 * k = 0..5), the flange's position and rotation, the kinetic energy (rotors included) and
 * the potential energy */
struct ArmPoses {
    double *poses;
    double *flange_position;
    Eigen::Matrix3d flange_rotation;
    double kinetic_energy, potential_energy;
};
void arm_poses_and_energies(Arm &arm, ArmPoses &out);

}  // namespace mechanics

#endif /* MECHANICS_ARM_HPP */
