"""The FE catenary over a whole route (fmus/common/route.py) as a plain Python object, usable without any FMU.

Every tension section is its own FE system about its own static design (route.assemble_section:
the wires, droppers, steady arms and supports of one section, its mesh through its own supports
and droppers, its stitch wires with dofs of their own), with its own Newmark integrator
(fmus/common/fe/newmark.py) and the FE kernels' step (kernels.advance; half-bandwidth 5, or 6 with
stitch wires). The sections share no dof: the route's system is block diagonal and they
interact only through the pantograph. A section that has not yet been touched stays exactly at its
static design (zero state, zero force: the step gives zero), so it is not stepped until a contact
force first reaches it.

Contact (ports.catenary_route_ports): at contact point k (x_train + offset_k) the wires that reach
it are the contact wires of the sections whose extent [first support, last support] holds x (at
most two: an overlap). Wire 1 is the lower of them (contact[k].z, vz, force), wire 2 the other
(contact[k].z2, vz2, force2); with one wire, z2 = MAX_WIRE_HEIGHT and vz2 = 0. Heights are the
section's static design (its height offsets) plus the dynamic displacement, relative to the
operating contact-wire height; vz = dw/dt + V dz/dx as for the line FE (model.py). Each wire
gets its own penalty force from the pantograph; the forces of a step go to the wires of the
assignment output at the step's start (`outputs`), so it may swap when the heights cross. A force
acts on a wire while its contact point is over that wire's section; a force on a wire that does not
exist (force2 with one wire) is refused.

The route is modelled whole (no shift forward): a contact point stays in [route start, route end
- the last span], as a line's FE leaves its section before the last span.
"""

from __future__ import annotations

import math

import numpy as np

from ..common.fe.assembly import TC, WC, WM, System
from ..common.fe.contacts import ContactOutputs, checked_contact_points, checked_speed, read_forces
from ..common.fe.kernels_loader import kernels
from ..common.fe.newmark import build_integrator
from ..common.fe.parameters import MAX_DOFS, MAX_MEMORY, FEParameterError, FEParameters, about, size_estimate
from ..common.fe.static import StaticSolution, dropper_arrays, static_operators, static_response, wire_field
from ..common.ports import MAX_CONTACTS, MAX_WIRE_HEIGHT, contact
from ..common.route import Route, load as load_route
from ..common.timestep import step_count
from .model import FECatenaryError
from .parameters import check_size
from .route import assemble_section

EDGE = 1e-9  # m: a contact point this close outside a section's end support is still over it


class _Section:
    """One section's FE system, integrator and kernel arguments, on views of the route's state."""

    def __init__(self, sec, sysm: System, params: FEParameters, u, v, acc, seg):
        self.section, self.start, self.end = sec, sec.start, sec.end
        self.system = sysm
        self.integ = ig = build_integrator(sysm, params.step)
        st = sysm.statics
        n, nd = sysm.n, st.dropper_tension.size
        self.u, self.v, self.acc, self.seg = u, v, acc, seg
        seg[:] = sysm.dropper_seg0
        self.xn = sysm.mesh.x
        self.dw = np.ascontiguousarray(sysm.dof[:, WC])
        self.dt = np.ascontiguousarray(sysm.dof[:, TC])
        self.zs_w = np.ascontiguousarray(st.contact[:, 0])
        self.zs_t = np.ascontiguousarray(st.contact[:, 1])
        self.support_x = sec.support_x
        self.support_dof = [int(d) for d in sysm.dof[sysm.mesh.support_nodes, WC]]
        rhs, p, q = np.zeros(n), np.zeros(n), np.zeros(n)
        self.kargs_a = (ig.a, u, v, acc, ig.M_band, ig.KwB_band, ig.c_diag, sec.line.damping_alpha,
                        ig.chol_R, ig.chol_C, ig.chol_invd, self.xn, self.dw, self.dt)
        self.kargs_b = (sysm.drop_c, sysm.drop_m, *dropper_arrays(sysm), ig.Z, ig.z_lo, ig.z_hi, ig.G, seg,
                        params.max_slack_iterations, rhs, p, q, np.zeros(nd, dtype=np.int64), np.zeros((nd, nd)),
                        np.zeros(nd))
        self.live = False  # touched by a force at least once (else exactly at its static design)

    def holds(self, x: float) -> bool:
        return self.start - EDGE <= x <= self.end + EDGE

    def heights(self, k, xs: np.ndarray, speed: float) -> tuple[np.ndarray, np.ndarray]:
        z, vz = np.zeros(xs.size), np.zeros(xs.size)
        k.contact_outputs(self.xn, self.dw, self.dt, self.u, self.v, self.zs_w, self.zs_t, xs, speed, z, vz)
        return z, vz


class FERouteCatenary(ContactOutputs):
    """FE catenary over a whole route, every section its own mesh (module docstring).

    route: a Route, a route preset name, a route file or its TOML text (fmus.common.route.load).
    params: FEParameters (element length, step, Newmark constants) shared by every section.
    n_contacts, offsets: active contact points and their offsets from the train reference (m).
    x_start: train reference position at t = 0 (m); negative means two spans into the route.
    speed: train speed at t = 0 (m/s), for the contact velocity output before the first step.
    """

    two_wires = True  # declares the second-wire ports (ports.catenary_route_ports)

    def __init__(self, route: Route | str, params: FEParameters | None = None, *, n_contacts: int = 1,
                 offsets=None, x_start: float = -1.0, speed: float = 0.0):
        self.route = route = load_route(route)
        self.params = params = FEParameters() if params is None else params
        self.n_contacts, self.offsets = checked_contact_points(n_contacts, offsets, x_start, FECatenaryError)
        first = route.sections[0]
        self.x_train = route.start + sum(first.spans[:2]) if x_start < 0 else float(x_start)
        self.x_min, self.x_max = route.start, route.end - route.sections[-1].spans[-1]
        self._check_positions(self.x_train + self.offsets, "at the start")
        self._c = min(s.line.wave_speed() for s in route.sections)
        if not (math.isfinite(speed) and abs(speed) < self._c):
            raise FECatenaryError(f"speed = {speed!r} m/s must be finite and below the slowest wave speed "
                                  f"{self._c:.3f} m/s of the route's contact wires")
        self.speed = float(speed)

        self._k = kernels()
        dofs = memory = 0.0
        for sec in route.sections:  # each section's mesh within the FE's size limits, before allocating
            as_line = sec.line.with_overrides(n_spans=max(1, math.ceil(sum(sec.spans) / sec.line.span_length)))
            check_size(as_line, params)
            d, m = size_estimate(as_line, params)
            dofs, memory = dofs + d, memory + m
        if dofs > MAX_DOFS or memory > MAX_MEMORY:  # the whole route is in memory at once
            spans = sum(sec.n_spans for sec in route.sections)
            raise FEParameterError(
                f"route {route.name!r}: {len(route.sections)} sections ({spans} spans, "
                f"{route.end - route.start:g} m) with element_length = {params.element_length:g} m make {about(dofs)} "
                f"dofs and need about {memory / 1e9:.1f} GB for the dropper operators; the full FE holds every "
                f"section at once, at most {MAX_DOFS:,} dofs and {MAX_MEMORY / 1e9:g} GB: use the FE window "
                "(fe-window) or a shorter route")
        # the systems first (their sizes), then the route's state, one array each, sections in route
        # order: each section steps views of it
        systems = [assemble_section(sec, params) for sec in route.sections]
        n_tot, nd_tot = sum(s.n for s in systems), sum(s.drop_c.size for s in systems)
        self.u, self.v, self.acc = np.zeros(n_tot), np.zeros(n_tot), np.zeros(n_tot)
        self.seg = np.zeros(nd_tot, dtype=systems[0].dropper_seg0.dtype)
        self.sections: list[_Section] = []
        o = d = 0
        for sec, sysm in zip(route.sections, systems):
            n, nd = sysm.n, sysm.drop_c.size
            self.sections.append(_Section(sec, sysm, params, self.u[o:o + n], self.v[o:o + n], self.acc[o:o + n],
                                          self.seg[d:d + nd]))
            o, d = o + n, d + nd
        # the kind of every dof of the state (WC, TC, WM, TM; a stitch wire's deflection counts as WM)
        self.dof_kind = np.full(n_tot, WM, dtype=np.int64) if any(s.strings for s in systems) else None
        if self.dof_kind is not None:
            o = 0
            for sysm in systems:
                for col in range(4):
                    d = sysm.dof[:, col]
                    self.dof_kind[o + d[d >= 0]] = col
                o += sysm.n
        self.time = 0.0
        self.forces = np.zeros(self.n_contacts)
        self.forces2 = np.zeros(self.n_contacts)
        self.unconverged_steps = 0
        self._f_in, self._f2_in = np.zeros(self.n_contacts), np.zeros(self.n_contacts)
        self._assign = None  # (n_contacts, 2) section index of wire 1 and wire 2 (-1: none) at the last output
        self._out_names = [(contact(k, "x"), contact(k, "z"), contact(k, "vz"), contact(k, "z2"), contact(k, "vz2"))
                           for k in range(1, MAX_CONTACTS + 1)]
        self.min_element_length = min(float(np.diff(s.xn).min()) for s in self.sections)
        self.min_tension = min(min(s.line.contact_wire.tension, s.line.messenger.tension) for s in route.sections)
        self.max_span = max(max(s.spans) for s in route.sections)
        self.n_dropper_segments = min(s.system.dropper_law.eb.size for s in self.sections)

    # --- geometry --------------------------------------------------------------------------------
    @property
    def wave_speed(self) -> float:
        return self._c

    def _check_positions(self, xs: np.ndarray, when: str) -> None:
        for k, x in enumerate(np.atleast_1d(xs)):
            if not (self.x_min - 1e-9 <= x <= self.x_max + 1e-9):
                raise FECatenaryError(
                    f"contact point {k + 1} at x = {x:.3f} m {when} is outside [{self.x_min:g}, {self.x_max:g}] m: "
                    f"the FE catenary models the whole route {self.route.name!r} without shift forward, so a run "
                    "must end before the pantograph reaches the last span of its last section")

    def wires_at(self, x: float) -> list[int]:
        """Indices of the sections whose contact wire reaches route position x (at most two)."""
        return [j for j, s in enumerate(self.sections) if s.holds(x)]

    # --- outputs -------------------------------------------------------------------------------------
    def contact_wires(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x, z, vz, z2, vz2, assignment) of the active contact points: wire 1 the lower of the wires
        reaching each point, wire 2 the other (z2 = MAX_WIRE_HEIGHT, vz2 = 0 where there is none);
        assignment (n_contacts, 2) the section index of each (-1: none)."""
        xc = self.x_contacts
        nk = xc.size
        z, vz = np.zeros(nk), np.zeros(nk)
        z2, vz2 = np.full(nk, MAX_WIRE_HEIGHT), np.zeros(nk)
        assign = np.full((nk, 2), -1, dtype=np.int64)
        for k in range(nk):
            cand = []
            for j in self.wires_at(float(xc[k])):
                zj, vj = self.sections[j].heights(self._k, xc[k:k + 1], self.speed)
                cand.append((float(zj[0]), j, float(vj[0])))
            cand.sort()
            z[k], assign[k, 0], vz[k] = cand[0]
            if len(cand) > 1:
                z2[k], assign[k, 1], vz2[k] = cand[1]
        return xc, z, vz, z2, vz2, assign

    def contact_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, z, vz) of wire 1 (the lower) at the active contact points."""
        return self.contact_wires()[:3]

    def outputs(self) -> dict:
        """Output values by port name (ports.catenary_ports and catenary_route_ports); inactive contact
        points read 0 and no second wire. Remembers the assignment of wires for the next step."""
        xc, z, vz, z2, vz2, assign = self.contact_wires()
        self._assign = assign
        out = {"x_train": float(self.x_train)}
        for k in range(MAX_CONTACTS):
            nx, nz, nv, nz2, nv2 = self._out_names[k]
            if k < self.n_contacts:
                out[nx], out[nz], out[nv], out[nz2], out[nv2] = (float(xc[k]), float(z[k]), float(vz[k]),
                                                                 float(z2[k]), float(vz2[k]))
            else:
                out[nx] = out[nz] = out[nv] = out[nv2] = 0.0
                out[nz2] = MAX_WIRE_HEIGHT
        xs, up = self.nearest_support(float(xc[0]))
        out["x_support"], out["uplift_support"], out["n_slack"] = xs, up, self.n_slack
        return out

    def nearest_support(self, x: float) -> tuple[float, float]:
        """(position, uplift from its static height) of the contact wire in running at the support
        nearest to x: the lower wire's section at the last output (else the first section reaching x)."""
        j = int(self._assign[0, 0]) if self._assign is not None else (self.wires_at(x) or [0])[0]
        s = self.sections[j]
        i = int(np.argmin(np.abs(s.support_x - x)))
        d = s.support_dof[i]
        return float(s.support_x[i]), (float(s.u[d]) if d >= 0 else 0.0)

    def wire_heights(self, j: int, x, wire: str = "contact", dynamic: bool = True) -> np.ndarray:
        """Height (m, relative to operating height) of a wire of section j at route positions x."""
        s = self.sections[j]
        off = WC if wire == "contact" else WM
        stat = s.system.statics.contact if wire == "contact" else s.system.statics.messenger
        return wire_field(s.system, np.atleast_1d(np.asarray(x, dtype=float)), off, stat, s.u if dynamic else None)

    # --- stepping --------------------------------------------------------------------------------
    def advance(self, dt: float, speed: float, forces, forces2=None) -> None:
        """Advance by dt (an integer multiple of params.step) with the speed and the forces on wire 1
        and wire 2 of each contact point held, on the wires output at the step's start."""
        h = self.params.step
        n_sub = step_count(dt, h, FECatenaryError)
        speed = checked_speed(speed, self._c, self.route.name, FECatenaryError)
        read_forces(forces, self._f_in, FECatenaryError)
        if forces2 is None:
            self._f2_in[:] = 0.0
        else:
            if len(forces2) != self.n_contacts:
                raise FECatenaryError(f"forces2 has {len(forces2)} values; {self.n_contacts} active contact points "
                                      "need one each")
            for k in range(self.n_contacts):
                f = float(forces2[k])
                if not math.isfinite(f):
                    raise FECatenaryError(f"{contact(k + 1, 'force2')} = {f!r} N must be finite")
                self._f2_in[k] = f
        dx = speed * h
        x_end = self.x_contacts + n_sub * dx
        if x_end.min() < self.x_min - 1e-9 or x_end.max() > self.x_max + 1e-9:
            self._check_positions(x_end, f"at t = {self.time + n_sub * h:.4f} s")
        assign = self._assign if self._assign is not None else self.contact_wires()[5]
        # (section, contact position, force) of every force on a wire
        loads = []
        x0 = self.x_contacts
        for k in range(self.n_contacts):
            for w, f in ((0, self._f_in[k]), (1, self._f2_in[k])):
                j = int(assign[k, w])
                if j < 0:
                    if f != 0.0:
                        raise FECatenaryError(
                            f"{contact(k + 1, 'force2')} = {float(f)!r} N at x = {x0[k]:.3f} m: only one contact wire "
                            f"reaches this contact point ({contact(k + 1, 'z2')} is out of reach); the force on a "
                            "second wire must be 0")
                    continue
                if f != 0.0:
                    loads.append((j, float(x0[k]), f))
        self._step_loads(n_sub, dx, loads)
        self.forces[:] = self._f_in
        self.forces2[:] = self._f2_in
        self.speed = speed
        self.x_train += n_sub * dx
        self.time += n_sub * h
        self._assign = None

    def _step_loads(self, n_sub: int, dx: float, loads) -> None:
        """n_sub steps of every live section; each load acts while its point is over its section."""
        secs = self.sections
        done = 0
        pos = [x for _, x, _ in loads]
        while done < n_sub:
            # substeps each load stays over its section (the kernel moves the point, then applies the force)
            stay = []
            for (j, _, _), x in zip(loads, pos):
                s = secs[j]
                if dx > 0:
                    m = math.floor((s.end + EDGE - x) / dx)
                elif dx < 0:
                    m = math.floor((x - s.start + EDGE) / -dx)
                else:
                    m = n_sub
                stay.append(max(0, min(m, n_sub - done)))
            m = min([n_sub - done] + [v for v in stay if v > 0])
            per = {}
            for (j, _, f), x, v in zip(loads, pos, stay):
                if v > 0:
                    per.setdefault(j, []).append((x, f))
            for j, s in enumerate(secs):
                pts = per.get(j)
                if pts:
                    s.live = True
                if not s.live:
                    continue
                xs = np.array([p[0] for p in pts], dtype=float) if pts else np.zeros(0)
                fs = np.array([p[1] for p in pts], dtype=float) if pts else np.zeros(0)
                bad = self._k.advance(m, *s.kargs_a, xs, dx, fs, *s.kargs_b)
                self.unconverged_steps += int(bad)
            loads = [ld for ld, v in zip(loads, stay) if v > m]
            pos = [x + m * dx for x, v in zip(pos, stay) if v > m]
            done += m

    # --- FMU state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {"u": self.u.copy(), "v": self.v.copy(), "acc": self.acc.copy(), "seg": self.seg.copy(),
                "live": np.array([s.live for s in self.sections]), "x_train": self.x_train, "time": self.time,
                "forces": self.forces.copy(), "forces2": self.forces2.copy(), "speed": self.speed,
                "unconverged_steps": self.unconverged_steps}

    def set_state(self, s: dict) -> None:
        if s["u"].shape != self.u.shape or s["seg"].shape != self.seg.shape or len(s["live"]) != len(self.sections):
            raise FECatenaryError("the state does not belong to this FE route catenary (different route or mesh)")
        self.u[:], self.v[:], self.acc[:], self.seg[:] = s["u"], s["v"], s["acc"], s["seg"]
        for sec, live in zip(self.sections, s["live"]):
            sec.live = bool(live)
        self.forces[:], self.forces2[:] = s["forces"], s["forces2"]
        self.x_train, self.time, self.speed = float(s["x_train"]), float(s["time"]), float(s["speed"])
        self.unconverged_steps = int(s["unconverged_steps"])
        self._assign = None

    # --- statics -----------------------------------------------------------------------------------
    def start_in_static_equilibrium(self, forces) -> None:
        """Set the state to the nonlinear static equilibrium of every section under the contact forces
        at the current contact points, each force on the lower wire reaching its point (zero velocity
        and acceleration)."""
        f = np.asarray(forces, dtype=float).ravel()
        if f.size != self.n_contacts or not np.all(np.isfinite(f)):
            raise FECatenaryError(f"initial contact forces {f.tolist()} must be {self.n_contacts} finite numbers (N)")
        assign = self.contact_wires()[5]
        xc = self.x_contacts
        for j, s in enumerate(self.sections):
            on = [k for k in range(self.n_contacts) if assign[k, 0] == j and f[k] != 0.0]
            if not on:
                continue
            ops = static_operators(s.system)
            sol: StaticSolution = static_response(s.system, ops, xc[on], f[on], FECatenaryError)
            s.u[:], s.v[:], s.acc[:], s.seg[:] = sol.u, 0.0, 0.0, sol.segment
            s.live = True
        self.forces[:] = f
        self.forces2[:] = 0.0
        self._assign = None

