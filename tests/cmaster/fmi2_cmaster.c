/*
 * A minimal, independent FMI 2.0 Co-Simulation master in C (for the tests): it shares no
 * code with fmpy or the project's Python master.
 *
 *   fmi2_cmaster UNZIPPED_DIR MODEL_IDENTIFIER GUID STEPS H OUT_VRS [options]
 *     OUT_VRS            comma-separated Real value references printed after every step
 *     --libpython PATH   load libpython with global symbols first (for Python-based FMUs)
 *     --real VR=VALUE    set a Real before initialization (repeatable)
 *     --string VR=VALUE  set a String before initialization (repeatable)
 *     --integer VR=VALUE set an Integer or an Enumeration before initialization (repeatable)
 *     --logging 1        instantiate with loggingOn (the FMU's messages at logging level)
 *
 * Prints one line per step: t, then the outputs, "%.17g" separated by spaces. Exit code 0 ok,
 * 1 an FMI call failed (its status and the FMU's messages on stderr), 2 bad usage.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    char text[4096];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    fprintf(stderr, "[%s %d %s] %s\n", instance, (int)status, category ? category : "", text);
}

#define LOAD(name)                                                                                 \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                                            \
    if (!name) {                                                                                   \
        fprintf(stderr, "missing symbol %s\n", #name);                                             \
        return 2;                                                                                  \
    }

#define CHECK(call)                                                                                \
    do {                                                                                           \
        fmi2Status s_ = (call);                                                                    \
        if (s_ > fmi2Warning) {                                                                    \
            fprintf(stderr, "%s failed: %d\n", #call, (int)s_);                                    \
            return 1;                                                                              \
        }                                                                                          \
    } while (0)

int main(int argc, char **argv)
{
    if (argc < 7) {
        fprintf(stderr,
                "usage: %s DIR ID GUID STEPS H OUT_VRS [--libpython P] [--real VR=V] "
                "[--string VR=V] [--logging 1]\n",
                argv[0]);
        return 2;
    }
    const char *dir = argv[1], *id = argv[2], *guid = argv[3];
    long steps = atol(argv[4]);
    double h = atof(argv[5]);
    unsigned int out_vr[256];
    size_t n_out = 0;
    for (char *tok = strtok(argv[6], ","); tok && n_out < 256; tok = strtok(NULL, ","))
        out_vr[n_out++] = (unsigned int)atoi(tok);

    fmi2Boolean logging = fmi2False;
    for (int i = 7; i + 1 < argc; i += 2) {
        if (strcmp(argv[i], "--logging") == 0) logging = atoi(argv[i + 1]) ? fmi2True : fmi2False;
        if (strcmp(argv[i], "--libpython") == 0 && !dlopen(argv[i + 1], RTLD_NOW | RTLD_GLOBAL)) {
            fprintf(stderr, "cannot load %s: %s\n", argv[i + 1], dlerror());
            return 2;
        }
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    void *lib = dlopen(path, RTLD_LAZY | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "cannot load %s: %s\n", path, dlerror());
        return 2;
    }
    LOAD(fmi2Instantiate)
    LOAD(fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2DoStep)
    LOAD(fmi2GetReal)
    LOAD(fmi2SetReal)
    LOAD(fmi2SetInteger)
    LOAD(fmi2SetString)
    LOAD(fmi2Terminate)
    LOAD(fmi2FreeInstance)

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    fmi2Component c =
        fmi2Instantiate("cmaster", fmi2CoSimulation, guid, uri, &callbacks, fmi2False, logging);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 1;
    }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    for (int i = 7; i + 1 < argc; i += 2) {
        char *eq = strchr(argv[i + 1], '=');
        if (!eq) continue;
        unsigned int vr = (unsigned int)atoi(argv[i + 1]);
        if (strcmp(argv[i], "--real") == 0) {
            double value = atof(eq + 1);
            CHECK(fmi2SetReal(c, &vr, 1, &value));
        } else if (strcmp(argv[i], "--integer") == 0) {
            fmi2Integer value = atoi(eq + 1);
            CHECK(fmi2SetInteger(c, &vr, 1, &value));
        } else if (strcmp(argv[i], "--string") == 0) {
            fmi2String value = eq + 1;
            CHECK(fmi2SetString(c, &vr, 1, &value));
        }
    }
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    double values[256];
    for (long k = 0; k < steps; k++) {
        CHECK(fmi2DoStep(c, k * h, h, fmi2True));
        CHECK(fmi2GetReal(c, out_vr, n_out, values));
        printf("%.17g", (k + 1) * h);
        for (size_t j = 0; j < n_out; j++) printf(" %.17g", values[j]);
        printf("\n");
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
