/* The lumped pantograph's binding to its step data, its start at static equilibrium, its saved
 * state and its messages (see pantograph_lumped.h). Outside the step path: these may format text. */
#include "pantograph_lumped.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define SD_REAL(name, out) CFG_PREFIX(sd_real)(sd, name, out, err, errlen)

#define sd_array(sd, name, ndim, n0, n1, err, errlen) \
    ((const double *)CFG_PREFIX(sd_data)(sd, name, 'f', ndim, n0, n1, err, errlen))

static int copy_per_strip(const StepData *sd, const char *name, double *out, char *err, size_t errlen) {
    const double *a = sd_array(sd, name, 1, PL_MAX_STRIPS, 0, err, errlen);
    if (!a) return -1;
    memcpy(out, a, PL_MAX_STRIPS * sizeof(double));
    return 0;
}

size_t CFG_PREFIX(model_bytes)(const StepData *sd, char *err, size_t errlen) {
    (void)sd;
    (void)err;
    (void)errlen;
    return sizeof(Model);
}

int CFG_PREFIX(model_bind)(void *mem, const StepData *sd, char *err, size_t errlen) {
    Model *m = (Model *)mem;
    ModelData *d = &m->d;
    int s;
    if (CFG_PREFIX(sd_count)(sd, "n_bodies", 2, PL_MAX_BODIES, &d->n, err, errlen) ||
        CFG_PREFIX(sd_count)(sd, "hardware", 0, 1, &d->hardware, err, errlen) ||
        SD_REAL("static_force", &d->static_force) || SD_REAL("aero_coefficient", &d->aero_coefficient) ||
        SD_REAL("contact_stiffness", &d->kc) || copy_per_strip(sd, "step_bound", d->bound, err, errlen))
        return -1;
    if (!(d->kc > 0.0) || !(d->static_force >= 0.0) || !(d->aero_coefficient >= 0.0)) {
        snprintf(err, errlen, "step data out of range: contact_stiffness %g N/m, static_force %g N, aero_coefficient %g",
                 d->kc, d->static_force, d->aero_coefficient);
        return -1;
    }
    if (!(d->minv = sd_array(sd, "minv", 1, d->n, 0, err, errlen)) ||
        !(d->K = sd_array(sd, "K", 2, d->n, d->n, err, errlen)) ||
        !(d->C = sd_array(sd, "C", 2, d->n, d->n, err, errlen)))
        return -1;
    if (!d->hardware) return 0;
    if (!(d->mf = sd_array(sd, "hw_mf", 1, d->n - 1, 0, err, errlen)) ||
        !(d->kf = sd_array(sd, "hw_kf", 1, d->n - 1, 0, err, errlen)) ||
        !(d->cf = sd_array(sd, "hw_cf", 1, d->n - 1, 0, err, errlen)) ||
        !(d->muf = sd_array(sd, "hw_muf", 1, d->n - 1, 0, err, errlen)) ||
        copy_per_strip(sd, "hw_ms", d->ms, err, errlen) || copy_per_strip(sd, "hw_js", d->js, err, errlen) ||
        copy_per_strip(sd, "hw_ke", d->ke, err, errlen) || copy_per_strip(sd, "hw_ce", d->ce, err, errlen) ||
        SD_REAL("hw_link_half_span", &d->b) || SD_REAL("hw_backlash", &d->gap) ||
        SD_REAL("hw_bump_clearance", &d->s_bump) || SD_REAL("hw_bump_stiffness", &d->k_bump) ||
        SD_REAL("hw_pneumatic_tau", &d->tau_pn) || SD_REAL("hw_air_stiffness", &d->k_air) ||
        SD_REAL("hw_friction_velocity", &d->v_eps))
        return -1;
    for (s = 0; s < PL_MAX_STRIPS; s++)
        if (!(d->ms[s] > 0.0) || !(d->js[s] > 0.0)) {
            snprintf(err, errlen, "step data out of range: hw_ms[%d] = %g kg, hw_js[%d] = %g kg m^2 must be > 0", s,
                     d->ms[s], s, d->js[s]);
            return -1;
        }
    if (!(d->tau_pn > 0.0) || !(d->v_eps > 0.0)) {
        snprintf(err, errlen, "step data out of range: hw_pneumatic_tau %g s, hw_friction_velocity %g m/s must be > 0",
                 d->tau_pn, d->v_eps);
        return -1;
    }
    d->bump = d->s_bump > 0.0; /* bump_clearance 0: no bump stops (model.py: bump_clearance or inf) */
    return 0;
}

/* model.head_height_at_rest: strips engage from the lowest wire up; the head height where the
 * touching contacts carry `force`, and which of the ns wires (every strip's wire 1, then wire 2) touch */
static double head_height_at_rest(double kc, const double *z_wire, int ns, double force, int *active) {
    int order[2 * PL_MAX_STRIPS], i, j, n_active;
    double zh = 0.0;
    for (i = 0; i < ns; i++) order[i] = i;
    for (i = 1; i < ns; i++)
        for (j = i; j > 0 && z_wire[order[j]] < z_wire[order[j - 1]]; j--) {
            const int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    for (n_active = 1; n_active <= ns; n_active++) {
        double sum = 0.0;
        for (i = 0; i < n_active; i++) sum += z_wire[order[i]];
        zh = (force / kc + sum) / n_active;
        if (n_active == ns || zh <= z_wire[order[n_active]]) break;
    }
    for (i = 0; i < ns; i++) active[i] = 0;
    for (i = 0; i < n_active && i < ns; i++) active[order[i]] = 1;
    return zh;
}

int CFG_PREFIX(model_start)(void *model, FmuValues *v, char *err, size_t errlen) {
    Model *m = (Model *)model;
    const ModelData *d = &m->d;
    const int ns = v->i.n_strips;
    const double speed = v->r.speed;
    int s, active[2 * PL_MAX_STRIPS];
    double zw[2 * PL_MAX_STRIPS];
    if (ns < 1 || ns > PL_MAX_STRIPS) {
        snprintf(err, errlen, "n_strips = %d: must be in 1..%d", ns, PL_MAX_STRIPS);
        return -1;
    }
    if (!(v->r.CFG_STEP <= d->bound[ns - 1])) {
        snprintf(err, errlen,
                 "step = %g s exceeds the stability bound %.4g s of the %s pantograph with %d strip(s) in contact with "
                 "two wires each; use a smaller step",
                 v->r.CFG_STEP, d->bound[ns - 1], d->hardware ? "hardware-like" : "lumped", ns);
        return -1;
    }
    memset(m->x, 0, sizeof(m->x));
    memset(m->v, 0, sizeof(m->v));
    memset(m->zs, 0, sizeof(m->zs));
    memset(m->vs, 0, sizeof(m->vs));
    memset(m->th, 0, sizeof(m->th));
    memset(m->ths, 0, sizeof(m->ths));
    memset(m->yw, 0, sizeof(m->yw));
    memset(m->force, 0, sizeof(m->force));
    memset(m->force2, 0, sizeof(m->force2));
    memset(m->events, 0, sizeof(m->events));
    memset(m->t_off, 0, sizeof(m->t_off));
    memset(m->contact, 0, sizeof(m->contact));
    m->ns = ns;
    m->f_ref = d->static_force + d->aero_coefficient * speed * speed;
    m->f_pn = m->f_ref;
    for (s = 0; s < ns; s++) {
        zw[s] = v->r.strip_z_wire[s];
        zw[ns + s] = v->r.strip_z_wire2[s];
    }
    m->z_head0 = head_height_at_rest(d->kc, zw, 2 * ns, m->f_ref, active);
    for (s = 0; s < ns; s++) {
        m->force[s] = active[s] ? d->kc * (m->z_head0 - zw[s]) : 0.0;
        m->force2[s] = active[ns + s] ? d->kc * (m->z_head0 - zw[ns + s]) : 0.0;
        m->contact[s] = active[s] || active[ns + s];
    }
    CFG_PREFIX(pl_outputs)(m, v);
    return 0;
}

void CFG_PREFIX(model_explain)(const void *model, const FmuValues *v, int code, double t, char *err, size_t errlen) {
    const Model *m = (const Model *)model;
    if (code == ERR_NOT_FINITE)
        snprintf(err, errlen,
                 "the pantograph's state is no longer finite after t = %g s (speed %g m/s, strip[1].z_wire %g m, "
                 "strip[1].force %g N)",
                 t, v->r.speed, v->r.strip_z_wire[0], m->force[0]);
    else
        snprintf(err, errlen, "model error %d", code);
}

/* state: ns, x, v, zs, vs, th, ths, yw, f_pn, f_ref, z_head0, force, contact, events, t_off, force2 */
#define STATE_DOUBLES (1 + 2 * PL_MAX_BODIES + 5 * PL_MAX_STRIPS + 3 + 5 * PL_MAX_STRIPS)

size_t CFG_PREFIX(model_state_doubles)(const void *model) {
    (void)model;
    return STATE_DOUBLES;
}

#define PUT(arr, len)                                         \
    do {                                                      \
        memcpy(out + k, arr, (size_t)(len) * sizeof(double)); \
        k += (len);                                           \
    } while (0)
#define GET(arr, len)                                       \
    do {                                                    \
        memcpy(arr, in + k, (size_t)(len) * sizeof(double)); \
        k += (len);                                         \
    } while (0)

void CFG_PREFIX(model_state_save)(const void *model, double *out) {
    const Model *m = (const Model *)model;
    size_t k = 0;
    int s;
    out[k++] = m->ns;
    PUT(m->x, PL_MAX_BODIES);
    PUT(m->v, PL_MAX_BODIES);
    PUT(m->zs, PL_MAX_STRIPS);
    PUT(m->vs, PL_MAX_STRIPS);
    PUT(m->th, PL_MAX_STRIPS);
    PUT(m->ths, PL_MAX_STRIPS);
    PUT(m->yw, PL_MAX_STRIPS);
    out[k++] = m->f_pn;
    out[k++] = m->f_ref;
    out[k++] = m->z_head0;
    PUT(m->force, PL_MAX_STRIPS);
    for (s = 0; s < PL_MAX_STRIPS; s++) out[k++] = m->contact[s];
    PUT(m->events, PL_MAX_STRIPS);
    PUT(m->t_off, PL_MAX_STRIPS);
    PUT(m->force2, PL_MAX_STRIPS);
}

int CFG_PREFIX(model_state_check)(const void *model, const FmuValues *v, const double *in, char *err, size_t errlen) {
    const size_t base = 1 + 2 * PL_MAX_BODIES + 5 * PL_MAX_STRIPS + 3 + PL_MAX_STRIPS;
    int s;
    (void)model;
    if (in[0] != (double)v->i.n_strips) {
        snprintf(err, errlen, "the FMU state is of %g strip(s) but n_strips = %d", in[0], (int)v->i.n_strips);
        return -1;
    }
    /* a state the model can reach, as the native catenaries check theirs: bodies and strips within twice
     * the port table's wire height and velocity, forces within twice the contact force a catenary takes,
     * time out of contact within a run */
    for (s = 0; s < 2 * PL_MAX_BODIES + 2 * PL_MAX_STRIPS; s++) {
        const int body = s < 2 * PL_MAX_BODIES, velocity = body ? s >= PL_MAX_BODIES : s >= 2 * PL_MAX_BODIES + PL_MAX_STRIPS;
        const double bound = 2.0 * (velocity ? CFG_MAX_WIRE_VELOCITY : CFG_MAX_WIRE_HEIGHT), x = in[1 + s];
        if (!(fabs(x) <= bound)) {
            snprintf(err, errlen, "the FMU state's %s %s %d = %g %s is beyond %g %s: not a state the pantograph can reach",
                     body ? "body" : "strip", velocity ? "velocity" : "position",
                     (body ? s % PL_MAX_BODIES : (s - 2 * PL_MAX_BODIES) % PL_MAX_STRIPS) + 1, x, velocity ? "m/s" : "m",
                     bound, velocity ? "m/s" : "m");
            return -1;
        }
    }
    for (s = 0; s < 3 + PL_MAX_STRIPS; s++) {
        /* f_pn, f_ref, z_head0, then the strip forces */
        const double x = in[1 + 2 * PL_MAX_BODIES + 5 * PL_MAX_STRIPS + s];
        const double bound = 2.0 * (s == 2 ? CFG_MAX_WIRE_HEIGHT : CFG_MAX_CONTACT_FORCE);
        if (!(fabs(x) <= bound)) {
            snprintf(err, errlen, "the FMU state's %s = %g is beyond %g: not a state the pantograph can reach",
                     s == 0 ? "pneumatic force" : s == 1 ? "pneumatic reference force" : s == 2 ? "head start height"
                                                                                          : "strip force",
                     x, bound);
            return -1;
        }
    }
    for (s = 0; s < PL_MAX_STRIPS; s++) {
        const double f2 = in[base + 3 * PL_MAX_STRIPS + s];
        if (!(fabs(f2) <= 2.0 * CFG_MAX_CONTACT_FORCE)) {
            snprintf(err, errlen, "the FMU state's strip %d force on wire 2 = %g is beyond %g: not a state the "
                     "pantograph can reach", s + 1, f2, 2.0 * CFG_MAX_CONTACT_FORCE);
            return -1;
        }
    }
    for (s = 0; s < PL_MAX_STRIPS; s++) {
        const double c = in[base + s], e = in[base + PL_MAX_STRIPS + s], t_off = in[base + 2 * PL_MAX_STRIPS + s];
        if (!(t_off <= CFG_MAX_RUN_TIME)) {
            snprintf(err, errlen, "the FMU state's strip %d has been out of contact for %g s, more than a run (%g s)",
                     s + 1, t_off, CFG_MAX_RUN_TIME);
            return -1;
        }
        if ((c != 0.0 && c != 1.0) || !(e >= 0.0) || e != floor(e) || !(t_off >= 0.0)) {
            snprintf(err, errlen,
                     "the FMU state's strip %d has contact flag %g, %g losses of contact, %g s out of contact: the flag "
                     "must be 0 or 1 and the counts whole numbers >= 0",
                     s + 1, c, e, t_off);
            return -1;
        }
    }
    return 0;
}

void CFG_PREFIX(model_state_load)(void *model, const double *in) {
    Model *m = (Model *)model;
    size_t k = 0;
    int s;
    m->ns = (int)in[k++];
    GET(m->x, PL_MAX_BODIES);
    GET(m->v, PL_MAX_BODIES);
    GET(m->zs, PL_MAX_STRIPS);
    GET(m->vs, PL_MAX_STRIPS);
    GET(m->th, PL_MAX_STRIPS);
    GET(m->ths, PL_MAX_STRIPS);
    GET(m->yw, PL_MAX_STRIPS);
    m->f_pn = in[k++];
    m->f_ref = in[k++];
    m->z_head0 = in[k++];
    GET(m->force, PL_MAX_STRIPS);
    for (s = 0; s < PL_MAX_STRIPS; s++) m->contact[s] = in[k++] != 0.0;
    GET(m->events, PL_MAX_STRIPS);
    GET(m->t_off, PL_MAX_STRIPS);
    GET(m->force2, PL_MAX_STRIPS);
}
