"""The native FMU's binaries and sources, outside Python.

- a small C importer (tests/c/importer.c), compiled here, runs the default experiment in a
  process with an EMPTY environment (env -i) and no Python, and prints what fmpy gets;
- fmi2DoStep does not allocate or open files (the importer interposes malloc/calloc/realloc/fopen);
- `fmpy compile` rebuilds the linux64 binary from the FMU's sources/ and it still runs the same;
- the build works with zig alone (no system C compiler).
The cross-compiled win64 and darwin64 binaries: test_native_xplatform.py.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from fmus.catenary_modal.native import build as nb
from fmus.common.compiler import host_compiler

from test_native_fmu import native_fmu  # noqa: E402  (one build per session)

IMPORTER = Path(__file__).resolve().parent / "c" / "importer.c"


@pytest.fixture(scope="module")
def fmu_path():
    return native_fmu()


@pytest.fixture(scope="module")
def unzipped(fmu_path, tmp_path_factory):
    d = tmp_path_factory.mktemp("native-bin-unzipped")
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(d)
    return d


@pytest.fixture(scope="module")
def importer(tmp_path_factory):
    exe = tmp_path_factory.mktemp("importer") / "importer"
    cmd = host_compiler()
    subprocess.run(cmd + ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{nb.fmi_headers_dir()}", str(IMPORTER),
                          "-o", str(exe), "-ldl"], check=True, capture_output=True)
    return exe


def run_importer(exe: Path, unzipdir: Path, stop: float, dt: float):
    """Run the C importer with an empty environment; (structured array, stderr)."""
    proc = subprocess.run(["/usr/bin/env", "-i", str(exe), str(unzipdir), repr(stop), repr(dt)],
                          capture_output=True, text=True, env={})
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    return {n: rows[:, j] for j, n in enumerate(names)}, proc.stderr


def test_c_importer_in_an_empty_environment_matches_fmpy(importer, unzipped, fmu_path):
    stop, dt = 3.0, 1e-3
    got, err = run_importer(importer, unzipped, stop, dt)
    ref = fmpy.simulate_fmu(str(fmu_path), stop_time=stop, output_interval=dt)
    assert len(got["time"]) == len(ref) == 3001
    for name in ref.dtype.names:
        assert np.array_equal(got[name], ref[name]), name
    assert got["n_slack"].max() >= 1 and np.ptp(got["x_support"]) >= 3 * 57.0  # slack droppers, supports passed
    # real-time discipline: not one allocation or file opening inside fmi2DoStep
    assert "calls during fmi2DoStep: 0" in err, err
    assert int(err.split("calls during fmi2Instantiate: ")[1].split()[0]) >= 2, err  # the count works
    # no Python anywhere: the binary needs no Python symbol
    so = (unzipped / "binaries" / "linux64" / "catenary_modal_native.so").read_bytes()
    assert b"_Py_" not in so and b"libpython" not in so


def test_fmpy_compile_rebuilds_from_the_sources(fmu_path, tmp_path):
    if shutil.which("cmake") is None and not (Path(sys.executable).parent / "cmake").exists():
        pytest.fail("fmpy compile needs cmake (pip install cmake)")
    fmu = tmp_path / "catenary_modal_native.fmu"
    shutil.copy(fmu_path, fmu)
    with zipfile.ZipFile(fmu) as z:
        old = z.read("binaries/linux64/catenary_modal_native.so")
    env = {"PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-m", "fmpy.cli", "compile", str(fmu)], capture_output=True, text=True,
                          env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    with zipfile.ZipFile(fmu) as z:
        new = z.read("binaries/linux64/catenary_modal_native.so")
        d = tmp_path / "unz"
        z.extractall(d)
    assert new != old, "fmpy compile did not replace the linux64 binary"
    a = fmpy.simulate_fmu(str(fmu), output_interval=2e-3)
    b = fmpy.simulate_fmu(str(fmu_path), output_interval=2e-3)
    # CMake's own flags (-O3, gnu99): the same numbers, since model.c forbids fused multiply-add
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    # fmpy's CMake project links no libm: the rebuilt binary relies on the host having it loaded
    # (Python does; a C host links -lm), our own build links it (see the importer test)


def test_system_compiler_build_gives_the_same_numbers(tmp_path, fmu_path):
    """The shipped linux64 binary comes from zig (against glibc 2.17); the system compiler (gcc
    here) builds the same sources to the same numbers: plain IEEE arithmetic, no fused multiply-add."""
    fmu = nb.build(tmp_path, platforms=("linux64",), use_system_compiler=True)
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    assert "binaries/linux64/catenary_modal_native.so" in names and not any("win64" in n for n in names)
    a = fmpy.simulate_fmu(str(fmu), output_interval=2e-3)
    b = fmpy.simulate_fmu(str(fmu_path), output_interval=2e-3)
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name


def glibc_versions(so: Path) -> set[tuple[int, ...]]:
    """The GLIBC_x.y versions a shared object's undefined symbols need, from its .gnu.version_r
    section (read with readelf -V)."""
    out = subprocess.run(["readelf", "-V", "-W", str(so)], capture_output=True, text=True, check=True).stdout
    return {tuple(int(x) for x in v.split(".")) for v in re.findall(r"Name: GLIBC_([0-9.]+)", out)}


def test_shipped_linux64_binary_needs_glibc_2_17_at_most(unzipped):
    """Rigs run long-term Linux releases (RHEL 7/8, Ubuntu 20.04): the linux64 binary is linked
    against glibc 2.17, so it needs no newer symbol version."""
    if shutil.which("readelf") is None:
        pytest.skip("readelf (binutils) is not installed")
    versions = glibc_versions(unzipped / "binaries" / "linux64" / "catenary_modal_native.so")
    assert versions, "no GLIBC symbol version found: the reader does not work"
    assert max(versions) <= (2, 17), sorted(versions)


def test_sources_are_complete_and_compile_with_strict_warnings(unzipped, tmp_path):
    """What a HIL tool gets under sources/ compiles alone (its FMI headers included), C99, -Werror."""
    src = unzipped / "sources"
    files = {p.name for p in src.iterdir()}
    assert set(nb.C_SOURCES) | set(nb.C_HEADERS) | set(nb.FMI_HEADERS) | {"config.h"} <= files
    cmd = host_compiler()
    out = tmp_path / "x.so"
    proc = subprocess.run(cmd + nb.CFLAGS + ["-fPIC", "-fvisibility=hidden", f"-I{src}"] +
                          [str(src / f) for f in nb.C_SOURCES] + ["-o", str(out), "-lm"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_default_experiment_is_clean_under_address_and_undefined_behaviour_sanitizers(unzipped, tmp_path):
    """The sources and the importer built with -fsanitize=address,undefined: the default experiment,
    state get/set and the repeated first step run without a report (any report aborts the run)."""
    cc = host_compiler()
    probe = tmp_path / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    if subprocess.run([*cc, "-fsanitize=address,undefined", str(probe), "-o", str(tmp_path / "probe")],
                                capture_output=True).returncode != 0:
        pytest.skip("no C compiler with the address/undefined-behaviour sanitizer runtimes here")
    d = tmp_path / "fmu"
    shutil.copytree(unzipped, d)
    san = ["-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    src = d / "sources"
    subprocess.run([*cc, "-std=c99", "-fPIC", "-shared", *san, f"-I{src}", *[str(src / f) for f in nb.C_SOURCES],
                    "-o", str(d / "binaries" / "linux64" / "catenary_modal_native.so"), "-lm"], check=True)
    exe = tmp_path / "importer"
    subprocess.run([*cc, "-std=c99", *san, "-DIMPORTER_NO_INTERPOSE", f"-I{nb.fmi_headers_dir()}", str(IMPORTER),
                    "-o", str(exe), "-ldl"], check=True)
    proc = subprocess.run([str(exe), str(d), "3.0", "0.0005", "20"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "ERROR" not in proc.stderr and "runtime error" not in proc.stderr, proc.stderr[-4000:]
    rows = proc.stdout.strip().splitlines()
    assert len(rows) == 1 + 6001


def test_sources_link_into_one_binary_with_another_fmu(unzipped, tmp_path):
    """A HIL tool may compile source-code FMUs together: with FMI2_FUNCTION_PREFIX the FMI functions
    are renamed and every other external name is catmod_*, so an object defining the usual names
    (model_start, res_load, fmi2DoStep ...) links next to it, and the prefixed FMU runs."""
    cc = host_compiler()
    src = unzipped / "sources"
    other = tmp_path / "other_fmu.c"
    other.write_text("int model_bind(void) { return 1; }\nint model_start(void) { return 2; }\n"
                     "int res_load(void) { return 3; }\nint res_get(void) { return 4; }\n"
                     "int fmi2DoStep(void) { return 5; }\n")
    main = tmp_path / "main.c"
    main.write_text('#include <stdio.h>\nconst char *catenary_modal_native_fmi2GetVersion(void);\n'
                    'int fmi2DoStep(void);\nint model_start(void);\n'
                    'int main(void) { printf("%s %d %d\\n", catenary_modal_native_fmi2GetVersion(), fmi2DoStep(), '
                    'model_start()); return 0; }\n')
    exe = tmp_path / "both"
    cmd = cc + ["-std=c99", "-O1", "-Wall", "-Werror", "-DFMI2_FUNCTION_PREFIX=catenary_modal_native_",
                        f"-I{src}", *[str(src / f) for f in nb.C_SOURCES], str(other), str(main), "-o", str(exe), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["2.0", "5", "2"]
