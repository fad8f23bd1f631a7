/* The FE moving window over a route stepped in C: equations only (no FMI type, no allocation, no I/O).
 *
 * A port of fmus/catenary_fe_window/route_model.py (FERouteWindowCatenary) over the step core
 * (fewin.h): every section under the pantograph has its own window (a Fewin on that section's step
 * data, which the Python build assembled: sections of equal static design share one FewinData). A
 * section enters when a contact point reaches its first support (its window placed there at rest, a
 * pointer copy into a slot whose state was zeroed ahead, no assembly; it steps from the first force on
 * it) and leaves once every contact point is past its last support. Wire 1 of a contact point is the lower of the wires reaching it, wire 2 the other
 * (z2 = FEWIN_NO_WIRE where there is none); the forces go to the wires of the step's start, a force
 * dropped where its contact point would leave that wire's section within the step. */
#ifndef CATHIL_FEWIN_ROUTE_H
#define CATHIL_FEWIN_ROUTE_H

#include "fewin.h"

#include <stddef.h>

#define FEWIN_MAX_OPEN 4 /* windows open at once (sections under the pantographs) */
#define FEWIN_EDGE 1e-9  /* m, a section holds x within its supports and this */
#define FEWIN_WARM_BYTES 16384

enum { FEWIN_NOT_ENTERED = 0, FEWIN_OPEN = 1, FEWIN_LEFT = 2 };

typedef struct {
    /* the route, from the build */
    int64_t n_sections, n_windows;
    const FewinData *windows;          /* (n_windows) distinct section windows */
    const double *sec_start, *sec_end; /* (n_sections) m along the route, ascending */
    const int64_t *sec_window;         /* (n_sections) index into windows */
    double no_wire;                    /* z2 where one wire only reaches a contact point (MAX_WIRE_HEIGHT) */
    /* state */
    int64_t n_contacts;
    double offsets[FEWIN_MAX_CONTACTS], off_max;
    double x_train, time, speed;
    int64_t unconverged, entries, nonfinite;
    int64_t *status;                    /* (n_sections) FEWIN_NOT_ENTERED, FEWIN_OPEN, FEWIN_LEFT */
    int64_t first;                      /* sections before it have left */
    Fewin slot[FEWIN_MAX_OPEN];         /* work and state pointers set by the caller; d set at entry */
    int64_t slot_sec[FEWIN_MAX_OPEN];   /* section of each slot, -1: free */
    int64_t assign[FEWIN_MAX_CONTACTS][2]; /* section of wire 1 and 2 of each contact point, -1: none */
    double per[FEWIN_MAX_OPEN][FEWIN_MAX_CONTACTS]; /* forces of a step per slot (work) */
    /* the next section's step data read ahead, FEWIN_WARM_BYTES a step, once the leading contact point is
     * within a span of it, pass after pass: its first step finds them in the cache (an end configuration the
     * open windows last used long ago, or not at all) */
    int64_t warm_sec;
    size_t warm_done;
    unsigned warm_sink;
    /* 1: the slot's state is not yet at rest. A section leaving leaves its slot so; the read-ahead zeroes
     * the free slot's state with the next section's data (so the entry finds it zeroed and in the cache),
     * an entry into a slot still dirty zeroes it then */
    int64_t dirty[FEWIN_MAX_OPEN];
    int64_t warm_slot; /* the free slot at the start of the read-ahead's pass: the one a whole pass zeroed */
    /* 1: the slot's window has been at rest since its section entered (no force on it yet). Such a window
     * stays exactly at rest (zero state, zero force: every step gives zeros, the static segments), so its
     * steps only move its clock and its placement; the first force steps it */
    int64_t rest[FEWIN_MAX_OPEN];
} FewinRoute;

/* Zero a slot's state wherever it has slid to and point it at the start of its memory (u0, v0, acc0):
 * a free slot is at rest, ready for a section to enter (its dirty flag is the caller's). */
void fewin_route_clear(Fewin *w);
/* Enter the sections a contact point holds, let go those every contact point is past. Returns 0, or
 * -1 when a section would enter with every window slot taken. */
int fewin_route_update(FewinRoute *r);
/* Heights and rates of wire 1 and 2 under each contact point (n_contacts values each); sets the
 * assignment the next fewin_route_advance applies the forces in. Calls fewin_route_update first;
 * returns its status. */
int fewin_route_contact(FewinRoute *r, double *z, double *vz, double *z2, double *vz2);
/* Advance n_sub internal steps with speed and forces held on the wires of the last fewin_route_contact.
 * Returns the unconverged steps, or -1 - k when contact point k's force2 is not 0 where no second wire
 * reaches it (nothing stepped). */
int64_t fewin_route_advance(FewinRoute *r, int64_t n_sub, double speed, const double *f1, const double *f2);

#endif
