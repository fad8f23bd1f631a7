"""Static analysis with the FE library: the static design (dropper lengths and forces, steady-arm
and support reactions) and the static response and stiffness of the contact wire (paper sec. 4.1,
Figure 4), so that no study assembles an FE model by hand.

`design(line)` is the FE's static design (assembly.design_statics: both wires as tensioned beams
with their bending stiffness, the contact wire held at its design profile). `static_response`
is the nonlinear static response of an assembled system to upward point forces on the contact
wire, the droppers slackening (the kernels' dropper_correction on the static operators K^-1 B);
`stiffness(line, x, force)` is that response to an upward force at each position x in turn.
`wire_field` interpolates a wire's height or displacement with the Hermite shape functions.
`dropper_height_errors(line)` are the contact-wire heights at the droppers of a line with
installation errors, and `profile_hangers(line)` the hangers of its static profile with them (the
line holds data only: whoever needs its installed profile takes it from here).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from ..line import Line, load
from .assembly import TC, WC, System, assemble
from .element import shape_at
from .kernels_loader import kernels
from .parameters import FEParameters


@dataclass
class StaticSolution:
    """Static response to point loads on the contact wire, from the static design configuration."""

    u: np.ndarray  # free-dof displacement from the design configuration
    slack: np.ndarray  # bool per dropper
    dropper_tension: np.ndarray  # N
    segment: np.ndarray  # segment of the dropper law each dropper is on (-1: slack)


@dataclass(frozen=True)
class Design:
    """FE static design of a whole tension section (forces in N, upward positive on the wire)."""

    dropper_x: np.ndarray  # m, every dropper of the section
    dropper_length: np.ndarray  # m, unstretched length
    dropper_tension: np.ndarray  # N
    support_x: np.ndarray  # m, every support
    steady_arm_force: np.ndarray  # N, on the contact wire at each support (ends: the termination's reaction)
    messenger_support_force: np.ndarray  # N, on the messenger at each support
    contact_height: np.ndarray  # m, static contact-wire height at each dropper (design height, or moved by
    # the droppers' installation errors: Line.dropper_height_error_std)

    def span(self, i: int) -> dict:
        """The design of span i (0-based): its droppers from the span's first support."""
        L = float(self.support_x[1] - self.support_x[0])
        sel = (self.dropper_x >= i * L) & (self.dropper_x < (i + 1) * L)
        return {"dropper_s": self.dropper_x[sel] - i * L, "dropper_length": self.dropper_length[sel],
                "dropper_tension": self.dropper_tension[sel], "steady_arm_force": float(self.steady_arm_force[i]),
                "messenger_support_force": float(self.messenger_support_force[i])}


def design(line, params: FEParameters | None = None) -> Design:
    """The FE static design of `line` (a Line, a preset name, a line file or its TOML text)."""
    line = load(line) if not isinstance(line, Line) else line
    sysm = assemble(line, params or FEParameters())
    st = sysm.statics
    return Design(dropper_x=line.dropper_x(), dropper_length=st.dropper_length, dropper_tension=st.dropper_tension,
                  support_x=line.support_positions(), steady_arm_force=st.steady_arm_force,
                  messenger_support_force=st.messenger_support_force,
                  contact_height=st.contact[sysm.mesh.dropper_nodes, 0].copy())


@functools.lru_cache(maxsize=16)
def _installed_heights(text: str) -> np.ndarray:
    line = load(text)
    d = design(line)
    return d.contact_height - line.design_height(d.dropper_x)


def dropper_height_errors(line: Line) -> np.ndarray:
    """Static contact-wire height (m, upward, from its design height) at every dropper of the
    section when the droppers have their length errors (Line.dropper_length_errors): the static
    design with each dropper's design length changed by its error. About minus the length error (a
    dropper shorter by e lifts the wire by about e); the rest is the wires' and droppers' elastic
    response to the changed dropper forces."""
    if line.dropper_height_error_std == 0:
        return np.zeros(line.n_spans * line.n_droppers)
    return _installed_heights(line.to_toml()).copy()


def profile_hangers(line: Line) -> tuple[np.ndarray, np.ndarray]:
    """The hangers of the line's static profile (Line.profile_hangers), the droppers at the heights
    of the static design when they have installation errors."""
    if line.dropper_height_error_std == 0:
        return line.hangers()
    return line.section_hangers(dropper_height_errors(line))


def static_height(line: Line, s) -> np.ndarray:
    """Line.static_height over the profile of `profile_hangers` (installation errors included)."""
    return line.static_height(s, profile_hangers(line))


def static_slope(line: Line, s) -> np.ndarray:
    """Line.static_slope over the profile of `profile_hangers`."""
    return line.static_slope(s, profile_hangers(line))


def middle_span(line: Line) -> float:
    """Line position (m) of the first support of a span in the middle of the section: far from its ends."""
    return (line.n_spans // 2) * line.span_length


def dropper_arrays(system: System) -> tuple:
    """The droppers' static state and law as the kernels take them: (T0, e0, k, eb, Fb, ks, seg0)."""
    law = system.dropper_law
    return (np.ascontiguousarray(system.statics.dropper_tension), np.ascontiguousarray(system.dropper_e0),
            np.ascontiguousarray(system.dropper_k), law.eb, law.Fb, law.ks, system.dropper_seg0)


def static_operators(system: System) -> tuple:
    """(lu, Z, G) of the static response: the factorised stiffness K, Z = (K^-1 B)^T and G = B^T K^-1 B
    (symmetrised), B the droppers' elongation matrix (System.dropper_matrix)."""
    lu = spla.splu(system.K.tocsc())
    B = system.dropper_matrix().toarray()
    Z = lu.solve(B).T.copy()  # (nd, n)
    G = Z[:, system.drop_m] - Z[:, system.drop_c]
    return lu, np.ascontiguousarray(Z), np.ascontiguousarray(0.5 * (G + G.T))


def point_load_vector(system: System, x, force) -> np.ndarray:
    """Free-dof load vector of upward point forces on the contact wire at positions x."""
    f = np.zeros(system.n)
    mesh, dof = system.mesh, system.dof
    for xi, fi in zip(np.atleast_1d(x), np.atleast_1d(force)):
        e, N = shape_at(mesh.x, xi)
        for Nm, d in zip(N, (dof[e, WC], dof[e, TC], dof[e + 1, WC], dof[e + 1, TC])):
            if d >= 0:
                f[d] += fi * Nm
    return f


def wire_field(system: System, x: np.ndarray, off: int, stat=None, vec=None) -> np.ndarray:
    """At positions x, the Hermite interpolation of the wire whose node dofs start at `off` (WC or
    WM): the static profile `stat` ((n_nodes, 2) height and slope) plus the free-dof vector `vec`
    (either may be None)."""
    mesh, dof = system.mesh, system.dof
    out = np.zeros(x.size)
    e, N = shape_at(mesh.x, x)
    nodes = [e, e, e + 1, e + 1]
    comp = [0, 1, 0, 1]
    for Nm, nd, c in zip(N, nodes, comp):
        if stat is not None:
            out += Nm * stat[nd, c]
        if vec is not None:
            d = dof[nd, off + c]
            out += np.where(d >= 0, Nm * vec[np.maximum(d, 0)], 0.0)
    return out


def static_response(system: System, operators: tuple, x, force, error: type[Exception] = ValueError,
                    max_it: int = 200) -> StaticSolution:
    """Nonlinear static response (droppers slacken) to upward point forces on the contact wire at
    positions x; `operators` are static_operators(system); `error` is raised when the droppers'
    active set does not settle within max_it iterations."""
    lu, Z, G = operators
    u = lu.solve(point_load_vector(system, x, force))
    nd = system.drop_c.size
    seg = system.dropper_seg0.copy()
    full = np.full(nd, u.size, dtype=np.int64)
    it = kernels().dropper_correction(u, system.drop_c, system.drop_m, *dropper_arrays(system), Z,
                                      np.zeros(nd, dtype=np.int64), full, G, seg, max_it, np.zeros(nd, dtype=np.int64),
                                      np.zeros((nd, nd)), np.zeros(nd))
    if it > max_it:
        raise error("static dropper iterations did not converge")
    e = system.dropper_e0 + u[system.drop_m] - u[system.drop_c]
    return StaticSolution(u=u, slack=seg < 0, dropper_tension=system.dropper_law.force(e), segment=seg)


def stiffness(line, x, force: float, params: FEParameters | None = None, slack: bool = False):
    """Static stiffness (N/m) of the contact wire for an upward `force` (N) at each line position x;
    with slack=True also the positions of the slack droppers of each solve."""
    line = load(line) if not isinstance(line, Line) else line
    if not (np.isfinite(force) and force > 0):
        raise ValueError(f"force = {force!r} N: the static contact force must be finite and positive")
    sysm = assemble(line, params or FEParameters())
    ops = static_operators(sysm)
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    xd = line.dropper_x()
    k, slack_x = np.empty(xs.size), []
    for i, xi in enumerate(xs):
        sol = static_response(sysm, ops, [xi], [force])
        k[i] = force / wire_field(sysm, np.array([xi]), WC, None, sol.u)[0]
        slack_x.append(xd[sol.slack])
    return (k, slack_x) if slack else k
