/* What the two FMI 2.0 C hosts (importer.c, plain_host.c) share, after importer_common.h: the
 * output table read from modelDescription.xml, the FMU's linux64 binary opened with dlopen, the outputs
 * read into a row of doubles and printed as one CSV row (%.17g; Integer and Boolean as %d) and the
 * status check. Included once, by each host. */
#ifndef FMI2_HOST_H
#define FMI2_HOST_H

#include "fmi2Functions.h"
#include "importer_common.h"

/* a call whose status is above fmi2Warning ends the calling function with 2 */
#define CHECK(call)                                                    \
    do {                                                               \
        fmi2Status s_ = (call);                                        \
        if (s_ > fmi2Warning) {                                        \
            fprintf(stderr, "%s failed with status %d\n", #call, s_);  \
            return 2;                                                  \
        }                                                              \
    } while (0)

#define MAXV 256
static char names[MAXV][64];
static fmi2ValueReference vrs[MAXV];
static char kinds[MAXV]; /* 'R', 'I', 'B' */
static int nvars = 0;

/* The output variables of model description md into names, vrs, kinds (at most MAXV). */
static void read_outputs(const char *md) {
    const char *p;
    char buf[64];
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
}

/* dlopen the linux64 binary of the unzipped FMU in dir whose model description is md; NULL and a
 * message on stderr when it cannot. */
static void *open_binary(const char *dir, const char *md) {
    char ident[128], path[4096];
    void *lib;
    if (attr(md, md + strlen(md), "modelIdentifier", ident, sizeof(ident))) {
        fprintf(stderr, "no modelIdentifier in %s/modelDescription.xml\n", dir);
        return NULL;
    }
    snprintf(path, sizeof(path), "%s/binaries/linux64/%s.so", dir, ident);
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) fprintf(stderr, "dlopen failed: %s\n", dlerror());
    return lib;
}

/* The CSV header: time and the output names. */
static void print_header(void) {
    int i;
    printf("time");
    for (i = 0; i < nvars; i++) printf(",%s", names[i]);
    printf("\n");
}

/* Every output of c into row[nvars] (Integer and Boolean as their value in a double, exactly); 0, or 2
 * when a get fails. */
static int get_row(fmi2Component c, double *row, fmi2GetRealTYPE *getr, fmi2GetIntegerTYPE *geti,
                   fmi2GetBooleanTYPE *getb) {
    int i;
    for (i = 0; i < nvars; i++) {
        if (kinds[i] == 'I') {
            fmi2Integer v;
            CHECK(geti(c, &vrs[i], 1, &v));
            row[i] = (double)v;
        } else if (kinds[i] == 'B') {
            fmi2Boolean v;
            CHECK(getb(c, &vrs[i], 1, &v));
            row[i] = v ? 1.0 : 0.0;
        } else {
            CHECK(getr(c, &vrs[i], 1, &row[i]));
        }
    }
    return 0;
}

/* One CSV line: t and the outputs in row (get_row's). */
static void print_values(double t, const double *row) {
    int i;
    printf("%.17g", t);
    for (i = 0; i < nvars; i++) {
        if (kinds[i] == 'R')
            printf(",%.17g", row[i]);
        else
            printf(",%d", (int)row[i]);
    }
    printf("\n");
}

/* One CSV row: t and every output of c; 0, or 2 when a get fails. */
static inline int print_row(fmi2Component c, double t, fmi2GetRealTYPE *getr, fmi2GetIntegerTYPE *geti,
                     fmi2GetBooleanTYPE *getb) {
    double row[MAXV];
    if (get_row(c, row, getr, geti, getb)) return 2;
    print_values(t, row);
    return 0;
}

#endif
