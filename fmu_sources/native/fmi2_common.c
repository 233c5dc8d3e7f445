/*
 * What the two FMI 2.0 Co-Simulation front ends (native/fmi2_cunit.c, shim/fmi2_python.c)
 * share (see fmi2_common.h): the instance's head, the logging (messages escaped for the
 * printf-style logger; errors always logged), the checks of the calling sequence and of the
 * values set, and the FMI functions both define alike: the platform and version, the debug
 * logging switch, the status queries, and the functions no unit of the project supports
 * (their modelDescription.xml says so).
 */
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_common.h"

/* ------------------------------------------------------------- the instance -- */

/* The instances of this binary not freed yet, so that fmi2FreeInstance of a freed one (a
 * host's double free) is ignored instead of freeing its memory again. */
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
static void **live;
static size_t n_live, live_capacity;

/* the index of c in `live`, or n_live (the lock held) */
static size_t live_index(const void *c)
{
    size_t i = 0;
    while (i < n_live && live[i] != c) i++;
    return i;
}

static int live_add(void *c)
{
    pthread_mutex_lock(&live_lock);
    int ok = 1;
    if (n_live == live_capacity) {
        size_t capacity = live_capacity ? 2 * live_capacity : 8;
        void **grown = realloc(live, capacity * sizeof *live);
        if (grown) {
            live = grown;
            live_capacity = capacity;
        } else {
            ok = 0;
        }
    }
    if (ok) live[n_live++] = c;
    pthread_mutex_unlock(&live_lock);
    return ok;
}

static void live_remove(const void *c)
{
    pthread_mutex_lock(&live_lock);
    size_t i = live_index(c);
    if (i < n_live) live[i] = live[--n_live];
    pthread_mutex_unlock(&live_lock);
}

void *fmi2_new_instance(size_t size, fmi2String instance_name, fmi2Type fmu_type,
                        const fmi2CallbackFunctions *functions, fmi2Boolean logging_on)
{
    if (!functions || !instance_name) return NULL;
    Fmi2Instance *c = calloc(1, size);
    if (!c) return NULL;
    c->cb = *functions;
    c->logging_on = logging_on;
    const size_t n = strlen(instance_name) + 1;
    c->instance_name = malloc(n);
    if (!c->instance_name) {
        free(c);
        return NULL;
    }
    memcpy(c->instance_name, instance_name, n);
    if (fmu_type != fmi2CoSimulation) {
        LOG_ERROR(c, "fmi2Instantiate: only Co-Simulation is supported");
        fmi2_free_instance(c);
        return NULL;
    }
    if (!live_add(c)) {
        LOG_ERROR(c, "fmi2Instantiate: out of memory");
        fmi2_free_instance(c);
        return NULL;
    }
    return c;
}

void fmi2_free_instance(fmi2Component component)
{
    Fmi2Instance *c = component;
    live_remove(c);
    free(c->instance_name);
    free(c);
}

int fmi2_is_live(fmi2Component component)
{
    pthread_mutex_lock(&live_lock);
    size_t i = live_index(component);
    pthread_mutex_unlock(&live_lock);
    return component && i < n_live;
}

/* ----------------------------------------------------------------- logging -- */

/* The logger's message is a format string itself: every '%' is doubled so the text prints
 * verbatim. The text is cut at 2047 characters. */
void fmi2_log(fmi2Component component, fmi2Status status, const char *category, const char *fmt,
              ...)
{
    Fmi2Instance *c = component;
    if (!c || (status == fmi2OK && !c->logging_on) || !c->cb.logger) return;
    char text[2048], escaped[4100];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    size_t j = 0;
    for (size_t i = 0; text[i] && j < sizeof escaped - 2; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    c->cb.logger(c->cb.componentEnvironment, c->instance_name, status, category, escaped);
}

/* ------------------------------------------------------------------ checks -- */

int fmi2_allowed(fmi2Component component, const char *fn, int mask)
{
    Fmi2Instance *c = component;
    if (!c) return 0;
    if (c->progress->state & mask) return 1;
    LOG_ERROR(c, "%s: illegal call sequence (state %d)", fn, c->progress->state);
    return 0;
}

int fmi2_values_allowed(fmi2Component component, const char *fn, int mask, const void *vr,
                        const void *values, size_t nvr)
{
    if (!fmi2_allowed(component, fn, mask)) return 0;
    if (nvr == 0 || (vr && values)) return 1;
    LOG_ERROR((Fmi2Instance *)component, "%s: NULL %s array for %zu variables", fn,
              vr ? "value" : "value reference", nvr);
    return 0;
}

fmi2Status fmi2_fail(fmi2Component component, fmi2Status status)
{
    Fmi2Instance *c = component;
    if (status == fmi2Error || status == fmi2Fatal) c->progress->state = ST_ERROR;
    return status;
}

fmi2Status fmi2_setup_experiment(fmi2Component component, fmi2Real start_time,
                                 fmi2Boolean stop_time_defined, fmi2Real stop_time)
{
    Fmi2Instance *c = component;
    if (!fmi2_allowed(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(start_time)) {
        LOG_ERROR(c, "fmi2SetupExperiment: startTime = %g: expected a finite time", start_time);
        return fmi2Error;
    }
    if (stop_time_defined && !(isfinite(stop_time) && stop_time >= start_time)) {
        LOG_ERROR(c,
                  "fmi2SetupExperiment: stopTime = %g: expected a finite time not before "
                  "startTime = %g",
                  stop_time, start_time);
        return fmi2Error;
    }
    c->progress->time = start_time;
    c->progress->stop_time = stop_time_defined ? stop_time : NAN;
    return fmi2OK;
}

/* |a - b| within rounding of the times involved (communication points are sums of steps) */
static int same_time(double a, double b)
{
    const double scale = fabs(b) > 1.0 ? fabs(b) : 1.0;
    return fabs(a - b) <= 1e-9 * scale;
}

int fmi2_step_allowed(fmi2Component component, fmi2Real t, fmi2Real h)
{
    Fmi2Instance *c = component;
    if (!fmi2_allowed(c, "fmi2DoStep", ST_STEP_COMPLETE)) return 0;
    if (!(h > 0.0) || !isfinite(h)) {
        LOG_ERROR(c, "fmi2DoStep: communication step size must be finite and > 0, got %g", h);
        return 0;
    }
    const double now = c->progress->time;
    if (!same_time(t, now)) {
        LOG_ERROR(c,
                  "fmi2DoStep: communication point %.17g does not continue from the last "
                  "one (%.17g)",
                  t, now);
        return 0;
    }
    const double stop = c->progress->stop_time;
    if (isfinite(stop) && t + h > stop && !same_time(t + h, stop)) {
        LOG_ERROR(c,
                  "fmi2DoStep: the step to %.17g s goes past the stop time %.17g s given to "
                  "fmi2SetupExperiment",
                  t + h, stop);
        return 0;
    }
    return 1;
}

int fmi2_known_vr(fmi2Component c, const char *fn, const char *type, fmi2ValueReference vr,
                  size_t n)
{
    if (vr < n) return 1;
    LOG_ERROR(c, "%s: unknown value reference %u (this FMU has %zu %s variables)", fn, vr, n, type);
    return 0;
}

int fmi2_finite_output(fmi2Component component, const char *name, fmi2Real value)
{
    Fmi2Instance *c = component;
    if (isfinite(value)) return 1;
    LOG_ERROR(c,
              "fmi2GetReal: %s = %g at t = %.9g s is not finite: the unit's computation "
              "diverged",
              name, value, c->progress->time);
    c->progress->state = ST_ERROR;
    return 0;
}

int fmi2_finite_real(fmi2Component component, const char *fn, const char *name, fmi2Real value)
{
    Fmi2Instance *c = component;
    if (isfinite(value)) return 1;
    LOG_ERROR(c, "%s: %s = %g at t = %.9g s: expected a finite number", fn, name, value,
              c->progress->time);
    return 0;
}

/* ------------------------------------------------------- FMI functions -- */

/* fmi2_unsupported's message, for both versions' functions */
fmi2Status fmi2_unsupported(fmi2Component c, const char *fn)
{
    LOG_ERROR(c, "%s is not supported by this FMU (see its modelDescription.xml)", fn);
    return fmi2Error;
}

fmi2Status fmi2_set_debug_logging(fmi2Component component, const char *fn, int logging_on)
{
    Fmi2Instance *c = component;
    if (!fmi2_allowed(c, fn, ST_ANY)) return fmi2Error;
    c->logging_on = logging_on;
    return fmi2OK;
}

#ifndef CUNIT_FMI3 /* an FMI 3.0 binary (native/fmi3_cunit.c) exports none of FMI 2.0's */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[])
{
    (void)n;
    (void)categories;
    return fmi2_set_debug_logging(component, "fmi2SetDebugLogging", loggingOn);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    LOG_ERROR(c, "fmi2CancelStep: asynchronous steps are not supported");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    Fmi2Instance *c = component;
    if (!fmi2_allowed(c, "fmi2GetStatus", ST_ANY)) return fmi2Error;
    *value = (c->progress->state & (ST_ERROR | ST_STEP_FAILED)) ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real *value)
{
    Fmi2Instance *c = component;
    if (!fmi2_allowed(c, "fmi2GetRealStatus", ST_ANY)) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = c->progress->time;
    return fmi2OK;
}

/* A status of a type of which the front ends report none: fmi2Discard. */
#define NO_STATUS(function, type)                                                                  \
    fmi2Status function(fmi2Component c, const fmi2StatusKind s, type *value)                      \
    {                                                                                              \
        (void)c;                                                                                   \
        (void)s;                                                                                   \
        (void)value;                                                                               \
        return fmi2Discard;                                                                        \
    }
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetStringStatus, fmi2String)
#undef NO_STATUS

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)c;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

/* ------------------------------------------------------- not supported -- */

/* An FMI 2.0 function of the Co-Simulation API that the front ends do not support (the
 * capability flags say so): logged, fmi2Error. */
#define UNSUPPORTED(...) FMI_UNSUPPORTED(fmi2Status, fmi2Component, __VA_ARGS__)

FMI_UNUSED_PARAMETERS_BEGIN
UNSUPPORTED(fmi2SerializedFMUstateSize, fmi2FMUstate s, size_t *n)
UNSUPPORTED(fmi2SerializeFMUstate, fmi2FMUstate s, fmi2Byte b[], size_t n)
UNSUPPORTED(fmi2DeSerializeFMUstate, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
UNSUPPORTED(fmi2GetDirectionalDerivative, const fmi2ValueReference u[], size_t nu,
            const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
UNSUPPORTED(fmi2SetRealInputDerivatives, const fmi2ValueReference vr[], size_t nvr,
            const fmi2Integer order[], const fmi2Real value[])
UNSUPPORTED(fmi2GetRealOutputDerivatives, const fmi2ValueReference vr[], size_t nvr,
            const fmi2Integer order[], fmi2Real value[])
FMI_UNUSED_PARAMETERS_END
#undef UNSUPPORTED

#endif /* CUNIT_FMI3 */
