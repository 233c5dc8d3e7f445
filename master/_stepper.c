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
 * Python). Python (master/stepper.py) builds the plan, reads the failure
 * fields and raises the errors with the unit's name, the FMI function, the time and the
 * variable. The FMI status codes are fmi2's: above fmi2Warning (1) is a failure.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <time.h>

typedef int (*set_real_fn)(void *, const unsigned int *, size_t, const double *);
typedef int (*get_real_fn)(void *, const unsigned int *, size_t, double *);
typedef int (*set_int_fn)(void *, const unsigned int *, size_t, const int *);
typedef int (*get_int_fn)(void *, const unsigned int *, size_t, int *);
typedef int (*do_step_fn)(void *, double, double, int);

enum { RUN_OK = 0, RUN_FAILED_CALL = 1, RUN_NOT_FINITE = 2 };
enum { CALL_SET_REAL = 0, CALL_DO_STEP = 1, CALL_GET_REAL = 2, CALL_SET_INTEGER = 3,
       CALL_GET_INTEGER = 4, CALL_SET_BOOLEAN = 5, CALL_GET_BOOLEAN = 6 };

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
    int64_t column;   /* first column of its outputs in a snapshot row */
    double t;         /* in/out: the unit's time, as FmuUnit.t */
    double wall_s;    /* out: accumulated wall time of its gather, set, doStep, get, refreshes */
    double do_step_s; /* out: accumulated wall time of its fmi2DoStep calls alone */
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
    int64_t busy_unit; /* out: the unit being stepped now (read by another thread), -1 none */
} Plan;

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts); /* time.perf_counter's clock on Linux */
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void gather(Unit *u) {
    for (int64_t k = 0; k < u->n_gather; ++k)
        u->inputs[u->gather_dst[k]] = *u->gather_src[k];
}

static int fail_call(Plan *p, int64_t unit, int call, int status) {
    p->failure = RUN_FAILED_CALL;
    p->failed_unit = (int32_t)unit;
    p->failed_call = call;
    p->failed_status = status;
    return 0;
}

/* Integers from the double buffer (exact: they came from an int), booleans as 0/1. */
static int set_ints(IntPart *part, void *component, const double *buffer, int boolean) {
    for (int64_t k = 0; k < part->n; ++k)
        part->values[k] = boolean ? buffer[part->at + k] != 0.0 : (int)buffer[part->at + k];
    return part->set(component, part->vr, (size_t)part->n, part->values);
}

static int get_ints(IntPart *part, void *component, double *buffer, int boolean) {
    int status = part->get(component, part->vr, (size_t)part->n, part->values);
    for (int64_t k = 0; k < part->n; ++k)
        buffer[part->at + k] = boolean ? (double)(part->values[k] != 0) : (double)part->values[k];
    return status;
}

static int set_inputs(Plan *p, int64_t i) {
    Unit *u = &p->units[i];
    int status;
    if (u->n_real_in) {
        status = u->set_real(u->component, u->in_vr, (size_t)u->n_real_in, u->inputs);
        if (status > 1) return fail_call(p, i, CALL_SET_REAL, status);
    }
    if (u->in_int.n && (status = set_ints(&u->in_int, u->component, u->inputs, 0)) > 1)
        return fail_call(p, i, CALL_SET_INTEGER, status);
    if (u->in_bool.n && (status = set_ints(&u->in_bool, u->component, u->inputs, 1)) > 1)
        return fail_call(p, i, CALL_SET_BOOLEAN, status);
    return 1;
}

static int get_outputs(Plan *p, int64_t i) {
    Unit *u = &p->units[i];
    int status;
    if (u->n_read) {
        double *into = u->read_pos ? u->read_values : u->outputs;
        status = u->get_real(u->component, u->read_vr, (size_t)u->n_read, into);
        if (status > 1) return fail_call(p, i, CALL_GET_REAL, status);
        if (u->read_pos)
            for (int64_t k = 0; k < u->n_read; ++k) u->outputs[u->read_pos[k]] = into[k];
    }
    if (u->out_int.n && (status = get_ints(&u->out_int, u->component, u->outputs, 0)) > 1)
        return fail_call(p, i, CALL_GET_INTEGER, status);
    if (u->out_bool.n && (status = get_ints(&u->out_bool, u->component, u->outputs, 1)) > 1)
        return fail_call(p, i, CALL_GET_BOOLEAN, status);
    return 1;
}

/* One unit's step at t_ns and the refreshes it triggers; 0 on a failed call. */
static int step_unit(Plan *p, int64_t i, int64_t t_ns) {
    Unit *u = &p->units[i];
    double t_s = (double)t_ns / 1e9, t0 = now_s();
    p->busy_unit = i;
    gather(u);
    if (!set_inputs(p, i)) return 0;
    u->t = t_s;
    double t1 = now_s();
    int status = u->do_step(u->component, t_s, u->step_s, 1);
    u->do_step_s += now_s() - t1;
    if (status > 1) return fail_call(p, i, CALL_DO_STEP, status);
    u->t = t_s + u->step_s;
    if (!get_outputs(p, i)) return 0;
    for (int64_t r = 0; r < u->n_refresh; ++r) {
        int64_t j = u->refresh[r];
        if (p->due[j]) continue; /* it gathers fresh inputs when it steps */
        gather(&p->units[j]);
        if (!set_inputs(p, j) || !get_outputs(p, j)) return 0;
        p->calls += 2;
    }
    u->wall_s += now_s() - t0;
    p->calls += 3;
    return 1;
}

/* First non-finite output of unit i, -1 if all are finite. */
static int64_t first_not_finite(const Unit *u) {
    for (int64_t k = 0; k < u->n_out; ++k)
        if (!isfinite(u->outputs[k])) return k;
    return -1;
}

/* Run n_steps base steps from t_ns. Returns the number of snapshot rows written; on a failed
 * FMI call the failing step writes no row; on a non-finite output the last row holds the
 * units reported before the failing one (as the Python loop delivers them). */
int64_t cosim_run_steps(Plan *p, int64_t t_ns, int64_t n_steps) {
    p->failure = RUN_OK;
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
        t_ns += p->base_ns;
    }
    return n_steps;
}
