"""Port tables of the catenary-hil FMUs: declared once, used by every FMU and by the master.

A port is an FMI 2.0 scalar variable: name, causality, type, unit, start, description. Every
catenary (the catenary models of fmus/registry.py, pythonfmu and native) exposes exactly
`catenary_ports()` plus its own model-specific parameters; every pantograph exposes
`pantograph_ports()`. The master couples FMUs by these names only.

Conventions (SI, upward positive):
- `contact[k].z` is the height of the contact wire at contact point k relative to its nominal
  (design) height at the supports: static geometry (presag) plus dynamic displacement.
- `contact[k].vz` is the rate of change of that height as the contact point moves,
  dz/dt + speed * dz/dx: the vertical velocity of the point the pantograph touches.
- `contact[k].force` is the force the pantograph applies to the wire, upward on the wire (N).
- Contact point k sits at `x_train + contact[k].offset` along the line; `x_train` integrates
  the `speed` input from `x_start`.
- Pantograph `strip[s].z_wire` / `vz_wire` take the catenary's `contact[k].z` / `vz`; the
  pantograph's `strip[s].force` (>= 0, N) goes to the catenary's `contact[k].force`.
- A catenary that takes routes also declares `catenary_route_ports()`: per contact point a second
  wire (`contact[k].z2` / `vz2` out, `contact[k].force2` in; wire 1 is the lower of the two).
- The HIL rig (`rig_ports()`) goes between them, one per pantograph: towards the catenary it has a
  pantograph's strip ports, towards the pantograph a catenary's contact ports (contact[s] faces
  strip[s]); `rig_connections()` lists the links as data. Its optional `rig_wire2_ports()` take both
  wires from the catenary and give the pantograph one surface (its second wire out of reach).
- A pantograph that touches two wires declares `pantograph_wire2_ports()` (`strip[s].z_wire2`,
  `vz_wire2` in, `strip[s].force2` out): they take the catenary's `contact[k].z2`, `vz2` and feed its
  `contact[k].force2` (`WIRE2_LINKS`). Both sets are optional: a model without them touches wire 1.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

# Number of contact ports every catenary FMU declares (two pantographs with two strips each);
# `n_contacts` says how many of them are active.
MAX_CONTACTS = 4
# Number of collector strips the pantograph FMU declares; `n_strips` says how many are active.
MAX_STRIPS = 2

DEFAULT_SPEED = 300.0 / 3.6  # m/s, the paper's runs (section 4.2)
DEFAULT_STEP = 0.5e-3  # s, the paper's fixed step and the HIL rig's 2 kHz (section 2)

# Physical bounds of the runtime inputs and parameters (FMI min/max, refused outside them):
# 200 m/s (720 km/h) is 25 % above the rail speed record (574.8 km/h) and beyond the contact
# wire's wave speed (about 150 m/s on the C270 and EN 50318 lines) where the models lose meaning.
MAX_SPEED = 200.0  # m/s
# 5 kN is about 15 times the largest mean contact force EN 50367 allows (350 N at 320 km/h):
# far above any pantograph, yet small enough that the wires stay in the models' linear range.
MAX_CONTACT_FORCE = 5000.0  # N
# 1000 km: longer than any line; beyond it the position loses the millimetre at float precision.
MAX_POSITION = 1.0e6  # m
MAX_OFFSET = 1000.0  # m, a train is at most about 400 m long
MAX_WIRE_HEIGHT = 5.0  # m, the pantograph's whole working range is about 3 m
MAX_WIRE_VELOCITY = 50.0  # m/s
# The work one doStep may ask for: an internal step of at least 1 us (500 times finer than the
# paper's 0.5 ms; the stiffest mode any of the models holds is below 10 kHz) and at most 100,000
# internal steps per communication step (50 s of simulation at 0.5 ms).
MIN_STEP = 1.0e-6  # s
MAX_SUBSTEPS = 100_000
# What a state a model could have reached holds (a restored FMU state is refused beyond it): a run
# starts within MAX_START_TIME of 0 and lasts at most MAX_RUN_TIME (a HIL campaign runs for hours);
# an output stays within OUTPUT_BOUNDS, by the field of its name (contact[k].z -> "z"): the train
# within two MAX_POSITION of the origin (a start within MAX_POSITION, then a line of at most that
# length), wire heights and velocities within the ranges of the pantograph inputs they feed.
MAX_START_TIME = 1.0e9  # s
MAX_RUN_TIME = 1.0e6  # s, 11.6 days
OUTPUT_BOUNDS = {"x_train": 2 * MAX_POSITION, "x": 2 * MAX_POSITION + MAX_OFFSET,
                 "x_support": 2 * MAX_POSITION + MAX_OFFSET, "z": MAX_WIRE_HEIGHT, "vz": MAX_WIRE_VELOCITY,
                 "uplift_support": MAX_WIRE_HEIGHT}


@dataclass(frozen=True)
class Port:
    name: str
    causality: str  # "input" | "output" | "parameter"
    type: str  # "Real" | "Integer" | "Boolean" | "String"
    unit: str  # SI unit, "" where dimensionless
    start: float | int | bool | str
    description: str
    variability: str = ""  # "" = FMI default for the causality (continuous / fixed for parameters)
    initial: str = ""  # "" = "exact" for outputs and parameters; "calculated" for an output set by initialisation
    min: float | None = None  # FMI min/max of a Real variable; the FMU refuses values outside
    max: float | None = None

    def __post_init__(self):
        if self.causality not in ("input", "output", "parameter"):
            raise ValueError(f"port {self.name}: causality {self.causality!r} is not input, output or parameter")
        if self.type not in ("Real", "Integer", "Boolean", "String"):
            raise ValueError(f"port {self.name}: type {self.type!r} is not Real, Integer, Boolean or String")
        if (self.min is not None or self.max is not None) and self.type != "Real":
            raise ValueError(f"port {self.name}: min/max are for Real variables only")
        if self.initial not in ("", "exact", "calculated"):
            raise ValueError(f"port {self.name}: initial {self.initial!r} is not exact or calculated")


def contact(k: int, field: str) -> str:
    """Name of field `field` of catenary contact point k (1-based)."""
    return f"contact[{k}].{field}"


def strip(s: int, field: str) -> str:
    """Name of field `field` of pantograph collector strip s (1-based)."""
    return f"strip[{s}].{field}"


def strip_values(name: str, values, n_strips: int, error: type[Exception]) -> np.ndarray:
    """`values` as a float array of one finite value per strip; else `error` naming `name`."""
    a = np.array(values, dtype=float).reshape(-1)
    if a.size != n_strips:
        raise error(f"{name}: {a.size} values given for {n_strips} strip(s)")
    if not np.all(np.isfinite(a)):
        raise error(f"{name} = {a.tolist()}: values must be finite")
    return a


def step_port() -> Port:
    """The internal integration step every FMU declares (see fmus/common/fmi.py for its bounds)."""
    return Port("step", "parameter", "Real", "s", DEFAULT_STEP, f"internal integration step, >= {MIN_STEP:g} s; the "
                f"communication step must be a multiple of it, of at most {MAX_SUBSTEPS} steps", min=MIN_STEP)


def catenary_ports() -> list[Port]:
    """Ports shared by every catenary FMU (modal, FE, native), in value-reference order.

    Start values make a meaningful stand-alone experiment: one constant 120 N force moving
    at 300 km/h along the line.
    """
    ports = [
        Port("speed", "input", "Real", "m/s", DEFAULT_SPEED, f"train speed along the line, 0..{MAX_SPEED:g} m/s",
             min=0.0, max=MAX_SPEED),
    ]
    for k in range(1, MAX_CONTACTS + 1):
        ports.append(Port(contact(k, "force"), "input", "Real", "N", 120.0 if k == 1 else 0.0,
                          f"force of the pantograph on the contact wire at contact point {k}, upward on the wire, "
                          f"|force| <= {MAX_CONTACT_FORCE:g} N", min=-MAX_CONTACT_FORCE, max=MAX_CONTACT_FORCE))
    ports += [
        Port("x_train", "output", "Real", "m", 0.0, "train reference position along the line", initial="calculated"),
    ]
    for k in range(1, MAX_CONTACTS + 1):
        ports += [
            Port(contact(k, "x"), "output", "Real", "m", 0.0, f"position of contact point {k} along the line",
                 initial="calculated"),
            Port(contact(k, "z"), "output", "Real", "m", 0.0,
                 f"contact wire height at contact point {k} relative to its nominal height, upward positive",
                 initial="calculated"),
            Port(contact(k, "vz"), "output", "Real", "m/s", 0.0, f"rate of change of the contact wire height under "
                 f"moving contact point {k} (dz/dt + speed dz/dx)", initial="calculated"),
        ]
    ports += [
        Port("x_support", "output", "Real", "m", 0.0, "position of the support nearest to contact point 1",
             initial="calculated"),
        Port("uplift_support", "output", "Real", "m", 0.0,
             "uplift of the contact wire at the support nearest to contact point 1 (from its static height)",
             initial="calculated"),
        Port("n_slack", "output", "Integer", "", 0, "number of slack droppers", "discrete", initial="calculated"),
        # parameters shared by both catenary models
        Port("line", "parameter", "String", "", "c270",
             "the overhead line: a preset name (fmus/common/lines: c270, en50318, ...) or the TOML text of a line file"),
        Port("n_contacts", "parameter", "Integer", "", 1, f"number of active contact points, 1..{MAX_CONTACTS}"),
    ]
    for k in range(1, MAX_CONTACTS + 1):
        ports.append(Port(contact(k, "offset"), "parameter", "Real", "m", 0.0,
                          f"position of contact point {k} relative to the train reference point (forward positive), "
                          f"|offset| <= {MAX_OFFSET:g} m", min=-MAX_OFFSET, max=MAX_OFFSET))
    ports += [
        Port("x_start", "parameter", "Real", "m", -1.0, f"train reference position at time 0; negative means two spans "
             f"into the line; |x_start| <= {MAX_POSITION:g} m", min=-MAX_POSITION, max=MAX_POSITION),
        step_port(),
    ]
    # Scalar line overrides: applied only when set by the importer (otherwise the line preset's value).
    ports += [Port(name, "parameter", "Real", unit, start, desc) for name, unit, start, desc in LINE_OVERRIDES]
    return ports


def static_force_ports() -> list[Port]:
    """The start from static equilibrium, declared by a catenary FMU that can start from it: per
    contact point the static force of the pantograph pressed on the wire at t = 0. A catenary that
    declares these solves at initialisation its static deflection under them at the contact points
    and starts from it at rest; all 0 (the start values) is the undeflected static design at rest.
    They follow the FMU's own parameters, so value references of the shared ports do not move."""
    return [Port(contact(k, "static_force"), "parameter", "Real", "N", 0.0,
                 f"static force of the pantograph on the contact wire at contact point {k} at t = 0 (upward on the "
                 f"wire): the catenary starts from its static equilibrium under it; 0 = the undeflected static "
                 f"design, |static_force| <= {MAX_CONTACT_FORCE:g} N", min=-MAX_CONTACT_FORCE, max=MAX_CONTACT_FORCE)
            for k in range(1, MAX_CONTACTS + 1)]


def catenary_route_ports() -> list[Port]:
    """The ports of a catenary that takes routes (declared after its own parameters, so value
    references of the shared ports do not move): the `route` parameter and, per contact point, the
    second contact wire reaching it (in an overlap a strip touches two).

    Wire 1 (`contact[k].z` / `vz` / `force`) is the lower of the wires reaching contact point k,
    wire 2 (`contact[k].z2` / `vz2` / `force2`) the other; with no second wire, `z2` =
    MAX_WIRE_HEIGHT (out of any strip's reach) and `vz2` = 0. The catenary applies the forces it
    receives to the wires in the assignment it output at the step's start, so the assignment may
    swap from one step to the next when the two heights cross."""
    ports = [Port("route", "parameter", "String", "", "",
                  "the route (fmus/common/route.py): a route preset name (fmus/common/routes) or the TOML text of a "
                  "route file; empty: the one tension section of `line`")]
    for k in range(1, MAX_CONTACTS + 1):
        ports += [
            Port(contact(k, "force2"), "input", "Real", "N", 0.0,
                 f"force of the pantograph on the second contact wire at contact point {k} (contact[{k}].z2), upward "
                 f"on the wire, |force2| <= {MAX_CONTACT_FORCE:g} N", min=-MAX_CONTACT_FORCE, max=MAX_CONTACT_FORCE),
            Port(contact(k, "z2"), "output", "Real", "m", MAX_WIRE_HEIGHT,
                 f"height of the second contact wire reaching contact point {k} (the higher one) relative to the "
                 f"nominal height; {MAX_WIRE_HEIGHT:g} m (out of reach) where only one wire reaches it",
                 initial="calculated"),
            Port(contact(k, "vz2"), "output", "Real", "m/s", 0.0,
                 f"rate of change of the second contact wire's height under moving contact point {k} "
                 "(dz2/dt + speed dz2/dx); 0 where only one wire reaches it", initial="calculated"),
        ]
    return ports


def _default_line():
    from .line import preset  # the default line's values are the overrides' start values

    return preset("c270")


def _line_value(line, name: str) -> float:
    obj = line
    for part in name.split("."):
        obj = getattr(obj, part)
    return float(obj)


# (name, unit, start (the default line c270's value), description): the line's scalars an importer may override.
LINE_OVERRIDES = [(name, unit, _line_value(_default_line(), name), desc) for name, unit, desc in [
    ("contact_wire.tension", "N", "contact wire tension"),
    ("contact_wire.mass_per_length", "kg/m", "contact wire mass per unit length"),
    ("contact_wire.bending_stiffness", "N.m2", "contact wire bending stiffness EJ"),
    ("messenger.tension", "N", "messenger wire tension"),
    ("messenger.mass_per_length", "kg/m", "messenger wire mass per unit length"),
    ("messenger.bending_stiffness", "N.m2", "messenger wire bending stiffness EJ"),
    ("dropper_stiffness", "N/m", "dropper stiffness in tension"),
    ("damping_alpha", "1/s", "mass-proportional (Rayleigh) damping coefficient"),
    ("damping_beta", "s", "stiffness-proportional (Rayleigh) damping coefficient"),
]]


def pantograph_ports() -> list[Port]:
    """Ports of the lumped pantograph FMU, in value-reference order."""
    ports = [Port("speed", "input", "Real", "m/s", DEFAULT_SPEED, f"train speed (aerodynamic uplift), 0..{MAX_SPEED:g} m/s",
                  min=0.0, max=MAX_SPEED)]
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "z_wire"), "input", "Real", "m", 0.0, f"contact wire height at strip {s} relative to its "
                 f"nominal height, |z_wire| <= {MAX_WIRE_HEIGHT:g} m", min=-MAX_WIRE_HEIGHT, max=MAX_WIRE_HEIGHT),
            Port(strip(s, "vz_wire"), "input", "Real", "m/s", 0.0, f"contact wire vertical velocity at strip {s}, "
                 f"|vz_wire| <= {MAX_WIRE_VELOCITY:g} m/s", min=-MAX_WIRE_VELOCITY, max=MAX_WIRE_VELOCITY),
        ]
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "force"), "output", "Real", "N", 0.0, f"contact force of strip {s} on the wire, upward on the "
                 f"wire, >= 0", initial="calculated"),
            Port(strip(s, "in_contact"), "output", "Boolean", "", True, f"strip {s} touches the wire", "discrete",
                 initial="calculated"),
            Port(strip(s, "z"), "output", "Real", "m", 0.0, f"height of strip {s} relative to the nominal contact wire "
                 f"height", initial="calculated"),
        ]
    ports += [
        Port("z_head", "output", "Real", "m", 0.0, "pantograph head height relative to the nominal contact wire height",
             initial="calculated"),
        Port("preset", "parameter", "String", "", "3mass-hs", "pantograph preset (en50318, 3mass-hs)"),
        Port("n_strips", "parameter", "Integer", "", 1, f"number of active collector strips, 1..{MAX_STRIPS}"),
        step_port(),
        Port("extrapolate_wire", "parameter", "Boolean", "", True,
             "move the wire with strip[s].vz_wire over the communication step (inputs are the wire at the step's "
             "start: Jacobi); false holds strip[s].z_wire (inputs are the wire at the step's end: Gauss-Seidel, "
             "catenary first)"),
    ]
    return ports


def pantograph_wire2_ports() -> list[Port]:
    """The pantograph's second-wire ports (optional; the lumped pantograph declares them after its
    own parameters, so the value references of the other ports stay): per strip the height and
    velocity of wire 2 at the strip (the catenary's `contact[k].z2`, `contact[k].vz2`: where two
    contact wires reach the contact point, wire 1 is the lower, wire 2 the other) and the strip's
    force on it. The start is wire 2 out of reach (MAX_WIRE_HEIGHT, at rest): a pantograph with
    them left unlinked is the single-wire pantograph, bit for bit."""
    ports = []
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "z_wire2"), "input", "Real", "m", MAX_WIRE_HEIGHT, f"height of the second contact wire at "
                 f"strip {s} relative to the nominal height (the higher of two wires; {MAX_WIRE_HEIGHT:g} m: none in "
                 f"reach), |z_wire2| <= {MAX_WIRE_HEIGHT:g} m", min=-MAX_WIRE_HEIGHT, max=MAX_WIRE_HEIGHT),
            Port(strip(s, "vz_wire2"), "input", "Real", "m/s", 0.0, f"vertical velocity of the second contact wire "
                 f"at strip {s}, |vz_wire2| <= {MAX_WIRE_VELOCITY:g} m/s", min=-MAX_WIRE_VELOCITY,
                 max=MAX_WIRE_VELOCITY),
        ]
    ports += [Port(strip(s, "force2"), "output", "Real", "N", 0.0, f"contact force of strip {s} on the second wire, "
                   f"upward on the wire, >= 0 (strip[{s}].force is the one on the first)", initial="calculated")
              for s in range(1, MAX_STRIPS + 1)]
    return ports


# The optional second-wire links, as (catenary port field, pantograph port field, direction): a
# catenary and a pantograph that both declare them are linked by the master; one side without them
# on a route with overlaps is refused (orchestrator/cosim/coupling.py second_wire).
WIRE2_LINKS = (("z2", "z_wire2", "to_pantograph"), ("vz2", "vz_wire2", "to_pantograph"),
               ("force2", "force2", "to_catenary"))


def rig_ports() -> list[Port]:
    """Coupling ports of the HIL rig FMU (one rig per pantograph), in value-reference order.

    Towards the catenary the rig looks like a pantograph (`strip[s].z_wire`, `strip[s].vz_wire` in,
    the measured `strip[s].force` out); towards the pantograph like a catenary (`contact[s].force`
    in, the actuator's shoe as the wire `contact[s].z`, `contact[s].vz` out, and the slider's
    lateral contact position `contact[s].y`). `x_train` takes the catenary's, for the stagger.
    """
    ports = [Port("speed", "input", "Real", "m/s", DEFAULT_SPEED, f"train speed (the slider over a multi-sample step), "
                  f"0..{MAX_SPEED:g} m/s", min=0.0, max=MAX_SPEED),
             Port("x_train", "input", "Real", "m", 0.0, f"train reference position along the line (the catenary's "
                  f"x_train), |x_train| <= {MAX_POSITION:g} m", min=-MAX_POSITION, max=MAX_POSITION)]
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "z_wire"), "input", "Real", "m", 0.0, f"catenary's contact wire height for actuator {s}, "
                 f"|z_wire| <= {MAX_WIRE_HEIGHT:g} m", min=-MAX_WIRE_HEIGHT, max=MAX_WIRE_HEIGHT),
            Port(strip(s, "vz_wire"), "input", "Real", "m/s", 0.0, f"catenary's contact wire vertical velocity for "
                 f"actuator {s}, |vz_wire| <= {MAX_WIRE_VELOCITY:g} m/s", min=-MAX_WIRE_VELOCITY, max=MAX_WIRE_VELOCITY),
            Port(contact(s, "force"), "input", "Real", "N", 0.0,
                 f"pantograph strip {s}'s contact force on the actuator's shoe, upward, |force| <= "
                 f"{MAX_CONTACT_FORCE:g} N", min=-MAX_CONTACT_FORCE, max=MAX_CONTACT_FORCE),
        ]
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "force"), "output", "Real", "N", 0.0,
                 f"load cell {s} after the A/D (and the board's compensation): the force for the catenary", initial="calculated"),
            Port(contact(s, "z"), "output", "Real", "m", 0.0, f"height of actuator {s}'s shoe, the pantograph's wire", initial="calculated"),
            Port(contact(s, "vz"), "output", "Real", "m/s", 0.0, f"vertical velocity of actuator {s}'s shoe", initial="calculated"),
            Port(contact(s, "y"), "output", "Real", "m", 0.0,
                 f"lateral position of contact {s} across the head (the slider's stagger), from the head's centre", initial="calculated"),
        ]
    ports.append(Port("n_strips", "parameter", "Integer", "", 1, f"number of active actuators, 1..{MAX_STRIPS}"))
    return ports


def rig_wire2_ports() -> list[Port]:
    """The rig's second-wire ports (declared after its diagnostics, so the value references of its
    other ports stay). Towards the catenary a two-wire pantograph's (`strip[s].z_wire2`, `vz_wire2`
    in, `strip[s].force2` out: the measured force's share on wire 2); towards the pantograph a
    catenary's whose second wire is never in reach (`contact[s].z2` = MAX_WIRE_HEIGHT, `vz2` = 0: the
    shoe is the one surface the strip meets; `contact[s].force2` in, carried by the same shoe). The
    master links them like a pantograph's and a catenary's (WIRE2_LINKS); unlinked, the rig is the
    single-wire rig bit for bit."""
    ports = []
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "z_wire2"), "input", "Real", "m", MAX_WIRE_HEIGHT, f"catenary's second contact wire height "
                 f"at strip {s} (the higher; {MAX_WIRE_HEIGHT:g} m: none in reach), |z_wire2| <= {MAX_WIRE_HEIGHT:g} m",
                 min=-MAX_WIRE_HEIGHT, max=MAX_WIRE_HEIGHT),
            Port(strip(s, "vz_wire2"), "input", "Real", "m/s", 0.0, f"catenary's second contact wire vertical "
                 f"velocity at strip {s}, |vz_wire2| <= {MAX_WIRE_VELOCITY:g} m/s", min=-MAX_WIRE_VELOCITY,
                 max=MAX_WIRE_VELOCITY),
            Port(contact(s, "force2"), "input", "Real", "N", 0.0, f"pantograph strip {s}'s force on a second wire "
                 f"(none is in reach on the rig: 0; the shoe carries it), |force2| <= {MAX_CONTACT_FORCE:g} N",
                 min=-MAX_CONTACT_FORCE, max=MAX_CONTACT_FORCE),
        ]
    for s in range(1, MAX_STRIPS + 1):
        ports += [
            Port(strip(s, "force2"), "output", "Real", "N", 0.0, f"measured force {s}'s share on the second wire, by "
                 f"the contact law at the strip (strip[{s}].force: the share on the first)", initial="calculated"),
            Port(contact(s, "z2"), "output", "Real", "m", MAX_WIRE_HEIGHT, f"second wire at actuator {s}'s shoe: "
                 f"none, {MAX_WIRE_HEIGHT:g} m (out of reach)"),
            Port(contact(s, "vz2"), "output", "Real", "m/s", 0.0, f"second wire velocity at actuator {s}'s shoe: 0"),
        ]
    return ports


def rig_connections(n_strips: int) -> list[tuple[str, str, str, str]]:
    """(from FMU, output, to FMU, input) links of a rig inserted between a catenary and a pantograph
    with `n_strips` strips. FMU roles: "catenary", "rig", "pantograph". On the catenary side
    `contact[s]` stands for the catenary contact point strip s of this pantograph touches (the master
    renumbers it to its k, as for a pantograph without rig). A link to an input the pantograph does
    not declare (`strip[s].y_wire`: only a pantograph with a rolling head has it) is dropped."""
    links = [("catenary", "x_train", "rig", "x_train")]
    for s in range(1, n_strips + 1):
        links += [
            ("catenary", contact(s, "z"), "rig", strip(s, "z_wire")),
            ("catenary", contact(s, "vz"), "rig", strip(s, "vz_wire")),
            ("rig", strip(s, "force"), "catenary", contact(s, "force")),
            ("rig", contact(s, "z"), "pantograph", strip(s, "z_wire")),
            ("rig", contact(s, "vz"), "pantograph", strip(s, "vz_wire")),
            ("rig", contact(s, "y"), "pantograph", strip(s, "y_wire")),
            ("pantograph", strip(s, "force"), "rig", contact(s, "force")),
        ]
    return links


def by_name(ports: list[Port]) -> dict[str, Port]:
    return {p.name: p for p in ports}


def fmi_variability(port: Port) -> str:
    """FMI 2.0 variability of a port: its own, else fixed for parameters, continuous for Real
    inputs/outputs and discrete for the other types (only Real variables may be continuous)."""
    if port.variability:
        return port.variability
    if port.causality == "parameter":
        return "fixed"
    return "continuous" if port.type == "Real" else "discrete"


def fmi_initial(port: Port) -> str | None:
    """FMI 2.0 `initial` attribute of a port (None for inputs, which take none)."""
    if port.causality == "input":
        return None
    return port.initial or "exact"


# SI base-unit exponents of the unit symbols the ports use, in FMI's BaseUnit attribute order
# (kg, m, s, A, K, mol, cd, rad): the one unit table of the pythonfmu and the native model descriptions
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
UNIT_SYMBOLS = {"kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}, "N": {"kg": 1, "m": 1, "s": -2},
                "Hz": {"s": -1}, "Pa": {"kg": 1, "m": -1, "s": -2}, "J": {"kg": 1, "m": 2, "s": -2},
                "W": {"kg": 1, "m": 2, "s": -3}, "rad": {"rad": 1}}


def base_unit(unit: str) -> dict[str, int]:
    """SI base-unit exponents of a unit written as in the ports ("N.s2/m2", "1/s", "kg/m"), the
    non-zero ones in BASE_UNITS order; ValueError naming the unit and the unknown symbol."""
    num, _, den = unit.partition("/")
    exps: dict[str, int] = {}
    for part, sign in ((num, 1), (den, -1)):
        for tok in filter(None, part.split(".")):
            if tok == "1":
                continue
            m = re.fullmatch(r"([A-Za-z]+)(\d*)", tok)
            if not m or m.group(1) not in UNIT_SYMBOLS:
                raise ValueError(f"unit {unit!r}: symbol {tok!r} is not one of {', '.join(UNIT_SYMBOLS)}")
            power = int(m.group(2) or 1) * sign
            for base, e in UNIT_SYMBOLS[m.group(1)].items():
                exps[base] = exps.get(base, 0) + e * power
    return {k: exps[k] for k in BASE_UNITS if exps.get(k)}
