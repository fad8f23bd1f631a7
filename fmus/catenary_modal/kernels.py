"""Numba kernels of the real-time modal catenary: the fixed-step integration of eq. 2 and the
outputs at the contact points (paper sec. 3.2). Arrays and scalars only; imports only numpy,
numba and math (loaded through fmus/common/numba_cache.py, so no relative imports here).

This docstring is the specification the native (C) build ports line by line.

STATE (in/out, owned by the caller)
  q       (N,)  float64  modal displacements, N = nc + nm: contact wire q[0:nc], messenger q[nc:N]
  v       (N,)  float64  modal velocities, same layout
  xs      (2,)  float64  xs[0] = x_train (m, line coordinate of the train reference point)
                         xs[1] = x_window (m, line coordinate of the window's rear end, a support)
  counters(2,)  int64    counters[0] = droppers slack in the last step, counters[1] = shifts done

INPUTS (constant over one call)
  n_steps int, h float (s), speed float (m/s)
  n_contacts int; offsets (MAX_CONTACTS,) m; forces (MAX_CONTACTS,) N, upward on the contact
  wire (only the first n_contacts are read); lead_offset float = max(offsets[0:n_contacts]).

STEP DATA (constant, from assembly.StepData; ns = n_spans - 1 interior supports, nd droppers)
  nc, nm int; window_length LT, span L, s_shift (m) float
  minv_wire (N,)  inverse diagonal wire modal masses 1/(rho A LT/2)          eq. 4
  k_wire    (N,)  diagonal wire modal stiffness                              eq. 7
  c_wire    (N,)  Rayleigh damping alpha m + beta k of the wires
  u_c (ns,nc), u_m (ns,nm)  shape values sin(i pi s_j/LT) at the interior supports s_j = j L
  mr_c (nrc,nc), mr_m (nrm,nm)  shape values at the lumped masses of each wire (registration arms
                  or messenger supports, then the dropper clamps; rows of zero mass left out)
  w_c (nrc,nrc), w_m (nrm,nrm)  Woodbury cores of those lumped masses (eq. 5 and the clamps)
  k_arm, c_arm    steady-arm stiffness/damping on the contact wire at each interior support
  k_sup, c_sup    messenger suspension stiffness/dashpot at each interior support   eq. 8
  pd_c (nd,nc), pd_m (nd,nm)  shape values at the droppers
  t0 (nd,)        static dropper tensions (N); k_dropper (nd,) stiffness of each dropper in tension (N/m)
  shift_c (nc,nc), shift_m (nm,nm)  shift projections, q_new = P q_old
    (`advance` takes their transposes shift_ct = P^T, shift_mt, C-contiguous: see step 8)
  hanger_x (nh,), hanger_z (nh,)  hangers of one profile period from x = 0 and their heights
                  (Line.profile_hangers: one span, or the whole section with installation errors;
                  the period is hanger_x[nh-1]); bay_curvature float = w / T of the contact wire (1/m)
                  (outputs only: the static profile, fmus.common.line.Line.static_height)

WORK ARRAYS (preallocated by the caller, contents irrelevant on entry)
  f (N,), phi (MAX_CONTACTS, nc), work (max(nc, nm),), small (2 * max(nrc, nrm, 1),)
  (f doubles as the velocity buffer of the shift, after step 6 has used it)

ONE STEP (`advance` repeats it n_steps times; all loops in increasing index order)
  1. f[i] = -k_wire[i] q[i] - c_wire[i] v[i]                         for i in 0..N-1
  2. droppers, d = 0..nd-1:
       zc = sum_i pd_c[d,i] q[i];  zm = sum_i pd_m[d,i] q[nc+i]
       T = t0[d] + k_dropper[d] (zm - zc)
       if T < 0: F = -t0[d], slack += 1   else: F = T - t0[d]       (bilinear, linearised about T0)
       f[i] += F pd_c[d,i] (i < nc);  f[nc+i] -= F pd_m[d,i] (i < nm)
  3. supports, j = 0..ns-1:
       contact wire: z = sum u_c[j,i] q[i]; w = sum u_c[j,i] v[i]; F = -k_arm z - c_arm w;
                     f[i] += F u_c[j,i]
       messenger:    same with u_m, q[nc+i], v[nc+i], k_sup, c_sup on f[nc+i]
  4. contacts, k = 0..n_contacts-1: s = (x_train + offsets[k]) - x_window;
       phi[k,:] = shape_row(nc, s, LT); f[i] += forces[k] phi[k,i]
  5. acceleration in place, a = M^-1 f (Woodbury):
       f[i] *= minv_wire[i]                                           for i in 0..N-1
       per block (contact: lo = 0, n = nc, u = mr_c, w = w_c; messenger: lo = nc, n = nm, u = mr_m,
       w = w_m), with r = the rows of u, if r > 0:
         y[j] = sum_i u[j,i] f[lo+i];  z[j] = sum_l w[j,l] y[l]   (y = small[0:r], z = small[r:2r])
         f[lo+i] -= minv_wire[lo+i] * (sum_j z[j] u[j,i])             (sum over j in increasing order)
  6. v[i] += h f[i];  q[i] += h v[i]                                  (semi-implicit Euler)
  7. x_train += h speed
  8. shift forward: if (x_train + lead_offset) - x_window >= s_shift:
       q[0:nc] = shift_c @ q[0:nc]; v[0:nc] = shift_c @ v[0:nc]: every new entry is the sum
       sum_j P[i,j] x[j] accumulated from 0.0 in increasing j, into work (q) and f (v), then copied
       back; then the messenger with shift_m on q[nc:N], v[nc:N]; x_window += L; counters[1] += 1.
       (The numba kernel reads P^T column by column, which is that same sum in the same order;
       a port may equally loop over the rows of P.)
  After the loop counters[0] = slack count of the last step.

shape_row(n, s, LT, out): out[i] = sin((i+1) theta), theta = pi s / LT, by the rotation
  recurrence s_1 = sin(theta), c_1 = cos(theta); s_{i+1} = s_i c_1 + c_i s_1, c_{i+1} = c_i c_1 - s_i s_1
  (error grows linearly in i; no per-mode transcendental call).

OUTPUTS (`outputs`, after a call to advance; speed = the current speed input): for
  k = 0..n_contacts-1, x = x_train + offsets[k], s = x - x_window, theta = pi s / LT:
  - modal sums over i = 0..nc-1 (increasing), with si = sin((i+1) theta), ci = cos((i+1) theta)
    from the recurrence of shape_row (si before the update is out[i]; ci likewise):
      zd = sum si q[i];  wd = sum si v[i];  gd = sum ((i+1) ci) q[i];  then gd *= pi / LT
    (dynamic displacement, its material velocity and its slope d zd / ds);
  - static profile: P = hanger_x[nh-1], r = x - P floor(x / P); bay j = the largest j <= nh - 2 with
    hanger_x[j] <= r (linear search from j = 0: while j < nh - 2 and r >= hanger_x[j+1], j += 1);
    a = hanger_x[j], b = hanger_x[j+1], za, zb their heights, e = (zb - za) / (b - a):
      zs = za + e (r - a) - 0.5 bay_curvature (r - a) (b - r)
      gs = e - 0.5 bay_curvature ((b - r) - (r - a))
  - x[k] = x; z[k] = zs + zd; vz[k] = wd + speed (gs + gd)
    (vz = dz/dt + speed dz/dx: the rate of the wire height under the moving point, as the FE
    catenary outputs it; ports.py).
  Support nearest contact 1: j = floor(s_0 / L + 0.5); x_support = x_window + j L;
  uplift = u_c[j-1] . q[0:nc] if 1 <= j <= ns else 0.

No allocation, no Python callback and no branch on history inside the loop except the shift
(once per span) and the dropper slack test; no fastmath, so a C port with plain double
arithmetic (-ffp-contract=off) reproduces the results to rounding.

ABSORBING END LAYERS (`advance_absorbing`, shift_scheme 'absorbing'; not in the native build):
every step is one step of `advance` (steps 1-8, the classic shift included), then the layers'
dashpots act on the new velocities (first-order operator splitting, stable for h * the largest
damping rate < 1, checked by the model at construction):
  9. per wire (contact: rows la_c (nac, nc), coefficients ca_c, v[0:nc]; messenger la_m, ca_m,
     v[nc:N]): f[i] = 0; for each dashpot j: w = sum_i row[j,i] v[i]; f[i] -= ca[j] w row[j,i];
     then a = M^-1 f exactly as step 5 (scaling, Woodbury per block); v[i] += h f[i].
  Extra inputs: la_c, ca_c, la_m, ca_m from assembly.absorbing_layers.
"""

import math

from numba import njit


@njit(cache=True)
def shape_row(n, s, window_length, out):
    """out[0:n] = sin((i + 1) pi s / LT) by the rotation recurrence."""
    theta = math.pi * s / window_length
    s1 = math.sin(theta)
    c1 = math.cos(theta)
    si = s1
    ci = c1
    for i in range(n):
        out[i] = si
        nxt = si * c1 + ci * s1
        ci = ci * c1 - si * s1
        si = nxt



@njit(cache=True)
def _project_pair(pt, q, v, lo, n, wq, wv):
    """q[lo:lo+n] = P q, v[lo:lo+n] = P v from the transpose pt = P^T, column by column: every
    entry is the sum over j in increasing order, as a row-by-row product would form it, but the
    inner loop runs over contiguous memory with independent accumulators (vectorised), and P is
    read once."""
    for i in range(n):
        wq[i] = 0.0
        wv[i] = 0.0
    for j in range(n):
        qj = q[lo + j]
        vj = v[lo + j]
        for i in range(n):
            wq[i] += pt[j, i] * qj
            wv[i] += pt[j, i] * vj
    for i in range(n):
        q[lo + i] = wq[i]
        v[lo + i] = wv[i]


@njit(cache=True)
def _woodbury(f, lo, n, minv, u, w, small):
    """In place on f[lo:lo+n] (already scaled by D^-1): f -= D^-1 U^T W U f."""
    ns = u.shape[0]
    if ns == 0:
        return
    for j in range(ns):
        acc = 0.0
        for i in range(n):
            acc += u[j, i] * f[lo + i]
        small[j] = acc
    for j in range(ns):
        acc = 0.0
        for l in range(ns):
            acc += w[j, l] * small[l]
        small[ns + j] = acc
    for i in range(n):
        acc = 0.0
        for j in range(ns):
            acc += small[ns + j] * u[j, i]
        f[lo + i] -= minv[lo + i] * acc


# long function: a numba kernel, the hot loop whose stages share its locals (the C twin mirrors it)
@njit(cache=True)
def advance(n_steps, h, speed, n_contacts, offsets, forces, lead_offset,
            q, v, xs, counters,
            nc, nm, window_length, span, s_shift,
            minv_wire, k_wire, c_wire,
            u_c, mr_c, w_c, k_arm, c_arm,
            u_m, mr_m, w_m, k_sup, c_sup,
            pd_c, pd_m, t0, k_dropper,
            shift_ct, shift_mt,
            f, phi, work, small):
    """Advance the state (q, v, xs, counters) by n_steps semi-implicit Euler steps (module docstring)."""
    n = nc + nm
    ns = u_c.shape[0]
    nd = t0.shape[0]
    slack = 0
    for _ in range(n_steps):
        x_train = xs[0]
        x_window = xs[1]
        # 1. wire elasticity and structural damping (diagonal)
        for i in range(n):
            f[i] = -k_wire[i] * q[i] - c_wire[i] * v[i]
        # 2. bilinear droppers
        slack = 0
        for d in range(nd):
            zc = 0.0
            for i in range(nc):
                zc += pd_c[d, i] * q[i]
            zm = 0.0
            for i in range(nm):
                zm += pd_m[d, i] * q[nc + i]
            t = t0[d] + k_dropper[d] * (zm - zc)
            if t < 0.0:
                fd = -t0[d]
                slack += 1
            else:
                fd = t - t0[d]
            for i in range(nc):
                f[i] += fd * pd_c[d, i]
            for i in range(nm):
                f[nc + i] -= fd * pd_m[d, i]
        # 3. steady arms (contact wire) and suspensions (messenger) at the interior supports
        for j in range(ns):
            z = 0.0
            w = 0.0
            for i in range(nc):
                z += u_c[j, i] * q[i]
                w += u_c[j, i] * v[i]
            fs = -k_arm * z - c_arm * w
            for i in range(nc):
                f[i] += fs * u_c[j, i]
            z = 0.0
            w = 0.0
            for i in range(nm):
                z += u_m[j, i] * q[nc + i]
                w += u_m[j, i] * v[nc + i]
            fs = -k_sup * z - c_sup * w
            for i in range(nm):
                f[nc + i] += fs * u_m[j, i]
        # 4. pantograph forces projected on the contact-wire shapes
        for k in range(n_contacts):
            s = (x_train + offsets[k]) - x_window
            shape_row(nc, s, window_length, phi[k])
            fk = forces[k]
            for i in range(nc):
                f[i] += fk * phi[k, i]
        # 5. a = M^-1 f
        for i in range(n):
            f[i] *= minv_wire[i]
        _woodbury(f, 0, nc, minv_wire, mr_c, w_c, small)
        _woodbury(f, nc, nm, minv_wire, mr_m, w_m, small)
        # 6. semi-implicit Euler
        for i in range(n):
            v[i] += h * f[i]
            q[i] += h * v[i]
        # 7. train position
        xs[0] = x_train + h * speed
        # 8. shift forward
        if (xs[0] + lead_offset) - x_window >= s_shift:
            _project_pair(shift_ct, q, v, 0, nc, work, f)
            _project_pair(shift_mt, q, v, nc, nm, work, f)
            xs[1] = x_window + span
            counters[1] += 1
    counters[0] = slack


@njit(cache=True)
def outputs(q, v, xs, speed, n_contacts, offsets, nc, window_length, span, hanger_x, hanger_z, bay_curvature,
            u_c, x_out, z_out, vz_out, support):
    """Contact-point outputs and the support uplift (module docstring, OUTPUTS).
    support (2,) receives [x_support, uplift_support]."""
    x_train = xs[0]
    x_window = xs[1]
    nh = hanger_x.shape[0]
    for k in range(n_contacts):
        x = x_train + offsets[k]
        s = x - x_window
        theta = math.pi * s / window_length
        s1 = math.sin(theta)
        c1 = math.cos(theta)
        si = s1
        ci = c1
        zd = 0.0
        wd = 0.0
        gd = 0.0
        for i in range(nc):
            zd += si * q[i]
            wd += si * v[i]
            gd += ((i + 1) * ci) * q[i]
            nxt = si * c1 + ci * s1
            ci = ci * c1 - si * s1
            si = nxt
        gd *= math.pi / window_length
        period = hanger_x[nh - 1]
        r = x - period * math.floor(x / period)
        j = 0
        while j < nh - 2 and r >= hanger_x[j + 1]:
            j += 1
        a = hanger_x[j]
        b = hanger_x[j + 1]
        za = hanger_z[j]
        e = (hanger_z[j + 1] - za) / (b - a)
        zs = za + e * (r - a) - 0.5 * bay_curvature * (r - a) * (b - r)
        gs = e - 0.5 * bay_curvature * ((b - r) - (r - a))
        x_out[k] = x
        z_out[k] = zs + zd
        vz_out[k] = wd + speed * (gs + gd)
    s0 = (x_train + offsets[0]) - x_window
    j = int(math.floor(s0 / span + 0.5))
    support[0] = x_window + j * span
    uplift = 0.0
    if j >= 1 and j <= u_c.shape[0]:
        for i in range(nc):
            uplift += u_c[j - 1, i] * q[i]
    support[1] = uplift



@njit(cache=True)
def _dashpot_forces(rows, coef, v, lo, n, f):
    """f[lo:lo+n] = -sum_j coef[j] (rows[j] . v[lo:lo+n]) rows[j]."""
    for i in range(n):
        f[lo + i] = 0.0
    for j in range(coef.shape[0]):
        w = 0.0
        for i in range(n):
            w += rows[j, i] * v[lo + i]
        g = -coef[j] * w
        for i in range(n):
            f[lo + i] += g * rows[j, i]


@njit(cache=True)
def advance_absorbing(n_steps, h, speed, n_contacts, offsets, forces, lead_offset,
                      q, v, xs, counters,
                      nc, nm, window_length, span, s_shift,
                      minv_wire, k_wire, c_wire,
                      u_c, mr_c, w_c, k_arm, c_arm,
                      u_m, mr_m, w_m, k_sup, c_sup,
                      pd_c, pd_m, t0, k_dropper,
                      shift_ct, shift_mt, la_c, ca_c, la_m, ca_m,
                      f, phi, work, small):
    """`advance` with the absorbing end layers (module docstring, ABSORBING END LAYERS)."""
    n = nc + nm
    for _ in range(n_steps):
        advance(1, h, speed, n_contacts, offsets, forces, lead_offset, q, v, xs, counters,
                nc, nm, window_length, span, s_shift, minv_wire, k_wire, c_wire,
                u_c, mr_c, w_c, k_arm, c_arm, u_m, mr_m, w_m, k_sup, c_sup, pd_c, pd_m, t0, k_dropper,
                shift_ct, shift_mt, f, phi, work, small)
        _dashpot_forces(la_c, ca_c, v, 0, nc, f)
        _dashpot_forces(la_m, ca_m, v, nc, nm, f)
        for i in range(n):
            f[i] *= minv_wire[i]
        _woodbury(f, 0, nc, minv_wire, mr_c, w_c, small)
        _woodbury(f, nc, nm, minv_wire, mr_m, w_m, small)
        for i in range(n):
            v[i] += h * f[i]
