"""The FE discretisation shared by the FE catenaries (fmus/catenary_fe, fmus/catenary_fe_window):
element length, time step, Newmark constants, terminations, the dropper law and the dropper
solver's iteration cap (`FEParameters`), the modelling assumptions every FE preset lists, and the
named presets that pair a line preset with these settings.

The physical line (wires, spans, droppers, supports, damping) is a `fmus.common.line.Line`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

import numpy as np

from ..line import Line, LineError, load as load_line, preset as line_preset


class FEParameterError(ValueError):
    """An FE parameter that breaks a rule; the message names the parameter, value and rule."""


TERMINATIONS = ("pinned",)


@dataclass(frozen=True)
class FEParameters:
    """Discretisation and integration settings of the FE catenary (SI units).

    element_length: m, largest Hermite beam element; nodes are snapped to every dropper and support,
        so each interval between them is split into equal elements no longer than this.
        Default 0.25 m (Zhang et al., cited in paper section 4, use 0.25 m for the contact wire).
    step: s, fixed integration step; default 0.5 ms (paper section 2, the HIL rig's 2 kHz).
    newmark_beta, newmark_gamma: Newmark constants; default 1/4, 1/2 (average acceleration:
        unconditionally stable, no numerical damping; gamma > 1/2 adds numerical damping).
    termination: wire ends at the first and last support of the tension section. "pinned": zero
        vertical displacement, free rotation (a tension-anchored wire end is fixed vertically).
    max_slack_iterations: cap of the per-step active-set iterations on slack droppers.
    dropper_curve: optional tabulated dropper law, ((elongation m, tension N), ...) from the unstretched
        length: starts at (0, 0), strictly increasing in both, linear between the points and beyond the
        last one, no force in compression. None (default): the bilinear law of line.dropper_stiffness.
    """

    element_length: float = 0.25
    step: float = 0.5e-3
    newmark_beta: float = 0.25
    newmark_gamma: float = 0.5
    termination: str = "pinned"
    max_slack_iterations: int = 50
    dropper_curve: tuple | None = None
    sources: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        for name in ("element_length", "step"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value) and value > 0):
                raise FEParameterError(f"FE parameter {name} = {value!r} must be a finite positive number")
        if self.step > 0.01:
            raise FEParameterError(f"FE parameter step = {self.step!r} s must be at most 0.01 s: a coarser step "
                                   "cannot resolve the dropper-passing frequencies (up to 20 Hz, EN 50317)")
        g, b = self.newmark_gamma, self.newmark_beta
        if not (np.isfinite(g) and g >= 0.5):
            raise FEParameterError(f"FE parameter newmark_gamma = {g!r} must be >= 0.5 (otherwise Newmark "
                                   "amplifies every mode: negative numerical damping)")
        if not (np.isfinite(b) and b >= 0.25 * (g + 0.5) ** 2 - 1e-12):
            raise FEParameterError(f"FE parameter newmark_beta = {b!r} must be >= (gamma + 1/2)^2 / 4 = "
                                   f"{0.25 * (g + 0.5) ** 2:.6g} for unconditional stability")
        if self.termination not in TERMINATIONS:
            raise FEParameterError(f"FE parameter termination = {self.termination!r} must be one of {TERMINATIONS}")
        if self.dropper_curve is not None:
            try:
                pts = np.asarray(self.dropper_curve, dtype=float)
            except (TypeError, ValueError):
                pts = np.zeros((0, 0))
            if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
                raise FEParameterError(f"FE parameter dropper_curve = {self.dropper_curve!r} must be at least two "
                                       "finite (elongation m, tension N) points")
            if pts[0, 0] != 0 or pts[0, 1] != 0:
                raise FEParameterError(f"FE parameter dropper_curve starts at {tuple(pts[0])}; it must start at (0, 0): "
                                       "no force at the unstretched length")
            if np.any(np.diff(pts[:, 0]) <= 0) or np.any(np.diff(pts[:, 1]) <= 0):
                raise FEParameterError(f"FE parameter dropper_curve = {tuple(map(tuple, pts))} must be strictly "
                                       "increasing in elongation and in tension (a dropper that stretches carries more)")
            object.__setattr__(self, "dropper_curve", tuple(map(tuple, pts.tolist())))
        if int(self.max_slack_iterations) != self.max_slack_iterations or self.max_slack_iterations < 1:
            raise FEParameterError(f"FE parameter max_slack_iterations = {self.max_slack_iterations!r} "
                                   "must be a whole number >= 1")


# Assumptions of the FE discretisation common to every preset (stated once, listed in each preset).
MODEL_ASSUMPTIONS = {
    "wires": "Euler-Bernoulli beams under constant tension (paper section 3.1), vertical plane only, Hermite cubic "
             "elements, consistent mass; both wires share the mesh (nodes at every support and dropper)",
    "droppers": "massless bilinear springs: line.dropper_stiffness in tension, none in compression (slack) "
                "(FEParameters.dropper_curve takes a tabulated law instead; none is given for these lines); "
                "their unstretched lengths are computed so that the contact wire sits at line.design_height at every "
                "dropper under gravity (static design, assembly.design_statics)",
    "clamps": "dropper clamp masses lumped at the wire nodes of the dropper (contact and messenger clamp)",
    "steady arms": "at every interior support: lumped mass line.steady_arm_mass on the contact wire, vertical spring "
                   "line.steady_arm_stiffness and damper to ground, with the static preload that holds the wire at "
                   "its design (nominal) height at the support",
    "messenger supports": "at every interior support: spring line.messenger_support_stiffness, damper and lumped "
                          "mass on the messenger, preloaded so that the messenger sits at line.encumbrance above the "
                          "nominal contact wire height",
    "terminations": "both wires pinned (zero vertical displacement) at the first and last support of the section",
    "damping": "Rayleigh: C = damping_alpha * M (all masses) + damping_beta * K_wires (tension and bending "
               "stiffness of the wires; droppers and supports carry no proportional damping, so a slack dropper "
               "has neither stiffness nor damping) + the discrete support dampers",
    "linearisation": "dynamics linearised about the static design configuration (paper section 3.1); the only "
                     "nonlinearity kept is dropper slackening",
}


def _preset_en50318() -> tuple[Line, FEParameters]:
    line = line_preset("en50318")
    return line, FEParameters(sources={
        **MODEL_ASSUMPTIONS,
        "line": "fmus.common.line.en50318 (EN 50318:2002 reference catenary as reported by independent codes; the "
                "standard's text was not at hand): no presag, contact wire level at its design height at every "
                "dropper and steady arm",
        "element_length": "0.25 m (assumed; mesh convergence shown in tests/test_fe_convergence.py)",
    })


def _preset_c270() -> tuple[Line, FEParameters]:
    line = line_preset("c270")
    return line, FEParameters(sources={
        **MODEL_ASSUMPTIONS,
        "line": "fmus.common.line.c270 (modified C270 of the reference paper, Table 1; 20-span section, long "
                "enough for the paper's 300 km/h runs over four analysis spans)",
        "element_length": "0.25 m (Zhang et al., cited in paper section 4)",
    })


PRESETS = {"en50318": _preset_en50318, "c270": _preset_c270}


def preset(name) -> tuple[Line, FEParameters]:
    """(line, FE parameters) of a named FE preset; any other line (a Line, a line file or its TOML
    text, fmus.common.line.load) with the default FE settings."""
    if isinstance(name, str) and name in PRESETS:
        return PRESETS[name]()
    try:
        line = load_line(name)
    except LineError as e:
        raise FEParameterError(f"FE catenary line: {e}; the FE presets are {', '.join(sorted(PRESETS))}") from None
    return line, FEParameters(sources={**MODEL_ASSUMPTIONS, "line": f"line {line.name!r} (a line file)",
                                       "element_length": "0.25 m (the default)"})


# The largest FE model an instantiation may ask for, checked before anything is allocated: about
# ten times the default C270 mesh (18,240 dofs: 20 spans of 57 m, 0.25 m elements), and the dense
# dropper influence matrices (droppers x dofs, three copies while they are built) within 4 GB.
MAX_DOFS = 200_000
MAX_MEMORY = 4.0e9  # bytes


def mesh_dofs(line: Line, element_length: float) -> float:
    """Dofs of the FE mesh of `line` (an upper bound of the snapped mesh): 2 dofs per node of each of
    the two wires, nodes every `element_length` plus one at every support and dropper. A float, so
    that an absurd element length gives a large number (inf beyond the floats), never an overflow."""
    n_points = line.n_spans * (len(line.dropper_positions) + 1) + 1
    per_length = line.length / element_length
    return 4.0 * ((math.floor(per_length) if math.isfinite(per_length) else math.inf) + n_points + 1)


def size_estimate(line: Line, params: FEParameters) -> tuple[float, float]:
    """(dofs, bytes) an FE model of `line` with `params` will need: the mesh's dofs (mesh_dofs) and
    3 x 8 bytes x droppers x dofs for the dropper operators."""
    dofs = mesh_dofs(line, params.element_length)
    droppers = line.n_spans * len(line.dropper_positions)
    return dofs, 24.0 * droppers * dofs


def about(n: float) -> str:
    """An estimated count as an engineer reads it: about 18,240 up to a billion, about 1.1e+13 beyond."""
    if not math.isfinite(n):
        return f"more than {sys.float_info.max:.1e}"
    return f"about {int(n):,}" if n < 1e9 else f"about {n:.2g}"


def check_dofs(what: str, dofs: float) -> None:
    """FEParameterError when `dofs` exceeds MAX_DOFS; `what` names the spans and element length."""
    if dofs > MAX_DOFS:
        raise FEParameterError(f"{what} make {about(dofs)} dofs; at most {MAX_DOFS:,} (about ten times the "
                               f"default C270 mesh): use fewer spans or longer elements")


def mesh_what(line: Line, element_length: float) -> str:
    """The words naming a mesh in a size error: spans, span length and element length."""
    return f"n_spans = {line.n_spans} spans of {line.span_length:g} m with element_length = {element_length:g} m"


def check_size(line: Line, params: FEParameters) -> None:
    """FEParameterError naming n_spans and element_length when the model would exceed MAX_DOFS
    or MAX_MEMORY (see size_estimate)."""
    dofs, memory = size_estimate(line, params)
    what = mesh_what(line, params.element_length)
    check_dofs(what, dofs)
    if memory > MAX_MEMORY:
        raise FEParameterError(f"{what} need about {memory / 1e9:.1f} GB for the dropper operators "
                               f"({line.n_spans * len(line.dropper_positions)} droppers x {about(dofs)} dofs); at most "
                               f"{MAX_MEMORY / 1e9:g} GB: use fewer spans")
