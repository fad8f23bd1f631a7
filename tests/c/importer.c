/* A minimal FMI 2.0 co-simulation importer, no Python: loads an unzipped FMU's linux64 binary
 * with dlopen, runs the experiment, prints the outputs as CSV (%.17g) on stdout.
 *
 *   importer UNZIPDIR STOP_TIME COMM_STEP [FIRST_STEP_REPEATS]
 *
 * Variables come from modelDescription.xml (the outputs, fmi2_host.h). On stderr it reports
 * the number of malloc/calloc/realloc/fopen calls made while fmi2DoStep ran (real-time check:
 * this executable interposes those functions, counting them when `counting` is set) and the
 * wall time of one fmi2DoStep in microseconds: mean, median, 99th percentile and largest.
 * With FIRST_STEP_REPEATS = R > 0 it then times the first step R times from the state after
 * initialisation (fmi2GetFMUstate / fmi2SetFMUstate) and reports the median: a benchmark
 * builds the FMU so that this step is a shift forward, to time that step without OS noise. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2_host.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s] %s %d: %s\n", category, name, (int)status, message);
}

int main(int argc, char **argv) {
    char path[4096], guid[128], uri[4200];
    char *md;
    void *lib;
    double stop, h, t;
    int repeat = 0, i;
    long calls_in_steps = 0, nsteps = 0;
    double elapsed = 0.0, *times;
    long n_total;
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
    fmi2ResetTYPE *reset;
    fmi2GetFMUstateTYPE *getst;
    fmi2SetFMUstateTYPE *setst;
    fmi2FreeFMUstateTYPE *freest;
    fmi2Component c;

    if (argc < 4) {
        fprintf(stderr, "usage: %s UNZIPDIR STOP_TIME COMM_STEP [REPEAT]\n", argv[0]);
        return 1;
    }
    stop = atof(argv[2]);
    h = atof(argv[3]);
    if (argc > 4) repeat = atoi(argv[4]);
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
    *(void **)&inst = dlsym(lib, "fmi2Instantiate");
    *(void **)&freei = dlsym(lib, "fmi2FreeInstance");
    *(void **)&setup = dlsym(lib, "fmi2SetupExperiment");
    *(void **)&enter = dlsym(lib, "fmi2EnterInitializationMode");
    *(void **)&exitm = dlsym(lib, "fmi2ExitInitializationMode");
    *(void **)&dostep = dlsym(lib, "fmi2DoStep");
    *(void **)&getr = dlsym(lib, "fmi2GetReal");
    *(void **)&geti = dlsym(lib, "fmi2GetInteger");
    *(void **)&getb = dlsym(lib, "fmi2GetBoolean");
    *(void **)&term = dlsym(lib, "fmi2Terminate");
    *(void **)&reset = dlsym(lib, "fmi2Reset");
    *(void **)&getst = dlsym(lib, "fmi2GetFMUstate");
    *(void **)&setst = dlsym(lib, "fmi2SetFMUstate");
    *(void **)&freest = dlsym(lib, "fmi2FreeFMUstate");
    if (!inst || !freei || !setup || !enter || !exitm || !dostep || !getr || !geti || !getb || !term || !reset ||
        !getst || !setst || !freest) {
        fprintf(stderr, "the binary lacks FMI 2.0 functions\n");
        return 1;
    }
    snprintf(uri, sizeof(uri), "file://%s/resources", argv[1]);
    counting = 1; /* the control: instantiation must allocate (and open the resource) */
    c = inst("importer", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2False);
    counting = 0;
    fprintf(stderr, "calls during fmi2Instantiate: %ld\n", n_calls);
    n_calls = 0;
    if (!c) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 2;
    }
    print_header();
    n_total = (long)(stop / h + 0.5);
    times = malloc(sizeof(double) * (size_t)(n_total + 1 + repeat));
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    CHECK(enter(c));
    CHECK(exitm(c));
    {
        long k;
        for (k = 0; k <= n_total; k++) {
            struct timespec a, b;
            t = k * h;
            if (print_row(c, t, getr, geti, getb)) return 2;
            if (k == n_total) break;
            clock_gettime(CLOCK_MONOTONIC, &a);
            counting = 1;
            CHECK(dostep(c, t, h, fmi2True));
            counting = 0;
            clock_gettime(CLOCK_MONOTONIC, &b);
            times[nsteps] = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
            elapsed += times[nsteps];
            nsteps++;
        }
    }
    CHECK(term(c));
    calls_in_steps = n_calls;
    fprintf(stderr, "calls during fmi2DoStep: %ld\n", calls_in_steps);
    fprintf(stderr, "us per fmi2DoStep: %.4f over %ld steps\n", 1e6 * elapsed / (double)nsteps, nsteps);
    qsort(times, (size_t)nsteps, sizeof(double), cmp_double);
    fprintf(stderr, "median us per fmi2DoStep: %.4f\n", 1e6 * times[nsteps / 2]);
    fprintf(stderr, "p99 us per fmi2DoStep: %.4f\n", 1e6 * times[(nsteps * 99) / 100]);
    fprintf(stderr, "max us per fmi2DoStep: %.4f\n", 1e6 * times[nsteps - 1]);
    if (repeat > 0) {
        fmi2FMUstate st = NULL;
        CHECK(reset(c));
        CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        CHECK(enter(c));
        CHECK(exitm(c));
        CHECK(getst(c, &st));
        for (i = 0; i < repeat; i++) {
            struct timespec a, b;
            CHECK(setst(c, st));
            clock_gettime(CLOCK_MONOTONIC, &a);
            CHECK(dostep(c, 0.0, h, fmi2True));
            clock_gettime(CLOCK_MONOTONIC, &b);
            times[i] = (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
        }
        qsort(times, (size_t)repeat, sizeof(double), cmp_double);
        fprintf(stderr, "first step median us: %.4f\n", 1e6 * times[repeat / 2]);
        CHECK(freest(c, &st));
        CHECK(term(c));
    }
    free(times);
    freei(c);
    dlclose(lib);
    free(md);
    return 0;
}
