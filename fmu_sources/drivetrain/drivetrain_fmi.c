/*
 * The drivetrain units, rigid and elastic, on the C units' FMI 2.0 front end
 * (native/fmi2_cunit.c): their variables, parameter checks, initialization, outputs and step.
 *
 * Not compiled on its own: rigid.c and elastic.c include it after their generated variable
 * header (drivetrain_vars.h, drivetrain_elastic_vars.h from the tables of
 * fmu_sources/drivetrain) with UNIT_ELASTIC and UNIT_CUNIT_VARIABLES mapped onto the header's.
 * The physics is drivetrain_core.c (a port of cosim/drivetrain.py and cosim/friction.py).
 *
 * Parameter checks: the ranges of the table (min, max of every parameter and input) are the
 * front end's, on set; here only what a range cannot say: T_brk >= T_C (check_friction, also
 * for the tunable friction data set while stepping). friction_model is an Enumeration whose
 * values (the generated FRICTIONMODEL_*) the front end keeps to its items.
 *
 * Rigid (drivetrain): algebraic. tau_j = eta n tau_m - T_f(qd) (n tau_m / eta - T_f when the
 * load drives the motor), theta_m = n q, omega_m = n qd; the outputs follow the inputs at once
 * (direct feedthrough).
 * Elastic (drivetrain_elastic): the rotors (J_m) are the state; fmi2DoStep is
 * ElasticGear.communication_step: first the rotors take the impulse they missed in the last
 * step, when they saw the joint move at its start speed while it went to the (q, qd) now set
 * (elastic_missed_impulse: action = reaction over every step), then they are integrated over
 * [t, t + h) with tau_m held and the joint moving as q + qd (time since t), `substeps` ROS2
 * sub-steps; tau_j = k (theta_m/n - q) + d (omega_m/n - qd) of the rotors' mean state over
 * the step. At the exit of initialization the rotors start in static balance with the motor
 * torque: theta_m = n (q + eta n tau_m / k), omega_m = n qd.
 *
 * Both hand over the joint state they took tau_j and its slopes about (q_lin, qd_lin: the q,
 * qd inputs; lin_given = 1), so that the mechanics linearises about the same point under any
 * master.
 *
 * Direct feedthrough, lazily: fmi2SetReal marks the outputs stale when an input (or a tunable
 * friction parameter) changes; the next fmi2GetReal recomputes them from the inputs and the
 * rotor state as they are (update_outputs), like the Python units' update_outputs. In
 * Initialization Mode every fmi2GetReal computes the initial outputs from the parameters and
 * inputs as they are.
 */
#ifndef UNIT_ELASTIC
#error "drivetrain_fmi.c is included by rigid.c or elastic.c, which define the unit"
#endif

#include <math.h>
#include <string.h>

#include "fmi2_cunit.h"
#include "drivetrain_core.h"

#define N_JOINTS 6

CUNIT_CHECK_KINDS();
_Static_assert(VR_n_6 == VR_n_1 + 5 && VR_eta_6 == VR_eta_1 + 5 && VR_T_brk_6 == VR_T_brk_1 + 5 &&
                   VR_w_brk_6 == VR_w_brk_1 + 5 && VR_T_C_6 == VR_T_C_1 + 5 &&
                   VR_f_v_6 == VR_f_v_1 + 5 && VR_tau_m_6 == VR_tau_m_1 + 5 &&
                   VR_q_6 == VR_q_1 + 5 && VR_qd_6 == VR_qd_1 + 5 && VR_tau_j_6 == VR_tau_j_1 + 5 &&
                   VR_dtau_dq_6 == VR_dtau_dq_1 + 5 && VR_dtau_dqd_6 == VR_dtau_dqd_1 + 5 &&
                   VR_theta_m_6 == VR_theta_m_1 + 5 && VR_omega_m_6 == VR_omega_m_1 + 5 &&
                   VR_tau_friction_6 == VR_tau_friction_1 + 5 &&
                   VR_friction_T_brk_6 == VR_friction_T_brk_1 + 5 &&
                   VR_friction_w_brk_6 == VR_friction_w_brk_1 + 5 &&
                   VR_friction_T_C_6 == VR_friction_T_C_1 + 5 &&
                   VR_friction_f_v_6 == VR_friction_f_v_1 + 5 && VR_q_lin_6 == VR_q_lin_1 + 5 &&
                   VR_qd_lin_6 == VR_qd_lin_1 + 5,
               "array variables must have consecutive value references");
#if UNIT_ELASTIC
_Static_assert(VR_J_m_6 == VR_J_m_1 + 5 && VR_k_6 == VR_k_1 + 5 && VR_d_6 == VR_d_1 + 5,
               "array variables must have consecutive value references");
#endif

/* The unit's own data (in the instance's state block; zero at a reset). */
typedef struct {
    int model; /* the friction law (drivetrain_core.h FRICTION_*) of friction_model */
#if UNIT_ELASTIC
    double theta_m[N_JOINTS], omega_m[N_JOINTS];     /* the rotors: rad, rad/s (motor side) */
    double theta_bar[N_JOINTS], omega_bar[N_JOINTS]; /* their mean over the last step */
    int stepped; /* 1 after the first step: q_last, qd_last (rad, rad/s), h_last (s) hold the
                  * joint at the last step's start and its size (RotorState.last_step) */
    double q_last[N_JOINTS], qd_last[N_JOINTS], h_last;
#endif
} Data;

static Data *data_of(CUnitInstance *c) { return c->data; }

/* The friction law (drivetrain_core.h) of the friction_model Enumeration's value. */
static int friction_law_of(int friction_model)
{
    switch (friction_model) {
    case FRICTIONMODEL_COULOMB_VISCOUS:
        return FRICTION_COULOMB_VISCOUS;
    case FRICTIONMODEL_STRIBECK:
        return FRICTION_STRIBECK;
    default:
        return FRICTION_NONE; /* FRICTIONMODEL_NONE: the front end sets no other value */
    }
}

/* ------------------------------------------------------------ data and outputs -- */

/* Joint k's friction data, as the parameters are now (tunable: they take effect at once). */
static Friction friction_of(const double *r, int k)
{
    Friction f = {r[VR_T_brk_1 + k], r[VR_w_brk_1 + k], r[VR_T_C_1 + k], r[VR_f_v_1 + k]};
    return f;
}

/* The joint state the outputs were taken about (the q, qd inputs as they are), for the
 * mechanics to linearise tau_j about the same point (docs/architecture.md, Coupling). */
static void publish_linearisation_point(double *r)
{
    for (int k = 0; k < N_JOINTS; k++) {
        r[VR_q_lin_1 + k] = r[VR_q_1 + k];
        r[VR_qd_lin_1 + k] = r[VR_qd_1 + k];
    }
    r[VR_lin_given] = 1.0;
}

#if UNIT_ELASTIC

static ElasticJoint joint_of(CUnitInstance *c, int k)
{
    const double *r = c->reals;
    ElasticJoint j = {r[VR_n_1 + k], r[VR_eta_1 + k],   r[VR_J_m_1 + k],  r[VR_k_1 + k],
                      r[VR_d_1 + k], data_of(c)->model, friction_of(r, k)};
    return j;
}

/* The outputs from the rotor state and the inputs as they are (ElasticSlave._publish). */
static void publish(CUnitInstance *c)
{
    const Data *d = data_of(c);
    double *r = c->reals;
    double p_friction = 0.0, e_rotor = 0.0, e_spring = 0.0;
    for (int k = 0; k < N_JOINTS; k++) {
        const ElasticJoint j = joint_of(c, k);
        const double theta_m = d->theta_m[k], omega_m = d->omega_m[k], q = r[VR_q_1 + k];
        double d_theta, d_omega, tau_j, tau_f;
        /* the torque of the rotors' mean state over the step (see do_step) */
        elastic_rotor_accel(&j, r[VR_tau_m_1 + k], d->theta_bar[k], d->omega_bar[k], q,
                            r[VR_qd_1 + k], &d_theta, &d_omega, &tau_j, &tau_f);
        r[VR_tau_j_1 + k] = tau_j;
        r[VR_dtau_dq_1 + k] = -j.k;
        r[VR_dtau_dqd_1 + k] = -j.d;
        r[VR_theta_m_1 + k] = theta_m;
        r[VR_omega_m_1 + k] = omega_m;
        r[VR_tau_friction_1 + k] = tau_f;
        p_friction += tau_f * (d->omega_bar[k] / j.n);
        e_rotor += j.J_m * (omega_m * omega_m);
        const double windup = theta_m / j.n - q;
        e_spring += j.k * (windup * windup);
    }
    r[VR_p_friction] = p_friction;
    r[VR_e_rotor] = 0.5 * e_rotor;
    r[VR_e_spring] = 0.5 * e_spring;
    publish_linearisation_point(r);
}

/* The rotors in static balance with the motor torque: windup eta n tau_m / k, at the joint's
 * speed (ElasticSlave.exit_initialization_mode). */
static void static_balance(CUnitInstance *c)
{
    Data *d = data_of(c);
    const double *r = c->reals;
    for (int k = 0; k < N_JOINTS; k++) {
        const double n = r[VR_n_1 + k];
        const double tau_static = r[VR_eta_1 + k] * n * r[VR_tau_m_1 + k];
        d->theta_m[k] = n * (r[VR_q_1 + k] + tau_static / r[VR_k_1 + k]);
        d->omega_m[k] = n * r[VR_qd_1 + k];
        d->theta_bar[k] = d->theta_m[k];
        d->omega_bar[k] = d->omega_m[k];
    }
}

#else /* rigid */

/* The outputs from the inputs as they are (RigidSlave._publish). e_rotor and e_spring stay 0:
 * the rigid gear stores no energy (the rotor inertia is the mechanics' armature). */
static void publish(CUnitInstance *c)
{
    const int model = data_of(c)->model;
    double *r = c->reals;
    double p_friction = 0.0;
    for (int k = 0; k < N_JOINTS; k++) {
        const Friction f = friction_of(r, k);
        const double qd = r[VR_qd_1 + k];
        RigidOut o;
        rigid_output(r[VR_n_1 + k], r[VR_eta_1 + k], model, &f, r[VR_tau_m_1 + k], r[VR_q_1 + k],
                     qd, &o);
        r[VR_tau_j_1 + k] = o.tau_j;
        r[VR_dtau_dq_1 + k] = o.dtau_dq;
        r[VR_dtau_dqd_1 + k] = o.dtau_dqd;
        r[VR_theta_m_1 + k] = o.theta_m;
        r[VR_omega_m_1 + k] = o.omega_m;
        r[VR_tau_friction_1 + k] = o.tau_f;
        p_friction += o.tau_f * qd;
        /* the law inside tau_j, for the mechanics (reference.py friction_law) */
        const int has_law = model == FRICTION_COULOMB_VISCOUS || model == FRICTION_STRIBECK;
        r[VR_friction_T_brk_1 + k] = !has_law ? 0.0 : model == FRICTION_STRIBECK ? f.T_brk : f.T_C;
        r[VR_friction_w_brk_1 + k] = has_law ? f.w_brk : 0.0;
        r[VR_friction_T_C_1 + k] = has_law ? f.T_C : 0.0;
        r[VR_friction_f_v_1 + k] = has_law ? f.f_v : 0.0;
    }
    r[VR_p_friction] = p_friction;
    publish_linearisation_point(r);
}

#endif

static void initial_outputs(CUnitInstance *c)
{
    data_of(c)->model = friction_law_of(c->integers[VR_friction_model]);
#if UNIT_ELASTIC
    static_balance(c);
#endif
    publish(c);
}

/* ---------------------------------------------------------- parameter checks -- */

/* The friction data in r (the tunable parameters, each inside its range): the breakaway torque
 * not below the Coulomb torque. 1 if it holds for every joint (every problem logged). */
static int check_friction(CUnitInstance *c, const char *fn, const double *r)
{
    int ok = 1;
    for (int k = 0; k < N_JOINTS; k++) {
        if (r[VR_T_brk_1 + k] >= r[VR_T_C_1 + k]) continue;
        LOG_ERROR(c, "%s: T_brk[%d] = %.17g is below T_C[%d] = %.17g", fn, k + 1, r[VR_T_brk_1 + k],
                  k + 1, r[VR_T_C_1 + k]);
        ok = 0;
    }
    return ok;
}

/* Check the rule of the friction data and take the friction law; 1 if it holds. */
static int load_parameters(CUnitInstance *c)
{
    data_of(c)->model = friction_law_of(c->integers[VR_friction_model]);
    return check_friction(c, "fmi2ExitInitializationMode", c->reals);
}

/* ------------------------------------------------------- the unit's callbacks -- */

static void initialize(CUnitInstance *c)
{
#if UNIT_ELASTIC
    static_balance(c);
#endif
    publish(c);
    fmi2_log(c, fmi2OK, "logEvents",
             "fmi2ExitInitializationMode: %s drivetrain, %d joints, "
             "friction %s",
             UNIT_ELASTIC ? "elastic" : "rigid", N_JOINTS,
             FRICTIONMODEL_ITEMS[c->integers[VR_friction_model]]);
}

static fmi2Status do_step(CUnitInstance *c, double t, double h)
{
#if UNIT_ELASTIC
    /* ElasticGear.communication_step: the impulse missed in the last step, then the rotors
     * over [t, t + h) with tau_m held, the joint moving as q + qd (time since t) */
    Data *d = data_of(c);
    const double *r = c->reals;
    double theta_m[N_JOINTS], omega_m[N_JOINTS], omega_start[N_JOINTS];
    for (int k = 0; d->stepped && k < N_JOINTS; k++) {
        /* held_joint (cosim/drivetrain.py): inputs held by a slower mechanics */
        const int moved = fabs(d->qd_last[k]) * d->h_last > 1e-12 * (1.0 + fabs(d->q_last[k]));
        if (moved && r[VR_q_1 + k] == d->q_last[k]) {
            LOG_ERROR(c,
                      "fmi2DoStep at t = %.9g s: q[%d] did not change over the last step "
                      "(h = %g s) although qd[%d] = %.6g rad/s: the joint inputs are held, so "
                      "the mechanics steps slower than this unit; step the mechanics at this "
                      "unit's rate",
                      t, k + 1, d->h_last, k + 1, d->qd_last[k]);
            c->core->progress.state = ST_STEP_FAILED;
            return fmi2Error;
        }
    }
    for (int k = 0; k < N_JOINTS; k++) {
        const ElasticJoint j = joint_of(c, k);
        theta_m[k] = d->theta_m[k];
        omega_m[k] = d->omega_m[k];
        if (d->stepped) /* the last step's joint start against where it went: (q, qd) now */
            omega_m[k] += elastic_missed_impulse(&j, d->q_last[k], d->qd_last[k], r[VR_q_1 + k],
                                                 r[VR_qd_1 + k], d->h_last) /
                          (j.n * j.eta * j.J_m);
        omega_start[k] = omega_m[k];
        d->q_last[k] = r[VR_q_1 + k];
        d->qd_last[k] = r[VR_qd_1 + k];
        elastic_step(&j, &theta_m[k], &omega_m[k], r[VR_tau_m_1 + k], r[VR_q_1 + k], r[VR_qd_1 + k],
                     h, c->integers[VR_substeps]);
        if (!(isfinite(theta_m[k]) && isfinite(omega_m[k]))) {
            LOG_ERROR(c,
                      "fmi2DoStep: rotor state of joint %d became non-finite in the step "
                      "from t = %.9g s",
                      k + 1, t);
            c->core->progress.state = ST_STEP_FAILED;
            return fmi2Error;
        }
    }
    /* the link feels the spring over the whole step the mechanics takes next: hand it the
     * torque of the rotors' mean state over the step (trapezoid); the end state would lead by
     * half a step, a negative damping k h / 2 (first-order coupling) */
    for (int k = 0; k < N_JOINTS; k++) {
        d->theta_bar[k] = 0.5 * (d->theta_m[k] + theta_m[k]);
        d->omega_bar[k] = 0.5 * (omega_start[k] + omega_m[k]);
    }
    d->stepped = 1;
    d->h_last = h;
    memcpy(d->theta_m, theta_m, sizeof theta_m);
    memcpy(d->omega_m, omega_m, sizeof omega_m);
#else
    (void)t;
    (void)h;
#endif
    /* the outputs from the inputs as they are (rigid: algebraic, nothing to integrate) */
    publish(c);
    return fmi2OK;
}

const CUnit CUNIT = {
    .vars = UNIT_CUNIT_VARIABLES,
    .data_size = sizeof(Data),
    CUNIT_CALLBACKS,
    .update_outputs = publish,
    .check_tunable = check_friction,
};
