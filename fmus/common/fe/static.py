"""Static analysis of a line with the FE catenary: the static design (dropper lengths and forces,
steady-arm and support reactions) and the static stiffness of the contact wire (paper sec. 4.1,
Figure 4), so that no study assembles an FE model by hand.

`design(line)` is the FE's static design (assembly.design_statics: both wires as tensioned beams
with their bending stiffness, the contact wire held at its design profile); `stiffness(line, x,
force)` is the nonlinear static response with slackening droppers (FECatenary.static_response)
to an upward force at each position x in turn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..line import Line, load
from .assembly import assemble
from .parameters import FEParameters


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


def middle_span(line: Line) -> float:
    """Line position (m) of the first support of a span in the middle of the section: far from its ends."""
    return (line.n_spans // 2) * line.span_length


def stiffness(line, x, force: float, params: FEParameters | None = None, slack: bool = False):
    """Static stiffness (N/m) of the contact wire for an upward `force` (N) at each line position x;
    with slack=True also the positions of the slack droppers of each solve."""
    from ...catenary_fe.model import FECatenary

    line = load(line) if not isinstance(line, Line) else line
    if not (np.isfinite(force) and force > 0):
        raise ValueError(f"force = {force!r} N: the static contact force must be finite and positive")
    fe = FECatenary(line, params)
    xs = np.atleast_1d(np.asarray(x, dtype=float))
    xd = line.dropper_x()
    k, slack_x = np.empty(xs.size), []
    for i, xi in enumerate(xs):
        sol = fe.static_response([xi], [force])
        k[i] = force / fe.wire_displacements([xi], "contact", sol.u)[0]
        slack_x.append(xd[sol.slack])
    return (k, slack_x) if slack else k
