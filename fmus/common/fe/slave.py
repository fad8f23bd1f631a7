"""What the FMU slaves of the FE catenaries (catenary_fe, catenary_fe_window) share.

`FESlave` is a mixin for a `PortSlave` subclass that keeps an FE catenary model (FECatenary or
FEWindowCatenary, or FERouteCatenary over a route: `advance`, `outputs`, `unconverged_steps`, `params`) in
`self.model`: it applies the importer's line and FE settings to a preset's, writes the outputs,
takes a communication step, reports steps whose slack-dropper active set did not settle as
warnings, loads the stepping kernels in initialisation and checks that a restored model state is
one the model could have reached (dropper segments, counters, clock, travel, inputs, the nodal
displacements, velocities and accelerations, the outputs).
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from .. import fmu_state
from ..line import Line, LineError
from ..ports import LINE_OVERRIDES, MAX_CONTACT_FORCE, MAX_CONTACTS, contact
from .assembly import NDOF_NODE, TC, TM, WC, WM
from .kernels_loader import kernels as fe_kernels
from .parameters import FEParameters

WARM_STEPS = 16  # more steps of the throwaway copy: by then the interpreter has specialised the step's code


def _bounds(m) -> tuple[float, float, float, float, int]:
    """(lower wire tension N, shortest element m, longest span m, wave speed m/s, dropper law segments)
    of an FE model: its line's and mesh's, or over every section of a route model (FERouteCatenary)."""
    if hasattr(m, "route"):
        return m.min_tension, m.min_element_length, m.max_span, m.wave_speed, m.n_dropper_segments
    line = m.line
    return (min(line.contact_wire.tension, line.messenger.tension), float(np.diff(m.system.mesh.x).min()),
            line.span_length, line.wave_speed(), m.system.dropper_law.eb.size)


class FESlave:
    """Mixin of the FE catenaries' PortSlave subclasses; see the module docstring."""

    KERNELS = ("_k",)  # the model's attributes holding kernel modules (shared, never copied)
    _unconverged_reported = 0  # the count last reported; reported again each time it doubles

    def line_and_fe(self, line: Line, fe: FEParameters) -> tuple[Line, FEParameters]:
        """The preset's line and FE parameters with what the importer set: the line overrides, n_spans,
        step, element_length and newmark_gamma (then beta = (gamma + 1/2)^2 / 4)."""
        v = self.values
        over = self.overrides([name for name, *_ in LINE_OVERRIDES])
        if self.is_set("n_spans"):
            over["n_spans"] = v["n_spans"]
        try:
            if over:
                line = line.with_overrides(**over)
        except LineError as e:
            raise ValueError(str(e)) from None
        fe_over = {"step": v["step"]}
        if self.is_set("element_length"):
            fe_over["element_length"] = v["element_length"]
        if self.is_set("newmark_gamma"):
            g = v["newmark_gamma"]
            fe_over["newmark_gamma"], fe_over["newmark_beta"] = g, 0.25 * (g + 0.5) ** 2
        return line, replace(fe, **fe_over)

    def route_and_fe(self):
        """(route, FE parameters) of the `route` parameter (ports.catenary_route_ports): the route's sections
        carry their lines, so line overrides and n_spans are refused; step, element_length and newmark_gamma
        apply to every section."""
        from ..route import load as load_route

        v = self.values
        shown = v["route"] if len(v["route"]) <= 60 else v["route"][:60] + "..."
        lined = [name for name, *_ in LINE_OVERRIDES if self.is_set(name)] + (["n_spans"] if self.is_set("n_spans") else [])
        if lined:
            raise ValueError(f"route = {shown!r} with {', '.join(lined)} set: a route's sections carry their own lines "
                             "and spans (the route file); these parameters apply to `line` only")
        try:
            route = load_route(v["route"])
        except ValueError as e:
            raise ValueError(f"route = {shown!r}: {e}") from None
        return route, self.line_and_fe(route.sections[0].line, FEParameters())[1]

    def contact_offsets(self) -> list[float]:
        """The active contact points' offsets (none when n_contacts is out of range: the model refuses it)."""
        n = self.values["n_contacts"]
        return [self.values[contact(k, "offset")] for k in range(1, n + 1)] if 1 <= n <= MAX_CONTACTS else []

    def _outputs(self) -> None:
        self.values.update(self.model.outputs())

    def _forces(self) -> tuple:
        """The step's force inputs as the model's advance takes them: the force on wire 1 of every
        active contact point, and on wire 2 for a model of two wires (a route: ports.catenary_route_ports)."""
        n = self.model.n_contacts
        f = [self.values[contact(k, "force")] for k in range(1, n + 1)]
        if getattr(self.model, "two_wires", False):
            return f, [self.values[contact(k, "force2")] for k in range(1, n + 1)]
        return (f,)

    def warm_up(self) -> None:
        """Load the stepping kernels now, not in the first doStep: a throwaway copy of the model takes one step.
        Also notes where the train starts, for the checks of a restored state."""
        m = self.model
        self._x_start = float(m.x_train)
        keep = {id(k): k for k in (getattr(m, a) for a in self.KERNELS)}
        c = copy.deepcopy(m, keep)
        c.advance(m.params.step, self.values["speed"], *self._forces())
        for _ in range(WARM_STEPS):  # at speed 0: the copy stays where it is, whatever the line's end
            c.outputs()
            c.advance(m.params.step, 0.0, *self._forces())
        fe_kernels().sum_squares(m.u)  # the step's range pre-check

    def step(self, t: float, dt: float, n_sub: int) -> None:
        m = self.model
        m.advance(n_sub * m.params.step, self.values["speed"], *self._forces())
        self._outputs()
        # the model's range, as a restored state's: one sum of squares per array first (sum a^2 <= b^2 holds
        # every |a_i| <= b for the smaller of its two bounds), the exact check only beyond
        v = self.values
        fast = [min(w, t) ** 2 for _, w, t, _ in self._range_rows()]
        sq = fe_kernels().sum_squares
        if not (sq(m.u) <= fast[0] and sq(m.v) <= fast[1] and sq(m.acc) <= fast[2]) \
                or any(abs(v[n]) > lim for n, lim in fmu_state.CATENARY_OUTPUT_LIMITS):
            self._check_range({"u": m.u, "v": m.v, "acc": m.acc, "x_train": m.x_train, "seg": m.seg}, v,
                              f"at t = {t + dt:.4f} s {fmu_state.AFTER_STEP}")
        if m.unconverged_steps > self._unconverged_reported:
            # accepted (the last iterate is used) but worth knowing: reported again each time the count doubles
            self._unconverged_reported = max(2 * self._unconverged_reported, m.unconverged_steps)
            self.log_warning(f"{self.model_identifier}: the slack-dropper active set did not settle within "
                             f"{m.params.max_slack_iterations} iterations in {m.unconverged_steps} step(s) so far "
                             f"(t = {t + dt:.4f} s); the last iterate was used")

    def _range_rows(self) -> list:
        """(entry, bound of the deflections, of the slopes, what) of the FE model's range, once per model."""
        m = self.model
        if getattr(self, "_rows_of", None) is not m:
            h = m.params.step
            # slopes at most ten times the kink of a string of the lower tension under every contact
            # force at once, F / (2 T) each
            tension, element = _bounds(m)[:2]
            slope = fmu_state.STATE_MARGIN * MAX_CONTACTS * MAX_CONTACT_FORCE / (2.0 * tension)
            # a slope rate: two nodal velocities at their bound across the shortest element
            slope_rate = 2.0 * fmu_state.MAX_STATE_VELOCITY / element
            self._rows = [("u", fmu_state.MAX_STATE_HEIGHT, slope, "deflection (m) / slope"),
                          ("v", fmu_state.MAX_STATE_VELOCITY, slope_rate, "velocity (m/s) / slope rate (1/s)"),
                          # Newmark's update v+ = v + h (a + a+) / 2 keeps v within its bound only below 4 v / h
                          ("acc", 4.0 * fmu_state.MAX_STATE_VELOCITY / h, 4.0 * slope_rate / h,
                           "acceleration (m/s2) / slope's (1/s2)")]
            self._rows_of = m
        return self._rows

    def _check_range(self, state, values, prefix: str) -> None:
        """The FE model's range (fmu_state.STATE_MARGIN), after a step and in a restored state: per node
        (w_c, theta_c, w_m, theta_m) deflections and slopes, their rates and accelerations; the outputs."""
        m = self.model
        kind = getattr(m, "dof_kind", None)  # a model whose dofs are not 4 per node (stitch wires) names them
        for name, w_max, t_max, what in self._range_rows():
            if kind is None:
                a = state[name].reshape(-1, NDOF_NODE)
                peak = np.abs(a).max(axis=0)  # per dof kind, one pass
                cols = [a[:, col] for col in range(NDOF_NODE)]
                label = f"every {NDOF_NODE}th from"
            else:
                cols = [state[name][kind == col] for col in range(NDOF_NODE)]
                peak = [np.abs(c).max(initial=0.0) for c in cols]
                label = "the dofs of kind"
            for col, bound in ((WC, w_max), (WM, w_max), (TC, t_max), (TM, t_max)):
                if peak[col] > bound:
                    fmu_state.within(f"{name} ({label} {col}: {what})", cols[col], -bound, bound,
                                     "beyond the FE catenary's range under the ports' forces", prefix)
        fmu_state.check_catenary_ports(values, x_train=state["x_train"], offsets=m.offsets, span=_bounds(m)[2],
                                       n_droppers=state["seg"].size, prefix=prefix)

    def check_model_state(self, state) -> None:
        """A state the FE model could have reached (fmu_state: the bounds and why)."""
        m = self.model
        # the kernels index the dropper law by segment without bounds checks
        n_seg = _bounds(m)[4]
        seg = state["seg"]
        if seg.size and (seg.min() < -1 or seg.max() >= n_seg):
            raise ValueError(f"the state's dropper segments span {int(seg.min())}..{int(seg.max())}; the dropper law "
                             f"has segments -1 (slack)..{n_seg - 1}")
        if state["unconverged_steps"] < 0:
            raise ValueError(f"the state's unconverged_steps = {state['unconverged_steps']} is negative")
        r, h = self.restoring, m.params.step
        steps = fmu_state.check_clock(state["time"], r.elapsed, h)
        fmu_state.within("unconverged_steps", state["unconverged_steps"], 0, steps,
                         f"at most one per internal step taken ({steps})")
        fmu_state.check_travel(state["x_train"], self._x_start, state["time"])
        fmu_state.check_catenary_inputs(state["speed"], state["forces"], _bounds(m)[3])
        if "forces2" in state:
            fmu_state.check_catenary_inputs(state["speed"], state["forces2"], _bounds(m)[3])
        values = r.values
        self._check_range(state, values, "the state's ")
        if values["n_slack"] != int(np.count_nonzero(seg < 0)):
            raise ValueError(f"the state's output n_slack = {values['n_slack']} differs from its "
                             f"{int(np.count_nonzero(seg < 0))} slack dropper segments")
