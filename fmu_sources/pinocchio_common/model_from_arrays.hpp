/*
 * A Pinocchio model of a serial chain of revolute-Z joints rebuilt in C++ from flat arrays, so
 * a compiled kernel uses exactly the model that cosim.robot.pinocchio_model builds in Python
 * (DH placements, link inertias with the payload merged, armature J_m n^2, gravity).
 *
 * The flat array is written by fmu_sources/pinocchio_common/model_arrays.py (model_arrays):
 *
 *   [0]      number of joints nj (without the universe)
 *   [1..3]   gravity, linear part (m/s^2, base axes)
 *   then for each joint j = 1..nj, MODEL_ARRAYS_PER_JOINT doubles:
 *     parent joint index (0: universe)
 *     joint placement in the parent frame: rotation (9, row-major), translation (3, m)
 *     body inertia: mass (kg), centre of mass (3, m, joint frame),
 *                   rotational inertia about the centre of mass (9, row-major, kg*m^2)
 *     armature (kg*m^2, joint side)
 *
 * The inertias are assigned as they are (not re-summed by appendBodyToJoint), so M(q) agrees
 * with the Python model's to rounding. Frames are not rebuilt: a kernel that needs one adds it.
 */
#ifndef PINOCCHIO_COMMON_MODEL_FROM_ARRAYS_HPP
#define PINOCCHIO_COMMON_MODEL_FROM_ARRAYS_HPP

#include <cstddef>
#include <stdexcept>
#include <string>

#include <pinocchio/multibody.hpp>

namespace pinocchio_common {

constexpr std::size_t MODEL_ARRAYS_HEADER = 4;
constexpr std::size_t MODEL_ARRAYS_PER_JOINT = 1 + 9 + 3 + 1 + 3 + 9 + 1;

/* Length of the flat array of a chain of nj joints. */
inline std::size_t model_arrays_size(std::size_t nj)
{
    return MODEL_ARRAYS_HEADER + nj * MODEL_ARRAYS_PER_JOINT;
}

inline Eigen::Matrix3d matrix3_row_major(const double *a)
{
    Eigen::Matrix3d m;
    m << a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8];
    return m;
}

/* The model described by `arrays` (length `size`); throws std::invalid_argument naming the
 * first inconsistency (length, joint count, parent index, mass, armature). */
inline pinocchio::Model model_from_arrays(const double *arrays, std::size_t size)
{
    if (size < MODEL_ARRAYS_HEADER)
        throw std::invalid_argument("model arrays: " + std::to_string(size)
                                    + " doubles, expected at least a header of "
                                    + std::to_string(MODEL_ARRAYS_HEADER));
    const double nj_value = arrays[0];
    const bool whole = nj_value >= 1.0 && nj_value < 1e6 && nj_value == static_cast<double>(
                           static_cast<std::size_t>(nj_value));
    const std::size_t nj = whole ? static_cast<std::size_t>(nj_value) : 0;
    if (!whole)
        throw std::invalid_argument("model arrays: header says " + std::to_string(nj_value)
                                    + " joints; expected a whole number >= 1");
    if (size != model_arrays_size(nj))
        throw std::invalid_argument("model arrays: " + std::to_string(nj) + " joints in "
                                    + std::to_string(size) + " doubles; expected "
                                    + std::to_string(MODEL_ARRAYS_HEADER) + " + "
                                    + std::to_string(nj) + " * "
                                    + std::to_string(MODEL_ARRAYS_PER_JOINT) + " = "
                                    + std::to_string(model_arrays_size(nj)));
    pinocchio::Model model;
    Eigen::VectorXd armature(nj);
    for (std::size_t j = 0; j < nj; j++) {
        const double *a = arrays + MODEL_ARRAYS_HEADER + j * MODEL_ARRAYS_PER_JOINT;
        const double parent = a[0];
        if (!(parent >= 0.0) || parent > static_cast<double>(j)
            || parent != static_cast<double>(static_cast<std::size_t>(parent)))
            throw std::invalid_argument("model arrays: joint " + std::to_string(j + 1)
                                        + " has parent " + std::to_string(parent)
                                        + "; expected a joint index in 0.." + std::to_string(j));
        if (!(a[13] >= 0.0) || !(a[26] >= 0.0))
            throw std::invalid_argument("model arrays: joint " + std::to_string(j + 1)
                                        + ": mass and armature must be >= 0");
        const pinocchio::SE3 placement(matrix3_row_major(a + 1), Eigen::Vector3d(a[10], a[11], a[12]));
        const pinocchio::JointIndex id = model.addJoint(
            static_cast<pinocchio::JointIndex>(parent), pinocchio::JointModelRZ(), placement,
            "joint" + std::to_string(j + 1));
        model.inertias[id] = pinocchio::Inertia(a[13], Eigen::Vector3d(a[14], a[15], a[16]),
                                                pinocchio::Symmetric3(matrix3_row_major(a + 17)));
        armature[static_cast<Eigen::Index>(j)] = a[26];
    }
    model.armature = armature;
    model.gravity = pinocchio::Motion(Eigen::Vector3d(arrays[1], arrays[2], arrays[3]),
                                      Eigen::Vector3d::Zero());
    return model;
}

}  // namespace pinocchio_common

#endif /* PINOCCHIO_COMMON_MODEL_FROM_ARRAYS_HPP */
