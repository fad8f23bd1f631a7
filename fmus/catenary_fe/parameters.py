"""Parameters of the FE reference catenary (paper section 3.1): the FE library's, for the FE model and its FMU.

The discretisation (`FEParameters`: element length, step, Newmark constants, terminations, the
dropper law), its modelling assumptions, the named FE presets and the size limits checked before
anything is allocated are the FE library's (fmus/common/fe/parameters.py), shared with the moving
window.
"""

from __future__ import annotations

from ..common.fe.parameters import (MAX_DOFS, MAX_MEMORY, MODEL_ASSUMPTIONS, PRESETS, TERMINATIONS,  # noqa: F401
                                    FEParameterError, FEParameters, about, check_dofs, check_size, mesh_dofs,
                                    mesh_what, preset, size_estimate)
