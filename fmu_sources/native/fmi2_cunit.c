/*
 * FMI 2.0 Co-Simulation front end of the project's C units (the mechanics, the drives, the
 * drivetrains, the playback): the FMI 2.0 functions on the front ends' shared core
 * (cunit_core.c: the calling sequence, the checks, the state block; see fmi2_cunit.h). What it
 * shares with the Python units' front end (shim/fmi2_python.c): fmi2_common.c.
 *
 * All state lives in the instance (one block of plain memory, so fmi2GetFMUstate is a copy):
 * any number of instances coexist in a process.
 */
#include "cunit_core.h"
#include "fmi2Functions.h"

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)fmuGUID;
    (void)visible;
    return cunit_new(sizeof(CUnitInstance), "fmi2Instantiate", instanceName, fmuType, functions,
                     loggingOn, fmuResourceLocation);
}

void fmi2FreeInstance(fmi2Component component)
{
    if (fmi2_is_live(component)) cunit_free(component);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    return fmi2_setup_experiment(component, startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return cunit_enter_initialization(c, "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return cunit_exit_initialization(c, "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) { return cunit_terminate(c, "fmi2Terminate"); }

fmi2Status fmi2Reset(fmi2Component c) { return cunit_reset(c, "fmi2Reset"); }

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    (void)noSetPrior;
    return cunit_do_step(c, "fmi2DoStep", t, h);
}

/* --------------------------------------------------------------- variables -- */

/* fmi2GetReal, fmi2SetReal, ... fmi2SetString on the core's functions of the type */
#define FMI2_GET_SET(name, suffix, type)                                                           \
    fmi2Status fmi2Get##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,           \
                             type value[])                                                         \
    {                                                                                              \
        return cunit_get_##suffix(c, "fmi2Get" #name, vr, nvr, value);                             \
    }                                                                                              \
                                                                                                   \
    fmi2Status fmi2Set##name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,           \
                             const type value[])                                                   \
    {                                                                                              \
        return cunit_set_##suffix(c, "fmi2Set" #name, vr, nvr, value);                             \
    }
CUNIT_VALUE_TYPES(FMI2_GET_SET)
#undef FMI2_GET_SET

/* ------------------------------------------------------------ FMU state -- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    return cunit_get_state(c, "fmi2GetFMUstate", s);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    return cunit_set_state(c, "fmi2SetFMUstate", s);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    return cunit_free_state(c, "fmi2FreeFMUstate", s);
}
