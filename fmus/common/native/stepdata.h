/* Reader of the versioned step data of a native FMU (format in fmus/common/native/stepdata.py):
 * the arrays Python computed for the model (matrices, limits, start values), read once in
 * fmi2Instantiate from resources/ or, in an embedded build, indexed in place from a constant
 * array compiled into the sources (no file, no allocation). */
#ifndef CATHIL_STEPDATA_H
#define CATHIL_STEPDATA_H

#include <stddef.h>
#include <stdint.h>

#include "config.h"

/* the format's constants, from stepdata.py through config.h (stepdata.c_constants) */
#define SD_FORMAT_VERSION CFG_SD_FORMAT_VERSION
#define SD_MAX_ARRAYS CFG_SD_MAX_ARRAYS /* the builder refuses more */
#define SD_MAX_NDIM CFG_SD_MAX_NDIM
#define SD_NAME_BYTES CFG_SD_NAME_BYTES

typedef struct {
    char name[SD_NAME_BYTES];
    char dtype; /* 'f' float64, 'i' int64, 'u' uint8 */
    int ndim;
    int64_t shape[SD_MAX_NDIM];
    const void *data;
    size_t nbytes;
} SdArray;

typedef struct {
    const unsigned char *blob; /* the whole step data, 8-byte aligned */
    size_t size;
    uint64_t hash; /* FNV-1a of the blob: a saved FMU state restores only into the same step data */
    int n;
    SdArray arrays[SD_MAX_ARRAYS];
} StepData;

typedef void *(*SdAlloc)(size_t n, void *env);

/* Index a blob in memory (it must outlive sd). 0, or -1 and a message in err naming the rule. */
int CFG_PREFIX(sd_index)(StepData *sd, const void *blob, size_t size, const char *where, char *err, size_t errlen);

#if !CFG_EMBEDDED
/* Read the file at path into memory from alloc(bytes, env) (8-byte aligned), then index it;
 * *blob receives the allocation (the caller frees it, also on failure). 0, or -1 and err. */
int CFG_PREFIX(sd_load)(StepData *sd, const char *path, SdAlloc alloc, void *env, void **blob, char *err,
                        size_t errlen);
#endif

/* The array called name with this dtype and ndim, its shape checked against want (a -1 entry
 * accepts any extent); NULL and a message in err otherwise. */
const SdArray *CFG_PREFIX(sd_get)(const StepData *sd, const char *name, char dtype, int ndim, const int64_t *want,
                                  char *err, size_t errlen);
/* Scalars and NUL-terminated text: 0, or -1 and err. */
/* the data of array `name` of dtype ('f' double, 'i' int64) and shape (n0) or (n0, n1) by ndim 1 or 2 */
const void *CFG_PREFIX(sd_data)(const StepData *sd, const char *name, char dtype, int ndim, int64_t n0, int64_t n1,
                                char *err, size_t errlen);
int CFG_PREFIX(sd_real)(const StepData *sd, const char *name, double *out, char *err, size_t errlen);
int CFG_PREFIX(sd_count)(const StepData *sd, const char *name, long lo, long hi, int *out, char *err, size_t errlen);
const char *CFG_PREFIX(sd_text)(const StepData *sd, const char *name, char *err, size_t errlen);

uint64_t CFG_PREFIX(sd_fnv1a)(uint64_t h, const void *data, size_t n);
#define SD_FNV_BASIS 1469598103934665603ull

#endif
