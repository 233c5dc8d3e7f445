/*
 * The core of the project's C units' front ends (see cunit_core.h): native/fmi2_cunit.c and
 * native/fmi3_cunit.c call these. What they share with the Python units' front end
 * (shim/fmi2_python.c): fmi2_common.c.
 *
 * All state lives in the instance (one block of plain memory, so getting the FMU state is a
 * copy): any number of instances coexist in a process.
 */
#include <ctype.h>
#include <limits.h>
#include <math.h>
#include <stdalign.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "cunit_core.h"

/* ---------------------------------------------------------------- checks -- */

/* States in which a variable of this kind may be set (fmu_sources/slave.py _SETTABLE). */
static int settable_mask(int kind)
{
    switch (kind) {
    case CUNIT_FIXED:
        return ST_INSTANTIATED | ST_INIT_MODE;
    case CUNIT_TUNABLE:
        return ST_SETTABLE;
    case CUNIT_INPUT:
        return ST_SETTABLE;
    default:
        return 0;
    }
}

/* Why a variable of this kind cannot be set in `state`, logged; 0. */
static int cannot_set(CUnitInstance *c, const char *fn, const char *name, int kind, int state)
{
    if (kind == CUNIT_FIXED)
        LOG_ERROR(c,
                  "%s: %s is a fixed parameter: it can be set only before "
                  "fmi2ExitInitializationMode (state %d)",
                  fn, name, state);
    else if (kind == CUNIT_OTHER)
        LOG_ERROR(c, "%s: %s is an output: it cannot be set", fn, name);
    else
        LOG_ERROR(c, "%s: %s cannot be set in state %d", fn, name, state);
    return 0;
}

/* fmi2Error for setting a variable that cannot be set now; 1 if it may be set. (The checks
 * here and below are inline, their messages out of line: a loop sets every input each step.) */
static inline int may_set(CUnitInstance *c, const char *fn, const char *name, int kind)
{
    const int state = c->core->progress.state;
    return (settable_mask(kind) & state) || cannot_set(c, fn, name, kind, state);
}

/* 1 if every vr[i] is one of the n variables of this type; else the first unknown one logged. */
static int all_known(CUnitInstance *c, const char *fn, const char *type,
                     const fmi2ValueReference vr[], size_t nvr, int n)
{
    for (size_t i = 0; i < nvr; i++) /* fmi2_known_vr, a call, only to say which is unknown */
        if (vr[i] >= (fmi2ValueReference)n) return fmi2_known_vr(c, fn, type, vr[i], (size_t)n);
    return 1;
}

/* 1 if vr is one of the n variables of this type (names, kinds by value reference) and may be
 * set now; else logged. */
static inline int settable(CUnitInstance *c, const char *fn, const char *type,
                           fmi2ValueReference vr, int n, const char *const *names, const int *kinds)
{
    return (vr < (fmi2ValueReference)n || fmi2_known_vr(c, fn, type, vr, (size_t)n)) &&
           may_set(c, fn, names[vr], kinds[vr]);
}

/* Which bound of Real vr `value` is outside, logged; 0. */
static int out_of_range(CUnitInstance *c, const char *fn, int vr, double value, double low,
                        double high)
{
    const char *name = c->unit->vars.real_names[vr];
    if (value < low)
        LOG_ERROR(c, "%s: %s = %.17g: expected >= %.17g (its min)", fn, name, value, low);
    else
        LOG_ERROR(c, "%s: %s = %.17g: expected <= %.17g (its max)", fn, name, value, high);
    return 0;
}

/* 1 if `value` of Real `name` (value reference vr) is inside the table's bounds; else logged. */
static inline int real_in_range(CUnitInstance *c, const char *fn, int vr, double value)
{
    const CUnitVariables *v = &c->unit->vars;
    const double low = v->real_min ? v->real_min[vr] : -INFINITY;
    const double high = v->real_max ? v->real_max[vr] : INFINITY;
    return (value >= low && value <= high) || out_of_range(c, fn, vr, value, low, high);
}

/* The same for an Integer or an Enumeration (whose bounds are its items' values). */
static int integer_in_range(CUnitInstance *c, const char *fn, int vr, int value)
{
    const CUnitVariables *v = &c->unit->vars;
    const int low = v->integer_min ? v->integer_min[vr] : INT_MIN;
    const int high = v->integer_max ? v->integer_max[vr] : INT_MAX;
    if (value >= low && value <= high) return 1;
    LOG_ERROR(c, "%s: %s = %d: expected %d..%d", fn, v->integer_names[vr], value, low, high);
    return 0;
}

/* ------------------------------------------------------------- the state block -- */

static size_t aligned(size_t n)
{
    const size_t a = alignof(max_align_t);
    return (n + a - 1) / a * a;
}

/* Allocate c's state block for the unit's variables and data and point the views into it;
 * 0 when out of memory. */
static int allocate_state(CUnitInstance *c)
{
    const CUnitVariables *v = &c->unit->vars;
    const size_t at_reals = aligned(sizeof(CUnitCore));
    const size_t at_integers = aligned(at_reals + (size_t)v->n_real * sizeof(double));
    const size_t at_booleans = aligned(at_integers + (size_t)v->n_integer * sizeof(fmi2Integer));
    const size_t at_strings = aligned(at_booleans + (size_t)v->n_boolean * sizeof(fmi2Boolean));
    const size_t at_data = aligned(at_strings + (size_t)v->n_string * CUNIT_STRING_CAPACITY);
    c->block_size = at_data + c->unit->data_size;
    c->block = calloc(1, c->block_size);
    c->scratch = calloc(v->n_real > 0 ? (size_t)v->n_real : 1, sizeof(double));
    if (!c->block || !c->scratch) return 0;
    char *base = c->block;
    c->core = (CUnitCore *)base;
    c->fmi.progress = &c->core->progress;
    c->core->progress.stop_time = NAN; /* until fmi2SetupExperiment defines one */
    c->reals = (double *)(base + at_reals);
    c->integers = (fmi2Integer *)(base + at_integers);
    c->booleans = (fmi2Boolean *)(base + at_booleans);
    c->strings = base + at_strings;
    c->data = base + at_data;
    return 1;
}

/* The state of a fresh instance: the start values, the unit's data zero. */
static void reset_state(CUnitInstance *c)
{
    const CUnitVariables *v = &c->unit->vars;
    memset(c->block, 0, c->block_size);
    c->core->progress.state = ST_INSTANTIATED;
    for (int i = 0; i < v->n_real; i++) c->reals[i] = v->real_start[i];
    for (int i = 0; i < v->n_integer; i++) c->integers[i] = v->integer_start[i];
    for (int i = 0; i < v->n_boolean; i++) c->booleans[i] = v->boolean_start[i];
    for (int i = 0; i < v->n_string; i++)
        snprintf(cunit_string(c, i), CUNIT_STRING_CAPACITY, "%s", v->string_start[i]);
}

/* The lazy-output flags of the unit's Reals; 0 when out of memory. */
static int allocate_lazy(CUnitInstance *c)
{
    const CUnit *u = c->unit;
    c->lazy = calloc(u->vars.n_real > 0 ? (size_t)u->vars.n_real : 1, 1);
    if (!c->lazy) return 0;
    for (int i = 0; i < u->n_lazy_vrs; i++)
        if (u->lazy_vrs[i] >= 0 && u->lazy_vrs[i] < u->vars.n_real) c->lazy[u->lazy_vrs[i]] = 1;
    return 1;
}

/* The folder of a resource location: a file URI (file:///a/b, file:/a/b, file://host/a/b is
 * refused) with %XX escapes, or a plain absolute path; "" for NULL or anything else. */
static char *resource_folder(const char *location)
{
    const char *path = "";
    if (location && strncmp(location, "file:///", 8) == 0)
        path = location + 7;
    else if (location && strncmp(location, "file:/", 6) == 0 && location[6] != '/')
        path = location + 5;
    else if (location && location[0] == '/')
        path = location;
    char *out = malloc(strlen(path) + 1);
    if (!out) return NULL;
    size_t j = 0;
    for (size_t i = 0; path[i]; i++) {
        unsigned int byte;
        if (path[i] == '%' && sscanf(path + i + 1, "%2x", &byte) == 1 && isxdigit(path[i + 1]) &&
            isxdigit(path[i + 2])) {
            out[j++] = (char)byte;
            i += 2;
        } else {
            out[j++] = path[i];
        }
    }
    while (j > 1 && out[j - 1] == '/') j--; /* no trailing slash */
    out[j] = '\0';
    return out;
}

static void destroy_object(CUnitInstance *c)
{
    if (c->object && c->unit->destroy) c->unit->destroy(c);
    c->object = NULL;
}

/* The unit's object from the parameters in the block (none without a create callback). */
static int create_object(CUnitInstance *c)
{
    destroy_object(c);
    return c->unit->create ? c->unit->create(c) : 1;
}

/* ------------------------------------------------------------- the instance -- */

CUnitInstance *cunit_new(size_t size, const char *fn, fmi2String instance_name, fmi2Type fmu_type,
                         const fmi2CallbackFunctions *functions, fmi2Boolean logging_on,
                         fmi2String resource_location)
{
    CUnitInstance *c = fmi2_new_instance(size, instance_name, fmu_type, functions, logging_on);
    if (!c) return NULL;
    c->unit = &CUNIT;
    c->resources = resource_folder(resource_location);
    if (!c->resources || !allocate_lazy(c) || !allocate_state(c)) {
        LOG_ERROR(c, "%s: out of memory", fn);
        cunit_free(c);
        return NULL;
    }
    reset_state(c);
    return c;
}

void cunit_free(CUnitInstance *c)
{
    destroy_object(c);
    free(c->lazy);
    free(c->resources);
    free(c->scratch);
    free(c->block);
    fmi2_free_instance(c);
}

fmi2Status cunit_enter_initialization(CUnitInstance *c, const char *fn)
{
    if (!fmi2_allowed(c, fn, ST_INSTANTIATED)) return fmi2Error;
    c->core->progress.state = ST_INIT_MODE;
    return fmi2OK;
}

fmi2Status cunit_exit_initialization(CUnitInstance *c, const char *fn)
{
    if (!fmi2_allowed(c, fn, ST_INIT_MODE)) return fmi2Error;
    if (!c->unit->load_parameters(c) || !create_object(c)) return fmi2_fail(c, fmi2Error);
    c->core->progress.state = ST_STEP_COMPLETE;
    c->unit->initialize(c);
    c->core->stale = 0;
    c->core->lazy_pending = 0;
    return fmi2OK;
}

fmi2Status cunit_terminate(CUnitInstance *c, const char *fn)
{
    if (!fmi2_allowed(c, fn, ST_STEP_COMPLETE | ST_STEP_FAILED | ST_ERROR)) return fmi2Error;
    c->core->progress.state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status cunit_reset(CUnitInstance *c, const char *fn)
{
    if (!fmi2_allowed(c, fn, ST_ANY)) return fmi2Error;
    destroy_object(c);
    reset_state(c);
    return fmi2OK;
}

fmi2Status cunit_do_step(CUnitInstance *c, const char *fn, double t, double h)
{
    (void)fn; /* fmi2_step_allowed names its call itself */
    if (!fmi2_step_allowed(c, t, h)) return fmi2Error;
    const fmi2Status status = c->unit->do_step(c, t, h);
    if (status == fmi2Discard) { /* the state stays at t: only gets, terminate, reset */
        c->core->progress.state = ST_STEP_FAILED;
        return fmi2Discard;
    }
    if (status != fmi2OK) return status;
    c->core->stale = 0;
    c->core->lazy_pending = c->unit->lazy_outputs != NULL;
    c->core->progress.time = t + h;
    return fmi2OK;
}

/* --------------------------------------------------------------- variables -- */

fmi2Status cunit_get_reals(CUnitInstance *c, const char *fn, const fmi2ValueReference vr[],
                           size_t nvr, fmi2Real value[])
{
    if (!fmi2_values_allowed(c, fn, ST_ANY, vr, value, nvr)) return fmi2Error;
    const CUnit *u = c->unit;
    if (c->core->progress.state == ST_INIT_MODE) {
        u->initial_outputs(c); /* the InitialUnknowns, up to date */
    } else if (c->core->stale && c->core->progress.state == ST_STEP_COMPLETE && u->update_outputs) {
        u->update_outputs(c); /* direct feedthrough: the outputs follow the inputs just set */
        c->core->stale = 0;
    }
    if (!all_known(c, fn, "Real", vr, nvr, u->vars.n_real)) return fmi2Error;
    for (size_t i = 0; c->core->lazy_pending && i < nvr; i++)
        if (c->lazy[vr[i]]) { /* the outputs the last step left out */
            u->lazy_outputs(c);
            c->core->lazy_pending = 0;
        }
    for (size_t i = 0; i < nvr; i++) {
        value[i] = c->reals[vr[i]];
        if (!isfinite(value[i]) && !fmi2_finite_output(c, u->vars.real_names[vr[i]], value[i]))
            return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status cunit_set_reals(CUnitInstance *c, const char *fn, const fmi2ValueReference vr[],
                           size_t nvr, const fmi2Real value[])
{
    if (!fmi2_values_allowed(c, fn, ST_SETTABLE, vr, value, nvr)) return fmi2Error;
    const CUnitVariables *v = &c->unit->vars;
    int tunable = 0;
    for (size_t i = 0; i < nvr; i++) { /* check all before changing any */
        if (!settable(c, fn, "Real", vr[i], v->n_real, v->real_names, v->real_kind))
            return fmi2Error;
        if (!(isfinite(value[i]) || fmi2_finite_real(c, fn, v->real_names[vr[i]], value[i])) ||
            !real_in_range(c, fn, (int)vr[i], value[i]))
            return fmi2Error;
        tunable |= v->real_kind[vr[i]] == CUNIT_TUNABLE;
    }
    if (tunable && c->core->progress.state == ST_STEP_COMPLETE && c->unit->check_tunable) {
        /* tunable parameters changed while stepping: the unit checks them as they will stand
         * after this call */
        memcpy(c->scratch, c->reals, (size_t)v->n_real * sizeof(double));
        for (size_t i = 0; i < nvr; i++) c->scratch[vr[i]] = value[i];
        if (!c->unit->check_tunable(c, fn, c->scratch)) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        double *slot = &c->reals[vr[i]];
        if (*slot != value[i] && v->real_kind[vr[i]] != CUNIT_FIXED) c->core->stale = 1;
        *slot = value[i];
    }
    return fmi2OK;
}

/* cunit_get_integers, cunit_get_booleans, cunit_get_strings: each value `value_of` vr[i] */
#define CORE_GET(suffix, type, kind, count, value_of)                                              \
    fmi2Status cunit_get_##suffix(CUnitInstance *c, const char *fn, const fmi2ValueReference vr[], \
                                  size_t nvr, type value[])                                        \
    {                                                                                              \
        if (!fmi2_values_allowed(c, fn, ST_ANY, vr, value, nvr)) return fmi2Error;                 \
        if (!all_known(c, fn, kind, vr, nvr, c->unit->vars.count)) return fmi2Error;               \
        for (size_t i = 0; i < nvr; i++) value[i] = value_of;                                      \
        return fmi2OK;                                                                             \
    }
CORE_GET(integers, fmi2Integer, "Integer", n_integer, c->integers[vr[i]])
CORE_GET(booleans, fmi2Boolean, "Boolean", n_boolean, c->booleans[vr[i]])
CORE_GET(strings, fmi2String, "String", n_string, cunit_string(c, (int)vr[i]))
#undef CORE_GET

fmi2Status cunit_set_integers(CUnitInstance *c, const char *fn, const fmi2ValueReference vr[],
                              size_t nvr, const fmi2Integer value[])
{
    if (!fmi2_values_allowed(c, fn, ST_SETTABLE, vr, value, nvr)) return fmi2Error;
    const CUnitVariables *v = &c->unit->vars;
    for (size_t i = 0; i < nvr; i++)
        if (!settable(c, fn, "Integer", vr[i], v->n_integer, v->integer_names, v->integer_kind) ||
            !integer_in_range(c, fn, (int)vr[i], value[i]))
            return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (c->integers[vr[i]] != value[i] && v->integer_kind[vr[i]] != CUNIT_FIXED)
            c->core->stale = 1;
        c->integers[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status cunit_set_booleans(CUnitInstance *c, const char *fn, const fmi2ValueReference vr[],
                              size_t nvr, const fmi2Boolean value[])
{
    if (!fmi2_values_allowed(c, fn, ST_SETTABLE, vr, value, nvr)) return fmi2Error;
    const CUnitVariables *v = &c->unit->vars;
    for (size_t i = 0; i < nvr; i++)
        if (!settable(c, fn, "Boolean", vr[i], v->n_boolean, v->boolean_names, v->boolean_kind))
            return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        const fmi2Boolean b = value[i] ? fmi2True : fmi2False;
        if (c->booleans[vr[i]] != b && v->boolean_kind[vr[i]] != CUNIT_FIXED) c->core->stale = 1;
        c->booleans[vr[i]] = b;
    }
    return fmi2OK;
}

fmi2Status cunit_set_strings(CUnitInstance *c, const char *fn, const fmi2ValueReference vr[],
                             size_t nvr, const fmi2String value[])
{
    if (!fmi2_values_allowed(c, fn, ST_SETTABLE, vr, value, nvr)) return fmi2Error;
    const CUnitVariables *v = &c->unit->vars;
    for (size_t i = 0; i < nvr; i++) {
        if (!settable(c, fn, "String", vr[i], v->n_string, v->string_names, v->string_kind))
            return fmi2Error;
        const char *name = v->string_names[vr[i]];
        if (!value[i] || strlen(value[i]) >= CUNIT_STRING_CAPACITY) {
            LOG_ERROR(c, "%s: %s: expected %s, got %s", fn, name, c->unit->string_values,
                      value[i] ? "a string too long" : "NULL");
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++)
        snprintf(cunit_string(c, (int)vr[i]), CUNIT_STRING_CAPACITY, "%s", value[i]);
    return fmi2OK;
}

/* ------------------------------------------------------------ FMU state -- */

fmi2Status cunit_get_state(CUnitInstance *c, const char *fn, void **s)
{
    if (!fmi2_allowed(c, fn, ST_ANY)) return fmi2Error;
    if (!s) {
        LOG_ERROR(c, "%s: NULL state pointer", fn);
        return fmi2Error;
    }
    void *copy = *s ? *s : malloc(c->block_size); /* a given state is overwritten */
    if (!copy) {
        LOG_ERROR(c, "%s: out of memory", fn);
        return fmi2Error;
    }
    memcpy(copy, c->block, c->block_size);
    *s = copy;
    return fmi2OK;
}

fmi2Status cunit_set_state(CUnitInstance *c, const char *fn, const void *s)
{
    if (!fmi2_allowed(c, fn, ST_ANY)) return fmi2Error;
    if (!s) {
        LOG_ERROR(c, "%s: NULL state", fn);
        return fmi2Error;
    }
    memcpy(c->block, s, c->block_size);
    if (c->core->progress.state & (ST_STEP_COMPLETE | ST_STEP_FAILED)) { /* after the exit of
        * initialization: the unit's object from the parameters of that state */
        if (!create_object(c)) return fmi2_fail(c, fmi2Error);
    } else {
        destroy_object(c);
    }
    return fmi2OK;
}

fmi2Status cunit_free_state(CUnitInstance *c, const char *fn, void **s)
{
    if (!fmi2_allowed(c, fn, ST_ANY)) return fmi2Error;
    if (s) {
        free(*s);
        *s = NULL;
    }
    return fmi2OK;
}
