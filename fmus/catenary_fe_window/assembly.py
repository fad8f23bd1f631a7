"""Parameters to matrices for the FE moving-window catenary: the FE model's discretisation
(the FE library's fmus/common/fe/assembly.py, used as is) on a window of N whole spans.

Dofs: the window mesh is `build_mesh` of an N-span line, node i carrying (w_c, theta_c, w_m,
theta_m) as in the FE model (five with stitch wires, below), and every node keeps its dofs, so the state of every window
position has the same layout and the shift is a copy. Half-bandwidth 5, as the FE model.

The line repeats span by span, so the wire elements, clamps, steady arms, messenger supports and
droppers of the window are the same wherever it sits: the window's M, K, C are assembled once.
Its two ends are supports. An end that lies inside the section carries the arm and messenger
support of that support plus a dashpot sqrt(T rho A) on each wire's deflection, the impedance
of the semi-infinite tensioned string beyond it (T w_x = rho A c w_x = sqrt(T rho A) w_t for a
wave leaving the window); an end that is the section's own is pinned as in the FE model (its
deflections decoupled: zero rows and columns in M, K, C and a unit diagonal in K, so they stay
zero). Up to four end configurations (absorbing/pinned at each end) are factorised once.
For the C step each also carries K_eff factorised from both ends (`TwistedFactor`) and its bands
stored span by span (`SpanBlocks`).

Stitch wires (a route section's, fmus/common/route.py Stitch, at every interior support): the FE
library's strings (assembly.add_strings, as the full FE's sections) on the window's mesh, one at
every window support that is a stitched support of the section. A stitch wire at a window end that
lies inside the section is cut there, at its support, and hinged to the messenger there (the
part beyond is outside the window, as the wires beyond an absorbing end). Every node then carries
4 + 1 dofs (w_c, theta_c, w_s the stitch wire's deflection, w_m, theta_m: half-bandwidth 6 with a
stitch wire hinged at a node beside it), w_s a dummy (decoupled: zero in M, a unit diagonal in K)
where no stitch wire passes, so every window position still has the same layout and the shift is a
copy of 5 x nodes per span. The strings depend on which window ends are section ends, so each end
configuration assembles its own.

The static design is the FE model's (`design_statics`) on the whole section, so that the static
contact-wire profile, dropper tensions and elongations under the window are the full model's at
every position; the window holds a copy of the slice it covers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..common.fe.assembly import (NDOF_NODE, TC, TM, WC, WM, Statics, System, _assemble_wires, add_strings,
                                  add_supports, design_statics)
from ..common.fe.droppers import DropperLaw
from ..common.fe.mesh import Mesh, build_mesh, mesh_on
from ..common.fe.newmark import BANDWIDTH, Integrator, bandwidth, make_integrator, to_lower_band
from ..common.fe.parameters import FEParameters
from ..common.line import Line
from .parameters import WindowParameters, check_size


WS = 2  # offset in a node of a stitch wire's deflection (a stitched window's layout STITCHED_LAYOUT)
STITCHED_LAYOUT = (WC, TC, 3, 4)


class WindowAssemblyError(ValueError):
    """A line or window that the moving window cannot represent; the message says which and why."""


@dataclass
class EndConfig:
    """One configuration of the window's ends: its integrator and the contact-wire dof maps."""

    left_pinned: bool
    right_pinned: bool
    integ: Integrator
    dw: np.ndarray  # (n_nodes,) dof of w_c per window node, -1 where pinned
    dt: np.ndarray  # (n_nodes,) dof of theta_c per window node
    twisted: "TwistedFactor"  # the same K_eff factorised from both ends (the C step's solve)
    blocks: "SpanBlocks"  # M, beta K_wires and c span by span, each distinct span once (the C step's product)
    dead: np.ndarray  # dummy dofs (no stitch wire there), held at rest
    drop_m: np.ndarray  # window dof of each dropper's upper end (the messenger's or a stitch wire's)


@dataclass
class SpanBlocks:
    """The banded M_band, KwB_band and c_diag of an integrator cut into the window's spans (P = dofs per node
    x nodes per span dofs each, then the last node's), every span whose three parts equal an earlier span's bit
    for bit stored once: the line repeats span by span, so a window's interior spans share one block and
    the product M p + K q streams a few blocks instead of all of it. Column j of span s is column
    span_of[s] * P + j % P of M, K, c; the last node's columns follow the distinct spans."""

    P: int
    span_of: np.ndarray  # (window spans,) distinct block of each span
    M: np.ndarray  # (6, nu * P + 4)
    K: np.ndarray  # (6, nu * P + 4)
    c: np.ndarray  # (nu * P + 4,)


def span_blocks(M_band: np.ndarray, KwB_band: np.ndarray, c_diag: np.ndarray, P: int) -> SpanBlocks:
    n = c_diag.size
    N = n // P
    keep, span_of = [], np.zeros(N, dtype=np.int64)
    for s in range(N):
        cols = slice(s * P, (s + 1) * P)
        for u, t in enumerate(keep):
            other = slice(t * P, (t + 1) * P)
            if (np.array_equal(M_band[:, cols], M_band[:, other]) and np.array_equal(KwB_band[:, cols], KwB_band[:, other])
                    and np.array_equal(c_diag[cols], c_diag[other])):
                span_of[s] = u
                break
        else:
            span_of[s] = len(keep)
            keep.append(s)
    cols = np.concatenate([np.arange(t * P, (t + 1) * P) for t in keep] + [np.arange(N * P, n)])
    return SpanBlocks(P=P, span_of=span_of, M=np.ascontiguousarray(M_band[:, cols]),
                      K=np.ascontiguousarray(KwB_band[:, cols]), c=np.ascontiguousarray(c_diag[cols]))


@dataclass
class TwistedFactor:
    """K_eff = [A_TT 0 A_TI; 0 A_BB A_BI; A_IT A_IB A_II] with a separator I of BANDWIDTH dofs at m: the
    top block factorised from the first dof down (l D l^T), the bottom block from the last dof up, so
    that a solve runs two independent elimination chains of n/2 rows and meets in a 5 x 5 system
    (Schur complement S of I). Row j of `L`: 1/D_j, then l(j, j -+ i) for i = 1..5 (top: j - i,
    bottom: j + i; rows of I zero). `iface`: P_T, P_B (the top's and bottom's elimination seen by I, on
    the 5 dofs next to I), Q_T, Q_B (I's solution seen by them) and S^-1, each 5 x 5 (w x w and a
    separator of w dofs for a half-bandwidth w above 5: stitch wires)."""

    m: int
    L: np.ndarray  # (n, 6)
    iface: np.ndarray  # (5, 5, 5): P_T, P_B, Q_T, Q_B, S^-1


def _ldl_rows(A: sp.spmatrix, w: int = BANDWIDTH) -> tuple[np.ndarray, np.ndarray]:
    """(l (k, w + 1) with l[j, i] = l(j, j - i), 1/D (k)) of the banded l D l^T factor of the SPD matrix A
    of half-bandwidth w."""
    chol = sla.cholesky_banded(to_lower_band(A, w), lower=True)
    k = A.shape[0]
    l = np.zeros((k, w + 1))
    for i in range(1, w + 1):
        l[i:, i] = chol[i, :k - i] / chol[0, :k - i]
    return l, 1.0 / chol[0] ** 2


def _unit_lower(l: np.ndarray, rows: slice) -> np.ndarray:
    """The dense unit lower triangle of the l D l^T factor on consecutive rows (as stored by _ldl_rows)."""
    r = np.arange(l.shape[0])[rows]
    out = np.eye(r.size)
    for a in range(r.size):
        for b in range(a):
            out[a, b] = l[r[a], a - b] if a - b <= l.shape[1] - 1 else 0.0
    return out


def twisted_factor(K_eff: sp.spmatrix) -> TwistedFactor:
    """Factorise K_eff from both ends towards a separator in its middle (TwistedFactor); a half-bandwidth w
    above 5 (stitch wires: 6) gives rows of w + 1 and a separator of w dofs."""
    w = bandwidth(K_eff)
    A = sp.csr_matrix(K_eff)
    n = A.shape[0]
    if n < 4 * w:
        raise WindowAssemblyError(f"{n} dofs: the twisted factor needs at least {4 * w}")
    m = (n - w) // 2
    top, sep, bot = np.arange(m), np.arange(m, m + w), np.arange(n - 1, m + w - 1, -1)  # bottom reversed
    lt, idt = _ldl_rows(A[top][:, top], w)
    lb, idb = _ldl_rows(A[bot][:, bot], w)
    L = np.zeros((n, w + 1))
    L[:m, 0], L[:m, 1:] = idt, lt[:, 1:]
    L[bot, 0], L[bot, 1:] = idb, lb[:, 1:]
    # the 5 dofs of each block next to the separator, in each block's own elimination order
    near_t, near_b = top[-w:], bot[-w:]
    lt5, lb5 = _unit_lower(lt, slice(m - w, m)), _unit_lower(lb, slice(bot.size - w, bot.size))
    P_T = A[sep][:, near_t].toarray() @ np.linalg.inv(lt5).T @ np.diag(idt[-w:])
    P_B = A[sep][:, near_b].toarray() @ np.linalg.inv(lb5).T @ np.diag(idb[-w:])
    Q_T = np.linalg.inv(lt5) @ A[near_t][:, sep].toarray()
    Q_B = np.linalg.inv(lb5) @ A[near_b][:, sep].toarray()
    A_TT, A_BB = sp.csc_matrix(A[top][:, top]), sp.csc_matrix(A[bot][:, bot])
    S = A[sep][:, sep].toarray()
    for blk, Ab in ((top, A_TT), (bot, A_BB)):
        C = A[blk][:, sep].toarray()
        S -= C.T @ spla.splu(Ab).solve(C)
    # the C step reads the bottom's 5 dofs next to I in natural order (m + 5 .. m + 9): near_b reversed
    iface = np.stack([P_T, P_B[:, ::-1], Q_T, Q_B[::-1, :], np.linalg.inv(0.5 * (S + S.T))])
    return TwistedFactor(m=m, L=np.ascontiguousarray(L), iface=np.ascontiguousarray(iface))


@dataclass
class WindowSystem:
    line: Line
    fe: FEParameters
    window: WindowParameters
    mesh: Mesh  # window mesh, x from 0 (the window's first support) to N * span_length
    full_mesh: Mesh  # the whole section's mesh (static design)
    statics: Statics  # static design of the whole section
    nodes_per_span: int
    droppers_per_span: int
    drop_c: np.ndarray  # window dof of w_c at each window dropper
    drop_m: np.ndarray  # window dof of w_m at each window dropper (a stitched window: EndConfig.drop_m)
    dropper_law: DropperLaw
    dropper_e0: np.ndarray  # (whole section) static elongation of each dropper
    dropper_seg0: np.ndarray  # (whole section) its segment of the law
    dropper_k: np.ndarray  # (window) tangent stiffness of each window dropper (in K)
    M: sp.csc_matrix  # window matrices, every dof free (no end condition); stitched: the wires' alone, 4 dofs per node
    K_wires: sp.csc_matrix
    K: sp.csc_matrix
    c_disc: np.ndarray  # discrete dampers (support dampers), diagonal
    absorber: np.ndarray  # (2,) dashpot on w_c and on w_m at an absorbing end (N s/m)
    configs: dict  # (left_pinned, right_pinned) -> EndConfig
    stitch: object = None  # the section's Stitch (fmus/common/route.py), None for a line
    dofs_per_node: int = NDOF_NODE  # 4, or 5 with stitch wires (module docstring)
    layout: tuple = (WC, TC, WM, TM)  # offset in a node of w_c, theta_c, w_m, theta_m (a stitch wire's w_s: WS)
    stitch_statics: tuple = ()  # the section's FE static design of each stitch wire: (node x, height)
    k_disc: np.ndarray = None  # the supports' stiffness on the 4-dof layout (diagonal)

    @property
    def n(self) -> int:
        return self.dofs_per_node * self.mesh.n_nodes

    def ends_pinned(self, s0: int) -> tuple[bool, bool]:
        """(left, right) pinned of the window whose first span is s0: a section end is pinned, any other
        end absorbing (or pinned with window_ends = "pinned")."""
        both = self.window.window_ends == "pinned"
        return both or s0 == 0, both or s0 == self.max_start_span

    @property
    def max_start_span(self) -> int:
        """Largest first span of the window (its front end then is the section's last support)."""
        return self.line.n_spans - self.window.window_spans


def _span_periodic(name: str, values: np.ndarray, per_span: int, n_spans: int, line: Line) -> None:
    v = np.asarray(values).reshape(n_spans, per_span)
    if np.any(v != v[n_spans // 2]):
        bad = int(np.flatnonzero(np.any(v != v[n_spans // 2], axis=1))[0])
        raise WindowAssemblyError(f"line {line.name!r}: the {name} of span {bad + 1} differ from those of the middle "
                                  "span; the moving window needs a line that repeats span by span")


def _clamps(stitch, supports: np.ndarray) -> list:
    """Stitch clamp positions at every one of `supports`, as mesh points."""
    return [] if stitch is None else [x + h * 0.5 * stitch.length for x in supports for h in (-1.0, 1.0)]


def _check_stitch(line: Line, window: WindowParameters, stitch) -> None:
    interior = tuple(range(1, line.n_spans))
    if tuple(sorted(stitch.supports)) != interior:
        raise WindowAssemblyError(f"stitch.supports = {list(stitch.supports)}: the moving window repeats span by span, "
                                  f"so it needs a stitch wire at every interior support ({list(interior)}); use the "
                                  "full FE (fe)")
    if stitch.length >= line.span_length:
        raise WindowAssemblyError(f"stitch.length = {stitch.length:g} m: the window holds one stitch wire over a node, "
                                  f"so stitch wires of neighbouring supports must not overlap (length < span "
                                  f"{line.span_length:g} m); use the full FE (fe)")
    if window.window_ends != "absorbing":
        raise WindowAssemblyError(f"window_ends = {window.window_ends!r}: a pinned window end would cut a stitch wire "
                                  "at a held messenger; a stitched section takes absorbing window ends")


def _window_mesh(line: Line, fe: FEParameters, N: int, nps: int, full, stitch):
    """The mesh of an N-span window of `line` (`full`: the section's mesh, `nps` nodes a span), checked
    to repeat the section's spans wherever the window stands."""
    wline = line.with_overrides(n_spans=N)
    if stitch is not None:  # a clamp point at every window support: the mesh of the section's interior spans
        wsx = wline.support_positions()
        mesh = mesh_on(wsx, wline.dropper_x(), fe.element_length, [x for x in _clamps(stitch, wsx) if 0 < x < wsx[-1]])
    else:
        mesh = build_mesh(wline, fe.element_length)
    if mesh.n_nodes != N * nps + 1:
        raise WindowAssemblyError(f"line {line.name!r}: a {N}-span window meshes to {mesh.n_nodes} nodes, not "
                                  f"{N} x {nps} + 1 as the section's spans")
    if stitch is not None:
        for s0 in range(line.n_spans - N + 1):
            if not np.allclose(full.x[s0 * nps:s0 * nps + mesh.n_nodes] - full.x[s0 * nps], mesh.x, atol=1e-9):
                raise WindowAssemblyError(f"line {line.name!r}, element_length = {fe.element_length:g} m: the "
                                          f"section's spans {s0 + 1}..{s0 + N} mesh differently from the window (a "
                                          "stitch clamp between nodes of the unstitched end span); take an element "
                                          "length that divides the clamp's distances to its droppers")
    return mesh


def assemble_window(line: Line, fe: FEParameters, window: WindowParameters, stitch=None) -> WindowSystem:
    """The window system of `line`'s tension section; `stitch`: its stitch wires (a route section's, module
    docstring), None for none."""
    N = window.window_spans
    if N > line.n_spans:
        raise WindowAssemblyError(f"window_spans = {N} exceeds the {line.n_spans} spans of line {line.name!r}'s tension "
                                  "section; use a smaller window or the full FE model (catenary_fe)")
    check_size(line, fe, window)  # before anything is allocated
    if stitch is not None:
        _check_stitch(line, window, stitch)
        sx = line.support_positions()
        full = mesh_on(sx, line.dropper_x(), fe.element_length, _clamps(stitch, sx[1:-1]))
    else:
        full = build_mesh(line, fe.element_length)
    nps = np.diff(full.support_nodes)
    if np.any(nps != nps[0]):
        raise WindowAssemblyError(f"line {line.name!r}: the spans are meshed with different node counts {set(nps.tolist())}")
    nps = int(nps[0])
    ndps = len(line.dropper_positions)
    K_full, _, fg_full = _assemble_wires(full, line)
    law = DropperLaw.of(line, fe)
    statics = design_statics(line, full, K_full, fg_full, law)
    e0 = law.elongation(statics.dropper_tension)
    seg0 = law.segment(e0).astype(np.int64)
    _span_periodic("dropper law segments at the static elongation", seg0, ndps, line.n_spans, line)
    _span_periodic("dropper stiffnesses at the static elongation", law.tangent(seg0), ndps, line.n_spans, line)

    mesh = _window_mesh(line, fe, N, nps, full, stitch)
    nn = mesh.n_nodes
    n = NDOF_NODE * nn
    K_w, M_w, _ = _assemble_wires(mesh, line)
    lump_m, k_disc, c_disc = np.zeros(n), np.zeros(n), np.zeros(n)
    dn, sn = mesh.dropper_nodes, mesh.support_nodes
    # each dropper position of a span has its own clamp masses, the same in every span of the window
    mc, mm = (np.tile(m, N) for m in line.clamp_masses())
    lump_m[NDOF_NODE * dn + WC] += mc
    lump_m[NDOF_NODE * dn + WM] += mm
    # every window support is a support of the section: pinned ends drop them with their deflections
    add_supports(line, sn, lump_m, k_disc, c_disc)
    drop_c = NDOF_NODE * dn + WC
    drop_m = NDOF_NODE * dn + WM
    # tangent stiffness of each dropper at its static elongation, as the FE model's K (the law's
    # per-dropper scale included); the middle span's, which every span repeats (checked above)
    mid = (line.n_spans // 2) * ndps
    kj = np.tile(law.tangent(seg0)[mid:mid + ndps], N)
    Kd = sp.coo_matrix((np.concatenate([kj, kj, -kj, -kj]),
                        (np.concatenate([drop_c, drop_m, drop_c, drop_m]), np.concatenate([drop_c, drop_m, drop_m, drop_c]))),
                       shape=(n, n)).tocsc()
    M = (M_w + sp.diags(lump_m)).tocsc()
    K = (K_w + Kd + sp.diags(k_disc)).tocsc()
    if window.window_ends == "absorbing":
        absorber = window.absorber_scale * np.array([np.sqrt(w.tension * w.mass_per_length)
                                                     for w in (line.contact_wire, line.messenger)])
    else:
        absorber = np.zeros(2)
    D = NDOF_NODE
    if stitch is not None:  # the 5-dof layout; each end configuration hangs droppers from its stitch wires
        D = NDOF_NODE + 1
        drop_c, drop_m = D * dn + STITCHED_LAYOUT[WC], D * dn + STITCHED_LAYOUT[WM]
    sysw = WindowSystem(line=line, fe=fe, window=window, mesh=mesh, full_mesh=full, statics=statics,
                        nodes_per_span=nps, droppers_per_span=ndps, drop_c=drop_c, drop_m=drop_m, dropper_law=law,
                        dropper_e0=e0, dropper_seg0=seg0, dropper_k=kj, M=M, K_wires=K_w.tocsc(), K=K, c_disc=c_disc,
                        absorber=absorber, configs={}, stitch=stitch, dofs_per_node=D, k_disc=k_disc,
                        layout=(WC, TC, WM, TM) if stitch is None else STITCHED_LAYOUT)
    for s0 in range(sysw.max_start_span + 1):
        key = sysw.ends_pinned(s0)
        if key not in sysw.configs:
            sysw.configs[key] = end_config(sysw, *key)
    return sysw


def stitched_matrices(sysw: WindowSystem, left_end: bool, right_end: bool):
    """(M, K, K_wires, c_disc, dead dofs) of the window with its stitch wires (module docstring) on the
    5-dof layout; left_end / right_end: that window end is the section's own (no stitch wire there).
    The strings are the FE library's (assembly.add_strings on the window's wires, supports, droppers)."""
    mesh, line, st = sysw.mesh, sysw.line, sysw.stitch
    nn, D = mesh.n_nodes, sysw.dofs_per_node
    n4 = NDOF_NODE * nn
    dn, sn, x = mesh.dropper_nodes, mesh.support_nodes, mesh.x
    d4c, d4m = NDOF_NODE * dn + WC, NDOF_NODE * dn + WM
    ident = np.arange(n4)
    # the window's wires as a System of free dofs for add_strings (which forms its own damping: C unused)
    base = System(line=line, params=sysw.fe, mesh=mesh, free=ident, dof=ident.reshape(nn, NDOF_NODE), M=sysw.M,
                  K_wires=sysw.K_wires, K=sysw.K, C=None, drop_c=d4c, drop_m=d4m, dropper_law=sysw.dropper_law,
                  dropper_e0=sysw.dropper_e0, dropper_k=sysw.dropper_k, dropper_seg0=sysw.dropper_seg0,
                  statics=sysw.statics)
    strings = []
    for k, node in enumerate(sn):
        if (k == 0 and left_end) or (k == sn.size - 1 and right_end):
            continue
        a, b = np.searchsorted(x, [x[node] - 0.5 * st.length - 1e-9, x[node] + 0.5 * st.length - 1e-9])
        a, b = max(int(a), 0), min(int(b), nn - 1)  # a stitch wire cut at a window end: hinged at its support
        carried = np.flatnonzero(np.abs(x[dn] - x[node]) < 0.5 * st.length)
        strings.append((np.arange(a, b + 1), st.tension, st.mass_per_length, carried))
    mm = np.tile(line.clamp_masses()[1], sn.size - 1)
    s = add_strings(base, strings, mm)
    # each add_strings dof to its place on the 5-dof layout
    place = np.empty(s.n, dtype=np.int64)
    for c in range(NDOF_NODE):
        place[s.dof[:, c]] = D * np.arange(nn) + sysw.layout[c]
    for nodes, d in s.strings:
        place[d[1:-1]] = D * nodes[1:-1] + WS
    n = D * nn

    def laid(A):
        A = A.tocoo()
        return sp.coo_matrix((A.data, (place[A.row], place[A.col])), shape=(n, n)).tocsc()

    M, Kw = laid(s.M), laid(s.K_wires)
    dc, dm = place[s.drop_c], place[s.drop_m]
    Kd = sp.coo_matrix((np.concatenate([sysw.dropper_k] * 2 + [-sysw.dropper_k] * 2),
                        (np.concatenate([dc, dm, dc, dm]), np.concatenate([dc, dm, dm, dc]))), shape=(n, n)).tocsc()
    # the window's supports (its ends' too) and dampers, as for a line, on the node dofs
    k_disc, c_disc = np.zeros(n), np.zeros(n)
    node_dof = D * (ident // NDOF_NODE) + np.asarray(sysw.layout)[ident % NDOF_NODE]
    k_disc[node_dof] = sysw.k_disc
    c_disc[node_dof] = sysw.c_disc
    K = (Kw + Kd + sp.diags(k_disc)).tocsc()
    dead = np.setdiff1d(np.arange(n), place)
    return M, K, Kw, c_disc, dead, dm


def end_config(sysw: WindowSystem, left_pinned: bool, right_pinned: bool) -> EndConfig:
    """Integrator of the window with these end conditions (pinned or absorbing at each end)."""
    mesh, line, fe = sysw.mesh, sysw.line, sysw.fe
    D = sysw.dofs_per_node
    ends = (mesh.support_nodes[0], mesh.support_nodes[-1])
    if sysw.stitch is None:
        M, K, Kw, c_disc, drop_m = sysw.M, sysw.K, sysw.K_wires, sysw.c_disc, sysw.drop_m
        dead = np.zeros(0, dtype=np.int64)
    else:  # absorbing window ends (checked): a pinned end is the section's own
        M, K, Kw, c_disc, dead, drop_m = stitched_matrices(sysw, left_pinned, right_pinned)
    c_diag = c_disc.copy()
    pinned = [int(i) for i in dead]
    for node, is_pinned in zip(ends, (left_pinned, right_pinned)):
        wc, wm = D * node + sysw.layout[WC], D * node + sysw.layout[WM]
        if is_pinned:
            pinned += [wc, wm]
        else:
            c_diag[wc] += sysw.absorber[0]
            c_diag[wm] += sysw.absorber[1]
    if pinned:
        keep = np.ones(sysw.n)
        keep[pinned] = 0.0
        P = sp.diags(keep)
        unit = sp.diags(1.0 - keep)
        M, Kw = (P @ M @ P).tocsc(), (P @ Kw @ P).tocsc()
        K = (P @ K @ P + unit).tocsc()
        c_diag[pinned] = 0.0
    integ = make_integrator(M, K, Kw, c_diag, line.damping_alpha, line.damping_beta, sysw.drop_c, drop_m,
                            fe.step, fe.newmark_beta, fe.newmark_gamma)
    a = integ.a  # K_eff as make_integrator forms it
    K_eff = K + a[0] * M + a[1] * (line.damping_alpha * M + line.damping_beta * Kw + sp.diags(c_diag))
    nodes = np.arange(mesh.n_nodes)
    dw = D * nodes + sysw.layout[WC]
    if left_pinned:
        dw[ends[0]] = -1
    if right_pinned:
        dw[ends[1]] = -1
    return EndConfig(left_pinned=left_pinned, right_pinned=right_pinned, integ=integ,
                     dw=np.ascontiguousarray(dw, dtype=np.int64),
                     dt=np.ascontiguousarray(D * nodes + sysw.layout[TC], dtype=np.int64),
                     twisted=twisted_factor(K_eff),
                     blocks=span_blocks(integ.M_band, integ.KwB_band, integ.c_diag, D * sysw.nodes_per_span),
                     dead=np.ascontiguousarray(dead, dtype=np.int64),
                     drop_m=np.ascontiguousarray(drop_m, dtype=np.int64))
