"""Port maps: an FMU of another tool behind our port names and SI units (FMI 2.0 or 3.0).

A `[[pantograph]]` or `[catenary]` entry with `fmu = PATH` may carry a `ports` sub-table from our
port name (fmus/common/ports.py) to their variable, either its name or an inline table:

    [pantograph.ports]
    "strip[1].force" = "F_contact"                                  # kN in their model description
    "strip[1].z_wire" = { name = "wire_height", offset = -5.3 }     # their height above the rail, mm
    "strip[1].vz_wire" = { name = "wire_velocity_down", sign = -1 } # downward positive

Conversion of a Real (their unit's BaseUnit gives factor and unit_offset; `sign` and `offset`
come from the map, offset in our port's SI unit):

    ours = sign * (factor * theirs + unit_offset) + offset

so an output is converted after every get and an input before every set by the inverse. A port
of ours that the map leaves out is taken from their variable of the same name, when there is one.

`bind` checks an FMU's model description against our ports before it is loaded: every port the
run needs is mapped (or present under our name), their variable exists, and its causality,
variability, type and unit (the same SI dimension) fit ours. Each failure is one line naming our
port and the rule; `PortMapError` carries them all.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

from fmus.common import ports

KINDS = ("catenary", "pantograph")
_BASE = ports.BASE_UNITS
# FMI 3.0 types the master exchanges, as the FMI 2.0 type of our port
_FMI3_TYPES = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


class PortMapError(ValueError):
    """A port map or an FMU that does not fit our ports: one line per failure."""

    def __init__(self, lines: list[str]):
        super().__init__("\nerror: ".join(lines))
        self.lines = list(lines)


@dataclass(frozen=True)
class Entry:
    """Our port `port` is their variable `name`: ours = sign * (their SI value) + offset."""

    port: str
    name: str
    sign: float = 1.0
    offset: float = 0.0

    def to_toml(self):
        if self.sign == 1.0 and self.offset == 0.0:
            return self.name
        return {"name": self.name, "sign": self.sign, "offset": self.offset}


def our_ports(kind: str) -> dict[str, ports.Port]:
    """Our ports of an FMU kind, by name."""
    table = (ports.catenary_ports() + ports.static_force_ports() + ports.catenary_route_ports() if kind == "catenary"
             else ports.pantograph_ports() + ports.pantograph_wire2_ports())  # the second wire's too (optional)
    return ports.by_name(table)


def required(kind: str, n: int) -> list[str]:
    """The ports a run needs from a catenary with n contact points or a pantograph with n strips:
    the coupling's and the recorded ones the statistics read."""
    if kind == "catenary":
        return ["x_train", "uplift_support"] + [ports.contact(k, f) for k in range(1, n + 1)
                                               for f in ("force", "x", "z", "vz")]
    return [ports.strip(s, f) for s in range(1, n + 1) for f in ("force", "z_wire", "vz_wire")]


def parse(table, kind: str, where: str) -> dict[str, Entry]:
    """The entries of a `ports` sub-table; PortMapError with one line per bad entry."""
    if not isinstance(table, dict):
        raise PortMapError([f"{where} = {table!r} must be a table: our port name = their variable"])
    known = our_ports(kind)
    out, errors = {}, []
    for port, value in table.items():
        key = f"{where} {port!r}"
        if port not in known:
            near = difflib.get_close_matches(port, list(known), n=3)
            errors.append(f"{key}: not a port of our {kind} (fmus/common/ports.py)"
                          + (f"; did you mean {', '.join(near)}?" if near else ""))
            continue
        if isinstance(value, str):
            value = {"name": value}
        if not isinstance(value, dict):
            errors.append(f"{key} = {value!r} must be their variable's name or a table "
                          "{ name = ..., sign = 1 or -1, offset = ... }")
            continue
        extra = set(value) - {"name", "sign", "offset"}
        name, sign, offset = value.get("name"), value.get("sign", 1.0), value.get("offset", 0.0)
        if extra:
            errors.append(f"{key}: unknown key(s) {sorted(extra)}; known: name, sign, offset")
        elif not isinstance(name, str) or not name:
            errors.append(f"{key}: name = {name!r} must be their variable's name (a non-empty string)")
        elif isinstance(sign, bool) or sign not in (1, -1):
            errors.append(f"{key}: sign = {sign!r} must be 1 or -1 (-1 where their positive is our negative)")
        elif isinstance(offset, bool) or not isinstance(offset, (int, float)) or not math.isfinite(offset):
            errors.append(f"{key}: offset = {offset!r} must be a finite number in our port's SI unit "
                          f"({known[port].unit or 'dimensionless'})")
        else:
            out[port] = Entry(port, name, float(sign), float(offset))
    theirs = {}
    for e in out.values():
        if e.name in theirs:
            errors.append(f"{where} {e.port!r}: their variable {e.name!r} is mapped from {theirs[e.name]!r} already; "
                          "one variable serves one port")
        theirs.setdefault(e.name, e.port)
    if errors:
        raise PortMapError(errors)
    return out


@dataclass
class PortVar:
    """A variable of a bound FMU as the master sees it: our name, FMI 2.0 type and SI unit; `scale`
    and `shift` convert their value to ours (ours = scale * theirs + shift)."""

    name: str
    type: str
    causality: str
    variability: str
    valueReference: int
    start: object
    unit: str
    their_name: str
    their_type: str
    scale: float = 1.0
    shift: float = 0.0
    declaredType: object = None
    description: str = ""

    @property
    def converted(self) -> bool:
        return self.scale != 1.0 or self.shift != 0.0


@dataclass
class Binding:
    """An FMU bound to our ports: every variable by the name the master uses (ours where mapped)."""

    vars: dict[str, PortVar]
    mapped: dict[str, str] = field(default_factory=dict)  # our port -> their variable, where they differ
    notes: list[str] = field(default_factory=list)

    @property
    def converted(self) -> dict[str, PortVar]:
        return {n: v for n, v in self.vars.items() if v.converted}


def _type(md, v) -> str:
    """FMI 2.0 type of a variable (FMI 3.0's Float64 is Real, ...); '' for an FMI 3.0 type we do not exchange."""
    if md.fmiVersion.startswith("3"):
        return _FMI3_TYPES.get(v.type, "")
    return "Integer" if v.type == "Enumeration" else v.type


def _variability(md, v) -> str:
    if v.variability:
        return v.variability
    if v.causality == "parameter":
        return "fixed"
    return "continuous" if v.type in ("Real", "Float64", "Float32") else "discrete"


def unit_of(md, v) -> tuple[str, dict | None, float, float]:
    """(unit name, SI base exponents or None when unknown, factor, offset) of a variable; ('', {}, 1, 0)
    for one without a unit."""
    name = v.unit or (v.declaredType.unit if getattr(v, "declaredType", None) is not None else None) or ""
    if not name:
        return "", {}, 1.0, 0.0
    for u in md.unitDefinitions:
        if u.name == name and u.baseUnit is not None:
            b = u.baseUnit
            return name, {k: int(getattr(b, k)) for k in _BASE if getattr(b, k)}, float(b.factor), float(b.offset)
    try:  # a unit without a BaseUnit: an SI symbol as our ports write them is its own definition
        return name, _si(name), 1.0, 0.0
    except ValueError:
        return name, None, 1.0, 0.0


def _si(unit: str) -> dict[str, int]:
    return ports.base_unit(unit) if unit else {}


def _dimension(exps: dict) -> str:
    return ".".join(f"{k}{'' if e == 1 else e}" for k, e in sorted(exps.items())) or "1"


def bind(md, kind: str, entries: dict[str, Entry], n_active: int, where: str, fmu_name: str) -> Binding:
    """Bind the FMU of model description `md` (fmpy) to our ports of `kind` with the map `entries`;
    `n_active` contact points or strips are coupled. PortMapError naming each port and rule broken."""
    known = our_ports(kind)
    theirs = {v.name: v for v in md.modelVariables}
    names = {v.name: v.name for v in md.modelVariables}  # their name -> the master's name
    errors, notes, bound = [], [], {}
    wanted = {n: entries.get(n, Entry(n, n)) for n in known if n in entries or n in theirs}
    for port in required(kind, n_active):
        if port not in wanted:
            errors.append(f"{where} port {port!r}: not mapped: the run needs it and {fmu_name} has no variable of "
                          f"that name; add \"{port}\" = \"<their variable>\" to the ports table")
    for port, e in wanted.items():
        ours, v = known[port], theirs.get(e.name)
        key = f"{where} port {port!r} = {e.name!r}"
        if v is None:
            near = difflib.get_close_matches(e.name, list(theirs), n=3)
            errors.append(f"{key}: unknown variable: {fmu_name} has no variable {e.name!r}"
                          + (f"; did you mean {', '.join(near)}?" if near else ""))
            continue
        line = _rule(md, ours, v, e)
        if line and port not in entries and port not in required(kind, n_active):
            if _variability(md, v) == "constant":
                continue  # a constant of their build (a native FMU's line): kept by its name, checked as a parameter
            # a variable of theirs that happens to bear our name: left out, not an error
            notes.append(f"{where}: their {e.name} is not our port {port} ({line.split(':')[0]}); not coupled")
            names.pop(e.name, None)
            continue
        if line:
            errors.append(f"{key}: {line}")
            continue
        unit, exps, factor, offset = unit_of(md, v)
        scale, shift = 1.0, 0.0
        if ours.type == "Real":
            scale, shift = e.sign * factor, e.sign * offset + e.offset
            if not unit and ours.unit:
                notes.append(f"{where}: their {e.name} declares no unit; taken as {ours.unit} (our {port})")
        names.pop(e.name, None)
        bound[port] = PortVar(port, ours.type, v.causality, _variability(md, v), v.valueReference, v.start,
                              ours.unit, e.name, v.type, scale, shift, description=v.description or "")
    if errors:
        raise PortMapError(errors)
    # every variable by the master's name, in their order: ours where bound, theirs otherwise
    out = {}
    by_their = {pv.their_name: pv for pv in bound.values()}
    for v in md.modelVariables:
        if v.name in by_their:
            pv = by_their[v.name]
            out[pv.name] = pv
        elif v.name in names and v.name not in bound and _type(md, v):
            unit, *_ = unit_of(md, v)
            out[v.name] = PortVar(v.name, _type(md, v), v.causality, _variability(md, v), v.valueReference, v.start,
                                  unit, v.name, v.type, declaredType=None, description=v.description or "")
    mapped = {p: pv.their_name for p, pv in bound.items() if pv.their_name != p}
    return Binding(out, mapped, notes)


def _rule(md, ours: ports.Port, v, e: Entry) -> str:
    """The rule their variable `v` breaks as our port `ours`, or ''."""
    if v.causality != ours.causality:
        return (f"causality: our {ours.name} is an {ours.causality}, their {v.name} is "
                f"{'an' if str(v.causality)[0] in 'aeiou' else 'a'} {v.causality}; map a variable of causality "
                f"{ours.causality}")
    kind = _type(md, v)
    if kind != ours.type:
        shown = {"Real": "Float64"}.get(ours.type, ours.type) if md.fmiVersion.startswith("3") else ours.type
        return f"type: our {ours.name} is {shown}, their {v.name} is {v.type}"
    var = _variability(md, v)
    allowed = ("fixed", "tunable") if ours.causality == "parameter" else (
        ("continuous", "discrete") if ours.type == "Real" else ("discrete",))
    if var not in allowed:
        return (f"variability: their {v.name} is {var}; our {ours.causality} {ours.name} needs "
                f"{' or '.join(allowed)}")
    if ours.type != "Real":
        if e.sign != 1.0 or e.offset != 0.0:
            return f"sign and offset are for Real ports; {ours.name} is {ours.type}"
        return ""
    unit, exps, factor, _ = unit_of(md, v)
    if exps is None:
        return (f"unit: their {v.name} is in {unit!r}, which their model description does not define "
                "(UnitDefinitions, with its BaseUnit) and is not an SI symbol; the conversion cannot be known")
    if unit and exps != _si(ours.unit):
        return (f"unit: their {v.name} is in {unit!r} (dimension {_dimension(exps)}), our {ours.name} in "
                f"{ours.unit or 'no unit'} (dimension {_dimension(_si(ours.unit))}): not the same quantity")
    if not (math.isfinite(factor) and factor != 0.0):
        return f"unit: their unit {unit!r} has factor {factor!r}; a conversion needs a finite factor other than 0"
    return ""


def needs_binding(md, entries) -> bool:
    """True for an FMU the master reaches through a binding: one with a port map, or FMI 3.0."""
    return bool(entries) or md.fmiVersion.startswith("3")


def check_file(path: str, kind: str, entries: dict | None, n_active: int, where: str) -> list[str]:
    """Bind an FMU file (PortMapError when it does not fit); the binding's notes."""
    from fmpy import read_model_description

    md = read_model_description(str(path))
    if not needs_binding(md, entries):
        return []
    from pathlib import Path

    return bind(md, kind, entries or {}, n_active, where, Path(path).name).notes
