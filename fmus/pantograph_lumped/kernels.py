"""numba kernel of the lumped pantograph: n semi-implicit Euler steps with penalty contact.

Self-contained (numpy, numba, math only): loaded through fmus/common/numba_cache.py. Arrays and
scalars only; nothing allocates inside the step loop. Equations in README.md.
"""

import math

from numba import njit


@njit(cache=True)
def advance(x, v, minv, K, C, f_ref, f_low, z_head0, kc, zw, vzw, zw2, vzw2, h, n_steps,
            force, force2, contact, events, t_off):
    """Advance n_steps of h.

    x, v: body displacements / velocities from the reference configuration (updated in place).
    minv: 1 / mass; K, C: chain matrices; f_ref: uplift the springs are preloaded with (N, acts
    on the head in the reference configuration); f_low: uplift now on the lowest body (N).
    z_head0: head height (m, relative to nominal wire height) at x = 0; kc: strip penalty stiffness.
    zw, vzw: wire height and velocity at each strip at the start of the step; within it the wire
    moves on the straight line zw + vzw * tau. zw2, vzw2: the same of the second wire (each wire
    its own penalty contact; a wire out of reach adds nothing, so the sum is the one-wire sum).
    Out: force, force2 (N, per strip on wire 1 and 2, at the end), contact (1/0 per strip: touching
    either wire, at the end), events (count of contact losses per strip), t_off (time out of
    contact per strip, s).
    """
    n = x.shape[0]
    ns = zw.shape[0]
    for j in range(n_steps):
        tau = j * h
        zh = z_head0 + x[0]
        fc = 0.0
        for s in range(ns):
            pen = zh - (zw[s] + vzw[s] * tau)
            if pen > 0.0:
                fc += kc * pen
            pen = zh - (zw2[s] + vzw2[s] * tau)
            if pen > 0.0:
                fc += kc * pen
        for i in range(n):
            f = 0.0
            for k in range(n):
                f -= K[i, k] * x[k] + C[i, k] * v[k]
            if i == 0:
                f += f_ref - fc
            if i == n - 1:
                f += f_low - f_ref
            v[i] += h * minv[i] * f
        for i in range(n):
            x[i] += h * v[i]
        # contact state at the end of this step
        zh = z_head0 + x[0]
        tau = (j + 1) * h
        for s in range(ns):
            touching = zh - (zw[s] + vzw[s] * tau) > 0.0 or zh - (zw2[s] + vzw2[s] * tau) > 0.0
            if not touching:
                t_off[s] += h
                if contact[s] == 1:
                    events[s] += 1
            contact[s] = 1 if touching else 0
    zh = z_head0 + x[0]
    tau = n_steps * h
    for s in range(ns):
        pen = zh - (zw[s] + vzw[s] * tau)
        force[s] = kc * pen if pen > 0.0 else 0.0
        pen = zh - (zw2[s] + vzw2[s] * tau)
        force2[s] = kc * pen if pen > 0.0 else 0.0


# long function: a numba kernel, the step loop of the frame, strips, links and contacts sharing its locals
@njit(cache=True)
def advance_hardware(xf, vf, af, mf, kf, cf, muf, zs, vs, th, ths, ms, js, ke, ce, b, gap, s_bump, k_bump,
                     f_ref, f_pn, f_target, tau_pn, k_air, v_eps, z_head0, kc, zw, vzw, zw2, vzw2, yw, h,
                     n_steps, force, force2, contact, events, t_off):
    """Advance the hardware-like pantograph n_steps of h (semi-implicit Euler); equations in README.md.

    Frame: xf, vf (displacements / velocities of the frame bodies, top first, from the reference),
    af a work array of their size, mf masses, kf, cf, muf the spring, damper and Coulomb friction force of the joint below each
    (the last one to the roof), the friction regularised as mu tanh(v_rel / v_eps).
    Strips: zs, vs heave and th, ths roll (rad) of each strip from the reference; ms, js mass and
    roll inertia; each hangs on the top frame body by two links at lateral +-b, stiffness ke,
    damping ce, a dead band +-gap/2 (backlash) and bump stops beyond +-s_bump (stiffness k_bump).
    f_ref: static uplift the links and joints are preloaded with (the strips' share f_ref / ns);
    f_pn (array of 1, updated): pneumatic uplift on the lowest body, first order towards f_target
    with time constant tau_pn, and an air spring k_air relaxed by it.
    Contact of strip s at lateral yw[s]: height z_head0 + zs + th yw, penalty kc, never pulling, on
    each wire (zw, vzw and zw2, vzw2; both at the lateral yw[s]), force on wire 1 and wire 2 out.
    """
    nf = xf.shape[0]
    ns = zs.shape[0]
    for j in range(n_steps):
        tau = j * h
        # frame forces (joint j between body j and j+1, the last one to the roof)
        for i in range(nf):
            af[i] = 0.0
        for i in range(nf):
            if i + 1 < nf:
                dx, dv = xf[i] - xf[i + 1], vf[i] - vf[i + 1]
            else:
                dx, dv = xf[i], vf[i]
            fj = kf[i] * dx + cf[i] * dv + muf[i] * math.tanh(dv / v_eps)
            af[i] -= fj
            if i + 1 < nf:
                af[i + 1] += fj
        af[nf - 1] += f_pn[0] - f_ref
        for s in range(ns):
            fz = 0.0
            mt = 0.0
            for e in range(2):
                y = b if e == 0 else -b
                d = zs[s] + th[s] * y - xf[0]
                dd = vs[s] + ths[s] * y - vf[0]
                half = 0.5 * gap
                if d > half:
                    el = d - half
                elif d < -half:
                    el = d + half
                else:
                    el = 0.0
                fl = ke * el + ce * dd
                if d > s_bump:
                    fl += k_bump * (d - s_bump)
                elif d < -s_bump:
                    fl += k_bump * (d + s_bump)
                fz += fl
                mt += fl * y
            zc = z_head0 + zs[s] + th[s] * yw[s]
            pen = zc - (zw[s] + vzw[s] * tau)
            fc = kc * pen if pen > 0.0 else 0.0
            pen = zc - (zw2[s] + vzw2[s] * tau)
            if pen > 0.0:
                fc += kc * pen
            vs[s] += h * (f_ref / ns - fz - fc) / ms
            ths[s] += h * (-mt - fc * yw[s]) / js
            af[0] += fz
        for i in range(nf):
            vf[i] += h * af[i] / mf[i]
        for i in range(nf):
            xf[i] += h * vf[i]
        for s in range(ns):
            zs[s] += h * vs[s]
            th[s] += h * ths[s]
        # pneumatic uplift: regulator towards the target, air spring on the lowest body's motion
        f_pn[0] += h * ((f_target - f_pn[0]) / tau_pn - k_air * vf[nf - 1])
        tau = (j + 1) * h
        for s in range(ns):
            zc = z_head0 + zs[s] + th[s] * yw[s]
            touching = zc - (zw[s] + vzw[s] * tau) > 0.0 or zc - (zw2[s] + vzw2[s] * tau) > 0.0
            if not touching:
                t_off[s] += h
                if contact[s] == 1:
                    events[s] += 1
            contact[s] = 1 if touching else 0
    tau = n_steps * h
    for s in range(ns):
        zc = z_head0 + zs[s] + th[s] * yw[s]
        pen = zc - (zw[s] + vzw[s] * tau)
        force[s] = kc * pen if pen > 0.0 else 0.0
        pen = zc - (zw2[s] + vzw2[s] * tau)
        force2[s] = kc * pen if pen > 0.0 else 0.0
