/* The modal catenary's binding to its step data, its start, its saved state and its messages
 * (see catenary_modal.h). Outside the step path: these may format text. */
#include "catenary_modal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define SD_REAL(name, out) CFG_PREFIX(sd_real)(sd, name, out, err, errlen)

#define sd_array(sd, name, ndim, n0, n1, err, errlen) \
    ((const double *)CFG_PREFIX(sd_data)(sd, name, 'f', ndim, n0, n1, err, errlen))

/* sizes of the model: 0, or -1 and err */
static int read_sizes(ModelData *d, const StepData *sd, char *err, size_t errlen) {
    const SdArray *a, *b, *mc, *mm;
    if (CFG_PREFIX(sd_count)(sd, "nc", 1, 100000, &d->nc, err, errlen) ||
        CFG_PREFIX(sd_count)(sd, "nm", 1, 100000, &d->nm, err, errlen))
        return -1;
    d->n = d->nc + d->nm;
    if (!(a = CFG_PREFIX(sd_get)(sd, "support_s", 'f', 1, NULL, err, errlen)) ||
        !(b = CFG_PREFIX(sd_get)(sd, "dropper_s", 'f', 1, NULL, err, errlen)) ||
        !(mc = CFG_PREFIX(sd_get)(sd, "mass_c", 'f', 1, NULL, err, errlen)) ||
        !(mm = CFG_PREFIX(sd_get)(sd, "mass_m", 'f', 1, NULL, err, errlen)))
        return -1;
    d->ns = (int)a->shape[0];
    d->nd = (int)b->shape[0];
    d->nrc = (int)mc->shape[0];
    d->nrm = (int)mm->shape[0];
    return 0;
}

static size_t round8(size_t n) { return (n + 7u) / 8u * 8u; }

static size_t work_doubles(const ModelData *d) {
    const size_t nw = (size_t)(d->nc > d->nm ? d->nc : d->nm), nr = (size_t)(d->nrc > d->nrm ? d->nrc : d->nrm);
    return 3u * (size_t)d->n + (size_t)MODEL_MAX_CONTACTS * (size_t)d->nc + nw + 2u * (nr > 1 ? nr : 1);
}

size_t CFG_PREFIX(model_bytes)(const StepData *sd, char *err, size_t errlen) {
    ModelData d;
    memset(&d, 0, sizeof(d));
    if (read_sizes(&d, sd, err, errlen)) return 0;
    return round8(sizeof(Model)) + work_doubles(&d) * sizeof(double);
}

int CFG_PREFIX(model_bind)(void *mem, const StepData *sd, char *err, size_t errlen) {
    Model *m = (Model *)mem;
    ModelData *d = &m->d;
    double *w;
    if (read_sizes(d, sd, err, errlen)) return -1;
    if (SD_REAL("span", &d->span) || SD_REAL("window_length", &d->window_length) || SD_REAL("s_shift", &d->s_shift) ||
        SD_REAL("wave_speed", &d->wave_speed) || SD_REAL("mass_arm", &d->mass_arm) || SD_REAL("k_arm", &d->k_arm) ||
        SD_REAL("c_arm", &d->c_arm) || SD_REAL("mass_sup", &d->mass_sup) || SD_REAL("k_sup", &d->k_sup) ||
        SD_REAL("c_sup", &d->c_sup) ||
        SD_REAL("offset_spread_max", &d->offset_spread_max) || SD_REAL("x_start_default", &d->x_start_default) ||
        SD_REAL("bay_curvature", &d->bay_curvature))
        return -1;
    if (!(d->span > 0.0) || !(d->window_length > d->s_shift) || !(d->s_shift > 0.0) || !(d->wave_speed > 0.0)) {
        snprintf(err, errlen, "step data out of range: span %g m, window %g m, s_shift %g m, wave speed %g m/s", d->span,
                 d->window_length, d->s_shift, d->wave_speed);
        return -1;
    }
    if (!(d->minv_wire = sd_array(sd, "minv_wire", 1, d->n, 0, err, errlen)) ||
        !(d->k_wire = sd_array(sd, "k_wire", 1, d->n, 0, err, errlen)) ||
        !(d->c_wire = sd_array(sd, "c_wire", 1, d->n, 0, err, errlen)) ||
        !(d->u_c = sd_array(sd, "u_c", 2, d->ns, d->nc, err, errlen)) ||
        !(d->u_m = sd_array(sd, "u_m", 2, d->ns, d->nm, err, errlen)) ||
        !(d->mr_c = sd_array(sd, "mass_rows_c", 2, d->nrc, d->nc, err, errlen)) ||
        !(d->mr_m = sd_array(sd, "mass_rows_m", 2, d->nrm, d->nm, err, errlen)) ||
        !(d->w_c = sd_array(sd, "w_c", 2, d->nrc, d->nrc, err, errlen)) ||
        !(d->w_m = sd_array(sd, "w_m", 2, d->nrm, d->nrm, err, errlen)) ||
        !(d->pd_c = sd_array(sd, "pd_c", 2, d->nd, d->nc, err, errlen)) ||
        !(d->pd_m = sd_array(sd, "pd_m", 2, d->nd, d->nm, err, errlen)) ||
        !(d->t0 = sd_array(sd, "t0", 1, d->nd, 0, err, errlen)) ||
        !(d->k_dropper = sd_array(sd, "k_dropper", 1, d->nd, 0, err, errlen)) ||
        !(d->shift_ct = sd_array(sd, "shift_ct", 2, d->nc, d->nc, err, errlen)) ||
        !(d->shift_mt = sd_array(sd, "shift_mt", 2, d->nm, d->nm, err, errlen)))
        return -1;
    {
        int dd;
        for (dd = 0; dd < d->nd; dd++)
            if (!(d->k_dropper[dd] > 0.0)) {
                snprintf(err, errlen, "step data out of range: k_dropper[%d] = %g N/m must be > 0", dd, d->k_dropper[dd]);
                return -1;
            }
    }
    {
        const SdArray *hx = CFG_PREFIX(sd_get)(sd, "hanger_x", 'f', 1, NULL, err, errlen);
        if (!hx) return -1;
        d->nh = (int)hx->shape[0];
        d->hanger_x = (const double *)hx->data;
        if (d->nh < 2) {
            snprintf(err, errlen, "step data hanger_x: %d hangers, a span needs at least its two supports", d->nh);
            return -1;
        }
        if (!(d->hanger_z = sd_array(sd, "hanger_z", 1, d->nh, 0, err, errlen))) return -1;
    }
    {
        const SdArray *b, *e;
        if (CFG_PREFIX(sd_count)(sd, "absorbing", 0, 1, &d->absorbing, err, errlen)) return -1;
        if (!(b = CFG_PREFIX(sd_get)(sd, "ca_c", 'f', 1, NULL, err, errlen)) ||
            !(e = CFG_PREFIX(sd_get)(sd, "ca_m", 'f', 1, NULL, err, errlen)))
            return -1;
        d->nac = (int)b->shape[0];
        d->nam = (int)e->shape[0];
        d->ca_c = (const double *)b->data;
        d->ca_m = (const double *)e->data;
        if (!(d->la_c = sd_array(sd, "la_c", 2, d->nac, d->nc, err, errlen)) ||
            !(d->la_m = sd_array(sd, "la_m", 2, d->nam, d->nm, err, errlen)))
            return -1;
    }
    w = (double *)(void *)((char *)mem + round8(sizeof(Model)));
    m->q = w;
    m->v = m->q + d->n;
    m->f = m->v + d->n;
    m->phi = m->f + d->n;
    m->work = m->phi + (size_t)MODEL_MAX_CONTACTS * (size_t)d->nc;
    m->small = m->work + (d->nc > d->nm ? d->nc : d->nm);
    return 0;
}

int CFG_PREFIX(model_start)(void *model, FmuValues *v, char *err, size_t errlen) {
    Model *m = (Model *)model;
    const ModelData *d = &m->d;
    int k, rc;
    double lo, hi, lead, x0;
    lo = hi = v->r.contact_offset[0];
    for (k = 1; k < v->i.n_contacts; k++) {
        if (v->r.contact_offset[k] < lo) lo = v->r.contact_offset[k];
        if (v->r.contact_offset[k] > hi) hi = v->r.contact_offset[k];
    }
    if (hi - lo > d->offset_spread_max + 1e-9) {
        snprintf(err, errlen,
                 "contact offsets spread over %g m but the window's central part holds at most %g m: every contact "
                 "must stay half a span from the rear end; use more spans",
                 hi - lo, d->offset_spread_max);
        return -1;
    }
    if ((rc = CFG_PREFIX(model_check_inputs)(m, v)) != 0) {
        CFG_PREFIX(model_explain)(m, v, rc, 0.0, err, errlen);
        return -1;
    }
    memset(m->q, 0, (size_t)d->n * sizeof(double));
    memset(m->v, 0, (size_t)d->n * sizeof(double));
    m->n_shifts = 0.0;
    v->i.n_slack = 0;
    lead = hi;
    x0 = v->r.x_start < 0 ? d->x_start_default : v->r.x_start;
    v->r.x_train = x0;
    /* ModalParameters.window_start: leading contact in [s_shift - L, s_shift) */
    m->x_window = (floor((x0 + lead - d->s_shift) / d->span) + 1.0) * d->span;
    CFG_PREFIX(model_outputs)(m, v);
    return 0;
}

void CFG_PREFIX(model_explain)(const void *model, const FmuValues *v, int code, double t, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    if (code == ERR_SPEED)
        snprintf(err, errlen, "speed = %g m/s: must be finite and >= 0 (the window only shifts forward)", v->r.speed);
    else if (code == ERR_WAVE_SPEED)
        snprintf(err, errlen,
                 "speed = %g m/s: must stay below the contact-wire wave speed %.4g m/s (sqrt(T / rho A)); at or above "
                 "it the wire cannot respond ahead of the pantograph",
                 v->r.speed, m->d.wave_speed);
    else if (code >= ERR_FORCE && code < ERR_FORCE + MODEL_MAX_CONTACTS)
        snprintf(err, errlen, "contact[%d].force = %g N: contact forces must be finite", code - ERR_FORCE + 1,
                 v->r.contact_force[code - ERR_FORCE]);
    else if (code == ERR_NOT_FINITE)
        snprintf(err, errlen, "the modal state is no longer finite after t = %g s (speed %g m/s, contact[1].force %g N)",
                 t, v->r.speed, v->r.contact_force[0]);
    else
        snprintf(err, errlen, "model error %d", code);
}

/* state: x_window, n_shifts, q, v */
size_t CFG_PREFIX(model_state_doubles)(const void *model) { return 2u + 2u * (size_t)((const Model *)model)->d.n; }

void CFG_PREFIX(model_state_save)(const void *model, double *out) {
    const Model *m = (const Model *)model;
    const size_t n = (size_t)m->d.n;
    out[0] = m->x_window;
    out[1] = m->n_shifts;
    memcpy(out + 2, m->q, n * sizeof(double));
    memcpy(out + 2 + n, m->v, n * sizeof(double));
}

int CFG_PREFIX(model_state_check)(const void *model, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    double x_window, n_shifts;
    int k;
    memcpy(&x_window, in, sizeof(double));
    memcpy(&n_shifts, in + 1, sizeof(double));
    const double reach = 2.0 * CFG_MAX_POSITION + CFG_MAX_OFFSET; /* ports.OUTPUT_BOUNDS of a line position */
    const int n = m->d.n;
    int i;
    /* the window shifts one span at a time, forward, along at most `reach` of line */
    if (!(n_shifts >= 0.0) || n_shifts != floor(n_shifts) || n_shifts > reach / m->d.span + 1.0) {
        snprintf(err, errlen, "the FMU state's shift count %g is not a whole number in 0..%.0f (spans of %g m along "
                 "%g m of line)", n_shifts, floor(reach / m->d.span + 1.0), m->d.span, reach);
        return -1;
    }
    if (!(fabs(x_window) <= reach + m->d.window_length)) {
        snprintf(err, errlen, "the FMU state's window rear end x_window = %g m is beyond any line (|x| <= %g m)",
                 x_window, reach + m->d.window_length);
        return -1;
    }
    if (v->i.n_slack < 0 || v->i.n_slack > m->d.nd) {
        snprintf(err, errlen, "the FMU state's n_slack = %d is not a count of this window's %d droppers",
                 (int)v->i.n_slack, m->d.nd);
        return -1;
    }
    /* unit sine shapes: a modal coordinate is (2 / LT) int w sin, at most twice the largest |w| of
     * the wire, and the wire stays within the pantograph's input ranges (|z| <= CFG_MAX_WIRE_HEIGHT,
     * |dz/dt| <= CFG_MAX_WIRE_VELOCITY) */
    for (i = 0; i < 2 * n; i++) {
        const double bound = i < n ? 2.0 * CFG_MAX_WIRE_HEIGHT : 2.0 * CFG_MAX_WIRE_VELOCITY, x = in[2 + i];
        if (!(fabs(x) <= bound)) {
            snprintf(err, errlen, "the FMU state's modal %s %s[%d] = %g %s is beyond what a wire within |z| <= %g m "
                     "and |dz/dt| <= %g m/s reaches (|%s| <= %g)", i < n ? "displacement" : "velocity", i < n ? "q" : "v",
                     i % n, x, i < n ? "m" : "m/s", CFG_MAX_WIRE_HEIGHT, CFG_MAX_WIRE_VELOCITY, i < n ? "q" : "v", bound);
            return -1;
        }
    }
    for (k = 0; k < v->i.n_contacts; k++) {
        const double s = (v->r.x_train + v->r.contact_offset[k]) - x_window;
        if (!(s >= 0.0 && s <= m->d.window_length)) {
            snprintf(err, errlen,
                     "the FMU state puts contact point %d at s = %g m, outside the window [0, %g] m (x_train %g m, "
                     "window rear end %g m)",
                     k + 1, s, m->d.window_length, v->r.x_train, x_window);
            return -1;
        }
    }
    return 0;
}

void CFG_PREFIX(model_state_load)(void *model, const double *in) {
    Model *m = (Model *)model;
    const size_t n = (size_t)m->d.n;
    m->x_window = in[0];
    m->n_shifts = in[1];
    memcpy(m->q, in + 2, n * sizeof(double));
    memcpy(m->v, in + 2 + n, n * sizeof(double));
}
