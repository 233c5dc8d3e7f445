/*
 * FMI 3.0 Co-Simulation front end of the project's C units: the FMI 3.0 functions on the same
 * core as the FMI 2.0 front end (cunit_core.c), so a unit's code (its CUnit) serves both.
 *
 * The FMI 3.0 variables are the unit's table with each vector() group as one array (q, not
 * q[1]..q[6]); the generated header cunit_fmi3_vars.h (fmu_sources/variables_fmi3.py) maps
 * each FMI 3.0 value reference (1..CUNIT3_N_VARS; 0 is the independent variable time) to its
 * FMI 2.0 value references in the unit's table, which the core's functions take. Types:
 * Float64 = the table's Reals, Int32 = its Integers, Enumeration (fmi3Get/SetInt64) = its
 * Enumerations, Boolean, String; every other type's functions find no variable.
 *
 * The log callback of FMI 3.0 takes the message as it is: the core's printf-style logger
 * (fmi2_log, which doubles every '%') is pointed at `log_message`, which undoes that and says
 * the FMI 3.0 names of the functions the units' messages name (fmi2DoStep -> fmi3DoStep).
 * fmi2_common.c is compiled with CUNIT_FMI3: this binary exports FMI 3.0's functions only.
 */
#include <limits.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cunit_core.h"
#include "fmi3Functions.h"

/* One FMI 3.0 variable: its base type in the unit's table, its FMI 3.0 type, its number of
 * elements and where their FMI 2.0 value references start in CUNIT3_INDEX. */
typedef struct {
    int base, type, count, first;
} CUnit3Var;
enum { BASE_REAL, BASE_INTEGER, BASE_BOOLEAN, BASE_STRING };
enum { T_FLOAT64, T_INT32, T_ENUMERATION, T_BOOLEAN, T_STRING };
static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Enumeration", "Boolean", "String"};

#include "cunit_fmi3_vars.h" /* CUNIT3_N_VARS, CUNIT3_VARS[], CUNIT3_INDEX[] */

CUNIT_STATIC_ASSERT(sizeof(fmi3Int32) == sizeof(fmi2Integer), "fmi3Int32 is fmi2Integer");
CUNIT_STATIC_ASSERT((int)fmi3OK == (int)fmi2OK && (int)fmi3Discard == (int)fmi2Discard &&
                        (int)fmi3Error == (int)fmi2Error && (int)fmi3Fatal == (int)fmi2Fatal,
                    "the status codes of FMI 2.0 and 3.0 are the same numbers");

typedef struct {
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment environment;
} Logger;

/* The instance: the core's, then what this front end keeps (not state). */
typedef struct {
    CUnitInstance unit;
    Logger *logger;
    fmi2ValueReference *index; /* scratch: the FMI 2.0 value references of one call */
    void *values;              /* scratch: converted values of one call */
    size_t capacity;           /* elements of each scratch array */
} Instance;

/* ------------------------------------------------------------------ logging -- */

static const char *const RENAMED[][2] = {
    {"fmi2DoStep", "fmi3DoStep"},
    {"fmi2ExitInitializationMode", "fmi3ExitInitializationMode"},
    {"fmi2EnterInitializationMode", "fmi3EnterInitializationMode"},
    {"fmi2SetupExperiment", "fmi3EnterInitializationMode"},
    {"fmi2GetReal", "fmi3GetFloat64"},
    {"fmi2SetReal", "fmi3SetFloat64"},
    {"fmi2GetInteger", "fmi3GetInt32"},
    {"fmi2SetInteger", "fmi3SetInt32"},
    {"fmi2GetBoolean", "fmi3GetBoolean"},
    {"fmi2SetBoolean", "fmi3SetBoolean"},
    {"fmi2GetString", "fmi3GetString"},
    {"fmi2SetString", "fmi3SetString"},
    {"fmi2GetFMUstate", "fmi3GetFMUState"},
    {"fmi2SetFMUstate", "fmi3SetFMUState"},
};

/* The FMI 2.0 logger the core calls: `message` has every '%' doubled (it is a printf format
 * for FMI 2.0 hosts); FMI 3.0's callback gets the text itself, with FMI 3.0's names. */
static void log_message(fmi2ComponentEnvironment environment, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    (void)name;
    const Logger *logger = environment;
    if (!logger || !logger->log) return;
    char text[4096];
    size_t j = 0;
    for (size_t i = 0; message && message[i] && j < sizeof text - 40; i++) {
        if (message[i] == '%' && message[i + 1] == '%') i++;
        size_t n_renamed = sizeof RENAMED / sizeof RENAMED[0], k = 0;
        for (; message[i] == 'f' && k < n_renamed; k++) {
            const size_t len = strlen(RENAMED[k][0]);
            const char after = message[i + len];
            if (strncmp(message + i, RENAMED[k][0], len) == 0 &&
                !(after == '_' || (after >= 'A' && after <= 'Z') || (after >= 'a' && after <= 'z')))
                break;
        }
        if (message[i] == 'f' && k < n_renamed) {
            j += (size_t)snprintf(text + j, sizeof text - j, "%s", RENAMED[k][1]);
            i += strlen(RENAMED[k][0]) - 1;
            continue;
        }
        text[j++] = message[i];
    }
    text[j] = '\0';
    logger->log(logger->environment, (fmi3Status)status, category, text);
}

/* -------------------------------------------------------------- the values -- */

static int ensure_capacity(Instance *c, size_t n)
{
    if (n <= c->capacity) return 1;
    fmi2ValueReference *index = realloc(c->index, n * sizeof *index);
    if (index) c->index = index;
    void *values = index ? realloc(c->values, n * sizeof(int64_t)) : NULL;
    if (values) c->values = values;
    if (!index || !values) {
        LOG_ERROR(c, "out of memory");
        return 0;
    }
    c->capacity = n;
    return 1;
}

/* The FMI 2.0 value references of the FMI 3.0 variables vr[] (all of FMI 3.0 type `type`) in
 * c->index; their number (nValues must be it), or -1, logged. */
static long expand(Instance *c, const char *fn, int type, const fmi3ValueReference vr[], size_t nvr,
                   size_t n_values)
{
    if (nvr && !vr) {
        LOG_ERROR(c, "%s: NULL value reference array for %zu variables", fn, nvr);
        return -1;
    }
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] < 1 || vr[i] > CUNIT3_N_VARS || CUNIT3_VARS[vr[i] - 1].type != type) {
            LOG_ERROR(c, "%s: value reference %u is not a %s variable of this FMU", fn, vr[i],
                      TYPE_NAMES[type]);
            return -1;
        }
        total += (size_t)CUNIT3_VARS[vr[i] - 1].count;
    }
    if (total != n_values) {
        LOG_ERROR(c, "%s: the %zu value references hold %zu values, got nValues = %zu", fn, nvr,
                  total, n_values);
        return -1;
    }
    if (!ensure_capacity(c, total ? total : 1)) return -1;
    size_t at = 0;
    for (size_t i = 0; i < nvr; i++) {
        const CUnit3Var *v = &CUNIT3_VARS[vr[i] - 1];
        for (int k = 0; k < v->count; k++)
            c->index[at++] = (fmi2ValueReference)CUNIT3_INDEX[v->first + k];
    }
    return (long)total;
}

/* A type of which this FMU has no variables: any value reference is unknown. */
static fmi3Status no_variables(fmi3Instance instance, const char *fn, size_t nvr)
{
    if (nvr == 0) return fmi3OK;
    LOG_ERROR(instance, "%s: this FMU has no variables of that type", fn);
    return fmi3Error;
}

/* ------------------------------------------------------------------ FMI API -- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)nCategories;
    (void)categories;
    return (fmi3Status)fmi2_set_debug_logging(instance, "fmi3SetDebugLogging", loggingOn);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instantiationToken, (void)visible, (void)eventModeUsed, (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables, (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    Logger *logger = malloc(sizeof *logger);
    if (!logger) return NULL;
    logger->log = logMessage;
    logger->environment = instanceEnvironment;
    const fmi2CallbackFunctions callbacks = {.logger = log_message, .componentEnvironment = logger};
    Instance *c =
        (Instance *)cunit_new(sizeof(Instance), "fmi3InstantiateCoSimulation", instanceName,
                              fmi2CoSimulation, &callbacks, loggingOn, resourcePath);
    if (!c) {
        free(logger);
        return NULL;
    }
    c->logger = logger;
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String token,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName, (void)token, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage)
        logMessage(environment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: only Co-Simulation is supported");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String token, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment environment, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName, (void)token, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(environment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: only Co-Simulation is supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    if (!fmi2_is_live(instance)) return;
    Instance *c = instance;
    Logger *logger = c->logger;
    free(c->index);
    free(c->values);
    cunit_free(instance);
    free(logger);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined, (void)tolerance;
    if (!fmi2_allowed(instance, "fmi3EnterInitializationMode", ST_INSTANTIATED)) return fmi3Error;
    const fmi2Status status = fmi2_setup_experiment(instance, startTime, stopTimeDefined, stopTime);
    if (status != fmi2OK) return (fmi3Status)status;
    return (fmi3Status)cunit_enter_initialization(instance, "fmi3EnterInitializationMode");
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return (fmi3Status)cunit_exit_initialization(instance, "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    return (fmi3Status)cunit_terminate(instance, "fmi3Terminate");
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    return (fmi3Status)cunit_reset(instance, "fmi3Reset");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!fmi2_allowed(instance, "fmi3DoStep", ST_STEP_COMPLETE)) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        LOG_ERROR(instance, "fmi3DoStep: NULL output argument");
        return fmi3Error;
    }
    *eventHandlingNeeded = *terminateSimulation = *earlyReturn = fmi3False;
    const fmi2Status status =
        cunit_do_step(instance, "fmi3DoStep", currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = ((CUnitInstance *)instance)->core->progress.time;
    return (fmi3Status)status;
}

/* No events ever (hasEventMode is false): for an importer that uses Event Mode all the same,
 * the calls of an Event Mode change nothing. */
fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return fmi2_allowed(instance, "fmi3EnterEventMode", ST_STEP_COMPLETE) ? fmi3OK : fmi3Error;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    return fmi2_allowed(instance, "fmi3EnterStepMode", ST_STEP_COMPLETE) ? fmi3OK : fmi3Error;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    if (!fmi2_allowed(instance, "fmi3UpdateDiscreteStates", ST_STEP_COMPLETE)) return fmi3Error;
    fmi3Boolean *flags[] = {discreteStatesNeedUpdate, terminateSimulation,
                            nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged,
                            nextEventTimeDefined};
    for (size_t k = 0; k < sizeof flags / sizeof flags[0]; k++)
        if (flags[k]) *flags[k] = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---------------------------------------------------------- typed get/set -- */

/* The number of values of FMI 3.0 variable vr (0 for a value reference it does not have). */
static size_t count_of(fmi3ValueReference vr)
{
    return vr >= 1 && vr <= CUNIT3_N_VARS ? (size_t)CUNIT3_VARS[vr - 1].count : 0;
}

/* fmi3GetFloat64 of value references among which is time (0): one variable at a time. */
static fmi3Status get_with_time(Instance *c, const char *fn, const fmi3ValueReference vr[],
                                size_t nvr, fmi3Float64 values[], size_t nValues)
{
    if (!fmi2_values_allowed(c, fn, ST_ANY, vr, values, nvr)) return fmi3Error;
    size_t at = 0;
    for (size_t k = 0; k < nvr; k++) {
        const size_t n = vr[k] == 0 ? 1 : count_of(vr[k]);
        if (at + n > nValues) break;
        if (vr[k] == 0) {
            values[at++] = c->unit.core->progress.time;
            continue;
        }
        if (expand(c, fn, T_FLOAT64, vr + k, 1, n) < 0) return fmi3Error;
        const fmi2Status status = cunit_get_reals(&c->unit, fn, c->index, n, values + at);
        if (status > fmi2Warning) return (fmi3Status)status;
        at += n;
    }
    size_t total = 0;
    for (size_t k = 0; k < nvr; k++) total += vr[k] == 0 ? 1 : count_of(vr[k]);
    if (total != nValues) {
        LOG_ERROR(c, "%s: the %zu value references hold %zu values, got nValues = %zu", fn, nvr,
                  total, nValues);
        return fmi3Error;
    }
    return fmi3OK;
}

/* An FMI 3.0 accessor `function` of the table's type `t`: the statements after the comma run
 * with `n` values at the instance's value references `c->index` (`fn` the function's name). */
#define FMI3_ACCESSOR(function, type, t, ...)                                                      \
    fmi3Status function(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,          \
                        type values[], size_t nValues)                                             \
    {                                                                                              \
        Instance *c = instance;                                                                    \
        const char *fn = #function;                                                                \
        const long n = expand(c, fn, t, vr, nvr, nValues);                                         \
        if (n < 0) return fmi3Error;                                                               \
        __VA_ARGS__                                                                                \
    }

/* ... whose values pass to the core's `core` as they are (as its C type `core_type`) */
#define DIRECT_ACCESSOR(function, type, t, core, core_type)                                        \
    FMI3_ACCESSOR(                                                                                 \
        function, type, t,                                                                         \
        return (fmi3Status)core(instance, fn, c->index, (size_t)n, (core_type *)values);)

/* ... a getter whose values come from the core's `core` (of C type `core_type`, through the
 * instance's buffer), each `got[k]` converted by `convert` */
#define CONVERTING_GETTER(function, type, t, core, core_type, convert)                             \
    FMI3_ACCESSOR(                                                                                 \
        function, type, t,                                                                         \
        if (n && !values) return (fmi3Status)core(instance, fn, c->index, 1, NULL); /* logs */     \
        core_type *got = c->values;                                                                \
        const fmi2Status status = core(instance, fn, c->index, (size_t)n, got);                    \
        for (long k = 0; status <= fmi2Warning && k < n; k++) values[k] = convert;                 \
        return (fmi3Status)status;)

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    Instance *c = instance;
    for (size_t i = 0; vr && i < nvr; i++)
        if (vr[i] == 0) return get_with_time(c, "fmi3GetFloat64", vr, nvr, values, nValues);
    const long n = expand(c, "fmi3GetFloat64", T_FLOAT64, vr, nvr, nValues);
    if (n < 0) return fmi3Error;
    return (fmi3Status)cunit_get_reals(instance, "fmi3GetFloat64", c->index, (size_t)n, values);
}

DIRECT_ACCESSOR(fmi3SetFloat64, const fmi3Float64, T_FLOAT64, cunit_set_reals, const fmi2Real)
DIRECT_ACCESSOR(fmi3GetInt32, fmi3Int32, T_INT32, cunit_get_integers, fmi2Integer)
DIRECT_ACCESSOR(fmi3SetInt32, const fmi3Int32, T_INT32, cunit_set_integers, const fmi2Integer)
DIRECT_ACCESSOR(fmi3GetString, fmi3String, T_STRING, cunit_get_strings, fmi2String)
DIRECT_ACCESSOR(fmi3SetString, const fmi3String, T_STRING, cunit_set_strings, const fmi2String)

/* Enumerations move through fmi3Get/SetInt64; the table holds them as Integers. */
CONVERTING_GETTER(fmi3GetInt64, fmi3Int64, T_ENUMERATION, cunit_get_integers, fmi2Integer, got[k])
CONVERTING_GETTER(fmi3GetBoolean, fmi3Boolean, T_BOOLEAN, cunit_get_booleans, fmi2Boolean,
                  got[k] != fmi2False)

fmi3Status fmi3SetInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int64 values[], size_t nValues)
{
    Instance *c = instance;
    const char *fn = "fmi3SetInt64";
    const long n = expand(c, fn, T_ENUMERATION, vr, nvr, nValues);
    if (n < 0) return fmi3Error;
    if (n && !values) return (fmi3Status)cunit_set_integers(instance, fn, c->index, 1, NULL);
    const CUnitVariables *v = &c->unit.unit->vars;
    fmi2Integer *narrow = c->values;
    for (long k = 0; k < n; k++) {
        if (values[k] < INT_MIN || values[k] > INT_MAX) { /* beyond any of its items */
            const int vr2 = (int)c->index[k];
            LOG_ERROR(c, "%s: %s = %lld: expected %d..%d", fn, v->integer_names[vr2],
                      (long long)values[k], v->integer_min ? v->integer_min[vr2] : INT_MIN,
                      v->integer_max ? v->integer_max[vr2] : INT_MAX);
            return fmi3Error;
        }
        narrow[k] = (fmi2Integer)values[k];
    }
    return (fmi3Status)cunit_set_integers(instance, fn, c->index, (size_t)n, narrow);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    Instance *c = instance;
    const long n = expand(c, "fmi3SetBoolean", T_BOOLEAN, vr, nvr, nValues);
    if (n < 0) return fmi3Error;
    if (n && !values)
        return (fmi3Status)cunit_set_booleans(instance, "fmi3SetBoolean", c->index, 1, NULL);
    fmi2Boolean *wide = c->values;
    for (long k = 0; k < n; k++) wide[k] = values[k] ? fmi2True : fmi2False;
    return (fmi3Status)cunit_set_booleans(instance, "fmi3SetBoolean", c->index, (size_t)n, wide);
}

/* The types of which the units have no variables. */
#define NO_VARIABLES(TYPE, CTYPE)                                                                  \
    fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,     \
                             CTYPE values[], size_t nValues)                                       \
    {                                                                                              \
        (void)vr, (void)values, (void)nValues;                                                     \
        return no_variables(instance, "fmi3Get" #TYPE, nvr);                                       \
    }                                                                                              \
    fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,     \
                             const CTYPE values[], size_t nValues)                                 \
    {                                                                                              \
        (void)vr, (void)values, (void)nValues;                                                     \
        return no_variables(instance, "fmi3Set" #TYPE, nvr);                                       \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return no_variables(instance, "fmi3GetBinary", nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)vr, (void)valueSizes, (void)values, (void)nValues;
    return no_variables(instance, "fmi3SetBinary", nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)vr, (void)values;
    return no_variables(instance, "fmi3GetClock", nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)vr, (void)values;
    return no_variables(instance, "fmi3SetClock", nvr);
}

/* ------------------------------------------------------------ FMU state -- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    return (fmi3Status)cunit_get_state(instance, "fmi3GetFMUState", state);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    return (fmi3Status)cunit_set_state(instance, "fmi3SetFMUState", state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    return (fmi3Status)cunit_free_state(instance, "fmi3FreeFMUState", state);
}

/* ------------------------------------------------------- not supported -- */

#define UNSUPPORTED(...) FMI_UNSUPPORTED(fmi3Status, fmi3Instance, __VA_ARGS__)
#define UNSUPPORTED_0(NAME)                                                                        \
    fmi3Status NAME(fmi3Instance instance) { return (fmi3Status)fmi2_unsupported(instance, #NAME); }

FMI_UNUSED_PARAMETERS_BEGIN
UNSUPPORTED(fmi3SerializedFMUStateSize, fmi3FMUState s, size_t *size)
UNSUPPORTED(fmi3SerializeFMUState, fmi3FMUState s, fmi3Byte b[], size_t size)
UNSUPPORTED(fmi3DeserializeFMUState, const fmi3Byte b[], size_t size, fmi3FMUState *s)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, fmi3ValueReference vr, size_t *n)
UNSUPPORTED(fmi3GetVariableDependencies, fmi3ValueReference dependent, size_t element[],
            fmi3ValueReference independents[], size_t independent_elements[],
            fmi3DependencyKind kinds[], size_t n)
UNSUPPORTED(fmi3GetDirectionalDerivative, const fmi3ValueReference unknowns[], size_t nu,
            const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[], size_t ns,
            fmi3Float64 sensitivity[], size_t nsens)
UNSUPPORTED(fmi3GetAdjointDerivative, const fmi3ValueReference unknowns[], size_t nu,
            const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[], size_t ns,
            fmi3Float64 sensitivity[], size_t nsens)
UNSUPPORTED_0(fmi3EnterConfigurationMode)
UNSUPPORTED_0(fmi3ExitConfigurationMode)
UNSUPPORTED(fmi3GetIntervalDecimal, const fmi3ValueReference vr[], size_t n,
            fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
UNSUPPORTED(fmi3GetIntervalFraction, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
            fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
UNSUPPORTED(fmi3GetShiftDecimal, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[])
UNSUPPORTED(fmi3GetShiftFraction, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
            fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3SetIntervalDecimal, const fmi3ValueReference vr[], size_t n,
            const fmi3Float64 intervals[])
UNSUPPORTED(fmi3SetIntervalFraction, const fmi3ValueReference vr[], size_t n,
            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3SetShiftDecimal, const fmi3ValueReference vr[], size_t n,
            const fmi3Float64 shifts[])
UNSUPPORTED(fmi3SetShiftFraction, const fmi3ValueReference vr[], size_t n,
            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
UNSUPPORTED_0(fmi3EvaluateDiscreteStates)
UNSUPPORTED_0(fmi3EnterContinuousTimeMode)
UNSUPPORTED(fmi3CompletedIntegratorStep, fmi3Boolean no_prior, fmi3Boolean *enter_event,
            fmi3Boolean *terminate)
UNSUPPORTED(fmi3SetTime, fmi3Float64 time)
UNSUPPORTED(fmi3SetContinuousStates, const fmi3Float64 x[], size_t n)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, fmi3Float64 dx[], size_t n)
UNSUPPORTED(fmi3GetEventIndicators, fmi3Float64 z[], size_t n)
UNSUPPORTED(fmi3GetContinuousStates, fmi3Float64 x[], size_t n)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, fmi3Float64 nominals[], size_t n)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, size_t *n)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, size_t *n)
UNSUPPORTED(fmi3GetOutputDerivatives, const fmi3ValueReference vr[], size_t nvr,
            const fmi3Int32 orders[], fmi3Float64 values[], size_t n)
UNSUPPORTED(fmi3ActivateModelPartition, fmi3ValueReference clock, fmi3Float64 time)
FMI_UNUSED_PARAMETERS_END
