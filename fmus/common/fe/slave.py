"""What the FMU slaves of the FE catenaries (catenary_fe, catenary_fe_window) share.

`FESlave` is a mixin for a `PortSlave` subclass that keeps an FE catenary model (FECatenary or
FEWindowCatenary: `advance`, `outputs`, `unconverged_steps`, `params`, `system.dropper_law`) in
`self.model`: it applies the importer's line and FE settings to a preset's, writes the outputs,
takes a communication step, reports steps whose slack-dropper active set did not settle as
warnings, loads the stepping kernels in initialisation and checks a restored model state's dropper
segments and counters.
"""

from __future__ import annotations

import copy
from dataclasses import replace

from ..line import Line, LineError
from ..ports import LINE_OVERRIDES, MAX_CONTACTS, contact
from .parameters import FEParameters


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

    def contact_offsets(self) -> list[float]:
        """The active contact points' offsets (none when n_contacts is out of range: the model refuses it)."""
        n = self.values["n_contacts"]
        return [self.values[contact(k, "offset")] for k in range(1, n + 1)] if 1 <= n <= MAX_CONTACTS else []

    def _outputs(self) -> None:
        self.values.update(self.model.outputs())

    def _forces(self) -> list[float]:
        return [self.values[contact(k, "force")] for k in range(1, self.model.n_contacts + 1)]

    def warm_up(self) -> None:
        """Load the stepping kernels now, not in the first doStep: a throwaway copy of the model takes one step."""
        m = self.model
        keep = {id(k): k for k in (getattr(m, a) for a in self.KERNELS)}
        copy.deepcopy(m, keep).advance(m.params.step, self.values["speed"], self._forces())

    def step(self, t: float, dt: float, n_sub: int) -> None:
        m = self.model
        m.advance(n_sub * m.params.step, self.values["speed"], self._forces())
        self._outputs()
        if m.unconverged_steps > self._unconverged_reported:
            # accepted (the last iterate is used) but worth knowing: reported again each time the count doubles
            self._unconverged_reported = max(2 * self._unconverged_reported, m.unconverged_steps)
            self.log_warning(f"{self.model_identifier}: the slack-dropper active set did not settle within "
                             f"{m.params.max_slack_iterations} iterations in {m.unconverged_steps} step(s) so far "
                             f"(t = {t + dt:.4f} s); the last iterate was used")

    def check_model_state(self, state) -> None:
        # the kernels index the dropper law by segment without bounds checks
        n_seg = self.model.system.dropper_law.eb.size
        seg = state["seg"]
        if seg.size and (seg.min() < -1 or seg.max() >= n_seg):
            raise ValueError(f"the state's dropper segments span {int(seg.min())}..{int(seg.max())}; the dropper law "
                             f"has segments -1 (slack)..{n_seg - 1}")
        if state["unconverged_steps"] < 0:
            raise ValueError(f"the state's unconverged_steps = {state['unconverged_steps']} is negative")
