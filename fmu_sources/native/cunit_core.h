/*
 * What the project's two front ends of its C units share: native/fmi2_cunit.c (FMI 2.0) and
 * native/fmi3_cunit.c (FMI 3.0) put their functions on these. Here is everything that does
 * not depend on the FMI version: the instance and its state block, the calling sequence
 * (the states of fmi2_common.h), the checks on a set (known value reference, settable now by
 * kind, Reals finite and within the table's min/max, Integers and Enumerations within theirs,
 * Strings short enough), the unit's callbacks, the lazy outputs and the FMU state copy.
 *
 * Values move by the unit's own value references (the FMI 2.0 ones of its table: Reals,
 * Integers with the Enumerations, Booleans and Strings numbered apart); `fn` is the name of
 * the FMI function that asks, for the messages.
 */
#ifndef CUNIT_CORE_H
#define CUNIT_CORE_H

#include "fmi2_cunit.h"

#ifdef __cplusplus
extern "C" {
#endif

/* A new instance of CUNIT (Co-Simulation only: `fmu_type` checked; `size` bytes, at least sizeof(CUnitInstance): a front end may
 * keep more after it) in state Instantiated, its resources folder from `resource_location`
 * (a file URI or a path), or NULL (logged when it can be). */
FMI2_INTERNAL CUnitInstance *cunit_new(size_t size, const char *fn, fmi2String instance_name,
                                       fmi2Type fmu_type, const fmi2CallbackFunctions *functions,
                                       fmi2Boolean logging_on, fmi2String resource_location);
FMI2_INTERNAL void cunit_free(CUnitInstance *c);

FMI2_INTERNAL fmi2Status cunit_enter_initialization(CUnitInstance *c, const char *fn);
FMI2_INTERNAL fmi2Status cunit_exit_initialization(CUnitInstance *c, const char *fn);
FMI2_INTERNAL fmi2Status cunit_terminate(CUnitInstance *c, const char *fn);
FMI2_INTERNAL fmi2Status cunit_reset(CUnitInstance *c, const char *fn);
/* a step from t over h (the calling sequence and the times checked) */
FMI2_INTERNAL fmi2Status cunit_do_step(CUnitInstance *c, const char *fn, double t, double h);

/* The value types the core moves, for its functions here and the front ends':
 * X(the FMI 2.0 name, the core's suffix, the C type). */
#define CUNIT_VALUE_TYPES(X)                                                                       \
    X(Real, reals, fmi2Real)                                                                       \
    X(Integer, integers, fmi2Integer)                                                              \
    X(Boolean, booleans, fmi2Boolean)                                                              \
    X(String, strings, fmi2String)

/* cunit_get_reals, cunit_set_reals, ... cunit_set_strings */
#define CUNIT_DECLARE_GET_SET(name, suffix, type)                                                  \
    FMI2_INTERNAL fmi2Status cunit_get_##suffix(CUnitInstance *c, const char *fn,                  \
                                                const fmi2ValueReference vr[], size_t nvr,         \
                                                type value[]);                                     \
    FMI2_INTERNAL fmi2Status cunit_set_##suffix(CUnitInstance *c, const char *fn,                  \
                                                const fmi2ValueReference vr[], size_t nvr,         \
                                                const type value[]);
CUNIT_VALUE_TYPES(CUNIT_DECLARE_GET_SET)
#undef CUNIT_DECLARE_GET_SET

/* The FMU state: a copy of the instance's state block (into *s, allocated when NULL). */
FMI2_INTERNAL fmi2Status cunit_get_state(CUnitInstance *c, const char *fn, void **s);
FMI2_INTERNAL fmi2Status cunit_set_state(CUnitInstance *c, const char *fn, const void *s);
FMI2_INTERNAL fmi2Status cunit_free_state(CUnitInstance *c, const char *fn, void **s);

#ifdef __cplusplus
}
#endif

#endif /* CUNIT_CORE_H */
