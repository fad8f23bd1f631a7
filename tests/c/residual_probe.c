/* A measuring FMU (FMI 2.0 co-simulation) for engines that print reals with few digits: its output
 * `residual` is (force - reference[n]) * GAIN, where `force` is its input, n the number of steps done
 * and reference the float64 series of resources/reference.bin (native byte order, one value per
 * communication point). An engine's 6-decimal CSV column of `residual` then resolves the force to
 * 5e-7 / GAIN. `steps` outputs n, so the reader sees which sample each row was compared with.
 * Built by tests/test_cosim_ecos_standalone.py with gcc and fmpy's FMI 2.0 headers. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GAIN 1.0e6
enum { VR_FORCE = 0, VR_RESIDUAL = 1 };
enum { VR_STEPS = 2 };

typedef struct {
    double force;
    double *reference;
    long count;
    int steps;
    const fmi2CallbackFunctions *cb;
    fmi2String name;
} Probe;

static void say(Probe *p, fmi2Status status, const char *text) {
    if (p->cb && p->cb->logger)
        p->cb->logger(p->cb->componentEnvironment, p->name, status, "logStatusError", "%s", text);
}

/* file:///a/b, file:/a/b or a plain path, with %XX escapes decoded */
static void uri_path(const char *uri, char *out, size_t size) {
    const char *s = uri;
    if (strncmp(s, "file://", 7) == 0) s += 7;
    else if (strncmp(s, "file:", 5) == 0) s += 5;
    size_t j = 0;
    for (; *s && j + 1 < size; s++) {
        unsigned c;
        if (s[0] == '%' && s[1] && s[2] && sscanf(s + 1, "%2x", &c) == 1) {
            out[j++] = (char)c;
            s += 2;
        } else {
            out[j++] = *s;
        }
    }
    out[j] = '\0';
}

static int load_reference(Probe *p, const char *resources) {
    char path[4096];
    uri_path(resources ? resources : "", path, sizeof path - 32);
    size_t n = strlen(path);
    if (n && path[n - 1] != '/') strcat(path, "/");
    strcat(path, "reference.bin");
    FILE *f = fopen(path, "rb");
    if (!f) return 0;
    fseek(f, 0, SEEK_END);
    long bytes = ftell(f);
    fseek(f, 0, SEEK_SET);
    p->count = bytes / (long)sizeof(double);
    p->reference = p->count > 0 ? malloc((size_t)p->count * sizeof(double)) : NULL;
    int ok = p->reference && fread(p->reference, sizeof(double), (size_t)p->count, f) == (size_t)p->count;
    fclose(f);
    return ok;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)visible; (void)logging;
    Probe *p = calloc(1, sizeof(Probe));
    if (!p) return NULL;
    p->cb = cb;
    p->name = name;
    if (type != fmi2CoSimulation || strcmp(guid, "{2b9e7c4a-0d1f-4e8b-a6c3-5f7d9e1b3a20}") != 0) {
        say(p, fmi2Error, "fmi2Instantiate: not this FMU's GUID, or not co-simulation");
        free(p);
        return NULL;
    }
    if (!load_reference(p, resources)) {
        say(p, fmi2Error, "fmi2Instantiate: cannot read resources/reference.bin");
        free(p->reference);
        free(p);
        return NULL;
    }
    return p;
}

void fmi2FreeInstance(fmi2Component c) {
    Probe *p = c;
    if (p) free(p->reference);
    free(p);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    (void)c; (void)tol_defined; (void)tol; (void)t0; (void)stop_defined; (void)stop;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Probe *p = c;
    p->steps = 0;
    p->force = 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Probe *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_FORCE) {
            value[i] = p->force;
        } else if (vr[i] == VR_RESIDUAL) {
            if (p->steps >= p->count) {
                say(p, fmi2Error, "fmi2GetReal: more steps than reference samples");
                return fmi2Error;
            }
            value[i] = (p->force - p->reference[p->steps]) * GAIN;
        } else {
            say(p, fmi2Error, "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Probe *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_FORCE || !isfinite(value[i])) {
            say(p, fmi2Error, "fmi2SetReal: only force (value reference 0) is set, and finite");
            return fmi2Error;
        }
        p->force = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    Probe *p = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_STEPS) {
            say(p, fmi2Error, "fmi2GetInteger: unknown value reference");
            return fmi2Error;
        }
        value[i] = p->steps;
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    Probe *p = c;
    (void)t; (void)h; (void)no_prior;
    p->steps++;
    return fmi2OK;
}

/* what a measuring device does not have */
static fmi2Status refuse(fmi2Component c, const char *what) {
    say(c, fmi2Error, what);
    return fmi2Error;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetBoolean: no Boolean variables") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2GetString: no String variables") : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetInteger: steps is an output") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetBoolean: no Boolean variables") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)vr; (void)v; return n ? refuse(c, "fmi2SetString: no String variables") : fmi2OK;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse(c, "no FMU state"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return refuse(c, "no FMU state"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; return refuse(c, "no FMU state"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; return refuse(c, "no FMU state");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return refuse(c, "no FMU state");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)b; (void)n; (void)s; return refuse(c, "no FMU state");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; return refuse(c, "no directional derivatives");
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)vr; (void)n; (void)order; (void)v; return refuse(c, "no input derivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)vr; (void)n; (void)order; (void)v; return refuse(c, "no output derivatives");
}
fmi2Status fmi2CancelStep(fmi2Component c) { return refuse(c, "fmi2CancelStep: steps are not asynchronous"); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetStatus: steps are not asynchronous");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetRealStatus: steps are not asynchronous");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetIntegerStatus: steps are not asynchronous");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetBooleanStatus: steps are not asynchronous");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)k; (void)v; return refuse(c, "fmi2GetStringStatus: steps are not asynchronous");
}
