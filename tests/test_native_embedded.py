"""The embedded build of the native FMU (`catenary-hil build --embedded`): the step data compiled
into the C sources as a constant array, for targets without a file system or heap after start.

- the same numbers, bit for bit, as the resource build, and the FMU carries no resources/;
- what the objects need (nm): the step object (catenary_modal_step.c) references libm and memset
  only, no file, heap or printf function; the whole embedded binary no file or heap function
  (messages are formatted with snprintf, outside the step path); in fmi2DoStep nothing is
  allocated (the C importer counts);
- the sources compile alone with `gcc -std=c99 -Wall -Wextra -Werror -pedantic`, and with zig
  for aarch64 Linux.
"""

from __future__ import annotations

import argparse
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.model_description import read_model_description

from fmus.catenary_modal.native import build as nb
from fmus.common.compiler import host_compiler, zig_compiler
from fmus.common.native import codegen

from test_native_binaries import IMPORTER, run_importer  # noqa: E402
from test_native_fmu import native_fmu  # noqa: E402  (one build per session)

STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
FORBIDDEN = ("fopen", "fread", "fwrite", "fclose", "malloc", "calloc", "realloc", "free", "printf", "puts")


@pytest.fixture(scope="module")
def embedded(tmp_path_factory):
    """(embedded FMU, its unzipped folder), built through the `catenary-hil build --embedded` entry."""
    from fmus import build

    out = tmp_path_factory.mktemp("embedded")
    args = argparse.Namespace(out=str(out), only=["catenary_modal_native"], preset=None, set=[], embedded=True)
    assert build.main(args) == 0
    fmu = build.fmu_path("catenary_modal_native", out, {"embedded": True})  # an options variant of its own
    d = out / "unz"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    return fmu, d


def undefined(obj: Path) -> set[str]:
    out = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1].split("@")[0] for line in out.splitlines() if line.strip()}


def test_embedded_build_equals_the_resource_build_bit_for_bit(embedded):
    fmu, d = embedded
    names = zipfile.ZipFile(fmu).namelist()
    assert not any(n.startswith("resources/") for n in names) and "sources/stepdata_embedded.c" in names
    md = read_model_description(str(fmu), validate=True)
    assert "stepdata_embedded.c" in md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    ref = native_fmu()
    start = {"contact[1].force": 180.0}  # slack droppers
    a = fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=1e-3, start_values=start)
    b = fmpy.simulate_fmu(str(ref), stop_time=2.0, output_interval=1e-3, start_values=start)
    assert b["n_slack"].max() >= 1 and np.ptp(b["x_support"]) >= 2 * 57.0  # through shifts forward
    for name in b.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []


def test_the_c_importer_runs_the_embedded_fmu_without_files_or_allocation_in_the_step(embedded, tmp_path, unzipped_ref):
    fmu, d = embedded
    exe = tmp_path / "importer"
    cmd = host_compiler()
    subprocess.run(cmd + ["-std=c99", "-O2", f"-I{codegen.fmi_headers_dir()}", str(IMPORTER), "-o", str(exe), "-ldl"],
                   check=True, capture_output=True)
    got, err = run_importer(exe, d, 1.0, 1e-3)
    ref, _ = run_importer(exe, unzipped_ref, 1.0, 1e-3)
    assert "calls during fmi2DoStep: 0" in err, err
    # instantiation: the instance and the model storage, through the importer's callbacks; no file
    assert "calls during fmi2Instantiate: 2" in err, err
    for name in ref:
        assert np.array_equal(got[name], ref[name]), name
    so = d / "binaries" / "linux64" / "catenary_modal_native.so"
    needs = undefined(so)
    assert not needs & set(FORBIDDEN), sorted(needs & set(FORBIDDEN))
    assert {"sin", "cos", "floor"} & needs  # the reader works


@pytest.fixture(scope="module")
def unzipped_ref(tmp_path_factory):
    d = tmp_path_factory.mktemp("embedded-ref")
    with zipfile.ZipFile(native_fmu()) as z:
        z.extractall(d)
    return d


def test_step_object_references_no_file_heap_or_printf_function(embedded, tmp_path):
    cc = host_compiler()
    src = embedded[1] / "sources"
    objs = {}
    for f in sorted(src.glob("*.c")):
        obj = tmp_path / (f.stem + ".o")
        proc = subprocess.run([*cc, *STRICT, "-fPIC", f"-I{src}", "-c", str(f), "-o", str(obj)], capture_output=True,
                              text=True)
        assert proc.returncode == 0, f"{f.name}:\n{proc.stderr}"
        objs[f.stem] = undefined(obj)
    step = objs["catenary_modal_step"]
    assert step <= {"sin", "cos", "sincos", "floor", "memset", "memcpy"}, sorted(step)
    assert not any(bad in name for name in step for bad in FORBIDDEN + ("snprintf", "stdio", "FILE", "write"))
    for stem, needs in objs.items():  # no object of the embedded build opens files or uses the heap
        assert not needs & set(FORBIDDEN), (stem, sorted(needs & set(FORBIDDEN)))
    assert objs["stepdata_embedded"] == set()


def test_sources_compile_for_aarch64_linux_with_zig(embedded, tmp_path):
    zig = zig_compiler("aarch64-linux-gnu")
    if zig is None:
        pytest.fail("the ziglang package is part of the build requirements")
    src = embedded[1] / "sources"
    out = tmp_path / "catenary_modal_native.so"
    proc = subprocess.run(zig + [*STRICT, "-ffp-contract=off", "-shared", "-fPIC",
                                 f"-I{src}", *map(str, sorted(src.glob("*.c"))), "-o", str(out), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    head = out.read_bytes()[:20]
    assert head[:4] == b"\x7fELF" and head[4] == 2 and int.from_bytes(head[18:20], "little") == 183  # EM_AARCH64


def test_build_digest_tells_embedded_from_resource_builds():
    from fmus.build import REGISTRY

    entry = REGISTRY["catenary_modal_native"]
    assert entry.digest({"embedded": True}) != entry.digest({})
    assert entry.digest({"embedded": False}) == entry.digest({})
    assert nb.build.__kwdefaults__["embedded"] is False
