"""Parameters to matrices for the FE moving-window catenary: the FE model's discretisation
(the FE library's fmus/common/fe/assembly.py, used as is) on a window of N whole spans.

Dofs: the window mesh is `build_mesh` of an N-span line, node i carrying (w_c, theta_c, w_m,
theta_m) as in the FE model, and every node keeps its four dofs, so the state of every window
position has the same layout and the shift is a copy. Half-bandwidth 5, as the FE model.

The line repeats span by span, so the wire elements, clamps, steady arms, messenger supports and
droppers of the window are the same wherever it sits: the window's M, K, C are assembled once.
Its two ends are supports. An end that lies inside the section carries the arm and messenger
support of that support plus a dashpot sqrt(T rho A) on each wire's deflection, the impedance
of the semi-infinite tensioned string beyond it (T w_x = rho A c w_x = sqrt(T rho A) w_t for a
wave leaving the window); an end that is the section's own is pinned as in the FE model (its
deflections decoupled: zero rows and columns in M, K, C and a unit diagonal in K, so they stay
zero). Up to four end configurations (absorbing/pinned at each end) are factorised once.

The static design is the FE model's (`design_statics`) on the whole section, so that the static
contact-wire profile, dropper tensions and elongations under the window are the full model's at
every position; the window holds a copy of the slice it covers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..common.fe.assembly import NDOF_NODE, TC, WC, WM, Statics, _assemble_wires, add_supports, design_statics
from ..common.fe.droppers import DropperLaw
from ..common.fe.mesh import Mesh, build_mesh
from ..common.fe.newmark import Integrator, make_integrator
from ..common.fe.parameters import FEParameters
from ..common.line import Line
from .parameters import WindowParameters, check_size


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
    drop_m: np.ndarray  # window dof of w_m at each window dropper
    dropper_law: DropperLaw
    dropper_e0: np.ndarray  # (whole section) static elongation of each dropper
    dropper_seg0: np.ndarray  # (whole section) its segment of the law
    dropper_k: np.ndarray  # (window) tangent stiffness of each window dropper (in K)
    M: sp.csc_matrix  # window matrices, every dof free (no end condition)
    K_wires: sp.csc_matrix
    K: sp.csc_matrix
    c_disc: np.ndarray  # discrete dampers (support dampers), diagonal
    absorber: np.ndarray  # (2,) dashpot on w_c and on w_m at an absorbing end (N s/m)
    configs: dict  # (left_pinned, right_pinned) -> EndConfig

    @property
    def n(self) -> int:
        return NDOF_NODE * self.mesh.n_nodes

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


def assemble_window(line: Line, fe: FEParameters, window: WindowParameters) -> WindowSystem:
    N = window.window_spans
    if N > line.n_spans:
        raise WindowAssemblyError(f"window_spans = {N} exceeds the {line.n_spans} spans of line {line.name!r}'s tension "
                                  "section; use a smaller window or the full FE model (catenary_fe)")
    check_size(line, fe, window)  # before anything is allocated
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

    mesh = build_mesh(line.with_overrides(n_spans=N), fe.element_length)
    if mesh.n_nodes != N * nps + 1:
        raise WindowAssemblyError(f"line {line.name!r}: a {N}-span window meshes to {mesh.n_nodes} nodes, not "
                                  f"{N} x {nps} + 1 as the section's spans")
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
    sysw = WindowSystem(line=line, fe=fe, window=window, mesh=mesh, full_mesh=full, statics=statics,
                        nodes_per_span=nps, droppers_per_span=ndps, drop_c=drop_c, drop_m=drop_m, dropper_law=law,
                        dropper_e0=e0, dropper_seg0=seg0, dropper_k=kj, M=M, K_wires=K_w.tocsc(), K=K, c_disc=c_disc,
                        absorber=absorber, configs={})
    for s0 in range(sysw.max_start_span + 1):
        key = sysw.ends_pinned(s0)
        if key not in sysw.configs:
            sysw.configs[key] = end_config(sysw, *key)
    return sysw


def end_config(sysw: WindowSystem, left_pinned: bool, right_pinned: bool) -> EndConfig:
    """Integrator of the window with these end conditions (pinned or absorbing at each end)."""
    mesh, line, fe = sysw.mesh, sysw.line, sysw.fe
    ends = (mesh.support_nodes[0], mesh.support_nodes[-1])
    c_diag = sysw.c_disc.copy()
    pinned = []
    for node, is_pinned in zip(ends, (left_pinned, right_pinned)):
        wc, wm = NDOF_NODE * node + WC, NDOF_NODE * node + WM
        if is_pinned:
            pinned += [wc, wm]
        else:
            c_diag[wc] += sysw.absorber[0]
            c_diag[wm] += sysw.absorber[1]
    M, K, Kw = sysw.M, sysw.K, sysw.K_wires
    if pinned:
        keep = np.ones(sysw.n)
        keep[pinned] = 0.0
        P = sp.diags(keep)
        unit = sp.diags(1.0 - keep)
        M, Kw = (P @ M @ P).tocsc(), (P @ Kw @ P).tocsc()
        K = (P @ K @ P + unit).tocsc()
        c_diag[pinned] = 0.0
    integ = make_integrator(M, K, Kw, c_diag, line.damping_alpha, line.damping_beta, sysw.drop_c, sysw.drop_m,
                            fe.step, fe.newmark_beta, fe.newmark_gamma)
    nodes = np.arange(mesh.n_nodes)
    dw = NDOF_NODE * nodes + WC
    if left_pinned:
        dw[ends[0]] = -1
    if right_pinned:
        dw[ends[1]] = -1
    return EndConfig(left_pinned=left_pinned, right_pinned=right_pinned, integ=integ,
                     dw=np.ascontiguousarray(dw, dtype=np.int64),
                     dt=np.ascontiguousarray(NDOF_NODE * nodes + TC, dtype=np.int64))
