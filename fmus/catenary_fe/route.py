"""FE static design of a route (fmus/common/route.py) with the FE library (fmus/common/fe): every
tension section its own mesh, with the wires' bending stiffness, as assembly.design_statics does
for a line.

Each section is meshed through its supports, droppers and stitch clamps (mesh.mesh_on). The
contact wire (Hermite tensioned beam, its weight, the clamps' and the steady arms' weights) is held
at the section's design height at every dropper and at its height offset at every support; the
reactions are the dropper tensions and the steady-arm forces (at the section's ends the pinned
terminations'). The messenger and the stitch wires are one system: each stitch wire a string
of linear elements (element.string_matrices: no bending stiffness, a thin stranded wire, and exact
at its nodes, so its sag between its clamps is the closed form chord - M(x) / T_s) over the mesh
nodes between its clamps, with its end deflections those of the messenger there (hinged to it);
loaded by their weights, the dropper tensions and the messenger clamps, held at offset +
encumbrance at every support. Dropper lengths follow as in the line's FE design: the stretched
length less T / k, with k of EA droppers EA / L from the section's string design (as
Line.dropper_k). Without bending stiffness it tends to the string design at first order in the
element length (the Hermite elements of the contact wire and messenger keep the slope continuous,
so each kink of the string is spread over one element).

`assemble_section` is the FE system of one section about that design (mass, stiffness, damping on
the free dofs: assembly.assemble_on, the same matrices as a line's), the start of the section's
dynamics; its `line` gives the wires, supports and damping, its mesh the geometry. A stitched
section adds its stitch wires (assembly.add_strings: the same string elements with their mass, one
deflection dof per node between the clamps, the droppers they carry and their messenger clamps
hung from them), pre-tensioned by their tension in the string stiffness T_s / l.
`stiffness(route, x, force)` is the static stiffness of every section's contact wire along the
route (the elasticity through the overlaps): the nonlinear static response with slackening
droppers (the FE kernels' dropper_correction on fmus.common.fe.static.static_operators) to an upward force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..common.fe.assembly import TC, WC, Statics, System, _prescribed_solve, add_strings, assemble_on
from ..common.fe.droppers import DropperLaw
from ..common.fe.element import shape_at, string_matrices, wire_matrices
from ..common.fe.mesh import Mesh, mesh_on
from ..common.fe.parameters import FEParameters
from ..common.fe.static import dropper_arrays, static_operators
from ..common.line import GRAVITY
from ..common.route import Route, RouteError, Section, design as string_design, load as load_route


@dataclass(frozen=True)
class SectionStatics:
    """FE static design of one section (heights upward from operating height, forces in N upward
    on the wire they hold)."""

    section: Section
    mesh: Mesh
    contact: np.ndarray  # (n_nodes, 2) contact-wire height and slope
    messenger: np.ndarray  # (n_nodes, 2) messenger height and slope
    dropper_tension: np.ndarray  # N
    dropper_upper_height: np.ndarray  # m, the wire each dropper hangs from (messenger or stitch wire)
    dropper_length: np.ndarray  # m, unstretched
    steady_arm_force: np.ndarray  # N, at each support (ends: the termination's reaction)
    messenger_support_force: np.ndarray  # N, at each support
    stitches: tuple  # per stitch wire: (node x, height) over its nodes


def section_law(section: Section, params: FEParameters) -> DropperLaw:
    """The dropper law of a route section's own droppers (their stiffness from its line, or the FE
    parameters' curve)."""
    n = section.dropper_x().size
    if params.dropper_curve is not None:
        pts = np.asarray(params.dropper_curve, dtype=float)
        e, F = pts[:, 0], pts[:, 1]
        return DropperLaw(e[:-1].copy(), F[:-1].copy(), np.diff(F) / np.diff(e), np.ones(n))
    # bilinear: each dropper's stiffness, for EA droppers EA / L with L from the string design (as Line.dropper_k)
    return DropperLaw(np.zeros(1), np.zeros(1), np.ones(1), string_design(section).dropper_k)


def _nodes(mesh: Mesh, xs) -> np.ndarray:
    idx = np.searchsorted(mesh.x, np.asarray(xs, dtype=float) - 1e-9)
    assert np.allclose(mesh.x[idx], xs, atol=1e-9)
    return idx


def section_statics(section: Section, params: FEParameters | None = None) -> SectionStatics:
    """The FE static design of one section (module docstring)."""
    params = params or FEParameters()
    line = section.line
    sx, xd = section.support_x, section.dropper_x()
    stitched = section.stitched_droppers()
    clamps = [] if section.stitch is None else \
        [sx[k] + h * 0.5 * section.stitch.length for k in section.stitch.supports for h in (-1.0, 1.0)]
    mesh = mesh_on(sx, xd, params.element_length, clamps)
    nn, sn, dn = mesh.n_nodes, mesh.support_nodes, mesh.dropper_nodes
    off = np.asarray(section.height_offset, dtype=float)
    zc = section.design_height(xd)
    mc, mm = section.per_dropper("contact_clamp_mass"), section.per_dropper("messenger_clamp_mass")
    where = f"section {section.name!r} (line {line.name!r}), FE design"

    # contact wire held at every hanger: the reactions are the dropper tensions and the steady arms
    cw = line.contact_wire
    Kc, _, fc = wire_matrices(mesh.x, cw.tension, cw.mass_per_length, cw.bending_stiffness)
    fc[2 * dn] -= mc * GRAVITY
    fc[2 * sn[1:-1]] -= line.steady_arm_mass * GRAVITY
    fixed = np.concatenate([sn, dn])
    order = np.argsort(fixed)
    uc, rc = _prescribed_solve(Kc.tocsc(), fc, 2 * fixed[order], np.concatenate([off, zc])[order])
    reaction = np.empty(fixed.size)
    reaction[order] = rc
    steady, tension = reaction[:sn.size], reaction[sn.size:]
    if np.any(tension <= 0):
        bad = int(np.argmin(tension))
        raise RouteError(f"{where}: the dropper at x = {xd[bad]:.3f} m would need a compressive static force "
                         f"({tension[bad]:.1f} N) to hold the design height; droppers cannot push")

    # messenger and stitch wires: messenger dofs first, then each stitch wire's own dofs
    mw = line.messenger
    Km, _, fm = wire_matrices(mesh.x, mw.tension, mw.mass_per_length, mw.bending_stiffness)
    on_stitch = np.zeros(xd.size, dtype=bool)
    blocks, f_parts, places = [Km.tocoo()], [fm], [np.arange(2 * nn)]
    n_dof = 2 * nn
    p = tension + mm * GRAVITY
    upper_dof = 2 * dn.copy()
    stitch_dofs = []
    for s_i, idx in enumerate(stitched):
        on_stitch[idx] = True
        a, b = _nodes(mesh, clamps[2 * s_i:2 * s_i + 2])
        xs = mesh.x[a:b + 1]
        Ks, _, fs = string_matrices(xs, section.stitch.tension, section.stitch.mass_per_length)
        # its end deflections are the messenger's at its clamps (hinged), its own dofs in between
        place = np.concatenate([[2 * a], n_dof + np.arange(xs.size - 2), [2 * b]])
        n_dof += xs.size - 2
        local = dn[idx] - a
        fs[local] -= p[idx]
        upper_dof[idx] = place[local]
        blocks.append(Ks.tocoo())
        f_parts.append(fs)
        places.append(place)
        stitch_dofs.append((xs, place))
    fm[2 * dn[~on_stitch]] -= p[~on_stitch]
    fm[2 * sn[1:-1]] -= line.messenger_support_mass * GRAVITY
    rows = np.concatenate([pl[B.row] for pl, B in zip(places, blocks)])
    cols = np.concatenate([pl[B.col] for pl, B in zip(places, blocks)])
    K = sp.coo_matrix((np.concatenate([B.data for B in blocks]), (rows, cols)), shape=(n_dof, n_dof)).tocsc()
    f = np.zeros(n_dof)
    for pl, fp in zip(places, f_parts):
        np.add.at(f, pl, fp)
    um, rm = _prescribed_solve(K, f, 2 * sn, off + np.asarray(section.encumbrance))
    upper = um[upper_dof]
    stretched = upper - zc
    length = stretched - section_law(section, params).elongation(tension)
    if np.any(length <= 0):
        bad = int(np.argmin(length))
        raise RouteError(f"{where}: the dropper at x = {xd[bad]:.3f} m gets a non-positive length "
                         f"({length[bad]:.3f} m): the wire above sags below the contact wire")
    return SectionStatics(section=section, mesh=mesh, contact=uc.reshape(nn, 2), messenger=um[:2 * nn].reshape(nn, 2),
                          dropper_tension=tension, dropper_upper_height=upper, dropper_length=length,
                          steady_arm_force=steady, messenger_support_force=rm,
                          stitches=tuple((xs, um[w]) for xs, w in stitch_dofs))


def assemble_section(section: Section, params: FEParameters | None = None) -> System:
    """The FE system of one section about its static design (module docstring)."""
    params = params or FEParameters()
    st = section_statics(section, params)
    law = section_law(section, params)
    statics = Statics(contact=st.contact, messenger=st.messenger, dropper_tension=st.dropper_tension,
                      dropper_length=st.dropper_length, steady_arm_force=st.steady_arm_force,
                      messenger_support_force=st.messenger_support_force)
    mm = section.per_dropper("messenger_clamp_mass")
    sysm = assemble_on(section.line, params, st.mesh, section.per_dropper("contact_clamp_mass"), mm, law,
                       lambda *_: statics)
    if section.stitch is None:
        return sysm
    sx, stitch = section.support_x, section.stitch
    strings = []
    for k, idx in zip(stitch.supports, section.stitched_droppers()):
        a, b = _nodes(st.mesh, [sx[k] - 0.5 * stitch.length, sx[k] + 0.5 * stitch.length])
        strings.append((np.arange(a, b + 1), stitch.tension, stitch.mass_per_length, idx))
    return add_strings(sysm, strings, mm)


def route_statics(route, params: FEParameters | None = None) -> list[SectionStatics]:
    """The FE static design of every section of a route (a Route, a preset name, a file or its TOML)."""
    route = load_route(route) if not isinstance(route, Route) else route
    return [section_statics(s, params) for s in route.sections]


def _contact_dofs(sysm: System, x: float) -> tuple[np.ndarray, np.ndarray]:
    """Free dofs of the contact-wire element holding x and the Hermite weights of its deflection
    there (constrained dofs get weight 0)."""
    dof = sysm.dof
    e, N = shape_at(sysm.mesh.x, x)
    d = np.array([dof[e, WC], dof[e, TC], dof[e + 1, WC], dof[e + 1, TC]])
    return np.maximum(d, 0), np.where(d >= 0, N, 0.0)


def section_stiffness(sysm: System, x, force: float, max_it: int = 200) -> np.ndarray:
    """Static stiffness (N/m) of a section's contact wire (its FE system, `assemble_section`) for an
    upward `force` at each route position x inside the section, droppers slackening."""
    from ..common.fe.kernels_loader import kernels

    k = kernels()
    lu, Z, G = static_operators(sysm)
    args = dropper_arrays(sysm)
    nd, n = sysm.drop_c.size, sysm.n
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.empty(xs.size)
    for i, xi in enumerate(xs):
        d, N = _contact_dofs(sysm, xi)
        f = np.zeros(n)
        np.add.at(f, d, force * N)
        u = lu.solve(f)
        seg = sysm.dropper_seg0.copy()
        it = k.dropper_correction(u, sysm.drop_c, sysm.drop_m, *args, Z, np.zeros(nd, dtype=np.int64),
                                  np.full(nd, n, dtype=np.int64), G, seg, max_it, np.zeros(nd, dtype=np.int64),
                                  np.zeros((nd, nd)), np.zeros(nd))
        if it > max_it:
            raise RouteError(f"section at x = {xi:g} m: the static dropper iterations did not converge")
        out[i] = force / float(N @ u[d])
    return out


def stiffness(route, x, force: float, params: FEParameters | None = None) -> np.ndarray:
    """(n_sections, n_x) static stiffness (N/m) of each section's contact wire at route positions x
    for an upward `force` (N); NaN where x is outside a section or at its pinned ends."""
    route = load_route(route) if not isinstance(route, Route) else route
    if not (np.isfinite(force) and force > 0):
        raise ValueError(f"force = {force!r} N: the static contact force must be finite and positive")
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.full((len(route.sections), xs.size), np.nan)
    for j, sec in enumerate(route.sections):
        inside = (xs > sec.start) & (xs < sec.end)
        if inside.any():
            out[j, inside] = section_stiffness(assemble_section(sec, params), xs[inside], force)
    return out
