/* What the C hosts (importer.c and plain_host.c: FMI 2.0, through fmi2_host.h; importer3.c: FMI 3.0)
 * share: the interposed allocation and file functions that count calls while a step runs, and the
 * small helpers that read modelDescription.xml and the step times. Included once, by each host. */
#ifndef IMPORTER_COMMON_H
#define IMPORTER_COMMON_H

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- interposed allocation and file functions (glibc) --------------------------------
 * (-DIMPORTER_NO_INTERPOSE leaves them to the C library, e.g. under a sanitizer) */
static volatile int counting = 0;
static volatile long n_calls = 0;
#ifndef IMPORTER_NO_INTERPOSE
extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
void *malloc(size_t n) {
    if (counting) n_calls++;
    return __libc_malloc(n);
}
void *calloc(size_t a, size_t b) {
    if (counting) n_calls++;
    return __libc_calloc(a, b);
}
void *realloc(void *p, size_t n) {
    if (counting) n_calls++;
    return __libc_realloc(p, n);
}
static FILE *(*real_fopen)(const char *, const char *) = NULL;
FILE *fopen(const char *path, const char *mode) {
    if (counting) n_calls++;
    if (!real_fopen) real_fopen = (FILE * (*)(const char *, const char *)) dlsym(RTLD_NEXT, "fopen");
    return real_fopen(path, mode);
}
#endif

static int cmp_double(const void *a, const void *b) {
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    long n;
    char *buf;
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    n = ftell(f);
    fseek(f, 0, SEEK_SET);
    buf = malloc((size_t)n + 1);
    if (fread(buf, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        free(buf);
        return NULL;
    }
    buf[n] = '\0';
    fclose(f);
    return buf;
}

static int attr(const char *start, const char *end, const char *key, char *out, size_t outlen) {
    char pat[64];
    const char *p, *q;
    snprintf(pat, sizeof(pat), " %s=\"", key);
    p = strstr(start, pat);
    if (!p || p > end) return -1;
    p += strlen(pat);
    q = strchr(p, '"');
    if (!q || (size_t)(q - p) >= outlen) return -1;
    memcpy(out, p, (size_t)(q - p));
    out[q - p] = '\0';
    return 0;
}

#endif
