/* The FE moving window over a route stepped in C; see fewin_route.h. */
#include "fewin_route.h"

#include <string.h>

static int holds(const FewinRoute *r, int64_t j, double x) {
    return r->sec_start[j] - FEWIN_EDGE <= x && x <= r->sec_end[j] + FEWIN_EDGE;
}

/* section j's window at its first support at rest: its step data bound, the state zeroed (the caller's
 * memory), placed as FEWindowCatenary places a window starting at x_train - start */
static int enter(FewinRoute *r, int64_t j) {
    int64_t i, k;
    Fewin *w;
    double xs;
    for (i = 0; i < FEWIN_MAX_OPEN && r->slot_sec[i] >= 0; i++) {
    }
    if (i == FEWIN_MAX_OPEN) return -1;
    w = &r->slot[i];
    w->d = r->windows[r->sec_window[j]];
    fewin_slide_reset(w, 0);
    memset(w->u, 0, (size_t)w->d.n * sizeof(double));
    memset(w->v, 0, (size_t)w->d.n * sizeof(double));
    memset(w->acc, 0, (size_t)w->d.n * sizeof(double));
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
    r->entries++;
    return 0;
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
                if (r->slot_sec[i] == j) r->slot_sec[i] = -1;
            r->status[j] = FEWIN_LEFT;
        }
    }
    while (r->first < r->n_sections && r->status[r->first] == FEWIN_LEFT) r->first++;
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
    for (i = 0; i < FEWIN_MAX_OPEN; i++)
        if (r->slot_sec[i] >= 0) {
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
