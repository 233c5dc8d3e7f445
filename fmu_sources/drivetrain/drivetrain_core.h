/*
 * Gear and joint friction in C: the physics of cosim/friction.py (Eqs. 24-26) and
 * cosim/drivetrain.py (RigidGear.output, ElasticGear.rotor_accel / .step), one joint at a time.
 *
 * No FMI here: drivetrain_fmi.c is the front end. Every function works on one joint's data;
 * nothing is global, so instances never interfere. SI units: rad, rad/s, N*m, kg*m^2.
 * The arithmetic follows the Python reference operation by operation (same order, same
 * constants), so the two agree to rounding; the comments name the function each part ports.
 * Sign conventions as there: tau_m the motor's air-gap torque (motor side), tau_j the torque
 * the gear applies to the joint (joint side), tau_f the joint-side friction opposing motion.
 */
#ifndef DRIVETRAIN_CORE_H
#define DRIVETRAIN_CORE_H

/* internal to the FMU's shared library: not exported, so calls inside it can be inlined */
#if defined(__GNUC__)
#define DRIVETRAIN_API __attribute__((visibility("hidden")))
#else
#define DRIVETRAIN_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* cosim.friction.MODELS, in that order */
enum { FRICTION_NONE = 0, FRICTION_COULOMB_VISCOUS = 1, FRICTION_STRIBECK = 2, FRICTION_N = 3 };
DRIVETRAIN_API extern const char *const FRICTION_MODEL_NAMES[FRICTION_N];

/* The friction model's index in FRICTION_MODEL_NAMES, -1 for an unknown name. */
DRIVETRAIN_API int friction_model_index(const char *name);

/* One joint's friction data (robot file's friction section): breakaway torque T_brk N*m and
 * speed w_brk rad/s, Coulomb torque T_C N*m, viscous coefficient f_v N*m*s/rad. */
typedef struct {
    double T_brk, w_brk, T_C, f_v;
} Friction;

/* friction_torque: torque *tau_f (N*m) opposing the joint speed qd (rad/s) and its slope
 * *dtau_f = d tau_f / d qd (N*m*s/rad). Models: none (0, 0); coulomb_viscous, Eq. 24 with
 * sign(qd) smoothed as tanh(qd / w_Coul), w_Coul = w_brk / 10; stribeck, Eqs. 25-26 (with the
 * Simscape square in the exponent). An unknown model counts as none. */
DRIVETRAIN_API void friction_torque(int model, const Friction *f, double qd, double *tau_f,
                                    double *dtau_f);

/* Outputs of one joint of the rigid gear (RigidOutput). */
typedef struct {
    double tau_j, dtau_dq, dtau_dqd; /* N*m, N*m/rad, N*m*s/rad */
    double theta_m, omega_m;         /* rad, rad/s (motor side) */
    double tau_f;                    /* joint-side friction torque, N*m */
} RigidOut;

/* RigidGear.output: tau_j = eta n tau_m - T_f(qd) when the motor drives the load
 * (tau_m omega_m >= 0), n tau_m / eta - T_f(qd) when the load drives the motor (Eq. 27 with a
 * gear efficiency); theta_m = n q (Eq. 27), omega_m = n qd; dtau_dq = 0, dtau_dqd = -T_f'(qd).
 * n gear ratio, eta efficiency in (0, 1]. */
DRIVETRAIN_API void rigid_output(double n, double eta, int model, const Friction *f, double tau_m,
                                 double q, double qd, RigidOut *out);

/* One joint of the elastic gear (ElasticGear): ratio n, efficiency eta, rotor inertia J_m
 * kg*m^2, stiffness k N*m/rad and damping d N*m*s/rad (joint side), friction at the output. */
typedef struct {
    double n, eta, J_m, k, d;
    int model;
    Friction friction;
} ElasticJoint;

/* elastic_joint_torque: tau_j = k (theta_m/n - q) + d (omega_m/n - qd), N*m (joint side). */
DRIVETRAIN_API double elastic_joint_torque(const ElasticJoint *j, double theta_m, double omega_m,
                                           double q, double qd);

/* ElasticGear.rotor_accel: the rotor's acceleration (rad/s^2)
 *   omega_m_dot = tau_m / J_m - (tau_j + T_f(omega_m / n)) / (n eta J_m),
 * its slopes *d_theta, *d_omega with respect to theta_m and omega_m, and *tau_j, *tau_f. */
DRIVETRAIN_API double elastic_rotor_accel(const ElasticJoint *j, double tau_m, double theta_m,
                                          double omega_m, double q, double qd, double *d_theta,
                                          double *d_omega, double *tau_j, double *tau_f);

/* ElasticGear.step: advance the rotor (*theta_m rad, *omega_m rad/s) over h s with tau_m held
 * and the joint moving as q + qd (t - t_0); `substeps` sub-steps of ROS2 (two-stage, L-stable
 * Rosenbrock, gamma = 1 + 1/sqrt(2)) in its non-autonomous form (the joint's motion enters the
 * stages as +-gamma dt k qd / (n eta J_m)), the 2x2 stage systems solved in closed form. */
DRIVETRAIN_API void elastic_step(const ElasticJoint *j, double *theta_m, double *omega_m,
                                 double tau_m, double q, double qd, double h, int substeps);

/* ElasticGear.missed_impulse: the joint-side impulse (N*m*s) the rotor missed in a step of h s
 * that moved the joint as q0 + qd0 (t - t_0) while it went from (q0, qd0) to (q1, qd1): the
 * damper's exactly, the spring's with the joint's path a cubic Hermite between the ends. */
DRIVETRAIN_API double elastic_missed_impulse(const ElasticJoint *j, double q0, double qd0,
                                             double q1, double qd1, double h);

#ifdef __cplusplus
}
#endif

#endif /* DRIVETRAIN_CORE_H */
