"""What a run records: one row per recorded communication step, read from the FMUs' ports.

Columns (orchestrator.analysis.schema): `time`, `x_train`, then per FMU in the plan's order every input
and output of type Real, Integer or Boolean (Real first), except the indexed ports past the active
ones; `only` keeps a subset (a study's statistics columns). The stepping loop
(orchestrator.cosim.stepper) reads them after the step, one FMI get per FMU and type, and refuses a row
with a NaN or infinite value (coupling.NonFinite) before it is written. An input the loop sets is
recorded as it was set (an FMU returns an input as set; behind a port map it is read back), one it
never sets (the speed) is read with the row at t = 0.
"""

from __future__ import annotations

from ..analysis import schema

KINDS = ("Real", "Integer", "Boolean")


def recorded_ports(instance, n_contacts: int, n_strips: int) -> list[str]:
    # by the master's names: our port names for an FMU behind a port map (orchestrator.cosim.portmap)
    return [n for n, v in instance.vars.items() if v.causality in ("input", "output") and v.type in KINDS
            and schema.is_active(n, n_contacts, n_strips)]


class Recorder:
    """The recorded columns and units, and the reads that give them: `reads` is a list of
    (instance, port names, kind), in column order after `time` and `x_train` (the catenary's
    x_train, read as its first read)."""

    def __init__(self, instances: list, n_contacts: int, n_strips: dict, only=None):
        keep = None if only is None else set(only)
        cat = instances[0]
        self.reads = [(cat, ["x_train"], "Real")]
        self.columns, self.units = [schema.TIME, schema.X_TRAIN], ["s", "m"]
        for inst in instances:
            names = recorded_ports(inst, n_contacts, n_strips.get(inst.role, 0))
            for kind in KINDS:
                sel = [n for n in names if inst.vars[n].type == kind
                       and (keep is None or schema.column(inst.role, n) in keep)]
                if sel:
                    self.reads.append((inst, sel, kind))
                    self.columns += [schema.column(inst.role, n) for n in sel]
                    self.units += [inst.unit(n) for n in sel]
