"""The recorder: one row per recorded communication step, read from the FMUs' ports.

Columns (orchestrator.schema): `time`, `x_train`, then per FMU in the plan's order every input
and output of type Real, Integer or Boolean (Real first), except the indexed ports past the active
ones. A row with a NaN or infinite value is refused (coupling.NonFinite) before it is written.
"""

from __future__ import annotations

import time

import numpy as np

from . import schema
from .coupling import NonFinite

KINDS = ("Real", "Integer", "Boolean")


def recorded_ports(instance, n_contacts: int, n_strips: int) -> list[str]:
    # by the master's names: our port names for an FMU behind a port map (orchestrator.portmap)
    return [n for n, v in instance.vars.items() if v.causality in ("input", "output") and v.type in KINDS
            and schema.is_active(n, n_contacts, n_strips)]


class Recorder:
    """Reads every recorded port into one row and hands it to `sink.append(row)` (or keeps none)."""

    def __init__(self, instances: list, n_contacts: int, n_strips: dict, sink=None):
        cat = instances[0]
        self._x_train = cat.block(["x_train"], timed=False)
        self.blocks, self.columns, self.units = [], [schema.TIME, schema.X_TRAIN], ["s", "m"]
        for inst in instances:
            names = recorded_ports(inst, n_contacts, n_strips.get(inst.role, 0))
            for kind in KINDS:
                sel = [n for n in names if inst.vars[n].type == kind]
                if sel:
                    self.blocks.append(inst.block(sel, kind, timed=False))
                    self.columns += [schema.column(inst.role, n) for n in sel]
                    self.units += [inst.unit(n) for n in sel]
        self.row = np.empty(len(self.columns))
        self.sink = sink
        self.elapsed_s = 0.0  # wall time reading, checking and writing

    def record(self, t: float) -> None:
        if self.sink is None:
            return
        t0 = time.perf_counter()
        row = self.row
        row[0] = t
        row[1] = self._x_train.get()[0]
        i = 2
        for b in self.blocks:
            row[i:i + b.n] = b.get()
            i += b.n
        if not np.all(np.isfinite(row)):
            raise NonFinite([self.columns[j] for j in np.flatnonzero(~np.isfinite(row))])
        self.sink.append(row)
        self.elapsed_s += time.perf_counter() - t0
