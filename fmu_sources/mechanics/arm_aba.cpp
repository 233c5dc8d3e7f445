/* Pinocchio's ABA on the arm: see arm.hpp. */
#include <pinocchio/algorithm/aba.hpp>

#include "arm_impl.hpp"

namespace mechanics {

const VectorXd &arm_aba(Arm &arm, const VectorXd &q, const VectorXd &qd, const VectorXd &tau)
{
    // the WORLD convention (as cosim.mechanics): ~15 % faster than LOCAL here; the two
    // round differently (without armature M(q) is ill-conditioned enough that it shows in
    // qdd at 1e-10), so both paths use the same one
    return pinocchio::aba(arm.model, arm.data, q, qd, tau, pinocchio::Convention::WORLD);
}

}  // namespace mechanics
