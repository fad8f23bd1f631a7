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
#include "fmu_model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#if CFG_LEN_contact_force > FEWIN_MAX_CONTACTS
#error "the port table has more contact points than the step core holds (FEWIN_MAX_CONTACTS)"
#endif

/* error codes of model_advance */
enum { ERR_SPEED = 1, ERR_WAVE_SPEED, ERR_END, ERR_NOT_FINITE, ERR_FORCE /* + contact index */ };

typedef struct {
    Fewin w;
    double room;            /* m, largest spread of the contact points (trailing margin of the window) */
    double x_start_default; /* m, where a negative x_start puts the train (two spans into the line) */
    size_t bytes;           /* of this model's memory, Model and work */
    unsigned sink;          /* the bytes read when the step data are brought into the cache */
} Model;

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

static int sd_int(const StepData *sd, const char *name, long lo, long hi, int64_t *out, char *err, size_t errlen) {
    int v;
    if (CFG_PREFIX(sd_count)(sd, name, lo, hi, &v, err, errlen)) return -1;
    *out = v;
    return 0;
}

static int read_sizes(FewinData *d, const StepData *sd, char *err, size_t errlen) {
    if (sd_int(sd, "n", 8, 10000000, &d->n, err, errlen) || sd_int(sd, "nn", 2, 2500000, &d->nn, err, errlen) ||
        sd_int(sd, "nd", 0, 100000, &d->nd, err, errlen) || sd_int(sd, "nps", 1, 2500000, &d->nps, err, errlen) ||
        sd_int(sd, "ndps", 0, 100000, &d->ndps, err, errlen))
        return -1;
    if (d->n != 4 * d->nn || d->nn < 2 * d->nps || d->nd < d->ndps || d->n < 4 * d->nps + FEWIN_BW + 1) {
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
    return 3u * line_words(d->n + room * 4 * d->nps) + 3u * line_words(d->n) + 2u * line_words(d->nn) +
           6u * line_words(d->nd) + line_words(d->nd * d->nd);
}

size_t CFG_PREFIX(model_bytes)(const StepData *sd, char *err, size_t errlen) {
    FewinData d;
    int64_t mss;
    memset(&d, 0, sizeof(d));
    if (read_sizes(&d, sd, err, errlen) || sd_int(sd, "max_start_span", 0, 100000, &mss, err, errlen)) return 0;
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
    const size_t n = (size_t)d->n, nd = (size_t)d->nd, nn = (size_t)d->nn, w6 = FEWIN_BW + 1, F = sizeof(double),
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
             touch(d->tw_L[c], w6 * n * F, lock) + touch(d->tw_iface[c], 125 * F, lock) + touch(d->Z[c], nd * n * F, lock) +
             touch(d->G[c], nd * nd * F, lock) + touch(d->dw[c], nn * I, lock) + touch(d->dt[c], nn * I, lock) +
             touch(d->z_lo[c], nd * I, lock) + touch(d->z_hi[c], nd * I, lock) +
             touch(d->rb_span[c], n / (size_t)(4 * d->nps) * I, lock);
    }
    m->sink = s;
}

static int bind_config(FewinData *d, const StepData *sd, int c, char *err, size_t errlen) {
    char name[SD_NAME_BYTES];
    const int64_t n = d->n, nd = d->nd, nn = d->nn;
#define NAME(s) (snprintf(name, sizeof(name), "%s%s", CONFIG_TAGS[c], s), name)
    const int64_t P = 4 * d->nps, nspan = n / P;
    if (sd_int(sd, NAME("rb_n"), 1, 10000000, &d->rb_n[c], err, errlen)) return -1;
    if (!(d->rb_M[c] = sd_array(sd, NAME("rb_M"), 'f', 2, FEWIN_BW + 1, d->rb_n[c], err, errlen)) ||
        !(d->rb_K[c] = sd_array(sd, NAME("rb_K"), 'f', 2, FEWIN_BW + 1, d->rb_n[c], err, errlen)) ||
        !(d->rb_c[c] = sd_array(sd, NAME("rb_c"), 'f', 1, d->rb_n[c], 0, err, errlen)) ||
        !(d->rb_span[c] = sd_array(sd, NAME("rb_span"), 'i', 1, nspan, 0, err, errlen)) ||
        !(d->tw_L[c] = sd_array(sd, NAME("tw_L"), 'f', 2, n, FEWIN_BW + 1, err, errlen)) ||
        !(d->tw_iface[c] = sd_array(sd, NAME("tw_iface"), 'f', 1, 5 * FEWIN_BW * FEWIN_BW, 0, err, errlen)) ||
        sd_int(sd, NAME("tw_m"), FEWIN_BW, 5000000, &d->tw_m[c], err, errlen) ||
        !(d->Z[c] = sd_array(sd, NAME("Z"), 'f', 2, nd, n, err, errlen)) ||
        !(d->G[c] = sd_array(sd, NAME("G"), 'f', 2, nd, nd, err, errlen)) ||
        !(d->z_lo[c] = sd_array(sd, NAME("z_lo"), 'i', 1, nd, 0, err, errlen)) ||
        !(d->z_hi[c] = sd_array(sd, NAME("z_hi"), 'i', 1, nd, 0, err, errlen)) ||
        !(d->dw[c] = sd_array(sd, NAME("dw"), 'i', 1, nn, 0, err, errlen)) ||
        !(d->dt[c] = sd_array(sd, NAME("dt"), 'i', 1, nn, 0, err, errlen)))
        return -1;
#undef NAME
    if (n - d->tw_m[c] - FEWIN_BW != d->tw_m[c] && n - d->tw_m[c] - FEWIN_BW != d->tw_m[c] + 1) {
        snprintf(err, errlen, "step data %stw_m = %lld does not split %lld dofs into two halves around a %d-dof "
                 "separator", CONFIG_TAGS[c], (long long)d->tw_m[c], (long long)n, FEWIN_BW);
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

int CFG_PREFIX(model_bind)(void *mem, const StepData *sd, char *err, size_t errlen) {
    Model *m = (Model *)mem;
    FewinData *d = &m->w.d;
    const int64_t *has;
    int64_t j, nfull, ndfull, s;
    double *w;
    if (read_sizes(d, sd, err, errlen)) return -1;
    if (sd_int(sd, "n_spans", 1, 100000, &d->n_spans, err, errlen) ||
        sd_int(sd, "spans_behind", 0, 6, &d->spans_behind, err, errlen) ||
        sd_int(sd, "max_start_span", 0, 100000, &d->max_start_span, err, errlen) ||
        sd_int(sd, "max_it", 1, 1000, &d->max_it, err, errlen) || sd_int(sd, "nseg", 1, 1000, &d->nseg, err, errlen) ||
        sd_int(sd, "pinned_ends", 0, 1, &d->pinned_ends, err, errlen))
        return -1;
    if (CFG_PREFIX(sd_real)(sd, "span", &d->span, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "alpha", &d->alpha, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "wave_speed", &d->wave_speed, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "x_max", &d->x_max, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "step", &d->step, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "room", &m->room, err, errlen) ||
        CFG_PREFIX(sd_real)(sd, "x_start_default", &m->x_start_default, err, errlen))
        return -1;
    if (!(d->span > 0.0) || !(d->wave_speed > 0.0) || !(d->x_max > 0.0) || !(d->step > 0.0)) {
        snprintf(err, errlen, "step data out of range: span %g m, wave speed %g m/s, x_max %g m, step %g s", d->span,
                 d->wave_speed, d->x_max, d->step);
        return -1;
    }
    {
        const double *a = sd_array(sd, "newmark_a", 'f', 1, 6, 0, err, errlen);
        if (!a) return -1;
        memcpy(d->a, a, sizeof(d->a));
    }
    nfull = d->max_start_span * d->nps + d->nn;
    ndfull = d->max_start_span * d->ndps + d->nd;
    if (!(d->xn = sd_array(sd, "xn", 'f', 1, d->nn, 0, err, errlen)) ||
        !(d->drop_c = sd_array(sd, "drop_c", 'i', 1, d->nd, 0, err, errlen)) ||
        !(d->drop_m = sd_array(sd, "drop_m", 'i', 1, d->nd, 0, err, errlen)) ||
        !(d->kj = sd_array(sd, "kj", 'f', 1, d->nd, 0, err, errlen)) ||
        !(d->eb = sd_array(sd, "eb", 'f', 1, d->nseg, 0, err, errlen)) ||
        !(d->Fb = sd_array(sd, "Fb", 'f', 1, d->nseg, 0, err, errlen)) ||
        !(d->ks = sd_array(sd, "ks", 'f', 1, d->nseg, 0, err, errlen)) ||
        !(d->zs_w_full = sd_array(sd, "zs_w_full", 'f', 1, nfull, 0, err, errlen)) ||
        !(d->zs_t_full = sd_array(sd, "zs_t_full", 'f', 1, nfull, 0, err, errlen)) ||
        !(d->T0_full = sd_array(sd, "T0_full", 'f', 1, ndfull, 0, err, errlen)) ||
        !(d->e0_full = sd_array(sd, "e0_full", 'f', 1, ndfull, 0, err, errlen)) ||
        !(d->seg0_full = sd_array(sd, "seg0_full", 'i', 1, ndfull, 0, err, errlen)) ||
        !(has = sd_array(sd, "configs", 'i', 1, 4, 0, err, errlen)))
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
        if (has[j] && bind_config(d, sd, (int)j, err, errlen)) return -1;
    for (s = 0; s <= d->max_start_span; s++) {
        const int64_t c = 2 * (d->pinned_ends || s == 0) + (d->pinned_ends || s == d->max_start_span);
        if (!has[c]) {
            snprintf(err, errlen, "step data: no end configuration %lld for the window at first span %lld",
                     (long long)c, (long long)s);
            return -1;
        }
    }
    {
        const int64_t room = slide_spans(d);
        const size_t ns = line_words(d->n + room * 4 * d->nps), n1 = line_words(d->n), nn1 = line_words(d->nn),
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

int CFG_PREFIX(model_start)(void *model, FmuValues *v, char *err, size_t errlen) {
    Model *m = (Model *)model;
    Fewin *w = &m->w;
    const FewinData *d = &w->d;
    double lo, hi, x0, room = m->room > 0.0 ? m->room : 0.0;
    int64_t k;
    off_range(v, &lo, &hi);
    if (d->max_start_span > 0 && hi - lo > room) {
        snprintf(err, errlen,
                 "contact points %.3f m apart do not fit one window of this build (%lld span(s) behind the leading "
                 "contact point's span; every other contact point must keep 1.5 spans of window behind itself), so "
                 "the spread may be %.1f m; rebuild with more window_spans or fewer spans_ahead",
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

size_t CFG_PREFIX(model_state_doubles)(const void *model) {
    const FewinData *d = &((const Model *)model)->w.d;
    return HEAD + 3u * (size_t)d->n + (size_t)d->nd;
}

void CFG_PREFIX(model_state_save)(const void *model, double *out) {
    const Fewin *w = &((const Model *)model)->w;
    const size_t n = (size_t)w->d.n;
    int64_t k;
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

int CFG_PREFIX(model_state_check)(const void *model, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    const FewinData *d = &m->w.d;
    const size_t n = (size_t)d->n;
    double s0, lo, hi;
    int64_t k;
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
    {
        /* deflections and slopes within |z| <= CFG_MAX_WIRE_HEIGHT (a slope of 5 is 79 degrees, beyond any
         * wire); rates within CFG_MAX_WIRE_VELOCITY, a slope's rate within twice that over the shortest
         * element; an acceleration changes a rate by at most twice its bound in one internal step */
        const char *what[3] = {"displacement u", "velocity v", "acceleration acc"}, *sym[3] = {"u", "v", "acc"};
        double h_min = d->span, bound[3];
        size_t i;
        for (i = 1; i < (size_t)d->nn; i++)
            if (d->xn[i] - d->xn[i - 1] > 0.0 && d->xn[i] - d->xn[i - 1] < h_min) h_min = d->xn[i] - d->xn[i - 1];
        bound[0] = CFG_MAX_WIRE_HEIGHT;
        bound[1] = CFG_MAX_WIRE_VELOCITY * (2.0 / h_min > 1.0 ? 2.0 / h_min : 1.0);
        bound[2] = 2.0 * bound[1] / d->step;
        for (i = 0; i < 3 * n; i++)
            if (!(fabs(in[HEAD + i]) <= bound[i / n])) {
                snprintf(err, errlen, "the FMU state's %s[%d] = %g is beyond what the wire reaches (|%s| <= %g)",
                         what[i / n], (int)(i % n), in[HEAD + i], sym[i / n], bound[i / n]);
                return -1;
            }
    }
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
    for (k = 0; k < d->nd; k++)
        if (!whole(in[HEAD + 3 * n + (size_t)k], -1.0, (double)(d->nseg - 1))) {
            snprintf(err, errlen, "the FMU state's dropper %d law segment %g is not a whole number in -1..%lld",
                     (int)k + 1, in[HEAD + 3 * n + (size_t)k], (long long)(d->nseg - 1));
            return -1;
        }
    return 0;
}

void CFG_PREFIX(model_state_load)(void *model, const double *in) {
    Fewin *w = &((Model *)model)->w;
    const size_t n = (size_t)w->d.n;
    int64_t k;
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
