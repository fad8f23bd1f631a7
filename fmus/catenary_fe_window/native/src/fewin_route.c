/* The FE moving window over a route stepped in C; see fewin_route.h. */
#include "fewin_route.h"

#include <math.h>
#include <string.h>

static int holds(const FewinRoute *r, int64_t j, double x) {
    return r->sec_start[j] - FEWIN_EDGE <= x && x <= r->sec_end[j] + FEWIN_EDGE;
}

/* values of each of u0, v0, acc0 the slot's state has been through since it was last at its start */
static size_t slid_extent(const Fewin *w) { return (size_t)(w->d.n + w->slide * w->d.dpn * w->d.nps); }

/* section j's window at its first support at rest: its step data bound, placed as FEWindowCatenary places
 * a window starting at x_train - start. A free slot's state is zero already (zeroed by the read-ahead while
 * the section approached, by the caller at the start), so an entry writes what a shift writes: the static
 * slices and the segments. */
static int enter(FewinRoute *r, int64_t j) {
    int64_t i, k;
    Fewin *w;
    double xs;
    for (i = 0; i < FEWIN_MAX_OPEN && r->slot_sec[i] >= 0; i++) {
    }
    if (i == FEWIN_MAX_OPEN) return -1;
    w = &r->slot[i];
    if (r->dirty[i]) { /* entered before the read-ahead zeroed it */
        fewin_route_clear(w);
        r->dirty[i] = 0;
    }
    w->d = r->windows[r->sec_window[j]];
    w->n_contacts = r->n_contacts;
    for (k = 0; k < FEWIN_MAX_CONTACTS; k++) {
        w->offsets[k] = k < r->n_contacts ? r->offsets[k] : 0.0;
        w->forces[k] = 0.0;
        w->xc[k] = 0.0;
    }
    w->off_max = r->off_max;
    xs = r->x_train - r->sec_start[j];
    fewin_place(w, fewin_start_span(w, (xs > 0.0 ? xs : 0.0) + r->off_max));
    for (k = 0; k < w->d.nd; k++) w->seg[k] = w->seg0[k];
    w->x_train = xs;
    w->time = 0.0;
    w->speed = r->speed;
    w->shifts = w->unconverged = w->nonfinite = 0;
    r->slot_sec[i] = j;
    r->status[j] = FEWIN_OPEN;
    r->rest[i] = 1;
    r->entries++;
    return 0;
}

/* read one byte a cache line of [from, to) of array p (bytes), offsets counted from `base` */
static unsigned touch_part(const void *p, size_t bytes, size_t base, size_t from, size_t to) {
    const unsigned char *b = (const unsigned char *)p;
    size_t lo = from > base ? from - base : 0, hi = to - base < bytes ? to - base : bytes, i;
    unsigned s = 0;
    if (!p || to <= base || lo >= bytes) return 0;
    for (i = lo; i < hi; i += 64) s += b[i];
    return s;
}

/* zero [from, to) of array p (bytes), offsets counted from `base` */
static void zero_part(void *p, size_t bytes, size_t base, size_t from, size_t to) {
    size_t lo = from > base ? from - base : 0, hi = to - base < bytes ? to - base : bytes;
    if (!p || to <= base || lo >= bytes) return;
    memset((unsigned char *)p + lo, 0, hi - lo);
}

/* the next FEWIN_WARM_BYTES of what section j's first step reads (its entry configuration's banded
 * matrices and factor, dropper influence G, dof maps, its static slices at the first support, the free
 * slot's state), one byte a cache line, pass after pass, so that the entry's step finds them recently read;
 * Z is read only for slack droppers and left out. A free slot still dirty has its state zeroed in the pass
 * (all it has slid through) instead of read. */
static void warm(FewinRoute *r, int64_t j) {
    const FewinData *d = &r->windows[r->sec_window[j]];
    const int c = 2 + (d->pinned_ends || d->max_start_span == 0);
    const size_t F = sizeof(double), I = sizeof(int64_t), n = (size_t)d->n, nd = (size_t)d->nd, nn = (size_t)d->nn,
                 rb = (size_t)d->rb_n[c], from = r->warm_done, to = from + FEWIN_WARM_BYTES;
    Fewin *w = 0;
    size_t base = 0, i, ns;
    int64_t fi = -1;
    unsigned s = 0;
    for (i = 0; i < FEWIN_MAX_OPEN && !w; i++)
        if (r->slot_sec[i] < 0) w = &r->slot[fi = (int64_t)i];
    if (r->warm_sec != j) {
        r->warm_sec = j;
        r->warm_done = 0;
        return;
    }
    if (from == 0) r->warm_slot = fi;
    ns = w ? (r->dirty[fi] && slid_extent(w) > n ? slid_extent(w) : n) * F : 0;
    {
        const void *p[] = {d->tw_L[c], d->rb_M[c], d->rb_K[c], d->rb_c[c], d->tw_iface[c], d->G[c], d->dw[c],
                           d->dt[c], d->zs_w_full, d->zs_t_full, d->T0_full, d->e0_full, d->seg0_full,
                           w ? w->u0 : 0, w ? w->v0 : 0, w ? w->acc0 : 0};
        double *st[3];
        const size_t len[] = {6 * n * F, 6 * rb * F, 6 * rb * F, rb * F, 125 * F, nd * nd * F, nn * I, nn * I,
                              nn * F, nn * F, nd * F, nd * F, nd * I, ns, ns, ns}, state = 13;
        if (w) {
            st[0] = w->u0;
            st[1] = w->v0;
            st[2] = w->acc0;
        }
        for (i = 0; i < sizeof(len) / sizeof(len[0]); i++) {
            if (i >= state && w && r->dirty[fi])
                zero_part(st[i - state], len[i], base, from, to);
            else
                s += touch_part(p[i], len[i], base, from, to);
            base += len[i];
        }
    }
    if (from < base) {
        r->warm_done = to;
    } else { /* a pass done: the free slot, zeroed from its start, at rest; the next pass reads everything again */
        if (w && r->dirty[fi] && fi == r->warm_slot) {
            fewin_slide_reset(w, 0);
            r->dirty[fi] = 0;
        }
        r->warm_done = 0;
    }
    r->warm_sink += s;
}

void fewin_route_clear(Fewin *w) {
    const size_t n = slid_extent(w); /* all the state has slid through */
    memset(w->u0, 0, n * sizeof(double));
    memset(w->v0, 0, n * sizeof(double));
    memset(w->acc0, 0, n * sizeof(double));
    fewin_slide_reset(w, 0);
}

int fewin_route_update(FewinRoute *r) {
    double lo = r->x_train + r->offsets[0], hi = lo;
    int64_t j, k, i;
    for (k = 1; k < r->n_contacts; k++) {
        const double x = r->x_train + r->offsets[k];
        if (x < lo) lo = x;
        if (x > hi) hi = x;
    }
    for (j = r->first; j < r->n_sections && r->sec_start[j] - FEWIN_EDGE <= hi; j++) {
        int held = 0;
        if (r->status[j] == FEWIN_LEFT) continue;
        for (k = 0; k < r->n_contacts && !held; k++) held = holds(r, j, r->x_train + r->offsets[k]);
        if (held) {
            if (r->status[j] == FEWIN_NOT_ENTERED && enter(r, j)) return -1;
        } else if (r->status[j] == FEWIN_OPEN && lo > r->sec_end[j] + FEWIN_EDGE) {
            for (i = 0; i < FEWIN_MAX_OPEN; i++)
                if (r->slot_sec[i] == j) { /* zeroed by the read-ahead before the next entry, not in this step */
                    r->dirty[i] = 1;
                    r->slot_sec[i] = -1;
                }
            r->status[j] = FEWIN_LEFT;
        }
    }
    while (r->first < r->n_sections && r->status[r->first] == FEWIN_LEFT) r->first++;
    for (j = r->first; j < r->n_sections && r->status[j] != FEWIN_NOT_ENTERED; j++) {
    }
    if (j < r->n_sections && r->sec_start[j] - hi < r->windows[r->sec_window[j]].span) warm(r, j);
    return 0;
}

int fewin_route_contact(FewinRoute *r, double *z, double *vz, double *z2, double *vz2) {
    double zw[FEWIN_MAX_OPEN][FEWIN_MAX_CONTACTS], vw[FEWIN_MAX_OPEN][FEWIN_MAX_CONTACTS];
    int64_t i, k;
    if (fewin_route_update(r)) return -1;
    for (i = 0; i < FEWIN_MAX_OPEN; i++)
        if (r->slot_sec[i] >= 0) fewin_contact_outputs(&r->slot[i], zw[i], vw[i]);
    for (k = 0; k < r->n_contacts; k++) {
        const double x = r->x_train + r->offsets[k];
        int64_t b1 = -1, b2 = -1; /* slots of the lowest and the next wire, ordered by (z, section) */
        for (i = 0; i < FEWIN_MAX_OPEN; i++) {
            const int64_t j = r->slot_sec[i];
            if (j < 0 || !holds(r, j, x)) continue;
            if (b1 < 0 || zw[i][k] < zw[b1][k] || (zw[i][k] == zw[b1][k] && j < r->slot_sec[b1])) {
                b2 = b1;
                b1 = i;
            } else if (b2 < 0 || zw[i][k] < zw[b2][k] || (zw[i][k] == zw[b2][k] && j < r->slot_sec[b2])) {
                b2 = i;
            }
        }
        z[k] = b1 >= 0 ? zw[b1][k] : 0.0;
        vz[k] = b1 >= 0 ? vw[b1][k] : 0.0;
        z2[k] = b2 >= 0 ? zw[b2][k] : r->no_wire;
        vz2[k] = b2 >= 0 ? vw[b2][k] : 0.0;
        r->assign[k][0] = b1 >= 0 ? r->slot_sec[b1] : -1;
        r->assign[k][1] = b2 >= 0 ? r->slot_sec[b2] : -1;
    }
    return 0;
}

int64_t fewin_route_advance(FewinRoute *r, int64_t n_sub, double speed, const double *f1, const double *f2) {
    const double h = r->windows[0].step;
    int64_t i, k, bad = 0;
    for (i = 0; i < FEWIN_MAX_OPEN; i++)
        for (k = 0; k < FEWIN_MAX_CONTACTS; k++) r->per[i][k] = 0.0;
    for (k = 0; k < r->n_contacts; k++) {
        const double x_end = (r->x_train + r->offsets[k]) + (double)n_sub * speed * h;
        int wire;
        for (wire = 0; wire < 2; wire++) {
            const int64_t j = r->assign[k][wire];
            const double f = wire ? f2[k] : f1[k];
            if (j < 0) {
                if (f != 0.0) return -1 - k;
                continue;
            }
            if (holds(r, j, x_end))
                for (i = 0; i < FEWIN_MAX_OPEN; i++)
                    if (r->slot_sec[i] == j) r->per[i][k] += f;
        }
    }
    r->nonfinite = 0;
    for (i = 0; i < FEWIN_MAX_OPEN; i++) {
        if (r->slot_sec[i] < 0) continue;
        for (k = 0; k < r->n_contacts && r->rest[i]; k++)
            if (r->per[i][k] != 0.0) r->rest[i] = 0;
        if (r->rest[i]) {
            fewin_advance_at_rest(&r->slot[i], n_sub, speed);
            continue;
        }
        bad += fewin_advance(&r->slot[i], n_sub, speed, r->per[i]);
        r->nonfinite |= r->slot[i].nonfinite;
    }
    r->unconverged += bad;
    r->speed = speed;
    r->x_train += (double)n_sub * speed * h;
    r->time += (double)n_sub * h;
    for (i = 0; i < FEWIN_MAX_OPEN; i++) /* the windows' clocks follow the route's, no drift between them */
        if (r->slot_sec[i] >= 0) r->slot[i].x_train = r->x_train - r->sec_start[r->slot_sec[i]];
    return bad;
}
