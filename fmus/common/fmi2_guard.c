/* Thin FMI 2.0 layer in front of pythonfmu's binary (built into every catenary-hil pythonfmu FMU).
 *
 * pythonfmu's C wrapper has no way for Python to return fmi2Error: an exception becomes fmi2Fatal
 * with its text lost (and corrupts the instance, see fmus/common/fmi.py), a do_step returning
 * False becomes fmi2Discard, and other calls always return fmi2OK. The slave base class
 * (fmi.py, PortSlave) therefore never raises: it logs the reason with status error and returns.
 * This layer forwards every FMI function to pythonfmu's library (loaded from its own folder) and
 *   - returns fmi2Error from any call during which the slave logged an error (or that pythonfmu
 *     reported as fatal or, for doStep, as discard: our slaves never discard on purpose);
 *   - always delivers warnings and errors to the importer's logger (pythonfmu drops every message
 *     when logging is off) and OK messages only when debug logging is on;
 *   - refuses calls on a NULL instance (e.g. after a failed fmi2Instantiate) with fmi2Error, and
 *     arguments pythonfmu would crash on: NULL arrays, NULL strings, strings that are not UTF-8
 *     (pythonfmu builds a list with a NULL item from them), NULL or too small state buffers;
 *   - turns bytes the slave's state parser refused (fmus/common/fmu_state.py; the slave returns a
 *     refused-state object, never an exception) into fmi2Error from fmi2DeSerializeFMUstate;
 *   - after any call pythonfmu reports as fatal, treats the instance as dead: pythonfmu's exception
 *     handler has released the slave's Python objects without forgetting them, so the next call
 *     (or pythonfmu's own fmi2FreeInstance) would use freed memory. Every later call returns
 *     fmi2Error, and fmi2FreeInstance frees only this layer's part;
 *   - releases pythonfmu's interpreter state before pythonfmu's own unload hook would write into
 *     freed memory at process exit (release_at_exit below);
 *   - in fmi2Instantiate, refuses a GUID other than this build's, a resource location that is not
 *     a file URI of a folder holding this FMU's resources, and an instance name or location that
 *     is not UTF-8 (pythonfmu crashes on each), model exchange and missing callbacks;
 *   - in a host without Python (no Python C API in the process), loads the libpython this FMU
 *     was built with (RTLD_GLOBAL, before pythonfmu's library, which expects the host to provide
 *     it) and points the interpreter at the build's Python (home and site-packages), unless the
 *     environment names its own (PYTHONHOME, CATENARY_HIL_LIBPYTHON).
 * The build facts (GUID, slave module, libpython, Python home and paths) come from guard_config.h,
 * written by fmus/common/fmu_build.py. Call-order checks live in fmi.py, so they hold with or
 * without this layer.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "fmi2Functions.h"
#include "guard_config.h"
#include "native/file_uri.h"

#define INNER_LIB "pythonfmu-export.so"

typedef struct {
    void *handle;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} Inner;

typedef struct {
    fmi2Component inner;
    int failed;                   /* the slave logged an error during the current call */
    int dead;                     /* pythonfmu reported a fatal error: never call it again */
    char name[256];               /* instance name, for this layer's own messages */
    char resources[3 * 4096 + 8]; /* the resource location as file:///path (resources_ok decoded it to < 4096 bytes) */
    int debug;                    /* the importer asked for debug logging */
    fmi2CallbackFunctions outer;  /* the importer's callbacks */
    fmi2CallbackFunctions mine;   /* given to pythonfmu: our logger, environment = this struct */
} Guard;

static Inner R;
static char load_error[8192];
static void (*release_python_state)(void);  /* pythonfmu's finalizePythonInterpreter */
static int exit_hook_registered = 0;

/* pythonfmu's library never unloads (unique symbols make it NODELETE), so its unload hook
 * finalizePythonInterpreter() runs at process exit, after the exit handlers destroyed the
 * shared_ptr it resets: it writes into the freed control block (valgrind: invalid read in
 * finalizePythonInterpreter, block freed by __run_exit_handlers) and the importer aborts at exit
 * ("corrupted double-linked list") in some runs. This hook, registered after pythonfmu's statics,
 * runs first (when this library is unloaded, or at exit) and releases the state while it is
 * alive; pythonfmu's later call then finds it empty. Instances still alive keep their own
 * reference, and pythonfmu recreates the state at the next fmi2Instantiate. With a host that is
 * already a Python process, releasing it only joins an idle thread (pythonfmu PyState).
 * pythonfmu's handle is closed here and nowhere else: the first copy loaded in a process stays
 * mapped for good, a later copy (another FMU) is unmapped by dlclose, and its unload hook must
 * not be reached through a stale pointer. */
static void release_at_exit(void *unused) {
    (void)unused;
    if (release_python_state) release_python_state();
    release_python_state = NULL;
    if (R.handle) {  /* only now: a second copy of pythonfmu's library can really unload */
        dlclose(R.handle);
        R.handle = NULL;
    }
}

/* The exit hook is registered under this library's own handle and released when the library
 * unloads, as a C++ runtime does for its statics (crtstuff's __cxa_finalize(__dso_handle)); done
 * here by hand because not every toolchain links that glue into a C library (zig's does not, and
 * a hook left behind by an unloaded library would be called into unmapped memory at exit). */
extern int __cxa_atexit(void (*fn)(void *), void *arg, void *dso);
extern void __cxa_finalize(void *dso);
static char exit_hook_owner;
__attribute__((destructor)) static void on_unload(void) { __cxa_finalize(&exit_hook_owner); }

/* The Python C API in the process: already there (a Python host, or one linked with libpython),
 * else the build's libpython loaded with RTLD_GLOBAL, so pythonfmu's library (which leaves the
 * Python symbols to its host) finds it. In the second case the interpreter pythonfmu starts is
 * pointed at the build's Python: PYTHONHOME (when unset) and its site-packages added to
 * PYTHONPATH, read by Py_Initialize. 1, or 0 and a message saying what to install. */
static void *libpython;

/* PYTHONHOME (unless set) and PYTHONPATH (appended to) of the build's Python, for Py_Initialize */
static void point_at_build_python(void) {
    const char *old = getenv("PYTHONPATH");
    if (!getenv("PYTHONHOME")) setenv("PYTHONHOME", GUARD_PYTHONHOME, 1);
    if (old && *old) {
        size_t len = strlen(old) + sizeof(GUARD_PYTHONPATH) + 2;
        char *both = (char *)malloc(len);
        if (both) {
            snprintf(both, len, "%s:%s", old, GUARD_PYTHONPATH);
            setenv("PYTHONPATH", both, 1);
            free(both);
        }
    } else {
        setenv("PYTHONPATH", GUARD_PYTHONPATH, 1);
    }
}

static int load_python(void) {
    const char *want = getenv("CATENARY_HIL_LIBPYTHON");
    const char *tried[3];
    int n = 0, i;
    int (*is_initialized)(void);
    if (libpython) return 1;
    *(void **)(&is_initialized) = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_initialized) { /* the host has Python: use it, pointed at the build's if not started yet */
        if (!is_initialized()) point_at_build_python();
        return 1;
    }
    if (want && *want) tried[n++] = want;
    else {
        tried[n++] = GUARD_LIBPYTHON;
        tried[n++] = GUARD_LIBPYTHON_SONAME;
    }
    for (i = 0; i < n && !libpython; i++) libpython = dlopen(tried[i], RTLD_NOW | RTLD_GLOBAL);
    if (!libpython) {
        snprintf(load_error, sizeof load_error,
                 "fmi2_guard: this FMU runs its model in Python %s and the host has no Python in it; cannot load "
                 "%s (%s). Install Python %s with its shared library (%s; on Debian or Ubuntu the package "
                 "libpython%s) and the packages the FMU imports (numpy, scipy, numba), or set CATENARY_HIL_LIBPYTHON "
                 "to the libpython%s shared library, or use the FMU from a Python %s process",
                 GUARD_PYTHON_VERSION, tried[0], dlerror(), GUARD_PYTHON_VERSION, GUARD_LIBPYTHON_SONAME,
                 GUARD_PYTHON_VERSION, GUARD_PYTHON_VERSION, GUARD_PYTHON_VERSION);
        return 0;
    }
    *(void **)(&is_initialized) = dlsym(libpython, "Py_IsInitialized");
    if (!is_initialized) {
        snprintf(load_error, sizeof load_error, "fmi2_guard: %s is not a Python shared library (no Py_IsInitialized)",
                 tried[i - 1]);
        dlclose(libpython);
        libpython = NULL;
        return 0;
    }
    if (!is_initialized() && !(want && *want)) point_at_build_python();
    return 1;
}

static int load_inner(void) {
    Dl_info info;
    char path[4096];
    const char *slash;
    size_t dir;
    if (R.handle) return 1;
    if (!load_python()) return 0;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(load_error, sizeof load_error, "fmi2_guard: cannot locate its own library");
        return 0;
    }
    slash = strrchr(info.dli_fname, '/');
    dir = slash ? (size_t)(slash - info.dli_fname + 1) : 0;
    if (dir + strlen(INNER_LIB) + 1 > sizeof path) {
        snprintf(load_error, sizeof load_error, "fmi2_guard: path too long");
        return 0;
    }
    memcpy(path, info.dli_fname, dir);
    strcpy(path + dir, INNER_LIB);
    R.handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!R.handle) {
        snprintf(load_error, sizeof load_error, "fmi2_guard: cannot load %s: %s", path, dlerror());
        return 0;
    }
#define SYM(name) \
    if (!(*(void **)(&R.name) = dlsym(R.handle, "fmi2" #name))) { \
        snprintf(load_error, sizeof load_error, "fmi2_guard: %s has no fmi2" #name, path); \
        dlclose(R.handle); R.handle = NULL; return 0; }
    SYM(SetDebugLogging) SYM(Instantiate) SYM(FreeInstance) SYM(SetupExperiment)
    SYM(EnterInitializationMode) SYM(ExitInitializationMode) SYM(Terminate) SYM(Reset)
    SYM(GetReal) SYM(GetInteger) SYM(GetBoolean) SYM(GetString)
    SYM(SetReal) SYM(SetInteger) SYM(SetBoolean) SYM(SetString)
    SYM(GetFMUstate) SYM(SetFMUstate) SYM(FreeFMUstate) SYM(SerializedFMUstateSize)
    SYM(SerializeFMUstate) SYM(DeSerializeFMUstate) SYM(GetDirectionalDerivative)
    SYM(SetRealInputDerivatives) SYM(GetRealOutputDerivatives) SYM(DoStep) SYM(CancelStep)
    SYM(GetStatus) SYM(GetRealStatus) SYM(GetIntegerStatus) SYM(GetBooleanStatus) SYM(GetStringStatus)
#undef SYM
    *(void **)(&release_python_state) = dlsym(R.handle, "finalizePythonInterpreter");
    if (!exit_hook_registered && release_python_state) {
        __cxa_atexit(release_at_exit, NULL, &exit_hook_owner);
        exit_hook_registered = 1;
    }
    return 1;
}

/* REFUSED_STATE in fmus/common/fmi.py: what the slave serialises a refused state to */
static const char REFUSED_STATE[] = "CATHIL-REFUSED-STATE";  /* followed by a NUL, then the reason */
#define REFUSED_LEN (sizeof REFUSED_STATE)                    /* marker and its NUL */

static fmi2Status settle(Guard *g, fmi2Status s) {
    if (s == fmi2Fatal) g->dead = 1;
    return (g->failed || s == fmi2Fatal) ? fmi2Error : s;
}

/* a message of this layer, always delivered (status error) */
static void refuse(Guard *g, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (g->outer.logger)
        g->outer.logger(g->outer.componentEnvironment, g->name, fmi2Error, "logStatusError", "%s", buf);
}

/* strict UTF-8 (RFC 3629, as Python decodes it): offset of the first bad byte, or -1 */
static long utf8_error(const unsigned char *s) {
    const unsigned char *p = s;
    while (*p) {
        unsigned c = *p, n, cp, i;
        if (c < 0x80) { p++; continue; }
        if (c >= 0xC2 && c <= 0xDF) { n = 1; cp = c & 0x1F; }
        else if (c >= 0xE0 && c <= 0xEF) { n = 2; cp = c & 0x0F; }
        else if (c >= 0xF0 && c <= 0xF4) { n = 3; cp = c & 0x07; }
        else return (long)(p - s);
        for (i = 1; i <= n; i++) {
            if ((p[i] & 0xC0) != 0x80) return (long)(p - s);
            cp = (cp << 6) | (p[i] & 0x3F);
        }
        if ((n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
            return (long)(p - s);
        p += n + 1;
    }
    return -1;
}

static void guard_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...) {
    Guard *g = (Guard *)env;
    char buf[8192];
    if (!g) return;
    if (status >= fmi2Error) g->failed = 1;
    if (!g->outer.logger || (status == fmi2OK && !g->debug)) return;
    /* pythonfmu passes the Python text as the format with no arguments: take it literally (a '%'
     * in a message must not be read as a conversion) and hand it on as "%s" */
    snprintf(buf, sizeof buf, "%s", message ? message : "");
    if (strncmp(buf, "Fatal py exception encountered: ", 32) == 0) {
        /* "<call>\n<repr of the Python exception>": one line naming both */
        char *nl = strchr(buf, '\n');
        const char *why = "no reason given";
        if (nl) {
            *nl = '\0';
            if (nl[1]) why = nl + 1;
        }
        g->outer.logger(g->outer.componentEnvironment, name, fmi2Error, "logStatusError",
                        "Python call %s failed: %s; the instance is unusable now (only fmi2FreeInstance)",
                        buf + 32, why);
        return;
    }
    g->outer.logger(g->outer.componentEnvironment, name, status == fmi2Fatal ? fmi2Error : status, category, "%s", buf);
}

/* Is `resources` a file URI of a folder that holds this FMU's resources (its slavemodule.txt names
 * this build's slave module, whose script is beside it)? 1, or 0 and the reason in why. */
static int resources_ok(const char *resources, char *why, size_t whylen) {
    char dir[4096], path[4200], text[256];
    struct stat st;
    FILE *f;
    size_t n;
    if (!file_uri_to_path(resources, dir, sizeof dir)) {
        snprintf(why, whylen, "fmuResourceLocation \"%.300s\" is not a file URI of a local folder (file:///...)",
                 resources);
        return 0;
    }
    if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode)) {
        snprintf(why, whylen, "fmuResourceLocation \"%.300s\": %.300s is not an existing folder", resources, dir);
        return 0;
    }
    snprintf(path, sizeof path, "%s/slavemodule.txt", dir);
    f = fopen(path, "rb");
    n = f ? fread(text, 1, sizeof text - 1, f) : 0;
    if (f) fclose(f);
    text[n] = '\0';
    while (n > 0 && (text[n - 1] == '\n' || text[n - 1] == '\r' || text[n - 1] == ' ')) text[--n] = '\0';
    if (strcmp(text, GUARD_SLAVE_MODULE) != 0) {
        snprintf(why, whylen, "fmuResourceLocation \"%.300s\" does not hold this FMU's resources (%s names %s%.100s%s, "
                 "this FMU's slave module is %s)", resources, path, f ? "\"" : "", f ? text : "nothing: no such file",
                 f ? "\"" : "", GUARD_SLAVE_MODULE);
        return 0;
    }
    snprintf(path, sizeof path, "%s/%s.py", dir, GUARD_SLAVE_MODULE);
    if (stat(path, &st) != 0 || !S_ISREG(st.st_mode)) {
        snprintf(why, whylen, "fmuResourceLocation \"%.300s\" lacks this FMU's slave script %s", resources, path);
        return 0;
    }
    return 1;
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                                          fmi2String resources, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    Guard *g;
    char why[1024];
    if (!instanceName || !resources || !guid) {  /* pythonfmu builds C++ strings from them */
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "", fmi2Error,
                              "logStatusError", "fmi2Instantiate failed: %s is NULL",
                              !instanceName ? "instanceName" : !resources ? "fmuResourceLocation" : "fmuGUID");
        return NULL;
    }
    /* pythonfmu makes Python strings of them: text that is not UTF-8 would crash it */
    if (utf8_error((const unsigned char *)instanceName) >= 0 || utf8_error((const unsigned char *)resources) >= 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, "(not UTF-8)", fmi2Error, "logStatusError",
                              "fmi2Instantiate failed: %s is not UTF-8 text",
                              utf8_error((const unsigned char *)instanceName) >= 0 ? "instanceName" : "fmuResourceLocation");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate failed: fmuType %d; this FMU is for co-simulation only (fmi2CoSimulation)",
                              (int)fmuType);
        return NULL;
    }
    if (!functions || !functions->logger || !functions->allocateMemory || !functions->freeMemory) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate failed: the callback functions must include logger, allocateMemory and "
                              "freeMemory");
        return NULL;
    }
    if (strcmp(guid, GUARD_GUID) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate failed: fmuGUID %.200s is not this FMU's %s (the modelDescription.xml "
                              "and the binary come from different builds)", guid, GUARD_GUID);
        return NULL;
    }
    if (!resources_ok(resources, why, sizeof why)) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "fmi2Instantiate failed: %s", why);
        return NULL;
    }
    if (!load_inner()) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s", load_error);
        return NULL;
    }
    g = (Guard *)calloc(1, sizeof *g);
    if (!g) return NULL;
    if (functions) memcpy(&g->outer, functions, sizeof *functions);
    {
        fmi2CallbackFunctions mine = {guard_logger, g->outer.allocateMemory, g->outer.freeMemory,
                                      g->outer.stepFinished, (fmi2ComponentEnvironment)g};
        memcpy(&g->mine, &mine, sizeof mine);
    }
    g->debug = loggingOn ? 1 : 0;
    snprintf(g->name, sizeof g->name, "%s", instanceName ? instanceName : "");
    /* pythonfmu always logs to us; guard_logger filters by status and the importer's wish */
    /* pythonfmu reads only the file:///path form (file://localhost/path and file:/path crash it) */
    snprintf(g->resources, sizeof g->resources, "file://%s", file_uri_path_part(resources));
    g->inner = R.Instantiate(instanceName, fmuType, guid, g->resources, &g->mine, visible, fmi2True);
    if (!g->inner) {
        free(g);
        return NULL;
    }
    return (fmi2Component)g;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    Guard *g = (Guard *)c;
    if (!g) return;
    if (!g->dead) R.FreeInstance(g->inner);  /* a dead instance's Python objects are already released */
    free(g);
}

#define INNER(c) ((Guard *)(c))->inner
/* every forwarded call: refuse a NULL or dead instance, clear the failure flag, settle the status */
#define CHECK(c) \
    if (!(c) || !R.handle) return fmi2Error; \
    if (((Guard *)(c))->dead) { \
        refuse((Guard *)(c), "%s: the instance is unusable after an internal failure (see the earlier message); " \
               "only fmi2FreeInstance remains", __func__); \
        return fmi2Error; } \
    ((Guard *)(c))->failed = 0
/* an array argument pythonfmu reads n elements from */
#define ARRAY(p, n) \
    if ((n) > 0 && !(p)) { refuse((Guard *)c, "%s: %s is NULL with %zu elements", __func__, #p, (size_t)(n)); \
        return fmi2Error; }
#define SETTLE(call) settle((Guard *)c, (call))

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)n; (void)cats;  /* categories: the slave logs few messages; filter by status only */
    if (!c) return fmi2Error;
    ((Guard *)c)->debug = on ? 1 : 0;
    return fmi2OK; }
FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                           fmi2Boolean stopDef, fmi2Real t1) {
    CHECK(c); return SETTLE(R.SetupExperiment(INNER(c), tolDef, tol, t0, stopDef, t1)); }
FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK(c); return SETTLE(R.EnterInitializationMode(INNER(c))); }
FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK(c); return SETTLE(R.ExitInitializationMode(INNER(c))); }
FMI2_Export fmi2Status fmi2Terminate(fmi2Component c) { CHECK(c); return SETTLE(R.Terminate(INNER(c))); }
FMI2_Export fmi2Status fmi2Reset(fmi2Component c) { CHECK(c); return SETTLE(R.Reset(INNER(c))); }

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.GetReal(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.GetInteger(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.GetBoolean(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.GetString(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.SetReal(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.SetInteger(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    CHECK(c); ARRAY(vr, n) ARRAY(v, n) return SETTLE(R.SetBoolean(INNER(c), vr, n, v)); }
FMI2_Export fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    size_t i;
    CHECK(c); ARRAY(vr, n) ARRAY(v, n)
    for (i = 0; i < n; i++) {
        long bad;
        if (!v[i]) {
            refuse((Guard *)c, "fmi2SetString failed: the value for valueReference %u is NULL", vr[i]);
            return fmi2Error;
        }
        if ((bad = utf8_error((const unsigned char *)v[i])) >= 0) {
            refuse((Guard *)c, "fmi2SetString failed: the value for valueReference %u is not UTF-8 text "
                   "(byte 0x%02x at offset %ld)", vr[i], (unsigned)(unsigned char)v[i][bad], bad);
            return fmi2Error;
        }
    }
    return SETTLE(R.SetString(INNER(c), vr, n, v)); }

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    CHECK(c); ARRAY(s, 1) return SETTLE(R.GetFMUstate(INNER(c), s)); }
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    CHECK(c); ARRAY(s, 1) return SETTLE(R.SetFMUstate(INNER(c), s)); }
FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    fmi2Status st;
    CHECK(c);
    if (!s || !*s) return fmi2OK;  /* nothing to free */
    st = SETTLE(R.FreeFMUstate(INNER(c), s));
    *s = NULL;
    return st; }
FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    CHECK(c); ARRAY(s, 1) ARRAY(size, 1) return SETTLE(R.SerializedFMUstateSize(INNER(c), s, size)); }
FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size) {
    size_t need = 0;
    fmi2Status st;
    CHECK(c); ARRAY(s, 1) ARRAY(b, size)
    /* pythonfmu copies `size` bytes whatever the state's length: check the buffer first */
    st = SETTLE(R.SerializedFMUstateSize(INNER(c), s, &need));
    if (st > fmi2Warning) return st;
    if (size < need) {
        refuse((Guard *)c, "fmi2SerializeFMUstate failed: the buffer holds %zu bytes, the state needs %zu", size, need);
        return fmi2Error;
    }
    return SETTLE(R.SerializeFMUstate(INNER(c), s, b, need)); }
FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *s) {
    fmi2Status st;
    size_t n = 0;
    char head[1024];
    CHECK(c); ARRAY(b, size) ARRAY(s, 1)
    *s = NULL;
    st = SETTLE(R.DeSerializeFMUstate(INNER(c), b, size, s));
    if (st > fmi2Warning || !*s) return st > fmi2Warning ? st : fmi2Error;
    /* the slave's parser never raises: a refused state serialises to REFUSED_STATE + reason */
    st = R.SerializedFMUstateSize(INNER(c), *s, &n);
    if (st == fmi2Fatal) return settle((Guard *)c, st);
    if (st <= fmi2Warning && n >= REFUSED_LEN) {
        size_t m = n < sizeof head - 1 ? n : sizeof head - 1;
        st = R.SerializeFMUstate(INNER(c), *s, (fmi2Byte *)head, m);
        if (st == fmi2Fatal) return settle((Guard *)c, st);
        head[m] = '\0';
        if (st > fmi2Warning || memcmp(head, REFUSED_STATE, REFUSED_LEN) != 0) return fmi2OK;
        refuse((Guard *)c, "fmi2DeSerializeFMUstate failed: %s", head + REFUSED_LEN);
        R.FreeFMUstate(INNER(c), s);
        *s = NULL;
        return fmi2Error;
    }
    return st > fmi2Warning ? fmi2Error : fmi2OK; }

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                    const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                                    fmi2Real dz[]) {
    CHECK(c); return SETTLE(R.GetDirectionalDerivative(INNER(c), u, nu, z, nz, dv, dz)); }
FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[], const fmi2Real v[]) {
    CHECK(c); return SETTLE(R.SetRealInputDerivatives(INNER(c), vr, n, order, v)); }
FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[], fmi2Real v[]) {
    CHECK(c); return SETTLE(R.GetRealOutputDerivatives(INNER(c), vr, n, order, v)); }
FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    fmi2Status s;
    CHECK(c);
    s = SETTLE(R.DoStep(INNER(c), t, h, noSetPrior));
    return s == fmi2Discard ? fmi2Error : s; }
FMI2_Export fmi2Status fmi2CancelStep(fmi2Component c) { CHECK(c); return SETTLE(R.CancelStep(INNER(c))); }
FMI2_Export fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    CHECK(c); return SETTLE(R.GetStatus(INNER(c), k, v)); }
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    CHECK(c); return SETTLE(R.GetRealStatus(INNER(c), k, v)); }
FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    CHECK(c); return SETTLE(R.GetIntegerStatus(INNER(c), k, v)); }
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    CHECK(c); return SETTLE(R.GetBooleanStatus(INNER(c), k, v)); }
FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    CHECK(c); return SETTLE(R.GetStringStatus(INNER(c), k, v)); }
