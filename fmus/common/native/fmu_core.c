/* The FMI-version-neutral core of the native FMU layer (see fmu_core.h). */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define CFG_DEFINE_TABLE /* config.h defines CFG_VARS[] in this file only */
#include "fmu_core.h"

#define NAMELEN 256
#define STATE_MAGIC "CHFMUST"
#define STATE_VERSION 2u
#define MAX_SUBSTEPS ((double)CFG_MAX_SUBSTEPS) /* internal steps one doStep may ask for (config.h) */

static const char *const STATE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated", "error"};

#define M_INST (1u << S_INSTANTIATED)
#define M_INIT (1u << S_INIT)
#define M_STEP (1u << S_STEP)
#define M_TERM (1u << S_TERMINATED)
#define M_ERR (1u << S_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)

/* The states each call is allowed in (the co-simulation state machine of FMI 2.0 and 3.0). */
static const unsigned CALLS[F_N] = {
    M_INST,                               /* F_SETUP */
    M_INST,                               /* F_ENTER_INIT */
    M_INIT,                               /* F_EXIT_INIT */
    M_STEP | M_ERR,                       /* F_TERMINATE */
    M_ANY,                                /* F_RESET */
    M_INIT | M_STEP | M_TERM | M_ERR,     /* F_GET */
    M_INST | M_INIT | M_STEP,             /* F_SET */
    M_STEP,                               /* F_DO_STEP */
    M_INST | M_INIT | M_STEP | M_TERM,    /* F_GET_STATE */
    M_ANY,                                /* F_SET_STATE */
};

typedef struct {
    double real;
    int integer;
    const char *text;   /* String constants: the build's value (points into the step data) */
    const char *accept; /* spellings that name the same value, separated by 0x1F (stepdata.py) */
    int fold_case;      /* compare spellings case-insensitively */
} Constant;

struct Instance {
    union {
        unsigned char bytes[CORE_FRONT_BYTES];
        void *align_p;
        double align_d;
    } front; /* the front end's callbacks; host.env points here */
    CoreHost host;
    char name[NAMELEN];
    int logging_on;
    InstState state;
    int start_stale; /* in initialization mode: a value was set since the outputs were last computed */
    StepData sd;
    void *blob;  /* the step data read from resources/ (NULL in an embedded build) */
    void *model; /* model_bytes() of model storage */
    FmuValues v, start;
    double lo[CFG_N_VARS], hi[CFG_N_VARS]; /* range of each parameter and input */
    const char *rule[CFG_N_VARS];          /* what the range stands for (text from the builder) */
    Constant konst[CFG_N_VARS];
    double time, start_time;
    uint64_t identity; /* FNV-1a of the model identifier and the GUID */
    char err[CORE_ERRLEN];
};

/* FMU state: this header, then model_state_doubles() doubles; serialised as is. */
typedef struct {
    char magic[8];
    uint64_t checksum; /* FNV-1a of every byte after this field */
    uint32_t version, inst_state;
    uint64_t identity, sd_hash, nbytes, n_model;
    double time, start_time;
    FmuValues v;
} StateHead;

#define ERRLEN CORE_ERRLEN

/* ---- logging and call order ----------------------------------------------------------------- */

void CFG_PREFIX(core_log)(Instance *c, int status, const char *category, const char *fmt, ...) {
    char msg[ERRLEN + 256];
    va_list ap;
    if (!c || !c->host.log) return;
    if (status == CORE_OK && !c->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof(msg), fmt, ap);
    va_end(ap);
    c->host.log(c->host.env, c->name, status, category, msg);
}

#define FAIL(c, ...)                                                        \
    do {                                                                    \
        CFG_PREFIX(core_log)((c), CORE_ERROR, "logStatusError", __VA_ARGS__); \
        return CORE_ERROR;                                                  \
    } while (0)

void CFG_PREFIX(core_set_logging)(Instance *c, int on) { c->logging_on = on; }
InstState CFG_PREFIX(core_state)(const Instance *c) { return c->state; }
double CFG_PREFIX(core_time)(const Instance *c) { return c->time; }

int CFG_PREFIX(core_allowed)(Instance *c, Call call, const char *fn) {
    if (CALLS[call] & (1u << c->state)) return 1;
    CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "%s is not allowed in %s", fn, STATE_NAMES[c->state]);
    return 0;
}

static void *host_alloc(const Instance *c, size_t n) { return c->host.alloc(c->host.env, n); }

static void host_free(const Instance *c, void *p) {
    if (p) c->host.free(c->host.env, p);
}

/* ---- values ---------------------------------------------------------------------------------- */

static double *real_at(FmuValues *v, int vr) { return (double *)(void *)((char *)&v->r + CFG_VARS[vr].offset); }
static int32_t *int_at(FmuValues *v, int vr) {
    char *base = CFG_VARS[vr].type == FMU_BOOLEAN ? (char *)&v->b : (char *)&v->i;
    return (int32_t *)(void *)(base + CFG_VARS[vr].offset);
}

static int load_tables(Instance *c) {
    const int64_t want[1] = {CFG_N_VARS};
    const SdArray *st, *lo, *hi;
    char key[SD_NAME_BYTES + 16];
    int i;
    if (!(st = CFG_PREFIX(sd_get)(&c->sd, "fmu:start", 'f', 1, want, c->err, ERRLEN)) ||
        !(lo = CFG_PREFIX(sd_get)(&c->sd, "fmu:min", 'f', 1, want, c->err, ERRLEN)) ||
        !(hi = CFG_PREFIX(sd_get)(&c->sd, "fmu:max", 'f', 1, want, c->err, ERRLEN)))
        return -1;
    memcpy(c->lo, lo->data, sizeof(c->lo));
    memcpy(c->hi, hi->data, sizeof(c->hi));
    for (i = 0; i < CFG_N_VARS; i++) {
        const FmuVar *var = &CFG_VARS[i];
        double s;
        memcpy(&s, (const double *)st->data + i, sizeof(s));
        if (var->causality == FMU_CONSTANT) {
            Constant *k = &c->konst[i];
            snprintf(key, sizeof(key), "const:%s", var->name);
            if (var->type == FMU_STRING) {
                if (!(k->text = CFG_PREFIX(sd_text)(&c->sd, key, c->err, ERRLEN))) return -1;
                snprintf(key, sizeof(key), "accept:%s", var->name);
                if (!(k->accept = CFG_PREFIX(sd_text)(&c->sd, key, c->err, ERRLEN))) return -1;
                snprintf(key, sizeof(key), "foldcase:%s", var->name);
                if (CFG_PREFIX(sd_count)(&c->sd, key, 0, 1, &k->fold_case, c->err, ERRLEN)) return -1;
            } else {
                k->real = s;
                k->integer = (int)s;
            }
            continue;
        }
        if (var->type == FMU_STRING) {
            snprintf(c->err, ERRLEN, "variable %s: a String variable must be a constant of the build", var->name);
            return -1;
        }
        if (var->type == FMU_REAL)
            *real_at(&c->start, i) = s;
        else
            *int_at(&c->start, i) = (int32_t)s;
        snprintf(key, sizeof(key), "rule:%s", var->name);
        {
            const SdArray *r = CFG_PREFIX(sd_get)(&c->sd, key, 'u', 1, NULL, c->err, ERRLEN);
            c->rule[i] = r ? CFG_PREFIX(sd_text)(&c->sd, key, c->err, ERRLEN) : NULL;
        }
    }
    c->v = c->start;
    return 0;
}

/* A value outside the builder's range: -1 and the reason in c->err. */
static int out_of_range(Instance *c, int vr, double x) {
    if (x >= c->lo[vr] && x <= c->hi[vr]) return 0;
    if (c->rule[vr])
        snprintf(c->err, ERRLEN, "must be in [%.10g, %.10g]: %s", c->lo[vr], c->hi[vr], c->rule[vr]);
    else
        snprintf(c->err, ERRLEN, "must be in [%.10g, %.10g]", c->lo[vr], c->hi[vr]);
    return -1;
}

static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean", "String"};

static const FmuVar *lookup(Instance *c, const char *fn, unsigned long vr, FmuType type) {
    if (vr >= (unsigned long)CFG_N_VARS) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "%s: value reference %u does not exist (0..%d)", fn, (unsigned)vr,
              CFG_N_VARS - 1);
        return NULL;
    }
    if (CFG_VARS[vr].type != type) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "%s: value reference %u (%s) is a %s variable, not %s", fn, (unsigned)vr,
              CFG_VARS[vr].name, TYPE_NAMES[CFG_VARS[vr].type], TYPE_NAMES[type]);
        return NULL;
    }
    return &CFG_VARS[vr];
}

/* Inputs can be set until the end, parameters before the end of initialisation, outputs never;
 * constants only to their own value (checked by the caller), so an importer that writes every
 * start value works. */
static int settable(Instance *c, const char *fn, unsigned long vr, const FmuVar *v) {
    if (v->causality == FMU_OUTPUT) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "%s: value reference %u (%s) is an output; an importer cannot set it", fn,
              (unsigned)vr, v->name);
        return 0;
    }
    if (v->causality != FMU_INPUT && c->state != S_INSTANTIATED && c->state != S_INIT) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError",
              "%s: value reference %u (%s) is a %s; it can be set only before the end of initialisation (the FMU is in "
              "%s)",
              fn, (unsigned)vr, v->name, v->causality == FMU_CONSTANT ? "constant" : "fixed parameter",
              STATE_NAMES[c->state]);
        return 0;
    }
    return 1;
}

static int lower(int ch) { return ch >= 'A' && ch <= 'Z' ? ch - 'A' + 'a' : ch; }

/* Does value name the build's value of a String constant (one of its accepted spellings)? */
static int names_constant(const Constant *k, const char *value) {
    const char *p = k->accept;
    while (*p) {
        const char *end = strchr(p, '\x1f');
        size_t n = end ? (size_t)(end - p) : strlen(p), i;
        int same = strlen(value) == n;
        for (i = 0; same && i < n; i++)
            same = k->fold_case ? lower((unsigned char)value[i]) == lower((unsigned char)p[i]) : value[i] == p[i];
        if (same) return 1;
        if (!end) break;
        p = end + 1;
    }
    return 0;
}

/* ---- instance life ---------------------------------------------------------------------------- */

#if !CFG_EMBEDDED
#include "file_uri.h"

static void *sd_alloc(size_t n, void *env) { return host_alloc((const Instance *)env, n); }

#else
extern const uint64_t CFG_PREFIX(stepdata)[]; /* stepdata_embedded.c, generated by the builder */
extern const size_t CFG_PREFIX(stepdata_bytes);
#endif

static int open_stepdata(Instance *c, const char *location, int location_is_path) {
#if CFG_EMBEDDED
    (void)location;
    (void)location_is_path;
    return CFG_PREFIX(sd_index)(&c->sd, CFG_PREFIX(stepdata), CFG_PREFIX(stepdata_bytes), "embedded step data", c->err,
                                ERRLEN);
#else
    char dir[4096], path[4200];
    if (!location || (location_is_path ? strlen(location) >= sizeof(dir) : !file_uri_to_path(location, dir, sizeof(dir)))) {
        snprintf(c->err, ERRLEN, "the resource location %s is not a usable %s", location ? location : "(null)",
                 location_is_path ? "path" : "file URI");
        return -1;
    }
    if (location_is_path) {
        size_t n;
        strcpy(dir, location);
        n = strlen(dir);
        while (n > 0 && (dir[n - 1] == '/' || dir[n - 1] == '\\')) dir[--n] = '\0';
    }
    snprintf(path, sizeof(path), "%s/%s", dir, CFG_STEPDATA_FILE);
    return CFG_PREFIX(sd_load)(&c->sd, path, sd_alloc, c, &c->blob, c->err, ERRLEN);
#endif
}

void CFG_PREFIX(core_free)(Instance *c) {
    CoreHost host;
    if (!c) return;
    host = c->host;
    host_free(c, c->model);
    host_free(c, c->blob);
    host.free(host.env, c);
}

size_t CFG_PREFIX(core_instance_bytes)(void) { return sizeof(Instance); }

void *CFG_PREFIX(core_front)(Instance *c) { return c->front.bytes; }

Instance *CFG_PREFIX(core_instantiate)(Instance *c, const CoreHost *host, const char *name, const char *token,
                                       const char *location, int location_is_path, int logging_on) {
    const char *guid;
    size_t bytes;
    c->host = *host;
    if (!name || !*name) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "instantiate: instanceName must be a non-empty string");
        CFG_PREFIX(core_free)(c);
        return NULL;
    }
    c->logging_on = logging_on;
    strncpy(c->name, name, NAMELEN - 1);
    c->state = S_INSTANTIATED;
    if (open_stepdata(c, location, location_is_path) != 0) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "instantiate: %s", c->err);
        CFG_PREFIX(core_free)(c);
        return NULL;
    }
    guid = CFG_PREFIX(sd_text)(&c->sd, "guid", c->err, ERRLEN);
    if (!guid || !token || strcmp(token, guid) != 0) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError",
                             "instantiate: the GUID / instantiation token %s does not match the step data's %s "
                             "(modelDescription and step data come from different builds)",
                             token ? token : "(null)", guid ? guid : "(none)");
        CFG_PREFIX(core_free)(c);
        return NULL;
    }
    c->identity = CFG_PREFIX(sd_fnv1a)(CFG_PREFIX(sd_fnv1a)(SD_FNV_BASIS, CFG_MODEL_IDENTIFIER,
                                                            sizeof(CFG_MODEL_IDENTIFIER)), guid, strlen(guid));
    if (load_tables(c) != 0 || (bytes = CFG_PREFIX(model_bytes)(&c->sd, c->err, ERRLEN)) == 0) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "instantiate: %s", c->err);
        CFG_PREFIX(core_free)(c);
        return NULL;
    }
    c->model = host_alloc(c, bytes);
    if (!c->model) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "instantiate: out of memory for %lu bytes of model storage",
                             (unsigned long)bytes);
        CFG_PREFIX(core_free)(c);
        return NULL;
    }
    if (CFG_PREFIX(model_bind)(c->model, &c->sd, c->err, ERRLEN) != 0) {
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "instantiate: %s", c->err);
        CFG_PREFIX(core_free)(c);
        return NULL;
    }
    CFG_PREFIX(core_log)(c, CORE_OK, "logAll", "instantiated: %lu bytes of step data, %lu bytes of model storage",
                         (unsigned long)c->sd.size, (unsigned long)bytes);
    return c;
}

int CFG_PREFIX(core_setup)(Instance *c, const char *fn, double start, int stop_defined, double stop) {
    if (!isfinite(start)) FAIL(c, "%s: startTime = %g s must be finite", fn, start);
    if (stop_defined && !(stop >= start)) FAIL(c, "%s: stopTime = %g s is before startTime = %g s", fn, stop, start);
    c->start_time = start;
    return CORE_OK;
}

int CFG_PREFIX(core_enter_init)(Instance *c, const char *fn) {
    if (!CFG_PREFIX(core_allowed)(c, F_ENTER_INIT, fn)) return CORE_ERROR;
    c->state = S_INIT;
    c->start_stale = 1;
    return CORE_OK;
}

int CFG_PREFIX(core_exit_init)(Instance *c, const char *fn) {
    if (!CFG_PREFIX(core_allowed)(c, F_EXIT_INIT, fn)) return CORE_ERROR;
    c->time = c->start_time;
    if (CFG_PREFIX(model_start)(c->model, &c->v, c->err, ERRLEN) != 0) {
        c->state = S_ERROR;
        FAIL(c, "%s failed: %s", fn, c->err);
    }
    c->state = S_STEP;
    return CORE_OK;
}

int CFG_PREFIX(core_terminate)(Instance *c, const char *fn) {
    if (!CFG_PREFIX(core_allowed)(c, F_TERMINATE, fn)) return CORE_ERROR;
    c->state = S_TERMINATED;
    return CORE_OK;
}

int CFG_PREFIX(core_reset)(Instance *c, const char *fn) {
    if (!CFG_PREFIX(core_allowed)(c, F_RESET, fn)) return CORE_ERROR;
    c->v = c->start;
    c->time = c->start_time = 0.0;
    c->state = S_INSTANTIATED;
    return CORE_OK;
}

/* ---- get / set ------------------------------------------------------------------------------- */

/* An output read in initialization mode is the one the start gives from the values set so far
 * (FMI 2.0 section 3.2.3 and FMI 3.0: calculated outputs are available there); an importer that
 * initialises its FMUs one after the other reads them before exitInitializationMode. */
static int outputs_at_start(Instance *c, const char *fn, const FmuVar *v) {
    if (c->state != S_INIT || v->causality != FMU_OUTPUT || !c->start_stale) return CORE_OK;
    c->time = c->start_time;
    if (CFG_PREFIX(model_start)(c->model, &c->v, c->err, ERRLEN) != 0) FAIL(c, "%s in initialization mode: %s", fn, c->err);
    c->start_stale = 0;
    return CORE_OK;
}

int CFG_PREFIX(core_get_real)(Instance *c, const char *fn, unsigned long vr, double *out) {
    const FmuVar *v = lookup(c, fn, vr, FMU_REAL);
    if (!v || outputs_at_start(c, fn, v)) return CORE_ERROR;
    *out = v->causality == FMU_CONSTANT ? c->konst[vr].real : *real_at(&c->v, (int)vr);
    return CORE_OK;
}

int CFG_PREFIX(core_get_int)(Instance *c, const char *fn, FmuType type, unsigned long vr, int32_t *out) {
    const FmuVar *v = lookup(c, fn, vr, type);
    if (!v || outputs_at_start(c, fn, v)) return CORE_ERROR;
    *out = v->causality == FMU_CONSTANT ? (int32_t)c->konst[vr].integer : *int_at(&c->v, (int)vr);
    return CORE_OK;
}

int CFG_PREFIX(core_get_string)(Instance *c, const char *fn, unsigned long vr, const char **out) {
    if (!lookup(c, fn, vr, FMU_STRING)) return CORE_ERROR;
    *out = c->konst[vr].text;
    return CORE_OK;
}

static int same_real(double a, double b) { return a == b || fabs(a - b) <= 1e-12 * fabs(b); }

static const char *causality_word(const FmuVar *v) { return v->causality == FMU_INPUT ? "input" : "parameter"; }

int CFG_PREFIX(core_check_real)(Instance *c, const char *fn, unsigned long vr, double x) {
    const FmuVar *v = lookup(c, fn, vr, FMU_REAL);
    if (!v || !settable(c, fn, vr, v)) return CORE_ERROR;
    if (!isfinite(x)) FAIL(c, "%s: value reference %lu (%s) = %g: the value must be finite", fn, vr, v->name, x);
    if (v->causality == FMU_CONSTANT) {
        if (!same_real(x, c->konst[vr].real))
            FAIL(c, "%s: value reference %lu (%s) = %.16g: fixed by the build of this native FMU at %.16g; rebuild with "
                    "%s %s=%.16g",
                 fn, vr, v->name, x, c->konst[vr].real, CFG_REBUILD_HINT, v->name, x);
    } else if (out_of_range(c, (int)vr, x)) {
        FAIL(c, "%s: value reference %lu (%s) = %.16g: the %s %s", fn, vr, v->name, x, causality_word(v), c->err);
    }
    return CORE_OK;
}

int CFG_PREFIX(core_check_int)(Instance *c, const char *fn, FmuType type, unsigned long vr, int32_t x) {
    const FmuVar *v = lookup(c, fn, vr, type);
    if (!v || !settable(c, fn, vr, v)) return CORE_ERROR;
    if (type == FMU_BOOLEAN && x != 0 && x != 1)
        FAIL(c, "%s: value reference %lu (%s) = %d is neither true nor false", fn, vr, v->name, (int)x);
    if (v->causality == FMU_CONSTANT) {
        if (x != c->konst[vr].integer)
            FAIL(c, "%s: value reference %lu (%s) = %d: fixed by the build of this native FMU at %d; rebuild with %s "
                    "%s=%d",
                 fn, vr, v->name, (int)x, c->konst[vr].integer, CFG_REBUILD_HINT, v->name, (int)x);
    } else if (out_of_range(c, (int)vr, (double)x)) {
        FAIL(c, "%s: value reference %lu (%s) = %d: the %s %s", fn, vr, v->name, (int)x, causality_word(v), c->err);
    }
    return CORE_OK;
}

int CFG_PREFIX(core_check_string)(Instance *c, const char *fn, unsigned long vr, const char *x) {
    const FmuVar *v = lookup(c, fn, vr, FMU_STRING);
    if (!v || !settable(c, fn, vr, v)) return CORE_ERROR;
    if (!x || !names_constant(&c->konst[vr], x))
        FAIL(c, "%s: value reference %lu (%s) = \"%.200s\": fixed by the build of this native FMU at \"%s\"; rebuild "
                "with %s %s=%.200s",
             fn, vr, v->name, x ? x : "(null)", c->konst[vr].text, CFG_REBUILD_HINT, v->name, x ? x : "");
    return CORE_OK;
}

void CFG_PREFIX(core_put_real)(Instance *c, unsigned long vr, double x) {
    if (CFG_VARS[vr].causality != FMU_CONSTANT) *real_at(&c->v, (int)vr) = x;
    c->start_stale = 1;
}

void CFG_PREFIX(core_put_int)(Instance *c, unsigned long vr, int32_t x) {
    if (CFG_VARS[vr].causality != FMU_CONSTANT) *int_at(&c->v, (int)vr) = x;
    c->start_stale = 1;
}

/* ---- step ------------------------------------------------------------------------------------ */

int CFG_PREFIX(core_do_step)(Instance *c, const char *fn, double t0, double h) {
    double step, n_real, t;
    int rc;
    if (!CFG_PREFIX(core_allowed)(c, F_DO_STEP, fn)) return CORE_ERROR;
    step = CFG_STEP_VALUE(&c->v);
    /* same rule as fmus.common.fmi.step_count: an integer multiple of `step` to 1e-6 of a step */
    if (!(isfinite(h) && h > 0)) FAIL(c, "%s: communicationStepSize = %g s must be a finite positive number", fn, h);
    n_real = floor(h / step + 0.5);
    if (n_real < 1 || n_real > MAX_SUBSTEPS || !(fabs(h - n_real * step) <= 1e-6 * step))
        FAIL(c,
             "%s: communicationStepSize = %.16g s is not an integer multiple (1..%g) of the internal step %s = %g s "
             "(%s)",
             fn, h, MAX_SUBSTEPS, CFG_STEP_NAME, step, CFG_STEP_HINT);
    t = c->time;
    if (!(fabs(t0 - t) <= 1e-9 * (fabs(t) > 1.0 ? fabs(t) : 1.0)))
        FAIL(c,
             "%s: currentCommunicationPoint = %.16g s but the FMU is at t = %.16g s (communication points must follow "
             "each other, or restore a saved state)",
             fn, t0, t);
    rc = CFG_PREFIX(model_advance)(c->model, &c->v, (long)n_real);
    if (rc != 0) {
        c->state = S_ERROR;
        CFG_PREFIX(model_explain)(c->model, &c->v, rc, t, c->err, ERRLEN);
        FAIL(c, "%s at t = %g s failed: %s", fn, t, c->err);
    }
    /* the time is the importer's communication grid, not an accumulation of sub-steps */
    c->time = t0 + h;
    return CORE_OK;
}

/* ---- FMU state ------------------------------------------------------------------------------- */

size_t CFG_PREFIX(core_state_bytes)(const Instance *c) {
    return sizeof(StateHead) + CFG_PREFIX(model_state_doubles)(c->model) * sizeof(double);
}

#define state_bytes CFG_PREFIX(core_state_bytes)

static uint64_t state_checksum(const StateHead *h, size_t size) {
    const size_t from = offsetof(StateHead, checksum) + sizeof(h->checksum);
    return CFG_PREFIX(sd_fnv1a)(SD_FNV_BASIS, (const char *)h + from, size - from);
}

static void state_fill(const Instance *c, StateHead *h) {
    const size_t size = state_bytes(c);
    memset(h, 0, sizeof(*h));
    memcpy(h->magic, STATE_MAGIC, sizeof(h->magic));
    h->version = STATE_VERSION;
    h->inst_state = (uint32_t)c->state;
    h->identity = c->identity;
    h->sd_hash = c->sd.hash;
    h->nbytes = (uint64_t)size;
    h->n_model = (uint64_t)CFG_PREFIX(model_state_doubles)(c->model);
    h->time = c->time;
    h->start_time = c->start_time;
    h->v = c->v;
    CFG_PREFIX(model_state_save)(c->model, (double *)(void *)(h + 1));
    h->checksum = state_checksum(h, size);
}

/* Is this a state block this instance made (before overwriting it in place)? */
static int state_ours(const Instance *c, const StateHead *h) {
    return memcmp(h->magic, STATE_MAGIC, sizeof(h->magic)) == 0 && h->version == STATE_VERSION &&
           h->identity == c->identity && h->nbytes == state_bytes(c);
}

#define REFUSE(...)                                                   \
    do {                                                              \
        CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", __VA_ARGS__);           \
        return 0;                                                     \
    } while (0)

/* Check a state header (h may be a copy of the first bytes): 1 if it belongs to this instance's
 * model and step data and has the size of its states, else 0 and a log message. */
static int state_head_check(Instance *c, const char *fn, const StateHead *h, size_t size) {
    const size_t want = state_bytes(c);
    if (size < sizeof(StateHead) || memcmp(h->magic, STATE_MAGIC, sizeof(h->magic)) != 0)
        REFUSE("%s: the data are not an FMU state of a catenary-hil native FMU (%lu bytes, bad magic)", fn,
               (unsigned long)size);
    if (h->version != STATE_VERSION)
        REFUSE("%s: FMU state format version %u; this FMU reads version %u", fn, (unsigned)h->version,
               (unsigned)STATE_VERSION);
    if (h->nbytes != (uint64_t)size)
        REFUSE("%s: the FMU state says %llu bytes but has %lu (the data were cut or damaged)", fn,
               (unsigned long long)h->nbytes, (unsigned long)size);
    if (h->identity != c->identity || h->sd_hash != c->sd.hash)
        REFUSE("%s: the FMU state was saved by another model or a build with other step data (step data hash %016llx; "
               "this instance: %s, %016llx)",
               fn, (unsigned long long)h->sd_hash, CFG_MODEL_IDENTIFIER, (unsigned long long)c->sd.hash);
    if (size != want || h->n_model != CFG_PREFIX(model_state_doubles)(c->model))
        REFUSE("%s: the FMU state has %lu bytes, an FMU state of this instance has %lu", fn, (unsigned long)size,
               (unsigned long)want);
    return 1;
}

/* Check a state in full before anything uses it: 1 if it may be restored, else 0 and a log message. */
static int state_check(Instance *c, const char *fn, const StateHead *h, size_t size) {
    const double *model = (const double *)(const void *)(h + 1);
    FmuValues v;
    size_t n, j;
    int i;
    if (!state_head_check(c, fn, h, size)) return 0;
    if (h->checksum != state_checksum(h, size))
        REFUSE("%s: the FMU state's checksum does not match its contents (the data were changed or damaged)", fn);
    if (h->inst_state > S_TERMINATED)
        REFUSE("%s: the FMU state holds instance state %u, not one a state can be saved in", fn, (unsigned)h->inst_state);
    if (!(fabs(h->time) <= CFG_MAX_START_TIME + CFG_MAX_RUN_TIME) || !(fabs(h->start_time) <= CFG_MAX_START_TIME))
        REFUSE("%s: the FMU state's time %g s or start time %g s is beyond any run (a start within %g s of 0, a run of "
               "at most %g s)", fn, h->time, h->start_time, CFG_MAX_START_TIME, CFG_MAX_RUN_TIME);
    /* before the end of initialisation the time is not yet the run's */
    if (h->inst_state >= S_STEP && !(h->time >= h->start_time && h->time - h->start_time <= CFG_MAX_RUN_TIME))
        REFUSE("%s: the FMU state's time %.16g s is not within a run from its start time %.16g s (at most %g s)", fn,
               h->time, h->start_time, CFG_MAX_RUN_TIME);
    memcpy(&v, &h->v, sizeof(v));
    for (i = 0; i < CFG_N_VARS; i++) {
        const FmuVar *var = &CFG_VARS[i];
        double x;
        if (var->causality == FMU_CONSTANT) continue;
        if (var->type == FMU_REAL) {
            x = *real_at(&v, i);
            if (!isfinite(x)) REFUSE("%s: the FMU state's %s = %g is not finite", fn, var->name, x);
            if (var->reach > 0.0 && !(fabs(x) <= var->reach))
                REFUSE("%s: the FMU state's output %s = %.10g is beyond what a run reaches (|%s| <= %g, "
                       "fmus/common/ports.py OUTPUT_BOUNDS)", fn, var->name, x, var->name, var->reach);
        } else {
            x = (double)*int_at(&v, i);
            if (var->type == FMU_BOOLEAN && x != 0.0 && x != 1.0)
                REFUSE("%s: the FMU state's %s = %g is not a Boolean", fn, var->name, x);
        }
        if (var->causality != FMU_OUTPUT && out_of_range(c, i, x))
            REFUSE("%s: the FMU state's %s = %.10g: the %s %s", fn, var->name, x, causality_word(var), c->err);
    }
    if (CFG_STEP_VALUE(&v) != CFG_STEP_VALUE(&c->v))
        REFUSE("%s: the FMU state's internal step %g s differs from this instance's %g s", fn, CFG_STEP_VALUE(&v),
               CFG_STEP_VALUE(&c->v));
    n = (size_t)h->n_model;
    for (j = 0; j < n; j++) {
        double x;
        memcpy(&x, model + j, sizeof(x));
        if (!isfinite(x)) REFUSE("%s: the FMU state's model value %lu is not finite", fn, (unsigned long)j);
    }
    if (CFG_PREFIX(model_state_check)(c->model, &v, model, c->err, ERRLEN) != 0) REFUSE("%s: %s", fn, c->err);
    return 1;
}

int CFG_PREFIX(core_get_state)(Instance *c, const char *fn, void **state) {
    StateHead *h;
    if (!CFG_PREFIX(core_allowed)(c, F_GET_STATE, fn)) return CORE_ERROR;
    if (!state) FAIL(c, "%s: FMUstate is NULL", fn);
    h = (StateHead *)*state;
    if (!h) { /* a new state; an existing one of this instance is overwritten in place */
        h = (StateHead *)host_alloc(c, state_bytes(c));
        if (!h) FAIL(c, "%s: out of memory for %lu bytes", fn, (unsigned long)state_bytes(c));
    } else if (!state_ours(c, h)) {
        FAIL(c, "%s: the FMUstate given to overwrite is not a state of this instance", fn);
    }
    state_fill(c, h);
    *state = h;
    return CORE_OK;
}

int CFG_PREFIX(core_state_is_ours)(Instance *c, const char *fn, const void *state) {
    if (state && state_ours(c, (const StateHead *)state)) return 1;
    CFG_PREFIX(core_log)(c, CORE_ERROR, "logStatusError", "%s: the FMUstate is not a state of this FMU", fn);
    return 0;
}

int CFG_PREFIX(core_set_state)(Instance *c, const char *fn, const void *state) {
    const StateHead *h = (const StateHead *)state;
    if (!CFG_PREFIX(core_allowed)(c, F_SET_STATE, fn)) return CORE_ERROR;
    if (!CFG_PREFIX(core_state_is_ours)(c, fn, h) || !state_check(c, fn, h, state_bytes(c))) return CORE_ERROR;
    c->state = (InstState)h->inst_state;
    c->time = h->time;
    c->start_time = h->start_time;
    c->v = h->v;
    CFG_PREFIX(model_state_load)(c->model, (const double *)(const void *)(h + 1));
    return CORE_OK;
}

void CFG_PREFIX(core_free_state)(Instance *c, void *state) { host_free(c, state); }

int CFG_PREFIX(core_deserialize)(Instance *c, const char *fn, const void *bytes, size_t size, void **state) {
    StateHead *h, head;
    memset(&head, 0, sizeof(head));
    memcpy(&head, bytes, size < sizeof(head) ? size : sizeof(head));
    if (!state_head_check(c, fn, &head, size)) return CORE_ERROR;
    h = (StateHead *)host_alloc(c, size);
    if (!h) FAIL(c, "%s: out of memory for %lu bytes", fn, (unsigned long)size);
    memcpy(h, bytes, size);
    if (!state_check(c, fn, h, size)) {
        host_free(c, h);
        return CORE_ERROR;
    }
    *state = h;
    return CORE_OK;
}
