"""The co-simulation master: runs a compiled system (orchestrator.cosim.system: the scenario's FMUs,
parameters, coupling plan and clock) and streams the results.

The master knows the FMUs only by the shared port tables (fmus.common.ports) and talks to them
only through fmpy; an FMU of another tool comes behind a port map (`portmap`: our port names and
SI units, FMI 2.0 or 3.0), bound and checked before any FMU is loaded. Its pieces, each in its
own module:

- `session`  the FMU instances of a run (fmpy), their log messages, callbacks and unpacking;
- `coupling` the plan (which output feeds which input) and the Gauss-Seidel and Jacobi schemes;
- `recorder` the recorded ports (one row of every recorded port per communication step);
- `stepper`  the loop: the scheme's program and the recorder's reads compiled with numba, FMI
             called by address, a block of steps at a time;
- `clock`    real-time pacing and the progress bar; `stop` SIGINT / SIGTERM between steps;
- `results`  the record on disk (run.json says how the run ended).

This module checks the system, starts it (parameters, initialisation, first exchange) and runs the
loop block by block: between blocks it writes the block's rows, checks for SIGINT / SIGTERM,
updates the progress bar; under `--realtime` (and with `inject`) a block is one step, paced by
the clock. Parameters are set only where the scenario gives them; one the FMU does not declare is an
error before anything runs. The master sets the catenary's n_contacts, contact[k].offset,
x_start (and contact[k].static_force for [run] start = "equilibrium", refused on a catenary FMU
that does not declare it), the FMUs' speed input, and tells the pantograph which instant its wire input belongs to
(`extrapolate_wire`: false under Gauss-Seidel, where the wire it gets is that of the step's end;
true under Jacobi, where it is the step's start).

On an FMI error (carrying function and status) or a non-finite output the run stops, the results
written so far are kept, and the error names the FMU, the FMI function, the step, the time and
the FMU's own log message. SIGINT and SIGTERM stop it the same way with status `interrupted`; a
results write that fails (a full disk) with status `error`.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from fmus.common import ports
from ..analysis import results as results_mod, schema
from . import portmap
from .clock import NoClock, Progress, RealTimeClock
from .coupling import Exchange, NonFinite, Plan, SecondWireMissing, second_wire, start as start_exchange, wire2_ports
from .recorder import Recorder, recorded_ports
from ..scenario import Scenario, checked_notes
from .system import Component, System, compile_system
from .session import Instance, Session, SessionError, describe, status_name
from .stepper import Stepper, kernels
from .stop import StopRequest

BLOCK_S = 0.05  # wall time of one block of steps: how soon a signal is seen
FLUSH_ROWS = 500  # rows per record batch
FLUSH_S = 1.0  # the rows are written at least this often (wall time)


class MasterError(RuntimeError):
    """The run cannot start or had to stop; the message says which FMU, where and why."""

    def __init__(self, message: str, role: str | None = None, step: int | None = None, time_s: float | None = None,
                 function: str | None = None, fmu_messages: list[str] | None = None):
        super().__init__(message)
        self.role, self.step, self.time_s, self.function = role, step, time_s, function
        self.fmu_messages = fmu_messages or []


@dataclass
class RunReport:
    status: str  # completed | error | interrupted
    steps: int
    time_s: float
    x_train_m: float
    wall_s: float
    reason: str = ""
    out: Path | None = None
    fmu_step_s: dict = field(default_factory=dict)  # role -> wall time in doStep
    record_s: float = 0.0  # wall time recording (FMI gets of every recorded port, checking)
    cpu_s: float = 0.0  # CPU time of the loop (this process, all its threads)
    realtime: dict | None = None
    fmu_warnings: dict = field(default_factory=dict)  # role -> warnings the FMU logged
    notes: list = field(default_factory=list)
    exit_code: int = 0  # what `catenary-hil run` exits with

    @property
    def ok(self) -> bool:
        return self.status == "completed"

    def timing(self) -> dict:
        """Real-time factor and, per step, the CPU time, the FMUs' doStep time, the recording (its FMI
        gets and checks) and the coupling (the exchange's FMI get/set, the loop, writing the rows)."""
        n = max(self.steps, 1)
        fmu = sum(self.fmu_step_s.values())
        return {"steps": self.steps, "simulated_s": self.time_s, "wall_s": self.wall_s,
                "realtime_factor": self.wall_s / self.time_s if self.time_s > 0 else float("nan"),
                "per_step_us": 1e6 * self.wall_s / n, "cpu_per_step_us": 1e6 * self.cpu_s / n,
                "fmu_doStep_us": {r: 1e6 * t / n for r, t in self.fmu_step_s.items()},
                "recording_us": 1e6 * self.record_s / n,
                "coupling_us": 1e6 * (self.wall_s - fmu - self.record_s) / n}


# --- the system: FMU files, ports, parameters ------------------------------------------------

def _fmu_paths(system: System) -> dict[str, Path]:
    """{role: FMU file} of the system, or MasterError saying how to build what is missing."""
    for c in system.components:
        if c.kind not in ("catenary", "pantograph"):
            continue
        if c.fmu is None or not c.fmu.is_file():
            what = f"catenary FMU {c.fmu_name}.fmu" if c.kind == "catenary" else f"pantograph {c.index} FMU"
            raise MasterError(f"{what} not found ({c.fmu}); build it with `catenary-hil build --only {c.fmu_name}`")
    return system.paths()


def _parameters(system: System) -> dict[str, dict]:
    """{role: {parameter: value}} that the master sets on each FMU: the scenario's, and on a
    pantograph which instant its wire input belongs to (the scheme's)."""
    out = {}
    for c in system.components:
        if c.kind == "catenary":
            out[c.role] = dict(c.parameters)
        elif c.kind == "pantograph":
            out[c.role] = {"extrapolate_wire": system.coupling == "jacobi", **c.parameters}
    return out


def _where(role: str) -> str:
    """Where the scenario gives a role's parameters."""
    if role == "catenary":
        return "[catenary]"
    return f"[[pantograph]] {role.removeprefix('pantograph')}" if role.startswith("pantograph") else role


def check_parameters(inst: Instance, params: dict) -> dict:
    """The parameters to set on an opened FMU (see settable_parameters)."""
    return settable_parameters(inst.vars, inst.role, inst.path.name, params)


def settable_parameters(variables: dict, role: str, fmu_name: str, params: dict) -> dict:
    """The parameters to set: `params` less the FMU's build-fixed constants that hold the scenario's
    value already (a native FMU is built for its line and preset). MasterError naming the first
    parameter the FMU (`variables`: name -> fmpy ScalarVariable) does not declare, whose value its
    type refuses, or a constant it fixes to another value."""
    settable = {}
    for name, value in params.items():
        v = variables.get(name)
        if v is not None and v.variability == "constant":
            if not _same(v, value):
                shown = str(v.start) if len(str(v.start)) <= 60 else str(v.start)[:60] + "..."
                raise MasterError(f"{_where(role)} parameter {name} = {_short(value)}: the FMU {fmu_name} "
                                  f"was built with {name} = {shown!r} (a constant of its build); build it for this "
                                  f"value (`catenary-hil build`) or let the run build it", role=role)
            continue
        settable[name] = value
        if v is None or v.causality not in ("parameter", "input"):
            known = sorted(n for n, x in variables.items() if x.causality == "parameter")
            raise MasterError(f"{_where(role)} parameter {name} = {value!r}: the FMU {fmu_name} does not "
                              f"declare a parameter of that name; its parameters: {', '.join(known)}", role=role)
        if not _fits(v.type, value):
            raise MasterError(f"{_where(role)} parameter {name} = {value!r}: the FMU {fmu_name} declares it "
                              f"{v.type}; give a value of that type", role=role)
    return settable


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:60] + "..."


def _same(var, value) -> bool:
    """True when a constant's start is `value` (text for a String, the number to 1e-12 otherwise)."""
    if var.start is None:
        return False
    if var.type == "String":
        return str(var.start) == str(value)
    if var.type == "Boolean":  # fmpy keeps a Boolean start as its XML text
        return isinstance(value, bool) and (str(var.start).lower() in ("true", "1")) == value
    try:
        return math.isclose(float(var.start), float(value), rel_tol=1e-12, abs_tol=0.0)
    except (TypeError, ValueError):
        return False


def _fits(kind: str, value) -> bool:
    """True when `value` is one of an FMI type's values (a whole number for Integer)."""
    if kind == "String":
        return isinstance(value, str)
    if kind == "Boolean":
        return isinstance(value, bool)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    return kind == "Real" or (math.isfinite(value) and float(value) == int(value))


def _check_ports(inst: Instance, table: list) -> None:
    missing = [p.name for p in table if p.causality != "parameter" and p.name not in inst.vars]
    if missing:
        kind = inst.role.rstrip("0123456789")
        raise MasterError(f"{inst.role}: FMU {inst.path.name} lacks the ports {missing[:6]}"
                          f"{'...' if len(missing) > 6 else ''} of fmus.common.ports; it is not a catenary-hil "
                          f"{kind} FMU")


def _open(session: Session, system: System, params: dict[str, dict], notes: list | None = None) -> dict[str, Instance]:
    """Load every FMU and check its ports and the scenario's parameters, before any is instantiated.
    A catenary or pantograph with a port map (or of FMI 3.0) is bound to our ports first
    (orchestrator.cosim.portmap), every failure one line, before any FMU is loaded."""
    bindings = port_bindings(system.components, notes if notes is not None else [])
    try:
        insts = {c.role: session.open(c.role, c.fmu, bindings.get(c.role)) for c in system.components}
    except SessionError as e:
        raise MasterError(str(e)) from None
    for role, inst in insts.items():
        if role in bindings:
            params[role] = bound_parameters(inst, params[role], system.component(role), notes)
        elif role == "catenary" or role.startswith("pantograph"):  # an inserted FMU has ports of its own
            _check_ports(inst, ports.catenary_ports() if role == "catenary" else ports.pantograph_ports())
        if role == "catenary":
            _check_static_start(inst, params[role])
        params[role] = check_parameters(inst, params[role])
    return insts


def port_bindings(components, notes: list) -> dict:
    """{role: portmap.Binding} of the catenary and pantographs (system.Component) that have a port map
    or are FMI 3.0."""
    out, errors = {}, []
    for c in components:
        if c.kind not in ("catenary", "pantograph"):
            continue
        role, path, kind, n = c.role, c.fmu, c.kind, c.n_active
        entries = dict(c.port_map) if c.port_map is not None else None
        try:
            md = describe(role, path)
        except SessionError as e:
            raise MasterError(str(e)) from None
        if not portmap.needs_binding(md, entries):
            continue
        try:
            out[role] = portmap.bind(md, kind, entries or {}, n, _where(role), Path(path).name)
        except portmap.PortMapError as e:
            errors += e.lines
            continue
        notes += [n for n in out[role].notes if n not in notes]
    if errors:
        raise MasterError("\nerror: ".join(errors), role=None)
    return out


def bound_parameters(inst: Instance, params: dict, component: Component, notes: list | None) -> dict:
    """The parameters of a bound FMU: the master's own settings of our ports (preset, step, n_strips,
    line, ...) where the FMU has that port, mapped or by our name, else left out (said in the notes);
    every [*.parameters] entry (`component.given`) by the FMU's own name, checked as for any FMU."""
    ours = portmap.our_ports(component.kind)
    given = component.given
    out, dropped = {}, []
    for name, value in params.items():
        if name in ours and name not in inst.vars and name not in given and not name.endswith(".static_force"):
            dropped.append(name)
            continue
        out[name] = value
    if dropped and notes is not None:
        notes.append(f"{_where(inst.role)}: {inst.path.name} has no port for the master's {', '.join(dropped)} "
                     f"(not in its port map): not set")
    return out


def _check_static_start(inst: Instance, params: dict) -> None:
    """MasterError when the run starts from equilibrium on a catenary FMU that cannot."""
    name = ports.contact(1, "static_force")
    if name in params and name not in inst.vars:
        raise MasterError(f"[run] start = 'equilibrium': the catenary FMU {inst.path.name} ({inst.md.modelName}) does "
                          f"not declare {name} and cannot start from the static equilibrium under the pantographs' "
                          f"uplift; use [run] start = 'rest' with it, or the catenary model 'modal' or 'fe'",
                          role=inst.role)


# --- starting the system ---------------------------------------------------------------------

def _fmi_error(e: FMICallException, inst: Instance, step: int, t: float, phase: str = "") -> MasterError:
    msgs = list(inst.messages)[-5:]
    where = f" during {phase}" if step < 0 else f" at step {step} (t = {t:.6g} s)"
    text = (f"{inst.role} ({inst.path.name}): {e.function} returned {status_name(e.status)}{where}"
            + (": " + " | ".join(msgs) if msgs else " (the FMU logged no message)"))
    return MasterError(text, role=inst.role, step=step, time_s=t, function=e.function, fmu_messages=msgs)


def _start(insts: dict[str, Instance], plan: Plan, exchange: Exchange, params: dict, stop_time: float) -> None:
    """Instantiate and initialise every FMU in plan order, each on the outputs of those before it."""
    for role in plan.order:
        inst, phase = insts[role], "instantiation"
        try:
            inst.instantiate()
            inst.setup(stop_time)
            phase = "setting parameters"
            inst.set_values(params.get(role, {}))
            # the plan's constants (the speed) reach a bound FMU only where it has that port
            inst.set_values({k: v for k, v in exchange.start_inputs(role).items() if k in inst.vars})
            phase = "initialisation"
            inst.enter_initialization()
            inst.exit_initialization()
            exchange.read(role)
        except FMICallException as e:
            err = _fmi_error(e, inst, -1, 0.0, phase)
            raise MasterError(f"the system cannot start: {err}", role=role, function=err.function,
                              fmu_messages=err.fmu_messages) from None
        except NonFinite as e:
            raise MasterError(f"the system cannot start: {role} outputs {', '.join(e.columns)} are not finite "
                              f"after initialisation", role=role) from None


def _warm_up(insts: list[Instance], h: float) -> None:
    """Before the clock starts: one step of every FMU that can save its state, then its state back,
    so one-time costs of the first step (e.g. loading numba kernels) do not hit a deadline."""
    for inst in insts:
        if inst.fmi3 or not getattr(inst.md.coSimulation, "canGetAndSetFMUstate", False):
            continue
        try:
            state = inst.fmu.getFMUstate()
            inst.fmu.doStep(0.0, h)
            inst.fmu.setFMUstate(state)
            inst.fmu.freeFMUstate(state)
        except FMICallException:
            warnings.warn(f"{inst.role}: warm-up step with FMU state failed; the first step may be slow",
                          RuntimeWarning, stacklevel=2)


# --- the run ---------------------------------------------------------------------------------

def run(scenario: Scenario, fmus: dict[str, Path], out: Path | None = None, realtime: bool = False,
        progress: bool | None = None, stop_at_step: int | None = None, inject=None, plan: Plan | None = None,
        overwrite: bool = False, notes: list[str] | tuple = (), record: str = "all") -> RunReport:
    """Run a scenario with the given FMU files ({fmu name: path}) and stream its results into out.

    stop_at_step / inject are for tests: stop (as Ctrl-C would) before step n, or call
    inject(step, instances) before every step (e.g. to feed a NaN). `plan`: a coupling plan other
    than the scenario's own (an FMU inserted; its role's FMU file in `fmus` under the role).
    `overwrite`: replace the results of an earlier run in `out` (else results.FolderError).
    `notes`: said in run.json besides the scenario check's notes. `record`: "all" (every port) or
    "statistics" (schema.columns_for_statistics: what stats.json and spectra.json read, for studies).
    Raises ScenarioError / MasterError before the first step when the system cannot start; after
    that, errors end the run with status 'error' and are reported in the returned RunReport
    (and run.json), with every sample up to the failing step kept.
    """
    if record not in RECORDS:
        raise ValueError(f"record = {record!r}: one of {', '.join(RECORDS)}")
    notes = checked_notes(scenario, notes)
    return run_system(compile_system(scenario, fmus, plan), out=out, realtime=realtime, progress=progress,
                      stop_at_step=stop_at_step, inject=inject, overwrite=overwrite, notes=notes, record=record)


def run_system(system: System, out: Path | None = None, realtime: bool = False, progress: bool | None = None,
               stop_at_step: int | None = None, inject=None, overwrite: bool = False, notes: list[str] | tuple = (),
               record: str = "all") -> RunReport:
    """Run a compiled system (orchestrator.cosim.system) and stream its results into out; `run`'s
    arguments, `notes` said in run.json as they are (the scenario's check is `run`'s)."""
    if record not in RECORDS:
        raise ValueError(f"record = {record!r}: one of {', '.join(RECORDS)}")
    notes = list(notes)
    kernels()  # compiled (or loaded from the cache) before any FMU starts
    with started(system, out, overwrite, notes, meta={"recorded": record},
                 flush_every=20 if realtime else FLUSH_ROWS, record=record) as (started_system, writer):
        return _run_loop(started_system, writer, realtime, progress, StopRequest(stop_at_step), inject, notes)


RECORDS = ("all", "statistics")


@contextlib.contextmanager
def started(system: System, out: Path | None, overwrite: bool, notes: list, meta: dict | None = None,
            flush_every: int = 500, record: str = "all"):
    """The started system of a run and the writer of its results folder (None without `out`):
    the folder claimed before any FMU is loaded, the FMUs freed and the folder released after.
    `record`: the recorded columns (run's `record`); `meta` adds to run.json."""
    _fmu_paths(system)
    claim = results_mod.Claim(out, overwrite) if out is not None else None  # before any FMU is loaded
    try:
        with Session() as session:
            running = _Running.start(system, session, notes, record, reads=claim is not None)
            writer = None
            if claim is not None:
                writer = results_mod.ResultsWriter(claim, running.recorder.columns, running.recorder.units,
                                                   {**running.meta(notes), **(meta or {})}, flush_every=flush_every)
            with writer if writer is not None else contextlib.nullcontext():
                yield running, writer
    finally:
        if claim is not None:
            claim.release()


@dataclass
class _Running:
    """The started system of one run: the compiled system, the plan bound to the instances, what is
    recorded and the compiled loop stepping and recording it."""

    system: System
    exchange: Exchange
    recorder: Recorder
    stepper: Stepper

    @classmethod
    def start(cls, system: System, session: Session, notes: list | None = None, record: str = "all",
              reads: bool = True) -> "_Running":
        """Load, check, instantiate and initialise every FMU, then the first exchange. `reads`: read
        the recorded ports (a run without a results folder reads none)."""
        plan = system.plan
        params = _parameters(system)
        given = {r: {**params.get(r, {}), **plan.constants.get(r, {})} for r in plan.order}
        insts = _open(session, system, given, notes)
        plan = second_wire_plan(system, plan, {r: set(i.vars) for r, i in insts.items()})
        # a bound FMU gets only the master's settings it has a port for (bound_parameters)
        params = {r: {k: v for k, v in p.items() if insts[r].binding is None or k in given[r]}
                  for r, p in params.items()}
        exchange = Exchange(plan, insts)
        _start(insts, plan, exchange, params, system.clock.stop_time)
        start_exchange(system.coupling, exchange)
        n_strips = {c.role: c.n_active for c in system.components if c.kind == "pantograph"}
        # an inserted FMU with strip ports: its n_strips setting says how many are recorded
        n_strips.update({r: int(c["n_strips"]) for r, c in plan.constants.items()
                         if r not in n_strips and "n_strips" in c})
        recorder = Recorder(exchange.instances, len(system.contacts), n_strips,
                            _recorded(system, plan, exchange.instances, n_strips, record))
        return cls(system, exchange, recorder, Stepper(exchange, system.coupling, recorder, reads))

    def meta(self, notes: list) -> dict:
        sy, clock = self.system, self.system.clock
        return {"scenario": dict(sy.scenario), "scenario_file": sy.source,
                "fmus": {i.role: {"file": str(i.path), "guid": i.md.guid, "model": i.md.modelName,
                                  "generation_tool": i.md.generationTool} for i in self.exchange.instances},
                "coupling": sy.coupling, "step_s": clock.step_s, "n_steps": clock.n_steps,
                "speed_m_s": clock.speed_m_s,
                "contacts": [{"k": k, "pantograph": p, "strip": st, "offset_m": off}
                             for k, (p, st, off) in enumerate(sy.contacts, 1)],
                "links": [vars(lk) for lk in self.exchange.plan.links], "notes": notes,
                **_route_meta(sy, self.exchange.plan)}


def _recorded(system: System, plan: Plan, instances: list, n_strips: dict, record: str) -> list[str] | None:
    """The columns a run records (Recorder's `only`; None: every port): under "statistics" those the
    statistics read; else every port but the second wire's where it is not linked (a single line)."""
    n = len(system.contacts)
    if record == "statistics":
        return schema.columns_for_statistics({"contacts": [{"k": k, "pantograph": p, "strip": s} for k, (p, s, _)
                                                           in enumerate(system.contacts, 1)],
                                              "second_wire": has_second_wire(plan), "scenario": dict(system.scenario),
                                              "route": system.route_name is not None})
    opt = wire2_ports()
    if not any(n in opt for i in instances for n in i.vars):
        return None
    linked = {(lk.source, lk.output) for lk in plan.links} | {(lk.target, lk.input) for lk in plan.links}
    return [schema.column(i.role, name) for i in instances for name in recorded_ports(i, n, n_strips.get(i.role, 0))
            if name not in opt or (i.role, name) in linked]


def has_second_wire(plan: Plan) -> bool:
    """Whether the plan carries the second contact wire (coupling.second_wire linked it)."""
    return any(lk.output in wire2_ports() for lk in plan.links)


def _route_meta(system: System, plan: Plan) -> dict:
    """run.json's `route` (schema.route_layout) on a route and `second_wire` when it is linked."""
    out = {"route": system.route_layout} if system.route_layout is not None else {}
    return {**out, "second_wire": True} if has_second_wire(plan) else out


def second_wire_plan(system: System, plan: Plan, declared: dict[str, set]) -> Plan:
    """The plan with the second contact wire linked (coupling.second_wire) when the system's route
    has overlaps; MasterError naming the FMU and the port when one of the chain lacks it (a
    third-party single-wire pantograph, the HIL rig): its strip would pass through the second wire."""
    overlaps = system.overlaps
    try:
        return second_wire(plan, declared, bool(overlaps))
    except SecondWireMissing as e:
        _, a, b = overlaps[0]
        raise MasterError(f"{e.role} does not declare port {e.port}: route {system.route_name!r} has {len(overlaps)} "
                          f"overlap(s) (the first {a:g} - {b:g} m) where a strip touches two contact wires, each "
                          f"with its own contact (fmus/common/ports.py: contact[k].z2/vz2/force2, "
                          f"strip[s].z_wire2/vz_wire2/force2); run it on a line or a route without overlaps, or "
                          f"with an FMU that declares them", role=e.role) from None


@dataclass
class End:
    """How a loop ended: status, why, the steps done and the exit code of `catenary-hil run`."""

    status: str
    reason: str
    steps: int
    exit_code: int = 0

    @classmethod
    def interrupted(cls, why: str, step: int, h: float, exit_code: int) -> "End":
        return cls("interrupted", f"interrupted by {why} before step {step} at t = {step * h:.6g} s; "
                   f"{step} steps kept", step, exit_code)

    @classmethod
    def non_finite(cls, columns: list[str], step: int, h: float) -> "End":
        return cls("error", f"non-finite value in {', '.join(columns[:5])} at t = {(step + 1) * h:.6g} s "
                   f"(step {step}); samples up to t = {step * h:.6g} s are kept", step, 1)

    @classmethod
    def fmi_error(cls, e: FMICallException, inst: Instance, step: int, h: float) -> "End":
        return cls("error", str(_fmi_error(e, inst, step, step * h)), step, 1)

    @classmethod
    def write_error(cls, e: Exception, step: int, h: float) -> "End":
        return cls("error", f"{e} at step {step} (t = {step * h:.6g} s); the rows written before are kept", step, 1)


def _ended(fail, step: int, h: float) -> End:
    """How the loop ended on a stepper.Failure at `step`."""
    if fail.columns:
        return End.non_finite(list(fail.columns), step, h)
    return End.fmi_error(FMICallException(function=fail.function, status=fail.status), fail.instance, step, h)


def _loop(system: _Running, writer, clock, bar: Progress, stop: StopRequest, inject, one_by_one: bool) -> End:
    """Step the system to the end of the scenario, or until it must stop: blocks of about BLOCK_S of
    wall time (one step each when `one_by_one`). Rows are written in batches of FLUSH_ROWS (and at
    least every FLUSH_S), one by one when `one_by_one`, and all of them before the loop returns."""
    clock_, stepper = system.system.clock, system.stepper
    h, n, every = clock_.step_s, clock_.n_steps, clock_.record_every
    cap = 1 if one_by_one else FLUSH_ROWS
    rows = np.empty((cap + 1, len(system.recorder.columns)))  # + the last step's row off the record_every grid
    state = {"filled": 0, "written": time.monotonic()}

    def write() -> None:
        k = state["filled"]
        if writer is not None and k:
            if one_by_one:
                writer.append(rows[0])
            else:
                writer.append_columns(rows[:k].T)
        state["filled"], state["written"] = 0, time.monotonic()

    step, size = 0, 64
    try:
        fail = stepper.record(rows, 0)
        if fail is not None:
            return _ended(fail, 0, h)
        state["filled"] = 1
        clock.start()
        while step < n:
            if state["filled"] >= cap or time.monotonic() - state["written"] > FLUSH_S:
                write()
            why = stop.requested(step)
            if why:
                write()
                return End.interrupted(why, step, h, stop.exit_code)
            if inject is not None:
                inject(step, system.exchange.instances)
            # at most the rows the buffer has room for: recorded steps s + 1 = every, 2 every, ... in the block
            room = (step // every + cap - state["filled"] + 1) * every - 1 - step
            m = min(1 if one_by_one else size, room, n - step)
            if stop.stop_at_step is not None:
                m = min(m, stop.stop_at_step - step)
            clock.begin_step()
            t0 = time.perf_counter()
            done, k, fail = stepper.run(step, m, h, every, n - 1, rows, state["filled"])
            elapsed = time.perf_counter() - t0
            clock.end_step(step)
            state["filled"] += k
            step += done
            bar.update(step)
            if fail is not None:
                write()
                return _ended(fail, step, h)
            size = max(1, int(BLOCK_S * m / max(elapsed, 1e-9)))
        write()
        return End("completed", "", n)
    except results_mod.WriteError as e:
        return End.write_error(e, step, h)


def _run_loop(system: _Running, writer, realtime: bool, progress, stop: StopRequest, inject, notes) -> RunReport:
    """The loop with its clock, progress bar and stop signals; then the report and run.json."""
    ck, insts = system.system.clock, system.exchange.instances
    if realtime:
        _warm_up(insts, ck.step_s)
    clock = RealTimeClock(ck.step_s, ck.n_steps) if realtime else NoClock()
    bar = Progress(progress, system.system.name, ck.speed_kmh, ck.step_s, ck.n_steps)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        with stop:
            end = _loop(system, writer, clock, bar, stop, inject, realtime or inject is not None)
    finally:
        bar.close()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    x_now = float(ck.x_start_m + ck.speed_m_s * end.steps * ck.step_s)  # an FMU in error may refuse further calls
    report = RunReport(status=end.status, steps=end.steps, time_s=end.steps * ck.step_s, x_train_m=x_now, wall_s=wall,
                       reason=end.reason, out=writer.folder if writer is not None else None,
                       fmu_step_s=system.stepper.step_s, record_s=system.stepper.record_s, cpu_s=cpu,
                       realtime=clock.report(end.steps), notes=notes, exit_code=end.exit_code,
                       fmu_warnings={i.role: list(i.warnings) for i in insts if i.warnings})
    if writer is not None:
        record_end(writer, report)
    return report


def record_end(writer, report: RunReport) -> None:
    """Finish the results of a run as its report says it ended (run.json, the CSV export)."""
    writer.finish(report.status, stopped_at={"step": report.steps, "time_s": report.time_s,
                                             "x_train_m": report.x_train_m},
                  reason=report.reason, wall_s=report.wall_s, timing=report.timing(), realtime=report.realtime,
                  fmu_warnings=report.fmu_warnings)


def initial_values(system: System) -> dict[str, float]:
    """Every recorded value at t = 0 after the master's initialisation and first exchange
    ('<role>.<port>': value), e.g. the coupled inputs an SSP export starts from."""
    with tempfile.TemporaryDirectory(prefix="cathil-init-") as d:
        run_system(system, out=Path(d), stop_at_step=0, progress=False, overwrite=True)
        row = results_mod.read(d)[0]
    return {name: float(row[name]) for name in row.dtype.names}
