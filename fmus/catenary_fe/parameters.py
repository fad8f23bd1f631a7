"""Size limits of the FE reference catenary (paper section 3.1), checked before anything is allocated.

The discretisation (`FEParameters`: element length, step, Newmark constants, terminations, the
dropper law), its modelling assumptions and the named FE presets are the FE library's
(fmus/common/fe/parameters.py), shared with the moving window; they are imported here for the
FE model and its FMU.
"""

from __future__ import annotations

from ..common.fe.parameters import (MODEL_ASSUMPTIONS, PRESETS, TERMINATIONS, FEParameterError,  # noqa: F401
                                    FEParameters, preset)
from ..common.line import Line


# The largest FE model an instantiation may ask for, checked before anything is allocated: about
# ten times the default C270 mesh (18,240 dofs: 20 spans of 57 m, 0.25 m elements), and the dense
# dropper influence matrices (droppers x dofs, three copies while they are built) within 4 GB.
MAX_DOFS = 200_000
MAX_MEMORY = 4.0e9  # bytes


def size_estimate(line: Line, params: FEParameters) -> tuple[int, float]:
    """(dofs, bytes) an FE model of `line` with `params` will need: 2 dofs per node of each of
    the two wires, nodes every `element_length` plus one at every support and dropper (an upper
    bound of the snapped mesh), and 3 x 8 bytes x droppers x dofs for the dropper operators."""
    n_points = line.n_spans * (len(line.dropper_positions) + 1) + 1
    dofs = 4 * (int(line.length / params.element_length) + n_points + 1)
    droppers = line.n_spans * len(line.dropper_positions)
    return dofs, 24.0 * droppers * dofs


def check_size(line: Line, params: FEParameters) -> None:
    """FEParameterError naming n_spans and element_length when the model would exceed MAX_DOFS
    or MAX_MEMORY (see size_estimate)."""
    dofs, memory = size_estimate(line, params)
    what = (f"n_spans = {line.n_spans} spans of {line.span_length:g} m with element_length = "
            f"{params.element_length:g} m")
    if dofs > MAX_DOFS:
        raise FEParameterError(f"{what} make about {dofs:,} dofs; at most {MAX_DOFS:,} (about ten times the default "
                               f"C270 mesh): use fewer spans or longer elements")
    if memory > MAX_MEMORY:
        raise FEParameterError(f"{what} need about {memory / 1e9:.1f} GB for the dropper operators "
                               f"({line.n_spans * len(line.dropper_positions)} droppers x {dofs:,} dofs); at most "
                               f"{MAX_MEMORY / 1e9:g} GB: use fewer spans")
