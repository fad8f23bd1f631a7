"""Parameters of the FE moving-window catenary and its named presets.

The physical line is a `fmus.common.line.Line` and the discretisation (element length, step,
Newmark constants, dropper law) an `fmus.common.fe.parameters.FEParameters`, both shared with
the full FE model; this module owns only what the window adds: how many whole spans it holds,
how many of them lie ahead of the pantograph, and what its ends are where they are not the
section's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from ..common.fe.parameters import (MAX_MEMORY, FEParameterError, FEParameters, about, check_dofs, mesh_dofs,
                                    mesh_what, preset as fe_preset)
from ..common.line import Line

MIN_SPANS, MAX_SPANS = 3, 7
WINDOW_ENDS = ("absorbing", "pinned")
# m, the window's largest beam element unless set: the cheapest discretisation whose every band (std, 0-2,
# 7-18, 0-20 Hz), and the full FE's at that element length, stay within 0.5 % of the full FE at its 0.25 m
# on the paper run (benchmarks/bench_fe_window.py --convergence; README.md of this folder)
ELEMENT_LENGTH = 0.5
# whole spans of window every trailing contact point keeps behind itself in the chosen window (the sweep:
# 1.5 spans and more keep a pantograph's statistics within 1 % of the full FE; 0.5 span costs 7 % in 0-2 Hz);
# contact points spread wider get a window grown behind (`holding`)
TRAILING_MARGIN_SPANS = 1.5


class WindowParameterError(ValueError):
    """A window parameter that breaks a rule; the message names the parameter, value and rule."""


@dataclass(frozen=True)
class WindowParameters:
    """Window settings (whole spans; the discretisation is the FE model's).

    window_spans: spans in the window, 3..7. Default 7 with 3 ahead (3 behind): the sweep's recommendation
        (benchmarks/bench_fe_window.py --sweep; README.md of this folder).
    spans_ahead: whole spans of the window ahead of the span holding the leading contact point,
        0..window_spans - 1; the spans behind it are window_spans - 1 - spans_ahead.
    window_ends: what a window end is where it is not a section end. "absorbing": a dashpot on
        each wire's deflection with its wave impedance sqrt(T rho A) (times absorber_scale), the
        semi-infinite string beyond the end; "pinned": both wires held at their static height
        (the end of a finite window, as a comparison).
    absorber_scale: factor on the matched dashpots (1: the string's impedance).
    spans_trailing: whole spans added behind for contact points spread wider than the window holds
        (`holding`); window_spans counts them, window_spans - spans_trailing is the chosen 3..7.
    """

    window_spans: int = 7
    spans_ahead: int = 3
    window_ends: str = "absorbing"
    absorber_scale: float = 1.0
    spans_trailing: int = 0
    sources: dict = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        self.validate()

    @property
    def spans_behind(self) -> int:
        return self.window_spans - 1 - self.spans_ahead

    @property
    def chosen_spans(self) -> int:
        """The spans chosen for one contact point, without those added for a trailing one."""
        return self.window_spans - self.spans_trailing

    def validate(self) -> None:
        e = self.spans_trailing
        if isinstance(e, bool) or int(e) != e or e < 0:
            raise WindowParameterError(f"window parameter spans_trailing = {e!r} must be a whole number >= 0")
        object.__setattr__(self, "spans_trailing", int(e))
        n = self.window_spans
        if isinstance(n, bool) or int(n) != n or not MIN_SPANS <= n - e <= MAX_SPANS:
            raise WindowParameterError(f"window parameter window_spans = {n!r} must be a whole number in "
                                       f"{MIN_SPANS}..{MAX_SPANS}" + (f" plus spans_trailing = {e}" if e else ""))
        a = self.spans_ahead
        if isinstance(a, bool) or int(a) != a or not 0 <= a <= n - 1:
            raise WindowParameterError(f"window parameter spans_ahead = {a!r} must be a whole number in 0..{n - 1} "
                                       f"(window_spans - 1 = {n - 1}: the leading contact point's span is in the window)")
        object.__setattr__(self, "window_spans", int(n))
        object.__setattr__(self, "spans_ahead", int(a))
        if self.window_ends not in WINDOW_ENDS:
            raise WindowParameterError(f"window parameter window_ends = {self.window_ends!r} must be one of {WINDOW_ENDS}")
        s = self.absorber_scale
        if not (isinstance(s, (int, float)) and math.isfinite(s) and s > 0):
            raise WindowParameterError(f"window parameter absorber_scale = {s!r} must be a finite positive number")


def holding(window: WindowParameters, spread: float, span: float, n_spans: int) -> WindowParameters:
    """The window that holds contact points `spread` m apart (first to last) on a section of n_spans spans of
    `span` m. Within the room (spans_behind - TRAILING_MARGIN_SPANS) spans the chosen window holds them (the
    strips of a pantograph, close pantographs). Wider, the window grows behind by ceil(spread / span) spans,
    so the trailing point keeps at least the leading one's spans_behind behind itself and every wave between
    them, travelling back at c + V or forward at c - V, stays inside; at most up to the whole section (the
    full FE). The spans added are spans_trailing."""
    base = replace(window, window_spans=window.chosen_spans, spans_trailing=0)
    if spread <= max((base.spans_behind - TRAILING_MARGIN_SPANS) * span, 0.0):
        return base
    e = int(math.ceil(spread / span - 1e-9))
    e = max(min(e, n_spans - base.window_spans), 0)
    return replace(base, window_spans=base.window_spans + e, spans_trailing=e)


def check_size(line: Line, fe: FEParameters, window: WindowParameters) -> None:
    """FEParameterError, before anything is allocated, when the window model would exceed the full FE
    model's limits (fmus.common.fe.parameters.MAX_DOFS, MAX_MEMORY): the window meshes the whole section
    for its static design (sparse: the section's dofs are bounded), and its dense dropper operators
    take 3 x 8 bytes x droppers x dofs of the window."""
    check_dofs(mesh_what(line, fe.element_length) + " (the section the window's static design is solved on)",
               mesh_dofs(line, fe.element_length))
    n = min(window.window_spans, line.n_spans)
    win = line.with_overrides(n_spans=n)
    dofs, droppers = mesh_dofs(win, fe.element_length), n * len(line.dropper_positions)
    memory = 24.0 * droppers * dofs
    if memory > MAX_MEMORY:
        grown = (f" ({window.chosen_spans} chosen + spans_trailing = {window.spans_trailing} for the contact points' "
                 "spread)") if window.spans_trailing else ""
        raise FEParameterError(f"a window of window_spans = {n} spans{grown} of {line.span_length:g} m with element_length = "
                               f"{fe.element_length:g} m needs about {memory / 1e9:.1f} GB for its dropper operators "
                               f"({droppers} droppers x {about(dofs)} dofs); at most {MAX_MEMORY / 1e9:g} GB: use fewer "
                               "window spans, longer elements, closer contact points or the full FE")


WINDOW_ASSUMPTIONS = {
    "window": "the FE discretisation of the FE library fmus/common/fe (same elements, droppers, clamps, arms, static design, "
              "Newmark) on whole spans around the pantograph; the line repeats span by span, so the window's "
              "matrices are those of any interior stretch of the section and are factorised once",
    "shift": "when the leading contact point crosses a support, the state moves back by one span's nodes and the "
             "entering span is at rest in its static design (a copy)",
    "window ends": "dashpots sqrt(T rho A) on both wires' deflections (the semi-infinite string), at the supports "
                   "that end the window; a section end inside the window is the section's own (pinned)",
    "lost by construction": "waves that leave the window do not come back: what the full section would reflect "
                            "at a section end the window has left behind, or scatter back from beyond its ends",
}


def default_fe(fe: FEParameters | None = None) -> FEParameters:
    """The FE settings of a window: `fe` (the FE defaults if None) with the window's ELEMENT_LENGTH."""
    fe = FEParameters() if fe is None else fe
    sources = dict(fe.sources)
    sources["element_length"] = (f"{ELEMENT_LENGTH:g} m (the window's default: within 0.25 % of the full FE at 0.25 m "
                                 "in every band of the paper run, benchmarks/bench_fe_window.py --convergence)")
    return replace(fe, element_length=ELEMENT_LENGTH, sources=sources)


def preset(name: str) -> tuple[Line, FEParameters, WindowParameters]:
    """(line, FE parameters, window parameters) of a named preset: the FE preset's line and
    settings with the window's element length (ELEMENT_LENGTH) and the default window."""
    line, fe = fe_preset(name)
    return line, default_fe(fe), WindowParameters(sources=dict(WINDOW_ASSUMPTIONS))
