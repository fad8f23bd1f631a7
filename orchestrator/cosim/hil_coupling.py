"""The HIL study's runs: the rig inserted into the master's coupling plan by its ports, and the two
halves of the open loop.

`couple(system, fmus, rig)` runs one pantograph against the catenary of a compiled system
(orchestrator.cosim.system) through the co-simulation master (master.run_system): directly (rig None), or with the hil_rig FMU spliced into the
catenary-pantograph links by `rig_plan` (Plan.insert with `rig_routes`, derived from
fmus.common.ports.rig_connections(), plus the two links the rig adds: x_train in, the lateral
contact position out). The master steps catenary, rig, pantograph Gauss-Seidel and knows nothing
of the rig but its ports; on a route with overlaps it links the second wire through the rig as it
does to a pantograph (the rig's `ports.rig_wire2_ports()`: both wires in, a force per wire out, one
surface to the pantograph). The record is read back from the run's results (`Record`).
The rig FMU is the system's `[rig] model` (fmus/registry.py): the pythonfmu rig, or the native
rig built for the rig parameters of the run (`rig_fmu`; one build per distinct table, cached).
`catenary_alone` and `pantograph_on_rig` are the open loop's halves (a recorded force played to
the catenary, a recorded wire to the pantograph on the rig), through the master's FMU sessions.
orchestrator/study/hil.py is the study.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from fmus import registry
from fmus.common import ports
from fmus.common.timestep import step_count
from ..analysis import results, schema
from . import master
from .coupling import Link, Plan
from ..scenario import ScenarioError
from .session import Session
from .system import Component, System

RIG = schema.RIG
IDENTIFIED = ("frequency", "damping", "delay")  # the rig FMU's identified.* outputs
RUNAWAY = "the loop runs away"  # how the rig's stability observer begins its reason


class HilError(RuntimeError):
    """A HIL study that cannot run or had to stop; the message names the FMU, the call and the reason."""


@dataclass
class Record:
    """One case's record: time (s), contact point 1 position (m), pantograph contact force (N, its strips'
    sum), contact point displacement (m, pantograph strip 1 height), force the catenary received (N)."""
    time: np.ndarray
    x: np.ndarray
    force: np.ndarray
    z: np.ndarray
    force_catenary: np.ndarray  # on both wires where the second is linked (a route with overlaps)
    status: str
    reason: str = ""
    cell_max_N: float = float("nan")  # largest |force| in a load cell, with the rig
    accel_max: float = float("nan")  # largest |acceleration| of a shoe (m/s2), from its velocity
    energy_real: np.ndarray | None = None  # J: work of the pantograph on the shoes since the start (rig only)
    energy_virtual: np.ndarray | None = None  # J: work of the rig's forces on the catenary since the start
    stable: bool = True  # false when the rig's stability observer found the loop running away
    identified: dict | None = None  # the servo the rig identified: {name: value, name_std: value}
    force_catenary2: np.ndarray | None = None  # N: of force_catenary, the part on the second wire (where linked)


# --- the rig in the coupling plan ---------------------------------------------------------------
def rig_routes(ks: list[int], pantograph: str = "pantograph", rig: str = RIG):
    """The rig's insertion as splices of the direct coupling: (direct link, rig input, rig output) for
    each link catenary <-> pantograph that the rig cuts, and the links the rig adds (x_train in, the
    lateral position out), as (source, output, target, input). `ks[s - 1]` is the catenary contact
    point strip s touches. Derived from fmus.common.ports.rig_connections()."""
    ns = len(ks)
    conn = ports.rig_connections(ns)
    cat_to_rig = {inp: out for src, out, dst, inp in conn if (src, dst) == ("catenary", "rig")}  # rig in <- cat out
    rig_to_pan = {inp: out for src, out, dst, inp in conn if (src, dst) == ("rig", "pantograph")}  # pan in <- rig out
    pan_to_rig = {out: inp for src, out, dst, inp in conn if (src, dst) == ("pantograph", "rig")}  # pan out -> rig in
    rig_to_cat = {inp: out for src, out, dst, inp in conn if (src, dst) == ("rig", "catenary")}  # cat in <- rig out

    def k_of(name):  # contact[s].field on the catenary side -> contact[k_s].field
        s = int(name[name.index("[") + 1:name.index("]")])
        return ports.contact(ks[s - 1], name.split(".", 1)[1])

    routes = []
    for s in range(1, ns + 1):
        for wire in ("z_wire", "vz_wire"):
            rig_in = ports.strip(s, wire)
            routes.append((("catenary", k_of(cat_to_rig[rig_in]), pantograph, ports.strip(s, wire)), rig_in,
                           rig_to_pan[ports.strip(s, wire)]))
        force, cat_in = ports.strip(s, "force"), ports.contact(s, "force")
        routes.append(((pantograph, force, "catenary", k_of(cat_in)), pan_to_rig[force], rig_to_cat[cat_in]))
    added = [(src, out, rig if dst == "rig" else pantograph, inp) for src, out, dst, inp in conn
             if (src, dst) == ("catenary", "rig") and out == "x_train"]
    added += [(rig, out, pantograph, inp) for inp, out in rig_to_pan.items() if inp.endswith(".y_wire")]
    return routes, added


def rig_model(system) -> registry.Model:
    """The rig model a System (or Scenario) picks (`[rig] model`, a rig word of fmus/registry.py)."""
    return registry.model("rig", system.rig_model)


def rig_fmu(system: System, fmus: dict[str, Path], rig: dict) -> Path:
    """The rig FMU that runs `system` with parameters `rig`: the pythonfmu rig as built (`fmus`, by its
    FMU name); a native rig built for the parameters its build fixes (rig_settings; cached by them,
    fmus.build.ensure). A native build that refuses a parameter is a ScenarioError naming it."""
    m = rig_model(system)
    if not m.is_native:
        return Path(fmus[m.fmu])
    from fmus import build
    try:
        return build.ensure([m.fmu], build.fmu_dir(), m.build_options(system, rig_settings(system, rig)))[m.fmu]
    except build.BuildError as e:
        raise ScenarioError(f"[rig] model = {m.word!r}: cannot build {m.fmu}: {e}") from None


def rig_settings(system: System, rig: dict) -> dict:
    """The rig FMU's parameters: its pantograph's strip count, the span of the system's line for the
    stagger (unless the rig table sets span_length), the pantograph's contact_stiffness where the
    scenario sets it (the rig's two-wire contact law must be the pantograph's), then `rig`."""
    span = {} if "span_length" in rig else {"span_length": system.span_length_m}
    comp = _pantograph(system)
    kp = {"contact_stiffness": comp.parameters["contact_stiffness"]} if "contact_stiffness" in comp.parameters else {}
    return {"n_strips": int(comp.n_active), **span, **kp, **rig}


def rest_force(system: System) -> float:
    """The force per strip the system's pantograph 1 presses with at rest (N): its FMU initialised
    alone on a wire at rest, as the master initialises it. The master starts the rig before the
    pantograph, so the rig's cells are given it (`start_force`) to start loaded."""
    comp = _pantograph(system)
    ns, ck = int(comp.n_active), system.clock
    params = {"extrapolate_wire": system.coupling == "jacobi", **comp.parameters}
    inputs = {"speed": ck.speed_m_s,
              **{ports.strip(s, w): 0.0 for s in range(1, ns + 1) for w in ("z_wire", "vz_wire")}}
    with Session() as session:
        pan, params = _open(session, comp, params)
        _start(pan, params, {k: v for k, v in inputs.items() if k in pan.vars}, ck.step_s, ck.n_steps)
        try:
            f = pan.block([ports.strip(s, "force") for s in range(1, ns + 1)]).get()
        except FMICallException as e:
            raise _failed(pan, e) from None
    return float(np.mean(f))


def check_sample_rate(step_s: float, rig: dict) -> None:
    """The communication step `step_s` must be a whole number of rig samples; said before the first
    step (ScenarioError, which `run` and `hil` turn into their one error line)."""
    rate = rig.get("sample_rate", 2000.0)
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 < rate < math.inf:
        return  # the FMU's own rule names it
    try:
        step_count(step_s, 1.0 / rate)
    except ValueError:
        raise ScenarioError(f"[rig] sample_rate = {rate!r} Hz: the scenario's step [run] step_s = {step_s:g} s must be "
                       f"a whole number of rig samples (1 / sample_rate = {1.0 / rate:.6g} s); set [rig] sample_rate to "
                       f"a multiple of {1.0 / step_s:g} Hz")


def rig_plan(system: System, rig: dict, pantograph_inputs: set[str]) -> Plan:
    """The system's plan with the rig inserted after the catenary (one pantograph). An added link
    to an input the pantograph FMU does not declare (`pantograph_inputs`) is left out."""
    pan = schema.role("pantograph", 1)
    ks = [k for k, (p, _, _) in enumerate(system.contacts, 1) if p == 1]
    routes, added = rig_routes(ks, pantograph=pan)
    plan = system.plan.insert(
        RIG, after=schema.CATENARY, routes=[(Link(*lk), i, o) for lk, i, o in routes],
        constants={"speed": system.clock.speed_m_s, **rig_settings(system, rig)})
    extra = tuple(Link(*lk) for lk in added if lk[2] != pan or lk[3] in pantograph_inputs)
    return replace(plan, links=plan.links + extra)


def with_rig(system: System, fmus: dict[str, Path], rig: dict) -> System:
    """The system with the rig (parameters `rig`) between the catenary and pantograph 1; `fmus`
    holds the rig FMU under its FMU name."""
    check_sample_rate(system.clock.step_s, rig)
    if "start_force" not in rig:
        rig = {**rig, "start_force": rest_force(system)}
    plan = rig_plan(system, rig, {n for n, v in _pantograph_vars(system).items() if v.causality == "input"})
    return system.with_plan(plan, (Component(RIG, RIG, rig_fmu(system, fmus, rig), rig_model(system).fmu,
                                             MappingProxyType({})),))


def _pantograph(system: System) -> Component:
    return system.component(schema.role("pantograph", 1))


def _binding(comp: Component):
    """The port map binding of a catenary or pantograph of another tool (master.port_bindings), or None."""
    try:
        return master.port_bindings([comp], []).get(comp.role)
    except master.MasterError as e:
        raise HilError(str(e)) from None


def _pantograph_vars(system: System) -> dict:
    """Pantograph 1's variables by the master's names: ours where a port map binds them."""
    comp = _pantograph(system)
    binding = _binding(comp)
    if binding is not None:
        return binding.vars
    return {v.name: v for v in read_model_description(str(comp.fmu)).modelVariables}


def check_rig(system: System, fmus: dict[str, Path], rig: dict) -> None:
    """Refuse rig parameters the system's rig FMU (its default build, in `fmus`) does not declare,
    before any run starts; a native build declares those it fixes as constants."""
    md = read_model_description(str(fmus[rig_model(system).fmu]))
    known = {v.name for v in md.modelVariables
             if v.causality == "parameter" or (v.causality == "local" and v.variability == "constant")}
    unknown = sorted(set(rig) - known)
    if unknown:
        raise HilError(f"[rig] {', '.join(unknown)}: not a parameter of the hil_rig FMU; known: "
                       f"{', '.join(sorted(known))}")


# --- one coupled case through the master ----------------------------------------------------------
def couple(system: System, fmus: dict[str, Path], rig: dict | None = None, out: Path | None = None,
           notes: list | tuple = ()) -> Record:
    """Run `system` (one pantograph) through the master; with `rig` (hil_rig FMU parameters) the rig
    sits between the catenary and the pantograph (`fmus` holds the rig FMU). A rig safety stop or an
    FMU error ends the run: status 'error' with the master's reason (the FMU's message), the samples
    so far kept. A system that cannot start (a rig parameter the FMU refuses) raises HilError. `out`:
    the run's results folder (results, run.json) kept there; else a temporary one. `notes`: the
    scenario check's, said in run.json."""
    n_pan = sum(c.kind == "pantograph" for c in system.components)
    if n_pan != 1:
        raise HilError(f"scenario {system.name!r} has {n_pan} pantographs; a HIL rig tests one")
    ns = int(_pantograph(system).n_active)
    system = system if rig is None else with_rig(system, fmus, rig)
    with (contextlib.nullcontext(str(out)) if out is not None else tempfile.TemporaryDirectory(prefix="cathil-hil-")) \
            as d:
        try:
            rep = master.run_system(system, out=Path(d), progress=False, overwrite=True, notes=notes)
        except master.MasterError as e:
            raise HilError(str(e)) from None
        meta = results.read_meta(d)
        cols = schema.pantograph_columns(meta, 1)
        ks = [c["k"] for c in meta["contacts"] if c["pantograph"] == 1]
        wire2 = bool(meta.get("second_wire"))
        names = [schema.TIME, cols["x"], *cols["force"], schema.column("pantograph", ports.strip(1, "z"), 1),
                 *[schema.contact_column(k, "force") for k in ks]]
        names += cols.get("force2", []) + ([schema.contact_column(k, "force2") for k in ks] if wire2 else [])
        if rig is not None:
            names += [f"{RIG}.load_cell[{s}].force" for s in range(1, ns + 1)]
            names += [f"{RIG}.{ports.contact(s, 'vz')}" for s in range(1, ns + 1)]
            names += [f"{RIG}.interface[{s}].energy_{w}" for s in range(1, ns + 1) for w in ("real", "virtual")]
            names += [f"{RIG}.loop.stable"] + [f"{RIG}.identified.{n}{sd}" for n in IDENTIFIED for sd in ("", "_std")]
        data = results.read(d, list(dict.fromkeys(names)))
    force = sum(data[c] for c in cols["force"] + cols.get("force2", []))
    fc2 = sum(data[schema.contact_column(k, "force2")] for k in ks) if wire2 else None
    fc = sum(data[schema.contact_column(k, "force")] for k in ks) + (0.0 if fc2 is None else fc2)
    cell_max = acc_max = float("nan")
    if rig is not None and len(data) > 1:
        cell_max = float(max(np.max(np.abs(data[f"{RIG}.load_cell[{s}].force"][1:])) for s in range(1, ns + 1)))
        acc_max = float(max(np.max(np.abs(np.diff(data[f"{RIG}.{ports.contact(s, 'vz')}"]))) for s in range(1, ns + 1))
                        / system.clock.step_s)
    rec = Record(data[schema.TIME], data[cols["x"]], force, data[schema.column("pantograph", ports.strip(1, "z"), 1)],
                 fc, rep.status, rep.reason, cell_max, acc_max, force_catenary2=fc2)
    if rig is not None and len(data):
        rec.energy_real = sum(np.asarray(data[f"{RIG}.interface[{s}].energy_real"]) for s in range(1, ns + 1))
        rec.energy_virtual = sum(np.asarray(data[f"{RIG}.interface[{s}].energy_virtual"]) for s in range(1, ns + 1))
        rec.stable = bool(np.all(np.asarray(data[f"{RIG}.loop.stable"]))) and RUNAWAY not in rep.reason
        if float(data[f"{RIG}.identified.frequency"][0]) > 0:
            rec.identified = {f"{n}{sd}": float(data[f"{RIG}.identified.{n}{sd}"][0])
                              for n in IDENTIFIED for sd in ("", "_std")}
    return rec


# --- the open loop's halves ---------------------------------------------------------------------
def _open(session: Session, comp: Component, params: dict):
    """Open a component's FMU as the master does: another tool's FMU (a port map, FMI 3.0) through its
    binding, by our port names in SI units, with the master's parameters it has a port for."""
    binding = _binding(comp)
    inst = session.open(comp.role, comp.fmu, binding)
    if binding is not None:
        params = master.bound_parameters(inst, params, comp, None)
    return inst, params


def check_pantograph(system: System) -> None:
    """The study reads the contact point displacement as pantograph 1's strip 1 height: a pantograph
    FMU of another tool must give it (mapped or by our name). HilError naming the port otherwise."""
    name = ports.strip(1, "z")
    if name not in _pantograph_vars(system):
        path = _pantograph(system).fmu
        raise HilError(f"[[pantograph]] 1 fmu = {str(path)!r}: the HIL study reads the contact point displacement from "
                       f"our port {name!r}, which {path.name} does not give; map it in [pantograph.ports] "
                       f"(\"{name}\" = \"<their head height>\")")


def _start(inst, params: dict, inputs: dict, h: float, n_steps: int) -> None:
    try:
        inst.instantiate()
        inst.setup(n_steps * h)
        inst.set_values({k: v for k, v in params.items() if k in inst.vars})
        inst.set_values(inputs)
        inst.enter_initialization()
        inst.exit_initialization()
    except FMICallException as e:
        raise HilError(f"{inst.role} ({inst.path.name}): {e.function} failed during initialisation"
                       + (": " + " | ".join(list(inst.messages)[-3:]) if inst.messages else "")) from None


def _failed(inst, e: FMICallException) -> HilError:
    return HilError(f"open loop: {inst.role} ({inst.path.name}): {e.function} failed: "
                    f"{' | '.join(list(inst.messages)[-3:])}")


def catenary_alone(system: System, force: np.ndarray):
    """The catenary driven by a recorded force (force[k] held over step k, N, one strip): its wire
    height and rate at the contact point after each step (z[k] at t_k, z[0] the start), the contact
    point position and x_train."""
    ck = system.clock
    h, n_steps, v = ck.step_s, ck.n_steps, ck.speed_m_s
    with Session() as session:
        comp = system.component(schema.CATENARY)
        cat, params = _open(session, comp, dict(comp.parameters))
        inputs = {"speed": v, ports.contact(1, "force"): 0.0}
        _start(cat, params, {k: val for k, val in inputs.items() if k in cat.vars}, h, n_steps)
        b_zv = cat.block([ports.contact(1, "z"), ports.contact(1, "vz")])
        b_x = cat.block([ports.contact(1, "x"), "x_train"])
        b_f = cat.block([ports.contact(1, "force")])
        z, vz, x, xt = (np.empty(n_steps + 1) for _ in range(4))
        try:
            z[0], vz[0] = b_zv.get()
            x[0], xt[0] = b_x.get()
            for k in range(n_steps):
                b_f.set([float(force[k])])
                cat.do_step(k * h, h)
                z[k + 1], vz[k + 1] = b_zv.get()
                x[k + 1], xt[k + 1] = b_x.get()
        except FMICallException as e:
            raise _failed(cat, e) from None
    return z, vz, x, xt


def pantograph_on_rig(system: System, fmus: dict[str, Path], z: np.ndarray, vz: np.ndarray, xt: np.ndarray,
                      rig: dict | None):
    """The pantograph (on the rig when `rig` is given) driven by a recorded wire (z[k+1] over step k,
    as the catenary gives it in the coupled run): (force the catenary would get, pantograph contact
    force, strip 1 height), one value per step boundary."""
    ck, comp = system.clock, _pantograph(system)
    h, n_steps, v = ck.step_s, ck.n_steps, ck.speed_m_s

    def vrs(inst, names):
        return [inst.vars[n].valueReference for n in names]

    if rig is not None and "start_force" not in rig:
        rig = {**rig, "start_force": rest_force(system)}
    with Session() as session:
        pan, params = _open(session, comp, {"extrapolate_wire": False, **comp.parameters, "n_strips": 1})
        r = session.open(RIG, rig_fmu(system, fmus, rig)) if rig is not None else None
        current = pan
        try:
            wire0 = [z[0], vz[0]]
            if r is not None:
                current = r
                _start(r, {**rig_settings(system, rig), "n_strips": 1},
                       {"speed": v, "x_train": xt[0], ports.strip(1, "z_wire"): z[0], ports.strip(1, "vz_wire"): vz[0]},
                       h, n_steps)
                r_in = vrs(r, ["x_train", ports.strip(1, "z_wire"), ports.strip(1, "vz_wire")])
                r_fc, r_f = vrs(r, [ports.contact(1, "force")]), vrs(r, [ports.strip(1, "force")])
                r_zv, r_y = vrs(r, [ports.contact(1, "z"), ports.contact(1, "vz")]), vrs(r, [ports.contact(1, "y")])
                wire0 = r.fmu.getReal(r_zv)
            current = pan
            inputs = {"speed": v, ports.strip(1, "z_wire"): wire0[0], ports.strip(1, "vz_wire"): wire0[1]}
            _start(pan, params, {k: val for k, val in inputs.items() if k in pan.vars}, h, n_steps)
            # by our port names in SI units: a port map's conversions are the blocks'
            p_zv = pan.block([ports.strip(1, "z_wire"), ports.strip(1, "vz_wire")])
            p_f, p_z = pan.block([ports.strip(1, "force")]), pan.block([ports.strip(1, "z")])
            p_y = pan.block([ports.strip(1, "y_wire")]) if ports.strip(1, "y_wire") in pan.vars else None
            f_cat, f_pan, zc = (np.empty(n_steps + 1) for _ in range(3))
            fp = list(p_f.get())
            if r is not None:
                r.fmu.setReal(r_fc, fp)
                f_cat[0] = r.fmu.getReal(r_f)[0]
            else:
                f_cat[0] = fp[0]
            f_pan[0], zc[0] = fp[0], p_z.get()[0]
            for k in range(n_steps):
                wire = [z[k + 1], vz[k + 1]]
                if r is not None:
                    current = r
                    r.fmu.setReal(r_in, [xt[k + 1], *wire])
                    r.fmu.setReal(r_fc, fp)
                    r.do_step(k * h, h)
                    wire = r.fmu.getReal(r_zv)
                    if p_y is not None:
                        p_y.set(r.fmu.getReal(r_y))
                current = pan
                p_zv.set(wire)
                pan.do_step(k * h, h)
                fp = list(p_f.get())
                f_cat[k + 1] = r.fmu.getReal(r_f)[0] if r is not None else fp[0]
                f_pan[k + 1], zc[k + 1] = fp[0], p_z.get()[0]
        except FMICallException as e:
            raise _failed(current, e) from None
    return f_cat, f_pan, zc
