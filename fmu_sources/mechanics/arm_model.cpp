/* The arm's model from the robot parameters (native/robot_model.hpp): see arm.hpp. */
#include "arm_impl.hpp"

#include "mechanics_vars.h"
#include "../native/robot_model.hpp"

namespace mechanics {

namespace {
const robot_model::Offsets OFFSETS = ROBOT_OFFSETS();
}

std::string arm_problem(const double *reals) { return robot_model::problem(reals, OFFSETS, ""); }

Arm *arm_create(const double *reals, bool armature)
{
    return new Arm(robot_model::model(reals, OFFSETS, armature));
}

void arm_destroy(Arm *arm) { delete arm; }

const VectorXd &arm_armature(const Arm &arm) { return arm.armature; }

}  // namespace mechanics
