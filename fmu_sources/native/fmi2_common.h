/*
 * What the project's two FMI 2.0 Co-Simulation front ends have in common: native/fmi2_cunit.c
 * (the C units) and shim/fmi2_python.c (the Python units). The states of the calling sequence
 * as bits (for the allowed-state mask of each call), the head every instance of either front
 * end begins with, and the helpers of fmi2_common.c, which also defines the FMI functions both
 * front ends define alike. The build compiles fmi2_common.c into every FMU binary.
 *
 * The helpers take the instance as an fmi2Component: a pointer to a front end's instance,
 * whose first member is its Fmi2Instance (or NULL).
 */
#ifndef FMI2_COMMON_H
#define FMI2_COMMON_H

#include <stddef.h>

#include "fmi2Functions.h"

#ifdef __cplusplus
extern "C" {
#endif

/* internal to the FMU's shared library: not exported */
#if defined(__GNUC__)
#define FMI2_INTERNAL __attribute__((visibility("hidden")))
#define FMI2_PRINTF(fmt, first) __attribute__((format(printf, fmt, first)))
#else
#define FMI2_INTERNAL
#define FMI2_PRINTF(fmt, first)
#endif

enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT_MODE = 1 << 1,
    ST_STEP_COMPLETE = 1 << 2,
    ST_STEP_FAILED = 1 << 3,
    ST_TERMINATED = 1 << 4,
    ST_ERROR = 1 << 5,
};
#define ST_ANY                                                                                     \
    (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
/* the states in which a variable may be set at all */
#define ST_SETTABLE (ST_INSTANTIATED | ST_INIT_MODE | ST_STEP_COMPLETE)

/* Where an instance stands in the calling sequence. */
typedef struct {
    int state;        /* ST_* */
    double time;      /* the current communication point, s */
    double stop_time; /* fmi2SetupExperiment's stopTime, s; NAN when not defined */
} Fmi2Progress;

/* The first member of every instance of either front end. */
typedef struct {
    char *instance_name;
    fmi2CallbackFunctions cb;
    int logging_on;
    /* in the instance (Python units) or in its FMU state block (C units, so that
     * fmi2GetFMUstate copies it) */
    Fmi2Progress *progress;
} Fmi2Instance;

/* A new instance of `size` bytes (zero but for its head, progress still NULL), or NULL (the
 * arguments not given, not Co-Simulation (logged), out of memory). */
FMI2_INTERNAL void *fmi2_new_instance(size_t size, fmi2String instance_name, fmi2Type fmu_type,
                                      const fmi2CallbackFunctions *functions,
                                      fmi2Boolean logging_on);

/* Free what fmi2_new_instance allocated. */
FMI2_INTERNAL void fmi2_free_instance(fmi2Component c);

/* 1 if c was made by fmi2_new_instance and not freed since: fmi2FreeInstance does nothing
 * for any other pointer (a second fmi2FreeInstance of one instance must not crash the host;
 * FMI 2.0's fmi2FreeInstance has no status to report it). */
FMI2_INTERNAL int fmi2_is_live(fmi2Component c);

/* The printf-style message through the host's logger: always for a status other than fmi2OK,
 * else if logging is on (fmi2Instantiate, fmi2SetDebugLogging). Nothing for c NULL. */
FMI2_INTERNAL void fmi2_log(fmi2Component c, fmi2Status status, const char *category,
                            const char *fmt, ...) FMI2_PRINTF(4, 5);

#define LOG_ERROR(c, ...) fmi2_log((c), fmi2Error, "logStatusError", __VA_ARGS__)

/* 1 if c's state is one of `mask`; else 0, logged as an illegal call of `fn` (c not NULL). */
FMI2_INTERNAL int fmi2_allowed(fmi2Component c, const char *fn, int mask);

/* fmi2_allowed, and the arrays of a get/set call given (not NULL) when nvr > 0: 1, or 0 with
 * the error logged. */
FMI2_INTERNAL int fmi2_values_allowed(fmi2Component c, const char *fn, int mask, const void *vr,
                                      const void *values, size_t nvr);

/* `status`, after which c is in the error state if it is fmi2Error or fmi2Fatal. */
FMI2_INTERNAL fmi2Status fmi2_fail(fmi2Component c, fmi2Status status);

/* fmi2SetupExperiment's checks (the call allowed, startTime finite, a defined stopTime finite
 * and not before it), then the start and stop times recorded: fmi2OK, or fmi2Error logged. */
FMI2_INTERNAL fmi2Status fmi2_setup_experiment(fmi2Component c, fmi2Real start_time,
                                               fmi2Boolean stop_time_defined, fmi2Real stop_time);

/* fmi2DoStep's checks: the call allowed, h finite and > 0, t the current communication point;
 * 1 if all hold, else 0, logged. */
FMI2_INTERNAL int fmi2_step_allowed(fmi2Component c, fmi2Real t, fmi2Real h);

/* 1 if vr is one of the n variables of this type (Real, Integer...); else 0, logged. */
FMI2_INTERNAL int fmi2_known_vr(fmi2Component c, const char *fn, const char *type,
                                fmi2ValueReference vr, size_t n);

/* 1 if `value`, the value of Real variable `name` that fmi2GetReal is about to return, is
 * finite; else 0, logged, and c in the error state (a unit never hands out NaN or inf). */
FMI2_INTERNAL int fmi2_finite_output(fmi2Component c, const char *name, fmi2Real value);

/* 1 if `value`, set to Real variable `name`, is finite; else 0, logged. */
FMI2_INTERNAL int fmi2_finite_real(fmi2Component c, const char *fn, const char *name,
                                   fmi2Real value);

/* fmi2SetDebugLogging's work (fmi3SetDebugLogging's too), allowed in any state: the messages
 * of status fmi2OK logged from now on if logging_on, else not (the categories are not told
 * apart); fmi2OK, or fmi2Error logged as an illegal call of `fn`. */
FMI2_INTERNAL fmi2Status fmi2_set_debug_logging(fmi2Component c, const char *fn, int logging_on);

/* fmi2Error, logged: `fn` is not supported by this FMU. */
FMI2_INTERNAL fmi2Status fmi2_unsupported(fmi2Component c, const char *fn);

/* The definition of an FMI function NAME(instance, the parameters after NAME) that this FMU
 * does not support, of the FMI version's `status` and `instance_type` (parameters unused:
 * define them between FMI_UNUSED_PARAMETERS_BEGIN and _END). */
#define FMI_UNSUPPORTED(status, instance_type, NAME, ...)                                          \
    status NAME(instance_type instance, __VA_ARGS__)                                               \
    {                                                                                              \
        return (status)fmi2_unsupported(instance, #NAME);                                          \
    }
#if defined(__GNUC__)
#define FMI_UNUSED_PARAMETERS_BEGIN                                                                \
    _Pragma("GCC diagnostic push") _Pragma("GCC diagnostic ignored \"-Wunused-parameter\"")
#define FMI_UNUSED_PARAMETERS_END _Pragma("GCC diagnostic pop")
#else
#define FMI_UNUSED_PARAMETERS_BEGIN
#define FMI_UNUSED_PARAMETERS_END
#endif

#ifdef __cplusplus
}
#endif

#endif /* FMI2_COMMON_H */
