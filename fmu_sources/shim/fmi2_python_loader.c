/*
 * The binary of a user unit's FMU (cosim build --unit, fmu_sources/user_fmu.py): a loader that
 * uses no symbol of Python itself, so that any FMI host loads it, a Python process or not.
 *
 * At the first fmi2Instantiate it
 *   1. finds a CPython of a version the unit runs on (3.PYTHON_MINOR to 3.PYTHON_NEWEST_MINOR,
 *      said as PYTHON_NEEDED; PYTHON_BUILT is the one it was built with): the host's own when the process already has one (a Python
 *      host such as fmpy: a note at logging level when its version is another than the
 *      build's), else the shared library named by $COSIM_UNIT_LIBPYTHON, else
 *      libpython3.<minor>.so.1.0 from the dynamic linker's search (LD_LIBRARY_PATH,
 *      ld.so.cache), oldest suitable minor first; that library is loaded with RTLD_GLOBAL,
 *      as the extension modules Python imports (numpy) resolve their symbols in it;
 *      (the build defines these PYTHON_ macros)
 *   2. starts the interpreter if no one has (Py_InitializeFromConfig, which reports a broken
 *      installation as a status instead of aborting the host; the host's signal handlers are
 *      kept), and releases the GIL;
 *   3. loads the part that uses Python's C API, fmi2_python.c built on the limited API as
 *      <this library's name>_cpython.so beside it, and from then on forwards every FMI call
 *      to it.
 * Every step that fails makes fmi2Instantiate return NULL with one message through the host's
 * logger saying what is missing and how to get it; nothing aborts the host. The part then
 * checks the packages the unit needs (resources/slave.py) in the same way.
 *
 * Why a loader and a part instead of resolving the C API through dlsym: the front end uses
 * some seventy functions and macros of the C API (reference counts, type checks, buffers);
 * behind the loader it stays ordinary C API code, compiled against Python's headers, while a
 * dlsym table would re-declare each of them by hand and lose the macros.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* glibc 2.34 moved the dl functions from libdl into libc under a new version: bind them to
 * their first version (in libdl.so.2 before 2.34, kept in libc after it), so that the loader
 * needs no glibc above 2.28 (support/native/glibc_compat.c does the same for the maths) */
#if defined(__x86_64__) && defined(__GLIBC__)
__asm__(".symver dlopen, dlopen@GLIBC_2.2.5");
__asm__(".symver dlsym, dlsym@GLIBC_2.2.5");
__asm__(".symver dlclose, dlclose@GLIBC_2.2.5");
__asm__(".symver dlerror, dlerror@GLIBC_2.2.5");
__asm__(".symver dladdr, dladdr@GLIBC_2.2.5");
#endif

#if !defined(PYTHON_MINOR) || !defined(PYTHON_NEWEST_MINOR) || !defined(PYTHON_NEEDED) ||          \
    !defined(PYTHON_BUILT) || !defined(PYTHON_BUILT_MINOR)
#error                                                                                             \
    "the build defines PYTHON_MINOR and PYTHON_NEWEST_MINOR (the Python 3 minors the unit runs on), PYTHON_NEEDED (the same in words: \"3.11 or later\"), PYTHON_BUILT (the version it was built with, a string) and PYTHON_BUILT_MINOR"
#endif

#define LIBPYTHON_ENV "COSIM_UNIT_LIBPYTHON"
#define PART_SUFFIX "_cpython.so"

/* The FMI functions of the part, filled once it is loaded. */
#define PART_FUNCTIONS(X)                                                                          \
    X(fmi2SetDebugLogging)                                                                         \
    X(fmi2Instantiate)                                                                             \
    X(fmi2FreeInstance)                                                                            \
    X(fmi2SetupExperiment)                                                                         \
    X(fmi2EnterInitializationMode)                                                                 \
    X(fmi2ExitInitializationMode)                                                                  \
    X(fmi2Terminate)                                                                               \
    X(fmi2Reset)                                                                                   \
    X(fmi2GetReal)                                                                                 \
    X(fmi2GetInteger)                                                                              \
    X(fmi2GetBoolean)                                                                              \
    X(fmi2GetString)                                                                               \
    X(fmi2SetReal)                                                                                 \
    X(fmi2SetInteger)                                                                              \
    X(fmi2SetBoolean)                                                                              \
    X(fmi2SetString)                                                                               \
    X(fmi2GetFMUstate)                                                                             \
    X(fmi2SetFMUstate)                                                                             \
    X(fmi2FreeFMUstate)                                                                            \
    X(fmi2SerializedFMUstateSize)                                                                  \
    X(fmi2SerializeFMUstate)                                                                       \
    X(fmi2DeSerializeFMUstate)                                                                     \
    X(fmi2GetDirectionalDerivative)                                                                \
    X(fmi2SetRealInputDerivatives)                                                                 \
    X(fmi2GetRealOutputDerivatives)                                                                \
    X(fmi2DoStep)                                                                                  \
    X(fmi2CancelStep)                                                                              \
    X(fmi2GetStatus)                                                                               \
    X(fmi2GetRealStatus)                                                                           \
    X(fmi2GetIntegerStatus)                                                                        \
    X(fmi2GetBooleanStatus)                                                                        \
    X(fmi2GetStringStatus)

#define MEMBER(name) name##TYPE *name;
static struct {
    PART_FUNCTIONS(MEMBER)
} part;
#undef MEMBER

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int part_loaded;         /* 1 once `part` is filled */
static char start_failed[1024]; /* why the interpreter could not start: for good, in a process */

/* CPython's PyStatus (cpython/initconfig.h, the same layout from 3.8 on) */
typedef struct {
    int type; /* 0 ok, 1 error, 2 exit */
    const char *func;
    const char *err_msg;
    int exitcode;
} PyStatusABI;

typedef const char *version_fn(void);
typedef int is_initialized_fn(void);
typedef void config_fn(void *config);
typedef PyStatusABI initialize_fn(const void *config);
typedef void *save_thread_fn(void);

/* ------------------------------------------------------------------- messages -- */

typedef struct {
    const fmi2CallbackFunctions *callbacks;
    const char *instance;
    int logging_on;
    char text[2048]; /* the reason a step failed */
} Report;

/* The logger's message is a format string itself (hosts that do not format it, fmpy, show it
 * as it is): every '%' doubled, so that it prints verbatim either way. */
static void say(const Report *r, fmi2Status status, const char *category, const char *text)
{
    if (!r->callbacks || !r->callbacks->logger) return;
    char escaped[2 * sizeof r->text + 128];
    size_t j = 0;
    for (size_t i = 0; text[i] && j < sizeof escaped - 2; i++) {
        if (text[i] == '%') escaped[j++] = '%';
        escaped[j++] = text[i];
    }
    escaped[j] = '\0';
    r->callbacks->logger(r->callbacks->componentEnvironment, r->instance ? r->instance : "", status,
                         category, escaped);
}

static void note(const Report *r, const char *fmt, ...)
{
    if (!r->logging_on) return;
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    say(r, fmi2OK, "logEvents", text);
}

static int fail(Report *r, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vsnprintf(r->text, sizeof r->text, fmt, args);
    va_end(args);
    return 0;
}

#define HOW_TO_GET                                                                                 \
    "install CPython " PYTHON_NEEDED " with its shared library (Debian, Ubuntu: apt-get "          \
    "install libpython3.<minor>; python.org and pyenv builds have it when configured with "        \
    "--enable-shared), or set " LIBPYTHON_ENV " to the path of one (a Python prints it with "      \
    "python3 -c \"import sysconfig as s; print(s.get_config_var('LIBDIR'))\")"

/* --------------------------------------------------------------- finding Python -- */

/* The version of the Python whose Py_GetVersion this is: 1 with major.minor and the text,
 * else 0. */
static int python_version(version_fn *version, int *major, int *minor, char *text, size_t n)
{
    if (!version) return 0;
    const char *v = version();
    if (!v || sscanf(v, "%d.%d", major, minor) != 2) return 0;
    snprintf(text, n, "%.*s", (int)strcspn(v, " "), v);
    return 1;
}

static int new_enough(int major, int minor)
{
    return major == 3 && minor >= PYTHON_MINOR && minor <= PYTHON_NEWEST_MINOR;
}

/* The library that $COSIM_UNIT_LIBPYTHON names, loaded with global symbols; 0 (and why) if it
 * cannot be loaded or is not a libpython of a suitable version. */
static int load_named_libpython(Report *r, const char *path)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib)
        return fail(r,
                    LIBPYTHON_ENV "=%s cannot be loaded (%s): point it at the shared "
                                  "library of a CPython " PYTHON_NEEDED
                                  ", or unset it to search for one",
                    path, dlerror());
    int major = 0, minor = 0;
    char text[64];
    if (!python_version((version_fn *)dlsym(lib, "Py_GetVersion"), &major, &minor, text,
                        sizeof text)) {
        dlclose(lib);
        return fail(r,
                    LIBPYTHON_ENV "=%s is not a libpython (it has no Py_GetVersion): point "
                                  "it at the shared library of a CPython " PYTHON_NEEDED,
                    path);
    }
    if (!new_enough(major, minor)) {
        dlclose(lib);
        return fail(r,
                    LIBPYTHON_ENV "=%s is Python %s; this unit needs Python " PYTHON_NEEDED
                                  " (built with " PYTHON_BUILT "): " HOW_TO_GET,
                    path, text);
    }
    if (!dlopen(path, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD)) /* its symbols made global */
        return fail(r, "%s: %s", path, dlerror());
    note(r, "Python %s from %s (" LIBPYTHON_ENV ")", text, path);
    return 1;
}

/* libpython3.<minor>.so.1.0 from the dynamic linker's search, the oldest suitable minor
 * first, loaded with global symbols; 0 (and why) if there is none. */
static int search_libpython(Report *r)
{
    char name[64], text[64];
    for (int minor = PYTHON_MINOR; minor <= PYTHON_NEWEST_MINOR; minor++) {
        snprintf(name, sizeof name, "libpython3.%d.so.1.0", minor);
        void *lib = dlopen(name, RTLD_NOW | RTLD_LOCAL);
        if (!lib) continue;
        int major = 0, found_minor = 0;
        if (python_version((version_fn *)dlsym(lib, "Py_GetVersion"), &major, &found_minor, text,
                           sizeof text) &&
            new_enough(major, found_minor) && dlopen(name, RTLD_NOW | RTLD_GLOBAL | RTLD_NOLOAD)) {
            note(r, "Python %s from %s (found by the dynamic linker)", text, name);
            return 1;
        }
        dlclose(lib);
    }
    return fail(
        r,
        "this unit needs Python " PYTHON_NEEDED " (built with " PYTHON_BUILT "), and "
        "the dynamic linker finds no libpython3.%d.so.1.0 to libpython3.%d.so.1.0: " HOW_TO_GET,
        PYTHON_MINOR, PYTHON_NEWEST_MINOR);
}

/* A Python in the process: the host's (a Python host), one loaded before, or one found now. */
static int find_python(Report *r)
{
    version_fn *version = (version_fn *)dlsym(RTLD_DEFAULT, "Py_GetVersion");
    if (!version) {
        const char *named = getenv(LIBPYTHON_ENV);
        return named && *named ? load_named_libpython(r, named) : search_libpython(r);
    }
    int major = 0, minor = 0;
    char text[64];
    if (!python_version(version, &major, &minor, text, sizeof text))
        return fail(r, "the process has a Py_GetVersion that gives no version");
    if (!new_enough(major, minor))
        return fail(r,
                    "this process runs Python %s; this unit needs Python " PYTHON_NEEDED
                    " (built with " PYTHON_BUILT "): run the host with such a Python",
                    text);
    if (minor != PYTHON_BUILT_MINOR)
        note(r,
             "runs in the host process's Python %s (the unit was built with Python " PYTHON_BUILT
             "; its front end runs on Python " PYTHON_NEEDED ")",
             text);
    return 1;
}

/* ---------------------------------------------------------- starting Python -- */

/* The host's handlers of the signals Python's start-up takes over (SIGINT, SIGPIPE, SIGXFSZ):
 * a C host keeps its own, as with Py_InitializeEx(0). */
static const int KEPT_SIGNALS[] = {SIGINT, SIGPIPE, SIGXFSZ};
#define N_KEPT (sizeof KEPT_SIGNALS / sizeof KEPT_SIGNALS[0])

static int start_python(Report *r)
{
    is_initialized_fn *is_initialized =
        (is_initialized_fn *)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (!is_initialized) return fail(r, "the process's Python has no Py_IsInitialized");
    if (is_initialized()) return 1;
    if (start_failed[0]) return fail(r, "%s", start_failed);
    config_fn *init_config = (config_fn *)dlsym(RTLD_DEFAULT, "PyConfig_InitPythonConfig");
    config_fn *clear_config = (config_fn *)dlsym(RTLD_DEFAULT, "PyConfig_Clear");
    initialize_fn *initialize = (initialize_fn *)dlsym(RTLD_DEFAULT, "Py_InitializeFromConfig");
    save_thread_fn *save_thread = (save_thread_fn *)dlsym(RTLD_DEFAULT, "PyEval_SaveThread");
    if (!init_config || !clear_config || !initialize || !save_thread)
        return fail(r, "the process's Python lacks PyConfig_InitPythonConfig, PyConfig_Clear, "
                       "Py_InitializeFromConfig or PyEval_SaveThread");
    /* a PyConfig is a few hundred bytes in every version; its size is not part of the ABI */
    void *config = calloc(1, 1 << 16);
    if (!config) return fail(r, "out of memory");
    struct sigaction kept[N_KEPT];
    for (size_t i = 0; i < N_KEPT; i++) sigaction(KEPT_SIGNALS[i], NULL, &kept[i]);
    init_config(config);
    PyStatusABI status = initialize(config);
    clear_config(config);
    free(config);
    for (size_t i = 0; i < N_KEPT; i++) sigaction(KEPT_SIGNALS[i], &kept[i], NULL);
    if (status.type != 0) {
        snprintf(start_failed, sizeof start_failed,
                 "Python could not start: %s%s%s (is "
                 "PYTHONHOME or PYTHONPATH set to another Python's folders?)",
                 status.func ? status.func : "", status.func ? ": " : "",
                 status.err_msg ? status.err_msg : "exit requested");
        return fail(r, "%s", start_failed);
    }
    save_thread(); /* the part takes the GIL in every call (PyGILState_Ensure) */
    return 1;
}

/* ----------------------------------------------------------- the C API part -- */

static int load_part(Report *r)
{
    Dl_info self;
    if (!dladdr((void *)&load_part, &self) || !self.dli_fname)
        return fail(r, "cannot tell where this library is (dladdr)");
    char path[4096];
    size_t n = strlen(self.dli_fname);
    if (n > 3 && strcmp(self.dli_fname + n - 3, ".so") == 0) n -= 3;
    if (n + sizeof PART_SUFFIX > sizeof path) return fail(r, "path too long: %s", self.dli_fname);
    snprintf(path, sizeof path, "%.*s%s", (int)n, self.dli_fname, PART_SUFFIX);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) return fail(r, "cannot load the unit's Python front end %s: %s", path, dlerror());
#define FILL(name)                                                                                 \
    if (!(part.name = (name##TYPE *)dlsym(lib, #name))) return fail(r, "%s has no %s", path, #name);
    PART_FUNCTIONS(FILL)
#undef FILL
    return 1;
}

/* 1 once Python runs and the part is loaded; else 0 with the reason in r->text. */
static int ready(Report *r)
{
    pthread_mutex_lock(&load_lock);
    int ok = part_loaded || (find_python(r) && start_python(r) && load_part(r));
    if (ok) part_loaded = 1;
    pthread_mutex_unlock(&load_lock);
    return ok;
}

/* ------------------------------------------------------------------- FMI API -- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Report r = {functions, instanceName, loggingOn, ""};
    if (!ready(&r)) {
        char text[sizeof r.text + 64];
        snprintf(text, sizeof text, "fmi2Instantiate: %s", r.text);
        say(&r, fmi2Error, "logStatusError", text);
        return NULL;
    }
    return part.fmi2Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions,
                                visible, loggingOn);
}

/* Every other call goes to the part; without it there is no instance to call with. */
#define FORWARD(name, params, args)                                                                \
    fmi2Status name params { return part_loaded ? part.name args : fmi2Error; }

void fmi2FreeInstance(fmi2Component c)
{
    if (part_loaded) part.fmi2FreeInstance(c);
}
FORWARD(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String k[]),
        (c, on, n, k))
FORWARD(fmi2SetupExperiment,
        (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1),
        (c, td, tol, t0, sd, t1))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),
        (c, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),
        (c, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),
        (c, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),
        (c, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),
        (c, vr, n, v))
FORWARD(fmi2SetInteger,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
        (c, vr, n, v))
FORWARD(fmi2SetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
        (c, vr, n, v))
FORWARD(fmi2SetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
        (c, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n),
        (c, s, b, n))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s),
        (c, b, n, s))
FORWARD(fmi2GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
         size_t nz, const fmi2Real dv[], fmi2Real dz[]),
        (c, u, nu, z, nz, dv, dz))
FORWARD(fmi2SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
         const fmi2Real v[]),
        (c, vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
         fmi2Real v[]),
        (c, vr, n, order, v))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior),
        (c, t, h, no_set_prior))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *v), (c, s, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *v), (c, s, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *v), (c, s, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v), (c, s, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *v), (c, s, v))
