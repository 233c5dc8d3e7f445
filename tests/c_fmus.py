"""Small FMI 2.0 Co-Simulation FMUs that the project's builder did not make: hand-written
modelDescription.xml files and C sources, compiled and zipped inside the tests, as another
exporter would ship them.

Every FMU is ``PRELUDE`` (the FMI 2.0 functions over value arrays indexed by value reference,
the same for all) plus a model part that defines ``model_start`` (start values) and
``model_step`` (one communication step). The model descriptions below are written out in full,
as an exporter writes them; nothing is generated from a table of ours.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import fmpy

HEADERS = Path(fmpy.__file__).parent / "c-code"  # the standard's fmi2/fmi3 headers and types

PRELUDE = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <stdarg.h>
#include "fmi2Functions.h"

#ifndef ONLY_ONCE
#define ONLY_ONCE 0
#endif

typedef struct {
    fmi2Real r[N_REAL + 1];
    fmi2Integer i[N_INT + 1];
    fmi2Boolean b[N_BOOL + 1];
    char *s[N_STR + 1];
    fmi2CallbackFunctions cb;
    fmi2String name;
    int logging_on;
    int categories; /* bit k: CATEGORIES[k] on */
    char resources[4096];
    double t;
    int terminated; /* the model ended the simulation (fmi2GetBooleanStatus fmi2Terminated) */
} Inst;

static int instances = 0;

static void say(Inst *m, fmi2Status status, int category, const char *format, ...) {
    char text[512];
    va_list args;
    if (status == fmi2OK && !(m->logging_on && (m->categories >> category & 1))) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    m->cb.logger(m->cb.componentEnvironment, m->name, status, CATEGORIES[category], text);
}

static void set_str(Inst *m, int k, const char *text) {
    free(m->s[k]);
    m->s[k] = malloc(strlen(text) + 1);
    strcpy(m->s[k], text);
}

static void model_start(Inst *m);
static fmi2Status model_step(Inst *m, double t, double h);
static void model_outputs(Inst *m); /* outputs from inputs (direct feedthrough) */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    Inst *m = c;
    size_t k;
    int j, known;
    m->logging_on = on;
    m->categories = n ? 0 : ~0;
    for (k = 0; k < n; ++k) {
        known = 0;
        for (j = 0; j < (int)(sizeof CATEGORIES / sizeof *CATEGORIES); ++j)
            if (!strcmp(categories[k], CATEGORIES[j])) { m->categories |= 1 << j; known = 1; }
        if (!known) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging_on) {
    Inst *m;
    int k;
    if (type != fmi2CoSimulation || strcmp(guid, GUID)) return NULL;
    if (ONLY_ONCE && instances > 0) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                   "only one instance per process");
        return NULL;
    }
    m = calloc(1, sizeof *m);
    m->cb = *cb;
    m->name = strcpy(malloc(strlen(name) + 1), name);
    m->logging_on = logging_on;
    m->categories = ~0;
    if (resources && !strncmp(resources, "file://", 7)) {
        const char *path = resources + 7;
        if (!strncmp(path, "localhost/", 10)) path += 9;
        while (path[0] == '/' && path[1] == '/') ++path;
        snprintf(m->resources, sizeof m->resources, "%s", path);
    }
    for (k = 0; k < N_STR; ++k) set_str(m, k, "");
    model_start(m);
    ++instances;
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst *m = c;
    int k;
    if (!m) return;
    for (k = 0; k < N_STR; ++k) free(m->s[k]);
    free((char *)m->name);
    free(m);
    --instances;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_on, fmi2Real tol,
                               fmi2Real t0, fmi2Boolean stop_on, fmi2Real t_stop) {
    ((Inst *)c)->t = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return model_step(c, -1.0, 0.0); }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { return fmi2Error; }

#define ACCESS(fn, ctype, field, count, assign)                                             \
    fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype value[]) { \
        Inst *m = c;                                                                        \
        size_t k;                                                                           \
        model_outputs(m);                                                                   \
        for (k = 0; k < n; ++k) {                                                           \
            if (vr[k] >= count) return fmi2Error;                                           \
            assign;                                                                         \
        }                                                                                   \
        return fmi2OK;                                                                      \
    }
ACCESS(fmi2GetReal, fmi2Real, r, N_REAL, value[k] = m->r[vr[k]])
ACCESS(fmi2GetInteger, fmi2Integer, i, N_INT, value[k] = m->i[vr[k]])
ACCESS(fmi2GetBoolean, fmi2Boolean, b, N_BOOL, value[k] = m->b[vr[k]])
ACCESS(fmi2GetString, fmi2String, s, N_STR, value[k] = m->s[vr[k]])
ACCESS(fmi2SetReal, const fmi2Real, r, N_REAL, m->r[vr[k]] = value[k])
ACCESS(fmi2SetInteger, const fmi2Integer, i, N_INT, m->i[vr[k]] = value[k])
ACCESS(fmi2SetBoolean, const fmi2Boolean, b, N_BOOL, m->b[vr[k]] = value[k])
ACCESS(fmi2SetString, const fmi2String, s, N_STR, set_str(m, (int)vr[k], value[k]))

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    Inst *m = c;
    fmi2Status status = model_step(m, t, h);
    m->t = t + h;
    return status;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) {
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t n, const fmi2Integer order[], fmi2Real value[]) {
    return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    return fmi2Error;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Error;
    *v = ((Inst *)c)->t;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    return fmi2Error;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Error;
    *v = ((Inst *)c)->terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    return fmi2Error;
}
"""


def build_fmu(
    folder: Path,
    identifier: str,
    model_description: str,
    model_c: str,
    resources: dict[str, str] | None = None,
) -> Path:
    """``folder/<identifier>.fmu`` from a modelDescription.xml text and the model's C part
    (defines, then the model functions; :data:`PRELUDE` goes between them at the line
    ``/* PRELUDE */``), compiled for this platform with the system's C compiler."""
    return compile_fmu(
        folder,
        identifier,
        model_description,
        model_c.replace("/* PRELUDE */", PRELUDE),
        fmpy.platform,
        resources=resources,
    )


def compile_fmu(
    folder: Path,
    identifier: str,
    model_description: str,
    source_text: str,
    platform: str,
    defines: dict[str, str] | None = None,
    libraries: tuple[str, ...] = (),
    resources: dict[str, str] | None = None,
) -> Path:
    """``folder/<identifier>.fmu``: the C source ``source_text`` compiled with the system's C
    compiler against the standard's headers (``defines``: -D, ``libraries``: -l) and zipped
    with the model description, the library under ``binaries/<platform>``, the source and
    ``resources`` (name -> text); shared by this module and tests/c_fmus3.py."""
    folder.mkdir(parents=True, exist_ok=True)
    source = folder / f"{identifier}.c"
    source.write_text(source_text)
    library = folder / f"{identifier}{fmpy.sharedLibraryExtension}"
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-Wall",
            "-Werror",
            "-Wno-unused-parameter",
            "-Wno-unused-function",
            "-shared",
            "-fPIC",
            "-I",
            str(HEADERS),
            *[f"-D{k}={v}" for k, v in (defines or {}).items()],
            str(source),
            "-o",
            str(library),
            *[f"-l{name}" for name in libraries],
        ],
        check=True,
    )
    fmu = folder / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("modelDescription.xml", model_description)
        archive.write(library, f"binaries/{platform}/{library.name}")
        archive.write(source, f"sources/{source.name}")
        for name, text in (resources or {}).items():
            archive.writestr(f"resources/{name}", text)
    return fmu


# ---- the FMUs ----------------------------------------------------------------------------------

COUNTER_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Counter" guid="{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
    generationTool="hand-written" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="counter" canHandleVariableCommunicationStepSize="true"/>
  <LogCategories>
    <Category name="logStatusError"/>
    <Category name="logEvents" description="every step's count"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="count" valueReference="0" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="increment" valueReference="1" causality="parameter" variability="fixed">
      <Integer start="1"/>
    </ScalarVariable>
    <ScalarVariable name="limit" valueReference="2" causality="parameter" variability="fixed">
      <Integer start="1000"/>
    </ScalarVariable>
    <ScalarVariable name="at_limit" valueReference="0" causality="output" variability="discrete" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="4" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""

COUNTER_C = r"""
#define GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
#define N_REAL 0
#define N_INT 3
#define N_BOOL 1
#define N_STR 0
static const char *CATEGORIES[] = {"logStatusError", "logEvents"};
/* PRELUDE */
/* count: integers 0, 1, 2, ... times increment, stopping at limit */
static void model_start(Inst *m) { m->i[0] = 0; m->i[1] = 1; m->i[2] = 1000; m->b[0] = 0; }
static void model_outputs(Inst *m) {}
static fmi2Status model_step(Inst *m, double t, double h) {
    if (t < 0) return fmi2OK; /* exit initialization */
#ifdef FIXED_STEP
    if (h < FIXED_STEP - 1e-12 || h > FIXED_STEP + 1e-12) {
        say(m, fmi2Error, 0, "step %g s: this FMU steps by %g s only", h, FIXED_STEP);
        return fmi2Error;
    }
#endif
#ifdef DISCARD_AFTER
    if (t + h > DISCARD_AFTER + 1e-12) {
        say(m, fmi2Discard, 0, "cannot step past t = %g s (asked for %g s)", DISCARD_AFTER,
            t + h);
        return fmi2Discard;
    }
#endif
    if (m->i[0] + m->i[1] <= m->i[2]) m->i[0] += m->i[1];
    m->b[0] = m->i[0] + m->i[1] > m->i[2];
#ifdef TERMINATE_AT_LIMIT
    if (m->b[0]) { /* as the Reference FMUs end a run: fmi2Discard, fmi2Terminated true */
        m->terminated = 1;
        m->t = t + h;
        say(m, fmi2Discard, 0, "limit %d reached: the simulation ends", m->i[2]);
        return fmi2Discard;
    }
#endif
    say(m, fmi2OK, 1, "count = %d at t = %g", m->i[0], t + h);
    return fmi2OK;
}
"""

# Boolean, String, Enumeration and Integer inputs fed through to outputs of the same types,
# listed in ModelStructure without a dependencies attribute (depending on every input, FMI 2.0
# section 3.3.1); its gain comes from resources/gain.txt.
FEEDTHROUGH_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Feed through" guid="{5a1d2c9e-77b0-4e35-9e2d-a0f2d0a7b111}"
    generationTool="hand-written">
  <CoSimulation modelIdentifier="feedthrough" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions>
    <SimpleType name="Mode">
      <Enumeration>
        <Item name="off" value="1"/>
        <Item name="slow" value="2"/>
        <Item name="fast" value="3"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <LogCategories>
    <Category name="logStatusError"/>
  </LogCategories>
  <ModelVariables>
    <ScalarVariable name="flag_in" valueReference="0" causality="input" variability="discrete">
      <Boolean start="true"/>
    </ScalarVariable>
    <ScalarVariable name="label_in" valueReference="0" causality="input" variability="discrete">
      <String start="start label"/>
    </ScalarVariable>
    <ScalarVariable name="mode_in" valueReference="0" causality="input" variability="discrete">
      <Enumeration declaredType="Mode" start="2"/>
    </ScalarVariable>
    <ScalarVariable name="n_in" valueReference="1" causality="input" variability="discrete">
      <Integer start="7"/>
    </ScalarVariable>
    <ScalarVariable name="x_in" valueReference="0" causality="input" variability="continuous">
      <Real start="0.25"/>
    </ScalarVariable>
    <ScalarVariable name="flag_out" valueReference="1" causality="output" variability="discrete">
      <Boolean/>
    </ScalarVariable>
    <ScalarVariable name="label_out" valueReference="1" causality="output" variability="discrete">
      <String/>
    </ScalarVariable>
    <ScalarVariable name="mode_out" valueReference="2" causality="output" variability="discrete">
      <Enumeration declaredType="Mode"/>
    </ScalarVariable>
    <ScalarVariable name="n_out" valueReference="3" causality="output" variability="discrete">
      <Integer/>
    </ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="gain" valueReference="2" causality="output" variability="constant" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <ScalarVariable name="steps" valueReference="4" causality="output" variability="discrete">
      <Integer/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="6"/>
      <Unknown index="7"/>
      <Unknown index="8"/>
      <Unknown index="9"/>
      <Unknown index="10"/>
      <Unknown index="12" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""

FEEDTHROUGH_C = r"""
#define GUID "{5a1d2c9e-77b0-4e35-9e2d-a0f2d0a7b111}"
#define N_REAL 3
#define N_INT 5
#define N_BOOL 2
#define N_STR 2
static const char *CATEGORIES[] = {"logStatusError"};
/* PRELUDE */
static void feed(Inst *m) {
    char text[600];
    m->b[1] = m->b[0];
    snprintf(text, sizeof text, "got %s", m->s[0]);
    set_str(m, 1, text);
    m->i[2] = m->i[0];
    m->i[3] = m->i[1];
    m->r[1] = m->r[2] * m->r[0];
}
static void model_start(Inst *m) {
    char path[4200];
    FILE *file;
    m->b[0] = 1;
    set_str(m, 0, "start label");
    m->i[0] = 2;
    m->i[1] = 7;
    m->r[0] = 0.25;
    snprintf(path, sizeof path, "%s/gain.txt", m->resources);
    file = fopen(path, "r");
    if (!file || fscanf(file, "%lf", &m->r[2]) != 1) m->r[2] = -1.0;
    if (file) fclose(file);
}
static void model_outputs(Inst *m) { feed(m); }
static fmi2Status model_step(Inst *m, double t, double h) {
    if (t >= 0) m->i[4] += 1;
    feed(m);
    return fmi2OK;
}
"""


# An Integer input and nothing else (an FMU that only consumes).
SINK_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Sink" guid="{0b5e0000-1111-4222-8333-444455556666}">
  <CoSimulation modelIdentifier="sink"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="discrete">
      <Integer start="0"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
"""
SINK_C = r"""
#define GUID "{0b5e0000-1111-4222-8333-444455556666}"
#define N_REAL 0
#define N_INT 1
#define N_BOOL 0
#define N_STR 0
static const char *CATEGORIES[] = {"logAll"};
/* PRELUDE */
static void model_start(Inst *m) {}
static void model_outputs(Inst *m) {}
static fmi2Status model_step(Inst *m, double t, double h) { return fmi2OK; }
"""

# Integer and Boolean inputs whose values each step copies to outputs: what the unit received
# (the step's inputs, set before fmi2DoStep; at initialization the start or scenario values).
ECHO_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Echo" guid="{ec40ec40-1111-4222-8333-444455556666}">
  <CoSimulation modelIdentifier="echo" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="discrete">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="v" valueReference="1" causality="input" variability="discrete">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="flag" valueReference="0" causality="input" variability="discrete">
      <Boolean start="false"/>
    </ScalarVariable>
    <ScalarVariable name="seen_u" valueReference="2" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="seen_v" valueReference="3" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/>
    </ScalarVariable>
    <ScalarVariable name="seen_flag" valueReference="1" causality="output" variability="discrete" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""
ECHO_C = r"""
#define GUID "{ec40ec40-1111-4222-8333-444455556666}"
#define N_REAL 0
#define N_INT 4
#define N_BOOL 2
#define N_STR 0
static const char *CATEGORIES[] = {"logAll"};
/* PRELUDE */
static void model_start(Inst *m) {}
static void model_outputs(Inst *m) {}
static fmi2Status model_step(Inst *m, double t, double h) {
    m->i[2] = m->i[0];
    m->i[3] = m->i[1];
    m->b[1] = m->b[0];
    return fmi2OK;
}
"""


def counter_variant(kind: str) -> tuple[str, str, str]:
    """(identifier, modelDescription.xml, C) of the counter as another exporter's variant:
    ``fixed`` cannot change its step (canHandleVariableCommunicationStepSize false, step
    0.05 s declared, any other step is fmi2Error); ``discard`` returns fmi2Discard from a step
    past t = 0.35 s; ``once`` may be instantiated only once per process."""
    guid = {
        "fixed": "{1f0c6b1e-0000-4000-8000-00000000f1xd}",
        "discard": "{2d15ca4d-0000-4000-8000-00000000d15c}",
        "once": "{3a11c0de-0000-4000-8000-0000000000ce}",
    }[kind]
    identifier = f"counter_{kind}"
    xml = COUNTER_XML.replace("{8c4e810f-3df3-4a00-8276-176fa3c9f000}", guid).replace(
        'modelIdentifier="counter"', f'modelIdentifier="{identifier}"'
    )
    c = COUNTER_C.replace("{8c4e810f-3df3-4a00-8276-176fa3c9f000}", guid)
    if kind == "fixed":
        xml = xml.replace(
            'canHandleVariableCommunicationStepSize="true"',
            'canHandleVariableCommunicationStepSize="false"',
        ).replace('stepSize="0.1"', 'stepSize="0.05"')
        c = "#define FIXED_STEP 0.05\n" + c
    elif kind == "discard":
        c = "#define DISCARD_AFTER 0.35\n" + c
    else:
        xml = xml.replace(
            'canHandleVariableCommunicationStepSize="true"',
            'canHandleVariableCommunicationStepSize="true" '
            'canBeInstantiatedOnlyOncePerProcess="true"',
        )
        c = "#define ONLY_ONCE 1\n" + c
    return identifier, xml, c


# ---- a small chain: regulator -> drive -> plant, with vectors and units --------------------------
# Three units with Real vectors named as FMI 2.0's structured convention names arrays (x[1],
# x[2]) and with units, for the master's checks of a scenario (connections of whole vectors,
# units, element counts, parameters, inputs, events) without the robot's units: a PD
# regulator (no direct feedthrough), a force-limited drive (direct feedthrough cmd -> force)
# and two 1 kg masses on lines (no direct feedthrough).

PLANT_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Two masses" guid="{9a1b0c2d-5e6f-4a70-8b91-c2d3e4f50001}"
    generationTool="hand-written" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="plant" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="x0[1]" valueReference="0" causality="parameter" variability="fixed">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="x0[2]" valueReference="1" causality="parameter" variability="fixed">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="force[1]" valueReference="2" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="force[2]" valueReference="3" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="f_ext[1]" valueReference="4" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="f_ext[2]" valueReference="5" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="x[1]" valueReference="6" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="x[2]" valueReference="7" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="v[1]" valueReference="8" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="v[2]" valueReference="9" causality="output" variability="continuous">
      <Real unit="m/s"/>
    </ScalarVariable>
    <ScalarVariable name="a[1]" valueReference="10" causality="output" variability="continuous">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="a[2]" valueReference="11" causality="output" variability="continuous">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <ScalarVariable name="span[1]" valueReference="12" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="span[2]" valueReference="13" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="span[3]" valueReference="14" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7" dependencies="1"/>
      <Unknown index="8" dependencies="2"/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies="3 5"/>
      <Unknown index="12" dependencies="4 6"/>
      <Unknown index="13" dependencies="1"/>
      <Unknown index="14" dependencies="2"/>
      <Unknown index="15" dependencies="1 2"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
PLANT_C = r"""
#define GUID "{9a1b0c2d-5e6f-4a70-8b91-c2d3e4f50001}"
#define N_REAL 15
#define N_INT 0
#define N_BOOL 0
#define N_STR 0
static const char *CATEGORIES[] = {"logAll"};
/* PRELUDE */
/* r: x0 0-1, force 2-3, f_ext 4-5, x 6-7, v 8-9, a 10-11, span 12-14; all start at 0 */
static void model_start(Inst *m) {}
static void model_outputs(Inst *m) {
    m->r[12] = m->r[6];
    m->r[13] = m->r[7];
    m->r[14] = m->r[7] - m->r[6];
}
static fmi2Status model_step(Inst *m, double t, double h) {
    int k;
    for (k = 0; k < 2; ++k) { /* 1 kg each: a = force + f_ext, semi-implicit Euler */
        m->r[10 + k] = m->r[2 + k] + m->r[4 + k];
        if (t < 0) { /* exit initialization: at rest at x0 */
            m->r[6 + k] = m->r[k];
            m->r[8 + k] = 0.0;
        } else {
            m->r[8 + k] += m->r[10 + k] * h;
            m->r[6 + k] += m->r[8 + k] * h;
        }
    }
    model_outputs(m);
    return fmi2OK;
}
"""

REGULATOR_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="PD regulator" guid="{9a1b0c2d-5e6f-4a70-8b91-c2d3e4f50002}"
    generationTool="hand-written" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="regulator" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
  </UnitDefinitions>
  <TypeDefinitions>
    <SimpleType name="Mode">
      <Enumeration>
        <Item name="p" value="1"/>
        <Item name="pd" value="2"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="mode" valueReference="0" causality="parameter" variability="fixed">
      <Enumeration declaredType="Mode" start="2"/>
    </ScalarVariable>
    <ScalarVariable name="kp[1]" valueReference="0" causality="parameter" variability="tunable">
      <Real unit="N/m" start="100" min="0"/>
    </ScalarVariable>
    <ScalarVariable name="kp[2]" valueReference="1" causality="parameter" variability="tunable">
      <Real unit="N/m" start="100" min="0"/>
    </ScalarVariable>
    <ScalarVariable name="kd[1]" valueReference="2" causality="parameter" variability="tunable">
      <Real unit="N.s/m" start="20" min="0"/>
    </ScalarVariable>
    <ScalarVariable name="kd[2]" valueReference="3" causality="parameter" variability="tunable">
      <Real unit="N.s/m" start="20" min="0"/>
    </ScalarVariable>
    <ScalarVariable name="x_ref[1]" valueReference="4" causality="parameter" variability="tunable">
      <Real unit="m" start="0.1" min="-1" max="1"/>
    </ScalarVariable>
    <ScalarVariable name="x_ref[2]" valueReference="5" causality="parameter" variability="tunable">
      <Real unit="m" start="-0.1" min="-1" max="1"/>
    </ScalarVariable>
    <ScalarVariable name="x_meas[1]" valueReference="6" causality="input" variability="continuous">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="x_meas[2]" valueReference="7" causality="input" variability="continuous">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="v_meas[1]" valueReference="8" causality="input" variability="continuous">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="v_meas[2]" valueReference="9" causality="input" variability="continuous">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="cmd[1]" valueReference="10" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
    <ScalarVariable name="cmd[2]" valueReference="11" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
    <ScalarVariable name="err[1]" valueReference="12" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
    <ScalarVariable name="err[2]" valueReference="13" causality="output" variability="continuous">
      <Real unit="m"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
REGULATOR_C = r"""
#define GUID "{9a1b0c2d-5e6f-4a70-8b91-c2d3e4f50002}"
#define N_REAL 14
#define N_INT 1
#define N_BOOL 0
#define N_STR 0
static const char *CATEGORIES[] = {"logAll"};
/* PRELUDE */
/* i: mode (1 p, 2 pd); r: kp 0-1, kd 2-3, x_ref 4-5, x_meas 6-7, v_meas 8-9, cmd 10-11,
   err 12-13 */
static void model_start(Inst *m) {
    m->i[0] = 2;
    m->r[0] = m->r[1] = 100.0;
    m->r[2] = m->r[3] = 20.0;
    m->r[4] = 0.1;
    m->r[5] = -0.1;
}
static void model_outputs(Inst *m) {}
static fmi2Status model_step(Inst *m, double t, double h) {
    int k; /* from the inputs at the step's start (sample and hold) */
    for (k = 0; k < 2; ++k) {
        m->r[12 + k] = m->r[4 + k] - m->r[6 + k];
        m->r[10 + k] = m->r[k] * m->r[12 + k] - (m->i[0] == 2 ? m->r[2 + k] * m->r[8 + k] : 0.0);
    }
    return fmi2OK;
}
"""

DRIVE_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Force-limited drive" guid="{9a1b0c2d-5e6f-4a70-8b91-c2d3e4f50003}"
    generationTool="hand-written" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="drive" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="limit" valueReference="0" causality="parameter" variability="fixed">
      <Real unit="N" start="50" min="0"/>
    </ScalarVariable>
    <ScalarVariable name="cmd[1]" valueReference="1" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="cmd[2]" valueReference="2" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="force[1]" valueReference="3" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
    <ScalarVariable name="force[2]" valueReference="4" causality="output" variability="continuous">
      <Real unit="N"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies="2"/>
      <Unknown index="5" dependencies="3"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="4" dependencies="2"/>
      <Unknown index="5" dependencies="3"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""
DRIVE_C = r"""
#define GUID "{9a1b0c2d-5e6f-4a70-8b91-c2d3e4f50003}"
#define N_REAL 5
#define N_INT 0
#define N_BOOL 0
#define N_STR 0
static const char *CATEGORIES[] = {"logAll"};
/* PRELUDE */
/* r: limit 0, cmd 1-2, force 3-4: force = cmd clipped to [-limit, limit], at once */
static void model_start(Inst *m) { m->r[0] = 50.0; }
static void model_outputs(Inst *m) {
    int k;
    for (k = 0; k < 2; ++k) {
        double f = m->r[1 + k];
        m->r[3 + k] = f > m->r[0] ? m->r[0] : f < -m->r[0] ? -m->r[0] : f;
    }
}
static fmi2Status model_step(Inst *m, double t, double h) {
    model_outputs(m);
    return fmi2OK;
}
"""
