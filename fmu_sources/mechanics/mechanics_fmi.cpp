/*
 * The mechanics unit on the C units' FMI 2.0 front end (native/fmi2_cunit.c): its parameter
 * checks, initialization, step and lazily computed outputs (what MechanicsSlave in
 * reference.py does in Python). The step itself is mechanics.cpp, the arm arm_*.cpp.
 *
 * State: q, qd and the work are Real outputs, the rest a step goes on from is the unit's data
 * (StepData: the parameters taken, the last step's interface, the work, the error control's
 * proposal and counter), so fmi2Get/SetFMUstate copy it all; the Stepper (the Pinocchio model
 * and workspaces) is the unit's object, made from the parameters after
 * fmi2ExitInitializationMode and again after fmi2SetFMUstate.
 * qdd, the poses, the flange pose and the energies are lazy outputs: written at the first
 * fmi2GetReal of one of them after a step, from that step's end evaluation (mechanics.cpp).
 */
#include <cmath>
#include <exception>
#include <new>
#include <string>

#include "fmi2_cunit.h"
#include "mechanics.hpp"
#include "mechanics_vars.h"

using mechanics::StepData;
using mechanics::Stepper;

CUNIT_CHECK_KINDS();
static_assert(SOLVER_ROS34PW2 == mechanics::ROS34PW2 && SOLVER_ROS2 == mechanics::ROS2 &&
                  SOLVER_LINEAR_IMPLICIT_EULER == mechanics::LINEAR_IMPLICIT_EULER,
              "the solver Enumeration's values are the step's");
static_assert(VR_link6_quat_4 - VR_qdd_1 + 1 == 6 + 3 + 3 + 7 * 6 && VR_e_pot == VR_e_kin + 2 &&
                  VR_e_rotor == VR_e_kin + 1 && VR_e_kin == VR_link6_quat_4 + 1,
              "the lazy outputs (qdd .. e_pot) have consecutive value references");

namespace {

constexpr int N_LAZY = VR_e_pot - VR_qdd_1 + 1;

/* qdd, ee_pos, ee_zyz, link<k>_pos, link<k>_quat, e_kin, e_rotor, e_pot */
constexpr auto lazy_value_references()
{
    struct {
        int vr[N_LAZY];
    } out{};
    for (int i = 0; i < N_LAZY; i++) out.vr[i] = VR_qdd_1 + i;
    return out;
}
constexpr auto LAZY = lazy_value_references();

StepData *data_of(CUnitInstance *c) { return static_cast<StepData *>(c->data); }
Stepper *stepper_of(CUnitInstance *c) { return static_cast<Stepper *>(c->object); }

/* Every parameter's problem, logged under `fn` when `log`; 1 if none. */
int check_parameters(CUnitInstance *c, const char *fn, bool log)
{
    int ok = 1;
    const std::string robot = mechanics::arm_problem(c->reals);
    if (!robot.empty()) {
        if (log) LOG_ERROR(c, "%s: %s", fn, robot.c_str());
        ok = 0;
    }
    const int solver = c->integers[VR_solver];
    if (solver < 1 || solver > SOLVER_N_ITEMS) {
        if (log)
            LOG_ERROR(c,
                      "%s: solver = %d: expected 1 (ros34pw2), 2 (ros2) or 3 "
                      "(linear_implicit_euler)",
                      fn, solver);
        ok = 0;
    }
    const int substeps = c->integers[VR_substeps];
    if (substeps < 1 || substeps > MECHANICS_INTEGER_MAX[VR_substeps]) {
        if (log)
            LOG_ERROR(c, "%s: substeps = %d: expected 1..%d", fn, substeps,
                      MECHANICS_INTEGER_MAX[VR_substeps]);
        ok = 0;
    }
    const double tolerance = c->reals[VR_tolerance];
    if (!(tolerance >= 0.0) || !std::isfinite(tolerance)) {
        if (log) LOG_ERROR(c, "%s: tolerance = %g: expected a finite value >= 0", fn, tolerance);
        ok = 0;
    }
    return ok;
}

/* The step's parameters into the unit's data (checked). */
void take_parameters(CUnitInstance *c, StepData &d)
{
    d.solver = c->integers[VR_solver];
    d.substeps = c->integers[VR_substeps];
    d.tolerance = c->reals[VR_tolerance];
}

/* A Stepper for the parameters as they are (checked), or NULL with the reason logged. */
Stepper *new_stepper(CUnitInstance *c, const StepData &d)
{
    try {
        return new Stepper(mechanics::arm_create(c->reals, c->booleans[VR_armature] != 0), d);
    } catch (const std::exception &exc) {
        LOG_ERROR(c, "the mechanics' model could not be made: %s", exc.what());
    }
    return nullptr;
}

int load_parameters(CUnitInstance *c)
{
    if (!check_parameters(c, "fmi2ExitInitializationMode", true)) return 0;
    take_parameters(c, *data_of(c));
    return 1;
}

int create(CUnitInstance *c)
{
    c->object = new_stepper(c, *data_of(c));
    return c->object != nullptr;
}

void destroy(CUnitInstance *c) { delete stepper_of(c); }

void initialize(CUnitInstance *c)
{
    stepper_of(c)->start(*data_of(c), c->reals);
    fmi2_log(c, fmi2OK, "logEvents",
             "fmi2ExitInitializationMode: mechanics, 6 joints, "
             "armature %s, solver %s, %d sub-steps, tolerance %g Hz",
             c->booleans[VR_armature] ? "on" : "off", SOLVER_ITEMS[data_of(c)->solver],
             data_of(c)->substeps, data_of(c)->tolerance);
}

/* In Initialization Mode: the outputs at the start from the parameters and inputs as they
 * are (none but q, qd while a parameter is invalid). */
void initial_outputs(CUnitInstance *c)
{
    for (int i = 0; i < mechanics::N; i++) {
        c->reals[VR_q_1 + i] = c->reals[VR_q0_1 + i];
        c->reals[VR_qd_1 + i] = c->reals[VR_qd0_1 + i];
    }
    if (!check_parameters(c, "fmi2GetReal", false)) return;
    StepData d = {};
    take_parameters(c, d);
    if (Stepper *s = new_stepper(c, d)) {
        s->start(d, c->reals);
        delete s;
    }
}

fmi2Status do_step(CUnitInstance *c, double t, double h)
{
    std::string why;
    if (stepper_of(c)->step(*data_of(c), c->reals, h, why) == mechanics::OK) return fmi2OK;
    fmi2_log(c, fmi2Discard, "logStatusDiscard",
             "fmi2DoStep: the step from t = %.9g s (h = %g "
             "s) failed: %s",
             t, h, why.c_str());
    return fmi2Discard;
}

void lazy_outputs(CUnitInstance *c) { stepper_of(c)->publish_derived(*data_of(c), c->reals); }

}  // namespace

extern "C" const CUnit CUNIT = {
    .vars = MECHANICS_CUNIT_VARIABLES,
    .data_size = sizeof(StepData),
    CUNIT_CALLBACKS,
    .create = create,
    .destroy = destroy,
    .lazy_outputs = lazy_outputs,
    .lazy_vrs = LAZY.vr,
    .n_lazy_vrs = N_LAZY,
};
