/* The stepping loop of master/schedule.py in C: a batch of multi-rate Gauss-Seidel base steps
 * with no Python between the FMI calls.
 *
 * Per base step, each unit due at t (t % step == 0), in Gauss-Seidel order: copy its sources'
 * outputs into its input buffer (the routes), fmi2SetReal, fmi2DoStep(t, step), fmi2GetReal
 * of the outputs read (all, or those the plan lists: routed or observed; the others keep their
 * last value in the buffer);
 * then every direct-feedthrough unit it feeds that is not still due this step gets its inputs
 * again (gather, fmi2SetReal) and its outputs re-read (fmi2GetReal). At the end of the base
 * step every unit's outputs are copied into one snapshot row (what observers see after it; a
 * unit that stepped there reports the outputs of its step's end t + step), and the outputs of
 * the units that stepped must be finite.
 *
 * Generic over FMUs: it knows function pointers, value references and double buffers, nothing
 * of what the units model. Integer, Enumeration and Boolean variables sit in the double
 * buffers after the Reals (exact: a 32-bit int fits a double) and move through
 * fmi2Set/GetInteger and fmi2Set/GetBoolean; Strings are not moved here (such a system steps in
 * Python). An FMI 3.0 unit (fmi3 set) moves its Float64 values through fmi3Get/SetFloat64 (an
 * array's values after its value reference) and every other type through a Part: fmi3Get/Set
 * of that type, converted exactly to and from the doubles (Int64 and UInt64 as their bits).
 * A unit that ends the simulation itself (FMI 3.0 terminateSimulation; FMI 2.0 fmi2Discard
 * with fmi2Terminated) ends the batch after its base step (RUN_TERMINATED): its outputs are
 * read but not reported in the row (Python hands them over at the time it reached).
 * Python (master/stepper.py) builds the plan, reads the failure
 * fields and raises the errors with the unit's name, the FMI function, the time and the
 * variable. The FMI status codes are fmi2's and fmi3's: above Warning (1) is a failure.
 */
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*set_int_fn)(void *, const unsigned int *, size_t, const int *);
typedef int (*get_int_fn)(void *, const unsigned int *, size_t, int *);
typedef int (*do_step_fn)(void *, double, double, int);
/* FMI 3.0: fmi3Set/Get<Type> (values, nValues after the value references), fmi3DoStep */
typedef int (*set3_fn)(void *, const unsigned int *, size_t, const void *, size_t);
typedef int (*get3_fn)(void *, const unsigned int *, size_t, void *, size_t);
typedef int (*do_step3_fn)(void *, double, double, bool, bool *, bool *, bool *, double *);
/* FMI 3.0: fmi3EnterEventMode, fmi3EnterStepMode; fmi3UpdateDiscreteStates */
typedef int (*mode_fn)(void *);
typedef int (*update_fn)(void *, bool *, bool *, bool *, bool *, bool *, double *);
/* FMI 2.0: fmi2GetBooleanStatus, fmi2GetRealStatus */
typedef int (*boolean_status_fn)(void *, int, int *);
typedef int (*real_status_fn)(void *, int, double *);

enum {
    RUN_OK = 0,
    RUN_FAILED_CALL = 1,
    RUN_NOT_FINITE = 2,
    RUN_TERMINATED = 3,
    RUN_EARLY_RETURN = 4,
    RUN_EVENT_ITERATIONS = 5,
    RUN_EVENT_OFF_GRID = 6
};
enum {
    CALL_SET_REAL = 0,
    CALL_DO_STEP = 1,
    CALL_GET_REAL = 2,
    CALL_SET_INTEGER = 3,
    CALL_GET_INTEGER = 4,
    CALL_SET_BOOLEAN = 5,
    CALL_GET_BOOLEAN = 6,
    CALL_SET_PART = 7,
    CALL_GET_PART = 8,
    CALL_ENTER_EVENT_MODE = 9,
    CALL_UPDATE_DISCRETE_STATES = 10,
    CALL_ENTER_STEP_MODE = 11
};
enum { MAX_EVENT_ITERATIONS = 1000 }; /* fmi3UpdateDiscreteStates calls in one Event Mode */
enum { FMI2_LAST_SUCCESSFUL_TIME = 2, FMI2_TERMINATED = 3 }; /* fmi2StatusKind */
/* the C type of a Part's values (master/stepper.py PART_TYPES) */
enum {
    P_FLOAT32 = 0,
    P_INT8,
    P_UINT8,
    P_INT16,
    P_UINT16,
    P_INT32,
    P_UINT32,
    P_ENUMERATION,
    P_BOOLEAN,
    P_INT64_BITS,
    P_UINT64_BITS
};

/* Integer (and Enumeration) or Boolean variables of a unit: they sit in its double buffer
 * from position `at` on (after its Reals) and move through an int array. */
typedef struct {
    set_int_fn set;
    get_int_fn get;
    const unsigned int *vr;
    int *values;
    int64_t n;
    int64_t at;
} IntPart;

/* FMI 3.0: the values of one type (not Float64) of a unit, at `positions` of its double
 * buffer, moved by one fmi3Set/Get<Type> call through `values` (n values of the C type). */
typedef struct {
    int64_t type; /* P_* */
    void *set, *get;
    const unsigned int *vr;
    int64_t nvr;
    void *values;
    int64_t n;
    const int64_t *positions;
} Part;

typedef struct {
    void *component;
    set_real_fn set_real;
    do_step_fn do_step;
    get_real_fn get_real;
    const unsigned int *in_vr;
    double *inputs;
    int64_t n_in;      /* every input in the buffer */
    int64_t n_real_in; /* the Reals among them, first */
    const unsigned int *out_vr;
    double *outputs;
    int64_t n_out;
    int64_t n_real_out;
    const unsigned int *read_vr; /* the Real outputs fmi2GetReal fetches */
    const int64_t *read_pos;     /* their positions in outputs, NULL: all of them in order */
    double *read_values;         /* scratch for them (with read_pos) */
    int64_t n_read;
    IntPart in_int, in_bool, out_int, out_bool;
    const double *const *gather_src; /* inputs[gather_dst[k]] = *gather_src[k] */
    const int64_t *gather_dst;
    int64_t n_gather;
    const int64_t *refresh; /* units (plan positions) refreshed after this one steps */
    int64_t n_refresh;
    int64_t step_ns;
    double step_s;
    int64_t column;      /* first column of its outputs in a snapshot row */
    double t;            /* in/out: the unit's time, as FmuUnit.t */
    double wall_s;       /* out: accumulated wall time of its gather, set, doStep, get, refreshes */
    double do_step_s;    /* out: accumulated wall time of its fmi2DoStep calls alone */
    int64_t n_float_out; /* the outputs that must be finite (the first of the buffer) */
    /* FMI 2.0: fmi2GetBooleanStatus and fmi2GetRealStatus (after fmi2Discard), or NULL */
    boolean_status_fn boolean_status;
    real_status_fn real_status;
    /* FMI 3.0: set_real, get_real, do_step are fmi3SetFloat64, fmi3GetFloat64, fmi3DoStep */
    int64_t fmi3;
    int64_t n_real_in_vr;  /* value references of the Float64 inputs (n_real_in values) */
    int64_t n_read_values; /* values of the read_vr (n_read value references) */
    Part *in_parts, *out_parts;
    int64_t n_in_parts, n_out_parts;
    double ended_t; /* out: the time it reached when it ended the simulation */
    /* FMI 3.0 with eventModeUsed: refreshes and the FMU's own events in Event Mode */
    int64_t event_mode;
    mode_fn enter_event_mode, enter_step_mode;
    update_fn update_discrete_states;
    int64_t next_event_ns; /* in/out: the FMU's next time event, -1 none */
} Unit;

typedef struct {
    Unit *units; /* in Gauss-Seidel order */
    int64_t n_units;
    int64_t base_ns;
    double *snapshots; /* (rows, width): every unit's outputs at the end of each base step */
    int64_t width;
    uint8_t *reported; /* (rows, n_units): 1 where the unit stepped and its outputs count */
    uint8_t *due;      /* scratch (n_units): due at t and not stepped yet */
    int64_t calls;     /* in/out: FMI calls made */
    int32_t failure;   /* out: RUN_* */
    int32_t failed_unit, failed_call, failed_status;
    int64_t failed_t_ns, failed_output;
    int64_t busy_unit;   /* out: the unit being stepped now (read by another thread), -1 none */
    int64_t failed_part; /* out: the Part of a failed CALL_SET_PART / CALL_GET_PART */
    int64_t ended_unit;  /* out: the unit that ended the simulation (RUN_TERMINATED), -1 */
} Plan;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts); /* time.perf_counter's clock on Linux */
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void gather(Unit *u)
{
    for (int64_t k = 0; k < u->n_gather; ++k) u->inputs[u->gather_dst[k]] = *u->gather_src[k];
}

/* The run failed (RUN_*) at unit `unit`: 0, for the callers to return. */
static int fail(Plan *p, int64_t unit, int failure)
{
    p->failure = failure;
    p->failed_unit = (int32_t)unit;
    return 0;
}

static int fail_call(Plan *p, int64_t unit, int call, int status)
{
    p->failed_call = call;
    p->failed_status = status;
    return fail(p, unit, RUN_FAILED_CALL);
}

/* Integers from the double buffer (exact: they came from an int), booleans as 0/1. */
static int set_ints(IntPart *part, void *component, const double *buffer, int boolean)
{
    for (int64_t k = 0; k < part->n; ++k)
        part->values[k] = boolean ? buffer[part->at + k] != 0.0 : (int)buffer[part->at + k];
    return part->set(component, part->vr, (size_t)part->n, part->values);
}

static int get_ints(IntPart *part, void *component, double *buffer, int boolean)
{
    int status = part->get(component, part->vr, (size_t)part->n, part->values);
    for (int64_t k = 0; k < part->n; ++k)
        buffer[part->at + k] = boolean ? (double)(part->values[k] != 0) : (double)part->values[k];
    return status;
}

/* The Parts held as numbers of a C type: X(P_* tag, the type); Booleans and the 64-bit ones
 * (their bits) apart. */
#define NUMBER_PARTS(X)                                                                            \
    X(P_FLOAT32, float)                                                                            \
    X(P_INT8, int8_t)                                                                              \
    X(P_UINT8, uint8_t)                                                                            \
    X(P_INT16, int16_t)                                                                            \
    X(P_UINT16, uint16_t)                                                                          \
    X(P_INT32, int32_t)                                                                            \
    X(P_UINT32, uint32_t)                                                                          \
    X(P_ENUMERATION, int64_t)

/* An FMI 3.0 Part's values from the double buffer (exact: they came from the type), and back. */
static int set_part(Part *part, void *component, const double *buffer)
{
    const int64_t *at = part->positions;
    for (int64_t k = 0; k < part->n; ++k) {
        const double x = buffer[at[k]];
        switch (part->type) {
#define SET_CASE(tag, type)                                                                        \
    case tag:                                                                                      \
        ((type *)part->values)[k] = (type)x;                                                       \
        break;
            NUMBER_PARTS(SET_CASE)
#undef SET_CASE
        case P_BOOLEAN:
            ((bool *)part->values)[k] = x != 0.0;
            break;
        default:
            memcpy((int64_t *)part->values + k, buffer + at[k], 8); /* the 64 bits */
        }
    }
    return ((set3_fn)part->set)(component, part->vr, (size_t)part->nvr, part->values,
                                (size_t)part->n);
}

static int get_part(Part *part, void *component, double *buffer)
{
    const int status =
        ((get3_fn)part->get)(component, part->vr, (size_t)part->nvr, part->values, (size_t)part->n);
    const int64_t *at = part->positions;
    for (int64_t k = 0; k < part->n; ++k) {
        switch (part->type) {
#define GET_CASE(tag, type)                                                                        \
    case tag:                                                                                      \
        buffer[at[k]] = (double)((type *)part->values)[k];                                         \
        break;
            NUMBER_PARTS(GET_CASE)
#undef GET_CASE
        case P_BOOLEAN:
            buffer[at[k]] = ((bool *)part->values)[k] ? 1.0 : 0.0;
            break;
        default:
            memcpy(buffer + at[k], (int64_t *)part->values + k, 8);
        }
    }
    return status;
}

static int fail_part(Plan *p, int64_t unit, int call, int64_t part, int status)
{
    p->failed_part = part;
    return fail_call(p, unit, call, status);
}

/* Unit i's Real inputs set (fmi2SetReal, fmi3SetFloat64): 1, or 0 on a failed call. */
static int set_reals(Plan *p, int64_t i)
{
    Unit *u = &p->units[i];
    const int status =
        u->fmi3 ? ((set3_fn)(void *)u->set_real)(u->component, u->in_vr, (size_t)u->n_real_in_vr,
                                                 u->inputs, (size_t)u->n_real_in)
                : u->set_real(u->component, u->in_vr, (size_t)u->n_real_in, u->inputs);
    return status > 1 ? fail_call(p, i, CALL_SET_REAL, status) : 1;
}

/* Unit i's Real outputs read (fmi2GetReal, fmi3GetFloat64) into its outputs, through
 * read_values when read_pos places them: 1, or 0 on a failed call. */
static int get_reals(Plan *p, int64_t i)
{
    Unit *u = &p->units[i];
    double *into = u->read_pos ? u->read_values : u->outputs;
    const int64_t n = u->fmi3 ? u->n_read_values : u->n_read;
    const int status =
        u->fmi3 ? ((get3_fn)(void *)u->get_real)(u->component, u->read_vr, (size_t)u->n_read, into,
                                                 (size_t)u->n_read_values)
                : u->get_real(u->component, u->read_vr, (size_t)u->n_read, into);
    if (status > 1) return fail_call(p, i, CALL_GET_REAL, status);
    if (u->read_pos)
        for (int64_t k = 0; k < n; ++k) u->outputs[u->read_pos[k]] = into[k];
    return 1;
}

static int set_inputs(Plan *p, int64_t i)
{
    Unit *u = &p->units[i];
    int status;
    if (u->n_real_in && !set_reals(p, i)) return 0;
    if (u->fmi3) { /* FMI 3.0: the other types by Part */
        for (int64_t k = 0; k < u->n_in_parts; ++k)
            if ((status = set_part(&u->in_parts[k], u->component, u->inputs)) > 1)
                return fail_part(p, i, CALL_SET_PART, k, status);
        return 1;
    }
    if (u->in_int.n && (status = set_ints(&u->in_int, u->component, u->inputs, 0)) > 1)
        return fail_call(p, i, CALL_SET_INTEGER, status);
    if (u->in_bool.n && (status = set_ints(&u->in_bool, u->component, u->inputs, 1)) > 1)
        return fail_call(p, i, CALL_SET_BOOLEAN, status);
    return 1;
}

static int get_outputs(Plan *p, int64_t i)
{
    Unit *u = &p->units[i];
    int status;
    if (u->n_read && !get_reals(p, i)) return 0;
    if (u->fmi3) {
        for (int64_t k = 0; k < u->n_out_parts; ++k)
            if ((status = get_part(&u->out_parts[k], u->component, u->outputs)) > 1)
                return fail_part(p, i, CALL_GET_PART, k, status);
        return 1;
    }
    if (u->out_int.n && (status = get_ints(&u->out_int, u->component, u->outputs, 0)) > 1)
        return fail_call(p, i, CALL_GET_INTEGER, status);
    if (u->out_bool.n && (status = get_ints(&u->out_bool, u->component, u->outputs, 1)) > 1)
        return fail_call(p, i, CALL_GET_BOOLEAN, status);
    return 1;
}

/* An Event Mode of FMI 3.0 unit i (refresh: its inputs set first): the discrete states
 * updated until they settle, the FMU's next time event kept (a communication point of the
 * unit), its outputs read, back to Step Mode. 0 on a failure; *ended when the FMU asks to end
 * the simulation (it then stays in Event Mode). */
static int event_mode(Plan *p, int64_t i, int refresh, int *ended)
{
    Unit *u = &p->units[i];
    int status = u->enter_event_mode(u->component);
    if (status > 1) return fail_call(p, i, CALL_ENTER_EVENT_MODE, status);
    if (refresh && !set_inputs(p, i)) return 0;
    bool need = true, terminate = false, nominals = false, values = false, defined = false;
    double next = 0.0;
    int64_t k = 0;
    for (; k < MAX_EVENT_ITERATIONS; ++k) {
        status = u->update_discrete_states(u->component, &need, &terminate, &nominals, &values,
                                           &defined, &next);
        if (status > 1) return fail_call(p, i, CALL_UPDATE_DISCRETE_STATES, status);
        if (terminate || !need) break;
    }
    if (k == MAX_EVENT_ITERATIONS) return fail(p, i, RUN_EVENT_ITERATIONS);
    u->next_event_ns = -1;
    if (defined) {
        const double ns = next * 1e9;
        const int64_t rounded = llround(ns);
        if (fabs(ns - (double)rounded) > 1e-3 || rounded % u->step_ns) {
            u->ended_t = next;
            return fail(p, i, RUN_EVENT_OFF_GRID);
        }
        u->next_event_ns = rounded;
    }
    if (!get_outputs(p, i)) return 0;
    if (terminate) {
        *ended = 1;
        return 1;
    }
    status = u->enter_step_mode(u->component);
    if (status > 1) return fail_call(p, i, CALL_ENTER_STEP_MODE, status);
    return 1;
}

/* One unit's step at t_ns and the refreshes it triggers; 0 on a failed call. */
static int step_unit(Plan *p, int64_t i, int64_t t_ns)
{
    Unit *u = &p->units[i];
    double t_s = (double)t_ns / 1e9, t0 = now_s();
    p->busy_unit = i;
    gather(u);
    if (!set_inputs(p, i)) return 0;
    u->t = t_s;
    double t1 = now_s();
    int status, ended = 0;
    if (u->fmi3) {
        bool event = false, terminate = false, early = false;
        double reached = t_s + u->step_s;
        status = ((do_step3_fn)(void *)u->do_step)(u->component, t_s, u->step_s, true, &event,
                                                   &terminate, &early, &reached);
        u->do_step_s += now_s() - t1;
        if (status > 1) return fail_call(p, i, CALL_DO_STEP, status);
        if (early) { /* not allowed (earlyReturnAllowed = false) */
            u->ended_t = reached;
            return fail(p, i, RUN_EARLY_RETURN);
        }
        if (terminate) {
            ended = 1;
            u->ended_t = reached;
        } else if (u->event_mode &&
                   (event || (u->next_event_ns >= 0 && u->next_event_ns <= t_ns + u->step_ns))) {
            u->t = t_s + u->step_s; /* the event is at the step's end */
            if (!event_mode(p, i, 0, &ended)) return 0;
            if (ended) u->ended_t = t_s + u->step_s;
        }
    } else {
        status = u->do_step(u->component, t_s, u->step_s, 1);
        u->do_step_s += now_s() - t1;
        if (status == 2 && u->boolean_status) { /* fmi2Discard: did it end the simulation? */
            int terminated = 0;
            double reached = t_s;
            if (u->boolean_status(u->component, FMI2_TERMINATED, &terminated) <= 1 && terminated) {
                if (u->real_status(u->component, FMI2_LAST_SUCCESSFUL_TIME, &reached) > 1)
                    reached = t_s;
                ended = 1;
                u->ended_t = reached;
                status = 0;
            }
        }
        if (status > 1) return fail_call(p, i, CALL_DO_STEP, status);
    }
    u->t = ended ? u->ended_t : t_s + u->step_s;
    if (ended) p->ended_unit = i;
    if (!get_outputs(p, i)) return 0;
    for (int64_t r = 0; r < u->n_refresh; ++r) {
        int64_t j = u->refresh[r];
        if (p->due[j]) continue; /* it gathers fresh inputs when it steps */
        gather(&p->units[j]);
        if (p->units[j].event_mode) { /* FMI 3.0: a get after a set in Event Mode only */
            int refresh_ended = 0;
            if (!event_mode(p, j, 1, &refresh_ended)) return 0;
            if (refresh_ended) {
                p->ended_unit = j;
                p->units[j].ended_t = p->units[j].t;
            }
        } else if (!set_inputs(p, j) || !get_outputs(p, j)) {
            return 0;
        }
        p->calls += 2;
    }
    u->wall_s += now_s() - t0;
    p->calls += 3;
    return 1;
}

/* First non-finite output of unit i, -1 if all are finite. */
static int64_t first_not_finite(const Unit *u)
{
    for (int64_t k = 0; k < u->n_float_out; ++k)
        if (!isfinite(u->outputs[k])) return k;
    return -1;
}

/* Run n_steps base steps from t_ns. Returns the number of snapshot rows written; on a failed
 * FMI call the failing step writes no row; on a non-finite output the last row holds the
 * units reported before the failing one (as the Python loop delivers them). */
int64_t cosim_run_steps(Plan *p, int64_t t_ns, int64_t n_steps)
{
    p->failure = RUN_OK;
    p->ended_unit = -1;
    for (int64_t row = 0; row < n_steps; ++row) {
        uint8_t *reported = p->reported + row * p->n_units;
        for (int64_t i = 0; i < p->n_units; ++i) {
            p->due[i] = (t_ns % p->units[i].step_ns) == 0;
            reported[i] = p->due[i];
        }
        for (int64_t i = 0; i < p->n_units; ++i) {
            if (!p->due[i]) continue;
            p->due[i] = 0;
            if (!step_unit(p, i, t_ns)) {
                p->failed_t_ns = t_ns;
                return row;
            }
        }
        double *snapshot = p->snapshots + row * p->width;
        for (int64_t i = 0; i < p->n_units; ++i) {
            const Unit *u = &p->units[i];
            if (u->n_out)
                memcpy(snapshot + u->column, u->outputs, (size_t)u->n_out * sizeof(double));
        }
        for (int64_t i = 0; i < p->n_units; ++i) {
            if (!reported[i]) continue;
            int64_t bad = first_not_finite(&p->units[i]);
            if (bad >= 0) {
                p->failure = RUN_NOT_FINITE;
                p->failed_unit = (int32_t)i;
                p->failed_output = bad;
                p->failed_t_ns = t_ns + p->units[i].step_ns; /* the end of its step */
                memset(reported + i, 0, (size_t)(p->n_units - i));
                return row + 1;
            }
        }
        if (p->ended_unit >= 0) { /* a unit ended the simulation in this base step */
            reported[p->ended_unit] = 0;
            p->failure = RUN_TERMINATED;
            p->failed_t_ns = t_ns;
            return row + 1;
        }
        t_ns += p->base_ns;
    }
    return n_steps;
}
