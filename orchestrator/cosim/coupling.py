"""The coupling plan as data, and the two schemes that step a system by it.

A `Plan` is the FMU roles in their stepping order and the links between them: which output of
which FMU feeds which input of which other (`Link`), plus the constant inputs the master sets once
(the train speed). The schemes read only the plan, so an FMU is inserted between two others (a
rig between catenary and pantograph) by changing the plan (`Plan.insert`), not the loop.

The catenary-hil system (`plan_for`):

    catenary      contact[k].force          <- pantograph p  strip[s].force
    pantograph p  strip[s].z_wire, vz_wire  <- catenary      contact[k].z, contact[k].vz

with k counting pantograph 1's strips first, then pantograph 2's (Scenario.contacts()). On a route
with overlaps (`second_wire`) each such pair also carries the second contact wire:

    catenary      contact[k].force2         <- pantograph p  strip[s].force2
    pantograph p  strip[s].z_wire2, vz_wire2 <- catenary     contact[k].z2, contact[k].vz2

Schemes (fixed communication step h):

- Gauss-Seidel, in plan order (catenary first): each FMU steps t -> t+h on the newest outputs
  there are: the outputs of FMUs before it in the order are those of t+h, set just before it
  steps; the outputs of FMUs after it (the pantographs' forces for the catenary) are those of t,
  set when the step ends. Why catenary first: the stiffest element is the pantograph's penalty
  contact spring (~5e4 N/m); stepping second, the pantograph sees the wire of t+h instead of one a
  step old, and the only lag left is the zero-order hold of the force over one step inside the
  catenary -- what a HIL rig does (the measured force enters the real-time catenary, which
  returns the wire position to the actuator).
- Jacobi: every FMU steps t -> t+h from the outputs of time t, then all exchange (one step of lag
  on every link; parallelisable, what a distributed rig does).

After either, every input holds its source's output of t+h, so a sample records each input
beside the output it came from.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from fmus.common import ports

from ..analysis import schema

SCHEMES = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class Link:
    """Output `output` of FMU `source` feeds input `input` of FMU `target`."""

    source: str
    output: str
    target: str
    input: str


@dataclass(frozen=True)
class Plan:
    order: tuple[str, ...]  # roles, in Gauss-Seidel stepping and initialisation order
    links: tuple[Link, ...]
    # role -> {input or parameter: value}, set once before initialisation (the train speed, an
    # inserted FMU's own settings)
    constants: dict = field(default_factory=dict)

    def inputs_of(self, role: str) -> list[Link]:
        return [lk for lk in self.links if lk.target == role]

    def outputs_of(self, role: str) -> list[Link]:
        return [lk for lk in self.links if lk.source == role]

    def before(self, a: str, b: str) -> bool:
        """True when FMU a steps before FMU b."""
        return self.order.index(a) < self.order.index(b)

    def insert(self, role: str, after: str, routes: list[tuple[Link, str, str]],
               constants: dict | None = None) -> "Plan":
        """A plan with FMU `role` stepping right after `after` and spliced into links: each
        (link, rig_input, rig_output) in routes replaces `link` by link.source.output -> role.rig_input
        and role.rig_output -> link.target.input."""
        links = list(self.links)
        for link, rig_in, rig_out in routes:
            i = links.index(link)
            links[i:i + 1] = [Link(link.source, link.output, role, rig_in),
                              Link(role, rig_out, link.target, link.input)]
        order = list(self.order)
        order.insert(order.index(after) + 1, role)
        return replace(self, order=tuple(order), links=tuple(links),
                       constants={**self.constants, **({role: dict(constants)} if constants else {})})


def plan_for(contacts: list[tuple[int, int, float]], speed: float) -> Plan:
    """The catenary-hil system: one catenary and the pantographs of `contacts` (Scenario.contacts())."""
    n_pan = max(p for p, _, _ in contacts)
    pans = [schema.role("pantograph", p) for p in range(1, n_pan + 1)]
    links = []
    for k, (p, s, _) in enumerate(contacts, 1):
        pan = schema.role("pantograph", p)
        links.append(Link(pan, ports.strip(s, "force"), schema.CATENARY, ports.contact(k, "force")))
    for k, (p, s, _) in enumerate(contacts, 1):
        for f, w in (("z", "z_wire"), ("vz", "vz_wire")):
            links.append(Link(schema.CATENARY, ports.contact(k, f), schema.role("pantograph", p), ports.strip(s, w)))
    return Plan(order=("catenary", *pans), links=tuple(links),
                constants={role: {"speed": speed} for role in ("catenary", *pans)})


class SecondWireMissing(ValueError):
    """An FMU of the chain lacks a second-wire port a route with overlaps needs (`role`, `port`)."""

    def __init__(self, role: str, port: str):
        super().__init__(f"{role} does not declare {port}")
        self.role, self.port = role, port


def _index_of(name: str) -> int:
    return int(name[name.index("[") + 1:name.index("]")])


def second_wire(plan: Plan, declared: dict[str, set], two_wires: bool) -> Plan:
    """The plan with the second-wire links (ports.WIRE2_LINKS) beside every wire-1 link
    X.contact[k].z -> Y.strip[s].z_wire (catenary to pantograph, or through an inserted rig), when the
    run meets two contact wires somewhere (`two_wires`: a route with overlaps). On a single line the
    second wire is never in reach: its ports stay at their start (out of reach), unlinked. `declared`:
    {role: its port names}. An FMU of the chain without one of the ports raises SecondWireMissing,
    except a pantograph behind a HIL rig, whose shoe is the one surface it meets."""
    if not two_wires:
        return plan
    extra = []
    for lk in plan.links:
        if not (lk.output.startswith("contact[") and lk.output.endswith("].z") and lk.input.endswith("].z_wire")):
            continue
        k, s = _index_of(lk.output), _index_of(lk.input)
        if lk.source == schema.RIG and not all(ports.strip(s, f) in declared.get(lk.target, set())
                                               for _, f, _ in ports.WIRE2_LINKS):
            continue  # the rig's shoe is one surface: a single-wire pantograph behind it needs no second wire
        for cat_field, pan_field, direction in ports.WIRE2_LINKS:
            a, b = ports.contact(k, cat_field), ports.strip(s, pan_field)
            for role, port in ((lk.source, a), (lk.target, b)):
                if port not in declared.get(role, set()):
                    raise SecondWireMissing(role, port)
            extra.append(Link(lk.source, a, lk.target, b) if direction == "to_pantograph"
                         else Link(lk.target, b, lk.source, a))
    return replace(plan, links=plan.links + tuple(extra))


def wire2_ports() -> set[str]:
    """Every optional second-wire port name, of either side (ports.WIRE2_LINKS)."""
    return {f(i, field) for i in range(1, max(ports.MAX_CONTACTS, ports.MAX_STRIPS) + 1)
            for cat_field, pan_field, _ in ports.WIRE2_LINKS
            for f, field in ((ports.contact, cat_field), (ports.strip, pan_field))}


class NonFinite(ArithmeticError):
    """Outputs of an FMU that are NaN or infinite (`columns`: '<role>.<port>')."""

    def __init__(self, columns: list[str]):
        super().__init__(", ".join(columns))
        self.columns = columns


class _Inputs:
    """The linked inputs of one FMU that one exchange sets (one block), gathered from the sources'
    output blocks."""

    def __init__(self, target, links: list[Link], outputs: dict):
        self.block = target.block([lk.input for lk in links])
        self._gather = []
        for src in dict.fromkeys(lk.source for lk in links):
            dst = [i for i, lk in enumerate(links) if lk.source == src]
            idx = [outputs[src].index[lk.output] for lk in links if lk.source == src]
            self._gather.append((outputs[src].block.values, _index(idx), _index(dst)))

    def current(self) -> dict:
        """{input: value} of the sources' current outputs (to start an FMU before its first step)."""
        vals = self.block.values.copy()
        for src, idx, dst in self._gather:
            vals[dst] = src[idx]
        return dict(zip(self.block.names, vals))

    def send(self) -> None:
        vals = self.block.values
        for src, idx, dst in self._gather:
            vals[dst] = src[idx]
        self.block.set()


def _index(positions: list[int]):
    """A slice for consecutive positions (a view, cheaper on every step), else an index array."""
    if positions == list(range(positions[0], positions[0] + len(positions))):
        return slice(positions[0], positions[0] + len(positions))
    return np.array(positions, dtype=np.intp)


class _Outputs:
    """The linked outputs of one FMU (one block), read after it steps and checked finite."""

    def __init__(self, source, links: list[Link]):
        names = list(dict.fromkeys(lk.output for lk in links))
        self.role = source.role
        self.block = source.block(names)
        self.index = {n: i for i, n in enumerate(names)}

    def read(self) -> None:
        vals = self.block.get()
        if not np.isfinite(vals).all():  # before it reaches another FMU (which would refuse it)
            raise NonFinite([f"{self.role}.{n}" for n, x in zip(self.block.names, vals) if not np.isfinite(x)])


class Exchange:
    """The plan bound to the instances of a session: per FMU its output block, and its input blocks
    split into those fed by FMUs stepping before it (`forward`) and the rest (`feedback`)."""

    def __init__(self, plan: Plan, instances: dict):
        self.plan = plan
        self.instances = [instances[r] for r in plan.order]
        self.outputs = {r: _Outputs(instances[r], plan.outputs_of(r)) for r in plan.order if plan.outputs_of(r)}
        self.forward, self.feedback = {}, {}
        for r in plan.order:
            links = plan.inputs_of(r)
            fwd = [lk for lk in links if plan.before(lk.source, r)]
            back = [lk for lk in links if not plan.before(lk.source, r)]
            self.forward[r] = _Inputs(instances[r], fwd, self.outputs) if fwd else None
            self.feedback[r] = _Inputs(instances[r], back, self.outputs) if back else None

    def start_inputs(self, role: str) -> dict:
        """Inputs of `role` before its initialisation: constants, the outputs of FMUs initialised
        before it, zero from the others (the catenary starts unloaded; the first exchange loads it)."""
        vals = dict(self.plan.constants.get(role, {}))
        if self.forward[role] is not None:
            vals.update(self.forward[role].current())
        if self.feedback[role] is not None:
            vals.update({n: 0.0 for n in self.feedback[role].block.names})
        return vals

    def read(self, role: str) -> None:
        if role in self.outputs:
            self.outputs[role].read()

    def send_all(self) -> None:
        for r in self.plan.order:
            for inputs in (self.forward[r], self.feedback[r]):
                if inputs is not None:
                    inputs.send()

    def send_feedback(self) -> None:
        for r in self.plan.order:
            if self.feedback[r] is not None:
                self.feedback[r].send()


def start(name: str, exchange: Exchange) -> None:
    """The exchange after initialisation under scheme `name`: Gauss-Seidel sends the feedback
    inputs (the FMUs started on the outputs before them), Jacobi every input."""
    if name not in SCHEMES:
        raise ValueError(f"coupling = {name!r}: one of {', '.join(SCHEMES)}")
    (exchange.send_feedback if name == "gauss-seidel" else exchange.send_all)()


def program(name: str, plan: Plan) -> list[tuple[str, str, str]]:
    """One communication step of scheme `name` as (op, role, block) in order: ("set", role,
    "forward" | "feedback") sends those inputs of role from their sources' newest outputs,
    ("step", role, "") steps it t -> t+h, ("get", role, "outputs") reads and checks its linked
    outputs. orchestrator.cosim.stepper runs it compiled."""
    has_out = {r for r in plan.order if plan.outputs_of(r)}
    fwd = {r for r in plan.order if any(plan.before(lk.source, r) for lk in plan.inputs_of(r))}
    back = {r for r in plan.order if any(not plan.before(lk.source, r) for lk in plan.inputs_of(r))}
    ops = []
    if name == "gauss-seidel":
        for r in plan.order:
            ops += [("set", r, "forward")] if r in fwd else []
            ops += [("step", r, "")] + ([("get", r, "outputs")] if r in has_out else [])
        ops += [("set", r, "feedback") for r in plan.order if r in back]
    elif name == "jacobi":
        for r in plan.order:
            ops += [("step", r, "")] + ([("get", r, "outputs")] if r in has_out else [])
        for r in plan.order:
            ops += [("set", r, "forward")] if r in fwd else []
            ops += [("set", r, "feedback")] if r in back else []
    else:
        raise ValueError(f"coupling = {name!r}: one of {', '.join(SCHEMES)}")
    return ops
