/* The lumped pantograph stepped in C (fmus/pantograph_lumped/README.md): the model of the generic
 * FMI layer (fmus/common/native/fmu_model.h). Equations only; no FMI type.
 *
 * The chain matrices, the hardware-like option's per-strip masses and link constants and the
 * stability bounds come from the Python assembly and models (fmus/pantograph_lumped/assembly.py,
 * model.py) through the step data; the steps are ports of the numba kernels
 * (fmus/pantograph_lumped/kernels.py: advance, advance_hardware) in the same operation order.
 *   pantograph_lumped.c       binding to the step data, start at static equilibrium, state, messages
 *   pantograph_lumped_step.c  the steps and the outputs (no allocation, file or text) */
#ifndef CATHIL_PANTOGRAPH_LUMPED_H
#define CATHIL_PANTOGRAPH_LUMPED_H

#include "fmu_model.h"

#define PL_MAX_STRIPS CFG_LEN_strip_force
#define PL_MAX_BODIES 3

typedef struct {
    int n;        /* bodies, head first */
    int hardware; /* 1: the hardware-like model (kernels.advance_hardware) */
    double static_force, aero_coefficient, kc; /* N, N s^2/m^2, N/m */
    double bound[PL_MAX_STRIPS];               /* s, stability bound with 1..PL_MAX_STRIPS strips */
    /* plain chain: 1 / mass, stiffness and damping matrices (assembly.matrices), row-major (n, n) */
    const double *minv, *K, *C;
    /* hardware-like: frame bodies (n - 1) and their joints, per strip count the strip constants */
    const double *mf, *kf, *cf, *muf;
    double ms[PL_MAX_STRIPS], js[PL_MAX_STRIPS], ke[PL_MAX_STRIPS], ce[PL_MAX_STRIPS];
    double b, gap, s_bump, k_bump, tau_pn, k_air, v_eps;
    int bump; /* 0: no bump stops (bump_clearance 0) */
} ModelData;

typedef struct {
    ModelData d;
    int ns; /* active strips */
    /* plain: x, v of the bodies; hardware-like: of the frame bodies (xf, vf) */
    double x[PL_MAX_BODIES], v[PL_MAX_BODIES];
    double zs[PL_MAX_STRIPS], vs[PL_MAX_STRIPS], th[PL_MAX_STRIPS], ths[PL_MAX_STRIPS];
    double yw[PL_MAX_STRIPS]; /* lateral wire position of the last step (z_strip) */
    double f_pn, f_ref, z_head0;
    double force[PL_MAX_STRIPS], events[PL_MAX_STRIPS], t_off[PL_MAX_STRIPS];
    double force2[PL_MAX_STRIPS]; /* on wire 2 (force: on wire 1) */
    int contact[PL_MAX_STRIPS];
    double af[PL_MAX_BODIES];                       /* work */
    double zw[PL_MAX_STRIPS], vzw[PL_MAX_STRIPS]; /* work: the wire of this step */
    double zw2[PL_MAX_STRIPS], vzw2[PL_MAX_STRIPS]; /* work: the second wire of this step */
} Model;

/* error codes of model_advance */
enum { ERR_NOT_FINITE = 1 };

/* Advance n_steps of h with the wires at zw + vzw * tau and zw2 + vzw2 * tau per strip
 * (kernels.advance / advance_hardware). */
void CFG_PREFIX(pl_advance)(Model *m, long n_steps, double h, double f_low);
void CFG_PREFIX(pl_advance_hardware)(Model *m, long n_steps, double h, double f_target);
/* The outputs in v from the state (fmu.PantographLumped._outputs). */
void CFG_PREFIX(pl_outputs)(const Model *m, FmuValues *v);

#endif
