"""Random FMI call sequences on one FMU, run in a child process by tests/test_fmi_fuzz.py and
benchmarks/fuzz_nightly.py.

    python tests/fmi_fuzz_driver.py <unzipped FMU folder> <seed> <calls> [--no-junk-states]
                                    [--fmi3] [--instantiate] [--count K]

Calls come from a seeded generator: the co-simulation API in any order (wrong order included),
value references valid, of the wrong type or out of range, Real values NaN/inf/huge/negative,
strings that are not UTF-8 or empty or long, doStep at NaN or wrong times with zero, negative,
non-multiple and huge steps, FMU states got, set, serialised, deserialised from flipped,
truncated or random bytes, freed (never twice: FMI leaves a double free undefined).
--fmi3: the same over the FMI 3.0 API of an FMI 3.0 build (raw ctypes calls, no fmpy wrapper).
--instantiate: instantiate's own arguments instead (instance name, fmuType, GUID or
instantiation token, resource location or path, NULL or partial callbacks, visible and logging
flags), then a short well-formed run on any instance that came back.
--count K: K sequences (seeds seed..seed+K-1), each on a fresh instance, in this process.
Prints one JSON line per sequence (flushed, so the last line names the sequence a crash ended):
the seed, the number of calls, a histogram of the statuses, the log lines that report a dead
instance (pythonfmu failed internally) and the calls made.
"""

from __future__ import annotations

import ctypes
import json
import math
import pickle
import random
import sys

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy

REALS = [0.0, -1.0, 1.0, 0.01, 0.5e-3, 1e-4, 83.3, 120.0, 1e300, -1e300, 1e-12, math.nan, math.inf, -math.inf, 1e7]
INTS = [0, 1, 2, 3, 4, 5, 6, -1, 2**31 - 1, -2**31]
STRINGS = [b"c270", b"en50318", b"3mass-hs", b"tum", b"tms", b"none", b"classic", b"absorbing", b"rt-best",
           b"", b"x" * 5000, b"\xff\xfe", b"\xc3\x28", b"\xed\xa0\x80", "é".encode(), b"%s%n%d"]
STEPS = [0.5e-3] * 6 + [1e-3, 2e-3, 5e-3, 0.7e-3, 0.0, -0.5e-3, math.nan, math.inf, 1e300]


def _fmi2_callbacks(log: list) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks that append (status, message) to `log` and allocate with the C library."""
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append((status, msg.decode(errors="replace"))))
    libc = ctypes.CDLL(None)
    libc.calloc.restype = ctypes.c_void_p
    libc.free.argtypes = [ctypes.c_void_p]
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, size: libc.calloc(n, size))
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: libc.free(p))
    addLoggerProxy(ctypes.byref(cb))
    return cb


def _count(statuses: dict[str, int], status) -> None:
    statuses[str(status)] = statuses.get(str(status), 0) + 1


def _random_real(rng: random.Random) -> float:
    return rng.choice(REALS) if rng.random() < 0.6 else rng.uniform(-2, 2) * 10 ** rng.randint(-4, 4)


def _flipped(rng: random.Random, blob: bytes, flips) -> bytearray:
    """`blob` with a few random bits flipped, as many as rng.choice(flips)."""
    b = bytearray(blob)
    for _ in range(rng.choice(flips)):
        if b:
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    return b


OPS = ["set", "get", "step", "life", "state"]
OP_WEIGHTS = [30, 15, 30, 12, 13]


class Sequence2:
    """One random FMI 2.0 call sequence on a fresh instance: the instance, the model time the
    calls believe in, the FMU states and serialised blobs they made, and what they returned."""

    def __init__(self, folder: str, seed: int, junk_states: bool):
        self.rng = rng = random.Random(seed)
        md = read_model_description(folder)
        self.n_vars = len(md.modelVariables)
        self.by_type: dict[str, list[int]] = {}
        for v in md.modelVariables:
            self.by_type.setdefault(v.type, []).append(v.valueReference)
        self.log: list[tuple[int, str]] = []
        self.cb = _fmi2_callbacks(self.log)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="fuzz")
        self.fmu.instantiate(callbacks=self.cb, loggingOn=rng.random() < 0.5)
        self.c = self.fmu.component
        self.junk_states = junk_states
        self.t = 0.0
        self.states: list = []
        self.blobs: list[bytes] = []
        self.statuses: dict[str, int] = {}
        self.calls: list[str] = []

    def vrs(self, kind: str) -> list[int]:
        """1-3 value references: mostly of `kind`, some of any variable, a few of none."""
        out = []
        for _ in range(self.rng.choice([1, 1, 1, 2, 3])):
            r = self.rng.random()
            if r < 0.75 and self.by_type.get(kind):
                out.append(self.rng.choice(self.by_type[kind]))
            elif r < 0.9:
                out.append(self.rng.randrange(self.n_vars))
            else:
                out.append(self.rng.choice([self.n_vars, self.n_vars + 7, 2**31, 2**32 - 1]))
        return out

    def call(self, name: str, fn, *args):
        self.calls.append(name)
        try:
            result = fn(*args)
            status = 0
        except FMICallException as e:
            result, status = None, e.status
        _count(self.statuses, status)
        return status, result

    def junk(self, blob: bytes | None) -> bytes:
        rng = self.rng
        r = rng.random()
        if blob and r < 0.4:
            return bytes(_flipped(rng, blob, [1, 1, 3]))
        if blob and r < 0.6:
            return blob[:rng.randrange(len(blob))]
        if r < 0.8:
            return pickle.dumps({"values": {}, "fsm": "step mode", "model": [1, 2, 3]})
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))

    def op_set(self) -> None:
        rng, fmu, c = self.rng, self.fmu, self.c
        kind = rng.choice(["Real", "Real", "Integer", "Boolean", "String"])
        refs = self.vrs(kind)
        n = len(refs)
        vr = (ctypes.c_uint * n)(*refs)
        if kind == "Real":
            vals = [_random_real(rng) for _ in refs]
            self.call("setReal", fmu.fmi2SetReal, c, vr, n, (ctypes.c_double * n)(*vals))
        elif kind == "Integer":
            self.call("setInteger", fmu.fmi2SetInteger, c, vr, n, (ctypes.c_int * n)(*[rng.choice(INTS) for _ in refs]))
        elif kind == "Boolean":
            self.call("setBoolean", fmu.fmi2SetBoolean, c, vr, n,
                      (ctypes.c_int * n)(*[rng.choice([0, 1, 2, -1]) for _ in refs]))
        else:
            self.call("setString", fmu.fmi2SetString, c, vr, n,
                      (ctypes.c_char_p * n)(*[rng.choice(STRINGS) for _ in refs]))

    def op_get(self) -> None:
        kind = self.rng.choice(["Real", "Integer", "Boolean", "String"])
        refs = self.vrs(kind)
        n = len(refs)
        vr = (ctypes.c_uint * n)(*refs)
        buf = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
               "String": ctypes.c_char_p}[kind] * n
        self.call(f"get{kind}", getattr(self.fmu, f"fmi2Get{kind}"), self.c, vr, n, buf())

    def op_step(self) -> None:
        rng, t = self.rng, self.t
        h = rng.choice(STEPS)
        at = t if rng.random() < 0.8 else rng.choice([t + 1.0, math.nan, -math.inf, 0.0, t - 0.5e-3])
        status, _ = self.call("doStep", self.fmu.fmi2DoStep, self.c, at, h, 1)
        if status <= 1:
            self.t = at + h

    def op_life(self) -> None:
        rng, fmu, c = self.rng, self.fmu, self.c
        what = rng.choice(["setup", "enter", "exit", "exit", "terminate", "reset", "debug"])
        if what == "setup":
            t0 = rng.choice([0.0, 0.0, 1.5, math.nan, math.inf, -1.0])
            status, _ = self.call("setupExperiment", fmu.fmi2SetupExperiment, c, rng.choice([0, 1]), 1e-6, t0,
                                  rng.choice([0, 1]), rng.choice([10.0, math.nan, -5.0]))
            if status <= 1:
                self.t = t0
        elif what == "enter":
            self.call("enterInitializationMode", fmu.fmi2EnterInitializationMode, c)
        elif what == "exit":
            self.call("exitInitializationMode", fmu.fmi2ExitInitializationMode, c)
        elif what == "terminate":
            self.call("terminate", fmu.fmi2Terminate, c)
        elif what == "reset":
            status, _ = self.call("reset", fmu.fmi2Reset, c)
            if status <= 1:
                self.t = 0.0
        else:
            self.call("setDebugLogging", fmu.fmi2SetDebugLogging, c, rng.choice([0, 1]), 0, None)

    def op_state(self) -> None:
        rng, fmu, c, states = self.rng, self.fmu, self.c, self.states
        what = rng.choice(["get", "set", "free", "serialize", "deserialize"])
        if what == "get":
            s = fmi2FMUstate()
            status, _ = self.call("getFMUstate", fmu.fmi2GetFMUstate, c, ctypes.byref(s))
            if status <= 1 and s.value:
                states.append(s)
        elif what == "set" and states:
            self.call("setFMUstate", fmu.fmi2SetFMUstate, c, rng.choice(states))
        elif what == "free" and states:
            s = states.pop(rng.randrange(len(states)))
            self.call("freeFMUstate", fmu.fmi2FreeFMUstate, c, ctypes.byref(s))
        elif what == "serialize" and states:
            status, blob = self.call("serialize", fmu.serializeFMUstate, rng.choice(states))
            if status <= 1 and blob:
                self.blobs.append(blob)
        else:
            self.deserialize()

    def deserialize(self) -> None:
        """A state from a blob this sequence serialised, or from junk; set at once in most cases."""
        rng, junk_states = self.rng, self.junk_states
        blob = rng.choice(self.blobs) if self.blobs else None
        data = blob if (blob and (not junk_states or rng.random() < 0.4)) else (self.junk(blob) if junk_states else None)
        if data is None:
            return
        s = fmi2FMUstate()
        buf = (ctypes.c_char * max(len(data), 1)).from_buffer_copy(data or b"\0")
        status, _ = self.call("deSerializeFMUstate", self.fmu.fmi2DeSerializeFMUstate, self.c,
                              ctypes.cast(buf, ctypes.c_char_p), len(data), ctypes.byref(s))
        if status <= 1 and s.value:
            self.states.append(s)
            if rng.random() < 0.7:
                self.call("setFMUstate", self.fmu.fmi2SetFMUstate, self.c, s)

    def run(self, n_calls: int) -> dict:
        fmu, c = self.fmu, self.c
        if self.rng.random() < 0.6:  # half the sequences start well formed, to reach deep into step mode
            self.call("setupExperiment", fmu.fmi2SetupExperiment, c, 0, 0.0, 0.0, 0, 0.0)
            self.call("enterInitializationMode", fmu.fmi2EnterInitializationMode, c)
            self.call("exitInitializationMode", fmu.fmi2ExitInitializationMode, c)
        for _ in range(n_calls):
            getattr(self, "op_" + self.rng.choices(OPS, weights=OP_WEIGHTS)[0])()
        for s in self.states:
            self.call("freeFMUstate", fmu.fmi2FreeFMUstate, c, ctypes.byref(s))
        fmu.freeInstance()
        dead = [m for s, m in self.log if "unusable" in m]
        return {"calls": len(self.calls), "statuses": self.statuses, "dead": dead, "sequence": self.calls}


def main(folder: str, seed: int, n_calls: int, junk_states: bool) -> dict:
    """One random FMI 2.0 call sequence on a fresh instance."""
    return Sequence2(folder, seed, junk_states).run(n_calls)


def fmi2FMUstate():
    return ctypes.c_void_p()


# --- FMI 3.0 ------------------------------------------------------------------------------

_LOG3 = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)


class Fmi3:
    """The FMI 3.0 functions of an unzipped FMU's linux binary, called raw (status as returned)."""

    SIGS = {
        "fmi3InstantiateCoSimulation": (ctypes.c_void_p, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_bool,
                                                          ctypes.c_bool, ctypes.c_bool, ctypes.c_bool, ctypes.c_void_p,
                                                          ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p,
                                                          ctypes.c_void_p]),
        "fmi3FreeInstance": (None, [ctypes.c_void_p]),
        "fmi3EnterInitializationMode": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_bool, ctypes.c_double, ctypes.c_double,
                                                       ctypes.c_bool, ctypes.c_double]),
        "fmi3ExitInitializationMode": (ctypes.c_int, [ctypes.c_void_p]),
        "fmi3EnterStepMode": (ctypes.c_int, [ctypes.c_void_p]),
        "fmi3EnterEventMode": (ctypes.c_int, [ctypes.c_void_p]),
        "fmi3EnterConfigurationMode": (ctypes.c_int, [ctypes.c_void_p]),
        "fmi3Terminate": (ctypes.c_int, [ctypes.c_void_p]),
        "fmi3Reset": (ctypes.c_int, [ctypes.c_void_p]),
        "fmi3DoStep": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool, ctypes.c_void_p,
                                      ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]),
        "fmi3SetDebugLogging": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_bool, ctypes.c_size_t, ctypes.c_void_p]),
        "fmi3GetFMUState": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p]),
        "fmi3SetFMUState": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p]),
        "fmi3FreeFMUState": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p]),
        "fmi3SerializedFMUStateSize": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]),
        "fmi3SerializeFMUState": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]),
        "fmi3DeserializeFMUState": (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]),
    }
    for _t in ("Float64", "Int32", "Boolean", "String", "Float32", "UInt64", "Binary"):
        SIGS[f"fmi3Get{_t}"] = (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                                               ctypes.c_size_t])
        SIGS[f"fmi3Set{_t}"] = (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                                               ctypes.c_size_t])
    SIGS["fmi3GetBinary"] = (ctypes.c_int, [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                                            ctypes.c_void_p, ctypes.c_size_t])
    SIGS["fmi3SetBinary"] = SIGS["fmi3GetBinary"]

    def __init__(self, folder: str, md):
        import pathlib

        lib = pathlib.Path(folder, "binaries", "x86_64-linux", md.coSimulation.modelIdentifier + ".so")
        self.dll = ctypes.CDLL(str(lib))
        for name, (res, args) in self.SIGS.items():
            fn = getattr(self.dll, name, None)
            if fn is not None:
                fn.restype, fn.argtypes = res, args
                setattr(self, name[4:], fn)


_TYPES3 = {"Float64": ctypes.c_double, "Int32": ctypes.c_int32, "Boolean": ctypes.c_bool, "String": ctypes.c_char_p,
           "Float32": ctypes.c_float, "UInt64": ctypes.c_uint64}


def _log3(log: list):
    """An FMI 3.0 logger that appends (status, message) to `log` (keep it referenced while the instance lives)."""
    return _LOG3(lambda env, status, cat, msg: log.append((status, (msg or b"").decode(errors="replace"))))


class Sequence3:
    """One random FMI 3.0 call sequence on a fresh instance of an FMI 3.0 build (Sequence2's state)."""

    def __init__(self, folder: str, seed: int, junk_states: bool):
        import pathlib

        self.rng = rng = random.Random(seed)
        md = read_model_description(folder)
        self.f = Fmi3(folder, md)
        self.by_type: dict[str, list[int]] = {}
        for v in md.modelVariables:
            self.by_type.setdefault(v.type, []).append(v.valueReference)
        self.n_vars = len(md.modelVariables)
        self.log: list[tuple[int, str]] = []
        self.logger = _log3(self.log)
        self.inst = self.f.InstantiateCoSimulation(b"fuzz3", md.instantiationToken.encode(),
                                                   str(pathlib.Path(folder, "resources")).encode() + b"/", False,
                                                   rng.random() < 0.5, False, False, None, 0, None,
                                                   ctypes.cast(self.logger, ctypes.c_void_p), None)
        self.junk_states = junk_states
        self.statuses: dict[str, int] = {}
        self.calls: list[str] = []
        self.states: list = []
        self.blobs: list[bytes] = []
        self.t = 0.0

    def call(self, name: str, *args) -> int:
        self.calls.append(name)
        st = getattr(self.f, name)(self.inst, *args)
        _count(self.statuses, st)
        if st not in (0, 1, 2, 3):
            raise SystemExit(f"{name} returned status {st}")
        return st

    def vrs(self, kind: str) -> list[int]:
        """0-3 value references: mostly of `kind`, some of any variable, a few of none."""
        rng, n_vars = self.rng, self.n_vars
        out = []
        for _ in range(rng.choice([0, 1, 1, 2, 3])):
            r = rng.random()
            if r < 0.75 and self.by_type.get(kind):
                out.append(rng.choice(self.by_type[kind]))
            elif r < 0.9:
                out.append(rng.randrange(n_vars + 1))
            else:
                out.append(rng.choice([n_vars + 7, 2**31, 2**32 - 1]))
        return out

    def values(self, op: str) -> None:
        """fmi3Set<T> or fmi3Get<T> (op "set" or "get"), sometimes with a wrong number of values."""
        rng = self.rng
        kind = rng.choice(["Float64", "Float64", "Int32", "Boolean", "String", "Float32", "UInt64"])
        refs = self.vrs(kind)
        n = len(refs)
        vr = (ctypes.c_uint32 * max(n, 1))(*refs)
        ctype = _TYPES3[kind]
        n_values = n if rng.random() < 0.9 else rng.choice([0, n + 1, max(n - 1, 0)])
        if op == "get":
            self.call(f"Get{kind}", vr, n, (ctype * max(n_values, n, 1))(), n_values)
            return
        size = max(n_values, n, 1)
        if kind in ("Float64", "Float32"):
            vals = [_random_real(rng) for _ in range(size)]
        elif kind == "String":
            vals = [rng.choice(STRINGS + [None]) for _ in range(size)]
        elif kind == "Boolean":
            vals = [rng.random() < 0.5 for _ in range(size)]
        else:
            vals = [rng.choice(INTS) % (2**64 if kind == "UInt64" else 2**63) for _ in range(size)]
        self.call(f"Set{kind}", vr, n, (ctype * len(vals))(*vals), n_values)

    def op_set(self) -> None:
        self.values("set")

    def op_get(self) -> None:
        self.values("get")

    def op_step(self) -> None:
        rng, t = self.rng, self.t
        h = rng.choice(STEPS)
        at = t if rng.random() < 0.8 else rng.choice([t + 1.0, math.nan, -math.inf, 0.0, t - 0.5e-3])
        flags = [ctypes.c_bool() for _ in range(3)]
        last = ctypes.c_double()
        ptrs = [ctypes.byref(x) if rng.random() < 0.95 else None for x in flags + [last]]
        if self.call("DoStep", at, h, True, *ptrs) <= 1:
            self.t = at + h

    def op_life(self) -> None:
        rng = self.rng
        what = rng.choice(["enter", "exit", "exit", "terminate", "reset", "debug", "stepmode", "event", "config"])
        if what == "enter":
            t0 = rng.choice([0.0, 0.0, 1.5, math.nan, math.inf, -1.0])
            if self.call("EnterInitializationMode", rng.random() < 0.5, 1e-6, t0, rng.random() < 0.5,
                         rng.choice([10.0, math.nan, -5.0])) <= 1:
                self.t = t0
        elif what == "reset":
            if self.call("Reset") <= 1:
                self.t = 0.0
        elif what == "debug":
            cats = (ctypes.c_char_p * 2)(b"logAll", rng.choice([b"logStatusError", b"nonsense", None]))
            self.call("SetDebugLogging", rng.random() < 0.5, rng.randrange(3), ctypes.cast(cats, ctypes.c_void_p)
                      if rng.random() < 0.9 else None)
        else:
            self.call({"exit": "ExitInitializationMode", "terminate": "Terminate", "stepmode": "EnterStepMode",
                       "event": "EnterEventMode", "config": "EnterConfigurationMode"}[what])

    def op_state(self) -> None:
        rng, states = self.rng, self.states
        what = rng.choice(["get", "set", "free", "serialize", "deserialize"])
        if what == "get":
            st = ctypes.c_void_p()
            if self.call("GetFMUState", ctypes.byref(st)) <= 1 and st.value:
                states.append(st)
        elif what == "set" and states:
            self.call("SetFMUState", rng.choice(states))
        elif what == "free" and states:
            st = states.pop(rng.randrange(len(states)))
            self.call("FreeFMUState", ctypes.byref(st))
        elif what == "serialize" and states:
            st = rng.choice(states)
            size = ctypes.c_size_t()
            if self.call("SerializedFMUStateSize", st, ctypes.byref(size)) <= 1:
                n = size.value if rng.random() < 0.9 else max(size.value - rng.randrange(1, 9), 0)
                buf = (ctypes.c_char * max(n, 1))()
                if self.call("SerializeFMUState", st, buf, n) <= 1:
                    self.blobs.append(bytes(buf)[:n])
        else:
            self.deserialize()

    def deserialize(self) -> None:
        """A state from a blob this sequence serialised, flipped, cut or random; set at once in most cases."""
        rng = self.rng
        blob = rng.choice(self.blobs) if self.blobs else None
        if blob is None or (self.junk_states and rng.random() < 0.6):
            b = _flipped(rng, blob or rng.randbytes(rng.randrange(0, 600)), [0, 1, 3])
            if b and rng.random() < 0.3:
                b = b[:rng.randrange(len(b))]
            data = bytes(b)
        else:
            data = blob
        st = ctypes.c_void_p()
        buf = (ctypes.c_char * max(len(data), 1)).from_buffer_copy(data or b"\0")
        if self.call("DeserializeFMUState", buf, len(data), ctypes.byref(st)) <= 1 and st.value:
            self.states.append(st)
            if rng.random() < 0.7:
                self.call("SetFMUState", st)

    def run(self, n_calls: int) -> dict:
        if not self.inst:
            return {"calls": 0, "statuses": {}, "dead": [], "sequence": [], "problem": f"instantiate failed: {self.log}"}
        if self.rng.random() < 0.6:
            self.call("EnterInitializationMode", False, 0.0, 0.0, False, 0.0)
            self.call("ExitInitializationMode")
        for _ in range(n_calls):
            getattr(self, "op_" + self.rng.choices(OPS, weights=OP_WEIGHTS)[0])()
        for st in self.states:
            self.call("FreeFMUState", ctypes.byref(st))
        self.f.FreeInstance(self.inst)
        return {"calls": len(self.calls), "statuses": self.statuses, "dead": [], "sequence": self.calls}


def main3(folder: str, seed: int, n_calls: int, junk_states: bool) -> dict:
    """One random FMI 3.0 call sequence on a fresh instance of an FMI 3.0 build."""
    return Sequence3(folder, seed, junk_states).run(n_calls)


# --- instantiate's own arguments -------------------------------------------------------------

def _argument_pools(folder: str, token: str, fmi3: bool) -> dict[str, list]:
    """{argument: candidates} of instantiate's name, token and resource location; each list starts
    with the FMU's own value (several times, so that it comes often enough to instantiate)."""
    import pathlib

    own_res = pathlib.Path(folder, "resources")
    names = [b"fuzz", b"fuzz", b"", None, b"x" * 5000, b"\xff\xfe", b"%s%n"]
    tokens = [token.encode()] * 4 + [b"", None, b"{00000000-0000-0000-0000-000000000000}", token.encode()[:-1],
                                     token.encode() + b" "]
    if fmi3:
        locations = [str(own_res).encode(), (str(own_res) + "/").encode()] * 2 + [
            b"/tmp", b"", None, b"not-a-path", str(own_res / "missing").encode(), own_res.as_uri().encode(),
            str(own_res.parent).encode()]
    else:
        locations = [own_res.as_uri().encode()] * 4 + [
            b"file:///tmp", b"", None, b"not-a-uri", (own_res.as_uri() + "/missing").encode(),
            (own_res.as_uri() + "/").encode(), b"file://otherhost/x", str(own_res).encode(), b"file:%zz",
            own_res.parent.as_uri().encode(), b"http://example.invalid/r"]
    return {"name": names, "token": tokens, "location": locations}


def _instantiate3(folder: str, md, rng, args: dict, corrupt: bool, log: list, calls: list, statuses: dict) -> bool:
    """fmi3InstantiateCoSimulation with `args` (and a logger, event mode: wrong when `corrupt`), then
    a short run on the instance if one came back; True when it did."""
    f = Fmi3(folder, md)
    logger = _log3(log)
    args["logger"] = rng.choice(["yes", "yes", "yes", "null"]) if corrupt else "yes"
    args["event_mode"] = corrupt and rng.random() < 0.4
    inst = f.InstantiateCoSimulation(args["name"], args["token"], args["location"], bool(args["visible"]),
                                     bool(args["logging"]), args["event_mode"], rng.random() < 0.2, None, 0, None,
                                     ctypes.cast(logger, ctypes.c_void_p) if args["logger"] == "yes" else None,
                                     None)
    if inst:
        for name, a in (("EnterInitializationMode", (False, 0.0, 0.0, False, 0.0)),
                        ("ExitInitializationMode", ()), ("DoStep", (0.0, 0.5e-3, True, None, None, None, None)),
                        ("Terminate", ())):
            calls.append(name)
            _count(statuses, getattr(f, name)(inst, *a))
        f.FreeInstance(inst)
    return bool(inst)


def _instantiate2(folder: str, md, rng, args: dict, corrupt: bool, log: list, calls: list, statuses: dict) -> bool:
    """fmi2Instantiate with `args` (and callbacks, fmuType: wrong when `corrupt`), then a short run
    on the instance if one came back; True when it did."""
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="fuzz")
    cb = _fmi2_callbacks(log)
    args["callbacks"] = rng.choice(["full", "full", "null", "no logger", "no allocate", "no free"]) if corrupt else "full"
    left_out = {"no logger": "logger", "no allocate": "allocateMemory", "no free": "freeMemory"}.get(args["callbacks"])
    partial = fmi2CallbackFunctions()
    for field in ("logger", "allocateMemory", "freeMemory"):
        if field != left_out:
            setattr(partial, field, getattr(cb, field))
    args["type"] = rng.choice([1, 1, 0, 7]) if corrupt else 1
    print(json.dumps(_shown(args)), file=sys.stderr, flush=True)  # before the call: a crash leaves them in stderr
    fn = fmu.dll.fmi2Instantiate
    fn.restype = ctypes.c_void_p
    fn.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int,
                   ctypes.c_int]
    inst = fn(args["name"], args["type"], args["token"], args["location"],
              None if args["callbacks"] == "null" else ctypes.cast(ctypes.pointer(partial), ctypes.c_void_p),
              args["visible"], args["logging"])
    if inst:
        raw = {n: getattr(fmu.dll, n) for n in ("fmi2SetupExperiment", "fmi2EnterInitializationMode",
                                                 "fmi2ExitInitializationMode", "fmi2DoStep", "fmi2Terminate",
                                                 "fmi2FreeInstance")}
        for fn_ in raw.values():
            fn_.restype = ctypes.c_int
        raw["fmi2FreeInstance"].restype = None
        for name, a in (("fmi2SetupExperiment", (0, ctypes.c_double(0.0), ctypes.c_double(0.0), 0, ctypes.c_double(0.0))),
                        ("fmi2EnterInitializationMode", ()), ("fmi2ExitInitializationMode", ()),
                        ("fmi2DoStep", (ctypes.c_double(0.0), ctypes.c_double(0.5e-3), 1)), ("fmi2Terminate", ())):
            calls.append(name)
            _count(statuses, raw[name](ctypes.c_void_p(inst), *a))
        raw["fmi2FreeInstance"](ctypes.c_void_p(inst))
    return bool(inst)


def _shown(args: dict) -> dict:
    return {k: (v.decode(errors="replace")[:60] if isinstance(v, bytes) else v) for k, v in args.items()}


def _text(b) -> bool:
    """A non-empty UTF-8 name (the guard refuses others: pythonfmu makes a Python str of it)."""
    try:
        return bool(b) and bool(b.decode())
    except UnicodeDecodeError:
        return False


def instantiate_args(folder: str, seed: int, fmi3: bool) -> dict:
    """fmi2Instantiate / fmi3InstantiateCoSimulation with random arguments; a short run on any
    instance that comes back. The FMU's own arguments come often enough to instantiate."""
    rng = random.Random(seed)
    md = read_model_description(folder)
    token = (md.instantiationToken if fmi3 else md.guid) or ""
    pools = _argument_pools(folder, token, fmi3)
    # the FMU's own arguments with none, one or a few of them replaced
    args = {"name": pools["name"][0], "token": pools["token"][0], "location": pools["location"][0],
            "visible": rng.choice([0, 1]), "logging": rng.choice([0, 1])}
    for key in rng.sample(sorted(pools), rng.choice([0, 1, 1, 2, 3])):
        args[key] = rng.choice(pools[key])
    corrupt = rng.random() < 0.5  # callbacks, fmuType, logger: replaced in half the cases
    log: list[tuple[int, str]] = []
    calls: list[str] = ["instantiate"]
    statuses: dict[str, int] = {}
    inst = (_instantiate3 if fmi3 else _instantiate2)(folder, md, rng, args, corrupt, log, calls, statuses)
    shown = _shown(args)
    out = {"calls": len(calls), "statuses": statuses, "dead": [m for s, m in log if "unusable" in m],
           "sequence": calls, "instantiated": inst, "args": shown}
    own = (_text(args["name"]) and args["token"] == token.encode() and args["location"] in pools["location"][:2]
           and args.get("callbacks", "full") == "full" and args.get("type", 1) == 1 and args.get("logger") != "null"
           and not args.get("event_mode"))
    if own and not inst:
        out["problem"] = f"the FMU's own arguments did not instantiate: {log[-3:]}"
    if not own and inst and args["token"] != token.encode():
        out["problem"] = f"a wrong GUID / instantiation token {shown['token']!r} was accepted"
    return out


if __name__ == "__main__":
    folder, first, n_calls = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    junk = "--no-junk-states" not in sys.argv
    count = int(sys.argv[sys.argv.index("--count") + 1]) if "--count" in sys.argv else 1
    for seed in range(first, first + count):
        if "--instantiate" in sys.argv:
            out = instantiate_args(folder, seed, "--fmi3" in sys.argv)
        elif "--fmi3" in sys.argv:
            out = main3(folder, seed, n_calls, junk)
        else:
            out = main(folder, seed, n_calls, junk)
        out["seed"] = seed
        print(json.dumps(out), flush=True)
