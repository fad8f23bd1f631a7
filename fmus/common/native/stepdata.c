/* Reader of the step data (little-endian, the format and version of stepdata.py). */
#include "stepdata.h"

#include <stdio.h>
#include <string.h>

#define HEADER_SIZE CFG_SD_HEADER_SIZE
#define ENTRY_SIZE CFG_SD_ENTRY_SIZE

static uint32_t rd_u32(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t rd_u64(const unsigned char *p) { return (uint64_t)rd_u32(p) | ((uint64_t)rd_u32(p + 4) << 32); }

static int host_is_little_endian(void) {
    const uint16_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

uint64_t CFG_PREFIX(sd_fnv1a)(uint64_t h, const void *data, size_t n) {
    const unsigned char *p = (const unsigned char *)data;
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ull;
    }
    return h;
}

int CFG_PREFIX(sd_index)(StepData *sd, const void *blob, size_t size, const char *where, char *err, size_t errlen) {
    const unsigned char *p = (const unsigned char *)blob;
    uint32_t version, n, i;
    uint64_t total;

    memset(sd, 0, sizeof(*sd));
    if (!host_is_little_endian()) {
        snprintf(err, errlen, "%s: this host is big-endian; the step data are little-endian", where);
        return -1;
    }
    if (size < HEADER_SIZE || ((uintptr_t)blob) % 8 != 0) {
        snprintf(err, errlen, "%s: %lu bytes, shorter than the %u-byte header (or not 8-byte aligned)", where,
                 (unsigned long)size, HEADER_SIZE);
        return -1;
    }
    if (memcmp(p, CFG_SD_MAGIC, 8) != 0) {
        snprintf(err, errlen, "%s: not catenary-hil step data (bad magic)", where);
        return -1;
    }
    version = rd_u32(p + 8);
    n = rd_u32(p + 12);
    total = rd_u64(p + 16);
    if (version != SD_FORMAT_VERSION) {
        snprintf(err, errlen, "%s: format version %u, this FMU reads only version %u", where, (unsigned)version,
                 (unsigned)SD_FORMAT_VERSION);
        return -1;
    }
    if (total != (uint64_t)size) {
        snprintf(err, errlen, "%s: header says %llu bytes, there are %lu", where, (unsigned long long)total,
                 (unsigned long)size);
        return -1;
    }
    if (n > SD_MAX_ARRAYS || HEADER_SIZE + (uint64_t)n * ENTRY_SIZE > total) {
        snprintf(err, errlen, "%s: %u arrays, at most %d fit (those of this build's own step data)", where, (unsigned)n, SD_MAX_ARRAYS);
        return -1;
    }
    for (i = 0; i < n; i++) {
        const unsigned char *e = p + HEADER_SIZE + (size_t)i * ENTRY_SIZE;
        SdArray *a = &sd->arrays[i];
        uint64_t off, nb, count = 1;
        int d;
        size_t item;
        memcpy(a->name, e, SD_NAME_BYTES);
        a->name[SD_NAME_BYTES - 1] = '\0';
        a->dtype = (char)e[48];
        a->ndim = (int)e[49];
        item = a->dtype == 'u' ? 1u : 8u;
        if ((a->dtype != 'f' && a->dtype != 'i' && a->dtype != 'u') || a->ndim > SD_MAX_NDIM) {
            snprintf(err, errlen, "%s: array %d has a corrupt entry (dtype or ndim)", where, (int)i);
            return -1;
        }
        for (d = 0; d < SD_MAX_NDIM; d++) {
            a->shape[d] = (int64_t)rd_u64(e + 56 + 8 * d);
            if (d < a->ndim) {
                if (a->shape[d] < 0 || a->shape[d] > (int64_t)total) {
                    snprintf(err, errlen, "%s: array %s has an extent out of range", where, a->name);
                    return -1;
                }
                count *= (uint64_t)a->shape[d];
            }
        }
        off = rd_u64(e + 88);
        nb = rd_u64(e + 96);
        if (off % 8 != 0 || off > total || nb > total - off || count > total || nb != count * item) {
            snprintf(err, errlen, "%s: array %s has a corrupt data block", where, a->name);
            return -1;
        }
        a->data = p + off;
        a->nbytes = (size_t)nb;
    }
    sd->blob = p;
    sd->size = size;
    sd->n = (int)n;
    sd->hash = CFG_PREFIX(sd_fnv1a)(SD_FNV_BASIS, p, size);
    return 0;
}

#if !CFG_EMBEDDED
int CFG_PREFIX(sd_load)(StepData *sd, const char *path, SdAlloc alloc, void *env, void **blob, char *err,
                        size_t errlen) {
    FILE *f;
    long len;
    *blob = NULL;
    f = fopen(path, "rb");
    if (!f) {
        snprintf(err, errlen, "cannot open the step data %s", path);
        return -1;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (len = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        snprintf(err, errlen, "%s: cannot determine the file size", path);
        return -1;
    }
    if ((size_t)len < HEADER_SIZE) {
        fclose(f);
        snprintf(err, errlen, "%s: %ld bytes, shorter than the %u-byte header", path, len, HEADER_SIZE);
        return -1;
    }
    *blob = alloc((size_t)len, env);
    if (!*blob) {
        fclose(f);
        snprintf(err, errlen, "%s: out of memory for %ld bytes", path, len);
        return -1;
    }
    if (fread(*blob, 1, (size_t)len, f) != (size_t)len) {
        fclose(f);
        snprintf(err, errlen, "%s: short read", path);
        return -1;
    }
    fclose(f);
    return CFG_PREFIX(sd_index)(sd, *blob, (size_t)len, path, err, errlen);
}
#endif

const SdArray *CFG_PREFIX(sd_get)(const StepData *sd, const char *name, char dtype, int ndim, const int64_t *want,
                                  char *err, size_t errlen) {
    int i, d;
    for (i = 0; i < sd->n; i++) {
        const SdArray *a = &sd->arrays[i];
        if (strcmp(a->name, name) != 0) continue;
        if (a->dtype != dtype || a->ndim != ndim) {
            snprintf(err, errlen, "step data %s: dtype %c with %d dimensions, expected %c with %d", name, a->dtype,
                     a->ndim, dtype, ndim);
            return NULL;
        }
        for (d = 0; d < ndim; d++) {
            if (want && want[d] >= 0 && a->shape[d] != want[d]) {
                snprintf(err, errlen, "step data %s: extent %lld in dimension %d, expected %lld", name,
                         (long long)a->shape[d], d, (long long)want[d]);
                return NULL;
            }
        }
        return a;
    }
    snprintf(err, errlen, "step data %s is missing", name);
    return NULL;
}

const void *CFG_PREFIX(sd_data)(const StepData *sd, const char *name, char dtype, int ndim, int64_t n0, int64_t n1,
                                char *err, size_t errlen) {
    int64_t want[2];
    const SdArray *a;
    want[0] = n0;
    want[1] = n1;
    a = CFG_PREFIX(sd_get)(sd, name, dtype, ndim, want, err, errlen);
    return a ? a->data : NULL;
}

int CFG_PREFIX(sd_real)(const StepData *sd, const char *name, double *out, char *err, size_t errlen) {
    const SdArray *a = CFG_PREFIX(sd_get)(sd, name, 'f', 0, NULL, err, errlen);
    if (!a) return -1;
    memcpy(out, a->data, sizeof(double));
    return 0;
}

int CFG_PREFIX(sd_count)(const StepData *sd, const char *name, long lo, long hi, int *out, char *err, size_t errlen) {
    long long v;
    const SdArray *a = CFG_PREFIX(sd_get)(sd, name, 'i', 0, NULL, err, errlen);
    if (!a) return -1;
    memcpy(&v, a->data, sizeof(v));
    if (v < lo || v > hi) {
        snprintf(err, errlen, "step data %s = %lld is outside %ld..%ld", name, v, lo, hi);
        return -1;
    }
    *out = (int)v;
    return 0;
}

const char *CFG_PREFIX(sd_text)(const StepData *sd, const char *name, char *err, size_t errlen) {
    const SdArray *a = CFG_PREFIX(sd_get)(sd, name, 'u', 1, NULL, err, errlen);
    if (!a) return NULL;
    if (a->nbytes == 0 || ((const char *)a->data)[a->nbytes - 1] != '\0') {
        snprintf(err, errlen, "step data %s is not a NUL-terminated text", name);
        return NULL;
    }
    return (const char *)a->data;
}
