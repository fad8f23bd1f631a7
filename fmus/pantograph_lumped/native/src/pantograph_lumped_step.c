/* The lumped pantograph's steps and outputs (see pantograph_lumped.h): ports of the numba kernels
 * of fmus/pantograph_lumped/kernels.py, whose docstrings are the specification, in the same
 * operation order (built with -ffp-contract=off: the same numbers). No allocation, file or text. */
#include "pantograph_lumped.h"

#include <math.h>

/* kernels.advance: the chain with the strips rigid on the head, penalty contact per strip and wire */
void CFG_PREFIX(pl_advance)(Model *m, long n_steps, double h, double f_low) {
    const int n = m->d.n, ns = m->ns;
    const double kc = m->d.kc, *K = m->d.K, *C = m->d.C, *minv = m->d.minv;
    const double *zw = m->zw, *vzw = m->vzw, *zw2 = m->zw2, *vzw2 = m->vzw2;
    long j;
    int i, k, s;
    double zh, tau, fc;
    for (j = 0; j < n_steps; j++) {
        tau = j * h;
        zh = m->z_head0 + m->x[0];
        fc = 0.0;
        for (s = 0; s < ns; s++) {
            double pen = zh - (zw[s] + vzw[s] * tau);
            if (pen > 0.0) fc += kc * pen;
            pen = zh - (zw2[s] + vzw2[s] * tau);
            if (pen > 0.0) fc += kc * pen;
        }
        for (i = 0; i < n; i++) {
            double f = 0.0;
            for (k = 0; k < n; k++) f -= K[i * n + k] * m->x[k] + C[i * n + k] * m->v[k];
            if (i == 0) f += m->f_ref - fc;
            if (i == n - 1) f += f_low - m->f_ref;
            m->v[i] += h * minv[i] * f;
        }
        for (i = 0; i < n; i++) m->x[i] += h * m->v[i];
        /* contact state at the end of this step */
        zh = m->z_head0 + m->x[0];
        tau = (j + 1) * h;
        for (s = 0; s < ns; s++) {
            const int touching = zh - (zw[s] + vzw[s] * tau) > 0.0 || zh - (zw2[s] + vzw2[s] * tau) > 0.0;
            if (!touching) {
                m->t_off[s] += h;
                if (m->contact[s] == 1) m->events[s] += 1.0;
            }
            m->contact[s] = touching;
        }
    }
    zh = m->z_head0 + m->x[0];
    tau = n_steps * h;
    for (s = 0; s < ns; s++) {
        double pen = zh - (zw[s] + vzw[s] * tau);
        m->force[s] = pen > 0.0 ? kc * pen : 0.0;
        pen = zh - (zw2[s] + vzw2[s] * tau);
        m->force2[s] = pen > 0.0 ? kc * pen : 0.0;
    }
}

/* kernels.advance_hardware: frame with Coulomb friction, rolling strips on links with backlash and
 * bump stops, pneumatic uplift */
void CFG_PREFIX(pl_advance_hardware)(Model *m, long n_steps, double h, double f_target) {
    const ModelData *d = &m->d;
    const int nf = d->n - 1, ns = m->ns;
    const double ms = d->ms[ns - 1], js = d->js[ns - 1], ke = d->ke[ns - 1], ce = d->ce[ns - 1];
    const double kc = d->kc, b = d->b, z0 = m->z_head0;
    const double *zw = m->zw, *vzw = m->vzw, *zw2 = m->zw2, *vzw2 = m->vzw2, *yw = m->yw;
    double *xf = m->x, *vf = m->v, *af = m->af;
    long j;
    int i, s, e;
    double tau;
    for (j = 0; j < n_steps; j++) {
        tau = j * h;
        /* frame forces (joint i between body i and i + 1, the last one to the roof) */
        for (i = 0; i < nf; i++) af[i] = 0.0;
        for (i = 0; i < nf; i++) {
            double dx, dv, fj;
            if (i + 1 < nf) {
                dx = xf[i] - xf[i + 1];
                dv = vf[i] - vf[i + 1];
            } else {
                dx = xf[i];
                dv = vf[i];
            }
            fj = d->kf[i] * dx + d->cf[i] * dv + d->muf[i] * tanh(dv / d->v_eps);
            af[i] -= fj;
            if (i + 1 < nf) af[i + 1] += fj;
        }
        af[nf - 1] += m->f_pn - m->f_ref;
        for (s = 0; s < ns; s++) {
            double fz = 0.0, mt = 0.0, zc, pen, fc;
            for (e = 0; e < 2; e++) {
                const double y = e == 0 ? b : -b;
                const double dl = m->zs[s] + m->th[s] * y - xf[0];
                const double dlv = m->vs[s] + m->ths[s] * y - vf[0];
                const double half = 0.5 * d->gap;
                double el, fl;
                if (dl > half) el = dl - half;
                else if (dl < -half) el = dl + half;
                else el = 0.0;
                fl = ke * el + ce * dlv;
                if (d->bump) {
                    if (dl > d->s_bump) fl += d->k_bump * (dl - d->s_bump);
                    else if (dl < -d->s_bump) fl += d->k_bump * (dl + d->s_bump);
                }
                fz += fl;
                mt += fl * y;
            }
            zc = z0 + m->zs[s] + m->th[s] * yw[s];
            pen = zc - (zw[s] + vzw[s] * tau);
            fc = pen > 0.0 ? kc * pen : 0.0;
            pen = zc - (zw2[s] + vzw2[s] * tau);
            if (pen > 0.0) fc += kc * pen;
            m->vs[s] += h * (m->f_ref / ns - fz - fc) / ms;
            m->ths[s] += h * (-mt - fc * yw[s]) / js;
            af[0] += fz;
        }
        for (i = 0; i < nf; i++) vf[i] += h * af[i] / d->mf[i];
        for (i = 0; i < nf; i++) xf[i] += h * vf[i];
        for (s = 0; s < ns; s++) {
            m->zs[s] += h * m->vs[s];
            m->th[s] += h * m->ths[s];
        }
        /* pneumatic uplift: regulator towards the target, air spring on the lowest body's motion */
        m->f_pn += h * ((f_target - m->f_pn) / d->tau_pn - d->k_air * vf[nf - 1]);
        tau = (j + 1) * h;
        for (s = 0; s < ns; s++) {
            const double zc = z0 + m->zs[s] + m->th[s] * yw[s];
            const int touching = zc - (zw[s] + vzw[s] * tau) > 0.0 || zc - (zw2[s] + vzw2[s] * tau) > 0.0;
            if (!touching) {
                m->t_off[s] += h;
                if (m->contact[s] == 1) m->events[s] += 1.0;
            }
            m->contact[s] = touching;
        }
    }
    tau = n_steps * h;
    for (s = 0; s < ns; s++) {
        const double zc = z0 + m->zs[s] + m->th[s] * yw[s];
        const double pen = zc - (zw[s] + vzw[s] * tau), pen2 = zc - (zw2[s] + vzw2[s] * tau);
        m->force[s] = pen > 0.0 ? kc * pen : 0.0;
        m->force2[s] = pen2 > 0.0 ? kc * pen2 : 0.0;
    }
}

void CFG_PREFIX(pl_outputs)(const Model *m, FmuValues *v) {
    int s;
    double zh;
    if (m->d.hardware) {
        double sum = 0.0;
        for (s = 0; s < m->ns; s++) sum += m->zs[s];
        zh = m->z_head0 + sum / m->ns; /* np.mean */
    } else {
        zh = m->z_head0 + m->x[0];
    }
    v->r.z_head = zh;
    for (s = 0; s < PL_MAX_STRIPS; s++) {
        const int active = s < m->ns;
        v->r.strip_force[s] = active ? m->force[s] : 0.0;
        v->r.strip_force2[s] = active ? m->force2[s] : 0.0;
        v->b.strip_in_contact[s] = active ? m->contact[s] : 0;
        v->r.strip_z[s] = active && m->d.hardware ? m->z_head0 + m->zs[s] + m->th[s] * m->yw[s] : zh;
    }
}

int CFG_PREFIX(model_advance)(void *model, FmuValues *v, long n_sub) {
    Model *m = (Model *)model;
    const double speed = v->r.speed, h = v->r.CFG_STEP;
    /* parameters.uplift: static_force + aero_coefficient * speed^2 */
    const double uplift = m->d.static_force + m->d.aero_coefficient * speed * speed;
    int s, i;
    for (s = 0; s < m->ns; s++) {
        m->zw[s] = v->r.strip_z_wire[s];
        m->vzw[s] = v->b.extrapolate_wire ? v->r.strip_vz_wire[s] : 0.0;
        m->zw2[s] = v->r.strip_z_wire2[s];
        m->vzw2[s] = v->b.extrapolate_wire ? v->r.strip_vz_wire2[s] : 0.0;
    }
    if (m->d.hardware) {
        for (s = 0; s < m->ns; s++) m->yw[s] = v->r.strip_y_wire[s];
        CFG_PREFIX(pl_advance_hardware)(m, n_sub, h, uplift);
    } else {
        CFG_PREFIX(pl_advance)(m, n_sub, h, uplift);
    }
    for (i = 0; i < PL_MAX_BODIES; i++)
        if (!isfinite(m->x[i]) || !isfinite(m->v[i])) return ERR_NOT_FINITE;
    for (s = 0; s < m->ns; s++)
        if (!isfinite(m->zs[s]) || !isfinite(m->th[s]) || !isfinite(m->force[s]) || !isfinite(m->force2[s]))
            return ERR_NOT_FINITE;
    if (!isfinite(m->f_pn)) return ERR_NOT_FINITE;
    CFG_PREFIX(pl_outputs)(m, v);
    return 0;
}
