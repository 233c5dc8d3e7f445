/*
 * Gear and joint friction, one joint at a time: see drivetrain_core.h. Each function ports the
 * Python function it is named after (cosim/friction.py, cosim/drivetrain.py), keeping its order
 * of operations so the two agree to rounding.
 */
#include <math.h>
#include <string.h>

#include "drivetrain_core.h"

#define E_NUMBER 2.718281828459045 /* numpy.e */

const char *const FRICTION_MODEL_NAMES[FRICTION_N] = {"none", "coulomb_viscous", "stribeck"};

int friction_model_index(const char *name)
{
    for (int i = 0; i < FRICTION_N; i++)
        if (strcmp(name, FRICTION_MODEL_NAMES[i]) == 0) return i;
    return -1;
}

/* cosim.friction.coulomb_viscous with w_coul given: Eq. 24, sign smoothed by tanh */
static void coulomb_viscous(double qd, double T_C, double f_v, double w_coul, double *tau,
                            double *slope)
{
    const double th = tanh(qd / w_coul);
    *tau = T_C * th + f_v * qd;
    *slope = T_C * (1.0 - th * th) / w_coul + f_v;
}

/* cosim.friction.stribeck: Eqs. 25-26 */
static void stribeck(double qd, const Friction *f, double *tau, double *slope)
{
    const double w_st = f->w_brk * sqrt(2.0); /* Eq. 26 */
    const double w_coul = f->w_brk / 10.0;    /* Eq. 26 */
    const double x = qd / w_st;
    const double bump = exp(-(x * x));
    const double peak = sqrt(2.0 * E_NUMBER) * (f->T_brk - f->T_C);
    const double th = tanh(qd / w_coul);
    *tau = peak * bump * x + f->T_C * th + f->f_v * qd; /* Eq. 25 */
    *slope =
        peak * bump * (1.0 - 2.0 * (x * x)) / w_st + f->T_C * (1.0 - th * th) / w_coul + f->f_v;
}

void friction_torque(int model, const Friction *f, double qd, double *tau_f, double *dtau_f)
{
    switch (model) {
    case FRICTION_COULOMB_VISCOUS:
        coulomb_viscous(qd, f->T_C, f->f_v, f->w_brk / 10.0, tau_f, dtau_f);
        break;
    case FRICTION_STRIBECK:
        stribeck(qd, f, tau_f, dtau_f);
        break;
    default:
        *tau_f = 0.0;
        *dtau_f = 0.0;
    }
}

/* cosim.drivetrain.joint_torque_from_motor with omega_m: the power flow picks eta or 1/eta */
static double joint_torque_from_motor(double n, double tau_m, double eta, double omega_m)
{
    return tau_m * omega_m >= 0.0 ? n * eta * tau_m : n * tau_m / eta;
}

void rigid_output(double n, double eta, int model, const Friction *f, double tau_m, double q,
                  double qd, RigidOut *out)
{
    double tau_f, dtau_f;
    friction_torque(model, f, qd, &tau_f, &dtau_f);
    out->omega_m = n * qd;
    out->tau_j = joint_torque_from_motor(n, tau_m, eta, out->omega_m) - tau_f;
    out->dtau_dq = 0.0;
    out->dtau_dqd = -dtau_f;
    out->theta_m = n * q; /* Eq. 27 */
    out->tau_f = tau_f;
}

double elastic_joint_torque(const ElasticJoint *j, double theta_m, double omega_m, double q,
                            double qd)
{
    return j->k * (theta_m / j->n - q) + j->d * (omega_m / j->n - qd);
}

double elastic_rotor_accel(const ElasticJoint *j, double tau_m, double theta_m, double omega_m,
                           double q, double qd, double *d_theta, double *d_omega, double *tau_j,
                           double *tau_f)
{
    double dtau_f;
    *tau_j = elastic_joint_torque(j, theta_m, omega_m, q, qd);
    friction_torque(j->model, &j->friction, omega_m / j->n, tau_f, &dtau_f);
    const double scale = 1.0 / (j->n * j->eta * j->J_m);
    *d_theta = -j->k / j->n * scale;
    *d_omega = -(j->d + dtau_f) / j->n * scale;
    return tau_m / j->J_m - (*tau_j + *tau_f) * scale;
}

/* ElasticGear.joint_motion_rate: d omega_m_dot / dt from the joint moving at qd */
static double joint_motion_rate(const ElasticJoint *j, double qd)
{
    return j->k * qd / (j->n * j->eta * j->J_m);
}

void elastic_step(const ElasticJoint *j, double *theta_m, double *omega_m, double tau_m, double q,
                  double qd, double h, int substeps)
{
    const double dt = h / (double)substeps;
    const double g = (1.0 + 1.0 / sqrt(2.0)) * dt;
    /* the non-autonomous form: the joint's motion enters the stages as +g a_t, -g a_t */
    const double g_a_t = g * joint_motion_rate(j, qd);
    double theta = *theta_m, omega = *omega_m;
    for (int s = 0; s < substeps; s++) {
        const double s0 = (double)s * dt;
        double a_th, a_om, tau_j, tau_f, unused_th, unused_om;
        const double a0 = elastic_rotor_accel(j, tau_m, theta, omega, q + qd * s0, qd, &a_th, &a_om,
                                              &tau_j, &tau_f);
        const double det = 1.0 - g * a_om - g * g * a_th;
        /* stage 1: W k1 = f(t0, y0) + g f_t, W = I - g J, J = [[0, 1], [a_th, a_om]] */
        const double k1_om = ((a0 + g_a_t) + g * a_th * omega) / det;
        const double k1_th = omega + g * k1_om;
        const double th1 = theta + dt * k1_th, om1 = omega + dt * k1_om;
        const double a1 = elastic_rotor_accel(j, tau_m, th1, om1, q + qd * (s0 + dt), qd,
                                              &unused_th, &unused_om, &tau_j, &tau_f);
        /* stage 2: W k2 = f(t0 + dt, y0 + dt k1) - 2 k1 - g f_t */
        const double r_th = om1 - 2.0 * k1_th, r_om = (a1 - 2.0 * k1_om) - g_a_t;
        const double k2_om = (r_om + g * a_th * r_th) / det;
        const double k2_th = r_th + g * k2_om;
        theta = theta + dt * (1.5 * k1_th + 0.5 * k2_th);
        omega = omega + dt * (1.5 * k1_om + 0.5 * k2_om);
    }
    *theta_m = theta;
    *omega_m = omega;
}

/* ElasticGear.missed_impulse */
double elastic_missed_impulse(const ElasticJoint *j, double q0, double qd0, double q1, double qd1,
                              double h)
{
    const double dq = (q1 - q0) - qd0 * h;
    return (j->k * (0.5 * h) + j->d) * dq + j->k * (h * h) * (qd0 - qd1) / 12.0;
}
