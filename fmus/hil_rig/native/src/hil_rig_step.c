/* One sample of the rig, its safety chain, its stability observer and its outputs: ports of
 * fmus/hil_rig/model.py (HilRig.sample, _adc, _check, StabilityObserver.book/verdict) and
 * kernels.servo_advance, in the same operation order. The step path: no allocation, file or text. */
#include "hil_rig.h"

#include <math.h>
#include <string.h>

/* model.quantise: rounded half to even (Python's round) to 2 FS / 2^bits, clipped; bits 0 = ideal */
static double quantise(double value, int bits, double fs) {
    double q, r;
    if (bits == 0) return value;
    q = 2.0 * fs / ldexp(1.0, bits);
    r = nearbyint(value / q) * q;
    r = r > -fs ? r : -fs;
    return r < fs - q ? r : fs - q;
}

/* kernels.servo_advance: n_steps of the servos by their exact one-step map, the commands u entering
 * the delay line; the rod speed saturates at v_max. Returns the new pos. */
static int servo_advance(const Servo *sv, int ns, double *x, double *v, double *line, int pos, const double *u,
                         int n_steps, double h, double v_max) {
    const int nd1 = sv->nd + 1;
    int i, s;
    for (i = 0; i < n_steps; i++) {
        pos = (pos + 1) % nd1;
        for (s = 0; s < ns; s++) {
            double *ln = line + (size_t)s * (size_t)nd1;
            double ua, xs, vs, xn, vn;
            ln[pos] = u[s];
            ua = sv->nd > 0 ? ln[(pos + 1) % nd1] : u[s];
            xs = x[s];
            vs = v[s];
            xn = sv->p00 * xs + sv->p01 * vs + sv->g0 * ua;
            vn = sv->p10 * xs + sv->p11 * vs + sv->g1 * ua;
            if (fabs(vn) > v_max) {
                const double vc = vs < v_max ? vs : v_max;
                vn = copysign(v_max, vn);
                xn = xs + 0.5 * h * ((vc > -v_max ? vc : -v_max) + vn);
            }
            x[s] = xn;
            v[s] = vn;
        }
    }
    return pos;
}

/* model.two_wire_surface: the one surface a strip pressing with force meets on wires z1, z2 */
static void two_wire_surface(double z1, double vz1, double z2, double vz2, double force, double k, double *z,
                             double *vz) {
    if (force / k > fabs(z2 - z1)) {
        *z = 0.5 * (z1 + z2) - 0.5 * force / k;
        *vz = 0.5 * (vz1 + vz2);
    } else if (z1 <= z2) {
        *z = z1;
        *vz = vz1;
    } else {
        *z = z2;
        *vz = vz2;
    }
}

/* model.split_force: a strip's total force over wires z1, z2 by the penalty law */
static void split_force(double force, double z1, double z2, double k, double *f1, double *f2) {
    const double d = z2 - z1;
    if (force / k > fabs(d)) {
        *f2 = 0.5 * (force - k * d);
        *f1 = force - *f2;
    } else if (d >= 0) {
        *f1 = force;
        *f2 = 0.0;
    } else {
        *f1 = 0.0;
        *f2 = force;
    }
}

static double ramp(const RigData *d, double t) {
    double r;
    if (t >= d->ramp_time) return 1.0;
    r = t / d->ramp_time;
    return r * r * (3 - 2 * r);
}

static double rolled_off(Model *m, int s, double c) {
    const RigData *d = &m->d;
    double *xi = m->lp_in[s], *yo = m->lp_out[s], y;
    if (!d->has_lp) return c;
    y = d->lp_b[0] * c + d->lp_b[1] * xi[0] + d->lp_b[2] * xi[1] - d->lp_a[1] * yo[0] - d->lp_a[2] * yo[1];
    xi[1] = xi[0];
    xi[0] = c;
    yo[1] = yo[0];
    yo[0] = y;
    return y;
}

/* HilRig._adc: the cells now, and their A/D samples paired with the shoe's mean acceleration over
 * the sample that ended at t_k (into out) */
static void adc(Model *m, double *out) {
    const RigData *d = &m->d;
    int s;
    for (s = 0; s < m->ns; s++) {
        const double a = (m->v[s] - m->v_prev[s]) / d->T, a_nom = (m->vn[s] - m->vn_prev[s]) / d->T;
        double meas;
        m->v_prev[s] = m->v[s];
        m->vn_prev[s] = m->vn[s];
        m->f_lc[s] = m->f_c[s] - d->shoe_mass * a;
        meas = m->f_c[s] - d->shoe_mass * m->a_prev[s];
        meas += 0.0; /* force_noise: the native build has none */
        meas = quantise(meas, d->force_bits, d->force_fs);
        {
            const double a_board = d->inertia_from_model ? m->an_prev[s] : m->a_prev[s];
            out[s] = meas + d->m_nom * a_board;
            m->f_est[s] = meas + d->m_est * a_board;
        }
        m->a_prev[s] = a;
        m->an_prev[s] = a_nom;
    }
}

static int all_active(const Model *m, int from, int to) {
    int r;
    for (r = from; r < to; r++) {
        const double gr = m->win[r][1];
        if (!(m->win[r][0] > m->d.active_share * (gr > 1e-30 ? gr : 1e-30))) return 0;
    }
    return 1;
}

/* StabilityObserver.verdict over the last min(nw, RG_WIN_ROWS) windows */
static void verdict(Model *m) {
    const RigData *d = &m->d;
    const int have = m->nw < RG_WIN_ROWS ? (int)m->nw : RG_WIN_ROWS;
    const int n = d->grow_windows, lw = d->loss_windows;
    int r;
    if (have > n) {
        const int a = RG_WIN_ROWS - n - 1; /* first of the last n + 1 */
        double g_min = INFINITY, sum_gen = 0.0;
        for (r = a; r < RG_WIN_ROWS - 1; r++) {
            const double lo = m->win[r][2] > 1e-30 ? m->win[r][2] : 1e-30, g = m->win[r + 1][2] / lo;
            g_min = g < g_min ? g : g_min;
        }
        for (r = a + 1; r < RG_WIN_ROWS; r++) sum_gen += m->win[r][0];
        if (all_active(m, a + 1, RG_WIN_ROWS) && g_min > d->growth) {
            m->reason = OBS_GROWS;
            m->reason_val[0] = m->win[RG_WIN_ROWS - 1][2] / (m->win[a][2] > 1e-30 ? m->win[a][2] : 1e-30);
            m->reason_val[1] = sum_gen;
            m->reason_val[2] = 0.0;
            return;
        }
    }
    if (have >= lw) {
        const int a = RG_WIN_ROWS - lw;
        int loss = 1, sat = 1;
        double sum_gen = 0.0, sum_gross = 0.0, mean_loss = 0.0, mean_sat = 0.0;
        if (!all_active(m, a, RG_WIN_ROWS)) return;
        for (r = a; r < RG_WIN_ROWS; r++) {
            sum_gen += m->win[r][0];
            sum_gross += m->win[r][1];
            mean_loss += m->win[r][3];
            mean_sat += m->win[r][4];
            loss = loss && m->win[r][3] > d->loss_share;
            sat = sat && m->win[r][4] > d->loss_share;
        }
        if (loss || sat) {
            m->reason = loss ? OBS_LOSS : OBS_VALVE;
            m->reason_val[0] = (loss ? mean_loss : mean_sat) / lw;
            m->reason_val[1] = sum_gen;
            m->reason_val[2] = sum_gross;
        }
    }
}

/* StabilityObserver.book of one sample */
static void book(Model *m, const double *dz_c, const double *f_cat, const double *dz_w, int saturated,
                 const double *f_cat2, const double *dz_w2) {
    double sum_gen = 0.0, sum_gross = 0.0, ft = 0.0;
    int s, r, c;
    for (s = 0; s < m->ns; s++) {
        const double wr = m->f_c[s] * dz_c[s], wv = f_cat[s] * dz_w[s] + f_cat2[s] * dz_w2[s];
        m->w_real[s] += wr;
        m->w_virtual[s] += wv;
        sum_gen = s ? sum_gen + (wv - wr) : wv - wr;
        sum_gross = s ? sum_gross + fabs(wr) : fabs(wr);
        ft = s ? ft + m->f_c[s] : m->f_c[s];
    }
    m->gen += sum_gen;
    m->gross += sum_gross;
    m->fsum += ft;
    m->f2sum += ft * ft;
    m->nloss += ft <= 0.0;
    m->nsat += saturated;
    m->obs_i += 1;
    if (m->obs_i == m->d.n_win) {
        const double i = (double)m->obs_i, mean = m->fsum / i, var = m->f2sum / i - mean * mean;
        for (r = 0; r < RG_WIN_ROWS - 1; r++)
            for (c = 0; c < RG_WIN_COLS; c++) m->win[r][c] = m->win[r + 1][c];
        m->win[RG_WIN_ROWS - 1][0] = m->gen;
        m->win[RG_WIN_ROWS - 1][1] = m->gross;
        m->win[RG_WIN_ROWS - 1][2] = sqrt(var > 0.0 ? var : 0.0);
        m->win[RG_WIN_ROWS - 1][3] = (double)m->nloss / i;
        m->win[RG_WIN_ROWS - 1][4] = (double)m->nsat / i;
        m->nw += 1;
        m->obs_i = m->nloss = m->nsat = 0;
        m->gen = m->gross = m->fsum = m->f2sum = 0.0;
        if (!m->reason) verdict(m);
    }
}

/* HilRig._check: the safety chain on the rig's sensors, then the observer */
static int check(Model *m) {
    const RigData *d = &m->d;
    int s;
    for (s = 0; s < m->ns; s++) {
        const double x = m->x[s], v = m->v[s], err = x - m->xn[s];
        m->stop_strip = s;
        m->stop_value = x;
        if (fabs(x) > d->stroke_limit) return STOP_STROKE;
        m->stop_value = v;
        if (d->velocity_trip > 0.0 && fabs(v) > d->velocity_trip) return STOP_VELOCITY_TRIP;
        m->saturated[s] = fabs(v) >= d->v_max * (1 - 1e-12) ? m->saturated[s] + 1 : 0;
        m->stop_value = m->saturated[s] * d->T;
        if (m->saturated[s] * d->T > d->saturation_time) return STOP_SATURATION;
        m->stop_value = m->f_lc[s];
        if (fabs(m->f_lc[s]) > d->force_limit) return STOP_FORCE;
        m->stop_value = err;
        if (fabs(err) > d->tracking_limit) return STOP_TRACKING;
    }
    if (d->stability_stop && m->reason) return STOP_OBSERVER;
    return 0;
}

static void z_contact(const Model *m, double *zc) {
    int s;
    for (s = 0; s < m->ns; s++) zc[s] = m->x[s] + m->f_lc[s] / m->d.kc;
}

/* HilRig.sample: t_k to t_k+1 */
static int sample(Model *m, const double *z_wire, const double *vz_wire, const double *f_contact, double x_train,
                  const double *z_wire2, const double *vz_wire2, const double *f_contact2) {
    const RigData *d = &m->d;
    double f_sent[RG_MAX_STRIPS], f_sent2[RG_MAX_STRIPS], dz_w[RG_MAX_STRIPS], dz_w2[RG_MAX_STRIPS];
    double zc[RG_MAX_STRIPS], dz_c[RG_MAX_STRIPS], f_new[RG_MAX_STRIPS];
    double *last = m->pipe + (size_t)(d->delay_samples - 1) * RG_MAX_STRIPS;
    const double r = ramp(d, m->time);
    int s, saturated = 0;
    memcpy(f_sent, m->f_out, sizeof(f_sent));
    memcpy(f_sent2, m->f_out2, sizeof(f_sent2));
    for (s = 0; s < m->ns; s++) m->f_c[s] = f_contact[s] + f_contact2[s];
    memcpy(f_new, m->f_est, sizeof(f_new)); /* the board's newest contact-force estimate, for the surface */
    for (s = 0; s < m->ns; s++) {
        const double z1 = z_wire[s], z2 = z_wire2[s];
        double z, vz, az, u;
        two_wire_surface(z1, vz_wire[s], z2, vz_wire2[s], f_new[s], d->kp, &z, &vz);
        az = (vz - m->vz_prev[s]) / d->T;
        m->vz_prev[s] = vz;
        dz_w[s] = z1 - m->z_prev[s];
        dz_w2[s] = z2 - m->z2_prev[s];
        m->z_prev[s] = z1;
        m->z2_prev[s] = z2;
        u = z + rolled_off(m, s, d->a1 * vz + d->a2 * az);
        u = m->z0[s] + r * (u - m->z0[s]) - m->z_off[s];
        m->u[s] = quantise(u, d->stroke_bits, d->stroke_fs);
    }
    m->pos = servo_advance(&d->act, m->ns, m->x, m->v, m->line, m->pos, m->u, d->substeps, d->h, d->v_max);
    m->pos_nom = servo_advance(&d->nom, m->ns, m->xn, m->vn, m->line_nom, m->pos_nom, m->u, d->substeps, d->h, d->v_max);
    m->k += 1;
    m->time = (double)m->k * d->T;
    m->x_train = x_train;
    memmove(m->pipe, m->pipe + RG_MAX_STRIPS, (size_t)(d->delay_samples - 1) * RG_MAX_STRIPS * sizeof(double));
    adc(m, last);
    /* over the wires as the catenary names them now, which it applies the forces to */
    for (s = 0; s < m->ns; s++) split_force(m->pipe[s], m->z_prev[s], m->z2_prev[s], d->kp, m->f_out + s, m->f_out2 + s);
    z_contact(m, zc);
    for (s = 0; s < m->ns; s++) {
        dz_c[s] = zc[s] - m->zc_prev[s];
        saturated = saturated || fabs(m->v[s]) >= d->v_max * (1 - 1e-12);
    }
    book(m, dz_c, f_sent, dz_w, saturated, f_sent2, dz_w2);
    memcpy(m->zc_prev, zc, sizeof(zc));
    return check(m);
}

int CFG_PREFIX(rg_advance)(Model *m, long n, const double *z_wire, const double *vz_wire, const double *f_contact,
                           double x_train, double speed, const double *z_wire2, const double *vz_wire2,
                           const double *f_contact2) {
    double zw[RG_MAX_STRIPS], zw2[RG_MAX_STRIPS];
    long j;
    int s, rc;
    for (j = 0; j < n; j++) {
        for (s = 0; s < m->ns; s++) {
            const double t = (double)j * m->d.T;
            zw[s] = j ? z_wire[s] + vz_wire[s] * t : z_wire[s];
            zw2[s] = j ? z_wire2[s] + vz_wire2[s] * t : z_wire2[s];
        }
        rc = sample(m, zw, vz_wire, f_contact, x_train + speed * (double)(j + 1) * m->d.T, zw2, vz_wire2, f_contact2);
        if (rc) return rc;
    }
    return 0;
}

void CFG_PREFIX(rg_reset)(Model *m, const double *z_wire, const double *vz_wire, const double *force, double x_train,
                          const double *z_wire2, const double *vz_wire2) {
    const RigData *d = &m->d;
    const int nd1 = d->act.nd + 1, nn1 = d->nom.nd + 1;
    int s, i;
    for (s = 0; s < RG_MAX_STRIPS; s++) {
        const int on = s < m->ns;
        const double f = on ? force[s] : 0.0, z1 = on ? z_wire[s] : 0.0, z2 = on ? z_wire2[s] : CFG_MAX_WIRE_HEIGHT;
        double zw, vz, f1, f2, rest;
        two_wire_surface(z1, on ? vz_wire[s] : 0.0, z2, on ? vz_wire2[s] : 0.0, f, d->kp, &zw, &vz);
        split_force(f, z1, z2, d->kp, &f1, &f2);
        rest = zw - f / d->kc;
        m->z0[s] = zw;
        m->x[s] = m->xn[s] = rest;
        m->v[s] = m->vn[s] = 0.0;
        for (i = 0; i < nd1; i++) m->line[(size_t)s * (size_t)nd1 + (size_t)i] = rest;
        for (i = 0; i < nn1; i++) m->line_nom[(size_t)s * (size_t)nn1 + (size_t)i] = rest;
        m->u[s] = zw - f / d->kc;
        m->z_off[s] = f / d->kc;
        m->vz_prev[s] = vz;
        m->z_prev[s] = z1;
        m->z2_prev[s] = z2;
        m->v_prev[s] = m->vn_prev[s] = m->a_prev[s] = m->an_prev[s] = 0.0;
        m->lp_in[s][0] = m->lp_in[s][1] = m->lp_out[s][0] = m->lp_out[s][1] = 0.0;
        m->f_c[s] = m->f_lc[s] = m->f_est[s] = f;
        m->f_out[s] = f1;
        m->f_out2[s] = f2;
        m->saturated[s] = 0.0;
        for (i = 0; i < d->delay_samples; i++) m->pipe[(size_t)i * RG_MAX_STRIPS + (size_t)s] = f;
        m->w_real[s] = m->w_virtual[s] = 0.0;
    }
    z_contact(m, m->zc_prev);
    memset(m->win, 0, sizeof(m->win));
    m->gen = m->gross = m->fsum = m->f2sum = 0.0;
    m->obs_i = m->nloss = m->nsat = m->nw = 0;
    m->reason = 0;
    m->reason_val[0] = m->reason_val[1] = m->reason_val[2] = 0.0;
    m->pos = m->pos_nom = 0;
    m->x_train = x_train;
    m->k = 0;
    m->time = 0.0;
    m->stop_strip = 0;
    m->stop_value = 0.0;
}

/* model.stagger: A (4 |mod((x - x0) / 2L, 1) - 1/2| - 1), the modulo as numpy's (sign of the divisor) */
static double stagger(const RigData *d, double x) {
    double ph = fmod((x - d->x0) / (2 * d->span), 1.0);
    if (ph < 0.0) ph += 1.0;
    if (ph == 0.0) ph = 0.0;
    return d->stagger_amplitude * (4 * fabs(ph - 0.5) - 1);
}

void CFG_PREFIX(rg_outputs)(const Model *m, FmuValues *v) {
    const double y = stagger(&m->d, m->x_train);
    int s;
    for (s = 0; s < RG_MAX_STRIPS; s++) {
        const int on = s < m->ns;
        v->r.strip_force[s] = on ? m->f_out[s] : 0.0;
        v->r.strip_force2[s] = on ? m->f_out2[s] : 0.0;
        v->r.contact_z2[s] = CFG_MAX_WIRE_HEIGHT;
        v->r.contact_vz2[s] = 0.0;
        v->r.contact_z[s] = on ? m->x[s] + m->f_lc[s] / m->d.kc : 0.0;
        v->r.contact_vz[s] = on ? m->v[s] : 0.0;
        v->r.contact_y[s] = on ? y : 0.0;
        v->r.actuator_command[s] = on ? m->u[s] : 0.0;
        v->r.actuator_stroke[s] = on ? m->x[s] : 0.0;
        v->r.load_cell_force[s] = on ? m->f_lc[s] : 0.0;
        v->r.interface_energy_real[s] = on ? m->w_real[s] : 0.0;
        v->r.interface_energy_virtual[s] = on ? m->w_virtual[s] : 0.0;
    }
    v->b.loop_stable = !m->reason;
    v->r.identified_frequency = m->d.identified[0];
    v->r.identified_frequency_std = m->d.identified[1];
    v->r.identified_damping = m->d.identified[2];
    v->r.identified_damping_std = m->d.identified[3];
    v->r.identified_delay = m->d.identified[4];
    v->r.identified_delay_std = m->d.identified[5];
}

int CFG_PREFIX(model_advance)(void *model, FmuValues *v, long n_sub) {
    Model *m = (Model *)model;
    int s, rc = CFG_PREFIX(rg_advance)(m, n_sub, v->r.strip_z_wire, v->r.strip_vz_wire, v->r.contact_force,
                                       v->r.x_train, v->r.speed, v->r.strip_z_wire2, v->r.strip_vz_wire2,
                                       v->r.contact_force2);
    for (s = 0; s < m->ns && !rc; s++)
        if (!isfinite(m->x[s]) || !isfinite(m->v[s]) || !isfinite(m->f_out[s])) rc = ERR_NOT_FINITE;
    CFG_PREFIX(rg_outputs)(m, v);
    return rc;
}
