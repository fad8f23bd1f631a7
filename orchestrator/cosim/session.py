"""FMU sessions: the FMU instances of one run, their log messages, their callbacks and the folders
their FMUs are unpacked to. The module of the master that opens FMUs with fmpy and calls them
through it; the stepping loop (orchestrator/stepper.py) calls the same instances' FMI functions by
the addresses fmpy loaded (`FMU2Slave._functions`, a private attribute), and other modules use fmpy
only to read model descriptions, unpack FMUs and catch its FMICallException.

- `Session` opens FMU files as `Instance`s (one fmpy FMU2Slave or FMU3Slave each) with callbacks of its own,
  and frees every instance it opened when it closes (a `with` block).
- `Instance` is one FMU instance: model description, typed get/set of groups of variables
  without allocation (`Block`), doStep, the FMU's last log messages. It keeps the wall time spent
  in doStep and in get/set, so the loop that calls it carries no timing of its own.
- An FMU behind a port map (orchestrator.cosim.portmap.bind) is opened with its binding: its variables
  by our port names, FMI 2.0 types and SI units, each Real converted on get and set. An FMI 3.0
  FMU (`Instance3`, fmpy's FMU3Slave) is always opened so: Float64 as Real, Int32 as Integer.
- Log messages reach the instance that logged them through the component environment the
  session gives each instance. Warnings are shown to the user as Python warnings (`FmuWarning`)
  and kept; errors are carried by the exception they cause.

Every call made here goes through fmpy's public API (`FMU2Slave.fmi2GetReal`, `FMU3Slave.fmi3GetFloat64`
and kin), which raises `FMICallException` (function and status) on a status above warning.
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import shutil
import tempfile
import warnings
import weakref
from collections import deque
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Boolean, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CoSimulation, fmi2False, fmi2Integer,
                       fmi2Real, fmi2ValueReference)
from fmpy.fmi3 import (FMU3Slave, fmi3Boolean, fmi3Float64, fmi3Int32, fmi3IntermediateUpdateCallback,
                       fmi3LogMessageCallback, fmi3ValueReference)
from fmpy.logging import addLoggerProxy

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")


def status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else str(status)


class SessionError(RuntimeError):
    """An FMU file that cannot be opened or instantiated; the message says which and why."""


class FmuCallError(FMICallException):
    """An FMI call that returned error or fatal, with the instance that returned it."""

    def __init__(self, instance: "Instance", function: str, status: int):
        super().__init__(function=function, status=status)
        self.instance = instance


class FmuWarning(RuntimeWarning):
    """A warning an FMU logged (status warning)."""


# --- log routing -----------------------------------------------------------------------------
# fmpy's printf-formatting proxy (fmpy.logging.addLoggerProxy) keeps one Python logger for the
# whole process, so every session's callbacks carry this one logger; it finds the instance that
# logged by the component environment the session gave it. Weak references only: an instance
# freed is gone from here.
_ROUTES: weakref.WeakValueDictionary[int, "Instance"] = weakref.WeakValueDictionary()
_TOKENS = itertools.count(1)


def _route(env, instance, status, category, message) -> None:
    target = _ROUTES.get(env or 0)
    text = message.decode("utf-8", "replace") if message else ""
    if target is not None:
        target.log(status, category.decode("utf-8", "replace") if category else "", text)
    elif status >= 1:
        name = instance.decode("utf-8", "replace") if instance else "FMU"
        warnings.warn(f"{name}: {text}", FmuWarning, stacklevel=1)


def _route3(env, status, category, message) -> None:
    _route(env, None, status, category, message)


_LOGGER = fmi2CallbackLoggerTYPE(_route)  # module level: an FMU may log until its library is unloaded
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)
_LOGGER3 = fmi3LogMessageCallback(_route3)
_NO_UPDATE = fmi3IntermediateUpdateCallback()  # a null callback: no intermediate updates


# --- unpacked FMUs ---------------------------------------------------------------------------

class UnzipCache:
    """One unpacking per FMU file (path, size, modification time), removed at process exit.

    Process lifetime, not session lifetime: every pythonfmu FMU of a process shares one
    interpreter, whose module cache keeps pointing at the folder an FMU was first unpacked to; a
    later instance (ours or another importer's, e.g. libcosim) must still find its files there."""

    def __init__(self):
        self._root: Path | None = None
        self._folders: dict[tuple, str] = {}

    def folder(self, path: Path) -> str:
        path = Path(path).resolve()
        st = path.stat()
        key = (str(path), st.st_size, st.st_mtime_ns)
        if key not in self._folders:
            if self._root is None:
                self._root = Path(tempfile.mkdtemp(prefix="cathil-master-"))
                atexit.register(shutil.rmtree, self._root, True)
            target = self._root / f"{len(self._folders)}_{path.stem}"
            self._folders[key] = extract(str(path), unzipdir=str(target))
        return self._folders[key]


PROCESS_UNZIP_CACHE = UnzipCache()


# --- one FMU instance ------------------------------------------------------------------------

_CTYPES = {"Real": fmi2Real, "Integer": fmi2Integer, "Boolean": fmi2Boolean}
# FMI 3.0: the function suffix and C type of each FMI 2.0 type the master exchanges
_FMI3 = {"Real": ("Float64", fmi3Float64), "Integer": ("Int32", fmi3Int32), "Boolean": ("Boolean", fmi3Boolean)}


class Block:
    """One group of variables of one type of one instance: get/set through prebuilt ctypes arrays
    (`values` is a numpy view of the buffer). Variables of a port map with a unit or sign of their
    own are converted (`values` in our SI units, the buffer in theirs: portmap.PortVar)."""

    def __init__(self, instance: "Instance", names: list[str], kind: str):
        self.instance, self.names, self.kind, self.n = instance, list(names), kind, len(names)
        variables = [instance.vars[n] for n in names]
        self.vr = (fmi2ValueReference * self.n)(*[v.valueReference for v in variables])
        fmu = instance.fmu
        if instance.fmi3:
            suffix, ctype = _FMI3[kind]
            get, put = getattr(fmu, f"fmi3Get{suffix}"), getattr(fmu, f"fmi3Set{suffix}")
            self.buf = (ctype * self.n)()
            self._get = lambda c, vr, n, buf: get(c, vr, n, buf, n)
            self._set = lambda c, vr, n, buf: put(c, vr, n, buf, n)
        else:
            self.buf = (_CTYPES[kind] * self.n)()
            self._get = getattr(fmu, f"fmi2Get{kind}")
            self._set = getattr(fmu, f"fmi2Set{kind}")
        raw = np.ctypeslib.as_array(self.buf) if self.n else np.empty(0)
        self.scale = np.array([getattr(v, "scale", 1.0) for v in variables])
        self.shift = np.array([getattr(v, "shift", 0.0) for v in variables])
        self.converted = kind == "Real" and bool(np.any(self.scale != 1.0) or np.any(self.shift != 0.0))
        self._raw = raw
        self.values = np.empty(self.n) if self.converted else raw
        # (index, scale, shift) per converted variable: scalar arithmetic, cheaper than numpy on a few ports
        self._conv = [(j, float(a), float(b)) for j, (a, b) in enumerate(zip(self.scale, self.shift))]

    def get(self) -> np.ndarray:
        if self.n:
            try:
                self._get(self.instance.fmu.component, self.vr, self.n, self.buf)
            except FMICallException as e:
                raise FmuCallError(self.instance, e.function, e.status) from None
            if self.converted:  # ours = scale * theirs + shift
                buf, vals = self.buf, self.values
                for j, a, b in self._conv:
                    vals[j] = a * buf[j] + b
        return self.values

    def set(self, values=None) -> None:
        """Send `values` (or what is in `values` already) to the FMU."""
        if self.n:
            if values is not None:
                self.values[:] = values
            if self.converted:  # theirs = (ours - shift) / scale
                buf, vals = self.buf, self.values
                for j, a, b in self._conv:
                    buf[j] = (float(vals[j]) - b) / a
            try:
                self._set(self.instance.fmu.component, self.vr, self.n, self.buf)
            except FMICallException as e:
                raise FmuCallError(self.instance, e.function, e.status) from None


class Instance:
    """One FMI 2.0 FMU instance of a session (`role` is its instance name). With a `binding`
    (orchestrator.cosim.portmap) its variables are those of the binding, by our port names."""

    fmi3 = False

    def __init__(self, role: str, path: Path, unzipdir: str, md, binding=None):
        self.role, self.path, self.md, self.binding = role, Path(path), md, binding
        self.vars = dict(binding.vars) if binding is not None else {v.name: v for v in md.modelVariables}
        self.messages: deque[str] = deque(maxlen=100)
        self.warnings: list[str] = []
        self.token = next(_TOKENS)
        self._instantiated = False
        self._load(unzipdir)
        _ROUTES[self.token] = self

    def _load(self, unzipdir: str) -> None:
        md = self.md
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=self.role)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger, self.callbacks.allocateMemory, self.callbacks.freeMemory = _LOGGER, _ALLOCATE, _FREE
        self.callbacks.componentEnvironment = ctypes.c_void_p(self.token)
        addLoggerProxy(ctypes.byref(self.callbacks))  # formats the printf-style message in C

    def log(self, status: int, category: str, text: str) -> None:
        self.messages.append(f"[{status_name(status)}] {text}")
        if status == 1:  # errors are carried by the exception they cause
            self.warnings.append(text)
            warnings.warn(f"{self.role}: {text}", FmuWarning, stacklevel=1)

    def instantiate(self) -> None:
        """fmi2Instantiate with logging off (the FMUs deliver warnings and errors regardless)."""
        uri = (Path(self.fmu.unzipDirectory) / "resources").as_uri()
        component = self.fmu.fmi2Instantiate(self.role.encode(), fmi2CoSimulation, self.md.guid.encode(), uri.encode(),
                                             ctypes.byref(self.callbacks), fmi2False, fmi2False)
        if not component:
            raise FMICallException(function="fmi2Instantiate", status=3)
        self.fmu.component = component
        self._instantiated = True

    def setup(self, stop_time: float) -> None:
        """The experiment: from t = 0 to stop_time."""
        self.fmu.setupExperiment(startTime=0.0, stopTime=stop_time)

    def enter_initialization(self) -> None:
        self.fmu.enterInitializationMode()

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()

    def set_values(self, values: dict) -> None:
        """Set variables by name, each by its declared type (parameters and start inputs), a Real
        of a port map in their unit."""
        for name, value in values.items():
            v = self.vars[name]
            vr = [v.valueReference]
            kind = "Integer" if v.type == "Enumeration" else v.type
            if kind == "Real":
                value = float(value)
                if getattr(v, "converted", False):
                    value = (value - v.shift) / v.scale
            self._set_one(kind, vr, value)

    # the FMI setter and the cast of each variable type (Instance3 has FMI 3.0's names)
    SETTERS = {"Real": ("setReal", float), "Integer": ("setInteger", int), "Boolean": ("setBoolean", bool),
               "String": ("setString", str)}

    def _set_one(self, kind: str, vr: list, value) -> None:
        setter, cast = self.SETTERS.get(kind, self.SETTERS["String"])
        getattr(self.fmu, setter)(vr, [cast(value)])

    def do_step(self, t: float, h: float) -> None:
        try:
            self.fmu.fmi2DoStep(self.fmu.component, t, h, 1)
        except FMICallException as e:
            raise FmuCallError(self, e.function, e.status) from None

    def block(self, names: list[str], kind: str = "Real") -> Block:
        return Block(self, names, kind)

    def unit(self, name: str) -> str:
        v = self.vars[name]
        return v.unit or (v.declaredType.unit if v.declaredType else "") or ""

    def free(self) -> None:
        """Terminate and free; an instance in error may refuse terminate, which is then skipped."""
        if self._instantiated:
            self._instantiated = False
            try:
                self.fmu.terminate()
            except FMICallException:
                pass
            self._free_instance()
        self.fmu.freeLibrary()
        _ROUTES.pop(self.token, None)

    def _free_instance(self) -> None:
        self.fmu.fmi2FreeInstance(self.fmu.component)


class Instance3(Instance):
    """One FMI 3.0 co-simulation FMU instance, always through a binding (FMI 3.0 types as FMI 2.0's:
    Float64 as Real, Int32 as Integer)."""

    fmi3 = True

    def _load(self, unzipdir: str) -> None:
        md = self.md
        self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName=self.role)
        self._stop_time = None
        self._flags = [fmi3Boolean() for _ in range(3)] + [fmi3Float64()]
        self._refs = [ctypes.byref(f) for f in self._flags]

    def instantiate(self) -> None:
        """fmi3InstantiateCoSimulation with logging off, no event mode, no early return."""
        resources = str(Path(self.fmu.unzipDirectory) / "resources") + "/"
        component = self.fmu.fmi3InstantiateCoSimulation(
            self.role.encode(), self.md.guid.encode(), resources.encode(), False, False, False, False,
            (fmi3ValueReference * 0)(), 0, ctypes.c_void_p(self.token), _LOGGER3, _NO_UPDATE)
        if not component:
            raise FMICallException(function="fmi3InstantiateCoSimulation", status=3)
        self.fmu.component = component
        self._instantiated = True

    def setup(self, stop_time: float) -> None:
        self._stop_time = stop_time  # FMI 3.0 takes the experiment with fmi3EnterInitializationMode

    def enter_initialization(self) -> None:
        self.fmu.enterInitializationMode(startTime=0.0, stopTime=self._stop_time)

    SETTERS = {"Real": ("setFloat64", float), "Integer": ("setInt32", int), "Boolean": ("setBoolean", bool),
               "String": ("setString", str)}

    def do_step(self, t: float, h: float) -> None:
        try:
            self.fmu.fmi3DoStep(self.fmu.component, t, h, True, *self._refs)
        except FMICallException as e:
            raise FmuCallError(self, e.function, e.status) from None
        if self._flags[1].value:  # terminateSimulation: the FMU cannot go on
            self.log(3, "", f"fmi3DoStep asked to terminate the simulation at t = {t + h:.6g} s")
            raise FmuCallError(self, "fmi3DoStep", 3)

    def _free_instance(self) -> None:
        self.fmu.fmi3FreeInstance(self.fmu.component)


class Session:
    """The FMU instances of one run; `with Session() as s: s.open(role, path)`."""

    def __init__(self, unzip: UnzipCache = PROCESS_UNZIP_CACHE):
        self.unzip = unzip
        self.instances: dict[str, Instance] = {}

    def open(self, role: str, path: Path, binding=None) -> Instance:
        """Load FMU file `path` as instance `role` (not yet instantiated), through `binding`
        (orchestrator.cosim.portmap.bind) when given; an FMI 3.0 FMU needs one."""
        if role in self.instances:
            raise SessionError(f"{role}: this session has an instance of that name already")
        md = describe(role, path)
        fmi3 = md.fmiVersion.startswith("3")
        if fmi3 and binding is None:
            raise SessionError(f"{role}: {path} is an FMI 3.0 FMU: it is opened through a port binding "
                               "(orchestrator.cosim.portmap.bind)")
        try:
            inst = (Instance3 if fmi3 else Instance)(role, path, self.unzip.folder(path), md, binding)
        except Exception as e:  # fmpy raises a bare Exception for a shared library missing or not loading
            raise SessionError(f"{role}: cannot load the FMU {path}: {e}") from None
        self.instances[role] = inst
        return inst

    def close(self) -> None:
        for inst in reversed(list(self.instances.values())):
            inst.free()
        self.instances.clear()

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def describe(role: str, path: Path):
    """The model description of a co-simulation FMU file, or SessionError saying what it is not."""
    try:
        md = read_model_description(str(path))
    except Exception as e:  # fmpy raises bare Exceptions (and zipfile, lxml errors) for what is not an FMU
        raise SessionError(f"{role}: {path} is not an FMU: {type(e).__name__}: {e}") from None
    if md.coSimulation is None:
        raise SessionError(f"{role}: {path} is not a co-simulation FMU")
    return md
