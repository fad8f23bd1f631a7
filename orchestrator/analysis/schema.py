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
UPLIFT = "catenary.uplift_support"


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
    """The columns of pantograph p's signals: 'force' (its strips', summed), 'x' and 'z' (the
    contact point of its first strip)."""
    cs = [c for c in meta["contacts"] if c["pantograph"] == p]
    if not cs:
        raise KeyError(f"the run has no pantograph {p}; it has {pantographs(meta)}")
    k = cs[0]["k"]
    return {"force": [force_column(p, c["strip"]) for c in cs], "x": contact_column(k, "x"),
            "z": contact_column(k, "z")}


def columns_for_statistics(meta: dict) -> list[str]:
    """Every column the statistics of a run read."""
    names = [TIME, X_TRAIN, UPLIFT]
    for p in pantographs(meta):
        c = pantograph_columns(meta, p)
        names += c["force"] + [c["x"], c["z"]]
    return list(dict.fromkeys(names))


@dataclass(frozen=True)
class Signals:
    """One pantograph's signals over the whole record and the mask of its analysis section."""

    x: np.ndarray  # position of its first strip's contact point (m)
    force: np.ndarray  # total contact force of its strips (N)
    z: np.ndarray  # contact point height of its first strip (m)
    mask: np.ndarray  # samples whose contact point lies in the analysis section


def pantograph_signals(data, meta: dict, p: int) -> Signals:
    """Pantograph p's signals (`data`: a structured array or a {column: array} table)."""
    c = pantograph_columns(meta, p)
    force = sum(np.asarray(data[f], dtype=float) for f in c["force"])
    x = np.asarray(data[c["x"]], dtype=float)
    a, b = section(meta)
    return Signals(x=x, force=force, z=np.asarray(data[c["z"]], dtype=float), mask=(x >= a) & (x <= b))


def is_active(port: str, n_contacts: int, n_strips: int) -> bool:
    """False for the indexed ports past the active ones (contact[k], k > n_contacts; strip[s], s > n_strips)."""
    for indexed, n in (("contact[", n_contacts), ("strip[", n_strips)):
        if port.startswith(indexed):
            return int(port[len(indexed): port.index("]")]) <= n
    return True
