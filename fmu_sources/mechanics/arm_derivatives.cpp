/* Pinocchio's analytical ABA derivatives on the arm: see arm.hpp. */
#include <pinocchio/algorithm/aba-derivatives.hpp>

#include "arm_impl.hpp"

namespace mechanics {

void arm_aba_derivatives(Arm &arm, const VectorXd &q, const VectorXd &qd, const VectorXd &tau,
                         AbaDerivatives &out)
{
    pinocchio::Data &data = arm.data;
    pinocchio::computeABADerivatives(arm.model, data, q, qd, tau);
    // Minv: Pinocchio 4 fills both triangles, older versions the upper one only
    data.Minv.triangularView<Eigen::StrictlyLower>() =
        data.Minv.transpose().triangularView<Eigen::StrictlyLower>();
    out.ddq = data.ddq;
    out.ddq_dq = data.ddq_dq;
    out.ddq_dv = data.ddq_dv;
    out.Minv = data.Minv;
}

}  // namespace mechanics
