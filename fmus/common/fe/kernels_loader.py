"""The FE kernels (fmus/common/fe/kernels.py), loaded once per process through
fmus/common/numba_cache.py, so numba's on-disk cache survives a fresh FMU unpacking."""

from __future__ import annotations

from ..numba_cache import KernelsFile


kernels = KernelsFile(__file__)
