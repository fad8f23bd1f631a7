"""The FE library's mesh: one set of nodes shared by both wires, at every support and dropper (and
any extra point, e.g. a stitch clamp), each interval between them split into equal elements no
longer than the element length."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..line import Line


@dataclass(frozen=True)
class Mesh:
    x: np.ndarray  # node positions (m)
    support_nodes: np.ndarray  # node index of each support (n_spans + 1)
    dropper_nodes: np.ndarray  # node index of each dropper, in line.dropper_x() order

    @property
    def n_nodes(self) -> int:
        return self.x.size


def build_mesh(line: Line, element_length: float) -> Mesh:
    """Nodes at every support and dropper; each interval between them split into equal elements
    no longer than element_length."""
    return mesh_on(line.support_positions(), line.dropper_x(), element_length)


def mesh_on(supports: np.ndarray, droppers: np.ndarray, element_length: float, extra=()) -> Mesh:
    """The mesh of build_mesh through any supports and droppers (and `extra` nodes, e.g. clamps)."""
    key = np.unique(np.concatenate([supports, droppers, np.asarray(extra, dtype=float)]))
    pieces = [key[:1]]
    for a, b in zip(key[:-1], key[1:]):
        n = max(1, int(np.ceil((b - a) / element_length - 1e-9)))
        pieces.append(a + (b - a) * np.arange(1, n + 1) / n)
    x = np.concatenate(pieces)

    def nodes_at(xs):
        idx = np.searchsorted(x, xs - 1e-9)
        assert np.allclose(x[idx], xs, atol=1e-9)
        return idx

    return Mesh(x=x, support_nodes=nodes_at(supports), dropper_nodes=nodes_at(droppers))
