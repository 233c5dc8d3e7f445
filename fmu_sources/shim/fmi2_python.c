/*
 * FMI 2.0 Co-Simulation front end for units written in Python.
 *
 * One compiled copy serves every Python unit: at fmi2Instantiate it loads
 * <resources>/slave.py under a module name unique to the instance (so several FMUs, or one
 * FMU twice, never clash in one process) and calls its create(instance_name, resources_dir).
 *
 * Why not pythonfmu's wrapper: it turns every Python exception into fmi2Fatal, a failed step
 * into fmi2Discard, checks no calling sequence, and passes every value through Python lists.
 * Here:
 *   - an explicit state machine with an allowed-state mask per call (as the Reference FMUs do);
 *   - a Python exception is fmi2Error, its message sent through the FMI logger;
 *   - Real variables live in one float64 numpy array owned by the slave; fmi2GetReal and
 *     fmi2SetReal read and write it directly (no Python call), and fmi2SetReal rejects
 *     NaN/inf and variables that may not be set in the current state, naming the variable;
 *   - a slave whose step is compiled hands over its step function at the end of
 *     initialization (slave.native_step()): fmi2DoStep then calls it directly, without
 *     Python and without the GIL, and only a failed step goes back to Python for its message;
 *     it may hand over an outputs function too, with the Reals it computes: those are
 *     computed after a step only when an fmi2GetReal asks for one of them (outputs that no
 *     one reads cost nothing).
 *
 * Hosts that are not Python processes must make libpython's symbols global before loading
 * (dlopen(libpython, RTLD_NOW | RTLD_GLOBAL)) and load this library with RTLD_LAZY; the
 * interpreter is then started here with the sys.path recorded at build time.
 *
 * Written against CPython's limited API (it compiles with Py_LIMITED_API=0x030B0000): a user
 * unit's FMU (cosim build --unit, fmu_sources/user_fmu.py) builds it so, with
 * FMI2_PYTHON_STANDALONE and an FMI2_FUNCTION_PREFIX, as the part behind its loader
 * (fmi2_python_loader.c), which finds libpython and starts the interpreter; the same binary
 * then runs on any CPython >= 3.11. Standalone, it imports nothing of robot-cosim: errors are
 * formatted by the entry module's own format_error, and no pythonpath.txt is read.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_common.h" /* shared with the C units' front end (native/fmi2_common.c) */

/* A slave's compiled step: 0 when it succeeded, else a status the slave explains in Python
 * (slave.native_step_failed). It reads and writes only the slave's Real buffer and its own
 * memory: it runs without the GIL. */
typedef int (*native_step_fn)(void *handle, double t, double h);
/* Its outputs function: writes the outputs the step left out (the Reals marked lazy) for the
 * state of the last step; 0 when it succeeded. Also without the GIL. */
typedef int (*native_outputs_fn)(void *handle);

typedef struct {
    Fmi2Instance fmi;      /* first: the name, callbacks, logging; progress = &progress */
    Fmi2Progress progress; /* state, time */
    char *resources;
    PyObject *module;
    PyObject *slave;
    Py_buffer reals; /* the slave's float64 array of Real variables */
    int have_reals;
    size_t n_reals;
    char **real_names;          /* for messages */
    int *real_set_mask;         /* states in which each Real may be set */
    int *real_feeds;            /* 1 for inputs some output depends on directly */
    int dirty;                  /* such an input changed: call update_outputs before the next get */
    native_step_fn native_step; /* the slave's compiled step, or NULL: do_step in Python */
    void *native_handle;        /* its first argument */
    PyObject *native_owner;     /* what keeps native_handle alive (from slave.native_step()) */
    native_outputs_fn native_outputs; /* computes the lazy Reals, or NULL */
    char *real_lazy;                  /* 1 for the Reals native_outputs writes */
    int lazy_pending;                 /* a step was taken since native_outputs last ran */
} Instance;

/* ---------------------------------------------------------------- logging -- */

/* The function that formats an exception for the logger (a new reference, or NULL): the
 * entry module's format_error (resources/slave.py), else - for the project's own units -
 * fmu_sources.slave.format_error. */
static PyObject *error_formatter(Instance *c)
{
    if (c->module && PyObject_HasAttrString(c->module, "format_error"))
        return PyObject_GetAttrString(c->module, "format_error");
#ifdef FMI2_PYTHON_STANDALONE
    return NULL;
#else
    PyObject *module = PyImport_ImportModule("fmu_sources.slave");
    PyObject *formatter = module ? PyObject_GetAttrString(module, "format_error") : NULL;
    Py_XDECREF(module);
    PyErr_Clear();
    return formatter;
#endif
}

/* Fetch the pending Python exception as text (type: message), log it, clear it. */
static fmi2Status python_error(Instance *c, const char *where)
{
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    PyErr_Fetch(&type, &value, &tb);
    PyErr_NormalizeException(&type, &value, &tb);
    const char *text = "unknown Python error";
    PyObject *formatted = NULL;
    PyObject *formatter = error_formatter(c);
    if (formatter && type) {
        PyObject *none = Py_BuildValue("");
        formatted =
            PyObject_CallFunction(formatter, "OOO", type, value ? value : none, tb ? tb : none);
        Py_DECREF(none);
    }
    Py_XDECREF(formatter);
    if (formatted && PyUnicode_Check(formatted))
        text = PyUnicode_AsUTF8AndSize(formatted, NULL);
    else if (value) {
        Py_XDECREF(formatted);
        formatted = PyObject_Str(value);
        if (formatted) text = PyUnicode_AsUTF8AndSize(formatted, NULL);
    }
    PyErr_Clear();
    LOG_ERROR(c, "%s: %s", where, text ? text : "?");
    Py_XDECREF(formatted);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    return fmi2Error;
}

/* Forward messages the slave queued with self.log(...). */
static void drain_log(Instance *c)
{
    if (!c->slave) return;
    PyObject *messages = PyObject_CallMethod(c->slave, "drain_log", NULL);
    if (!messages) {
        PyErr_Clear();
        return;
    }
    Py_ssize_t n = PyList_Check(messages) ? PyList_Size(messages) : 0;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = PyList_GetItem(messages, i);
        long status = 0;
        const char *category = "logEvents", *text = "";
        if (!PyArg_ParseTuple(item, "lss", &status, &category, &text)) {
            PyErr_Clear();
            continue;
        }
        fmi2_log(c, (fmi2Status)status, category, "%s", text);
    }
    Py_DECREF(messages);
}

/* ------------------------------------------------------------- the Python side -- */

/* load(path): the file as a module of a name no other module in the process has (every copy of
 * this front end in the process shares the interpreter, so the name is chosen there) */
static const char *BOOTSTRAP =
    "import importlib.util, itertools, sys\n"
    "def load(path):\n"
    "    name = next(n for n in (f'_fmu_slave_{k}' for k in itertools.count(1))\n"
    "                if n not in sys.modules and n + '_unit' not in sys.modules)\n"
    "    spec = importlib.util.spec_from_file_location(name, path)\n"
    "    module = importlib.util.module_from_spec(spec)\n"
    "    sys.modules[name] = module\n"
    "    spec.loader.exec_module(module)\n"
    "    return module\n";

static void ensure_python(const char *resources)
{
    if (Py_IsInitialized()) return; /* a Python host, or started by the loader */
    Py_InitializeEx(0);
    /* a non-Python host: add the build environment's sys.path (resources/pythonpath.txt; none
     * in a user unit's FMU, whose loader starts the interpreter itself) */
    char path[4096];
    snprintf(path, sizeof path, "%s/pythonpath.txt", resources);
    FILE *f = fopen(path, "r");
    if (f) {
        PyObject *sys_path = PySys_GetObject("path"); /* borrowed */
        char line[4096];
        while (fgets(line, sizeof line, f)) {
            line[strcspn(line, "\r\n")] = '\0';
            if (line[0] && sys_path) {
                PyObject *entry = PyUnicode_FromString(line);
                PyList_Append(sys_path, entry);
                Py_DECREF(entry);
            }
        }
        fclose(f);
    }
    PyEval_SaveThread(); /* release the GIL; every call below takes it with PyGILState_Ensure */
}

static void forget_native_step(Instance *c)
{
    c->native_step = NULL;
    c->native_handle = NULL;
    c->native_outputs = NULL;
    c->lazy_pending = 0;
    free(c->real_lazy);
    c->real_lazy = NULL;
    Py_CLEAR(c->native_owner);
}

static void release_slave(Instance *c)
{
    forget_native_step(c);
    if (c->have_reals) {
        PyBuffer_Release(&c->reals);
        c->have_reals = 0;
    }
    for (size_t i = 0; c->real_names && i < c->n_reals; i++) free(c->real_names[i]);
    free(c->real_names);
    free(c->real_set_mask);
    free(c->real_feeds);
    c->real_names = NULL;
    c->real_set_mask = NULL;
    c->real_feeds = NULL;
    c->n_reals = 0;
    Py_CLEAR(c->slave);
}

/* Create the slave object and take hold of its Real buffer and variable info. */
static fmi2Status create_slave(Instance *c)
{
    PyObject *info = NULL, *array = NULL, *names = NULL, *masks = NULL, *feeds = NULL;
    c->slave = PyObject_CallMethod(c->module, "create", "ss", c->fmi.instance_name, c->resources);
    if (!c->slave) return python_error(c, "fmi2Instantiate");
    info = PyObject_CallMethod(c->slave, "real_info", NULL);
    if (!info || !PyArg_ParseTuple(info, "OOOO", &array, &names, &masks, &feeds)) {
        Py_XDECREF(info);
        return python_error(c, "fmi2Instantiate (real_info)");
    }
    if (PyObject_GetBuffer(array, &c->reals, PyBUF_WRITABLE | PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) !=
        0) {
        Py_DECREF(info);
        return python_error(c, "fmi2Instantiate (Real buffer)");
    }
    c->have_reals = 1;
    c->n_reals = (size_t)(c->reals.len / (Py_ssize_t)sizeof(double));
    if (c->reals.itemsize != sizeof(double) || strcmp(c->reals.format, "d") != 0 ||
        PyList_Size(names) != (Py_ssize_t)c->n_reals ||
        PyList_Size(masks) != (Py_ssize_t)c->n_reals ||
        PyList_Size(feeds) != (Py_ssize_t)c->n_reals) {
        Py_DECREF(info);
        LOG_ERROR(c, "fmi2Instantiate: slave's Real buffer must be float64 with one name and "
                     "one mask per element");
        return fmi2Error;
    }
    c->real_names = calloc(c->n_reals ? c->n_reals : 1, sizeof(char *));
    c->real_set_mask = calloc(c->n_reals ? c->n_reals : 1, sizeof(int));
    c->real_feeds = calloc(c->n_reals ? c->n_reals : 1, sizeof(int));
    for (size_t i = 0; i < c->n_reals; i++) {
        const char *name = PyUnicode_AsUTF8AndSize(PyList_GetItem(names, (Py_ssize_t)i), NULL);
        if (!name) PyErr_Clear();
        c->real_names[i] = strdup(name ? name : "?");
        c->real_set_mask[i] = (int)PyLong_AsLong(PyList_GetItem(masks, (Py_ssize_t)i));
        c->real_feeds[i] = (int)PyLong_AsLong(PyList_GetItem(feeds, (Py_ssize_t)i));
    }
    Py_DECREF(info);
    return fmi2OK;
}

/* Call slave.<method>(*args); a Python exception becomes fmi2Error. */
static fmi2Status call_slave(Instance *c, const char *fn, const char *method, const char *format,
                             ...)
{
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *callable = PyObject_GetAttrString(c->slave, method);
    PyObject *result = NULL;
    if (callable) {
        va_list args;
        va_start(args, format);
        PyObject *tuple = format ? Py_VaBuildValue(format, args) : PyTuple_New(0);
        va_end(args);
        if (tuple && !PyTuple_Check(tuple)) {
            PyObject *one = PyTuple_Pack(1, tuple);
            Py_DECREF(tuple);
            tuple = one;
        }
        if (tuple) {
            result = PyObject_Call(callable, tuple, NULL);
            Py_DECREF(tuple);
        }
        Py_DECREF(callable);
    }
    fmi2Status status = fmi2OK;
    if (!result) status = python_error(c, fn);
    Py_XDECREF(result);
    drain_log(c);
    PyGILState_Release(gil);
    return status;
}

/* ------------------------------------------------------------------ FMI API -- */

/* Release c's slave and module and free c; called holding the GIL (gil), which it releases. */
static void free_instance(Instance *c, PyGILState_STATE gil)
{
    release_slave(c);
    Py_CLEAR(c->module);
    PyGILState_Release(gil);
    free(c->resources);
    fmi2_free_instance(c);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)fmuGUID;
    (void)visible;
    if (!fmuResourceLocation) return NULL;
    Instance *c = fmi2_new_instance(sizeof(Instance), instanceName, fmuType, functions, loggingOn);
    if (!c) return NULL;
    c->fmi.progress = &c->progress;
    c->progress.stop_time = NAN; /* until fmi2SetupExperiment defines one */
    const char *loc = fmuResourceLocation;
    if (strncmp(loc, "file://", 7) == 0) loc += 7;
    if (strncmp(loc, "localhost/", 10) == 0) loc += 9;
    c->resources = strdup(loc);
    size_t n = strlen(c->resources);
    if (n > 1 && c->resources[n - 1] == '/') c->resources[n - 1] = '\0';
    /* undo %20 etc. in the URI */
    for (char *r = c->resources, *w = c->resources;; r++, w++) {
        if (r[0] == '%' && r[1] && r[2]) {
            char hex[3] = {r[1], r[2], 0};
            *w = (char)strtol(hex, NULL, 16);
            r += 2;
        } else {
            *w = *r;
        }
        if (!*r) break;
    }

    ensure_python(c->resources);
    PyGILState_STATE gil = PyGILState_Ensure();
    fmi2Status status = fmi2Error;
    PyObject *globals = PyDict_New();
    PyDict_SetItemString(globals, "__builtins__", PyEval_GetBuiltins());
    PyObject *code = Py_CompileString(BOOTSTRAP, "<fmi2_python bootstrap>", Py_file_input);
    PyObject *ran = code ? PyEval_EvalCode(code, globals, globals) : NULL;
    Py_XDECREF(code);
    if (!ran) {
        python_error(c, "fmi2Instantiate (bootstrap)");
    } else {
        Py_DECREF(ran);
        char path[4096];
        snprintf(path, sizeof path, "%s/slave.py", c->resources);
        PyObject *load = PyDict_GetItemString(globals, "load"); /* borrowed */
        c->module = PyObject_CallFunction(load, "s", path);
        if (!c->module)
            python_error(c, "fmi2Instantiate (loading slave.py)");
        else
            status = create_slave(c);
        drain_log(c);
    }
    Py_DECREF(globals);
    if (status != fmi2OK) {
        free_instance(c, gil);
        return NULL;
    }
    PyGILState_Release(gil);
    c->progress.state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component component)
{
    Instance *c = component;
    if (!fmi2_is_live(c)) return; /* NULL, or freed before */
    PyGILState_STATE gil = PyGILState_Ensure();
    if (c->slave && !(c->progress.state & ST_TERMINATED)) {
        PyObject *r = PyObject_CallMethod(c->slave, "terminate", NULL);
        if (!r) PyErr_Clear();
        Py_XDECREF(r);
    }
    free_instance(c, gil);
}

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    Instance *c = component;
    if (fmi2_setup_experiment(c, startTime, stopTimeDefined, stopTime) != fmi2OK) return fmi2Error;
    return fmi2_fail(c, call_slave(c, "fmi2SetupExperiment", "setup_experiment", "(ddd)", startTime,
                                   stopTimeDefined ? stopTime : NAN,
                                   toleranceDefined ? tolerance : NAN));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component)
{
    Instance *c = component;
    if (!fmi2_allowed(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    fmi2Status status =
        call_slave(c, "fmi2EnterInitializationMode", "enter_initialization_mode", NULL);
    if (status == fmi2OK) c->progress.state = ST_INIT_MODE;
    return fmi2_fail(c, status);
}

/* Mark the lazy Reals from a list of value references; 0 on a bad list. */
static int take_lazy_reals(Instance *c, PyObject *refs)
{
    if (!PyList_Check(refs)) return 0;
    c->real_lazy = calloc(c->n_reals ? c->n_reals : 1, 1);
    for (Py_ssize_t i = 0; i < PyList_Size(refs); i++) {
        long vr = PyLong_AsLong(PyList_GetItem(refs, i));
        if (vr < 0 || (size_t)vr >= c->n_reals) return 0;
        c->real_lazy[vr] = 1;
    }
    return 1;
}

/* Take the slave's compiled step if it has one: slave.native_step() returns None,
 * (function address, handle address, owner) or (function address, handle address, owner,
 * outputs function address, [value references of the Reals it writes]); the owner keeps the
 * handle alive. */
static fmi2Status bind_native_step(Instance *c)
{
    PyGILState_STATE gil = PyGILState_Ensure();
    fmi2Status status = fmi2OK;
    forget_native_step(c);
    PyObject *result = PyObject_HasAttrString(c->slave, "native_step")
                           ? PyObject_CallMethod(c->slave, "native_step", NULL)
                           : Py_BuildValue("");
    unsigned long long function = 0, handle = 0, outputs = 0;
    PyObject *owner = NULL, *lazy = NULL;
    if (!result) {
        status = python_error(c, "fmi2ExitInitializationMode (native_step)");
    } else if (result != Py_None) {
        if (!PyArg_ParseTuple(result, "KKO|KO", &function, &handle, &owner, &outputs, &lazy) ||
            !function || (lazy && (!outputs || !take_lazy_reals(c, lazy)))) {
            PyErr_Clear();
            forget_native_step(c);
            LOG_ERROR(c, "fmi2ExitInitializationMode: slave.native_step() must return None, "
                         "(function address, handle address, owner) or those and (outputs "
                         "function address, [value references])");
            status = fmi2Error;
        } else {
            c->native_step = (native_step_fn)(uintptr_t)function;
            c->native_handle = (void *)(uintptr_t)handle;
            c->native_outputs = lazy ? (native_outputs_fn)(uintptr_t)outputs : NULL;
            Py_INCREF(owner);
            c->native_owner = owner;
        }
    }
    Py_XDECREF(result);
    PyGILState_Release(gil);
    return status;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component)
{
    Instance *c = component;
    if (!fmi2_allowed(c, "fmi2ExitInitializationMode", ST_INIT_MODE)) return fmi2Error;
    fmi2Status status = call_slave(c, "fmi2ExitInitializationMode", "exit_initialization_mode",
                                   "(d)", c->progress.time);
    if (status == fmi2OK) status = bind_native_step(c);
    c->dirty = 0;
    if (status == fmi2OK) c->progress.state = ST_STEP_COMPLETE;
    return fmi2_fail(c, status);
}

fmi2Status fmi2Terminate(fmi2Component component)
{
    Instance *c = component;
    if (!fmi2_allowed(c, "fmi2Terminate", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_ERROR))
        return fmi2Error;
    fmi2Status status = call_slave(c, "fmi2Terminate", "terminate", NULL);
    c->progress.state = ST_TERMINATED;
    return status;
}

fmi2Status fmi2Reset(fmi2Component component)
{
    Instance *c = component;
    if (!fmi2_allowed(c, "fmi2Reset", ST_ANY)) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    release_slave(c);
    fmi2Status status = create_slave(c);
    drain_log(c);
    PyGILState_Release(gil);
    c->progress.state = status == fmi2OK ? ST_INSTANTIATED : ST_ERROR;
    c->progress.time = 0.0;
    return status;
}

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    (void)noSetPrior;
    Instance *c = component;
    if (!fmi2_step_allowed(c, t, h)) return fmi2Error;
    fmi2Status status = fmi2OK;
    if (c->native_step) {
        int failed = c->native_step(c->native_handle, t, h);
        if (failed) /* the slave says what went wrong (and raises: fmi2Error) */
            status = call_slave(c, "fmi2DoStep", "native_step_failed", "(idd)", failed, t, h);
        if (failed && status == fmi2OK) status = fmi2Error;
        if (!failed && c->native_outputs) c->lazy_pending = 1;
    } else {
        status = call_slave(c, "fmi2DoStep", "do_step", "(dd)", t, h);
    }
    c->dirty = 0; /* do_step computed the outputs from the inputs as they are */
    if (status == fmi2OK)
        c->progress.time = t + h;
    else
        c->progress.state = ST_STEP_FAILED;
    return status;
}

/* --------------------------------------------------------- Real variables -- */

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *c = component;
    if (!fmi2_values_allowed(c, "fmi2GetReal", ST_ANY, vr, value, nvr)) return fmi2Error;
    if (c->dirty && (c->progress.state & (ST_INIT_MODE | ST_STEP_COMPLETE))) {
        /* direct feedthrough: bring the outputs up to date with the inputs just set */
        c->dirty = 0;
        fmi2Status status = call_slave(c, "fmi2GetReal", "update_outputs", NULL);
        if (status != fmi2OK) return fmi2_fail(c, status);
    }
    const double *reals = c->reals.buf;
    for (size_t i = 0; i < nvr; i++) {
        if (!fmi2_known_vr(c, "fmi2GetReal", "Real", vr[i], c->n_reals)) return fmi2Error;
        if (c->lazy_pending && c->real_lazy[vr[i]]) { /* the outputs the step left out */
            c->lazy_pending = 0;
            if (c->native_outputs(c->native_handle) != 0) {
                LOG_ERROR(c, "fmi2GetReal: the compiled outputs of %s failed",
                          c->real_names[vr[i]]);
                return fmi2Error;
            }
        }
        value[i] = reals[vr[i]];
        if (!fmi2_finite_output(c, c->real_names[vr[i]], value[i])) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *c = component;
    if (!fmi2_values_allowed(c, "fmi2SetReal", ST_SETTABLE, vr, value, nvr)) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!fmi2_known_vr(c, "fmi2SetReal", "Real", vr[i], c->n_reals)) return fmi2Error;
        if (!(c->real_set_mask[vr[i]] & c->progress.state)) {
            LOG_ERROR(c,
                      "fmi2SetReal: %s cannot be set now (it is not an input or a parameter "
                      "settable in state %d)",
                      c->real_names[vr[i]], c->progress.state);
            return fmi2Error;
        }
        if (!fmi2_finite_real(c, "fmi2SetReal", c->real_names[vr[i]], value[i])) return fmi2Error;
    }
    double *reals = c->reals.buf;
    for (size_t i = 0; i < nvr; i++) {
        if (c->real_feeds[vr[i]] && reals[vr[i]] != value[i]) c->dirty = 1;
        reals[vr[i]] = value[i];
    }
    return fmi2OK;
}

/* ------------------------------------------- Integer, Boolean, String (via Python) -- */

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *list = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; i < nvr; i++)
        PyList_SetItem(list, (Py_ssize_t)i, PyLong_FromUnsignedLong(vr[i]));
    return list;
}

/* kind: 'i' Integer, 'b' Boolean, 's' String */
static fmi2Status get_values(Instance *c, const char *fn, char kind, const fmi2ValueReference vr[],
                             size_t nvr, void *out)
{
    if (!fmi2_values_allowed(c, fn, ST_ANY, vr, out, nvr)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *vrs = vr_list(vr, nvr);
    PyObject *result = PyObject_CallMethod(c->slave, "get_values", "CO", kind, vrs);
    Py_DECREF(vrs);
    fmi2Status status = fmi2OK;
    if (!result || !PyList_Check(result) || PyList_Size(result) != (Py_ssize_t)nvr) {
        status = result ? fmi2Error : python_error(c, fn);
    } else {
        for (size_t i = 0; i < nvr && status == fmi2OK; i++) {
            PyObject *item = PyList_GetItem(result, (Py_ssize_t)i);
            if (kind == 'i')
                ((fmi2Integer *)out)[i] = (fmi2Integer)PyLong_AsLong(item);
            else if (kind == 'b')
                ((fmi2Boolean *)out)[i] = PyObject_IsTrue(item) ? fmi2True : fmi2False;
            else if (!PyUnicode_Check(item) ||
                     !(((fmi2String *)out)[i] = PyUnicode_AsUTF8AndSize(item, NULL))) {
                PyErr_Clear(); /* kept alive by the slave's cache, when it is text */
                LOG_ERROR(c, "%s: String value reference %u is not UTF-8 text", fn, vr[i]);
                status = fmi2Error;
            }
        }
    }
    Py_XDECREF(result);
    drain_log(c);
    PyGILState_Release(gil);
    return status;
}

static fmi2Status set_values(Instance *c, const char *fn, char kind, const fmi2ValueReference vr[],
                             size_t nvr, const void *in)
{
    if (!fmi2_values_allowed(c, fn, ST_SETTABLE, vr, in, nvr)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *vrs = vr_list(vr, nvr);
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; i < nvr; i++) {
        PyObject *item;
        if (kind == 'i')
            item = PyLong_FromLong(((const fmi2Integer *)in)[i]);
        else if (kind == 'b')
            item = PyBool_FromLong(((const fmi2Boolean *)in)[i]);
        else
            item = PyUnicode_FromString(((const fmi2String *)in)[i] ? ((const fmi2String *)in)[i]
                                                                    : "");
        PyList_SetItem(values, (Py_ssize_t)i, item);
    }
    PyObject *result =
        PyObject_CallMethod(c->slave, "set_values", "COOi", kind, vrs, values, c->progress.state);
    Py_DECREF(vrs);
    Py_DECREF(values);
    fmi2Status status = result ? fmi2OK : python_error(c, fn);
    Py_XDECREF(result);
    drain_log(c);
    PyGILState_Release(gil);
    return status;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    return get_values(c, "fmi2GetInteger", 'i', vr, nvr, value);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    return get_values(c, "fmi2GetBoolean", 'b', vr, nvr, value);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    return get_values(c, "fmi2GetString", 's', vr, nvr, (void *)value);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return set_values(c, "fmi2SetInteger", 'i', vr, nvr, value);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    return set_values(c, "fmi2SetBoolean", 'b', vr, nvr, value);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    return set_values(c, "fmi2SetString", 's', vr, nvr, (const void *)value);
}

/* ------------------------------------------------------- not supported -- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return fmi2_unsupported(c, "fmi2GetFMUstate");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    return fmi2_unsupported(c, "fmi2SetFMUstate");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return fmi2_unsupported(c, "fmi2FreeFMUstate");
}
/* fmi2GetTypesPlatform, fmi2GetVersion, fmi2SetDebugLogging, fmi2CancelStep, the status
 * queries, the other functions not supported: native/fmi2_common.c */
