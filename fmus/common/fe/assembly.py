"""Parameters to matrices for the FE catenaries (paper section 3.1): the wires of Hermite
tensioned-beam elements (element.py) on the mesh (mesh.py), lumped clamp/arm/support elements,
the droppers (their law: droppers.py) and the static design; the Newmark integrator's banded
effective matrix is newmark.py's.

Degrees of freedom: one mesh of nodes shared by both wires (nodes at every support and dropper,
equal elements in between no longer than `element_length`); node i carries, in this order,
contact-wire deflection and rotation, messenger deflection and rotation (global dofs 4i..4i+3).
The pinned terminations remove the two deflections at the end nodes. With this ordering every
matrix is symmetric banded with half-bandwidth 5 (an element couples node i and i+1 of one
wire, a dropper couples the two wires at one node).

Static design (`design_statics`): the contact wire, loaded by its weight and the clamp weights,
is held at line.design_height at every dropper and at nominal height at every support; the
reactions are the dropper tensions and the steady-arm preloads. The messenger, loaded by its
weight, its clamps and those dropper tensions, is held at the encumbrance at every support; the
dropper lengths follow. This configuration is an exact equilibrium of the nonlinear model, about
which the dynamics are linearised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..line import GRAVITY, Line, LineError
from .droppers import DropperLaw
from .element import string_matrices, wire_matrices
from .mesh import Mesh, build_mesh
from .parameters import FEParameters

NDOF_NODE = 4
WC, TC, WM, TM = 0, 1, 2, 3  # dof offsets inside a node: contact w, theta; messenger w, theta


# --- global matrices -------------------------------------------------------------------------------

@dataclass
class System:
    """Assembled FE catenary on its free dofs (pinned end deflections removed)."""

    line: Line
    params: FEParameters
    mesh: Mesh
    free: np.ndarray  # full dof index of each free dof
    dof: np.ndarray  # (n_nodes, 4) free index of each node dof, -1 where constrained
    M: sp.csc_matrix  # total mass (wires consistent + lumped)
    K_wires: sp.csc_matrix  # wire tension + bending stiffness
    K: sp.csc_matrix  # total linear stiffness (wires + taut droppers + supports)
    C: sp.csc_matrix  # Rayleigh + discrete dampers
    drop_c: np.ndarray  # free dof of the contact-wire deflection at each dropper
    drop_m: np.ndarray  # free dof of the messenger deflection at each dropper
    dropper_law: DropperLaw
    dropper_e0: np.ndarray  # m, static elongation of each dropper
    dropper_k: np.ndarray  # N/m, tangent stiffness of each dropper at its static elongation (in K)
    dropper_seg0: np.ndarray  # its segment of the law
    statics: "Statics"
    strings: tuple = ()  # per string wire (add_strings): (its mesh nodes, the free dof of its deflection at each)

    @property
    def n(self) -> int:
        return self.free.size

    def dropper_matrix(self) -> sp.csc_matrix:
        """B (n x n_droppers): column j = e_messenger - e_contact, so B^T u = dropper elongations."""
        nd = self.drop_c.size
        cols = np.arange(nd)
        B = sp.coo_matrix((np.concatenate([np.ones(nd), -np.ones(nd)]),
                           (np.concatenate([self.drop_m, self.drop_c]), np.concatenate([cols, cols]))),
                          shape=(self.n, nd))
        return B.tocsc()


def _assemble_wires(mesh: Mesh, line: Line):
    """Full-dof (4 per node) wire matrices and gravity load vector."""
    nn = mesh.n_nodes
    N = NDOF_NODE * nn
    K = sp.csc_matrix((N, N))
    M = sp.csc_matrix((N, N))
    fg = np.zeros(N)
    for wire, off in ((line.contact_wire, WC), (line.messenger, WM)):
        Kw, Mw, f = wire_matrices(mesh.x, wire.tension, wire.mass_per_length, wire.bending_stiffness)
        place = np.empty(2 * nn, dtype=np.int64)
        place[0::2] = NDOF_NODE * np.arange(nn) + off
        place[1::2] = place[0::2] + 1
        P = sp.coo_matrix((np.ones(2 * nn), (place, np.arange(2 * nn))), shape=(N, 2 * nn)).tocsc()
        K = K + P @ Kw @ P.T
        M = M + P @ Mw @ P.T
        fg[place] += f
    return K.tocsc(), M.tocsc(), fg


def add_supports(line: Line, nodes: np.ndarray, lump_m: np.ndarray, k_disc: np.ndarray, c_disc: np.ndarray) -> None:
    """Steady arms (contact wire) and messenger supports at mesh `nodes`: their masses, stiffnesses and
    dampings added on the wires' vertical dofs of the full (unconstrained) vectors."""
    lump_m[NDOF_NODE * nodes + WC] += line.steady_arm_mass
    k_disc[NDOF_NODE * nodes + WC] += line.steady_arm_stiffness
    c_disc[NDOF_NODE * nodes + WC] += line.steady_arm_damping
    lump_m[NDOF_NODE * nodes + WM] += line.messenger_support_mass
    k_disc[NDOF_NODE * nodes + WM] += line.messenger_support_stiffness
    c_disc[NDOF_NODE * nodes + WM] += line.messenger_support_damping


def assemble(line: Line, params: FEParameters) -> System:
    """Assemble mass, stiffness and damping on the free dofs and compute the static design."""
    mesh = build_mesh(line, params.element_length)
    mc, mm = (np.tile(m, line.n_spans) for m in line.clamp_masses())
    law = DropperLaw.of(line, params)
    return assemble_on(line, params, mesh, mc, mm, law, lambda K_w, fg: design_statics(line, mesh, K_w, fg, law))


def assemble_on(line: Line, params: FEParameters, mesh: Mesh, mc: np.ndarray, mm: np.ndarray, law: DropperLaw,
                statics_of) -> System:
    """assemble on any mesh: `line` gives the wires, the supports and the damping, mc and mm the
    contact and messenger clamp mass of each dropper, `law` the droppers' law and
    statics_of(K_wires_full, f_gravity_full) the static design."""
    nn = mesh.n_nodes
    N = NDOF_NODE * nn
    K_w, M_w, fg = _assemble_wires(mesh, line)

    lump_m = np.zeros(N)
    k_disc = np.zeros(N)
    c_disc = np.zeros(N)
    dn = mesh.dropper_nodes
    lump_m[NDOF_NODE * dn + WC] += mc
    lump_m[NDOF_NODE * dn + WM] += mm
    inner = mesh.support_nodes[1:-1]  # end supports are terminations
    add_supports(line, inner, lump_m, k_disc, c_disc)

    constrained = np.zeros(N, dtype=bool)
    if params.termination == "pinned":
        for node in (mesh.support_nodes[0], mesh.support_nodes[-1]):
            constrained[NDOF_NODE * node + WC] = True
            constrained[NDOF_NODE * node + WM] = True
    free = np.flatnonzero(~constrained)
    dof = -np.ones(N, dtype=np.int64)
    dof[free] = np.arange(free.size)
    dof = dof.reshape(nn, NDOF_NODE)

    def restrict(A):
        return A[free][:, free].tocsc()

    Kw = restrict(K_w)
    M = restrict(M_w + sp.diags(lump_m))
    drop_c = dof[dn, WC]
    drop_m = dof[dn, WM]
    n = free.size
    statics = statics_of(K_w, fg)
    e0 = law.elongation(statics.dropper_tension)
    seg0 = law.segment(e0).astype(np.int64)
    kj = law.tangent(seg0)
    Kd = sp.coo_matrix((np.concatenate([kj, kj, -kj, -kj]),
                        (np.concatenate([drop_c, drop_m, drop_c, drop_m]), np.concatenate([drop_c, drop_m, drop_m, drop_c]))),
                       shape=(n, n)).tocsc()
    K = (Kw + Kd + sp.diags(k_disc[free])).tocsc()
    C = (line.damping_alpha * M + line.damping_beta * Kw + sp.diags(c_disc[free])).tocsc()
    return System(line=line, params=params, mesh=mesh, free=free, dof=dof, M=M, K_wires=Kw, K=K, C=C,
                  drop_c=drop_c, drop_m=drop_m, dropper_law=law, dropper_e0=e0, dropper_k=kj, dropper_seg0=seg0,
                  statics=statics)


def _string_numbering(system: System, strings):
    """The dofs of `system` with the strings' own dofs after the 4 of their node: (full dof number of
    every dof, old ones first then each string's, the order that sorts them, the new index of each old
    dof, the new indices of each string's dofs)."""
    over = [[] for _ in range(system.mesh.n_nodes)]
    for s_i, (nodes, *_rest) in enumerate(strings):
        for node in nodes[1:-1]:
            over[node].append(s_i)
    count = np.array([len(o) for o in over], dtype=np.int64)
    offset = np.concatenate([[0], np.cumsum(NDOF_NODE + count)])[:-1]
    full_old = offset[system.free // NDOF_NODE] + system.free % NDOF_NODE
    full_str = [np.array([offset[node] + NDOF_NODE + over[node].index(s_i) for node in nodes[1:-1]], dtype=np.int64)
                for s_i, (nodes, *_rest) in enumerate(strings)]
    full = np.concatenate([full_old] + full_str)
    order = np.argsort(full, kind="stable")
    rank = np.empty(full.size, dtype=np.int64)
    rank[order] = np.arange(full.size)
    bounds = np.cumsum([system.n] + [f.size for f in full_str])
    return full, order, rank[:system.n], [rank[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def add_strings(system: System, strings, messenger_clamp_mass: np.ndarray) -> System:
    """`system` with string wires hung from its messenger (stitch wires): each string (nodes, tension,
    mass_per_length, droppers) spans the mesh nodes `nodes` (consecutive, its clamps at the first and
    the last), hinged to the messenger there (its end deflections are the messenger's), with one
    deflection dof of its own at every node in between (element.string_matrices), and carries
    `droppers` (indices into the system's droppers, at nodes in between): their upper ends and their
    messenger clamp masses (messenger_clamp_mass, as assemble_on got them) move from the messenger to
    the string. Its own dofs follow the 4 of their node, so the matrices stay banded: half-bandwidth 4
    + (strings over a node) + 1, 6 for stitch wires that do not overlap. The statics are the system's
    (the caller's design holds the dropper tensions the strings carry)."""
    mesh, dof0 = system.mesh, system.dof
    nn = mesh.n_nodes
    full, order, map_old, map_str = _string_numbering(system, strings)
    n = full.size

    def moved(A):
        A = A.tocoo()
        return sp.coo_matrix((A.data, (map_old[A.row], map_old[A.col])), shape=(n, n)).tocsc()

    def dropper_stiffness(dc, dm, size):
        kj = system.dropper_k
        return sp.coo_matrix((np.concatenate([kj, kj, -kj, -kj]),
                              (np.concatenate([dc, dm, dc, dm]), np.concatenate([dc, dm, dm, dc]))),
                             shape=(size, size)).tocsc()

    line = system.line
    # the steady arms and messenger supports, as assemble_on adds them
    lump0, k_full, c_full = np.zeros(NDOF_NODE * nn), np.zeros(NDOF_NODE * nn), np.zeros(NDOF_NODE * nn)
    add_supports(line, mesh.support_nodes[1:-1], lump0, k_full, c_full)
    k_disc, c_disc = np.zeros(n), np.zeros(n)
    k_disc[map_old], c_disc[map_old] = k_full[system.free], c_full[system.free]
    drop_c = map_old[system.drop_c]
    drop_m = map_old[system.drop_m]
    lump = np.zeros(n)
    rows, cols, kv, mv, string_dofs = [], [], [], [], []
    for s_i, (nodes, tension, mass_per_length, droppers) in enumerate(strings):
        nodes = np.asarray(nodes, dtype=np.int64)
        ends = dof0[nodes[[0, -1]], WM]
        if np.any(ends < 0) or np.any(np.diff(nodes) != 1):
            raise LineError(f"string {s_i}: nodes {nodes[0]}..{nodes[-1]} must be consecutive with free messenger "
                            "deflections at both clamps")
        d = np.concatenate([[map_old[ends[0]]], map_str[s_i], [map_old[ends[1]]]])
        Ks, Ms, _ = string_matrices(mesh.x[nodes], tension, mass_per_length)
        Ks, Ms = Ks.tocoo(), Ms.tocoo()
        rows += [d[Ks.row], d[Ms.row]]
        cols += [d[Ks.col], d[Ms.col]]
        kv += [Ks.data, np.zeros(Ms.nnz)]
        mv += [np.zeros(Ks.nnz), Ms.data]
        droppers = np.asarray(droppers, dtype=np.int64)
        at = mesh.dropper_nodes[droppers] - nodes[0]
        if np.any(at <= 0) or np.any(at >= nodes.size - 1):
            raise LineError(f"string {s_i}: a dropper it carries is not between its clamps")
        lump[drop_m[droppers]] -= messenger_clamp_mass[droppers]
        drop_m[droppers] = d[at]
        lump[drop_m[droppers]] += messenger_clamp_mass[droppers]
        string_dofs.append((nodes, d))
    r, c = np.concatenate(rows), np.concatenate(cols)
    K_str = sp.coo_matrix((np.concatenate(kv), (r, c)), shape=(n, n)).tocsc()
    M_str = sp.coo_matrix((np.concatenate(mv), (r, c)), shape=(n, n)).tocsc()
    Kw = (moved(system.K_wires) + K_str).tocsc()
    M = (moved(system.M) + M_str + sp.diags(lump)).tocsc()
    Kd = dropper_stiffness(drop_c, drop_m, n)
    K = (Kw + Kd + sp.diags(k_disc)).tocsc()
    C = (line.damping_alpha * M + line.damping_beta * Kw + sp.diags(c_disc)).tocsc()
    dof = np.where(dof0 >= 0, map_old[np.maximum(dof0, 0)], -1)
    return System(line=line, params=system.params, mesh=mesh, free=full[order], dof=dof, M=M, K_wires=Kw, K=K, C=C,
                  drop_c=drop_c, drop_m=drop_m, dropper_law=system.dropper_law, dropper_e0=system.dropper_e0,
                  dropper_k=system.dropper_k, dropper_seg0=system.dropper_seg0, statics=system.statics,
                  strings=tuple(string_dofs))


# --- static design -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Statics:
    """Static design configuration (heights relative to the nominal contact wire height)."""

    contact: np.ndarray  # (n_nodes, 2) contact wire deflection (m) and slope at each node
    messenger: np.ndarray  # (n_nodes, 2) messenger height (m) and slope
    dropper_tension: np.ndarray  # N, static tension of each dropper
    dropper_length: np.ndarray  # m, unstretched length of each dropper
    steady_arm_force: np.ndarray  # N, upward static force on the contact wire at each support (ends: termination)
    messenger_support_force: np.ndarray  # N, upward static force on the messenger at each support


# the widest band spd_solve factors itself: a line's mesh has a half-bandwidth of a few dofs; a
# route's wire network (sections, stitch wires) couples dofs far apart and goes to SuperLU
MAX_OWN_BAND = 64


def spd_solve(A: sp.spmatrix, b: np.ndarray) -> np.ndarray:
    """Solve A x = b for a symmetric positive definite band matrix with the FE kernels' banded
    Cholesky (plain double arithmetic, the same bits on every CPU and BLAS); a wider band than
    MAX_OWN_BAND with SuperLU (whose last bits depend on the BLAS kernels the CPU selects)."""
    from .kernels_loader import kernels

    A = A.tocoo()
    low = A.row >= A.col
    band = int(np.max(A.row[low] - A.col[low], initial=0))
    if band > MAX_OWN_BAND:
        return spla.spsolve(A.tocsc(), b)
    k = kernels()
    ab = np.zeros((band + 1, A.shape[0]))
    np.add.at(ab, (A.row[low] - A.col[low], A.col[low]), A.data[low])
    bad = k.band_cholesky(ab)
    if bad >= 0:
        raise LineError(f"the static stiffness matrix is not positive definite (pivot {bad}): a wire is not held")
    x = np.array(b, dtype=float)
    k.band_cho_solve(ab, x)
    return x


def _prescribed_solve(K: sp.csc_matrix, f: np.ndarray, fixed: np.ndarray, values: np.ndarray):
    """Solve K u = f + r with u[fixed] = values and reactions r only on the fixed dofs."""
    n = K.shape[0]
    is_fixed = np.zeros(n, dtype=bool)
    is_fixed[fixed] = True
    fr = np.flatnonzero(~is_fixed)
    u = np.zeros(n)
    u[fixed] = values
    rhs = f[fr] - K[fr][:, fixed] @ values
    u[fr] = spd_solve(K[fr][:, fr], rhs)
    reaction = K @ u - f
    return u, reaction[fixed]


def design_statics(line: Line, mesh: Mesh, K_wires_full: sp.csc_matrix, f_gravity_full: np.ndarray,
                   law: DropperLaw) -> Statics:
    nn = mesh.n_nodes
    cw = np.arange(nn) * NDOF_NODE + WC
    cdofs = np.sort(np.concatenate([cw, cw + 1]))
    mw = np.arange(nn) * NDOF_NODE + WM
    mdofs = np.sort(np.concatenate([mw, mw + 1]))
    dn, sn = mesh.dropper_nodes, mesh.support_nodes

    # contact wire: weight and clamp weights, held at the design profile at droppers and supports
    Kc = K_wires_full[cdofs][:, cdofs].tocsc()
    fc = f_gravity_full[cdofs].copy()
    mc, mm = (np.tile(m, line.n_spans) for m in line.clamp_masses())
    fc[2 * dn] -= mc * GRAVITY
    fc[2 * sn[1:-1]] -= line.steady_arm_mass * GRAVITY
    fixed_nodes = np.concatenate([sn, dn])
    heights = np.concatenate([np.zeros(sn.size), line.design_height(mesh.x[dn] - 0.0)])
    order = np.argsort(fixed_nodes)
    uc, rc = _prescribed_solve(Kc, fc, 2 * fixed_nodes[order], heights[order])
    reaction = np.empty(fixed_nodes.size)
    reaction[order] = rc
    steady = reaction[:sn.size]
    tension = reaction[sn.size:]
    if np.any(tension <= 0):
        bad = int(np.argmin(tension))
        raise LineError(f"line {line.name!r}: dropper {bad + 1} at x = {mesh.x[dn[bad]]:.3f} m would need a "
                        f"compressive static force ({tension[bad]:.1f} N) to hold the design height; droppers cannot push")

    # messenger: weight, clamps and the dropper tensions, held at the encumbrance at the supports
    Km = K_wires_full[mdofs][:, mdofs].tocsc()
    fm = f_gravity_full[mdofs].copy()
    fm[2 * dn] -= mm * GRAVITY + tension
    fm[2 * sn[1:-1]] -= line.messenger_support_mass * GRAVITY
    um, rm = _prescribed_solve(Km, fm, 2 * sn, np.full(sn.size, line.encumbrance))
    stretched = um[2 * dn] - uc[2 * dn]
    length = stretched - law.elongation(tension)
    if np.any(length <= 0):
        bad = int(np.argmin(length))
        raise LineError(f"line {line.name!r}: encumbrance = {line.encumbrance} m leaves dropper {bad + 1} at "
                        f"x = {mesh.x[dn[bad]]:.3f} m with a non-positive length ({length[bad]:.3f} m); the messenger "
                        "sags below the contact wire: raise the encumbrance or the messenger tension")
    if line.dropper_height_error_std > 0:
        return _installed_statics(line, mesh, Kc, fc, Km, fm + _at(2 * dn, tension, fm.size), uc, um,
                                  length + line.dropper_length_errors(), law)
    return Statics(contact=uc.reshape(nn, 2), messenger=um.reshape(nn, 2), dropper_tension=tension,
                   dropper_length=length, steady_arm_force=steady, messenger_support_force=rm)


def _at(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros(n)
    out[index] = values
    return out


def _installed_statics(line: Line, mesh: Mesh, Kc, fc, Km, fm, uc, um, length, law: DropperLaw) -> Statics:
    """Static equilibrium of both wires hung by droppers of the given unstretched lengths (the
    design's, each changed by its installation error): wires held at the supports as in the design
    (contact wire at nominal height, messenger at the encumbrance), loaded by their weights and
    clamps and by the dropper forces law.force(z_m - z_c - length). Newton from the design state
    (the law is piecewise linear: exact once no dropper changes segment). A dropper slack at rest
    is refused: the error is too large for the line."""
    nn = mesh.n_nodes
    dn, sn = mesh.dropper_nodes, mesh.support_nodes
    nc = 2 * nn
    K = sp.block_diag([Kc, Km]).tocsr()
    f = np.concatenate([fc, fm])
    ic, im = 2 * dn, nc + 2 * dn
    B = sp.coo_matrix((np.concatenate([np.ones(dn.size), -np.ones(dn.size)]),
                       (np.concatenate([ic, im]), np.tile(np.arange(dn.size), 2))), shape=(2 * nc, dn.size)).tocsr()
    fixed = np.concatenate([2 * sn, nc + 2 * sn])
    free = np.setdiff1d(np.arange(2 * nc), fixed)
    u = np.concatenate([uc, um])
    seg = None
    for _ in range(50):
        e = u[im] - u[ic] - length
        new_seg = law.segment(e)
        if seg is not None and np.array_equal(new_seg, seg):
            break
        seg = new_seg
        kt = np.where(seg >= 0, law.tangent(np.maximum(seg, 0)), 0.0)
        r = K @ u - f - B @ law.force(e)
        J = (K + B @ sp.diags(kt) @ B.T).tocsr()
        u[free] -= spd_solve(J[free][:, free], r[free])
    else:
        raise LineError(f"line {line.name!r}: the static equilibrium with the dropper length errors "
                        f"(dropper_height_error_std = {line.dropper_height_error_std} m) did not converge")
    e = u[im] - u[ic] - length
    tension = law.force(e)
    if np.any(e <= 0):
        bad = int(np.argmin(e))
        raise LineError(f"line {line.name!r}: dropper_height_error_std = {line.dropper_height_error_std} m with "
                        f"dropper_height_error_seed = {line.dropper_height_error_seed} leaves the dropper at "
                        f"x = {mesh.x[dn[bad]]:.3f} m slack at rest (its length error "
                        f"{1e3 * line.dropper_length_errors()[bad]:+.1f} mm); the models need every dropper taut "
                        "at rest: lower the std or take another seed")
    reaction = K @ u - f - B @ tension
    return Statics(contact=u[:nc].reshape(nn, 2), messenger=u[nc:].reshape(nn, 2), dropper_tension=tension,
                   dropper_length=length, steady_arm_force=reaction[2 * sn], messenger_support_force=reaction[nc + 2 * sn])
