/* The virtual HIL rig stepped in C (fmus/hil_rig/README.md): the model of the generic FMI layer
 * (fmus/common/native/fmu_model.h). Equations only; no FMI type.
 *
 * The servo maps (the matrix exponential of the actual and the nominal actuator), the
 * compensation's gains and roll-off, the converters, the limits, the observer's constants and an
 * identification's result come from the Python model (fmus/hil_rig/model.py HilRig) through the
 * step data; the sample is a port of HilRig.sample (and kernels.servo_advance) in the same
 * operation order.
 *   hil_rig.c       binding to the step data, the rest state, state save/check/load, messages
 *   hil_rig_step.c  one sample, the safety chain, the observer, the outputs (no allocation or text) */
#ifndef CATHIL_HIL_RIG_H
#define CATHIL_HIL_RIG_H

#include "fmu_model.h"

#define RG_MAX_STRIPS CFG_LEN_strip_force
#define RG_WIN_ROWS 4 /* the observer's last windows: max(GROW_WINDOWS + 1, LOSS_WINDOWS) */
#define RG_WIN_COLS 5 /* generated J, gross J, response N, loss share, saturated share */

/* one servo: its exact one-step map over h with the command held (Actuators in model.py) */
typedef struct {
    double p00, p01, p10, p11, g0, g1;
    int nd; /* servo steps of transport delay; the delay line holds nd + 1 commands */
} Servo;

typedef struct {
    double T, h, v_max;                       /* sample period, servo step (s), velocity_limit (m/s) */
    Servo act, nom;                           /* the actual actuators and the compensation's nominal model */
    int substeps, delay_samples;              /* servo_substeps, computation_delay */
    double a1, a2;                            /* compensation_gains */
    int has_lp;                               /* the inverse's roll-off is on */
    double lp_b[3], lp_a[3];                  /* biquad_lowpass (lp_a[0] = 1) */
    double m_nom, shoe_mass, kc;              /* kg, kg, N/m */
    double kp;                                /* contact_stiffness: the strip's penalty law on a wire (N/m) */
    double m_est;                             /* kg: the nominal shoe mass of the board's contact-force estimate */
    int inertia_from_model;
    int force_bits, stroke_bits;
    double force_fs, stroke_fs;               /* N, m */
    double ramp_time;                         /* s */
    double stagger_amplitude, span, x0;       /* m */
    double stroke_limit, velocity_trip, saturation_time, force_limit, tracking_limit; /* velocity_trip 0: none */
    int stability_stop;
    int has_start_force;
    double start_force;                       /* N per cell */
    int n_win;                                /* samples per observer window */
    int grow_windows, loss_windows;
    double growth, active_share, loss_share;
    double identified[6];                     /* frequency, _std, damping, _std, delay, _std; 0: not identified */
} RigData;

typedef struct {
    RigData d;
    int ns;                  /* active actuators */
    long k;                  /* samples since the start */
    double time, x_train;
    double x[RG_MAX_STRIPS], v[RG_MAX_STRIPS], xn[RG_MAX_STRIPS], vn[RG_MAX_STRIPS]; /* actual and nominal */
    int pos, pos_nom;        /* last-written slot of the delay lines */
    double *line, *line_nom; /* (RG_MAX_STRIPS, nd + 1) each, in the model's storage */
    double *pipe;            /* (delay_samples, RG_MAX_STRIPS): A/D samples waiting for the catenary, oldest first */
    double u[RG_MAX_STRIPS], vz_prev[RG_MAX_STRIPS], z_prev[RG_MAX_STRIPS], v_prev[RG_MAX_STRIPS],
        vn_prev[RG_MAX_STRIPS], a_prev[RG_MAX_STRIPS], an_prev[RG_MAX_STRIPS];
    double lp_in[RG_MAX_STRIPS][2], lp_out[RG_MAX_STRIPS][2];
    double f_c[RG_MAX_STRIPS], f_lc[RG_MAX_STRIPS], f_out[RG_MAX_STRIPS], zc_prev[RG_MAX_STRIPS];
    double z2_prev[RG_MAX_STRIPS], f_out2[RG_MAX_STRIPS]; /* the second wire, the force handed to it */
    double f_est[RG_MAX_STRIPS]; /* the board's contact-force estimate of the newest A/D sample (N) */
    double z0[RG_MAX_STRIPS], z_off[RG_MAX_STRIPS];
    double saturated[RG_MAX_STRIPS]; /* samples in a row at the velocity limit */
    /* the stability observer (model.StabilityObserver) */
    double w_real[RG_MAX_STRIPS], w_virtual[RG_MAX_STRIPS];
    double win[RG_WIN_ROWS][RG_WIN_COLS];
    double gen, gross, fsum, f2sum;
    long obs_i, nloss, nsat, nw;
    int reason;           /* 0, or the run-away the observer found (OBS_*) */
    double reason_val[3]; /* the numbers of its message: a ratio or share, generated J, gross J */
    /* a safety stop: which watch, which actuator, its value */
    int stop_strip;
    double stop_value;
} Model;

/* error codes of model_advance: the safety chain's watches */
enum { STOP_STROKE = 1, STOP_VELOCITY_TRIP, STOP_SATURATION, STOP_FORCE, STOP_TRACKING, STOP_OBSERVER, ERR_NOT_FINITE };
/* the observer's verdicts */
enum { OBS_GROWS = 1, OBS_LOSS, OBS_VALVE };

/* The rest state: each shoe at the surface of its wires, its cell carrying force[s] (HilRig.reset). */
void CFG_PREFIX(rg_reset)(Model *m, const double *z_wire, const double *vz_wire, const double *force, double x_train,
                          const double *z_wire2, const double *vz_wire2);
/* n samples with the inputs held, the train moving at speed (HilRig.advance): 0 or a STOP_* code. */
int CFG_PREFIX(rg_advance)(Model *m, long n, const double *z_wire, const double *vz_wire, const double *f_contact,
                           double x_train, double speed, const double *z_wire2, const double *vz_wire2,
                           const double *f_contact2);
/* The outputs in v from the state (fmu.HilRigFmu._outputs). */
void CFG_PREFIX(rg_outputs)(const Model *m, FmuValues *v);

#endif
