"""The FE library's dropper law: tension against elongation from the unstretched length,
piecewise linear with slack (bilinear by default, or FEParameters.dropper_curve), and its
inverse, segments and tangents; the kernels step the same law (kernels.segment, law_coefficients)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..line import Line
from .parameters import FEParameters


@dataclass(frozen=True)
class DropperLaw:
    """Piecewise-linear tension of each dropper against its elongation e from the unstretched length:
    F_j = 0 for e <= 0 (slack), F_j = scale_j (Fb[s] + ks[s] (e - eb[s])) on segment s (eb[0] = 0,
    Fb[0] = 0; the last segment extends beyond the table). Bilinear (no tabulated curve): one segment
    of unit slope scaled by each dropper's stiffness line.dropper_k(); a tabulated curve is the same
    for every dropper (scale 1)."""

    eb: np.ndarray  # m, elongation at the start of each segment
    Fb: np.ndarray  # N, force there (per unit scale)
    ks: np.ndarray  # N/m, slope of each segment (per unit scale)
    scale: np.ndarray  # (n_droppers,) factor of each dropper

    @classmethod
    def of(cls, line: Line, params: FEParameters) -> "DropperLaw":
        nd = line.n_droppers * line.n_spans
        if params.dropper_curve is None:
            return cls(np.zeros(1), np.zeros(1), np.ones(1), np.tile(line.dropper_k(), line.n_spans))
        pts = np.asarray(params.dropper_curve, dtype=float)
        e, F = pts[:, 0], pts[:, 1]
        return cls(e[:-1].copy(), F[:-1].copy(), np.diff(F) / np.diff(e), np.ones(nd))

    def segment(self, e: np.ndarray) -> np.ndarray:
        e = np.asarray(e, dtype=float)
        return np.where(e <= 0, -1, np.searchsorted(self.eb, e, side="right") - 1)

    def force(self, e: np.ndarray) -> np.ndarray:
        s = self.segment(e)
        k = np.maximum(s, 0)
        return np.where(s < 0, 0.0, self.scale * (self.Fb[k] + self.ks[k] * (np.asarray(e, dtype=float) - self.eb[k])))

    def elongation(self, T: np.ndarray) -> np.ndarray:
        """Elongation carrying tension T > 0 of each dropper (the law is strictly increasing)."""
        T = np.asarray(T, dtype=float) / self.scale
        s = np.searchsorted(self.Fb, T, side="left") - 1  # segment with Fb[s] < T
        s = np.clip(s, 0, self.ks.size - 1)
        return self.eb[s] + (T - self.Fb[s]) / self.ks[s]

    def tangent(self, seg: np.ndarray) -> np.ndarray:
        """Tangent stiffness (N/m) of each dropper on its segment seg (>= 0)."""
        return self.scale * self.ks[seg]
