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

#define IMPORTER_NO_INTERPOSE
#include "fmi2_host.h"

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

#define SYM(var, name)                                                  \
    if (!(*(void **)&var = dlsym(lib, name))) {                         \
        fprintf(stderr, "the binary lacks %s\n", name);                 \
        return 1;                                                       \
    }

int main(int argc, char **argv) {
    char path[4096], guid[128], uri[4200];
    char *md;
    void *lib;
    double stop, h;
    long k, n_total;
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
    read_outputs(md);
    lib = open_binary(argv[1], md);
    if (!lib) return 1;
    SYM(inst, "fmi2Instantiate") SYM(freei, "fmi2FreeInstance") SYM(setup, "fmi2SetupExperiment")
    SYM(enter, "fmi2EnterInitializationMode") SYM(exitm, "fmi2ExitInitializationMode") SYM(dostep, "fmi2DoStep")
    SYM(getr, "fmi2GetReal") SYM(geti, "fmi2GetInteger") SYM(getb, "fmi2GetBoolean") SYM(term, "fmi2Terminate")
    snprintf(uri, sizeof(uri), "file://%s/resources", argv[1]);
    c = inst("plain_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2Instantiate returned NULL\n");
        return 3;
    }
    print_header();
    n_total = (long)(stop / h + 0.5);
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    CHECK(enter(c));
    CHECK(exitm(c));
    for (k = 0; k <= n_total; k++) {
        const double t = (double)k * h;
        if (print_row(c, t, getr, geti, getb)) return 2;
        if (k == n_total) break;
        CHECK(dostep(c, t, h, fmi2True));
    }
    CHECK(term(c));
    freei(c);
    free(md);
    return 0;
}
