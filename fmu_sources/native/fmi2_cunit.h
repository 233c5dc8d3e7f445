/*
 * The FMI 2.0 Co-Simulation front end of the project's C units (fmi2_cunit.c), and what a unit
 * gives it: its variables (from its generated <name>_vars.h) and a few callbacks (CUnit).
 *
 * The front end holds the calling sequence (the state machine, an allowed-state mask per call),
 * the variables' values, their checks on set (known value reference, settable in this state by
 * kind, Reals finite, Strings short enough), the FMU state (fmi2Get/SetFMUstate copy one block
 * of plain memory); with the Python units' front end it shares fmi2_common.h (the logging,
 * LOG_ERROR, the checks of the calling sequence, the functions no unit supports).
 * A unit keeps its physics, its parameter checks and its own data (plain memory, in the block).
 *
 * A unit's source defines `const CUnit CUNIT` (one unit per shared library); the build
 * (fmu_sources/build.py) compiles it with native/fmi2_cunit.c and native/fmi2_common.c. A unit
 * may be C or C++ (C++20, for the designated initializers of its CUnit); what is not plain
 * memory (a C++ model built from the parameters) is the unit's `object`, made by its create
 * callback and made again whenever the state block is replaced (fmi2SetFMUstate).
 */
#ifndef FMI2_CUNIT_H
#define FMI2_CUNIT_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "fmi2_common.h"

#ifdef __cplusplus
extern "C" {
#define CUNIT_STATIC_ASSERT static_assert
#else
#define CUNIT_STATIC_ASSERT _Static_assert
#endif

/* The kinds of variable of the generated headers (fmu_sources/variables.py c_header: KIND_*). */
enum { CUNIT_FIXED = 0, CUNIT_TUNABLE = 1, CUNIT_INPUT = 2, CUNIT_OTHER = 3 };

/* In a unit's source, after its generated header: its kinds are the front end's. */
#define CUNIT_CHECK_KINDS()                                                                        \
    CUNIT_STATIC_ASSERT((int)KIND_FIXED == CUNIT_FIXED && (int)KIND_TUNABLE == CUNIT_TUNABLE &&    \
                            (int)KIND_INPUT == CUNIT_INPUT && (int)KIND_OTHER == CUNIT_OTHER,      \
                        "the generated header's variable kinds are the front end's")

/* Bytes of a String variable's value, its terminating NUL included (a file path fits). */
#define CUNIT_STRING_CAPACITY 1024

/* A unit's variables, per FMI base type the arrays of its generated header, indexed by value
 * reference (NULL for a type it has none of): names, start values, kinds and, for Reals and
 * Integers (Enumerations among them), the bounds a set value must keep (the table's min and
 * max). The generated header defines <UNIT>_CUNIT_VARIABLES, the whole initializer. */
typedef struct {
    int n_real, n_integer, n_boolean, n_string;
    const char *const *real_names;
    const double *real_start;
    const int *real_kind;
    const double *real_min, *real_max;
    const char *const *integer_names;
    const int *integer_start;
    const int *integer_kind;
    const int *integer_min, *integer_max;
    const char *const *boolean_names;
    const int *boolean_start;
    const int *boolean_kind;
    const char *const *string_names;
    const char *const *string_start;
    const int *string_kind;
} CUnitVariables;

/* The part of an instance's state that the front end keeps. */
typedef struct {
    Fmi2Progress progress; /* state, time */
    int stale;        /* an input or tunable parameter changed since the outputs were computed */
    int lazy_pending; /* the unit's lazy outputs are not yet computed for the last step */
} CUnitCore;

typedef struct CUnit CUnit;

/* One instance. Its state is one block of plain memory (core, the variables' values, the unit's
 * data), which fmi2GetFMUstate copies; the pointers below point into it. */
typedef struct {
    Fmi2Instance fmi; /* first: the name, callbacks, logging; progress = &core->progress */
    const CUnit *unit;
    void *block;
    size_t block_size;
    CUnitCore *core;
    double *reals;         /* [n_real], by value reference */
    fmi2Integer *integers; /* [n_integer] */
    fmi2Boolean *booleans; /* [n_boolean] */
    char *strings;         /* [n_string][CUNIT_STRING_CAPACITY]: see cunit_string */
    void *data;            /* the unit's own data, unit->data_size bytes, zero at a reset */
    double *scratch;       /* [n_real], not state: the Reals as a set would leave them */
    /* not state: */
    char *resources;     /* the FMU's resources folder (a path; "" when not given) */
    void *object;        /* the unit's own object (create/destroy), or NULL */
    unsigned char *lazy; /* [n_real]: 1 for the outputs lazy_outputs computes */
} CUnitInstance;

/* What a unit gives the front end. Every callback may log (fmi2_log, LOG_ERROR). A C++ unit's
 * designated initializers follow this order; the optional members it leaves out are null. */
struct CUnit {
    CUnitVariables vars;
    size_t data_size;          /* of the unit's own data (plain memory) */
    const char *string_values; /* what its String variables accept, for messages (if any) */
    /* fmi2ExitInitializationMode: check the parameters, each problem logged; 1 if all hold */
    int (*load_parameters)(CUnitInstance *c);
    /* then, in Step Mode: the initial state and outputs (and a logEvents message) */
    void (*initialize)(CUnitInstance *c);
    /* fmi2GetReal in Initialization Mode: the initial outputs from the parameters and inputs
     * as they are (the InitialUnknowns) */
    void (*initial_outputs)(CUnitInstance *c);
    /* fmi2DoStep over [t, t + h), t and h checked: the state and outputs at t + h. fmi2OK;
     * fmi2Discard, logged, when the step cannot be completed as asked (a bounded loop did not
     * meet its tolerance: the instance then only answers gets, status queries, terminate and
     * reset); or fmi2Error, logged (with core->progress.state = ST_STEP_FAILED if the state
     * was lost) */
    fmi2Status (*do_step)(CUnitInstance *c, double t, double h);
    /* fmi2GetReal in Step Mode after an input or tunable parameter changed: the outputs that
     * depend on them directly (NULL: the outputs change only in steps) */
    void (*update_outputs)(CUnitInstance *c);
    /* fmi2SetReal of a tunable parameter in Step Mode: 1 if `reals`, the Reals as the call
     * would leave them, pass the unit's checks, each problem logged (NULL: no checks) */
    int (*check_tunable)(CUnitInstance *c, const char *fn, const double *reals);
    /* optional: the unit's object from the parameters as they are (after load_parameters,
     * and again after fmi2SetFMUstate); 1 ok, else 0 with the problem logged */
    int (*create)(CUnitInstance *c);
    /* optional: free the unit's object (c->object, not NULL) */
    void (*destroy)(CUnitInstance *c);
    /* optional: the outputs a step leaves out, computed at the first fmi2GetReal of one of
     * them after the step (lazy_vrs, n_lazy_vrs): a master that reads none pays for none */
    void (*lazy_outputs)(CUnitInstance *c);
    const int *lazy_vrs;
    int n_lazy_vrs;
};

/* The four callbacks every unit has, when its source names them as the members:
 *     const CUnit CUNIT = {.vars = ..., .data_size = ..., CUNIT_CALLBACKS, (optional ones)};
 */
#define CUNIT_CALLBACKS                                                                            \
    .load_parameters = load_parameters, .initialize = initialize,                                  \
    .initial_outputs = initial_outputs, .do_step = do_step

/* The unit of this shared library, defined by its source. */
FMI2_INTERNAL extern const CUnit CUNIT;

/* The value of String variable vr (CUNIT_STRING_CAPACITY bytes). */
static inline char *cunit_string(const CUnitInstance *c, int vr)
{
    return c->strings + (size_t)vr * CUNIT_STRING_CAPACITY;
}

#ifdef __cplusplus
}
#endif

#endif /* FMI2_CUNIT_H */
