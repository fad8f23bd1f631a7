"""fmi2Instantiate's own arguments on every pythonfmu FMU (the guard layer, fmus/common/fmi2_guard.c)
and the pythonfmu FMUs in a host without Python.

- A resource location that is not the FMU's own (another folder, "", not a URI, a folder that does
  not exist, the wrong sub-folder), a wrong GUID, a model-exchange fmuType and missing callbacks
  are refused: NULL from fmi2Instantiate with a log message naming the argument, never a crash
  (each FMU's cases run in a child process, so a crash fails the test and not the session). The
  FMU's own location and GUID instantiate (the control), as file:///, file:/ and file://localhost/;
  a native FMU takes and refuses the same locations (one parser, fmus/common/native/file_uri.h).
- A plain C host (tests/c/plain_host.c, not linked with libpython, run with an empty environment)
  runs the pantograph FMU: the guard loads the build's libpython; its outputs equal those of the
  same FMU in a Python host (fmpy), bit for bit: the same interpreter runs the same code.
- A host that cannot load libpython gets NULL and a log line saying what to install.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, simulate_fmu

from fmus import build
from fmus.common.compiler import host_compiler

PYTHONFMU = [n for n, b in build.REGISTRY.items() if isinstance(b, build.PythonFmu) and b.missing() is None]
NATIVE = [n for n, b in build.REGISTRY.items() if not isinstance(b, build.PythonFmu) and b.missing() is None]
PLAIN_HOST = Path(__file__).resolve().parent / "c" / "plain_host.c"

CHILD = textwrap.dedent(r'''
    import ctypes, json, pathlib, sys
    import fmpy
    from fmpy import read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
    from fmpy.logging import addLoggerProxy

    unz = sys.argv[1]
    md = read_model_description(unz)
    own = pathlib.Path(unz, "resources").as_uri()
    f = FMU2Slave(guid=md.guid, unzipDirectory=unz, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="guard")
    log = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append(msg.decode(errors="replace")))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
    addLoggerProxy(ctypes.byref(cb))
    no_alloc = fmi2CallbackFunctions()
    no_alloc.logger = cb.logger
    fn = f.dll.fmi2Instantiate
    fn.restype = ctypes.c_void_p
    fn.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int,
                   ctypes.c_int]
    free = f.dll.fmi2FreeInstance
    free.argtypes = [ctypes.c_void_p]
    cases = {
        "own": (1, md.guid, own, cb),
        "/tmp": (1, md.guid, "file:///tmp", cb),
        "empty": (1, md.guid, "", cb),
        "not a URI": (1, md.guid, "not-a-uri", cb),
        "missing folder": (1, md.guid, own + "/does/not/exist", cb),
        "sub-folder": (1, md.guid, own + "/pythonfmu", cb),
        "http": (1, md.guid, "http://example.invalid/resources", cb),
        "bad escape": (1, md.guid, own + "%zz", cb),
        "wrong GUID": (1, "{00000000-0000-0000-0000-000000000000}", own, cb),
        "model exchange": (0, md.guid, own, cb),
        "no allocateMemory": (1, md.guid, own, no_alloc),
        "no callbacks": (1, md.guid, own, None),
        "name not UTF-8": (1, md.guid, own, cb, b"\xff\xfe"),
        "localhost": (1, md.guid, own.replace("file:///", "file://localhost/", 1), cb),
        "one slash": (1, md.guid, own.replace("file:///", "file:/", 1), cb),
        "another host": (1, md.guid, own.replace("file:///", "file://otherhost/", 1), cb),
        "a path, no URI": (1, md.guid, str(pathlib.Path(unz, "resources")), cb),
        "NUL escape": (1, md.guid, own + "%00", cb),
        "own again": (1, md.guid, own, cb),
    }
    out = {}
    for name, (kind, guid, loc, callbacks, *inst_name) in cases.items():
        del log[:]
        c = fn(inst_name[0] if inst_name else b"guard", kind, guid.encode(), loc.encode(), callbacks and ctypes.byref(callbacks), 0, 0)
        out[name] = {"instance": bool(c), "log": list(log)}
        if c:
            free(c)
    print(json.dumps(out))
''')


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory, fmu_cache):
    return {n: extract(str(p), str(tmp_path_factory.mktemp(n))) for n, p in build.ensure(PYTHONFMU, fmu_cache).items()}


@pytest.mark.parametrize("name", PYTHONFMU)
def test_instantiate_refuses_a_foreign_resource_location_and_a_wrong_guid(unzipped, name, tmp_path):
    out = _instantiate_cases(unzipped[name], tmp_path)
    assert all(out[case]["instance"] for case in TAKEN), {case: out[case] for case in TAKEN}
    words = {"/tmp": "fmuResourceLocation", "empty": "fmuResourceLocation", "not a URI": "fmuResourceLocation",
             "missing folder": "not an existing folder", "sub-folder": "does not hold this FMU's resources",
             "http": "not a file URI", "bad escape": "not a file URI", "wrong GUID": "fmuGUID",
             "model exchange": "co-simulation only", "no allocateMemory": "allocateMemory",
             "name not UTF-8": "instanceName is not UTF-8", "another host": "not a file URI",
             "a path, no URI": "not a file URI", "NUL escape": "not a file URI"}
    assert not out["no callbacks"]["instance"]
    for case, word in words.items():
        assert not out[case]["instance"], f"{name}: {case} was accepted"
        assert any(word in m for m in out[case]["log"]), f"{name}: {case}: {out[case]['log']}"


# the resource locations both parsers take (the guard's and the native core's: fmus/common/native/file_uri.h)
TAKEN = {"own", "own again", "localhost", "one slash"}


def _instantiate_cases(folder: str, tmp_path) -> dict:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    res = subprocess.run([sys.executable, str(script), folder], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"exit {res.returncode}: {res.stderr[-3000:]}"
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", [n for n in NATIVE if n.startswith("pantograph")][:1])
def test_a_native_fmu_takes_the_resource_locations_the_guard_takes(unzipped, name, tmp_path_factory, tmp_path):
    """One file-URI rule for every FMU: the native core and the pythonfmu guard accept the same
    locations (the FMU's own, as file:///, file:/ and file://localhost/) and refuse the same others
    (another host's, a bare path, a NUL or malformed escape, another folder), with a log line."""
    native = extract(str(build.ensure([name], tmp_path_factory.mktemp("native"))[name]), str(tmp_path / "n"))
    guarded = _instantiate_cases(unzipped[PYTHONFMU[0]], tmp_path)
    theirs = _instantiate_cases(native, tmp_path)
    for case in ("own", "localhost", "one slash", "another host", "a path, no URI", "NUL escape", "bad escape", "/tmp", "empty",
                 "not a URI", "http", "missing folder"):
        assert guarded[case]["instance"] == theirs[case]["instance"] == (case in TAKEN), (case, guarded[case], theirs[case])
        assert case in TAKEN or theirs[case]["log"], (case, theirs[case])


def _compile_host(tmp_path) -> Path:
    import fmpy

    cc = host_compiler()
    exe = tmp_path / "plain_host"
    subprocess.run([*cc, "-O1", f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(PLAIN_HOST), "-o", str(exe), "-ldl"],
                   check=True, capture_output=True, text=True)
    needed = subprocess.run(["ldd", str(exe)], capture_output=True, text=True).stdout
    assert "libpython" not in needed, needed
    return exe


def _read_csv(text: str) -> dict[str, np.ndarray]:
    rows = list(csv.reader(text.strip().splitlines()))
    return {k: np.array([float(r[i]) for r in rows[1:]]) for i, k in enumerate(rows[0])}


def test_a_plain_c_host_without_python_runs_the_pantograph_fmu(unzipped, tmp_path):
    if "pantograph_lumped" not in unzipped:
        pytest.skip("no pantograph FMU")
    exe = _compile_host(tmp_path)
    folder = unzipped["pantograph_lumped"]
    res = subprocess.run(["env", "-i", str(exe), folder, "0.05", "0.0005"], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    c_host = _read_csv(res.stdout)
    py_host = simulate_fmu(folder, stop_time=0.05, output_interval=0.0005, step_size=0.0005)
    assert len(c_host["time"]) == len(py_host) == 101
    for name in py_host.dtype.names:
        assert np.array_equal(c_host[name], py_host[name].astype(float)), name
    assert np.max(c_host["strip[1].force"]) > 0  # the pantograph pushes on the wire


def test_a_host_that_cannot_load_libpython_is_told_what_to_install(unzipped, tmp_path):
    if "pantograph_lumped" not in unzipped:
        pytest.skip("no pantograph FMU")
    exe = _compile_host(tmp_path)
    env = {"CATENARY_HIL_LIBPYTHON": str(tmp_path / "libpython-that-is-not-there.so")}
    res = subprocess.run([str(exe), unzipped["pantograph_lumped"], "0.01", "0.0005"], capture_output=True, text=True,
                         timeout=120, env=env)
    assert res.returncode == 3, (res.returncode, res.stderr[-2000:])
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert f"Install Python {version} with its shared library" in res.stderr, res.stderr
    assert "libpython-that-is-not-there.so" in res.stderr
