/* The FE moving-window catenary stepped in C: equations only (no FMI type, no allocation, no I/O).
 *
 * A port of the numba step (fmus/common/fe/kernels.py: advance, dropper_correction,
 * contact_outputs) and of the window's placement and shift (fmus/catenary_fe_window/model.py,
 * kernels.py). Two parts differ in their operation order, so the two agree to round-off: the
 * right-hand side sums each row in one pass, and the solve runs the factor of both ends at once
 * (two independent elimination chains meeting in a 5-dof separator, assembly.TwistedFactor), half
 * the latency of one chain through all n rows. Every array is owned by the caller: the step data
 * (matrices, factor, dropper influence, static design) come from the Python assembly
 * (fmus/catenary_fe_window/assembly.py), the state and work arrays are allocated once by the
 * caller, so fewin_advance never allocates. External names are fewin_*. */
#ifndef CATHIL_FEWIN_H
#define CATHIL_FEWIN_H

#include <stdint.h>

#define FEWIN_MAX_CONTACTS 4
#define FEWIN_BW 5 /* half-bandwidth */

typedef struct {
    /* sizes */
    int64_t n, nn, nd;      /* window dofs (dpn per node), nodes, droppers */
    int64_t nps, ndps;      /* nodes, droppers per span */
    int64_t n_spans, spans_behind, max_start_span, max_it, nseg;
    double span, alpha, wave_speed, x_max, step;
    double a[6];            /* Newmark constants a0..a5 (Bathe) */
    const double *xn;       /* (nn) window node positions from its first support */
    const int64_t *drop_c, *drop_m; /* (nd) dofs of the droppers' wire deflections */
    const double *kj;       /* (nd) tangent dropper stiffness in K */
    const double *eb, *Fb, *ks; /* (nseg) dropper law */
    /* whole-section static design */
    const double *zs_w_full, *zs_t_full;     /* (section nodes) */
    const double *T0_full, *e0_full;         /* (section droppers) */
    const int64_t *seg0_full;
    /* end configurations, index 2 * left_pinned + right_pinned (NULL where none) */
    /* banded M, beta K_wires (lower band storage) and c_diag, each distinct span once (assembly.SpanBlocks):
     * column j < n - 4 is rb_span[j / (4 nps)] * 4 nps + j % (4 nps), the last node's after the spans */
    const double *rb_M[4], *rb_K[4], *rb_c[4]; /* (6, rb_n), (6, rb_n), (rb_n) */
    const int64_t *rb_span[4];                   /* (n / (4 nps)) */
    int64_t rb_n[4];
    /* K_eff factorised from both ends to a 5-dof separator at tw_m (assembly.TwistedFactor) */
    const double *tw_L[4], *tw_iface[4]; /* (n, 6): 1/D, l; (5, 5, 5): P_T, P_B, Q_T, Q_B, S^-1 */
    int64_t tw_m[4];
    const double *Z[4], *G[4];                          /* (nd, n), (nd, nd) */
    const int64_t *z_lo[4], *z_hi[4], *dw[4], *dt[4];
    int64_t pinned_ends; /* 1: window ends pinned everywhere (window_ends = "pinned") */
    /* stitch wires (assembly.py): 5 dofs per node, half-bandwidth 6 (rb_* rows, tw_L rows bw + 1, tw_iface
     * 5 bw x bw, a separator of bw dofs); the droppers' upper dofs and the dummy dofs held at rest per end
     * configuration. A line: dpn 4, bw FEWIN_BW, dm[c] = drop_m, no dead dofs. */
    int64_t dpn, bw;
    const int64_t *dm[4], *dead[4];
    int64_t n_dead[4];
} FewinData;

typedef struct {
    FewinData d;
    int64_t n_contacts;
    double offsets[FEWIN_MAX_CONTACTS];
    double off_max;
    /* state */
    int64_t s0, cfg, shifts, unconverged;
    double time, x_train, speed;
    double forces[FEWIN_MAX_CONTACTS];
    double *u, *v, *acc; /* (n) */
    int64_t *seg;        /* (nd) */
    /* the window's slice of the static design */
    double *zs_w, *zs_t, *T0, *e0; /* (nn), (nn), (nd), (nd) */
    int64_t *seg0;                 /* (nd) */
    /* work */
    double *rhs, *p, *q; /* (n) */
    double *wA, *wg;     /* (nd, nd), (nd) */
    int64_t *widx;       /* (nd) */
    double xc[FEWIN_MAX_CONTACTS];
    int64_t nonfinite; /* the last fewin_advance left a displacement that is not finite */
    /* u, v, acc slide through u0, v0, acc0 (n + room * 4 nps values each): a shift moves the pointers one
     * span on and writes only the entering span; after room shifts the state is copied back to the start.
     * room 0: u, v, acc hold n values and every shift copies the state. */
    double *u0, *v0, *acc0;
    int64_t room, slide; /* spans of room, spans the pointers have moved */
} Fewin;

/* Window whose first span is s0: static slices and end configuration (state untouched). */
void fewin_place(Fewin *m, int64_t s0);
/* First span of the window for the leading contact point at x_lead. */
int64_t fewin_start_span(const Fewin *m, double x_lead);
/* Move the window one span forward: the state moves back by one span, a span at rest enters. */
void fewin_shift(Fewin *m);
/* Point u, v, acc at the start of u0, v0, acc0 (room > 0), the window's state copied there from u, v, acc
 * when `keep`. */
void fewin_slide_reset(Fewin *m, int keep);
/* Advance n_sub internal steps with speed and forces (n_contacts values) held; shifts where the
 * leading contact point crosses a support. Returns the steps whose dropper iterations did not
 * converge; sets nonfinite when the displacements are no longer finite. Inputs are checked by the caller. */
int64_t fewin_advance(Fewin *m, int64_t n_sub, double speed, const double *forces);
/* The same steps of a window at rest under no force: its clock, placement and shifts, no kernel (exact:
 * such a window's state stays zero). */
void fewin_advance_at_rest(Fewin *m, int64_t n_sub, double speed);
/* Run n_steps internal steps at rest (no force, no speed) and leave the window at rest (u = v = acc = 0,
 * segments static, counters and clock unchanged): the step's code and data are loaded, its branches seen,
 * before the first real step. For initialisation, with the window placed and its state at rest. */
void fewin_warm(Fewin *m, int64_t n_steps);
/* Contact-wire height and its rate under the moving contact points (z, vz: n_contacts values). */
void fewin_contact_outputs(const Fewin *m, double *z, double *vz);

#endif
