/* The rig's binding to its step data, its rest state, its saved state and its messages (see
 * hil_rig.h). Outside the step path: these may format text. */
#include "hil_rig.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define MAX_SAMPLES 1099511627776.0 /* fmu.MAX_SAMPLES: 2^40 samples, 17 years at 2 kHz */
#define MAX_LINE_POSITION 1e7       /* m, fmu.MAX_LINE_POSITION */

#define SD_REAL(name, out) CFG_PREFIX(sd_real)(sd, name, out, err, errlen)
#define SD_INT(name, lo, hi, out) CFG_PREFIX(sd_count)(sd, name, lo, hi, out, err, errlen)

static int read_servo(const StepData *sd, const char *tag, Servo *sv, char *err, size_t errlen) {
    char name[32];
    const double *a;
    snprintf(name, sizeof(name), "%s_map", tag);
    /* p00, p01, p10, p11, g0, g1 of the matrix exponential (model.Actuators) */
    if (!(a = (const double *)CFG_PREFIX(sd_data)(sd, name, 'f', 1, 6, 0, err, errlen))) return -1;
    sv->p00 = a[0];
    sv->p01 = a[1];
    sv->p10 = a[2];
    sv->p11 = a[3];
    sv->g0 = a[4];
    sv->g1 = a[5];
    snprintf(name, sizeof(name), "%s_nd", tag);
    return SD_INT(name, 0, 100000, &sv->nd);
}

static int read_data(const StepData *sd, RigData *d, char *err, size_t errlen) {
    const double *lp, *ide;
    if (read_servo(sd, "act", &d->act, err, errlen) || read_servo(sd, "nom", &d->nom, err, errlen) ||
        SD_REAL("sample_period", &d->T) || SD_REAL("servo_step", &d->h) || SD_REAL("velocity_limit", &d->v_max) ||
        SD_INT("servo_substeps", 1, 1000, &d->substeps) || SD_INT("computation_delay", 1, 100, &d->delay_samples) ||
        SD_REAL("a1", &d->a1) || SD_REAL("a2", &d->a2) || SD_INT("has_rolloff", 0, 1, &d->has_lp) ||
        SD_REAL("m_nom", &d->m_nom) || SD_REAL("shoe_mass", &d->shoe_mass) || SD_REAL("load_cell_stiffness", &d->kc) ||
        SD_REAL("contact_stiffness", &d->kp) || SD_REAL("m_est", &d->m_est) ||
        SD_INT("inertia_from_model", 0, 1, &d->inertia_from_model) || SD_INT("force_bits", 0, 32, &d->force_bits) ||
        SD_INT("stroke_bits", 0, 32, &d->stroke_bits) || SD_REAL("force_full_scale", &d->force_fs) ||
        SD_REAL("stroke_full_scale", &d->stroke_fs) || SD_REAL("ramp_time", &d->ramp_time) ||
        SD_REAL("stagger_amplitude", &d->stagger_amplitude) || SD_REAL("span_length", &d->span) ||
        SD_REAL("stagger_x0", &d->x0) || SD_REAL("stroke_limit", &d->stroke_limit) ||
        SD_REAL("velocity_trip", &d->velocity_trip) || SD_REAL("saturation_time", &d->saturation_time) ||
        SD_REAL("force_limit", &d->force_limit) || SD_REAL("tracking_limit", &d->tracking_limit) ||
        SD_INT("stability_stop", 0, 1, &d->stability_stop) || SD_INT("has_start_force", 0, 1, &d->has_start_force) ||
        SD_REAL("start_force", &d->start_force) || SD_INT("observer_samples", 1, 1000000000, &d->n_win) ||
        SD_INT("grow_windows", 1, RG_WIN_ROWS - 1, &d->grow_windows) ||
        SD_INT("loss_windows", 1, RG_WIN_ROWS, &d->loss_windows) || SD_REAL("growth", &d->growth) ||
        SD_REAL("active_share", &d->active_share) || SD_REAL("loss_share", &d->loss_share))
        return -1;
    if (!(lp = (const double *)CFG_PREFIX(sd_data)(sd, "rolloff", 'f', 1, 6, 0, err, errlen)) ||
        !(ide = (const double *)CFG_PREFIX(sd_data)(sd, "identified", 'f', 1, 6, 0, err, errlen)))
        return -1;
    memcpy(d->lp_b, lp, 3 * sizeof(double));
    memcpy(d->lp_a, lp + 3, 3 * sizeof(double));
    memcpy(d->identified, ide, 6 * sizeof(double));
    if (!(d->T > 0.0) || !(d->h > 0.0) || !(d->v_max > 0.0) || !(d->kc > 0.0) || !(d->kp > 0.0) || !(d->force_fs > 0.0) ||
        !(d->stroke_fs > 0.0) || !(d->span > 0.0) || !(d->ramp_time >= 0.0) || !(d->velocity_trip >= 0.0)) {
        snprintf(err, errlen,
                 "step data out of range: sample_period %g s, servo_step %g s, velocity_limit %g m/s, "
                 "load_cell_stiffness %g N/m, contact_stiffness %g N/m, full scales %g N / %g m, span_length %g m, ramp_time %g s, velocity_trip "
                 "%g m/s",
                 d->T, d->h, d->v_max, d->kc, d->kp, d->force_fs, d->stroke_fs, d->span, d->ramp_time, d->velocity_trip);
        return -1;
    }
    return 0;
}

static size_t line_doubles(const RigData *d) {
    return (size_t)RG_MAX_STRIPS * ((size_t)d->act.nd + 1 + (size_t)d->nom.nd + 1);
}

size_t CFG_PREFIX(model_bytes)(const StepData *sd, char *err, size_t errlen) {
    RigData d;
    if (read_data(sd, &d, err, errlen)) return 0;
    return sizeof(Model) + (line_doubles(&d) + (size_t)d.delay_samples * RG_MAX_STRIPS) * sizeof(double);
}

int CFG_PREFIX(model_bind)(void *mem, const StepData *sd, char *err, size_t errlen) {
    Model *m = (Model *)mem;
    double *tail = (double *)(m + 1);
    if (read_data(sd, &m->d, err, errlen)) return -1;
    m->line = tail;
    m->line_nom = tail + (size_t)RG_MAX_STRIPS * ((size_t)m->d.act.nd + 1);
    m->pipe = tail + line_doubles(&m->d);
    return 0;
}

int CFG_PREFIX(model_start)(void *model, FmuValues *v, char *err, size_t errlen) {
    Model *m = (Model *)model;
    double force[RG_MAX_STRIPS];
    const int ns = v->i.n_strips;
    int s;
    if (ns < 1 || ns > RG_MAX_STRIPS) {
        snprintf(err, errlen, "n_strips = %d: must be in 1..%d", ns, RG_MAX_STRIPS);
        return -1;
    }
    m->ns = ns;
    for (s = 0; s < RG_MAX_STRIPS; s++) force[s] = m->d.has_start_force ? m->d.start_force : v->r.contact_force[s];
    CFG_PREFIX(rg_reset)(m, v->r.strip_z_wire, v->r.strip_vz_wire, force, v->r.x_train, v->r.strip_z_wire2,
                         v->r.strip_vz_wire2);
    CFG_PREFIX(rg_outputs)(m, v);
    return 0;
}

static void observer_reason(const Model *m, char *out, size_t n) {
    const double *r = m->reason_val;
    const int lw = m->d.loss_windows;
    const double share = 100 * r[1] / (r[2] > 1e-30 ? r[2] : 1e-30);
    if (m->reason == OBS_GROWS)
        snprintf(out, n,
                 "the loop runs away: the contact force's oscillation grew %.3g times over %d windows while the interface "
                 "generated %.3g J",
                 r[0], m->d.grow_windows, r[1]);
    else if (m->reason == OBS_LOSS)
        snprintf(out, n,
                 "the loop runs away, held by loss of contact: contact lost in %.3g %% of %d windows in a row while the "
                 "interface generated %.3g J (%.3g %% of the work through it)",
                 100 * r[0], lw, r[1], share);
    else
        snprintf(out, n,
                 "the loop runs away, held by the valve: a rod at its velocity limit in %.3g %% of %d windows in a row "
                 "while the interface generated %.3g J (%.3g %% of the work through it)",
                 100 * r[0], lw, r[1], share);
}

void CFG_PREFIX(model_explain)(const void *model, const FmuValues *v, int code, double t, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    const RigData *d = &m->d;
    const int s = m->stop_strip;
    const double x = m->x[s], val = m->stop_value;
    char head[64], why[400];
    (void)v;
    (void)t;
    snprintf(head, sizeof(head), "rig safety stop at t = %.6g s", m->time);
    switch (code) {
    case STOP_STROKE:
        snprintf(err, errlen, "%s: actuator %d stroke %+.4f m beyond stroke_limit %g m", head, s + 1, x, d->stroke_limit);
        break;
    case STOP_VELOCITY_TRIP:
        snprintf(err, errlen, "%s: actuator %d rod speed %+.3f m/s beyond velocity_trip %g m/s", head, s + 1, val,
                 d->velocity_trip);
        break;
    case STOP_SATURATION:
        snprintf(err, errlen, "%s: actuator %d rod at its velocity_limit %g m/s for %.3g ms, beyond saturation_time %g ms",
                 head, s + 1, d->v_max, val * 1e3, d->saturation_time * 1e3);
        break;
    case STOP_FORCE:
        snprintf(err, errlen, "%s: load cell %d carries %+.1f N, beyond force_limit %g N", head, s + 1, val,
                 d->force_limit);
        break;
    case STOP_TRACKING:
        snprintf(err, errlen,
                 "%s: actuator %d stroke %+.4f m is %+.1f mm off the stroke its commands give (%+.4f m), beyond "
                 "tracking_limit %g mm",
                 head, s + 1, x, val * 1e3, m->xn[s], d->tracking_limit * 1e3);
        break;
    case STOP_OBSERVER:
        observer_reason(m, why, sizeof(why));
        snprintf(err, errlen, "%s: %s", head, why);
        break;
    case ERR_NOT_FINITE:
        snprintf(err, errlen, "the rig's state is no longer finite after t = %g s (actuator 1 stroke %g m, force %g N)",
                 m->time, m->x[0], m->f_out[0]);
        break;
    default:
        snprintf(err, errlen, "model error %d", code);
    }
}

/* ---- FMU state: the scalars, the per-strip arrays, the observer, then the delay lines and the pipe ---- */

#define N_BLOCKS 24
#define SCALARS 20
#define BLOCK_DOUBLES (27 * RG_MAX_STRIPS) /* 23 per-strip arrays (with saturated) and the roll-off's 2 x 2 per strip */

static size_t tail_doubles(const RigData *d) { return line_doubles(d) + (size_t)d->delay_samples * RG_MAX_STRIPS; }

size_t CFG_PREFIX(model_state_doubles)(const void *model) {
    const Model *m = (const Model *)model;
    return SCALARS + BLOCK_DOUBLES + RG_WIN_ROWS * RG_WIN_COLS + tail_doubles(&m->d);
}

/* the per-strip blocks of m, in the state's order, and their lengths */
static void blocks(Model *m, double **a, size_t *n) {
    double *list[N_BLOCKS] = {m->x,       m->v,        m->xn,     m->vn,     m->u,         m->vz_prev,  m->z_prev,
                              m->v_prev,  m->vn_prev,  m->a_prev, m->an_prev, m->lp_in[0], m->lp_out[0], m->f_c,
                              m->f_lc,    m->f_out,    m->zc_prev, m->z0,    m->z_off,     m->w_real,   m->w_virtual,
                              m->z2_prev, m->f_out2,  m->f_est};
    int i;
    memcpy(a, list, sizeof(list));
    for (i = 0; i < N_BLOCKS; i++) n[i] = (i == 11 || i == 12) ? 2 * RG_MAX_STRIPS : RG_MAX_STRIPS;
}

static void transfer(Model *m, double *buf, int save, int with_tail) {
    double *arrays[N_BLOCKS];
    size_t lens[N_BLOCKS], k;
    double sc[SCALARS];
    int i, r, c;
    blocks(m, arrays, lens);
    if (save) {
        const double vals[SCALARS] = {m->ns,    (double)m->k, m->time,  m->x_train,   m->pos,           m->pos_nom,
                                      m->gen,   m->gross,     m->fsum,  m->f2sum,     (double)m->obs_i, (double)m->nloss,
                                      (double)m->nsat, (double)m->nw, m->reason, m->reason_val[0], m->reason_val[1],
                                      m->reason_val[2], m->stop_strip, m->stop_value};
        memcpy(buf, vals, sizeof(vals));
    } else {
        memcpy(sc, buf, sizeof(sc));
        m->ns = (int)sc[0];
        m->k = (long)sc[1];
        m->time = sc[2];
        m->x_train = sc[3];
        m->pos = (int)sc[4];
        m->pos_nom = (int)sc[5];
        m->gen = sc[6];
        m->gross = sc[7];
        m->fsum = sc[8];
        m->f2sum = sc[9];
        m->obs_i = (long)sc[10];
        m->nloss = (long)sc[11];
        m->nsat = (long)sc[12];
        m->nw = (long)sc[13];
        m->reason = (int)sc[14];
        m->reason_val[0] = sc[15];
        m->reason_val[1] = sc[16];
        m->reason_val[2] = sc[17];
        m->stop_strip = (int)sc[18];
        m->stop_value = sc[19];
    }
    k = SCALARS;
    for (i = 0; i < N_BLOCKS; i++) {
        if (save)
            memcpy(buf + k, arrays[i], lens[i] * sizeof(double));
        else
            memcpy(arrays[i], buf + k, lens[i] * sizeof(double));
        k += lens[i];
    }
    if (save)
        memcpy(buf + k, m->saturated, RG_MAX_STRIPS * sizeof(double));
    else
        memcpy(m->saturated, buf + k, RG_MAX_STRIPS * sizeof(double));
    k += RG_MAX_STRIPS;
    for (r = 0; r < RG_WIN_ROWS; r++)
        for (c = 0; c < RG_WIN_COLS; c++, k++) {
            if (save)
                buf[k] = m->win[r][c];
            else
                m->win[r][c] = buf[k];
        }
    if (with_tail) {
        if (save)
            memcpy(buf + k, m->line, tail_doubles(&m->d) * sizeof(double));
        else
            memcpy(m->line, buf + k, tail_doubles(&m->d) * sizeof(double));
    }
}

void CFG_PREFIX(model_state_save)(const void *model, double *out) {
    transfer((Model *)model, out, 1, 1);
}

void CFG_PREFIX(model_state_load)(void *model, const double *in) { transfer((Model *)model, (double *)in, 0, 1); }

#define REFUSE(...)                           \
    do {                                      \
        snprintf(err, errlen, __VA_ARGS__);   \
        return -1;                            \
    } while (0)

static int beyond(const double *a, size_t n, double hi) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!(fabs(a[i]) <= hi * (1 + 1e-9))) return 1;
    return 0;
}

int CFG_PREFIX(model_state_check)(const void *model, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    const RigData *d = &m->d;
    Model t; /* the state's scalars and per-strip arrays, decoded without its delay lines */
    const double a_max = 2 * d->v_max / d->T, f_max = 2 * d->force_fs + (d->shoe_mass + d->m_nom) * a_max;
    const double *tail = in + SCALARS + BLOCK_DOUBLES + RG_WIN_ROWS * RG_WIN_COLS;
    const size_t nl = (size_t)RG_MAX_STRIPS * ((size_t)d->act.nd + 1), nn = (size_t)RG_MAX_STRIPS * ((size_t)d->nom.nd + 1);
    int s, r;
    memset(&t, 0, sizeof(t));
    t.d = *d;
    transfer(&t, (double *)in, 0, 0);
    if (in[0] != (double)v->i.n_strips) REFUSE("the FMU state is of %g actuator(s) but n_strips = %d", in[0], v->i.n_strips);
    if (!(in[1] >= 0 && in[1] <= MAX_SAMPLES && in[1] == floor(in[1])) ||
        !(fabs(t.time - (double)t.k * d->T) <= 1e-9 * (fabs(t.time) > 1 ? fabs(t.time) : 1)))
        REFUSE("the FMU state's time %.17g s is not its sample count %g times the sample period %g s (at most %g samples)",
               t.time, in[1], d->T, MAX_SAMPLES);
    if (!(fabs(t.x_train) <= MAX_LINE_POSITION)) REFUSE("the FMU state's x_train = %g m is beyond +-%g m", t.x_train, MAX_LINE_POSITION);
    if (!(in[4] >= 0 && in[4] <= d->act.nd && in[4] == floor(in[4])) ||
        !(in[5] >= 0 && in[5] <= d->nom.nd && in[5] == floor(in[5])))
        REFUSE("the FMU state's delay line positions %g, %g are outside 0..%d, 0..%d", in[4], in[5], d->act.nd, d->nom.nd);
    if (!(in[10] >= 0 && in[10] < d->n_win) || !(in[11] >= 0 && in[11] <= in[10]) || !(in[12] >= 0 && in[12] <= in[10]) ||
        !(in[13] >= 0 && in[13] <= in[1]) || !(in[14] >= 0 && in[14] <= OBS_VALVE) || !(in[18] >= 0 && in[18] < RG_MAX_STRIPS))
        REFUSE("the FMU state's observer counters (in window %g, lost %g, saturated %g, windows %g, verdict %g) do not fit "
               "its window of %d samples and %g samples",
               in[10], in[11], in[12], in[13], in[14], d->n_win, in[1]);
    if (beyond(t.x, RG_MAX_STRIPS, d->stroke_limit) || beyond(t.xn, RG_MAX_STRIPS, 2 * d->stroke_fs) ||
        beyond(t.u, RG_MAX_STRIPS, d->stroke_fs) || beyond(tail, nl + nn, 2 * d->stroke_fs) ||
        beyond(t.z0, RG_MAX_STRIPS, 2 * d->stroke_fs) || beyond(t.z_prev, RG_MAX_STRIPS, 2 * d->stroke_fs) ||
        beyond(t.zc_prev, RG_MAX_STRIPS, 2 * d->stroke_fs) || beyond(t.z_off, RG_MAX_STRIPS, d->force_fs / d->kc) ||
        beyond(t.z2_prev, RG_MAX_STRIPS, CFG_MAX_WIRE_HEIGHT))
        REFUSE("the FMU state holds a stroke, command or height beyond the rig's ranges (stroke_limit %g m, full scale %g m)",
               d->stroke_limit, d->stroke_fs);
    if (beyond(t.v, RG_MAX_STRIPS, d->v_max) || beyond(t.vn, RG_MAX_STRIPS, d->v_max) ||
        beyond(t.v_prev, RG_MAX_STRIPS, d->v_max) || beyond(t.vn_prev, RG_MAX_STRIPS, d->v_max) ||
        beyond(t.a_prev, RG_MAX_STRIPS, a_max) || beyond(t.an_prev, RG_MAX_STRIPS, a_max))
        REFUSE("the FMU state holds a rod speed beyond velocity_limit %g m/s or an acceleration beyond %g m/s2", d->v_max, a_max);
    if (beyond(t.f_c, RG_MAX_STRIPS, f_max) || beyond(t.f_lc, RG_MAX_STRIPS, f_max) ||
        beyond(t.f_out, RG_MAX_STRIPS, f_max) || beyond(t.f_out2, RG_MAX_STRIPS, f_max) ||
        beyond(t.f_est, RG_MAX_STRIPS, f_max) ||
        beyond(tail + nl + nn, (size_t)d->delay_samples * RG_MAX_STRIPS, f_max))
        REFUSE("the FMU state holds a force beyond the %g N the load cells and the shoes' inertia can give", f_max);
    for (s = 0; s < RG_MAX_STRIPS; s++)
        if (!(t.saturated[s] >= 0 && t.saturated[s] == floor(t.saturated[s]) &&
              t.saturated[s] * d->T <= d->saturation_time + d->T))
            REFUSE("the FMU state's actuator %d has been saturated for %g samples, beyond saturation_time %g s", s + 1,
                   t.saturated[s], d->saturation_time);
    for (r = 0; r < RG_WIN_ROWS; r++)
        if (!(t.win[r][1] >= 0 && t.win[r][2] >= 0 && t.win[r][3] >= 0 && t.win[r][3] <= 1 && t.win[r][4] >= 0 &&
              t.win[r][4] <= 1))
            REFUSE("the FMU state's stability observer window %d holds negative work or response, or a share outside 0..1",
                   r + 1);
    return 0;
}
