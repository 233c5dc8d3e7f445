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
 * (fmu_sources/build.py) compiles it with cunit/fmi2_cunit.c and cunit/fmi2_common.c.
 */
#ifndef FMI2_CUNIT_H
#define FMI2_CUNIT_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "fmi2_common.h"

/* The kinds of variable of the generated headers (fmu_sources/variables.py c_header: KIND_*). */
enum { CUNIT_FIXED = 0, CUNIT_TUNABLE = 1, CUNIT_INPUT = 2, CUNIT_OTHER = 3 };

/* In a unit's source, after its generated header: its kinds are the front end's. */
#define CUNIT_CHECK_KINDS()                                                                    \
    _Static_assert((int)KIND_FIXED == CUNIT_FIXED && (int)KIND_TUNABLE == CUNIT_TUNABLE &&    \
                   (int)KIND_INPUT == CUNIT_INPUT && (int)KIND_OTHER == CUNIT_OTHER,            \
                   "the generated header's variable kinds are the front end's")

/* Bytes of a String variable's value, its terminating NUL included. */
#define CUNIT_STRING_CAPACITY 64

/* A unit's variables, per type the arrays of its generated header, indexed by value reference
 * (NULL for a type it has none of). Boolean variables have no values here: none is used. */
typedef struct {
    int n_real, n_integer, n_boolean, n_string;
    const char *const *real_names;
    const double *real_start;
    const int *real_kind;
    const char *const *integer_names;
    const int *integer_start;
    const int *integer_kind;
    const char *const *string_names;
    const char *const *string_start;
    const int *string_kind;
} CUnitVariables;

/* The part of an instance's state that the front end keeps. */
typedef struct {
    Fmi2Progress progress; /* state, time */
    int stale; /* an input or tunable parameter changed since the outputs were computed */
} CUnitCore;

typedef struct CUnit CUnit;

/* One instance. Its state is one block of plain memory (core, the variables' values, the unit's
 * data), which fmi2GetFMUstate copies; the pointers below point into it. */
typedef struct {
    Fmi2Instance fmi;      /* first: the name, callbacks, logging; progress = &core->progress */
    const CUnit *unit;
    void *block;
    size_t block_size;
    CUnitCore *core;
    double *reals;         /* [n_real], by value reference */
    fmi2Integer *integers; /* [n_integer] */
    char *strings;         /* [n_string][CUNIT_STRING_CAPACITY]: see cunit_string */
    void *data;            /* the unit's own data, unit->data_size bytes, zero at a reset */
    double *scratch;       /* [n_real], not state: the Reals as a set would leave them */
} CUnitInstance;

/* What a unit gives the front end. Every callback may log (fmi2_log, LOG_ERROR). */
struct CUnit {
    CUnitVariables vars;
    size_t data_size;          /* of the unit's own data (plain memory) */
    const char *string_values; /* what its String variables accept, for messages */
    /* fmi2ExitInitializationMode: check the parameters, each problem logged; 1 if all hold */
    int (*load_parameters)(CUnitInstance *c);
    /* then, in Step Mode: the initial state and outputs (and a logEvents message) */
    void (*initialize)(CUnitInstance *c);
    /* fmi2GetReal in Initialization Mode: the initial outputs from the parameters and inputs
     * as they are (the InitialUnknowns) */
    void (*initial_outputs)(CUnitInstance *c);
    /* fmi2GetReal in Step Mode after an input or tunable parameter changed: the outputs that
     * depend on them directly (NULL: the outputs change only in steps) */
    void (*update_outputs)(CUnitInstance *c);
    /* fmi2SetReal of a tunable parameter in Step Mode: 1 if `reals`, the Reals as the call
     * would leave them, pass the unit's checks, each problem logged (NULL: no checks) */
    int (*check_tunable)(CUnitInstance *c, const char *fn, const double *reals);
    /* fmi2DoStep over [t, t + h), t and h checked: the state and outputs at t + h. fmi2OK, or
     * fmi2Error, logged (with core->progress.state = ST_STEP_FAILED if the state was
     * lost) */
    fmi2Status (*do_step)(CUnitInstance *c, double t, double h);
};

/* The unit of this shared library, defined by its source. */
FMI2_INTERNAL extern const CUnit CUNIT;

/* The value of String variable vr (CUNIT_STRING_CAPACITY bytes). */
static inline char *cunit_string(const CUnitInstance *c, int vr)
{
    return c->strings + (size_t)vr * CUNIT_STRING_CAPACITY;
}

#endif /* FMI2_CUNIT_H */
