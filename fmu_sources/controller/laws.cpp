/*
 * The controller's laws (cosim.control: computed_torque, id_feedforward, pd_gravity; Eq. 22,
 * cosim.trajectory.eq22_torque) on its Pinocchio model, joint side (controller.cpp divides by
 * n). The friction of the model is the drivetrain's C friction law (Eqs. 24-26), included
 * here as the one C implementation of it.
 */
#include <cmath>

#include <pinocchio/algorithm/rnea.hpp>

#include "controller.hpp"
#include "../drivetrain/drivetrain_core.c" /* friction_torque: Eqs. 24-26, as the drivetrain */

namespace controller {

namespace {

/* ControllerModel.friction_torque: the model's friction at the speeds qd, added to tau */
void add_friction(const Settings &s, const Eigen::VectorXd &qd, double *tau)
{
    for (int i = 0; i < N; i++) {
        double tau_f, slope;
        friction_torque(s.friction_model, &s.friction[i], qd[i], &tau_f, &slope);
        tau[i] += tau_f;
    }
}

void copy_to(const Eigen::VectorXd &from, double *to)
{
    for (int i = 0; i < N; i++) to[i] = from[i];
}

}  // namespace

void joint_torque(Model &m, const double *kp, const double *kd, double t, const double *q,
                  const double *qd, const Reference &ref, double *tau)
{
    const Settings &s = m.settings;
    for (int i = 0; i < N; i++) {
        m.q[i] = q[i];
        m.qd[i] = qd[i];
        m.q_d[i] = ref.q[i];
        m.qd_d[i] = ref.qd[i];
        m.qdd_d[i] = ref.qdd[i];
    }
    switch (s.mode) {
    case OPEN_LOOP_TORQUE: /* Eq. 22 */
        for (int i = 0; i < N; i++) tau[i] = s.tau_amplitude * std::sin(TWO_PI * t / s.tau_period);
        return;
    case ID_FEEDFORWARD: /* Section 3.4: M(q_d) qdd_d + c(q_d, qd_d) + g(q_d) [+ T_f(qd_d)] */
        copy_to(pinocchio::rnea(m.model, m.data, m.q_d, m.qd_d, m.qdd_d), tau);
        if (s.friction_ff != FF_NONE) add_friction(s, m.qd_d, tau);
        return;
    case PD_GRAVITY: {
        const Eigen::VectorXd &g = pinocchio::computeGeneralizedGravity(m.model, m.data, m.q);
        for (int i = 0; i < N; i++)
            tau[i] = kp[i] * (ref.q[i] - q[i]) + kd[i] * (ref.qd[i] - qd[i]) + g[i];
        return;
    }
    default: /* Eq. 34: M(q) [qdd_d + Kp (q_d - q) + Kd (qd_d - qd)] + f(q, qd), Eq. 32 */
        for (int i = 0; i < N; i++)
            m.v[i] = ref.qdd[i] + kp[i] * (ref.q[i] - q[i]) + kd[i] * (ref.qd[i] - qd[i]);
        /* M(q) v + c(q, qd) + g(q) is the inverse dynamics at acceleration v (Eq. 5, armature
         * included in both): one RNEA pass instead of CRBA + nonLinearEffects, the same torque
         * to rounding (cosim.control.computed_torque forms M v + b; the tests compare) */
        copy_to(pinocchio::rnea(m.model, m.data, m.q, m.qd, m.v), tau);
        if (s.friction_ff == FF_MEASURED)
            add_friction(s, m.qd, tau);
        else if (s.friction_ff == FF_REFERENCE)
            add_friction(s, m.qd_d, tau);
        return;
    }
}

}  // namespace controller
