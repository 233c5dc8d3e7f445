"""Small FMI 3.0 Co-Simulation FMUs that the project's builder did not make: hand-written
modelDescription.xml files and C sources, compiled and zipped inside the tests, as another
exporter would ship them (the FMI 3.0 counterpart of tests/c_fmus.py).

Every FMU is :data:`HEAD` and :data:`PRELUDE` (the FMI 3.0 functions over one value array per
variable, the same for all) around a model part that defines its variables (``VARS``: value reference, type,
capacity, whether it is clocked or structural) before the prelude, and after it
``model_start`` (start values and sizes), ``model_step`` (one communication step) and
``model_event`` (the discrete states of an Event Mode). The prelude is strict where FMI 3.0
is: a clocked variable is neither read nor set in Step Mode, fmi3Get after fmi3Set in Step
Mode without fmi3DoStep between is an error, a structural parameter is set only in
Configuration Mode, and nValues must be the variables' number of values; a master that
breaks a rule gets fmi3Error with the rule in the log. The model descriptions are written out
in full, as an exporter writes them; nothing is generated from a table of ours.
"""

from __future__ import annotations

from pathlib import Path

import fmpy

from c_fmus import compile_fmu

PLATFORM = fmpy.platform_tuple  # x86_64-linux

HEAD = r"""
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

enum { F64, F32, I8, U8, I16, U16, I32, U32, I64, U64, BOOL, STR, BIN, CLK, ENUM };
static const size_t SIZE[] = {8, 4, 1, 1, 2, 2, 4, 4, 8, 8, sizeof(bool), sizeof(char *),
                              sizeof(void *), sizeof(bool), 8};
static const char *const TYPE[] = {"Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16",
                                   "Int32", "UInt32", "Int64", "UInt64", "Boolean", "String",
                                   "Binary", "Clock", "Enumeration"};
enum { INSTANTIATED, CONFIGURATION, INIT, STEP, EVENT, TERMINATED };

typedef struct {
    unsigned vr;
    int type;
    int capacity;
    bool clocked, structural;
    const char *name;
} VarDef;
"""

PRELUDE = r"""

typedef struct {
    void *v[N_VARS];      /* the values of variable k: capacity of its type */
    size_t *sizes[N_VARS]; /* a Binary's sizes */
    int n[N_VARS];        /* its number of values now */
    bool active[N_VARS];  /* a clock ticks in this Event Mode */
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
    char *name;
    bool logging, event_mode_used, set_since_step, terminate;
    int state;
    double t;
    double data[16]; /* the model's own */
} Inst;

static void say(Inst *m, fmi3Status status, const char *category, const char *format, ...) {
    char text[512];
    va_list args;
    if (status == fmi3OK && !m->logging) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    if (m->log) m->log(m->env, status, category, text);
}

static int find(unsigned vr) {
    for (int k = 0; k < N_VARS; ++k)
        if (VARS[k].vr == vr) return k;
    return -1;
}

#define P(k, T) ((T *)m->v[k])
static void set_string(Inst *m, int k, int i, const char *text) {
    char **s = m->v[k];
    free(s[i]);
    s[i] = strcpy(malloc(strlen(text) + 1), text);
}
static void set_binary(Inst *m, int k, int i, const void *data, size_t size) {
    unsigned char **b = m->v[k];
    free(b[i]);
    b[i] = malloc(size ? size : 1);
    memcpy(b[i], data, size);
    m->sizes[k][i] = size;
}

static void model_start(Inst *m);
static void model_configured(Inst *m); /* after a structural parameter changed: the sizes */
static void model_step(Inst *m, double t, double h);
static void model_event(Inst *m);

static void allocate(Inst *m) {
    for (int k = 0; k < N_VARS; ++k) {
        m->v[k] = calloc((size_t)VARS[k].capacity, SIZE[VARS[k].type]);
        m->sizes[k] = calloc((size_t)VARS[k].capacity, sizeof(size_t));
        m->n[k] = VARS[k].capacity;
        if (VARS[k].type == STR)
            for (int i = 0; i < VARS[k].capacity; ++i) set_string(m, k, i, "");
    }
}
static void release(Inst *m) {
    for (int k = 0; k < N_VARS; ++k) {
        if (VARS[k].type == STR || VARS[k].type == BIN)
            for (int i = 0; i < VARS[k].capacity; ++i) free(((void **)m->v[k])[i]);
        free(m->v[k]);
        free(m->sizes[k]);
    }
}

/* Checks of one variable's access: 1 if allowed. */
static int allowed(Inst *m, const char *fn, int k, int type, int set) {
    /* an Enumeration moves through fmi3Get/SetInt64 */
    if (k < 0 || (VARS[k].type == ENUM ? I64 : VARS[k].type) != type) {
        say(m, fmi3Error, "logStatusError", "%s: not a %s variable", fn, TYPE[type]);
        return 0;
    }
    if (VARS[k].clocked && m->state == STEP) {
        say(m, fmi3Error, "logStatusError", "%s: %s is clocked: not accessible in Step Mode",
            fn, VARS[k].name);
        return 0;
    }
    if (set && VARS[k].structural && m->state != CONFIGURATION) {
        if (m->state != INSTANTIATED) {
            say(m, fmi3Error, "logStatusError", "%s: %s is a structural parameter: set it in "
                "Configuration Mode", fn, VARS[k].name);
            return 0;
        }
        /* fmpy sets it so; FMI 3.0 means Configuration Mode for it */
        say(m, fmi3Warning, "logStatusWarning", "%s: %s is a structural parameter set "
            "outside Configuration Mode", fn, VARS[k].name);
    }
    if (!set && m->state == STEP && m->set_since_step) {
        say(m, fmi3Error, "logStatusError", "%s: fmi3Get after fmi3Set without fmi3DoStep "
            "between, in Step Mode", fn);
        return 0;
    }
    return 1;
}

static fmi3Status access(fmi3Instance c, const char *fn, int type, const fmi3ValueReference vr[],
                         size_t nvr, void *values, size_t n_values, int set) {
    Inst *m = c;
    size_t at = 0;
    for (size_t i = 0; i < nvr; ++i) {
        int k = find(vr[i]);
        if (!allowed(m, fn, k, type, set)) return fmi3Error;
        size_t n = (size_t)m->n[k];
        if (at + n > n_values) {
            say(m, fmi3Error, "logStatusError", "%s: nValues %zu too small", fn, n_values);
            return fmi3Error;
        }
        if (type == STR && set)
            for (size_t j = 0; j < n; ++j)
                set_string(m, k, (int)j, ((const char *const *)values)[at + j]);
        else if (set)
            memcpy(m->v[k], (char *)values + at * SIZE[type], n * SIZE[type]);
        else
            memcpy((char *)values + at * SIZE[type], m->v[k], n * SIZE[type]);
        at += n;
    }
    if (at != n_values) {
        say(m, fmi3Error, "logStatusError", "%s: nValues %zu, expected %zu", fn, n_values, at);
        return fmi3Error;
    }
    if (set && m->state == STEP) m->set_since_step = true;
    if (set && m->state == INSTANTIATED) model_configured(m); /* a structural parameter */
    return fmi3OK;
}

#define ACCESS(NAME, T, CT)                                                                   \
    fmi3Status fmi3Get##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,      \
                             CT values[], size_t n) {                                         \
        return access(c, "fmi3Get" #NAME, T, vr, nvr, values, n, 0);                          \
    }                                                                                         \
    fmi3Status fmi3Set##NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,      \
                             const CT values[], size_t n) {                                   \
        return access(c, "fmi3Set" #NAME, T, vr, nvr, (void *)values, n, 1);                  \
    }
ACCESS(Float64, F64, fmi3Float64)
ACCESS(Float32, F32, fmi3Float32)
ACCESS(Int8, I8, fmi3Int8)
ACCESS(UInt8, U8, fmi3UInt8)
ACCESS(Int16, I16, fmi3Int16)
ACCESS(UInt16, U16, fmi3UInt16)
ACCESS(Int32, I32, fmi3Int32)
ACCESS(UInt32, U32, fmi3UInt32)
ACCESS(UInt64, U64, fmi3UInt64)
ACCESS(Boolean, BOOL, fmi3Boolean)
ACCESS(String, STR, fmi3String)

ACCESS(Int64, I64, fmi3Int64) /* the Int64 variables and the Enumerations */

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t sizes[], fmi3Binary values[], size_t n_values) {
    Inst *m = c;
    size_t at = 0;
    for (size_t i = 0; i < nvr; ++i) {
        int k = find(vr[i]);
        if (!allowed(m, "fmi3GetBinary", k, BIN, 0)) return fmi3Error;
        for (int j = 0; j < m->n[k] && at < n_values; ++j, ++at) {
            values[at] = ((unsigned char **)m->v[k])[j];
            sizes[at] = m->sizes[k][j];
        }
    }
    return at == n_values ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t sizes[], const fmi3Binary values[], size_t n_values) {
    Inst *m = c;
    size_t at = 0;
    for (size_t i = 0; i < nvr; ++i) {
        int k = find(vr[i]);
        if (!allowed(m, "fmi3SetBinary", k, BIN, 1)) return fmi3Error;
        for (int j = 0; j < m->n[k] && at < n_values; ++j, ++at)
            set_binary(m, k, j, values[at], sizes[at]);
    }
    if (m->state == STEP) m->set_since_step = true;
    return at == n_values ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    Inst *m = c;
    if (m->state != EVENT) {
        say(m, fmi3Error, "logStatusError", "fmi3SetClock outside Event Mode");
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; ++i) {
        int k = find(vr[i]);
        if (k < 0 || VARS[k].type != CLK) return fmi3Error;
        m->active[k] = values[i];
    }
    return fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    Inst *m = c;
    for (size_t i = 0; i < nvr; ++i) {
        int k = find(vr[i]);
        if (k < 0 || VARS[k].type != CLK) return fmi3Error;
        values[i] = m->active[k];
    }
    return fmi3OK;
}

/* a clock's interval and shift when the modelDescription does not say them (fixed clocks) */
#ifndef CLOCK_INTERVAL
#define CLOCK_INTERVAL 0.01
#endif
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    for (size_t i = 0; i < n; ++i) {
        intervals[i] = CLOCK_INTERVAL;
        qualifiers[i] = fmi3IntervalChanged;
    }
    return fmi3OK;
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 shifts[]) {
    for (size_t i = 0; i < n; ++i) shifts[i] = 0.0;
    return fmi3OK;
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                               const fmi3String categories[]) {
    ((Inst *)c)->logging = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean event_mode_used, fmi3Boolean early_allowed,
                                         const fmi3ValueReference required[], size_t n_required,
                                         fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    if (strcmp(token, TOKEN)) return NULL;
    Inst *m = calloc(1, sizeof *m);
    m->log = log;
    m->env = env;
    m->name = strcpy(malloc(strlen(name) + 1), name);
    m->logging = logging;
    m->event_mode_used = event_mode_used;
#ifdef NEEDS_EVENT_MODE
    if (!event_mode_used) {
        say(m, fmi3Error, "logStatusError", "this FMU has clocks: it needs event mode");
        free(m->name);
        free(m);
        return NULL;
    }
#endif
    allocate(m);
    model_start(m);
    m->state = INSTANTIATED;
    return m;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String a, fmi3String b, fmi3String c,
                                          fmi3Boolean d, fmi3Boolean e,
                                          fmi3InstanceEnvironment f, fmi3LogMessageCallback g) {
    return NULL;
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String a, fmi3String b, fmi3String c,
                                               fmi3Boolean d, fmi3Boolean e,
                                               fmi3InstanceEnvironment f,
                                               fmi3LogMessageCallback g, fmi3ClockUpdateCallback h,
                                               fmi3LockPreemptionCallback i,
                                               fmi3UnlockPreemptionCallback j) {
    return NULL;
}
void fmi3FreeInstance(fmi3Instance c) {
    Inst *m = c;
    if (!m) return;
    release(m);
    free(m->name);
    free(m);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    ((Inst *)c)->state = CONFIGURATION;
    return fmi3OK;
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    ((Inst *)c)->state = INSTANTIATED;
    model_configured(c);
    return fmi3OK;
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tol_on, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stop_on, fmi3Float64 stop) {
    Inst *m = c;
    m->t = start;
    m->state = INIT;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Inst *m = c;
    model_step(m, m->t, 0.0); /* the outputs at the start */
    m->state = m->event_mode_used ? EVENT : STEP;
    m->set_since_step = false;
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    ((Inst *)c)->state = EVENT;
    return fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    Inst *m = c;
    m->state = STEP;
    m->set_since_step = false;
    return fmi3OK;
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *need, fmi3Boolean *terminate,
                                    fmi3Boolean *nominals, fmi3Boolean *values,
                                    fmi3Boolean *next_defined, fmi3Float64 *next) {
    Inst *m = c;
    model_event(m);
    for (int k = 0; k < N_VARS; ++k) m->active[k] = false; /* the FMU deactivates its clocks */
    *need = false;
    *terminate = m->terminate;
    *nominals = *values = false;
    *next_defined = false;
    *next = 0.0;
    return fmi3OK;
}
fmi3Status fmi3Terminate(fmi3Instance c) {
    ((Inst *)c)->state = TERMINATED;
    return fmi3OK;
}
fmi3Status fmi3Reset(fmi3Instance c) {
    Inst *m = c;
    release(m);
    allocate(m);
    model_start(m);
    m->terminate = false;
    m->state = INSTANTIATED;
    return fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior,
                      fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early,
                      fmi3Float64 *last) {
    Inst *m = c;
    if (m->state != STEP) {
        say(m, fmi3Error, "logStatusError", "fmi3DoStep outside Step Mode");
        return fmi3Error;
    }
    if (fabs(t - m->t) > 1e-9) {
        say(m, fmi3Error, "logStatusError", "fmi3DoStep at %g, expected %g", t, m->t);
        return fmi3Error;
    }
    model_step(m, t, h);
    m->t = t + h;
    m->set_since_step = false;
    *event = false;
    *terminate = m->terminate;
#ifdef EARLY_RETURN
    *early = true;
    *last = t + h / 2;
#else
    *early = false;
    *last = m->t;
#endif
    return fmi3OK;
}

#define UNSUPPORTED(NAME, ...) fmi3Status NAME(fmi3Instance instance_, __VA_ARGS__) { \
    return fmi3Error; }
#define UNSUPPORTED_0(NAME) fmi3Status NAME(fmi3Instance instance_) { return fmi3Error; }
UNSUPPORTED(fmi3GetFMUState, fmi3FMUState *s)
UNSUPPORTED(fmi3SetFMUState, fmi3FMUState s)
UNSUPPORTED(fmi3FreeFMUState, fmi3FMUState *s)
UNSUPPORTED(fmi3SerializedFMUStateSize, fmi3FMUState s, size_t *n)
UNSUPPORTED(fmi3SerializeFMUState, fmi3FMUState s, fmi3Byte b[], size_t n)
UNSUPPORTED(fmi3DeserializeFMUState, const fmi3Byte b[], size_t n, fmi3FMUState *s)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, fmi3ValueReference vr, size_t *n)
UNSUPPORTED(fmi3GetVariableDependencies, fmi3ValueReference d, size_t e[], fmi3ValueReference i[],
            size_t ie[], fmi3DependencyKind k[], size_t n)
UNSUPPORTED(fmi3GetDirectionalDerivative, const fmi3ValueReference u[], size_t nu,
            const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[], size_t ns,
            fmi3Float64 d[], size_t nd)
UNSUPPORTED(fmi3GetAdjointDerivative, const fmi3ValueReference u[], size_t nu,
            const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[], size_t ns,
            fmi3Float64 d[], size_t nd)
UNSUPPORTED(fmi3GetIntervalFraction, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
            fmi3UInt64 r[], fmi3IntervalQualifier q[])
UNSUPPORTED(fmi3GetShiftFraction, const fmi3ValueReference vr[], size_t n, fmi3UInt64 c[],
            fmi3UInt64 r[])
UNSUPPORTED(fmi3SetIntervalDecimal, const fmi3ValueReference vr[], size_t n, const fmi3Float64 i[])
UNSUPPORTED(fmi3SetIntervalFraction, const fmi3ValueReference vr[], size_t n,
            const fmi3UInt64 c[], const fmi3UInt64 r[])
UNSUPPORTED(fmi3SetShiftDecimal, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[])
UNSUPPORTED(fmi3SetShiftFraction, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 c[],
            const fmi3UInt64 r[])
UNSUPPORTED_0(fmi3EvaluateDiscreteStates)
UNSUPPORTED_0(fmi3EnterContinuousTimeMode)
UNSUPPORTED(fmi3CompletedIntegratorStep, fmi3Boolean n, fmi3Boolean *e, fmi3Boolean *t)
UNSUPPORTED(fmi3SetTime, fmi3Float64 t)
UNSUPPORTED(fmi3SetContinuousStates, const fmi3Float64 x[], size_t n)
UNSUPPORTED(fmi3GetContinuousStateDerivatives, fmi3Float64 d[], size_t n)
UNSUPPORTED(fmi3GetEventIndicators, fmi3Float64 z[], size_t n)
UNSUPPORTED(fmi3GetContinuousStates, fmi3Float64 x[], size_t n)
UNSUPPORTED(fmi3GetNominalsOfContinuousStates, fmi3Float64 x[], size_t n)
UNSUPPORTED(fmi3GetNumberOfEventIndicators, size_t *n)
UNSUPPORTED(fmi3GetNumberOfContinuousStates, size_t *n)
UNSUPPORTED(fmi3GetOutputDerivatives, const fmi3ValueReference vr[], size_t nvr,
            const fmi3Int32 o[], fmi3Float64 v[], size_t n)
UNSUPPORTED(fmi3ActivateModelPartition, fmi3ValueReference vr, fmi3Float64 t)
"""


def build_fmu3(
    folder: Path,
    identifier: str,
    model_description: str,
    model_c: str,
    defines: dict[str, str] | None = None,
) -> Path:
    """``folder/<identifier>.fmu`` from a modelDescription.xml text and the model's C part
    (its variables, then ``/* PRELUDE */`` where :data:`PRELUDE` goes, then the model
    functions), compiled for this platform with the system's C compiler (``defines``: -D)."""
    source = HEAD + model_c.replace("/* PRELUDE */", PRELUDE)
    return compile_fmu(
        folder, identifier, model_description, source, PLATFORM, defines, libraries=("m",)
    )


# ---- the FMUs ----------------------------------------------------------------------------------

# Every FMI 3.0 type: per type an input, a tunable parameter and an output made of both (a
# number the sum, a Boolean whether they differ, a String and a Binary the input followed by
# the parameter, an Enumeration the input when the parameter is 1, else the parameter), each
# output depending directly on its input; and the number of steps.
TYPES_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Types" instantiationToken="{7d2f0e51-types}"
    generationTool="hand-written" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="types" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <EnumerationType name="Level">
      <Item name="low" value="1"/>
      <Item name="middle" value="2"/>
      <Item name="high" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="f64_in" valueReference="1" causality="input" unit="m" start="0.5"/>
    <Float64 name="f64_par" valueReference="2" causality="parameter" variability="tunable" unit="m" start="0"/>
    <Float64 name="f64_out" valueReference="3" causality="output" unit="m"/>
    <Float32 name="f32_in" valueReference="4" causality="input" start="0.25"/>
    <Float32 name="f32_par" valueReference="5" causality="parameter" variability="tunable" start="0"/>
    <Float32 name="f32_out" valueReference="6" causality="output"/>
    <Int8 name="i8_in" valueReference="7" causality="input" start="-3"/>
    <Int8 name="i8_par" valueReference="8" causality="parameter" variability="tunable" start="0"/>
    <Int8 name="i8_out" valueReference="9" causality="output" variability="discrete"/>
    <UInt8 name="u8_in" valueReference="10" causality="input" start="3"/>
    <UInt8 name="u8_par" valueReference="11" causality="parameter" variability="tunable" start="0"/>
    <UInt8 name="u8_out" valueReference="12" causality="output" variability="discrete"/>
    <Int16 name="i16_in" valueReference="13" causality="input" start="-300"/>
    <Int16 name="i16_par" valueReference="14" causality="parameter" variability="tunable" start="0"/>
    <Int16 name="i16_out" valueReference="15" causality="output" variability="discrete"/>
    <UInt16 name="u16_in" valueReference="16" causality="input" start="300"/>
    <UInt16 name="u16_par" valueReference="17" causality="parameter" variability="tunable" start="0"/>
    <UInt16 name="u16_out" valueReference="18" causality="output" variability="discrete"/>
    <Int32 name="i32_in" valueReference="19" causality="input" start="-70000"/>
    <Int32 name="i32_par" valueReference="20" causality="parameter" variability="tunable" start="0"/>
    <Int32 name="i32_out" valueReference="21" causality="output" variability="discrete"/>
    <UInt32 name="u32_in" valueReference="22" causality="input" start="70000"/>
    <UInt32 name="u32_par" valueReference="23" causality="parameter" variability="tunable" start="0"/>
    <UInt32 name="u32_out" valueReference="24" causality="output" variability="discrete"/>
    <Int64 name="i64_in" valueReference="25" causality="input" start="-5000000000"/>
    <Int64 name="i64_par" valueReference="26" causality="parameter" variability="tunable" start="0"/>
    <Int64 name="i64_out" valueReference="27" causality="output" variability="discrete"/>
    <UInt64 name="u64_in" valueReference="28" causality="input" start="5000000000"/>
    <UInt64 name="u64_par" valueReference="29" causality="parameter" variability="tunable" start="0"/>
    <UInt64 name="u64_out" valueReference="30" causality="output" variability="discrete"/>
    <Boolean name="bool_in" valueReference="31" causality="input" start="true"/>
    <Boolean name="bool_par" valueReference="32" causality="parameter" variability="tunable" start="false"/>
    <Boolean name="bool_out" valueReference="33" causality="output" variability="discrete"/>
    <String name="str_in" valueReference="34" causality="input"><Start value="in"/></String>
    <String name="str_par" valueReference="35" causality="parameter" variability="tunable"><Start value=""/></String>
    <String name="str_out" valueReference="36" causality="output" variability="discrete"/>
    <Binary name="bin_in" valueReference="37" causality="input"><Start value="0a0b"/></Binary>
    <Binary name="bin_par" valueReference="38" causality="parameter" variability="tunable"><Start value=""/></Binary>
    <Binary name="bin_out" valueReference="39" causality="output" variability="discrete"/>
    <Enumeration name="enum_in" declaredType="Level" valueReference="40" causality="input" start="2"/>
    <Enumeration name="enum_par" declaredType="Level" valueReference="41" causality="parameter" variability="tunable" start="1"/>
    <Enumeration name="enum_out" declaredType="Level" valueReference="42" causality="output" variability="discrete"/>
    <Int32 name="steps" valueReference="43" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies="1"/>
    <Output valueReference="6" dependencies="4"/>
    <Output valueReference="9" dependencies="7"/>
    <Output valueReference="12" dependencies="10"/>
    <Output valueReference="15" dependencies="13"/>
    <Output valueReference="18" dependencies="16"/>
    <Output valueReference="21" dependencies="19"/>
    <Output valueReference="24" dependencies="22"/>
    <Output valueReference="27" dependencies="25"/>
    <Output valueReference="30" dependencies="28"/>
    <Output valueReference="33" dependencies="31"/>
    <Output valueReference="36" dependencies="34"/>
    <Output valueReference="39" dependencies="37"/>
    <Output valueReference="42" dependencies="40"/>
    <Output valueReference="43" dependencies=""/>
    <InitialUnknown valueReference="3" dependencies="1"/>
    <InitialUnknown valueReference="6" dependencies="4"/>
    <InitialUnknown valueReference="9" dependencies="7"/>
    <InitialUnknown valueReference="12" dependencies="10"/>
    <InitialUnknown valueReference="15" dependencies="13"/>
    <InitialUnknown valueReference="18" dependencies="16"/>
    <InitialUnknown valueReference="21" dependencies="19"/>
    <InitialUnknown valueReference="24" dependencies="22"/>
    <InitialUnknown valueReference="27" dependencies="25"/>
    <InitialUnknown valueReference="30" dependencies="28"/>
    <InitialUnknown valueReference="33" dependencies="31"/>
    <InitialUnknown valueReference="36" dependencies="34"/>
    <InitialUnknown valueReference="39" dependencies="37"/>
    <InitialUnknown valueReference="42" dependencies="40"/>
  </ModelStructure>
</fmiModelDescription>
"""

TYPES_C = r"""
#define TOKEN "{7d2f0e51-types}"
#define N_VARS 43
static const VarDef VARS[N_VARS] = {
    {1, F64, 1}, {2, F64, 1}, {3, F64, 1}, {4, F32, 1}, {5, F32, 1}, {6, F32, 1},
    {7, I8, 1}, {8, I8, 1}, {9, I8, 1}, {10, U8, 1}, {11, U8, 1}, {12, U8, 1},
    {13, I16, 1}, {14, I16, 1}, {15, I16, 1}, {16, U16, 1}, {17, U16, 1}, {18, U16, 1},
    {19, I32, 1}, {20, I32, 1}, {21, I32, 1}, {22, U32, 1}, {23, U32, 1}, {24, U32, 1},
    {25, I64, 1}, {26, I64, 1}, {27, I64, 1}, {28, U64, 1}, {29, U64, 1}, {30, U64, 1},
    {31, BOOL, 1}, {32, BOOL, 1}, {33, BOOL, 1}, {34, STR, 1}, {35, STR, 1}, {36, STR, 1},
    {37, BIN, 1}, {38, BIN, 1}, {39, BIN, 1}, {40, ENUM, 1}, {41, ENUM, 1}, {42, ENUM, 1},
    {43, I32, 1}};
/* PRELUDE */
#define SUM(k, T) P(k + 2, T)[0] = (T)(P(k, T)[0] + P(k + 1, T)[0])
static void model_start(Inst *m) {
    P(0, double)[0] = 0.5; P(3, float)[0] = 0.25f; P(6, int8_t)[0] = -3; P(9, uint8_t)[0] = 3;
    P(12, int16_t)[0] = -300; P(15, uint16_t)[0] = 300; P(18, int32_t)[0] = -70000;
    P(21, uint32_t)[0] = 70000; P(24, int64_t)[0] = -5000000000LL;
    P(27, uint64_t)[0] = 5000000000ULL; P(30, bool)[0] = true;
    set_string(m, 33, 0, "in");
    set_binary(m, 36, 0, "\x0a\x0b", 2);
    set_binary(m, 37, 0, "", 0);
    P(39, int64_t)[0] = 2; P(40, int64_t)[0] = 1;
}
static void model_event(Inst *m) {}
static void model_configured(Inst *m) {}
static void model_step(Inst *m, double t, double h) {
    SUM(0, double); SUM(3, float); SUM(6, int8_t); SUM(9, uint8_t); SUM(12, int16_t);
    SUM(15, uint16_t); SUM(18, int32_t); SUM(21, uint32_t); SUM(24, int64_t);
    SUM(27, uint64_t);
    P(32, bool)[0] = P(30, bool)[0] != P(31, bool)[0];
    char text[256];
    snprintf(text, sizeof text, "%s%s", P(33, char *)[0], P(34, char *)[0]);
    set_string(m, 35, 0, text);
    unsigned char bytes[256];
    size_t a = m->sizes[36][0], b = m->sizes[37][0];
    memcpy(bytes, P(36, unsigned char *)[0], a);
    memcpy(bytes + a, P(37, unsigned char *)[0], b);
    set_binary(m, 38, 0, bytes, a + b);
    P(41, int64_t)[0] = P(40, int64_t)[0] == 1 ? P(39, int64_t)[0] : P(40, int64_t)[0];
    if (h > 0) P(42, int32_t)[0] += 1;
}
"""

# Arrays: a structural parameter n sizes the Float64 input u, the tunable gains and the output
# y = gains * u (element by element, direct feedthrough); a 2x3 Int16 matrix whose elements
# count the steps from 10 i + j; Boolean inputs inverted; two String labels; Int64 inputs fed
# through and two UInt64 outputs beyond 2**53 that change with the steps; an Int16 input row
# of 6 (unused: the other end of a connection); two Binary values that count the steps.
ARRAYS_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Arrays" instantiationToken="{a55a7e1c-arrays}"
    generationTool="hand-written" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="arrays" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="3" min="1" max="8"/>
    <Float64 name="gains" valueReference="2" causality="parameter" variability="tunable" start="1 2 3">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="3" causality="input" start="0.5 0.25 0.125">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="y" valueReference="4" causality="output">
      <Dimension valueReference="1"/>
    </Float64>
    <Int16 name="m" valueReference="5" causality="output" variability="discrete">
      <Dimension start="2"/>
      <Dimension start="3"/>
    </Int16>
    <Boolean name="flags" valueReference="6" causality="input" start="true false">
      <Dimension start="2"/>
    </Boolean>
    <Boolean name="not_flags" valueReference="7" causality="output" variability="discrete">
      <Dimension start="2"/>
    </Boolean>
    <String name="labels" valueReference="8" causality="output" variability="discrete">
      <Dimension start="2"/>
    </String>
    <Int64 name="big_in" valueReference="9" causality="input" start="9007199254740993 -9007199254740993">
      <Dimension start="2"/>
    </Int64>
    <Int64 name="big_out" valueReference="10" causality="output" variability="discrete">
      <Dimension start="2"/>
    </Int64>
    <UInt64 name="huge" valueReference="11" causality="output" variability="discrete">
      <Dimension start="2"/>
    </UInt64>
    <Int16 name="row" valueReference="12" causality="input" start="0 0 0 0 0 0">
      <Dimension start="6"/>
    </Int16>
    <Binary name="blobs" valueReference="13" causality="output" variability="discrete">
      <Dimension start="2"/>
    </Binary>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4" dependencies="3"/>
    <Output valueReference="5" dependencies=""/>
    <Output valueReference="7" dependencies="6"/>
    <Output valueReference="8" dependencies=""/>
    <Output valueReference="10" dependencies="9"/>
    <Output valueReference="11" dependencies=""/>
    <Output valueReference="13" dependencies=""/>
    <InitialUnknown valueReference="4" dependencies="3"/>
    <InitialUnknown valueReference="5" dependencies=""/>
    <InitialUnknown valueReference="7" dependencies="6"/>
    <InitialUnknown valueReference="8" dependencies=""/>
    <InitialUnknown valueReference="10" dependencies="9"/>
    <InitialUnknown valueReference="11" dependencies=""/>
    <InitialUnknown valueReference="13" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
"""

ARRAYS_C = r"""
#define TOKEN "{a55a7e1c-arrays}"
#define N_VARS 13
static const VarDef VARS[N_VARS] = {
    {1, U64, 1, false, true, "n"}, {2, F64, 8}, {3, F64, 8}, {4, F64, 8}, {5, I16, 6},
    {6, BOOL, 2}, {7, BOOL, 2}, {8, STR, 2}, {9, I64, 2}, {10, I64, 2}, {11, U64, 2},
    {12, I16, 6}, {13, BIN, 2}};
/* PRELUDE */
static void resize(Inst *m) {
    int n = (int)P(0, uint64_t)[0];
    m->n[1] = m->n[2] = m->n[3] = n;
}
static void model_start(Inst *m) {
    P(0, uint64_t)[0] = 3;
    for (int i = 0; i < 8; ++i) {
        P(1, double)[i] = i + 1;
        P(2, double)[i] = 0.5 / (1 << i);
    }
    resize(m);
    P(5, bool)[0] = true;
    P(8, int64_t)[0] = 9007199254740993LL;
    P(8, int64_t)[1] = -9007199254740993LL;
}
static void model_event(Inst *m) {}
static void model_configured(Inst *m) { resize(m); }
static void model_step(Inst *m, double t, double h) {
    for (int i = 0; i < m->n[3]; ++i) P(3, double)[i] = P(1, double)[i] * P(2, double)[i];
    int steps = (int)m->data[0] + (h > 0);
    m->data[0] = steps;
    for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 3; ++j) P(4, int16_t)[3 * i + j] = (int16_t)(10 * (i + 1) + j + 1 + steps);
    for (int i = 0; i < 2; ++i) P(6, bool)[i] = !P(5, bool)[i];
    char text[64];
    snprintf(text, sizeof text, "first %d", steps);
    set_string(m, 7, 0, text);
    snprintf(text, sizeof text, "second %d", 2 * steps);
    set_string(m, 7, 1, text);
    for (int i = 0; i < 2; ++i) P(9, int64_t)[i] = P(8, int64_t)[i];
    P(10, uint64_t)[0] = 18446744073709551615ULL - (uint64_t)steps;
    P(10, uint64_t)[1] = 9223372036854775808ULL + (uint64_t)steps;
    unsigned char bytes[3] = {0xca, 0xfe, (unsigned char)steps};
    set_binary(m, 12, 0, bytes, 3);
    set_binary(m, 12, 1, bytes + 2, 1);
}
"""

# Ends the simulation itself: count goes 1, 2, ... one per step and at `limit` the FMU sets
# terminateSimulation; it logs each step (logEvents) and, as a warning, the end.
STOP_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Stop" instantiationToken="{5709a1e3-stop}"
    generationTool="hand-written">
  <CoSimulation modelIdentifier="stop" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories>
    <Category name="logStatusError"/>
    <Category name="logEvents" description="every step's count"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int32 name="limit" valueReference="1" causality="parameter" variability="fixed" start="4"/>
    <Int32 name="count" valueReference="2" causality="output" variability="discrete" initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
"""

STOP_C = r"""
#define TOKEN "{5709a1e3-stop}"
#define N_VARS 2
static const VarDef VARS[N_VARS] = {{1, I32, 1}, {2, I32, 1}};
/* PRELUDE */
static void model_start(Inst *m) { P(0, int32_t)[0] = 4; P(1, int32_t)[0] = 0; }
static void model_event(Inst *m) {}
static void model_configured(Inst *m) {}
static void model_step(Inst *m, double t, double h) {
    if (h <= 0) return;
    P(1, int32_t)[0] += 1;
    say(m, fmi3OK, "logEvents", "count = %d at t = %g (100%% of a step)", P(1, int32_t)[0], t + h);
    if (P(1, int32_t)[0] >= P(0, int32_t)[0]) {
        m->terminate = true;
        say(m, fmi3Warning, "logStatusWarning", "limit %d reached", P(0, int32_t)[0]);
    }
}
"""

# A sampled controller: the periodic input clock `sample` (every 0.01 s from 0) activates the
# clocked input `x`, the clocked outputs `u` = -gain x and `samples` (their number) are
# computed at its ticks and held between; `t_sampled` (not clocked) says when the last was.
CLOCK_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Sampler" instantiationToken="{c10c4a11-sampler}"
    generationTool="hand-written">
  <CoSimulation modelIdentifier="sampler" canHandleVariableCommunicationStepSize="true"
      hasEventMode="true"/>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Clock name="sample" valueReference="1" causality="input" intervalVariability="constant"
        intervalDecimal="0.01" shiftDecimal="0"/>
    <Float64 name="x" valueReference="2" causality="input" variability="discrete" clocks="1" start="0"/>
    <Float64 name="gain" valueReference="3" causality="parameter" variability="fixed" start="2"/>
    <Float64 name="u" valueReference="4" causality="output" variability="discrete" clocks="1" initial="exact" start="0"/>
    <Int32 name="samples" valueReference="5" causality="output" variability="discrete" clocks="1" initial="exact" start="0"/>
    <Float64 name="t_sampled" valueReference="6" causality="output" variability="discrete" initial="exact" start="-1"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4" dependencies="1 2"/>
    <Output valueReference="5" dependencies="1"/>
    <Output valueReference="6" dependencies="1"/>
  </ModelStructure>
</fmiModelDescription>
"""

CLOCK_C = r"""
#define TOKEN "{c10c4a11-sampler}"
#define N_VARS 6
#define NEEDS_EVENT_MODE 1
static const VarDef VARS[N_VARS] = {
    {1, CLK, 1}, {2, F64, 1, true, false, "x"}, {3, F64, 1}, {4, F64, 1, true, false, "u"},
    {5, I32, 1, true, false, "samples"}, {6, F64, 1}};
/* PRELUDE */
static void model_start(Inst *m) { P(2, double)[0] = 2; P(5, double)[0] = -1; }
static void model_configured(Inst *m) {}
static void model_step(Inst *m, double t, double h) {}
static void model_event(Inst *m) {
    if (!m->active[0]) return;
    P(3, double)[0] = -P(2, double)[0] * P(1, double)[0];
    P(4, int32_t)[0] += 1;
    P(5, double)[0] = m->t;
}
"""


def clock_variant(xml: str, **attributes: str) -> str:
    """CLOCK_XML with other attributes of the clock (e.g. intervalVariability="triggered")."""
    old = 'intervalVariability="constant"\n        intervalDecimal="0.01" shiftDecimal="0"'
    new = " ".join(f'{k}="{v}"' for k, v in attributes.items())
    assert old in xml
    return xml.replace(old, new)
