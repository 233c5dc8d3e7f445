/*
 * The arm's Pinocchio model from the robot parameters of a unit (fmu_sources/robot_parameters.py:
 * DH table, gravity, link and payload inertias, gear ratios and rotor inertias), built the way
 * cosim.robot.pinocchio_model builds it in Python (the same placements, the same
 * appendBodyToJoint, the armature J_m n^2 of Eq. 28), so that both give the same bits.
 *
 * A unit includes it after its generated variable header and names its parameters' value
 * references with ROBOT_OFFSETS(prefix): ROBOT_OFFSETS() for the mechanics' parameters,
 * ROBOT_OFFSETS(model_) for the controller's model.
 */
#ifndef NATIVE_ROBOT_MODEL_HPP
#define NATIVE_ROBOT_MODEL_HPP

#include <cmath>
#include <string>

#include <Eigen/Eigenvalues>
#include <pinocchio/multibody.hpp>

namespace robot_model {

constexpr int N = 6;

/* Where each parameter array starts in the unit's Real values (value references). */
struct Offsets {
    int dh_alpha, dh_a, dh_d, dh_theta_offset, gravity;
    int link_mass[N], link_com[N], link_inertia[N];
    int payload_mass, payload_com, payload_inertia;
    int n, J_m;
};

#define ROBOT_OFFSETS(P)                                                                           \
    robot_model::Offsets                                                                           \
    {                                                                                              \
        VR_##P##dh_alpha_1, VR_##P##dh_a_1, VR_##P##dh_d_1, VR_##P##dh_theta_offset_1,             \
            VR_##P##gravity_1, {VR_##P##link1_mass, VR_##P##link2_mass, VR_##P##link3_mass,        \
                                VR_##P##link4_mass, VR_##P##link5_mass, VR_##P##link6_mass},       \
            {VR_##P##link1_com_1, VR_##P##link2_com_1, VR_##P##link3_com_1,                        \
             VR_##P##link4_com_1, VR_##P##link5_com_1, VR_##P##link6_com_1},                       \
            {VR_##P##link1_inertia_1, VR_##P##link2_inertia_1, VR_##P##link3_inertia_1,            \
             VR_##P##link4_inertia_1, VR_##P##link5_inertia_1, VR_##P##link6_inertia_1},           \
            VR_##P##payload_mass, VR_##P##payload_com_1, VR_##P##payload_inertia_1, VR_##P##n_1,   \
            VR_##P##J_m_1                                                                          \
    }

/* The 3x3 tensor of the six parameters xx, yy, zz, xy, xz, yz. */
inline Eigen::Matrix3d inertia_tensor(const double *e)
{
    Eigen::Matrix3d I;
    I << e[0], e[3], e[4], e[3], e[1], e[5], e[4], e[5], e[2];
    return I;
}

/* Why a body's inertia cannot be a real body's ("" when it can): a mass > 0 and a positive
 * definite tensor whose principal moments satisfy the triangle inequality I1 + I2 >= I3
 * (cosim/robot.py, the robot file's check); when `may_be_empty` (the payload) also a zero
 * tensor with a mass >= 0: none, or a point mass. */
inline std::string body_problem(double mass, const double *inertia, bool may_be_empty)
{
    const Eigen::Matrix3d I = inertia_tensor(inertia);
    if (may_be_empty && I.isZero(0.0)) return mass >= 0.0 ? "" : "mass must be >= 0 kg";
    if (!(mass > 0.0)) return "mass must be > 0 kg";
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
    eig.computeDirect(I, Eigen::EigenvaluesOnly);
    const Eigen::Vector3d m = eig.eigenvalues();  // ascending
    if (!(m[0] > 0.0)) return "inertia is not positive definite";
    if (m[0] + m[1] < m[2] - 1e-12 * m[2]) return "inertia breaks the triangle inequality";
    return "";
}

/* The first problem of the parameters ("" when none), naming the parameter. */
inline std::string problem(const double *r, const Offsets &o, const char *prefix)
{
    for (int k = 0; k < N; k++) {
        const std::string why = body_problem(r[o.link_mass[k]], r + o.link_inertia[k], false);
        if (!why.empty()) return std::string(prefix) + "link" + std::to_string(k + 1) + ": " + why;
    }
    const std::string why = body_problem(r[o.payload_mass], r + o.payload_inertia, true);
    return why.empty() ? why : std::string(prefix) + "payload: " + why;
}

/* Joint i's placement in its parent's frame at q_i = 0: Rx(alpha) Rz(theta_offset), with the
 * translation (a, -sin(alpha) d, cos(alpha) d) (cosim.robot.dh_placement, Eq. 1). */
inline pinocchio::SE3 dh_placement(double alpha, double a, double d, double theta_offset)
{
    const double ca = std::cos(alpha), sa = std::sin(alpha);
    const double ct = std::cos(theta_offset), st = std::sin(theta_offset);
    Eigen::Matrix3d rot_x, rot_z;
    rot_x << 1, 0, 0, 0, ca, -sa, 0, sa, ca;
    rot_z << ct, -st, 0, st, ct, 0, 0, 0, 1;
    return pinocchio::SE3(rot_x * rot_z, Eigen::Vector3d(a, -sa * d, ca * d));
}

/* The model (check problem() first): six revolute-z joints, link k's inertia on joint k, the
 * payload added to link 6, the armature J_m n^2 when `armature`; the frame "flange" is DH
 * frame 6 (joint 6, identity). */
inline pinocchio::Model model(const double *r, const Offsets &o, bool armature)
{
    pinocchio::Model m;
    pinocchio::JointIndex parent = 0;
    for (int i = 0; i < N; i++) {
        const pinocchio::SE3 placement =
            dh_placement(r[o.dh_alpha + i], r[o.dh_a + i], r[o.dh_d + i], r[o.dh_theta_offset + i]);
        const pinocchio::JointIndex joint = m.addJoint(parent, pinocchio::JointModelRZ(), placement,
                                                       "joint" + std::to_string(i + 1));
        const double *com = r + o.link_com[i];
        pinocchio::Inertia inertia(r[o.link_mass[i]], Eigen::Vector3d(com[0], com[1], com[2]),
                                   inertia_tensor(r + o.link_inertia[i]));
        if (i == N - 1 && r[o.payload_mass] > 0.0) {
            const double *p = r + o.payload_com;
            inertia =
                inertia + pinocchio::Inertia(r[o.payload_mass], Eigen::Vector3d(p[0], p[1], p[2]),
                                             inertia_tensor(r + o.payload_inertia));
        }
        m.appendBodyToJoint(joint, inertia, pinocchio::SE3::Identity());
        parent = joint;
    }
    m.addFrame(pinocchio::Frame("flange", parent, pinocchio::SE3::Identity(), pinocchio::OP_FRAME));
    m.gravity = pinocchio::Motion(Eigen::Vector3d(r[o.gravity], r[o.gravity + 1], r[o.gravity + 2]),
                                  Eigen::Vector3d::Zero());
    if (armature)
        for (int i = 0; i < N; i++) m.armature[i] = r[o.J_m + i] * (r[o.n + i] * r[o.n + i]);
    return m;
}

}  // namespace robot_model

#endif /* NATIVE_ROBOT_MODEL_HPP */
