"""Random FMI 2.0 call sequences on the native FMU, in a child process (a crash or a hang there
fails the test instead of ending the session): wrong call orders, invalid and random value
references, NaN / infinite / huge values, bad steps and communication points, strings that are
not UTF-8, NULL arrays, random or mutated FMU states, reset and terminate anywhere. Every call
must return (fmi2OK or fmi2Error with a message, never a crash or a hang), and after the storm a
fresh instance still gives the reference numbers. Seeded: a failure repeats."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile

import pytest

from test_native_fmu import native_fmu  # noqa: E402  (one build per session)

SEQUENCES = 250
CALLS = 40

CHILD = textwrap.dedent(r'''
    import ctypes, math, random, sys
    import fmpy
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
    from fmpy.model_description import read_model_description

    unz, n_seq, n_calls = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    md = read_model_description(unz)
    n_vars = len(md.modelVariables)
    errors_without_message = 0
    last = []

    def log(env, inst, status, category, message):
        last.append(status)

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    from fmpy.logging import addLoggerProxy
    addLoggerProxy(ctypes.byref(cb))

    rng = random.Random(20261215)
    VALUES = [0.0, -1.0, 1.0, 1e-12, 5e-4, 2.5e-4, 83.3, 1e7, -1e7, 1e300, -1e300, float("nan"), float("inf"),
              -float("inf"), 120.0, 3.0, 57.0]
    INTS = [0, 1, 2, 4, 5, -5, 1000, 2**31 - 1, -2**31]
    STRINGS = [b"c270", b"en50318", b"3s-75-115", b"3S-75-115", b"", b"\xff\xfe\x00", b"x" * 5000, None]

    def vrs(k):
        pool = list(range(n_vars)) + [n_vars, 9999, 2**32 - 1]
        return (ctypes.c_uint * k)(*[rng.choice(pool) for _ in range(k)])

    class _Raw:
        """The binary's FMI functions as they are (fmpy's wrappers raise on an error status)."""

        def __init__(self, dll):
            self.dll = dll

        def __getattr__(self, name):
            fn = getattr(self.dll, name)
            fn.restype = ctypes.c_int

            def call(*args):
                return fn(*[ctypes.c_double(a) if isinstance(a, float) else a for a in args])
            return call

    blob = None
    for seq in range(n_seq):
        f = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"fuzz{seq}")
        f.instantiate(callbacks=cb)
        c = f.component
        raw = _Raw(f.dll)
        t = 0.0
        states = []
        for _ in range(n_calls):
            op = rng.randrange(16)
            del last[:]
            if op == 0:
                st = raw.fmi2SetupExperiment(c, rng.random() < 0.5, 1e-6, rng.choice([0.0, 1.0, float("nan"), float("inf")]),
                                           rng.random() < 0.5, rng.choice([0.0, 3.0, -1.0, float("nan")]))
            elif op == 1:
                st = raw.fmi2EnterInitializationMode(c)
            elif op == 2:
                st = raw.fmi2ExitInitializationMode(c)
            elif op == 3:
                h = rng.choice([1e-3, 5e-4, 2e-3, 7e-4, 0.0, -1e-3, float("nan"), float("inf"), 1e300, 0.05])
                t0 = rng.choice([t, t, t, t + 1.0, float("nan"), -t])
                st = raw.fmi2DoStep(c, t0, h, 1)
                if st == 0:
                    t = t0 + h
            elif op in (4, 5):
                k = rng.randrange(0, 4)
                st = raw.fmi2SetReal(c, vrs(k), k, (ctypes.c_double * k)(*[rng.choice(VALUES) for _ in range(k)]))
            elif op == 6:
                k = rng.randrange(0, 3)
                st = raw.fmi2SetInteger(c, vrs(k), k, (ctypes.c_int * k)(*[rng.choice(INTS) for _ in range(k)]))
            elif op == 7:
                k = rng.randrange(0, 3)
                st = raw.fmi2SetString(c, vrs(k), k, (ctypes.c_char_p * k)(*[rng.choice(STRINGS) for _ in range(k)]))
            elif op == 8:
                k = rng.randrange(0, 4)
                st = raw.fmi2GetReal(c, vrs(k), k, (ctypes.c_double * k)())
            elif op == 9:
                k = rng.randrange(0, 4)
                which = rng.randrange(3)
                if which == 0:
                    st = raw.fmi2GetInteger(c, vrs(k), k, (ctypes.c_int * k)())
                elif which == 1:
                    st = raw.fmi2GetBoolean(c, vrs(k), k, (ctypes.c_int * k)())
                else:
                    st = raw.fmi2GetString(c, vrs(k), k, (ctypes.c_char_p * k)())
            elif op == 10:
                s = ctypes.c_void_p()
                st = raw.fmi2GetFMUstate(c, ctypes.byref(s))
                if st == 0:
                    states.append(s)
                    size = ctypes.c_size_t()
                    raw.fmi2SerializedFMUstateSize(c, s, ctypes.byref(size))
                    buf = (ctypes.c_char * size.value)()
                    if raw.fmi2SerializeFMUstate(c, s, buf, size) == 0:
                        blob = bytes(buf)
            elif op == 11 and states:
                st = raw.fmi2SetFMUstate(c, rng.choice(states))
            elif op == 12:
                data = bytearray(blob) if blob and rng.random() < 0.7 else bytearray(rng.randbytes(rng.randrange(0, 900)))
                for _ in range(rng.randrange(0, 3)):
                    if data:
                        data[rng.randrange(len(data))] ^= rng.randrange(1, 256)
                s = ctypes.c_void_p()
                buf = (ctypes.c_char * len(data)).from_buffer_copy(bytes(data)) if data else (ctypes.c_char * 1)()
                st = raw.fmi2DeSerializeFMUstate(c, buf, len(data), ctypes.byref(s))
                if st == 0:
                    states.append(s)
            elif op == 13:
                st = raw.fmi2Reset(c)
                t = 0.0
            elif op == 14:
                st = raw.fmi2Terminate(c)
            else:
                cats = (ctypes.c_char_p * 2)(b"logAll", rng.choice([b"logStatusError", b"nonsense", None]))
                st = raw.fmi2SetDebugLogging(c, rng.random() < 0.5, rng.randrange(3), cats)
            if st not in (0, 1, 2, 3):
                print("bad status", op, st, file=sys.stderr)
                sys.exit(3)
            if st == 3 and not last:
                errors_without_message += 1
        for s in states:
            raw.fmi2FreeFMUstate(c, ctypes.byref(s))
        raw.fmi2FreeInstance(c)
    print("DONE", n_seq, "errors without a message:", errors_without_message)
''')


def native_pantograph(tmp_path_factory):
    from test_native_pantograph import native
    return native(tmp_path_factory, "3mass-hw")


def native_rig(tmp_path_factory):
    from test_native_rig import native_rig as build
    return build(tmp_path_factory)


def native_modal(tmp_path_factory):
    return native_fmu()  # the session's FMU folder (tests/conftest.py)


FMUS = {"catenary_modal_native": native_modal, "pantograph_lumped_native": native_pantograph,
        "hil_rig_native": native_rig}


@pytest.fixture(scope="module", params=sorted(FMUS))
def fmu(request, tmp_path_factory):
    return FMUS[request.param](tmp_path_factory)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    d = tmp_path_factory.mktemp("native-fuzz")
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    return d


def test_random_call_sequences_never_crash_or_hang(unzipped, tmp_path):
    script = tmp_path / "fuzz.py"
    script.write_text(CHILD)
    proc = subprocess.run([sys.executable, str(script), str(unzipped), str(SEQUENCES), str(CALLS)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    assert f"DONE {SEQUENCES} errors without a message: 0" in proc.stdout, proc.stdout + proc.stderr[-2000:]


def test_a_fresh_instance_after_the_storm_gives_the_reference_numbers(unzipped, fmu):
    import fmpy
    import numpy as np

    a = fmpy.simulate_fmu(str(unzipped), stop_time=0.5, output_interval=1e-3)
    b = fmpy.simulate_fmu(str(fmu), stop_time=0.5, output_interval=1e-3)
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name
