"""FMI 2.0 co-simulation glue shared by every pythonfmu FMU of catenary-hil.

This module is the only place that knows how pythonfmu calls a slave. A model's `fmu.py`
subclasses `PortSlave`, lists its ports and implements a few small hooks; everything FMI is
done here, once: variable registration (value references in port order), start values, the
`variability`/`initial` rules of fmus/common/ports.py (fmi_variability, fmi_initial), units with
their SI base units, min/max, the model structure (no output has direct feedthrough; calculated
outputs are initial unknowns), the call-order state machine, argument checks (NaN/inf, ranges,
types, fixed parameters after initialisation, outputs not settable, finite times, a communication
step a multiple of `step` of at most ports.MAX_SUBSTEPS internal steps, `step` >= ports.MIN_STEP),
logging, and the FMU state (fmus/common/fmu_state.py: parsed and checked, never unpickled).

Hooks a subclass implements
---------------------------
``PORTS: list[Port]`` (class attribute)
    The FMI variables, in value-reference order (e.g. ``catenary_ports() + [own parameters]``).
``model_identifier: str`` (class attribute)
    The FMU's model identifier (default: the class name).
``setup(self) -> None``
    Called once when initialisation ends (fmi2ExitInitializationMode): build the model from the
    parameter values and write the outputs for the start time. Heavy work (assembly, numba
    warm-up: load the kernels here, not in the first doStep) belongs here, never in ``__init__``
    (pythonfmu instantiates the slave at build time).
``step(self, t, dt, n_sub) -> None``
    One communication step from ``t`` to ``t + dt``: read inputs, advance ``n_sub`` internal
    steps of the ``step`` parameter (``n_sub = 1`` when the FMU has no ``step`` parameter),
    write outputs.
``finish(self) -> None``
    Called in fmi2Terminate after step mode (e.g. a summary in the log).
``get_model_state(self)`` / ``set_model_state(self, state)``
    Everything that evolves in time and is not a port value, as {name: numpy array or
    float/int/bool}. Default: ``self.model.get_state()`` / ``self.model.set_state(state)``
    when the slave keeps its model in ``self.model``. A restored state is first checked against
    the current model's (same names, dtypes, shapes; finite floats) and against the fixed
    parameters it was saved with.
``check_model_state(self, state) -> None``
    Raise on values of a restored model state the model could not have reached (indices its
    kernels use unchecked, positions, velocities, forces, counters beyond their physical bounds,
    a clock that disagrees with the FMU's). ``self.restoring`` (fmu_state.Restoring) holds the
    state's port values and its time since the start meanwhile. Default: no further check. The
    base has already checked the state's times against the run's range (fmu_state.check_times).

What the subclass uses
----------------------
``self.values[name]``       current value of any port (read inputs/parameters, write outputs).
``self.is_set(name)``       True when the importer set this variable (e.g. a line override).
``self.overrides(names=None)``  {name: value} of the parameters the importer set.
``self.start_time``         start time from fmi2SetupExperiment (0.0 when not given).
``self.log_info(msg)``      a log message with status OK (shown with debug logging on).
``self.log_warning(msg)``   a log message with status warning (always delivered).
Raise any exception (``FmuError`` or ``ValueError`` with a message naming parameter, value and
rule) from a hook: the base logs "<function> failed: <message>" with status error and returns
the failure to the importer.

Example::

    from ..common.fmi import PortSlave
    from ..common.ports import Port, pantograph_ports

    class Pantograph(PortSlave):
        PORTS = pantograph_ports() + [Port("static_force", "parameter", "Real", "N", 120.0, "static uplift")]
        model_identifier = "pantograph"
        description = "lumped pantograph"

        def setup(self):
            self.model = Model(static_force=self.values["static_force"], step=self.values["step"])
            self.values["strip[1].force"] = self.model.force

        def step(self, t, dt, n_sub):
            f = self.model.advance(self.values["strip[1].z_wire"], n_sub)
            self.values["strip[1].force"] = f

Class attributes pythonfmu reads: ``description``, ``author`` (default "catenary-hil"),
``default_experiment`` (pythonfmu.default_experiment.DefaultExperiment). A slave that keeps its
model in ``self.model`` only annotates its type: the base's ``model`` is None until setup.

Building: ``fmus.common.fmu_build.build_fmu(model_dir, class_name, out)`` or, for the registered
FMUs, ``fmus.build.ensure([name], out)``. The builder also works around pythonfmu 0.7.0's
reference bug in its class lookup (see SLAVE_SCRIPT there): slaves need no workaround of their own.
Kernels: ``kernels = fmus.common.numba_cache.KernelsFile(__file__)`` in the model, called in setup.

How failures reach the importer
-------------------------------
pythonfmu's C wrapper turns a Python exception into fmi2Fatal and corrupts the instance: its
exception handler releases the slave's Python objects without forgetting them, so the next call
uses freed memory. So no exception ever leaves this class: every FMI entry point catches,
writes "<function> failed: <reason>" to the FMU log with status error, and returns normally
(`do_step` returns False; a refused deserialised state becomes a refused-state object that the
guard reports). The builder (fmus/common/fmu_build.py) puts a small C layer
(fmus/common/fmi2_guard.c) in front of pythonfmu's linux64 binary that turns a call during which
the slave logged an error into fmi2Error, always delivers warnings and errors to the importer's
logger (pythonfmu drops them when logging is off), passes OK messages only when debug logging
is on, refuses the arguments pythonfmu would crash on (NULL arrays or strings, non-UTF-8
strings, short state buffers), treats an instance as dead after a pythonfmu fatal error, and
defuses pythonfmu's use of freed memory at process exit (see fmi2_guard.c). Without that layer
(other platforms) the reason is still logged, and a failed setup or step makes every later doStep
return False (fmi2Discard).
A failure in setup or step latches the instance in an error state (only getters, terminate,
reset and free are useful then); a refused setter, a refused doStep argument (time, step size)
or a call in the wrong state does not.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from . import fmu_state
from .ports import MIN_STEP, Port, base_unit, fmi_initial, fmi_variability
from .timestep import step_count as _step_count

__all__ = ["PortSlave", "FmuError", "step_count", "check_step", "REFUSED_STATE"]

# states of the FMI 2.0 co-simulation call sequence (FMI 2.0 spec, section 4.2.4)
INSTANTIATED, INITIALIZATION, STEP_MODE, TERMINATED, ERROR = (
    "instantiated", "initialization mode", "step mode", "terminated", "error")

# What `_fmu_state_to_bytes` returns for a state the parser refused: fmi2_guard.c looks for this
# prefix right after fmi2DeSerializeFMUstate and turns it into fmi2Error with the reason after it.
REFUSED_STATE = b"CATHIL-REFUSED-STATE\0"

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
_CAUSALITY = {"input": Fmi2Causality.input, "output": Fmi2Causality.output, "parameter": Fmi2Causality.parameter}
_INT32 = (-2**31, 2**31 - 1)


class FmuError(Exception):
    """A refused FMI call or failed model hook; the message says what and why."""


def check_step(step: float, name: str = "step") -> float:
    """`step` if it is a finite internal step of at least MIN_STEP, else FmuError with the rule."""
    if not (math.isfinite(step) and step > 0):
        raise FmuError(f"{name} = {step!r} s must be a finite positive number")
    if step < MIN_STEP:
        raise FmuError(f"{name} = {step!r} s is below the smallest internal step {MIN_STEP:g} s (ports.MIN_STEP: "
                       f"no model here holds a mode that needs it, and one 0.5 ms communication step would take "
                       f"{0.5e-3 / step:.3g} internal steps)")
    return step


def step_count(dt: float, step: float) -> int:
    """Number of internal steps `step` in a communication step `dt` (fmus/common/timestep.py);
    FmuError when dt is not a positive integer multiple of step of at most MAX_SUBSTEPS steps."""
    return _step_count(dt, step, FmuError)


class PortSlave(Fmi2Slave):
    """Base pythonfmu slave over a list of `Port`s; see the module docstring for the hooks."""

    PORTS: ClassVar[list[Port]] = []
    model_identifier: ClassVar[str] = ""  # "" = the class name
    author: ClassVar[str] = "catenary-hil"
    model: Any = None  # the slave's model once setup has built it

    # ---- hooks ---------------------------------------------------------------------------
    def setup(self) -> None:
        """Build the model from the parameters and write the outputs at the start time."""

    def step(self, t: float, dt: float, n_sub: int) -> None:
        raise NotImplementedError(f"{type(self).__name__} does not implement step(t, dt, n_sub)")

    def finish(self) -> None:
        """Called in fmi2Terminate (e.g. to log a summary of the run)."""

    def get_model_state(self) -> Any:
        """The model's evolving state: {name: numpy array or float/int/bool}; default `self.model.get_state()`."""
        model = self.model
        return model.get_state() if model is not None else None

    def set_model_state(self, state: Any) -> None:
        """Restore what get_model_state returned (already checked against the current model's)."""
        model = self.model
        if state is not None and model is not None:
            model.set_state(state)

    def check_model_state(self, state: dict) -> None:
        """Raise FmuError when a restored model state has values the model cannot run from (its
        entries already match the current model's names, dtypes and shapes and are finite)."""

    # ---- construction --------------------------------------------------------------------
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = type(self)._identifier()
        ports = list(type(self).PORTS)
        names = [p.name for p in ports]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise ValueError(f"{type(self).__name__}.PORTS declares {dup} more than once")
        self.ports: dict[str, Port] = {p.name: p for p in ports}
        self.values: dict[str, Any] = {p.name: _coerce(p, p.start) for p in ports}
        self._by_vr: list[Port] = ports  # value reference = index (registration order)
        self._set_by_importer: set[str] = set()
        self._fsm = INSTANTIATED
        self._error_reason = ""
        self._time: float | None = None
        self.start_time = 0.0
        self.stop_time: float | None = None  # from fmi2SetupExperiment; a restored state's time stays before it
        self.restoring: fmu_state.Restoring | None = None  # during a state's checks (check_model_state)
        self._step_port = "step" if "step" in self.ports and self.ports["step"].causality == "parameter" else None
        for p in ports:
            self._register(p)

    @classmethod
    def _identifier(cls) -> str:
        return cls.model_identifier or cls.__name__

    @classmethod
    def _build(cls) -> str:
        """Identity of this build: the staged package's name carries the hash of the FMU's sources."""
        return cls.__module__.split(".")[0]

    def _register(self, port: Port) -> None:
        kw = dict(causality=_CAUSALITY[port.causality], description=port.description,
                  variability=Fmi2Variability[fmi_variability(port)])
        initial = fmi_initial(port)
        if initial is not None:
            kw["initial"] = Fmi2Initial[initial]
        if initial != "calculated":  # a calculated variable has no start value (FMI 2.0, 2.2.7)
            kw["start"] = _coerce(port, port.start)
        var = _TYPES[port.type](port.name, getter=lambda n=port.name: self.values[n],
                                setter=lambda v, p=port: self._set_value(p, v), **kw)
        self.register_variable(var, nested=False)

    # ---- values --------------------------------------------------------------------------
    def _set_value(self, port: Port, value) -> None:
        if port.causality == "output":
            raise FmuError(f"{port.name} is an output; an importer cannot set it")
        if self._fsm == TERMINATED:
            raise FmuError(f"the FMU is terminated; {port.name} cannot be set")
        if port.causality == "parameter" and fmi_variability(port) == "fixed" \
                and self._fsm not in (INSTANTIATED, INITIALIZATION):
            raise FmuError(f"{port.name} is a fixed parameter; it can be set only before the end of "
                           f"initialisation (the FMU is in {self._fsm})")
        self.values[port.name] = _checked(port, value)
        if port.causality == "parameter":
            self._set_by_importer.add(port.name)

    def is_set(self, name: str) -> bool:
        """True when the importer set variable `name` (so an override applies)."""
        if name not in self.ports:
            raise KeyError(f"{type(self).__name__} has no variable {name!r}")
        return name in self._set_by_importer

    def overrides(self, names=None) -> dict[str, Any]:
        """{name: value} of the parameters the importer set, restricted to `names` if given."""
        keep = self._set_by_importer if names is None else self._set_by_importer.intersection(names)
        return {n: self.values[n] for n in self.ports if n in keep}

    def _port(self, vr, kind: str) -> Port:
        if not (isinstance(vr, int) and 0 <= vr < len(self._by_vr)):
            raise FmuError(f"valueReference {vr!r} does not exist (0..{len(self._by_vr) - 1})")
        p = self._by_vr[vr]
        if p.type != kind:
            raise FmuError(f"valueReference {vr} ({p.name}) is a {p.type} variable, not {kind}")
        return p

    def _get(self, vrs, kind, conv, default):
        out = []
        for vr in vrs:
            with self._guard(f"fmi2Get{kind}") as g:
                out.append(conv(self.values[self._port(vr, kind).name]))
            if g.failed:
                out.append(default)  # pythonfmu reads one value per reference: never return fewer
        return out

    def _set(self, vrs, values, kind):
        for vr, v in zip(vrs, values):
            with self._guard(f"fmi2Set{kind}"):
                self._set_value(self._port(vr, kind), v)

    def get_real(self, vrs):
        return self._get(vrs, "Real", float, 0.0)

    def get_integer(self, vrs):
        return self._get(vrs, "Integer", int, 0)

    def get_boolean(self, vrs):
        return self._get(vrs, "Boolean", bool, False)

    def get_string(self, vrs):
        return self._get(vrs, "String", str, "")

    def set_real(self, vrs, values):
        self._set(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs, values):
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs, values):
        self._set(vrs, values, "String")

    # ---- logging and errors --------------------------------------------------------------
    def log_info(self, msg: str) -> None:
        """A message with status OK (the importer sees it with debug logging on)."""
        self.log(msg, Fmi2Status.ok)

    def log_warning(self, msg: str) -> None:
        """A message with status warning: always delivered to the importer's logger."""
        self.log(msg, Fmi2Status.warning)

    def _guard(self, what: str, latch: bool = False):
        return _Guard(self, what, latch)

    def _require(self, what: str, *states: str) -> None:
        if self._fsm not in states:
            extra = f" ({self._error_reason})" if self._fsm == ERROR else ""
            raise _Refused(f"{what} is not allowed in {self._fsm}{extra}; allowed in: {', '.join(states)}")

    # ---- FMI entry points (called by pythonfmu's C wrapper) ------------------------------
    def setup_experiment(self, start_time: float = 0.0, stop_time=None, tolerance=None):
        with self._guard("fmi2SetupExperiment"):
            self._require("fmi2SetupExperiment", INSTANTIATED)
            t0 = float(start_time or 0.0)
            if not math.isfinite(t0):
                raise FmuError(f"startTime = {t0!r} s must be a finite time")
            if stop_time is not None and not (math.isfinite(stop_time) and stop_time >= t0):
                raise FmuError(f"stopTime = {stop_time!r} s must be a finite time not before startTime = {t0!r} s")
            self.start_time = t0
            self.stop_time = None if stop_time is None else float(stop_time)

    def enter_initialization_mode(self, *args):
        with self._guard("fmi2EnterInitializationMode"):
            self._require("fmi2EnterInitializationMode", INSTANTIATED)
            if args and args[0] is not None:  # pythonfmu versions that pass the start time here
                t0 = float(args[0])
                if not math.isfinite(t0):
                    raise FmuError(f"startTime = {t0!r} s must be a finite time")
                self.start_time = t0
            self._fsm = INITIALIZATION

    def exit_initialization_mode(self):
        with self._guard("fmi2ExitInitializationMode", latch=True):
            self._require("fmi2ExitInitializationMode", INITIALIZATION)
            if self._step_port is not None:
                check_step(self.values[self._step_port], self._step_port)
            self.setup()
            self._time = self.start_time
            self._fsm = STEP_MODE

    def do_step(self, current_time: float, step_size: float) -> bool:
        with self._guard("fmi2DoStep", latch=True) as g:
            self._require("fmi2DoStep", STEP_MODE)
            if not math.isfinite(current_time):
                raise _Refused(f"doStep at currentCommunicationPoint = {current_time!r} s: it must be a finite time")
            try:
                n = step_count(step_size, self.values[self._step_port]) if self._step_port else 1
            except FmuError as e:
                raise _Refused(str(e)) from None  # nothing advanced: the instance stays usable
            if self._time is not None and abs(current_time - self._time) > 1e-9 * max(1.0, abs(self._time)):
                raise _Refused(f"doStep at t = {current_time!r} s but the FMU is at t = {self._time!r} s "
                               f"(communication points must follow each other, or restore a saved state)")
            self.step(current_time, step_size, n)
            self._time = current_time + step_size
        return not g.failed

    def terminate(self):
        with self._guard("fmi2Terminate"):
            self._require("fmi2Terminate", STEP_MODE, ERROR)
            was = self._fsm
            self._fsm = TERMINATED
            if was == STEP_MODE:
                self.finish()

    # ---- FMU state (fmus/common/fmu_state.py): port values plus the model's own arrays -------
    def _get_fmu_state(self):
        with self._guard("fmi2GetFMUstate"):
            self._require("fmi2GetFMUstate", INSTANTIATED, INITIALIZATION, STEP_MODE, TERMINATED)
            model = self.get_model_state() if self._fsm in (STEP_MODE, TERMINATED) else None
            snap = fmu_state.Snapshot(self._fsm, self._time, self.start_time,
                                      [self.values[p.name] for p in self._by_vr],
                                      [p.name in self._set_by_importer for p in self._by_vr], model)
            return _State(fmu_state.encode(snap, self._by_vr, self._identifier(), self._build()))
        return None

    def _set_fmu_state(self, state):
        with self._guard("fmi2SetFMUstate"):
            self._require("fmi2SetFMUstate", INSTANTIATED, INITIALIZATION, STEP_MODE, TERMINATED)
            if isinstance(state, _RefusedState):
                raise FmuError(f"the FMU state was refused when deserialised: {state.reason}")
            if not isinstance(state, _State):
                raise FmuError("the FMU state does not come from this FMU")
            snap = fmu_state.decode(state.data, self._by_vr, self._identifier(), self._build())
            self._restore(snap)

    def _restore(self, snap: fmu_state.Snapshot) -> None:
        after_init = (STEP_MODE, TERMINATED)
        if snap.fsm in after_init and self._fsm not in after_init:
            raise FmuError("an FMU state saved after initialisation can be restored only after initialisation "
                           "(the model must exist)")
        values = {}
        for p, v in zip(self._by_vr, snap.values):
            try:
                values[p.name] = _checked(p, v)
            except FmuError as e:
                raise FmuError(f"the state's {e}") from None
            if snap.fsm in after_init and p.causality == "parameter" and fmi_variability(p) == "fixed" \
                    and values[p.name] != self.values[p.name]:
                raise FmuError(f"the state was saved with {p.name} = {values[p.name]!r}, this instance runs with "
                               f"{self.values[p.name]!r}: a state restores only into an instance of the same "
                               f"parameters")
        if not math.isfinite(snap.start_time):
            raise FmuError(f"the state's start time {snap.start_time!r} s is not a finite time")
        if snap.fsm in after_init:
            if snap.time is None or not math.isfinite(snap.time):
                raise FmuError(f"the state's time {snap.time!r} s is not a finite time")
        fmu_state.check_times(snap.time if snap.fsm in after_init else None, snap.start_time, self.stop_time)
        if snap.fsm in after_init:
            self.restoring = fmu_state.Restoring(values, snap.time - snap.start_time)
            try:
                self._check_model(snap.model)
            finally:
                self.restoring = None
            if snap.model is not None:
                self.set_model_state(snap.model)
        self.values = values
        self._set_by_importer = {p.name for p, f in zip(self._by_vr, snap.set_flags) if f}
        self._time, self.start_time, self._fsm = snap.time, snap.start_time, snap.fsm

    def _check_model(self, model) -> None:
        current = self.get_model_state()
        if (model is None) != (current is None):
            raise FmuError("the state's model part does not match this FMU's model")
        if model is None:
            return
        if set(model) != set(current):
            raise FmuError(f"the state's model entries {sorted(model)} differ from this model's {sorted(current)}")
        for name, value in model.items():
            ref = current[name]
            if isinstance(ref, np.ndarray):
                if not isinstance(value, np.ndarray) or value.dtype != ref.dtype or value.shape != ref.shape:
                    got = f"{value.dtype} {value.shape}" if isinstance(value, np.ndarray) else type(value).__name__
                    raise FmuError(f"the state's model entry {name!r} is {got}, this model holds {ref.dtype} "
                                   f"{ref.shape} (a state of another model size)")
                if value.dtype.kind == "f" and not np.isfinite(value).all():
                    raise FmuError(f"the state's model entry {name!r} holds non-finite values")
            else:
                if _scalar_kind(value) != _scalar_kind(ref):
                    raise FmuError(f"the state's model entry {name!r} is a {type(value).__name__}, this model "
                                   f"holds a {type(ref).__name__}")
                if isinstance(value, float) and not math.isfinite(value):
                    raise FmuError(f"the state's model entry {name!r} = {value!r} is not finite")
        self.check_model_state(model)

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        if isinstance(state, _State):
            return state.data
        reason = state.reason if isinstance(state, _RefusedState) else "not an FMU state of this FMU"
        return REFUSED_STATE + reason.encode("utf-8", "replace")

    @classmethod
    def _fmu_state_from_bytes(cls, data: bytes):
        # never raises: an exception here would corrupt pythonfmu's instance (module docstring)
        try:
            fmu_state.decode(data, list(cls.PORTS), cls._identifier(), cls._build())
            return _State(bytes(data))
        except Exception as e:  # noqa: BLE001 - every parser failure becomes a refused state
            text = str(e) if isinstance(e, fmu_state.StateError) else f"{type(e).__name__}: {e}"
            return _RefusedState(text)

    # ---- model description ---------------------------------------------------------------
    def to_xml(self, model_options=dict()):
        """pythonfmu's model description plus units with their SI base units, min/max, and a
        ModelStructure that lists the calculated outputs as initial unknowns and declares that no
        output depends directly on an input (dependencies="": outputs change only in doStep)."""
        from xml.etree.ElementTree import Element, SubElement

        root = super().to_xml(model_options)
        units = []
        for sv in root.iter("ScalarVariable"):
            port = self.ports.get(sv.get("name"))
            real = sv.find("Real")
            if port is None or real is None:
                continue
            if port.unit:
                real.set("unit", port.unit)
                if port.unit not in units:
                    units.append(port.unit)
            if port.min is not None:
                real.set("min", repr(float(port.min)))
            if port.max is not None:
                real.set("max", repr(float(port.max)))
        if units:
            defs = Element("UnitDefinitions")
            for u in units:
                unit = SubElement(defs, "Unit", {"name": u})
                SubElement(unit, "BaseUnit", {k: str(e) for k, e in base_unit(u).items()})
            # schema order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
            pos = next(i for i, c in enumerate(list(root)) if c.tag == "CoSimulation") + 1
            root.insert(pos, defs)
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        index = {p.name: i + 1 for i, p in enumerate(self._by_vr)}
        outputs = [p for p in self._by_vr if p.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for p in outputs:
                SubElement(node, "Unknown", {"index": str(index[p.name]), "dependencies": ""})
        calculated = [p for p in outputs if fmi_initial(p) == "calculated"]
        if calculated:  # dependencies omitted: set by initialisation from every input and parameter
            node = SubElement(structure, "InitialUnknowns")
            for p in calculated:
                SubElement(node, "Unknown", {"index": str(index[p.name])})
        return root


def _scalar_kind(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "bool"
    if isinstance(v, (int, np.integer)):
        return "int"
    return "float"


def _coerce(port: Port, value):
    if port.type == "Real":
        return float(value)
    if port.type == "Integer":
        if isinstance(value, float) and not value.is_integer():
            raise FmuError(f"{port.name} = {value!r}: an Integer variable needs a whole number")
        return int(value)
    if port.type == "Boolean":
        return bool(value)
    return str(value)


def _checked(port: Port, value):
    """`value` coerced to the port's type, or FmuError naming the port, the value and the rule."""
    v = _coerce(port, value)
    if port.type == "Real":
        if not math.isfinite(v):
            raise FmuError(f"{port.name} = {v!r} {port.unit}: the value must be finite")
        if (port.min is not None and v < port.min) or (port.max is not None and v > port.max):
            lo = "-inf" if port.min is None else f"{port.min:g}"
            hi = "inf" if port.max is None else f"{port.max:g}"
            raise FmuError(f"{port.name} = {v!r} {port.unit}: outside its range {lo}..{hi} {port.unit} "
                           f"({port.description})")
    elif port.type == "Integer" and not _INT32[0] <= v <= _INT32[1]:
        raise FmuError(f"{port.name} = {v!r}: outside the 32-bit range of an FMI Integer")
    return v


class _State:
    """An FMU state held by the importer: its serialised bytes (fmus/common/fmu_state.py)."""

    __slots__ = ("data",)

    def __init__(self, data: bytes):
        self.data = data


class _RefusedState:
    """What fmi2DeSerializeFMUstate makes of bytes the parser refused (the guard reports it)."""

    __slots__ = ("reason",)

    def __init__(self, reason: str):
        self.reason = reason


class _Refused(FmuError):
    """A call refused before it changed anything: logged, but it does not latch the error state."""


class _Guard:
    """Context of one FMI entry point: an exception inside is logged (status error) and swallowed,
    because an exception that reaches pythonfmu's C wrapper corrupts the instance (module docstring)."""

    __slots__ = ("slave", "what", "latch", "failed")

    def __init__(self, slave: PortSlave, what: str, latch: bool):
        self.slave, self.what, self.latch, self.failed = slave, what, latch, False

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if ev is None:
            return False
        if not isinstance(ev, Exception):
            return False  # KeyboardInterrupt / SystemExit: let the interpreter have it
        text = str(ev) or type(ev).__name__
        if not isinstance(ev, (FmuError, ValueError)):
            text = f"{type(ev).__name__}: {text}"  # an unexpected error: say which kind
        msg = f"{self.what} failed: {text}"
        s = self.slave
        s.log(msg, Fmi2Status.error)
        self.failed = True
        if self.latch and not isinstance(ev, _Refused):
            s._fsm, s._error_reason = ERROR, msg
        return True
