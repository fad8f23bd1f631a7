/* A plain FMI 2.0 co-simulation host in C, not linked with libpython (a tool such as the standalone
 * Ecos binary): loads an unzipped FMU's linux64 binary with dlopen, runs the experiment and prints
 * every output (Real, Integer, Boolean) as CSV (%.17g) on stdout; the FMU's log goes to stderr,
 * formatted. Exit status 0, or 2 when an FMI call fails (3 when fmi2Instantiate returns NULL).
 *
 *   plain_host UNZIPDIR STOP_TIME COMM_STEP */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define IMPORTER_NO_INTERPOSE
#include "importer_common.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char buf[8192];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message, ap);
    va_end(ap);
    fprintf(stderr, "[%s] %s %d: %s\n", category, name, (int)status, buf);
}

#define MAXV 256
static char names[MAXV][64];
static fmi2ValueReference vrs[MAXV];
static char kinds[MAXV]; /* 'R', 'I', 'B' */
static int nvars = 0;

#define CHECK(call)                                                    \
    do {                                                               \
        fmi2Status s_ = (call);                                        \
        if (s_ > fmi2Warning) {                                        \
            fprintf(stderr, "%s failed with status %d\n", #call, s_);  \
            return 2;                                                  \
        }                                                              \
    } while (0)

#define SYM(var, name)                                                  \
    if (!(*(void **)&var = dlsym(lib, name))) {                         \
        fprintf(stderr, "the binary lacks %s\n", name);                 \
        return 1;                                                       \
    }

int main(int argc, char **argv) {
    char path[4096], guid[128], uri[4200], buf[64], ident[128];
    char *md, *p;
    void *lib;
    double stop, h;
    long k, n_total;
    int i;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2InstantiateTYPE *inst;
    fmi2FreeInstanceTYPE *freei;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exitm;
    fmi2DoStepTYPE *dostep;
    fmi2GetRealTYPE *getr;
    fmi2GetIntegerTYPE *geti;
    fmi2GetBooleanTYPE *getb;
    fmi2TerminateTYPE *term;
    fmi2Component c;

    if (argc < 4) {
        fprintf(stderr, "usage: %s UNZIPDIR STOP_TIME COMM_STEP\n", argv[0]);
        return 1;
    }
    stop = atof(argv[2]);
    h = atof(argv[3]);
    snprintf(path, sizeof(path), "%s/modelDescription.xml", argv[1]);
    md = read_file(path);
    if (!md) {
        fprintf(stderr, "cannot read %s\n", path);
        return 1;
    }
    if (attr(md, md + strlen(md), "guid", guid, sizeof(guid))) return 1;
    for (p = strstr(md, "<ScalarVariable"); p && nvars < MAXV; p = strstr(p + 1, "<ScalarVariable")) {
        const char *end = strstr(p, "</ScalarVariable>");
        char caus[32];
        if (!end || attr(p, end, "causality", caus, sizeof(caus)) || strcmp(caus, "output")) continue;
        attr(p, end, "name", names[nvars], sizeof(names[nvars]));
        attr(p, end, "valueReference", buf, sizeof(buf));
        vrs[nvars] = (fmi2ValueReference)strtoul(buf, NULL, 10);
        kinds[nvars] = (strstr(p, "<Integer") && strstr(p, "<Integer") < end)   ? 'I'
                       : (strstr(p, "<Boolean") && strstr(p, "<Boolean") < end) ? 'B'
                                                                                : 'R';
        nvars++;
    }
    if (attr(md, md + strlen(md), "modelIdentifier", ident, sizeof(ident))) return 1;
    snprintf(path, sizeof(path), "%s/binaries/linux64/%s.so", argv[1], ident);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen failed: %s\n", dlerror());
        return 1;
    }
    SYM(inst, "fmi2Instantiate") SYM(freei, "fmi2FreeInstance") SYM(setup, "fmi2SetupExperiment")
    SYM(enter, "fmi2EnterInitializationMode") SYM(exitm, "fmi2ExitInitializationMode") SYM(dostep, "fmi2DoStep")
    SYM(getr, "fmi2GetReal") SYM(geti, "fmi2GetInteger") SYM(getb, "fmi2GetBoolean") SYM(term, "fmi2Terminate")
    snprintf(uri, sizeof(uri), "file://%s/resources", argv[1]);
    c = inst("plain_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 3;
    }
    printf("time");
    for (i = 0; i < nvars; i++) printf(",%s", names[i]);
    printf("\n");
    n_total = (long)(stop / h + 0.5);
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    CHECK(enter(c));
    CHECK(exitm(c));
    for (k = 0; k <= n_total; k++) {
        const double t = (double)k * h;
        printf("%.17g", t);
        for (i = 0; i < nvars; i++) {
            if (kinds[i] == 'I') {
                fmi2Integer v;
                CHECK(geti(c, &vrs[i], 1, &v));
                printf(",%d", (int)v);
            } else if (kinds[i] == 'B') {
                fmi2Boolean v;
                CHECK(getb(c, &vrs[i], 1, &v));
                printf(",%d", v ? 1 : 0);
            } else {
                fmi2Real v;
                CHECK(getr(c, &vrs[i], 1, &v));
                printf(",%.17g", v);
            }
        }
        printf("\n");
        if (k == n_total) break;
        CHECK(dostep(c, t, h, fmi2True));
    }
    CHECK(term(c));
    freei(c);
    free(md);
    return 0;
}
