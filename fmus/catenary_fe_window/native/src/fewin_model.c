/* The FE moving-window catenary as a model of the generic FMI layer (fmus/common/native/fmu_model.h):
 * the binding of the step core (fewin.c) to the step data the Python assembly wrote
 * (fmus/catenary_fe_window/native/build.py), its start, outputs, saved state and messages.
 * No FMI type. model_advance is the step path: no allocation, file or text. */
#if defined(__linux__) || defined(__APPLE__)
#define _POSIX_C_SOURCE 200112L /* mlock, sysconf */
#include <sys/mman.h>
#include <unistd.h>
#define FEWIN_MLOCK 1
#endif

#include "fewin.h"
#include "fewin_route.h"
#include "fmu_model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#if CFG_LEN_contact_force > FEWIN_MAX_CONTACTS
#error "the port table has more contact points than the step core holds (FEWIN_MAX_CONTACTS)"
#endif

/* error codes of model_advance */
enum { ERR_SPEED = 1, ERR_WAVE_SPEED, ERR_END, ERR_NOT_FINITE, ERR_SLOTS, ERR_FORCE /* + contact index */,
       ERR_FORCE2 = ERR_FORCE + FEWIN_MAX_CONTACTS /* + contact index */ };

typedef struct {
    Fewin w;
    double room;            /* m, largest spread of the contact points (trailing margin of the window) */
    double x_start_default; /* m, where a negative x_start puts the train (two spans into the line) */
    size_t bytes;           /* of this model's memory, Model and work */
    unsigned sink;          /* the bytes read when the step data are brought into the cache */
    /* a route build (step data is_route = 1): a window per section under the pantograph (fewin_route.h) */
    int is_route;
    FewinRoute r;
    double x_min, x_max;    /* m, where a route's contact points may be */
    double route_c;         /* m/s, the lowest wave speed of a route's sections */
    int64_t route_n, route_nd; /* the largest window's dofs and droppers: a saved slot's size */
} Model;

#define MAX_WINDOWS 256 /* distinct section windows of a route build */

/* spans the state may slide before it is copied back (fewin.h): every shift of a run on sections up to
 * this many spans longer than the window */
#define SLIDE_SPANS 64
#define ALIGN 64 /* bytes: every work array starts on a cache line */
/* steps at rest in initialisation (2.5 ms at 0.5 m elements): without them the first ~50 real steps ran 1.5 - 1.7
 * times slower than the later ones (measured from the C importer under SCHED_FIFO), with 4 still ~25 steps */
#define WARM_STEPS 100

static const char *CONFIG_TAGS[4] = {"c0:", "c1:", "c2:", "c3:"};

static size_t round8(size_t n) { return (n + 7u) / 8u * 8u; }

#define sd_array CFG_PREFIX(sd_data)
/* step-data name `s` of the window tagged `tag` ("" on a line, "w<i>:" for a route's section window i) */
#define TN(s) (snprintf(nm, sizeof(nm), "%s%s", tag, s), nm)

static int sd_int(const StepData *sd, const char *name, long lo, long hi, int64_t *out, char *err, size_t errlen) {
    int v;
    if (CFG_PREFIX(sd_count)(sd, name, lo, hi, &v, err, errlen)) return -1;
    *out = v;
    return 0;
}

static int read_sizes(FewinData *d, const StepData *sd, const char *tag, char *err, size_t errlen) {
    char nm[SD_NAME_BYTES];
    if (sd_int(sd, TN("n"), 8, 10000000, &d->n, err, errlen) || sd_int(sd, TN("nn"), 2, 2500000, &d->nn, err, errlen) ||
        sd_int(sd, TN("nd"), 0, 100000, &d->nd, err, errlen) || sd_int(sd, TN("nps"), 1, 2500000, &d->nps, err, errlen) ||
        sd_int(sd, TN("ndps"), 0, 100000, &d->ndps, err, errlen))
        return -1;
    d->dpn = d->n / d->nn; /* 4 dofs per node, 5 with stitch wires */
    if ((d->dpn != 4 && d->dpn != 5) || d->n != d->dpn * d->nn || d->nn < 2 * d->nps || d->nd < d->ndps ||
        d->n < d->dpn * d->nps + FEWIN_BW + 1) {
        snprintf(err, errlen, "step data sizes disagree: n %lld, nodes %lld, droppers %lld, per span %lld nodes and "
                 "%lld droppers", (long long)d->n, (long long)d->nn, (long long)d->nd, (long long)d->nps,
                 (long long)d->ndps);
        return -1;
    }
    return 0;
}

static int64_t slide_spans(const FewinData *d) { return d->max_start_span < SLIDE_SPANS ? d->max_start_span : SLIDE_SPANS; }

/* doubles of an array of n values rounded up to whole cache lines */
static size_t line_words(int64_t n) { return ((size_t)n + ALIGN / 8u - 1u) / (ALIGN / 8u) * (ALIGN / 8u); }

/* doubles of state and work, each array on its own cache lines: u0, v0, acc0 (n + slide room), rhs, p, q (n),
 * zs_w, zs_t (nn), T0, e0, wg, seg, seg0, widx (nd), wA (nd^2) */
static size_t work_words(const FewinData *d, int64_t room) {
    return 3u * line_words(d->n + room * d->dpn * d->nps) + 3u * line_words(d->n) + 2u * line_words(d->nn) +
           6u * line_words(d->nd) + line_words(d->nd * d->nd);
}

typedef struct {
    int64_t n, nn, nd, nps, room, n_sections, n_windows; /* nps: the most dofs per span */
} RouteSizes;

/* the largest window of a route build's step data (every slot holds any of them) */
static int route_sizes(const StepData *sd, RouteSizes *z, char *err, size_t errlen) {
    int64_t i, mss;
    memset(z, 0, sizeof(*z));
    if (sd_int(sd, "n_sections", 1, 1000000, &z->n_sections, err, errlen) ||
        sd_int(sd, "n_windows", 1, MAX_WINDOWS, &z->n_windows, err, errlen))
        return -1;
    for (i = 0; i < z->n_windows; i++) {
        char tag[16], nm[SD_NAME_BYTES];
        FewinData d;
        memset(&d, 0, sizeof(d));
        snprintf(tag, sizeof(tag), "w%d:", (int)i);
        if (read_sizes(&d, sd, tag, err, errlen) || sd_int(sd, TN("max_start_span"), 0, 100000, &mss, err, errlen))
            return -1;
        d.max_start_span = mss;
        if (d.n > z->n) z->n = d.n;
        if (d.nn > z->nn) z->nn = d.nn;
        if (d.nd > z->nd) z->nd = d.nd;
        if (d.dpn * d.nps > z->nps) z->nps = d.dpn * d.nps;
        if (slide_spans(&d) > z->room) z->room = slide_spans(&d);
    }
    return 0;
}

/* doubles of a route build's memory: the windows' FewinData, each slot's state and static slices, the
 * step's scratch (shared: the windows step one after the other), the sections' status */
static size_t route_words(const RouteSizes *z) {
    const size_t slot = 3u * line_words(z->n + z->room * z->nps) + 2u * line_words(z->nn) + 4u * line_words(z->nd);
    return line_words((int64_t)(((size_t)z->n_windows * sizeof(FewinData) + 7u) / 8u)) + FEWIN_MAX_OPEN * slot +
           3u * line_words(z->n) + 2u * line_words(z->nd) + line_words(z->nd * z->nd) + line_words(z->n_sections);
}

size_t CFG_PREFIX(model_bytes)(const StepData *sd, char *err, size_t errlen) {
    FewinData d;
    int64_t mss, is_route;
    memset(&d, 0, sizeof(d));
    if (sd_int(sd, "is_route", 0, 1, &is_route, err, errlen)) return 0;
    if (is_route) {
        RouteSizes z;
        if (route_sizes(sd, &z, err, errlen)) return 0;
        return round8(sizeof(Model)) + ALIGN + route_words(&z) * 8u;
    }
    if (read_sizes(&d, sd, "", err, errlen) || sd_int(sd, "max_start_span", 0, 100000, &mss, err, errlen)) return 0;
    d.max_start_span = mss;
    return round8(sizeof(Model)) + ALIGN + work_words(&d, slide_spans(&d)) * 8u;
}

#ifdef FEWIN_MLOCK
/* keep [p, p + bytes) in memory (no page-out, no fault later) where the process may lock that much; else as is */
static void lock_range(const void *p, size_t bytes) {
    const long page = sysconf(_SC_PAGESIZE);
    uintptr_t a = (uintptr_t)p, b = a + bytes;
    if (page <= 0 || bytes == 0) return;
    a -= a % (uintptr_t)page;
    (void)mlock((const void *)a, (size_t)(b - a));
}
#else
static void lock_range(const void *p, size_t bytes) {
    (void)p;
    (void)bytes;
}
#endif

/* Read one byte of every cache line of [p, p + bytes) (the step data): their pages are mapped and they are in
 * the cache when the first step runs; locked in memory too when `lock`. */
static unsigned touch(const void *p, size_t bytes, int lock) {
    const unsigned char *b = (const unsigned char *)p;
    unsigned s = 0;
    size_t i;
    if (!p || bytes == 0) return 0;
    if (lock) lock_range(p, bytes);
    for (i = 0; i < bytes; i += ALIGN) s += b[i];
    return s + b[bytes - 1];
}

/* Keep everything a step reads in memory: the model's memory (written through by model_bind, so its pages
 * are mapped) and every step-data array of every end configuration, each read once (its pages mapped now,
 * not in a step) and locked where the process may (`lock`). */
static void prefault(Model *m, int lock) {
    const FewinData *d = &m->w.d;
    const size_t n = (size_t)d->n, nd = (size_t)d->nd, nn = (size_t)d->nn, w6 = (size_t)d->bw + 1, F = sizeof(double),
                 I = sizeof(int64_t), nfull = (size_t)(d->max_start_span * d->nps) + nn;
    unsigned s = 0;
    int c;
    if (lock) lock_range(m, m->bytes);
    s += touch(d->xn, nn * F, lock) + touch(d->kj, nd * F, lock) + touch(d->drop_c, nd * I, lock) +
         touch(d->drop_m, nd * I, lock) + touch(d->zs_w_full, nfull * F, lock) + touch(d->zs_t_full, nfull * F, lock);
    for (c = 0; c < 4; c++) {
        const size_t rb = (size_t)d->rb_n[c];
        if (!d->rb_M[c]) continue;
        s += touch(d->rb_M[c], w6 * rb * F, lock) + touch(d->rb_K[c], w6 * rb * F, lock) + touch(d->rb_c[c], rb * F, lock) +
             touch(d->tw_L[c], w6 * n * F, lock) + touch(d->tw_iface[c], 5 * (w6 - 1) * (w6 - 1) * F, lock) +
             touch(d->Z[c], nd * n * F, lock) + touch(d->dm[c], nd * I, lock) +
             touch(d->G[c], nd * nd * F, lock) + touch(d->dw[c], nn * I, lock) + touch(d->dt[c], nn * I, lock) +
             touch(d->z_lo[c], nd * I, lock) + touch(d->z_hi[c], nd * I, lock) +
             touch(d->rb_span[c], n / (size_t)(d->dpn * d->nps) * I, lock);
    }
    m->sink = s;
}

static int bind_config(FewinData *d, const StepData *sd, const char *tag, int c, char *err, size_t errlen) {
    char name[SD_NAME_BYTES];
    const int64_t n = d->n, nd = d->nd, nn = d->nn;
#define NAME(s) (snprintf(name, sizeof(name), "%s%s%s", tag, CONFIG_TAGS[c], s), name)
    const int64_t P = d->dpn * d->nps, nspan = n / P;
    int64_t bw;
    if (sd_int(sd, NAME("rb_n"), 1, 10000000, &d->rb_n[c], err, errlen)) return -1;
    { /* the half-bandwidth: the span blocks' rows less one (5; 6 with stitch wires), every configuration's */
        const int64_t any[2] = {-1, d->rb_n[c]};
        const SdArray *a = CFG_PREFIX(sd_get)(sd, NAME("rb_M"), 'f', 2, any, err, errlen);
        if (!a) return -1;
        bw = a->shape[0] - 1;
        if (bw < FEWIN_BW || bw > 15 || (d->bw && bw != d->bw)) {
            snprintf(err, errlen, "step data %srb_M has %lld rows: a half-bandwidth of %d..15, the same in every end "
                     "configuration", CONFIG_TAGS[c], (long long)(bw + 1), FEWIN_BW);
            return -1;
        }
        d->bw = bw;
    }
    if (d->dpn == 4) { /* no stitch wire: the droppers hang from the messenger, no dummy dof */
        d->dm[c] = d->drop_m;
        d->n_dead[c] = 0;
    } else { /* the droppers' upper dofs, then the dummy dofs */
        const int64_t any[1] = {-1};
        const SdArray *a = CFG_PREFIX(sd_get)(sd, NAME("stitch"), 'i', 1, any, err, errlen);
        if (!a) return -1;
        if (a->shape[0] < nd) {
            snprintf(err, errlen, "step data %sstitch has %lld values, fewer than the %lld droppers", CONFIG_TAGS[c],
                     (long long)a->shape[0], (long long)nd);
            return -1;
        }
        d->dm[c] = (const int64_t *)a->data;
        d->dead[c] = d->dm[c] + nd;
        d->n_dead[c] = a->shape[0] - nd;
    }
    if (!(d->rb_M[c] = sd_array(sd, NAME("rb_M"), 'f', 2, bw + 1, d->rb_n[c], err, errlen)) ||
        !(d->rb_K[c] = sd_array(sd, NAME("rb_K"), 'f', 2, bw + 1, d->rb_n[c], err, errlen)) ||
        !(d->rb_c[c] = sd_array(sd, NAME("rb_c"), 'f', 1, d->rb_n[c], 0, err, errlen)) ||
        !(d->rb_span[c] = sd_array(sd, NAME("rb_span"), 'i', 1, nspan, 0, err, errlen)) ||
        !(d->tw_L[c] = sd_array(sd, NAME("tw_L"), 'f', 2, n, bw + 1, err, errlen)) ||
        !(d->tw_iface[c] = sd_array(sd, NAME("tw_iface"), 'f', 1, 5 * bw * bw, 0, err, errlen)) ||
        sd_int(sd, NAME("tw_m"), bw, 5000000, &d->tw_m[c], err, errlen) ||
        !(d->Z[c] = sd_array(sd, NAME("Z"), 'f', 2, nd, n, err, errlen)) ||
        !(d->G[c] = sd_array(sd, NAME("G"), 'f', 2, nd, nd, err, errlen)) ||
        !(d->z_lo[c] = sd_array(sd, NAME("z_lo"), 'i', 1, nd, 0, err, errlen)) ||
        !(d->z_hi[c] = sd_array(sd, NAME("z_hi"), 'i', 1, nd, 0, err, errlen)) ||
        !(d->dw[c] = sd_array(sd, NAME("dw"), 'i', 1, nn, 0, err, errlen)) ||
        !(d->dt[c] = sd_array(sd, NAME("dt"), 'i', 1, nn, 0, err, errlen)))
        return -1;
#undef NAME
    if (n - d->tw_m[c] - bw != d->tw_m[c] && n - d->tw_m[c] - bw != d->tw_m[c] + 1) {
        snprintf(err, errlen, "step data %stw_m = %lld does not split %lld dofs into two halves around a %lld-dof "
                 "separator", CONFIG_TAGS[c], (long long)d->tw_m[c], (long long)n, (long long)bw);
        return -1;
    }
    {
        int64_t j;
        const int64_t tail = n - nspan * P, blocks = (d->rb_n[c] - tail) / P;
        if (d->rb_n[c] < tail + P || (d->rb_n[c] - tail) % P != 0) {
            snprintf(err, errlen, "step data %srb_n = %lld is not whole spans of %lld dofs and the last node's %lld",
                     CONFIG_TAGS[c], (long long)d->rb_n[c], (long long)P, (long long)tail);
            return -1;
        }
        for (j = 0; j < nspan; j++)
            if (d->rb_span[c][j] < 0 || d->rb_span[c][j] >= blocks) {
                snprintf(err, errlen, "step data %srb_span[%lld] = %lld outside 0..%lld", CONFIG_TAGS[c], (long long)j,
                         (long long)d->rb_span[c][j], (long long)(blocks - 1));
                return -1;
            }
        for (j = 0; j < nd; j++)
            if (d->dm[c][j] < 0 || d->dm[c][j] >= n) {
                snprintf(err, errlen, "step data %sdm of dropper %lld outside 0..%lld", CONFIG_TAGS[c], (long long)j,
                         (long long)(n - 1));
                return -1;
            }
        for (j = 0; j < d->n_dead[c]; j++)
            if (d->dead[c][j] < 0 || d->dead[c][j] >= n) {
                snprintf(err, errlen, "step data %sdead[%lld] outside 0..%lld", CONFIG_TAGS[c], (long long)j,
                         (long long)(n - 1));
                return -1;
            }
        for (j = 0; j < nd; j++)
            if (d->z_lo[c][j] < 0 || d->z_hi[c][j] > n || d->z_lo[c][j] > d->z_hi[c][j]) {
                snprintf(err, errlen, "step data %sz_lo/z_hi of dropper %lld outside 0..%lld", CONFIG_TAGS[c],
                         (long long)j, (long long)n);
                return -1;
            }
        for (j = 0; j < nn; j++)
            if (d->dw[c][j] < -1 || d->dw[c][j] >= n || d->dt[c][j] < -1 || d->dt[c][j] >= n) {
                snprintf(err, errlen, "step data %sdw/dt of node %lld outside -1..%lld", CONFIG_TAGS[c], (long long)j,
                         (long long)(n - 1));
                return -1;
            }
    }
    return 0;
}

/* the step data of one window (tag: see TN) */
static int bind_data(FewinData *d, const StepData *sd, const char *tag, char *err, size_t errlen) {
    char nm[SD_NAME_BYTES];
    const int64_t *has;
    int64_t j, nfull, ndfull, s;
    if (read_sizes(d, sd, tag, err, errlen)) return -1;
    d->bw = 0; /* set by the first end configuration (bind_config) */
    if (sd_int(sd, TN("n_spans"), 1, 100000, &d->n_spans, err, errlen) ||
        sd_int(sd, TN("spans_behind"), 0, 100000, &d->spans_behind, err, errlen) ||
        sd_int(sd, TN("max_start_span"), 0, 100000, &d->max_start_span, err, errlen) ||
        sd_int(sd, TN("max_it"), 1, 1000, &d->max_it, err, errlen) || sd_int(sd, TN("nseg"), 1, 1000, &d->nseg, err, errlen) ||
        sd_int(sd, TN("pinned_ends"), 0, 1, &d->pinned_ends, err, errlen))
        return -1;
    if (CFG_PREFIX(sd_real)(sd, TN("span"), &d->span, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, TN("alpha"), &d->alpha, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, TN("wave_speed"), &d->wave_speed, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, TN("x_max"), &d->x_max, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, TN("step"), &d->step, err, errlen))
        return -1;
    if (!(d->span > 0.0) || !(d->wave_speed > 0.0) || !(d->x_max > 0.0) || !(d->step > 0.0)) {
        snprintf(err, errlen, "step data out of range: span %g m, wave speed %g m/s, x_max %g m, step %g s", d->span,
                 d->wave_speed, d->x_max, d->step);
        return -1;
    }
    {
        const double *a = sd_array(sd, TN("newmark_a"), 'f', 1, 6, 0, err, errlen);
        if (!a) return -1;
        memcpy(d->a, a, sizeof(d->a));
    }
    nfull = d->max_start_span * d->nps + d->nn;
    ndfull = d->max_start_span * d->ndps + d->nd;
    if (!(d->xn = sd_array(sd, TN("xn"), 'f', 1, d->nn, 0, err, errlen)) ||
        !(d->drop_c = sd_array(sd, TN("drop_c"), 'i', 1, d->nd, 0, err, errlen)) ||
        !(d->drop_m = sd_array(sd, TN("drop_m"), 'i', 1, d->nd, 0, err, errlen)) ||
        !(d->kj = sd_array(sd, TN("kj"), 'f', 1, d->nd, 0, err, errlen)) ||
        !(d->eb = sd_array(sd, TN("eb"), 'f', 1, d->nseg, 0, err, errlen)) ||
        !(d->Fb = sd_array(sd, TN("Fb"), 'f', 1, d->nseg, 0, err, errlen)) ||
        !(d->ks = sd_array(sd, TN("ks"), 'f', 1, d->nseg, 0, err, errlen)) ||
        !(d->zs_w_full = sd_array(sd, TN("zs_w_full"), 'f', 1, nfull, 0, err, errlen)) ||
        !(d->zs_t_full = sd_array(sd, TN("zs_t_full"), 'f', 1, nfull, 0, err, errlen)) ||
        !(d->T0_full = sd_array(sd, TN("T0_full"), 'f', 1, ndfull, 0, err, errlen)) ||
        !(d->e0_full = sd_array(sd, TN("e0_full"), 'f', 1, ndfull, 0, err, errlen)) ||
        !(d->seg0_full = sd_array(sd, TN("seg0_full"), 'i', 1, ndfull, 0, err, errlen)) ||
        !(has = sd_array(sd, TN("configs"), 'i', 1, 4, 0, err, errlen)))
        return -1;
    for (j = 0; j < d->nd; j++)
        if (d->drop_c[j] < 0 || d->drop_c[j] >= d->n || d->drop_m[j] < 0 || d->drop_m[j] >= d->n) {
            snprintf(err, errlen, "step data drop_c/drop_m of dropper %lld outside 0..%lld", (long long)j,
                     (long long)(d->n - 1));
            return -1;
        }
    for (j = 0; j < ndfull; j++)
        if (d->seg0_full[j] < -1 || d->seg0_full[j] >= d->nseg) {
            snprintf(err, errlen, "step data seg0_full[%lld] = %lld outside -1..%lld", (long long)j,
                     (long long)d->seg0_full[j], (long long)(d->nseg - 1));
            return -1;
        }
    for (j = 0; j < 4; j++)
        if (has[j] && bind_config(d, sd, tag, (int)j, err, errlen)) return -1;
    for (s = 0; s <= d->max_start_span; s++) {
        const int64_t c = 2 * (d->pinned_ends || s == 0) + (d->pinned_ends || s == d->max_start_span);
        if (!has[c]) {
            snprintf(err, errlen, "step data: no end configuration %lld for the window at first span %lld",
                     (long long)c, (long long)s);
            return -1;
        }
    }
    return 0;
}

static int bind_route(Model *m, const StepData *sd, char *err, size_t errlen) {
    FewinRoute *r = &m->r;
    RouteSizes z;
    FewinData *wins;
    double *w;
    int64_t i, j;
    uintptr_t a = (uintptr_t)((char *)m + round8(sizeof(Model)));
    if (route_sizes(sd, &z, err, errlen)) return -1;
    a += (ALIGN - a % ALIGN) % ALIGN;
    m->bytes = round8(sizeof(Model)) + ALIGN + route_words(&z) * 8u;
    memset((void *)a, 0, route_words(&z) * 8u); /* every page of the work memory faulted in here */
    wins = (FewinData *)(void *)a;
    w = (double *)(void *)a + line_words((int64_t)(((size_t)z.n_windows * sizeof(FewinData) + 7u) / 8u));
    for (i = 0; i < z.n_windows; i++) {
        char tag[16];
        snprintf(tag, sizeof(tag), "w%d:", (int)i);
        if (bind_data(&wins[i], sd, tag, err, errlen)) return -1;
        if (wins[i].step != wins[0].step) {
            snprintf(err, errlen, "step data: window %lld steps %g s, window 0 %g s", (long long)i, wins[i].step,
                     wins[0].step);
            return -1;
        }
    }
    r->n_sections = z.n_sections;
    r->n_windows = z.n_windows;
    m->route_n = z.n;
    m->route_nd = z.nd;
    r->windows = wins;
    if (!(r->sec_start = sd_array(sd, "sec_start", 'f', 1, z.n_sections, 0, err, errlen)) ||
        !(r->sec_end = sd_array(sd, "sec_end", 'f', 1, z.n_sections, 0, err, errlen)) ||
        !(r->sec_window = sd_array(sd, "sec_window", 'i', 1, z.n_sections, 0, err, errlen)) ||
        CFG_PREFIX(sd_real)(sd, "room", &m->room, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "x_start_default", &m->x_start_default, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "x_min", &m->x_min, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "x_max", &m->x_max, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "wave_speed", &m->route_c, err, errlen))
        return -1;
    for (j = 0; j < z.n_sections; j++)
        if (r->sec_window[j] < 0 || r->sec_window[j] >= z.n_windows || !(r->sec_end[j] > r->sec_start[j]) ||
            (j > 0 && !(r->sec_start[j] >= r->sec_start[j - 1]))) {
            snprintf(err, errlen, "step data: section %lld (window %lld, %g..%g m) out of order or range", (long long)j,
                     (long long)r->sec_window[j], r->sec_start[j], r->sec_end[j]);
            return -1;
        }
    r->no_wire = CFG_MAX_WIRE_HEIGHT;
    for (i = 0; i < FEWIN_MAX_OPEN; i++) {
        Fewin *s = &r->slot[i];
        const size_t ns = line_words(z.n + z.room * z.nps);
        s->u0 = w;
        s->v0 = s->u0 + ns;
        s->acc0 = s->v0 + ns;
        s->zs_w = s->acc0 + ns;
        s->zs_t = s->zs_w + line_words(z.nn);
        s->T0 = s->zs_t + line_words(z.nn);
        s->e0 = s->T0 + line_words(z.nd);
        s->seg = (int64_t *)(void *)(s->e0 + line_words(z.nd));
        s->seg0 = s->seg + line_words(z.nd);
        w = (double *)(void *)(s->seg0 + line_words(z.nd));
        s->room = z.room;
        s->d = wins[0];
        fewin_slide_reset(s, 0);
        r->slot_sec[i] = -1;
    }
    for (i = 0; i < FEWIN_MAX_OPEN; i++) { /* the step's scratch, shared */
        Fewin *s = &r->slot[i];
        s->rhs = w;
        s->p = w + line_words(z.n);
        s->q = s->p + line_words(z.n);
        s->wg = s->q + line_words(z.n);
        s->wA = s->wg + line_words(z.nd);
        s->widx = (int64_t *)(void *)(s->wA + line_words(z.nd * z.nd));
    }
    r->status = r->slot[0].widx + line_words(z.nd);
    m->w.d = wins[0];
    for (i = 0; i < z.n_windows; i++) { /* every window's step data mapped, cached, locked where permitted */
        m->w.d = wins[i];
        prefault(m, 1);
    }
    m->w.d = wins[0];
    return 0;
}

int CFG_PREFIX(model_bind)(void *mem, const StepData *sd, char *err, size_t errlen) {
    Model *m = (Model *)mem;
    FewinData *d = &m->w.d;
    double *w;
    {
        int64_t is_route;
        if (sd_int(sd, "is_route", 0, 1, &is_route, err, errlen)) return -1;
        m->is_route = (int)is_route;
    }
    if (m->is_route) return bind_route(m, sd, err, errlen);
    if (bind_data(d, sd, "", err, errlen) || CFG_PREFIX(sd_real)(sd, "room", &m->room, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "x_start_default", &m->x_start_default, err, errlen))
        return -1;
    {
        const int64_t room = slide_spans(d);
        const size_t ns = line_words(d->n + room * d->dpn * d->nps), n1 = line_words(d->n), nn1 = line_words(d->nn),
                     nd1 = line_words(d->nd);
        uintptr_t a = (uintptr_t)((char *)mem + round8(sizeof(Model)));
        a += (ALIGN - a % ALIGN) % ALIGN;
        w = (double *)(void *)a;
        m->bytes = round8(sizeof(Model)) + ALIGN + work_words(d, room) * 8u;
        memset(w, 0, work_words(d, room) * 8u); /* every page of the work memory faulted in here */
        m->w.room = room;
        m->w.u0 = w;
        m->w.v0 = m->w.u0 + ns;
        m->w.acc0 = m->w.v0 + ns;
        m->w.rhs = m->w.acc0 + ns;
        m->w.p = m->w.rhs + n1;
        m->w.q = m->w.p + n1;
        m->w.zs_w = m->w.q + n1;
        m->w.zs_t = m->w.zs_w + nn1;
        m->w.T0 = m->w.zs_t + nn1;
        m->w.e0 = m->w.T0 + nd1;
        m->w.wg = m->w.e0 + nd1;
        m->w.wA = m->w.wg + nd1;
        m->w.seg = (int64_t *)(void *)(m->w.wA + line_words(d->nd * d->nd));
        m->w.seg0 = m->w.seg + nd1;
        m->w.widx = m->w.seg0 + nd1;
        fewin_slide_reset(&m->w, 0);
    }
    prefault(m, 1);
    return 0;
}

static void outputs(const Model *m, FmuValues *v) {
    const Fewin *w = &m->w;
    const FewinData *d = &w->d;
    double z[FEWIN_MAX_CONTACTS], vz[FEWIN_MAX_CONTACTS], xi;
    int64_t k, i, node, nslack = 0;
    fewin_contact_outputs(w, z, vz);
    v->r.x_train = w->x_train;
    for (k = 0; k < CFG_LEN_contact_force; k++) {
        const int on = k < w->n_contacts;
        v->r.contact_x[k] = on ? w->x_train + w->offsets[k] : 0.0;
        v->r.contact_z[k] = on ? z[k] : 0.0;
        v->r.contact_vz[k] = on ? vz[k] : 0.0;
        v->r.contact_z2[k] = CFG_MAX_WIRE_HEIGHT; /* a line has one contact wire */
        v->r.contact_vz2[k] = 0.0;
    }
    /* support nearest to contact point 1 (round half to even, as Python's round) */
    xi = rint((w->x_train + w->offsets[0]) / d->span);
    i = (int64_t)xi;
    if (i < 0) i = 0;
    if (i > d->n_spans) i = d->n_spans;
    v->r.x_support = (double)i * d->span;
    node = (i - w->s0) * d->nps;
    v->r.uplift_support = 0.0;
    if (node >= 0 && node < d->nn && d->dw[w->cfg][node] >= 0) v->r.uplift_support = w->u[d->dw[w->cfg][node]];
    for (k = 0; k < d->nd; k++) nslack += w->seg[k] < 0;
    v->i.n_slack = (int32_t)nslack;
}

static void off_range(const FmuValues *v, double *lo, double *hi) {
    int k;
    *lo = *hi = v->r.contact_offset[0];
    for (k = 1; k < v->i.n_contacts; k++) {
        if (v->r.contact_offset[k] < *lo) *lo = v->r.contact_offset[k];
        if (v->r.contact_offset[k] > *hi) *hi = v->r.contact_offset[k];
    }
}

/* a route's outputs (route_model.py: FERouteWindowCatenary.outputs); -1 when more sections than window slots
 * would be open */
static int route_outputs(Model *m, FmuValues *v) {
    FewinRoute *r = &m->r;
    double z[FEWIN_MAX_CONTACTS], vz[FEWIN_MAX_CONTACTS], z2[FEWIN_MAX_CONTACTS], vz2[FEWIN_MAX_CONTACTS];
    int64_t k, i, nslack = 0;
    if (fewin_route_contact(r, z, vz, z2, vz2)) return -1;
    v->r.x_train = r->x_train;
    for (k = 0; k < CFG_LEN_contact_force; k++) {
        const int on = k < r->n_contacts;
        v->r.contact_x[k] = on ? r->x_train + r->offsets[k] : 0.0;
        v->r.contact_z[k] = on ? z[k] : 0.0;
        v->r.contact_vz[k] = on ? vz[k] : 0.0;
        v->r.contact_z2[k] = on ? z2[k] : CFG_MAX_WIRE_HEIGHT;
        v->r.contact_vz2[k] = on ? vz2[k] : 0.0;
    }
    v->r.x_support = v->r.uplift_support = 0.0;
    for (i = 0; i < FEWIN_MAX_OPEN; i++) {
        const Fewin *w = &r->slot[i];
        const int64_t j = r->slot_sec[i];
        if (j < 0) continue;
        for (k = 0; k < w->d.nd; k++) nslack += w->seg[k] < 0;
        if (j == r->assign[0][0]) { /* the support nearest to contact point 1 on its wire 1's section */
            const FewinData *d = &w->d;
            int64_t s = (int64_t)rint((r->x_train + r->offsets[0] - r->sec_start[j]) / d->span), node;
            if (s < 0) s = 0;
            if (s > d->n_spans) s = d->n_spans;
            node = (s - w->s0) * d->nps;
            v->r.x_support = (double)s * d->span + r->sec_start[j];
            if (node >= 0 && node < d->nn && d->dw[w->cfg][node] >= 0) v->r.uplift_support = w->u[d->dw[w->cfg][node]];
        }
    }
    v->i.n_slack = (int32_t)nslack;
    return 0;
}

static int route_start(Model *m, FmuValues *v, char *err, size_t errlen) {
    FewinRoute *r = &m->r;
    double lo, hi, x0, room = m->room > 0.0 ? m->room : 0.0;
    int64_t k, i;
    off_range(v, &lo, &hi);
    if (hi - lo > room) {
        snprintf(err, errlen, "contact points %.3f m apart do not fit one window of this build (every trailing contact "
                 "point keeps 1.5 spans of window behind itself), so the spread may be %.1f m; build it for these "
                 "contact points (n_contacts and contact[k].offset set at build time: the window grows behind for "
                 "them)", hi - lo, room);
        return -1;
    }
    if (!(v->r.speed >= 0.0 && v->r.speed < m->route_c)) {
        snprintf(err, errlen, "speed = %g m/s must be finite, >= 0 (the window moves forward only) and below the "
                 "lowest wave speed of the route's sections %.4g m/s", v->r.speed, m->route_c);
        return -1;
    }
    x0 = v->r.x_start < 0 ? m->x_start_default : v->r.x_start;
    for (k = 0; k < v->i.n_contacts; k++) {
        const double x = x0 + v->r.contact_offset[k];
        if (!(x >= m->x_min - 1e-9 && x <= m->x_max + 1e-9)) {
            snprintf(err, errlen, "contact point %lld at x = %.3f m at the start is outside [%g, %g] m: a run on the "
                     "build's route stays between its first support and the last span of its last section",
                     (long long)(k + 1), x, m->x_min, m->x_max);
            return -1;
        }
    }
    for (i = 0; i < FEWIN_MAX_OPEN; i++) {
        fewin_route_clear(&r->slot[i]);
        r->slot_sec[i] = -1;
        r->dirty[i] = r->rest[i] = 0;
    }
    for (k = 0; k < r->n_sections; k++) r->status[k] = FEWIN_NOT_ENTERED;
    r->first = r->entries = r->unconverged = r->nonfinite = 0;
    r->warm_sec = -1;
    r->warm_done = 0;
    r->n_contacts = v->i.n_contacts;
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) r->offsets[k] = k < r->n_contacts ? v->r.contact_offset[k] : 0.0;
    r->off_max = hi;
    r->x_train = x0;
    r->time = 0.0;
    r->speed = v->r.speed;
    if (route_outputs(m, v)) {
        snprintf(err, errlen, "more than %d sections under the contact points at the start", FEWIN_MAX_OPEN);
        return -1;
    }
    for (i = 0; i < FEWIN_MAX_OPEN; i++) /* the step's code loaded and its data in the cache for the first step */
        if (r->slot_sec[i] >= 0) fewin_warm(&r->slot[i], WARM_STEPS);
    return 0;
}

static int route_advance(Model *m, FmuValues *v, long n_sub) {
    FewinRoute *r = &m->r;
    const double speed = v->r.speed, h = r->windows[0].step;
    int64_t k, bad;
    if (!isfinite(speed) || speed < 0.0) return ERR_SPEED;
    if (speed >= m->route_c) return ERR_WAVE_SPEED;
    for (k = 0; k < r->n_contacts; k++) {
        if (!isfinite(v->r.contact_force[k])) return ERR_FORCE + (int)k;
        if (!isfinite(v->r.contact_force2[k])) return ERR_FORCE2 + (int)k;
    }
    if (r->x_train + r->off_max + (double)n_sub * speed * h > m->x_max + 1e-9) return ERR_END;
    bad = fewin_route_advance(r, (int64_t)n_sub, speed, v->r.contact_force, v->r.contact_force2);
    if (bad < 0) return ERR_FORCE2 + (int)(-1 - bad);
    if (r->nonfinite) return ERR_NOT_FINITE;
    return route_outputs(m, v) ? ERR_SLOTS : 0;
}

int CFG_PREFIX(model_start)(void *model, FmuValues *v, char *err, size_t errlen) {
    Model *m = (Model *)model;
    Fewin *w = &m->w;
    const FewinData *d = &w->d;
    double lo, hi, x0, room = m->room > 0.0 ? m->room : 0.0;
    int64_t k;
    if (m->is_route) return route_start(m, v, err, errlen);
    off_range(v, &lo, &hi);
    if (d->max_start_span > 0 && hi - lo > room) {
        snprintf(err, errlen,
                 "contact points %.3f m apart do not fit one window of this build (%lld span(s) behind the leading "
                 "contact point's span; every other contact point must keep 1.5 spans of window behind itself), so "
                 "the spread may be %.1f m; build it for these contact points (n_contacts and contact[k].offset set "
                 "at build time: the window grows behind for them)",
                 hi - lo, (long long)d->spans_behind, room);
        return -1;
    }
    x0 = v->r.x_start < 0 ? m->x_start_default : v->r.x_start;
    for (k = 0; k < v->i.n_contacts; k++) {
        const double x = x0 + v->r.contact_offset[k];
        if (!(x >= 0.0 && x <= d->x_max + 1e-9)) {
            snprintf(err, errlen,
                     "contact point %lld at x = %.3f m at the start is outside [0, %.1f] m: the build's line is a "
                     "%lld-span section and a run must stay between its first support and the start of its last span",
                     (long long)(k + 1), x, d->x_max, (long long)d->n_spans);
            return -1;
        }
    }
    fewin_slide_reset(w, 0);
    memset(w->u, 0, (size_t)d->n * sizeof(double));
    memset(w->v, 0, (size_t)d->n * sizeof(double));
    memset(w->acc, 0, (size_t)d->n * sizeof(double));
    w->n_contacts = v->i.n_contacts;
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        w->offsets[k] = k < w->n_contacts ? v->r.contact_offset[k] : 0.0;
        w->forces[k] = 0.0;
        w->xc[k] = 0.0;
    }
    w->off_max = hi;
    w->x_train = x0;
    w->time = 0.0;
    w->speed = v->r.speed;
    w->shifts = 0;
    w->unconverged = 0;
    fewin_place(w, fewin_start_span(w, x0 + hi));
    for (k = 0; k < d->nd; k++) w->seg[k] = w->seg0[k];
    fewin_warm(w, WARM_STEPS); /* the step's code loaded and its data in the cache for the first step */
    outputs(m, v);
    return 0;
}

int CFG_PREFIX(model_advance)(void *model, FmuValues *v, long n_sub) {
    Model *m = (Model *)model;
    Fewin *w = &m->w;
    const FewinData *d = &w->d;
    const double speed = v->r.speed;
    int64_t k;
    if (m->is_route) return route_advance(m, v, n_sub);
    if (!isfinite(speed) || speed < 0.0) return ERR_SPEED;
    if (speed >= d->wave_speed) return ERR_WAVE_SPEED;
    for (k = 0; k < w->n_contacts; k++)
        if (!isfinite(v->r.contact_force[k])) return ERR_FORCE + (int)k;
    if (w->x_train + w->off_max + (double)n_sub * (speed * d->step) > d->x_max + 1e-9) return ERR_END;
    fewin_advance(w, (int64_t)n_sub, speed, v->r.contact_force);
    if (w->nonfinite) return ERR_NOT_FINITE;
    outputs(m, v);
    return 0;
}

void CFG_PREFIX(model_explain)(const void *model, const FmuValues *v, int code, double t, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    const FewinData *d = &m->w.d;
    if (code == ERR_SPEED)
        snprintf(err, errlen, "speed = %g m/s: must be finite and >= 0 (the window moves forward only)", v->r.speed);
    else if (code == ERR_WAVE_SPEED)
        snprintf(err, errlen,
                 "speed = %g m/s: must stay below the contact wire's wave speed sqrt(T / rho A) = %.4g m/s", v->r.speed,
                 d->wave_speed);
    else if (code == ERR_WAVE_SPEED && m->is_route)
        snprintf(err, errlen, "speed = %g m/s: must stay below the lowest wave speed of the route's sections %.4g m/s",
                 v->r.speed, m->route_c);
    else if (code == ERR_END && m->is_route)
        snprintf(err, errlen,
                 "the leading contact point would pass x = %g m after t = %g s (x_train %.3f m, speed %g m/s): a run on "
                 "the build's route stays before the last span of its last section", m->x_max, t, m->r.x_train,
                 v->r.speed);
    else if (code == ERR_SLOTS)
        snprintf(err, errlen, "more than %d sections under the contact points after t = %g s", FEWIN_MAX_OPEN, t);
    else if (code >= ERR_FORCE2 && code < ERR_FORCE2 + FEWIN_MAX_CONTACTS)
        snprintf(err, errlen, "contact[%d].force2 = %g N: finite, and 0 where one contact wire only reaches the contact "
                 "point (contact[%d].z2 = %g m)", code - ERR_FORCE2 + 1, v->r.contact_force2[code - ERR_FORCE2],
                 code - ERR_FORCE2 + 1, v->r.contact_z2[code - ERR_FORCE2]);
    else if (code == ERR_END)
        snprintf(err, errlen,
                 "the leading contact point would pass x = %.1f m after t = %g s (x_train %.3f m, speed %g m/s): the "
                 "build's line is a %lld-span section and a run must stay before the start of its last span",
                 d->x_max, t, m->w.x_train, v->r.speed, (long long)d->n_spans);
    else if (code >= ERR_FORCE && code < ERR_FORCE + FEWIN_MAX_CONTACTS)
        snprintf(err, errlen, "contact[%d].force = %g N: contact forces must be finite", code - ERR_FORCE + 1,
                 v->r.contact_force[code - ERR_FORCE]);
    else if (code == ERR_NOT_FINITE)
        snprintf(err, errlen, "the FE state is no longer finite after t = %g s (speed %g m/s, contact[1].force %g N)",
                 t, v->r.speed, v->r.contact_force[0]);
    else
        snprintf(err, errlen, "model error %d", code);
}

/* state: s0, shifts, unconverged, time, x_train, speed, n_contacts, offsets[4], forces[4], u, v, acc (n), seg (nd) */
#define HEAD (7u + 2u * FEWIN_MAX_CONTACTS)

/* a route's state: x_train, time, speed, n_contacts, unconverged, entries, first, offsets[4], assign[4][2],
 * slot_sec[4], the sections' status, then every slot: s0, shifts, unconverged, time, x_train, speed, u, v, acc
 * (route_n each, its window's n used), seg (route_nd, its window's nd used); a free slot all 0 */
#define RHEAD (7u + 3u * FEWIN_MAX_CONTACTS + FEWIN_MAX_OPEN)
#define RSLOT 6u

static size_t route_slot_doubles(const Model *m) { return RSLOT + 3u * (size_t)m->route_n + (size_t)m->route_nd; }

static size_t route_state_doubles(const Model *m) {
    return RHEAD + (size_t)m->r.n_sections + FEWIN_MAX_OPEN * route_slot_doubles(m);
}

size_t CFG_PREFIX(model_state_doubles)(const void *model) {
    const FewinData *d = &((const Model *)model)->w.d;
    if (((const Model *)model)->is_route) return route_state_doubles((const Model *)model);
    return HEAD + 3u * (size_t)d->n + (size_t)d->nd;
}

/* the slot's u, v, acc wherever they have slid to, and its segments */
static void route_save(const Model *m, double *out) {
    const FewinRoute *r = &m->r;
    const size_t ns = route_slot_doubles(m), nm = (size_t)m->route_n;
    double *sl = out + RHEAD + (size_t)r->n_sections;
    int64_t i, k;
    memset(out, 0, route_state_doubles(m) * sizeof(double));
    out[0] = r->x_train;
    out[1] = r->time;
    out[2] = r->speed;
    out[3] = (double)r->n_contacts;
    out[4] = (double)r->unconverged;
    out[5] = (double)r->entries;
    out[6] = (double)r->first;
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        out[7 + k] = r->offsets[k];
        out[7 + FEWIN_MAX_CONTACTS + 2 * k] = (double)r->assign[k][0];
        out[8 + FEWIN_MAX_CONTACTS + 2 * k] = (double)r->assign[k][1];
    }
    for (i = 0; i < FEWIN_MAX_OPEN; i++) out[7 + 3 * FEWIN_MAX_CONTACTS + i] = (double)r->slot_sec[i];
    for (k = 0; k < r->n_sections; k++) out[RHEAD + (size_t)k] = (double)r->status[k];
    for (i = 0; i < FEWIN_MAX_OPEN; i++, sl += ns) {
        const Fewin *w = &r->slot[i];
        const size_t n = (size_t)w->d.n;
        if (r->slot_sec[i] < 0) continue;
        sl[0] = (double)w->s0;
        sl[1] = (double)w->shifts;
        sl[2] = (double)w->unconverged;
        sl[3] = w->time;
        sl[4] = w->x_train;
        sl[5] = w->speed;
        memcpy(sl + RSLOT, w->u, n * sizeof(double));
        memcpy(sl + RSLOT + nm, w->v, n * sizeof(double));
        memcpy(sl + RSLOT + 2 * nm, w->acc, n * sizeof(double));
        for (k = 0; k < w->d.nd; k++) sl[RSLOT + 3 * nm + (size_t)k] = (double)w->seg[k];
    }
}

/* every slot cleared (a free slot is at rest), the saved ones bound to their sections' windows and loaded */
static void route_load(Model *m, const double *in) {
    FewinRoute *r = &m->r;
    const size_t ns = route_slot_doubles(m), nm = (size_t)m->route_n;
    const double *sl = in + RHEAD + (size_t)r->n_sections;
    int64_t i, k;
    r->x_train = in[0];
    r->time = in[1];
    r->speed = in[2];
    r->n_contacts = (int64_t)in[3];
    r->unconverged = (int64_t)in[4];
    r->entries = (int64_t)in[5];
    r->first = (int64_t)in[6];
    r->off_max = in[7];
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        r->offsets[k] = in[7 + k];
        if (k < r->n_contacts && r->offsets[k] > r->off_max) r->off_max = r->offsets[k];
        r->assign[k][0] = (int64_t)in[7 + FEWIN_MAX_CONTACTS + 2 * k];
        r->assign[k][1] = (int64_t)in[8 + FEWIN_MAX_CONTACTS + 2 * k];
    }
    for (k = 0; k < r->n_sections; k++) r->status[k] = (int64_t)in[RHEAD + (size_t)k];
    r->warm_sec = -1;
    r->warm_done = 0;
    r->nonfinite = 0;
    for (i = 0; i < FEWIN_MAX_OPEN; i++, sl += ns) {
        Fewin *w = &r->slot[i];
        const int64_t j = (int64_t)in[7 + 3 * FEWIN_MAX_CONTACTS + i];
        size_t n;
        fewin_route_clear(w);
        r->dirty[i] = r->rest[i] = 0; /* a restored window steps (from rest too: the same zeros) */
        r->slot_sec[i] = j;
        if (j < 0) continue;
        w->d = r->windows[r->sec_window[j]];
        n = (size_t)w->d.n;
        w->n_contacts = r->n_contacts;
        for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
            w->offsets[k] = r->offsets[k];
            w->forces[k] = w->xc[k] = 0.0;
        }
        w->off_max = r->off_max;
        fewin_place(w, (int64_t)sl[0]);
        w->shifts = (int64_t)sl[1];
        w->unconverged = (int64_t)sl[2];
        w->time = sl[3];
        w->x_train = sl[4];
        w->speed = sl[5];
        w->nonfinite = 0;
        memcpy(w->u, sl + RSLOT, n * sizeof(double));
        memcpy(w->v, sl + RSLOT + nm, n * sizeof(double));
        memcpy(w->acc, sl + RSLOT + 2 * nm, n * sizeof(double));
        for (k = 0; k < w->d.nd; k++) w->seg[k] = (int64_t)sl[RSLOT + 3 * nm + (size_t)k];
    }
}

void CFG_PREFIX(model_state_save)(const void *model, double *out) {
    const Fewin *w = &((const Model *)model)->w;
    const size_t n = (size_t)w->d.n;
    int64_t k;
    if (((const Model *)model)->is_route) {
        route_save((const Model *)model, out);
        return;
    }
    out[0] = (double)w->s0;
    out[1] = (double)w->shifts;
    out[2] = (double)w->unconverged;
    out[3] = w->time;
    out[4] = w->x_train;
    out[5] = w->speed;
    out[6] = (double)w->n_contacts;
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        out[7 + k] = w->offsets[k];
        out[7 + FEWIN_MAX_CONTACTS + k] = w->forces[k];
    }
    memcpy(out + HEAD, w->u, n * sizeof(double));
    memcpy(out + HEAD + n, w->v, n * sizeof(double));
    memcpy(out + HEAD + 2 * n, w->acc, n * sizeof(double));
    for (k = 0; k < w->d.nd; k++) out[HEAD + 3 * n + (size_t)k] = (double)w->seg[k];
}

static int whole(double x, double lo, double hi) { return x >= lo && x <= hi && x == floor(x); }

/* u, v, acc of window d (n values each, `stride` apart) within what a wire reaches: deflections and slopes
 * within |z| <= CFG_MAX_WIRE_HEIGHT (a slope of 5 is 79 degrees, beyond any wire); rates within
 * CFG_MAX_WIRE_VELOCITY, a slope's rate within twice that over the shortest element; an acceleration changes
 * a rate by at most twice its bound in one internal step. `who` names the window in the message. */
static int check_motion(const FewinData *d, const double *in, size_t stride, const char *who, char *err,
                        size_t errlen) {
    const char *what[3] = {"displacement u", "velocity v", "acceleration acc"}, *sym[3] = {"u", "v", "acc"};
    const size_t n = (size_t)d->n;
    double h_min = d->span, bound[3];
    size_t i;
    for (i = 1; i < (size_t)d->nn; i++)
        if (d->xn[i] - d->xn[i - 1] > 0.0 && d->xn[i] - d->xn[i - 1] < h_min) h_min = d->xn[i] - d->xn[i - 1];
    bound[0] = CFG_MAX_WIRE_HEIGHT;
    bound[1] = CFG_MAX_WIRE_VELOCITY * (2.0 / h_min > 1.0 ? 2.0 / h_min : 1.0);
    bound[2] = 2.0 * bound[1] / d->step;
    for (i = 0; i < 3 * n; i++) {
        const double x = in[(i / n) * stride + i % n];
        if (!(fabs(x) <= bound[i / n])) {
            snprintf(err, errlen, "the FMU state's %s%s[%d] = %g is beyond what the wire reaches (|%s| <= %g)", who,
                     what[i / n], (int)(i % n), x, sym[i / n], bound[i / n]);
            return -1;
        }
    }
    return 0;
}

/* the droppers' law segments of window d */
static int check_segments(const FewinData *d, const double *in, const char *who, char *err, size_t errlen) {
    int64_t k;
    for (k = 0; k < d->nd; k++)
        if (!whole(in[k], -1.0, (double)(d->nseg - 1))) {
            snprintf(err, errlen, "the FMU state's %sdropper %d law segment %g is not a whole number in -1..%lld", who,
                     (int)k + 1, in[k], (long long)(d->nseg - 1));
            return -1;
        }
    return 0;
}

#define REFUSE(...) return (snprintf(err, errlen, __VA_ARGS__), -1)

/* a route's head: its clock and counters within a run, its contact points those of its variables, inside the
 * route and within the spread its windows hold */
static int route_check_head(const Model *m, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const FewinRoute *r = &m->r;
    const double steps = floor(in[1] / r->windows[0].step + 0.5) + 1.0, ns = (double)r->n_sections;
    double lo, hi;
    int64_t k;
    if (!(in[1] >= 0.0 && in[1] <= CFG_MAX_RUN_TIME))
        REFUSE("the FMU state's model time %g s is not in [0, %g] s", in[1], CFG_MAX_RUN_TIME);
    if (!whole(in[4], 0.0, steps) || !whole(in[5], 0.0, ns) || !whole(in[6], 0.0, ns))
        REFUSE("the FMU state's unconverged-step count %g, entry count %g or first open section %g is not a whole "
               "number within a run (0..%.0f steps in %g s; 0..%lld sections)", in[4], in[5], in[6], steps, in[1],
               (long long)r->n_sections);
    if (in[3] != (double)v->i.n_contacts || in[0] != v->r.x_train)
        REFUSE("the FMU state's n_contacts %g and x_train %g m disagree with its variables (%d, %g m)", in[3], in[0],
               (int)v->i.n_contacts, v->r.x_train);
    for (k = 0; k < v->i.n_contacts; k++) {
        const double x = in[0] + in[7 + k];
        if (in[7 + k] != v->r.contact_offset[k])
            REFUSE("the FMU state's contact[%d].offset %g m disagrees with its variable (%g m)", (int)k + 1, in[7 + k],
                   v->r.contact_offset[k]);
        if (!(x >= m->x_min - 1e-9 && x <= m->x_max + 1e-9))
            REFUSE("the FMU state puts contact point %d at x = %g m, outside the route [%g, %g] m", (int)k + 1, x,
                   m->x_min, m->x_max);
    }
    off_range(v, &lo, &hi);
    if (hi - lo > (m->room > 0.0 ? m->room : 0.0))
        REFUSE("the FMU state's contact points spread over %g m, more than this build's windows hold (%g m)", hi - lo,
               m->room);
    if (!(in[2] >= 0.0 && in[2] < m->route_c))
        REFUSE("the FMU state's speed %g m/s is not in [0, %g) m/s", in[2], m->route_c);
    return 0;
}

/* the sections' status, the slots' sections and the wires' assignment agree: sections before the first open one
 * have left, every slot's section is open and in one slot only, every open section has a slot, a wire is an open
 * section's or none */
static int route_check_sections(const Model *m, const double *in, char *err, size_t errlen) {
    const FewinRoute *r = &m->r;
    const double *slot = in + 7 + 3 * FEWIN_MAX_CONTACTS, *status = in + RHEAD;
    int64_t i, k, open = 0, held = 0;
    for (k = 0; k < r->n_sections; k++) {
        if (!whole(status[k], FEWIN_NOT_ENTERED, FEWIN_LEFT) || (k < (int64_t)in[6] && status[k] != FEWIN_LEFT))
            REFUSE("the FMU state's section %lld status %g is not one of 0 (not entered), 1 (open), 2 (left), or the "
                   "section is before the first open one (%g) and has not left", (long long)k, status[k], in[6]);
        open += status[k] == FEWIN_OPEN;
    }
    for (i = 0; i < FEWIN_MAX_OPEN; i++) {
        if (!whole(slot[i], -1.0, (double)(r->n_sections - 1)))
            REFUSE("the FMU state's window slot %lld holds section %g, not -1 (free) or a section 0..%lld", (long long)i,
                   slot[i], (long long)(r->n_sections - 1));
        if (slot[i] < 0) continue;
        held++;
        for (k = 0; k < i; k++)
            if (slot[k] == slot[i]) REFUSE("the FMU state holds section %g in two window slots", slot[i]);
        if (status[(int64_t)slot[i]] != FEWIN_OPEN)
            REFUSE("the FMU state's window slot %lld holds section %g, which is not open", (long long)i, slot[i]);
    }
    if (held != open) REFUSE("the FMU state has %lld open sections and %lld windows", (long long)open, (long long)held);
    for (k = 0; k < 2 * FEWIN_MAX_CONTACTS; k++) {
        const double j = in[7 + FEWIN_MAX_CONTACTS + k];
        if (!whole(j, -1.0, (double)(r->n_sections - 1)) || (j >= 0 && status[(int64_t)j] != FEWIN_OPEN))
            REFUSE("the FMU state puts wire %d of contact point %d on section %g, which is not open", (int)(k % 2) + 1,
                   (int)(k / 2) + 1, j);
    }
    return 0;
}

/* each open section's window: its first span, counters, clock and motion those of a run on that section */
static int route_check_slots(const Model *m, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const FewinRoute *r = &m->r;
    const size_t ns = route_slot_doubles(m), nm = (size_t)m->route_n;
    const double *slot = in + 7 + 3 * FEWIN_MAX_CONTACTS, *sl = in + RHEAD + (size_t)r->n_sections;
    char who[48];
    int64_t i, k;
    for (i = 0; i < FEWIN_MAX_OPEN; i++, sl += ns) {
        const int64_t j = (int64_t)slot[i];
        const FewinData *d;
        if (j < 0) continue;
        d = &r->windows[r->sec_window[j]];
        if (!whole(sl[0], 0.0, (double)d->max_start_span) || !whole(sl[1], 0.0, sl[0]) ||
            !whole(sl[2], 0.0, floor(sl[3] / d->step + 0.5) + 1.0) || !(sl[3] >= 0.0 && sl[3] <= in[1] + 1e-9))
            REFUSE("the FMU state's window of section %lld: first span %g (a whole number in 0..%lld), shift count %g "
                   "(0..first span), unconverged steps %g or time %g s (0..%g s) out of range", (long long)j, sl[0],
                   (long long)d->max_start_span, sl[1], sl[2], sl[3], in[1]);
        if (fabs(sl[4] - (in[0] - r->sec_start[j])) > 1e-6 || sl[5] != in[2])
            REFUSE("the FMU state's window of section %lld is at x_train %g m, speed %g m/s; the route at %g m from the "
                   "section's first support, %g m/s", (long long)j, sl[4], sl[5], in[0] - r->sec_start[j], in[2]);
        for (k = 0; k < v->i.n_contacts; k++) {
            const double x = in[0] + in[7 + k] - r->sec_start[j], s = x - sl[0] * d->span;
            if (x >= -FEWIN_EDGE && x <= r->sec_end[j] - r->sec_start[j] + FEWIN_EDGE &&
                !(s >= -FEWIN_EDGE && s <= d->xn[d->nn - 1] + FEWIN_EDGE))
                REFUSE("the FMU state puts contact point %d of section %lld at %g m from its first support, outside its "
                       "window [%g, %g] m", (int)k + 1, (long long)j, x, sl[0] * d->span,
                       sl[0] * d->span + d->xn[d->nn - 1]);
        }
        snprintf(who, sizeof(who), "section %lld window's ", (long long)j);
        if (check_motion(d, sl + RSLOT, nm, who, err, errlen) || check_segments(d, sl + RSLOT + 3 * nm, who, err, errlen))
            return -1;
    }
    return 0;
}

static int route_check(const Model *m, const FmuValues *v, const double *in, char *err, size_t errlen) {
    if (v->i.n_slack < 0 || v->i.n_slack > FEWIN_MAX_OPEN * m->route_nd)
        REFUSE("the FMU state's n_slack = %d is not a count of the open windows' droppers", (int)v->i.n_slack);
    return route_check_head(m, v, in, err, errlen) || route_check_sections(m, in, err, errlen) ||
                   route_check_slots(m, v, in, err, errlen)
               ? -1
               : 0;
}

#undef REFUSE

int CFG_PREFIX(model_state_check)(const void *model, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    const FewinData *d = &m->w.d;
    const size_t n = (size_t)d->n;
    double s0, lo, hi;
    int64_t k;
    if (m->is_route) return route_check(m, v, in, err, errlen);
    s0 = in[0];
    if (!whole(s0, 0.0, (double)d->max_start_span)) {
        snprintf(err, errlen, "the FMU state's window first span %g is not a whole number in 0..%lld", s0,
                 (long long)d->max_start_span);
        return -1;
    }
    /* a run starts at time 0 and lasts at most CFG_MAX_RUN_TIME; the window shifts forward one span at
     * a time from a first span >= 0; a step converges or not once */
    if (!(in[3] >= 0.0 && in[3] <= CFG_MAX_RUN_TIME)) {
        snprintf(err, errlen, "the FMU state's model time %g s is not in [0, %g] s", in[3], CFG_MAX_RUN_TIME);
        return -1;
    }
    if (!whole(in[1], 0.0, s0) || !whole(in[2], 0.0, floor(in[3] / d->step + 0.5) + 1.0)) {
        snprintf(err, errlen, "the FMU state's shift count %g or unconverged-step count %g is not a whole number "
                 "within a run (shifts 0..%g from first span %g; unconverged steps 0..%.0f in %g s)",
                 in[1], in[2], s0, s0, floor(in[3] / d->step + 0.5) + 1.0, in[3]);
        return -1;
    }
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++)
        if (!(fabs(in[7 + FEWIN_MAX_CONTACTS + k]) <= CFG_MAX_CONTACT_FORCE)) {
            snprintf(err, errlen, "the FMU state's contact[%d] force %g N is beyond the input's range |force| <= %g N",
                     (int)k + 1, in[7 + FEWIN_MAX_CONTACTS + k], CFG_MAX_CONTACT_FORCE);
            return -1;
        }
    if (check_motion(d, in + HEAD, n, "", err, errlen)) return -1;
    if (v->i.n_slack < 0 || v->i.n_slack > d->nd) {
        snprintf(err, errlen, "the FMU state's n_slack = %d is not a count of this window's %lld droppers",
                 (int)v->i.n_slack, (long long)d->nd);
        return -1;
    }
    if (in[6] != (double)v->i.n_contacts || in[4] != v->r.x_train) {
        snprintf(err, errlen, "the FMU state's n_contacts %g and x_train %g m disagree with its variables (%d, %g m)",
                 in[6], in[4], (int)v->i.n_contacts, v->r.x_train);
        return -1;
    }
    for (k = 0; k < v->i.n_contacts; k++)
        if (in[7 + k] != v->r.contact_offset[k]) {
            snprintf(err, errlen, "the FMU state's contact[%d].offset %g m disagrees with its variable (%g m)",
                     (int)k + 1, in[7 + k], v->r.contact_offset[k]);
            return -1;
        }
    off_range(v, &lo, &hi);
    if (d->max_start_span > 0 && hi - lo > (m->room > 0.0 ? m->room : 0.0)) {
        snprintf(err, errlen, "the FMU state's contact points spread over %g m, more than this window holds (%g m)",
                 hi - lo, m->room);
        return -1;
    }
    if (!(in[5] >= 0.0 && in[5] < d->wave_speed)) {
        snprintf(err, errlen, "the FMU state's speed %g m/s is not in [0, %g) m/s", in[5], d->wave_speed);
        return -1;
    }
    for (k = 0; k < v->i.n_contacts; k++) {
        const double x = in[4] + v->r.contact_offset[k], s = x - s0 * d->span;
        if (!(x >= 0.0 && x <= d->x_max + 1e-9 && s >= 0.0 && s <= d->xn[d->nn - 1])) {
            snprintf(err, errlen,
                     "the FMU state puts contact point %d at x = %g m, outside the window [%g, %g] m or the line "
                     "[0, %g] m", (int)k + 1, x, s0 * d->span, s0 * d->span + d->xn[d->nn - 1], d->x_max);
            return -1;
        }
    }
    return check_segments(d, in + HEAD + 3 * n, "", err, errlen);
}

void CFG_PREFIX(model_state_load)(void *model, const double *in) {
    Fewin *w = &((Model *)model)->w;
    const size_t n = (size_t)w->d.n;
    int64_t k;
    if (((Model *)model)->is_route) {
        route_load((Model *)model, in);
        return;
    }
    fewin_place(w, (int64_t)in[0]);
    fewin_slide_reset(w, 0);
    w->shifts = (int64_t)in[1];
    w->unconverged = (int64_t)in[2];
    w->time = in[3];
    w->x_train = in[4];
    w->speed = in[5];
    w->n_contacts = (int64_t)in[6];
    w->off_max = in[7];
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        w->offsets[k] = in[7 + k];
        w->forces[k] = in[7 + FEWIN_MAX_CONTACTS + k];
        if (k < w->n_contacts && w->offsets[k] > w->off_max) w->off_max = w->offsets[k];
    }
    memcpy(w->u, in + HEAD, n * sizeof(double));
    memcpy(w->v, in + HEAD + n, n * sizeof(double));
    memcpy(w->acc, in + HEAD + 2 * n, n * sizeof(double));
    for (k = 0; k < w->d.nd; k++) w->seg[k] = (int64_t)in[HEAD + 3 * n + (size_t)k];
}
