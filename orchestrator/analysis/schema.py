"""The results schema in one place: the name of every column and where a pantograph's signals are.

A results table has `time` (s) and `x_train` (m) first, then every recorded port of every FMU as
`<role>.<port>` (roles `catenary`, `pantograph1`, `pantograph2`, ...). run.json's `contacts`
list maps catenary contact point k to pantograph p and its strip s.

>>> column("pantograph", "z_head", p=2)
'pantograph2.z_head'
>>> force_column(1, 2)
'pantograph1.strip[2].force'
>>> contact_column(3, "z")
'catenary.contact[3].z'
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fmus.common import ports

TIME, X_TRAIN = "time", "x_train"
CATENARY = "catenary"
RIG = "rig"  # the HIL rig's role, between the catenary and a pantograph (orchestrator/cosim/hil_coupling.py)
UPLIFT = "catenary.uplift_support"
SUPPORT = "catenary.x_support"


def role(kind: str, p: int | None = None) -> str:
    """The role (instance name) of an FMU: 'catenary', or 'pantograph<p>'."""
    return kind if p is None else f"{kind}{p}"


def column(kind: str, port: str, p: int | None = None) -> str:
    """The column of port `port` of FMU `kind` (pantograph p)."""
    return f"{role(kind, p)}.{port}"


def force_column(p: int, s: int) -> str:
    """Contact force of strip s of pantograph p (N)."""
    return column("pantograph", ports.strip(s, "force"), p)


def contact_column(k: int, field: str) -> str:
    """Field (x, z, vz, force, offset) of the catenary's contact point k."""
    return column(CATENARY, ports.contact(k, field))


def pantographs(meta: dict) -> list[int]:
    """The pantographs of a run (1, 2, ...) from its run.json."""
    return sorted({c["pantograph"] for c in meta["contacts"]})


def section(meta: dict) -> tuple[float, float]:
    a = meta["scenario"]["analysis"]
    return float(a["x_from_m"]), float(a["x_to_m"])


def pantograph_columns(meta: dict, p: int) -> dict:
    """The columns of pantograph p's signals: 'force' (its strips' force on wire 1, summed), 'x' and
    'z' (the contact point of its first strip); with the second wire linked (run.json
    `second_wire`) also 'force2' (its strips' force on wire 2) and 'z2', 'vz', 'vz2' (the wires at its
    first strip's contact point), and 'wire1', 'wire2' (the force on each wire: its strips', or behind a
    HIL rig the shares the catenary receives from the rig)."""
    cs = [c for c in meta["contacts"] if c["pantograph"] == p]
    if not cs:
        raise KeyError(f"the run has no pantograph {p}; it has {pantographs(meta)}")
    k = cs[0]["k"]
    out = {"force": [force_column(p, c["strip"]) for c in cs], "x": contact_column(k, "x"),
           "z": contact_column(k, "z")}
    if meta.get("second_wire"):
        out.update(force2=[column("pantograph", ports.strip(c["strip"], "force2"), p) for c in cs],
                   z2=contact_column(k, "z2"), vz=contact_column(k, "vz"), vz2=contact_column(k, "vz2"))
        behind_rig = RIG in meta.get("fmus", {})  # the pantograph meets the rig's one surface: each wire's
        # force is the share of the measured force the rig gives the catenary
        out.update(wire1=[contact_column(c["k"], "force") for c in cs] if behind_rig else out["force"],
                   wire2=[contact_column(c["k"], "force2") for c in cs] if behind_rig else out["force2"])
    return out


def wire_columns(c: dict) -> list[str]:
    """The second wire's columns of pantograph_columns (none without the second wire)."""
    return c.get("force2", []) + c.get("wire1", []) + c.get("wire2", []) + [c[n] for n in ("z2", "vz", "vz2") if n in c]


def columns_for_statistics(meta: dict) -> list[str]:
    """Every column the statistics of a run read."""
    names = [TIME, X_TRAIN, UPLIFT]
    if meta.get("second_wire") or meta.get("route") or windows(meta):
        names.append(SUPPORT)
    for p in pantographs(meta):
        c = pantograph_columns(meta, p)
        names += c["force"] + [c["x"], c["z"]] + wire_columns(c)
    return list(dict.fromkeys(names))


def route_layout(route) -> dict:
    """run.json's `route`: what the statistics and plots need of a route (fmus/common/route.Route):
    every section's extent, supports and contact-wire height offsets, and every overlap."""
    secs = route.sections
    return {"name": route.name,
            "sections": [{"name": s.name, "x_from_m": s.start, "x_to_m": s.end,
                          "supports_m": [float(x) for x in s.support_x],
                          "height_offset_m": [float(h) for h in s.height_offset]} for s in secs],
            "overlaps": [{"outgoing": secs[k].name, "incoming": secs[k + 1].name, "x_from_m": float(a),
                          "x_to_m": float(b)} for k, a, b in route.overlaps()]}


@dataclass(frozen=True)
class Signals:
    """One pantograph's signals over the whole record and the mask of its analysis section."""

    x: np.ndarray  # position of its first strip's contact point (m)
    force: np.ndarray  # total contact force of its strips, on both wires (N)
    z: np.ndarray  # contact point height of its first strip (m)
    mask: np.ndarray  # samples whose contact point lies in the analysis section
    force1: np.ndarray | None = None  # with the second wire: its strips' force on wire 1 (N) ...
    force2: np.ndarray | None = None  # ... and on wire 2 (N)
    # with the second wire, at its first strip's contact point: the wires' heights z, z2 and
    # velocities vz, vz2, and that strip's force on each, f1, f2
    wires: dict | None = None


def pantograph_signals(data, meta: dict, p: int) -> Signals:
    """Pantograph p's signals (`data`: a structured array or a {column: array} table)."""
    c = pantograph_columns(meta, p)
    force1 = sum(np.asarray(data[f], dtype=float) for f in c["force"])
    x = np.asarray(data[c["x"]], dtype=float)
    z = np.asarray(data[c["z"]], dtype=float)
    a, b = section(meta)
    mask = (x >= a) & (x <= b)
    if "force2" not in c:
        return Signals(x=x, force=force1, z=z, mask=mask)
    total = force1 + sum(np.asarray(data[f], dtype=float) for f in c["force2"])
    on1, on2 = (sum(np.asarray(data[f], dtype=float) for f in c[w]) for w in ("wire1", "wire2"))
    wires = {"z": z, **{n: np.asarray(data[c[n]], dtype=float) for n in ("z2", "vz", "vz2")},
             "f1": np.asarray(data[c["wire1"][0]], dtype=float), "f2": np.asarray(data[c["wire2"][0]], dtype=float)}
    return Signals(x=x, force=total, z=z, mask=mask, force1=on1, force2=on2, wires=wires)


def windows(meta: dict) -> list[tuple[str, float, float]]:
    """(name, x_from_m, x_to_m) of every analysis window of the run ([[analysis.window]])."""
    return [(w["name"], float(w["x_from_m"]), float(w["x_to_m"]))
            for w in meta.get("scenario", {}).get("analysis", {}).get("window", [])]


def is_active(port: str, n_contacts: int, n_strips: int) -> bool:
    """False for the indexed ports past the active ones (contact[k], k > n_contacts; strip[s], s > n_strips)."""
    for indexed, n in (("contact[", n_contacts), ("strip[", n_strips)):
        if port.startswith(indexed):
            return int(port[len(indexed): port.index("]")]) <= n
    return True
