/*
 * The controller unit's parts (fmu_sources/controller/__init__.py has the variables; its
 * reference.py the Python reference, ControllerSlave): what the FMI glue controller.cpp hands
 * the references (references.cpp: Eq. 23, hold, the Fourier series; circle.cpp: the Eq. 3-4
 * circle through the closed-form IK) and the laws (laws.cpp: Eq. 34, ID feed-forward,
 * PD + gravity, Eq. 22). SI units throughout; joint arrays have N = 6 elements.
 *
 * Settings and Model are made from the parameters (at the exit of initialization and again
 * after fmi2SetFMUstate); the state (the last encoder sample, the next sample instant, the IK's
 * last solution) lives in the front end's plain-memory block (controller.cpp's Data).
 */
#ifndef CONTROLLER_HPP
#define CONTROLLER_HPP

#include <cstddef>

#include <pinocchio/multibody.hpp>

#include "kinematics.h"

extern "C" {
#include "../drivetrain/drivetrain_core.h" /* Friction, friction_torque: Eqs. 24-26 */
}

namespace controller {

constexpr int N = 6;
constexpr int HARMONICS = 5;                 /* cosim.excitation.HARMONICS */
constexpr double TWO_PI = 2.0 * M_PI;        /* cosim.trajectory.TWO_PI = 2 * numpy.pi */
constexpr int IK_NEAREST = -1;               /* Settings::ik_branch: no fixed branch */
constexpr std::size_t REASON_CAPACITY = 512; /* bytes of a failure's reason */

/* cosim.control.MODES, cosim.control.FRICTION_FEEDFORWARD and the trajectories, in their
 * orders (the Enumerations' values less 1; controller.cpp checks the orders) */
enum Mode { COMPUTED_TORQUE, ID_FEEDFORWARD, PD_GRAVITY, OPEN_LOOP_TORQUE };
enum Trajectory { JOINT, CIRCLE, HOLD, FOURIER };
enum FrictionFeedforward { FF_NONE, FF_MEASURED, FF_REFERENCE };

/* The Eq. 3-4 circle (cosim.trajectory.Circle, t0 = 0). */
struct Circle {
    double center[3], radius, zyz[3], T; /* m, m, rad, s */
};

/* The Fourier series of cosim.excitation.FourierSeries: qd_i = sum_l a_il cos(w_l t) +
 * b_il sin(w_l t), w_l = w_f l, about q_offset. */
struct Fourier {
    double w_f;                              /* rad/s */
    double q_offset[N];                      /* rad */
    double a[N][HARMONICS], b[N][HARMONICS]; /* rad/s */
};

/* What the parameters fix for the whole run. */
struct Settings {
    int mode, trajectory, friction_ff, friction_model; /* the enums above, FRICTION_* */
    bool measured_speed;                               /* velocity_source = measured */
    int ik_branch;         /* IK_NEAREST, or the branch 0..7 (cosim_ik's numbering) */
    double Ts, resolution; /* s; rad per encoder count (motor side), 0: ideal */
    double T_motion, tau_amplitude, tau_period; /* s, N*m, s */
    double n[N], theta0[N], thetar[N];          /* gear ratio, rad, rad */
    Friction friction[N];
    Circle circle;
    Fourier fourier;
};

/* A joint reference: angle, speed, acceleration (rad, rad/s, rad/s^2). */
struct Reference {
    double q[N], qd[N], qdd[N];
};

/* The unit's object: the model robot and what is computed from the parameters. */
struct Model {
    pinocchio::Model model; /* the controller's model of the arm (robot_model.hpp) */
    pinocchio::Data data;
    pinocchio::FrameIndex flange;
    cosim_arm arm; /* the closed-form IK's view of the same arm */
    Settings settings;
    Eigen::VectorXd q, qd, q_d, qd_d, qdd_d, v; /* work vectors of the laws, sized N */

    explicit Model(const pinocchio::Model &m) : model(m), data(m), flange(m.getFrameId("flange"))
    {
        for (Eigen::VectorXd *w : {&q, &qd, &q_d, &qd_d, &qdd_d, &v}) w->setZero(N);
    }
};

/* references.cpp: Eq. 23 (theta0 + thetar b(t / T_motion)), theta0 held, the Fourier series */
void joint_reference(const Settings &s, double t, Reference &r);
void hold_reference(const Settings &s, Reference &r);
void fourier_reference(const Fourier &f, double t, Reference &r);
/* the series' q_offset from the coefficients (FourierSeries.q_offset), q_start at rest */
void fourier_offset(Fourier &f, const double *q_start);

/* circle.cpp: the flange pose (16, row-major) on the circle at t (Circle.pose) */
void circle_pose(const Circle &c, double t, double *T);
/* The circle's joint reference at t (CircleJointReference): the IK solution of the pose
 * nearest `seed` (on the fixed branch, if any), qd = J^-1 [v; 0], qdd = J^-1 ([a; 0] -
 * classical flange acceleration at qd). false, with why it cannot be followed in `reason`
 * (REASON_CAPACITY bytes), when the pose is out of reach or the limits, or J is singular. */
bool circle_reference(Model &m, double t, const double *seed, Reference &r, char *reason);
/* circle_reference's IK alone: q (6) of the pose at t; false with the reason */
bool circle_ik(const Model &m, double t, const double *seed, double *q, char *reason);

/* laws.cpp: the joint torque command (before diag(1/n)) of the law at t from the encoder angle
 * q, the speed used qd (6 each), the reference and the gains kp, kd (6 each) */
void joint_torque(Model &m, const double *kp, const double *kd, double t, const double *q,
                  const double *qd, const Reference &ref, double *tau);

}  // namespace controller

#endif /* CONTROLLER_HPP */
