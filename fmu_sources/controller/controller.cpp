/*
 * The controller unit's sample, compiled: one call per controller period does what
 * fmu_sources/controller.py's ControllerSlave._sample does in Python (cosim/control.py,
 * cosim/trajectory.py, cosim/friction.py stay the reference; tests/test_controller_kernel.py
 * checks the two agree to 1e-12):
 *
 *   encoder quantisation of q_meas, backward-difference speed (cosim.control.Encoder,
 *   DifferenceVelocity), the reference (Eq. 23, hold, or given: the circle, computed in Python
 *   and written into q_ref/qd_ref/qdd_ref before the call), the law (Eq. 34 computed torque
 *   with the friction of Eq. 32, inverse-dynamics feed-forward, PD + gravity, Eq. 22 open-loop
 *   torques), then tau_m_ref = diag(1/n) tau (Eq. 34).
 *
 * It works in place on the slave's Real buffer (ControllerSlave.reals): `slots` give the index
 * of the first element of each array variable there. The gains kp, kd are read at every sample
 * (they are tunable). SI units throughout.
 */
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <exception>

#include <pinocchio/algorithm/rnea.hpp>

#include "../drivetrain/drivetrain_core.c"  /* friction_torque: Eqs. 24-26, as the drivetrain */
#include "../pinocchio_common/model_from_arrays.hpp"

namespace {

constexpr int N = 6;
constexpr int ABI_VERSION = 2;
constexpr double TWO_PI = 2.0 * M_PI;  /* cosim.trajectory.TWO_PI = 2 * numpy.pi */

/* cosim.control.MODES, in that order */
enum Mode { COMPUTED_TORQUE = 0, ID_FEEDFORWARD = 1, PD_GRAVITY = 2, OPEN_LOOP_TORQUE = 3 };
/* the reference: Eq. 23 here, theta0 held, or given in q_ref/qd_ref/qdd_ref (circle) */
enum Reference { REF_JOINT = 0, REF_HOLD = 1, REF_GIVEN = 2 };
enum VelocitySource { VEL_ENCODER_DIFFERENCE = 0, VEL_MEASURED = 1 };
/* cosim.control.FRICTION_FEEDFORWARD, in that order */
enum FrictionFeedforward { FF_NONE = 0, FF_MEASURED = 1, FF_REFERENCE = 2 };

/* indices into the options (int) array */
enum { OPT_MODE, OPT_REFERENCE, OPT_VELOCITY, OPT_FRICTION_FF, OPT_FRICTION_MODEL, OPT_COUNT };
/* indices into the parameter (double) array; the arrays have N elements each */
enum {
    PAR_TS, PAR_RESOLUTION, PAR_T_MOTION, PAR_TAU_AMPLITUDE, PAR_TAU_PERIOD,
    PAR_N = 5, PAR_THETA0 = PAR_N + N, PAR_THETAR = PAR_THETA0 + N, PAR_T_BRK = PAR_THETAR + N,
    PAR_W_BRK = PAR_T_BRK + N, PAR_T_C = PAR_W_BRK + N, PAR_F_V = PAR_T_C + N,
    PAR_COUNT = PAR_F_V + N
};
/* indices into the slot array: where each variable's first element sits in the Real buffer */
enum {
    SLOT_Q_MEAS, SLOT_QD_MEAS, SLOT_KP, SLOT_KD, SLOT_TAU_M_REF, SLOT_TAU_REF, SLOT_Q_REF,
    SLOT_QD_REF, SLOT_QDD_REF, SLOT_ERR, SLOT_QD_EST, SLOT_COUNT
};

using Vector6 = Eigen::Matrix<double, N, 1>;

struct Controller {
    pinocchio::Model model;
    pinocchio::Data data;
    int mode, reference, velocity_source, friction_ff, friction_model;
    double Ts, resolution, T_motion, tau_amplitude, tau_period;
    Vector6 n, theta0, thetar;
    Friction friction[N];
    int slot[SLOT_COUNT];
    Vector6 q_prev;  /* the last encoder sample (DifferenceVelocity.q_prev) */
    double *reals = nullptr;   /* the slave's Real buffer, for ctl_do_step */
    double next_sample = 0.0;  /* ControllerSlave.next_sample, for ctl_do_step */
    Eigen::VectorXd q, qd, q_d, qd_d, qdd_d, v;  /* work vectors, sized once */

    Controller(const pinocchio::Model &m) : model(m), data(m) {}

    Eigen::Map<Vector6> io(double *reals, int which) const
    {
        return Eigen::Map<Vector6>(reals + slot[which]);
    }
};

/* cosim.control.Encoder.joint_angle: the motor angle n q quantised to the resolution, / n;
 * std::nearbyint rounds half to even like numpy.round */
void encoder_joint_angle(const Controller &c, const double *q_meas, Eigen::VectorXd &q)
{
    for (int i = 0; i < N; i++)
        q[i] = c.resolution == 0.0 ? q_meas[i]
             : std::nearbyint(c.n[i] * q_meas[i] / c.resolution) * c.resolution / c.n[i];
}

/* cosim.trajectory._sine_blend_scalar (t0 = 0): the Eq. 3 / Eq. 23 profile and derivatives */
void sine_blend(double t, double T, double *b, double *db, double *ddb)
{
    const double s = t / T;
    if (s <= 0.0) { *b = *db = *ddb = 0.0; return; }
    if (s >= 1.0) { *b = 1.0; *db = *ddb = 0.0; return; }
    const double angle = TWO_PI * s;
    *b = s - std::sin(angle) / TWO_PI;
    *db = (1.0 - std::cos(angle)) / T;
    *ddb = TWO_PI * std::sin(angle) / (T * T);
}

/* the reference (q_d, qd_d, qdd_d) at t: Eq. 23, theta0 held, or read from the buffer */
void reference(Controller &c, double *reals, double t)
{
    if (c.reference == REF_GIVEN) {
        c.q_d = c.io(reals, SLOT_Q_REF);
        c.qd_d = c.io(reals, SLOT_QD_REF);
        c.qdd_d = c.io(reals, SLOT_QDD_REF);
        return;
    }
    if (c.reference == REF_HOLD) {
        c.q_d = c.theta0;
        c.qd_d.setZero();
        c.qdd_d.setZero();
        return;
    }
    double b, db, ddb;
    sine_blend(t, c.T_motion, &b, &db, &ddb);  /* Eq. 23 */
    for (int i = 0; i < N; i++) {
        c.q_d[i] = c.theta0[i] + c.thetar[i] * b;
        c.qd_d[i] = c.thetar[i] * db;
        c.qdd_d[i] = c.thetar[i] * ddb;
    }
}

/* ControllerModel.friction_torque: the model's friction at the speeds qd, added to tau */
void add_friction(const Controller &c, const Eigen::VectorXd &qd, Vector6 &tau)
{
    for (int i = 0; i < N; i++) {
        double tau_f, slope;
        friction_torque(c.friction_model, &c.friction[i], qd[i], &tau_f, &slope);
        tau[i] += tau_f;
    }
}

/* ControllerSlave._law: the joint torque command (before diag(1/n)) */
Vector6 law(Controller &c, const double *kp, const double *kd, double t)
{
    Vector6 tau;
    switch (c.mode) {
    case OPEN_LOOP_TORQUE:  /* Eq. 22 */
        tau.setConstant(c.tau_amplitude * std::sin(TWO_PI * t / c.tau_period));
        return tau;
    case ID_FEEDFORWARD:  /* Section 3.4: M(q_d) qdd_d + c(q_d, qd_d) + g(q_d) [+ T_f(qd_d)] */
        tau = pinocchio::rnea(c.model, c.data, c.q_d, c.qd_d, c.qdd_d);
        if (c.friction_ff != FF_NONE) add_friction(c, c.qd_d, tau);
        return tau;
    case PD_GRAVITY:
        tau = pinocchio::computeGeneralizedGravity(c.model, c.data, c.q);
        for (int i = 0; i < N; i++)
            tau[i] = kp[i] * (c.q_d[i] - c.q[i]) + kd[i] * (c.qd_d[i] - c.qd[i]) + tau[i];
        return tau;
    default: {  /* Eq. 34: M(q) [qdd_d + Kp (q_d - q) + Kd (qd_d - qd)] + f(q, qd), Eq. 32 */
        for (int i = 0; i < N; i++)
            c.v[i] = c.qdd_d[i] + kp[i] * (c.q_d[i] - c.q[i]) + kd[i] * (c.qd_d[i] - c.qd[i]);
        /* M(q) v + c(q, qd) + g(q) is the inverse dynamics at acceleration v (Eq. 5, armature
         * included in both): one RNEA pass instead of CRBA + nonLinearEffects, the same torque
         * to rounding (cosim.control.computed_torque forms M v + b; the tests compare) */
        tau = pinocchio::rnea(c.model, c.data, c.q, c.qd, c.v);
        if (c.friction_ff == FF_MEASURED) add_friction(c, c.qd, tau);
        else if (c.friction_ff == FF_REFERENCE) add_friction(c, c.qd_d, tau);
        return tau;
    }
    }
}

void set_error(char *error, std::size_t error_len, const char *text)
{
    if (error && error_len) std::snprintf(error, error_len, "%s", text);
}

}  // namespace

/* the library is compiled with -fvisibility=hidden (fmu_sources/cxx.py): export the API */
#define CTL_API __attribute__((visibility("default")))

extern "C" {

/* Layout version of the arrays below; the Python side checks it before anything else. */
CTL_API int ctl_abi_version(void) { return ABI_VERSION; }
CTL_API int ctl_option_count(void) { return OPT_COUNT; }
CTL_API int ctl_parameter_count(void) { return PAR_COUNT; }
CTL_API int ctl_slot_count(void) { return SLOT_COUNT; }

/* A controller for the model `model_arrays` (model_from_arrays.hpp) with the options,
 * parameters and slots laid out as the enums above; NULL with the reason in `error`. */
CTL_API void *ctl_new(const double *model_arrays, std::size_t model_len, const int *options,
              const double *params, const int *slots, char *error, std::size_t error_len)
{
    try {
        Controller *c = new Controller(pinocchio_common::model_from_arrays(model_arrays, model_len));
        if (c->model.nv != N) {
            delete c;
            set_error(error, error_len, "the controller's model must have 6 joints");
            return nullptr;
        }
        c->mode = options[OPT_MODE];
        c->reference = options[OPT_REFERENCE];
        c->velocity_source = options[OPT_VELOCITY];
        c->friction_ff = options[OPT_FRICTION_FF];
        c->friction_model = options[OPT_FRICTION_MODEL];
        c->Ts = params[PAR_TS];
        c->resolution = params[PAR_RESOLUTION];
        c->T_motion = params[PAR_T_MOTION];
        c->tau_amplitude = params[PAR_TAU_AMPLITUDE];
        c->tau_period = params[PAR_TAU_PERIOD];
        for (int i = 0; i < N; i++) {
            c->n[i] = params[PAR_N + i];
            c->theta0[i] = params[PAR_THETA0 + i];
            c->thetar[i] = params[PAR_THETAR + i];
            c->friction[i] = Friction{params[PAR_T_BRK + i], params[PAR_W_BRK + i],
                                      params[PAR_T_C + i], params[PAR_F_V + i]};
        }
        for (int k = 0; k < SLOT_COUNT; k++) c->slot[k] = slots[k];
        for (Eigen::VectorXd *w : {&c->q, &c->qd, &c->q_d, &c->qd_d, &c->qdd_d, &c->v})
            w->setZero(N);
        c->q_prev.setZero();
        return c;
    } catch (const std::exception &exc) {
        set_error(error, error_len, exc.what());
        return nullptr;
    }
}

/* DifferenceVelocity(q0): the first sample's backward difference starts from q_meas now */
CTL_API void ctl_start(void *handle, const double *reals)
{
    Controller &c = *static_cast<Controller *>(handle);
    encoder_joint_angle(c, reals + c.slot[SLOT_Q_MEAS], c.q);
    c.q_prev = c.q;
}

/* ControllerSlave._sample(t): read q_meas, qd_meas, kp, kd from `reals`, write the outputs */
CTL_API void ctl_sample(void *handle, double *reals, double t)
{
    Controller &c = *static_cast<Controller *>(handle);
    encoder_joint_angle(c, reals + c.slot[SLOT_Q_MEAS], c.q);
    Vector6 qd_diff = (c.q - c.q_prev) / c.Ts;  /* DifferenceVelocity.update */
    c.q_prev = c.q;
    if (c.velocity_source == VEL_MEASURED) c.qd = c.io(reals, SLOT_QD_MEAS);
    else c.qd = qd_diff;
    reference(c, reals, t);
    const Vector6 tau = law(c, reals + c.slot[SLOT_KP], reals + c.slot[SLOT_KD], t);
    c.io(reals, SLOT_TAU_REF) = tau;
    c.io(reals, SLOT_TAU_M_REF) = tau.cwiseQuotient(c.n);  /* Eq. 34's diag(1/n) */
    c.io(reals, SLOT_Q_REF) = c.q_d;
    c.io(reals, SLOT_QD_REF) = c.qd_d;
    c.io(reals, SLOT_QDD_REF) = c.qdd_d;
    c.io(reals, SLOT_ERR) = c.q_d - c.q;
    c.io(reals, SLOT_QD_EST) = c.qd;
}

/* ControllerSlave.do_step compiled, for the front end to call without Python: bind the
 * buffer and the next sample instant once (ctl_bind_step), then each doStep takes the samples
 * that fall in [t, t + h) as do_step does, with the same tolerance. Returns 0. */
CTL_API void ctl_bind_step(void *handle, double *reals, double next_sample)
{
    Controller &c = *static_cast<Controller *>(handle);
    c.reals = reals;
    c.next_sample = next_sample;
}

CTL_API int ctl_do_step(void *handle, double t, double h)
{
    Controller &c = *static_cast<Controller *>(handle);
    const double end = t + h;
    const double tolerance = 1e-9 * c.Ts;
    while (c.next_sample < end - tolerance) {
        if (c.next_sample < t - tolerance) c.next_sample = t;  /* a master skipped samples */
        ctl_sample(handle, c.reals, c.next_sample);
        c.next_sample = c.next_sample + c.Ts;
    }
    return 0;
}

CTL_API void ctl_free(void *handle) { delete static_cast<Controller *>(handle); }

}  // extern "C"
