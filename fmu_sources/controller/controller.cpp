/*
 * The controller unit on the C units' FMI 2.0 front end (native/fmi2_cunit.c): its parameter
 * checks, its model made from the parameters, and the sample loop of ControllerSlave
 * (fmu_sources/controller/reference.py, the Python reference the tests hold this to):
 *
 *   at each sample instant t0 + k Ts inside a step: encoder quantisation of q_meas, the
 *   backward-difference speed (or qd_meas), the reference (references.cpp, circle.cpp), the
 *   law (laws.cpp), tau_m_ref = diag(1/n) tau (Eq. 34); the outputs held until the next sample.
 *
 * The state is plain memory in the front end's block (Data below, and the outputs), so that
 * fmi2Get/SetFMUstate copy it; the Pinocchio model and the settings are the unit's object,
 * made again from the parameters after fmi2SetFMUstate. A step takes every sample in
 * [t, t + h) (steps of any size; at most MAX_SAMPLES_PER_STEP, else fmi2Discard), and a step
 * whose circle cannot be followed (a pose out of reach or the limits) is fmi2Error naming the
 * time and why, the state left at the step's start.
 */
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "fmi2_cunit.h"
#include "controller_vars.h"
#include "robot_model.hpp"
#include "controller.hpp"

using namespace controller;

CUNIT_CHECK_KINDS();

#define CONSECUTIVE(name, n) (VR_##name##_##n == VR_##name##_1 + (n) - 1)
static_assert(CONSECUTIVE(q_meas, 6) && CONSECUTIVE(qd_meas, 6) && CONSECUTIVE(kp, 6) &&
                  CONSECUTIVE(kd, 6) && CONSECUTIVE(theta0, 6) && CONSECUTIVE(thetar, 6) &&
                  CONSECUTIVE(model_T_C, 6) && CONSECUTIVE(model_T_brk, 6) &&
                  CONSECUTIVE(model_w_brk, 6) && CONSECUTIVE(model_f_v, 6) &&
                  CONSECUTIVE(model_n, 6) && CONSECUTIVE(model_dh_alpha, 6) &&
                  CONSECUTIVE(model_dh_a, 6) && CONSECUTIVE(model_dh_d, 6) &&
                  CONSECUTIVE(model_dh_theta_offset, 6) && CONSECUTIVE(model_q_lower, 6) &&
                  CONSECUTIVE(model_q_upper, 6) && CONSECUTIVE(fourier_a, 30) &&
                  CONSECUTIVE(fourier_b, 30) && CONSECUTIVE(circle_center, 3) &&
                  CONSECUTIVE(circle_zyz, 3) && CONSECUTIVE(tau_m_ref, 6) &&
                  CONSECUTIVE(tau_ref, 6) && CONSECUTIVE(q_ref, 6) && CONSECUTIVE(qd_ref, 6) &&
                  CONSECUTIVE(qdd_ref, 6) && CONSECUTIVE(err, 6) && CONSECUTIVE(qd_est, 6),
              "array variables must have consecutive value references");
/* the Enumerations' items are the orders of controller.hpp and drivetrain_core.h, from 1 */
static_assert(CONTROLMODE_COMPUTED_TORQUE - 1 == COMPUTED_TORQUE &&
                  CONTROLMODE_ID_FEEDFORWARD - 1 == ID_FEEDFORWARD &&
                  CONTROLMODE_PD_GRAVITY - 1 == PD_GRAVITY &&
                  CONTROLMODE_OPEN_LOOP_TORQUE - 1 == OPEN_LOOP_TORQUE,
              "mode items");
static_assert(TRAJECTORY_JOINT - 1 == JOINT && TRAJECTORY_CIRCLE - 1 == CIRCLE &&
                  TRAJECTORY_HOLD - 1 == HOLD && TRAJECTORY_FOURIER - 1 == FOURIER,
              "trajectories");
static_assert(FRICTIONFEEDFORWARD_NONE - 1 == FF_NONE &&
                  FRICTIONFEEDFORWARD_MEASURED - 1 == FF_MEASURED &&
                  FRICTIONFEEDFORWARD_REFERENCE - 1 == FF_REFERENCE,
              "friction_feedforward items");
static_assert(FRICTIONMODEL_NONE - 1 == FRICTION_NONE &&
                  FRICTIONMODEL_COULOMB_VISCOUS - 1 == FRICTION_COULOMB_VISCOUS &&
                  FRICTIONMODEL_STRIBECK - 1 == FRICTION_STRIBECK,
              "model_friction items");
/* nearest, then cosim_ik's branches 4 shoulder + 2 elbow + wrist */
static_assert(IKBRANCH_NEAREST == 1 && IKBRANCH_FRONT_UP_NOFLIP == 2 &&
                  IKBRANCH_FRONT_DOWN_NOFLIP == 4 && IKBRANCH_BACK_UP_NOFLIP == 6 &&
                  IKBRANCH_BACK_DOWN_FLIP == 9 && IKBRANCH_N_ITEMS == 9,
              "ik_branch items");
static_assert(HARMONICS * N == 30, "fourier_a holds 6 x 5 coefficients");

namespace {

/* Samples one doStep may take (a master's step over many samples is fine; a step that would
 * take longer than seconds is refused with fmi2Discard instead of not returning). */
constexpr double MAX_SAMPLES_PER_STEP = 1e6;

/* The state, in the front end's block (zero at a reset). */
struct Data {
    double q_prev[N];   /* the last encoder sample, rad (DifferenceVelocity.q_prev) */
    double q_ik[N];     /* the circle's last IK solution, rad: the next one's seed */
    double next_sample; /* the next sample instant, s */
};

Data &data_of(CUnitInstance *c) { return *static_cast<Data *>(c->data); }
Model &model_of(CUnitInstance *c) { return *static_cast<Model *>(c->object); }
const char *name_of(CUnitInstance *c) { return c->fmi.instance_name; }

/* ---------------------------------------------------------------- parameters -- */

Settings settings_of(const CUnitInstance *c)
{
    const double *r = c->reals;
    const int *e = c->integers;
    Settings s{};
    s.mode = e[VR_mode] - 1;
    s.trajectory = e[VR_trajectory] - 1;
    s.friction_ff = e[VR_friction_feedforward] - 1;
    s.friction_model = e[VR_model_friction] - 1;
    s.measured_speed = e[VR_velocity_source] == VELOCITYSOURCE_MEASURED;
    s.ik_branch = e[VR_ik_branch] == IKBRANCH_NEAREST ? IK_NEAREST
                                                      : e[VR_ik_branch] - IKBRANCH_FRONT_UP_NOFLIP;
    const int bits = e[VR_encoder_bits];
    s.resolution = bits > 0 ? TWO_PI / std::ldexp(1.0, bits) : 0.0; /* cosim.control.Encoder */
    s.Ts = r[VR_sample_time];
    s.T_motion = r[VR_T_motion];
    s.tau_amplitude = r[VR_tau_amplitude];
    s.tau_period = r[VR_tau_period];
    for (int i = 0; i < N; i++) {
        s.n[i] = r[VR_model_n_1 + i];
        s.theta0[i] = r[VR_theta0_1 + i];
        s.thetar[i] = r[VR_thetar_1 + i];
        s.friction[i] = Friction{r[VR_model_T_brk_1 + i], r[VR_model_w_brk_1 + i],
                                 r[VR_model_T_C_1 + i], r[VR_model_f_v_1 + i]};
    }
    for (int k = 0; k < 3; k++) {
        s.circle.center[k] = r[VR_circle_center_1 + k];
        s.circle.zyz[k] = r[VR_circle_zyz_1 + k];
    }
    s.circle.radius = r[VR_circle_radius];
    s.circle.T = s.T_motion;
    s.fourier.w_f = 2.0 * M_PI * r[VR_fourier_frequency];
    for (int i = 0; i < N; i++)
        for (int l = 0; l < HARMONICS; l++) {
            s.fourier.a[i][l] = r[VR_fourier_a_1 + HARMONICS * i + l];
            s.fourier.b[i][l] = r[VR_fourier_b_1 + HARMONICS * i + l];
        }
    fourier_offset(s.fourier, s.theta0);
    return s;
}

int arm_of(const CUnitInstance *c, cosim_arm *arm)
{
    const double *r = c->reals;
    return cosim_arm_init(arm, r + VR_model_dh_alpha_1, r + VR_model_dh_a_1, r + VR_model_dh_d_1,
                          r + VR_model_dh_theta_offset_1, r + VR_model_q_lower_1,
                          r + VR_model_q_upper_1);
}

/* The closed-form IK's structure (cosim.kinematics._arm_geometry); 1 if it holds, else logged */
int check_arm(CUnitInstance *c)
{
    cosim_arm arm;
    const double *r = c->reals;
    switch (arm_of(c, &arm)) {
    case COSIM_ARM_NOT_PUMA_TWISTS:
        LOG_ERROR(c,
                  "%s: closed-form IK expects the PUMA-type twists model_dh_alpha = [0, -90, "
                  "0, -90, 90, -90] deg, got [%.6g, %.6g, %.6g, %.6g, %.6g, %.6g] deg",
                  name_of(c), r[VR_model_dh_alpha_1] * 180 / M_PI,
                  r[VR_model_dh_alpha_2] * 180 / M_PI, r[VR_model_dh_alpha_3] * 180 / M_PI,
                  r[VR_model_dh_alpha_4] * 180 / M_PI, r[VR_model_dh_alpha_5] * 180 / M_PI,
                  r[VR_model_dh_alpha_6] * 180 / M_PI);
        return 0;
    case COSIM_ARM_NOT_SPHERICAL_WRIST:
        LOG_ERROR(c,
                  "%s: closed-form IK expects a spherical wrist (model_dh_a[5] = "
                  "model_dh_a[6] = model_dh_d[5] = 0), got %g, %g, %g m",
                  name_of(c), r[VR_model_dh_a_5], r[VR_model_dh_a_6], r[VR_model_dh_d_5]);
        return 0;
    case COSIM_ARM_NO_UPPER_ARM:
        LOG_ERROR(c, "%s: closed-form IK expects an upper arm model_dh_a[3] != 0", name_of(c));
        return 0;
    default:
        return 1;
    }
}

/* The series starts at rest (cosim.excitation: sum_l a_il = 0, sum_l l b_il = 0); 1 if so */
int check_fourier(CUnitInstance *c)
{
    const double *r = c->reals;
    for (int k = 0; k < 2; k++) {
        const int first = k == 0 ? VR_fourier_a_1 : VR_fourier_b_1;
        const char *name = k == 0 ? "fourier_a" : "fourier_b";
        for (int i = 0; i < N; i++) {
            double sum = 0.0;
            for (int l = 0; l < HARMONICS; l++)
                sum += (k == 0 ? 1.0 : l + 1.0) * r[first + HARMONICS * i + l];
            if (std::fabs(sum) > 1e-9) {
                LOG_ERROR(c,
                          "%s: %s of joint %d does not start at rest (sum %s%c_l = %.3g, "
                          "expected 0)",
                          name_of(c), name, i + 1, k == 0 ? "" : "l * ", name[8], sum);
                return 0;
            }
        }
    }
    return 1;
}

int load_parameters(CUnitInstance *c)
{
    const double *r = c->reals;
    int ok = 1;
    for (int i = 0; i < N; i++)
        if (!(r[VR_model_w_brk_1 + i] > 0.0)) {
            LOG_ERROR(c,
                      "%s: model_w_brk[%d] = %g: expected > 0 rad/s (the breakaway speed of "
                      "the controller's friction model)",
                      name_of(c), i + 1, r[VR_model_w_brk_1 + i]);
            ok = 0;
        }
    const std::string robot = robot_model::problem(r, ROBOT_OFFSETS(model_), "model_");
    if (!robot.empty()) {
        LOG_ERROR(c, "%s: %s", name_of(c), robot.c_str());
        ok = 0;
    }
    const int trajectory = c->integers[VR_trajectory] - 1;
    if (trajectory == FOURIER && !check_fourier(c)) ok = 0;
    if (trajectory == CIRCLE && !check_arm(c)) ok = 0;
    return ok;
}

/* ----------------------------------------------------------------- sampling -- */

/* cosim.control.Encoder.joint_angle: the motor angle n q quantised to the resolution, / n;
 * std::nearbyint rounds half to even like numpy.round */
double encoder_angle(const Settings &s, int i, double q_meas)
{
    if (s.resolution == 0.0) return q_meas;
    return std::nearbyint(s.n[i] * q_meas / s.resolution) * s.resolution / s.n[i];
}

/* The reference at t; false with the reason when the circle cannot be followed there. */
bool reference(CUnitInstance *c, double t, Reference &ref, char *reason)
{
    Model &m = model_of(c);
    Data &d = data_of(c);
    switch (m.settings.trajectory) {
    case HOLD:
        hold_reference(m.settings, ref);
        return true;
    case FOURIER:
        fourier_reference(m.settings.fourier, t, ref);
        return true;
    case CIRCLE:
        if (!circle_reference(m, t, d.q_ik, ref, reason)) return false;
        std::memcpy(d.q_ik, ref.q, sizeof d.q_ik);
        return true;
    default:
        joint_reference(m.settings, t, ref);
        return true;
    }
}

/* One controller period starting at t (ControllerSlave._sample): read the inputs, compute,
 * hold the outputs; false with the reason when the reference fails. */
bool sample(CUnitInstance *c, double t, char *reason)
{
    Model &m = model_of(c);
    const Settings &s = m.settings;
    Data &d = data_of(c);
    double *r = c->reals;
    double q[N], qd[N], tau[N];
    for (int i = 0; i < N; i++) {
        q[i] = encoder_angle(s, i, r[VR_q_meas_1 + i]);
        const double qd_difference = (q[i] - d.q_prev[i]) / s.Ts; /* DifferenceVelocity */
        d.q_prev[i] = q[i];
        qd[i] = s.measured_speed ? r[VR_qd_meas_1 + i] : qd_difference;
    }
    Reference ref;
    if (!reference(c, t, ref, reason)) return false;
    joint_torque(m, r + VR_kp_1, r + VR_kd_1, t, q, qd, ref, tau);
    for (int i = 0; i < N; i++) {
        r[VR_tau_ref_1 + i] = tau[i];
        r[VR_tau_m_ref_1 + i] = tau[i] / s.n[i]; /* Eq. 34's diag(1/n) */
        r[VR_q_ref_1 + i] = ref.q[i];
        r[VR_qd_ref_1 + i] = ref.qd[i];
        r[VR_qdd_ref_1 + i] = ref.qdd[i];
        r[VR_err_1 + i] = ref.q[i] - q[i];
        r[VR_qd_est_1 + i] = qd[i];
    }
    d.next_sample = t + s.Ts;
    return true;
}

/* The circle can be followed at the start (CircleJointReference at t = 0 from q_meas, then the
 * first sample at t0 from there, as initialize does): 1, else 0 logged. */
int check_circle_start(CUnitInstance *c, Model &m)
{
    char reason[REASON_CAPACITY];
    double q0[N];
    Reference ref;
    if (!circle_ik(m, 0.0, c->reals + VR_q_meas_1, q0, reason) ||
        !circle_reference(m, c->core->progress.time, q0, ref, reason)) {
        LOG_ERROR(c, "%s: %s", name_of(c), reason);
        return 0;
    }
    return 1;
}

/* --------------------------------------------------------------- the unit -- */

int create(CUnitInstance *c)
{
    try {
        const bool armature = c->booleans[VR_model_armature];
        Model *m = new Model(robot_model::model(c->reals, ROBOT_OFFSETS(model_), armature));
        m->settings = settings_of(c);
        arm_of(c, &m->arm);
        if (c->core->progress.state == ST_INIT_MODE && m->settings.trajectory == CIRCLE &&
            !check_circle_start(c, *m)) {
            delete m;
            return 0;
        }
        c->object = m;
        return 1;
    } catch (const std::exception &exc) {
        LOG_ERROR(c, "%s: the controller's model: %s", name_of(c), exc.what());
        return 0;
    }
}

void destroy(CUnitInstance *c) { delete &model_of(c); }

/* The first sample at the start time (ControllerSlave.exit_initialization_mode), from the
 * encoder angle of q_meas now; the circle from its IK at t = 0 (checked by create). */
void initialize(CUnitInstance *c)
{
    Model &m = model_of(c);
    Data &d = data_of(c);
    char reason[REASON_CAPACITY];
    for (int i = 0; i < N; i++)
        d.q_prev[i] = encoder_angle(m.settings, i, c->reals[VR_q_meas_1 + i]);
    if (m.settings.trajectory == CIRCLE) circle_ik(m, 0.0, c->reals + VR_q_meas_1, d.q_ik, reason);
    sample(c, c->core->progress.time, reason);
}

/* In Initialization Mode the outputs keep their start values (the model is made at its exit). */
void initial_outputs(CUnitInstance *) {}

fmi2Status do_step(CUnitInstance *c, double t, double h)
{
    Data &d = data_of(c);
    const double Ts = model_of(c).settings.Ts;
    const double end = t + h, tolerance = 1e-9 * Ts;
    const double first = d.next_sample < t - tolerance ? t : d.next_sample;
    if ((end - tolerance - first) / Ts >= MAX_SAMPLES_PER_STEP) {
        fmi2_log(c, fmi2Discard, "logStatusWarning",
                 "%s: the step from t = %.9g s of %g s spans %.3g samples of %g s; at most %.0f "
                 "per doStep: take smaller steps",
                 name_of(c), t, h, (end - first) / Ts, Ts, MAX_SAMPLES_PER_STEP);
        return fmi2Discard;
    }
    const Data start = d; /* a failed step leaves the state and outputs as they were */
    double outputs[7 * N];
    std::memcpy(outputs, c->reals + VR_tau_m_ref_1, sizeof outputs);
    static_assert(VR_qd_est_6 - VR_tau_m_ref_1 + 1 == 7 * N, "the outputs are one block");
    char reason[REASON_CAPACITY];
    while (d.next_sample < end - tolerance) {                 /* samples at t0 + k Ts */
        if (d.next_sample < t - tolerance) d.next_sample = t; /* a master skipped samples */
        if (!sample(c, d.next_sample, reason)) {
            d = start;
            std::memcpy(c->reals + VR_tau_m_ref_1, outputs, sizeof outputs);
            LOG_ERROR(c, "%s: %s", name_of(c), reason);
            return fmi2_fail(c, fmi2Error);
        }
    }
    return fmi2OK;
}

}  // namespace

extern "C" const CUnit CUNIT = {
    .vars = CONTROLLER_CUNIT_VARIABLES,
    .data_size = sizeof(Data),
    CUNIT_CALLBACKS,
    .create = create,
    .destroy = destroy,
};
