"""Run an exported SSP file in Ecos (the `ecospy` package), in a child process.

Ecos's library needs oneTBB (the `tbb` package) on the dynamic loader's path, which a running
process cannot change for itself: `run()` starts a child Python with LD_LIBRARY_PATH holding the
folder of `libtbb.so.12` (found from the `tbb` distribution's file list) and returns what the child
recorded. The child initialises the simulation with the SSP's parameter set (orchestrator.exports.ssp
names every component's set the same, so that one name applies them all), steps it at the
communication step and reads the requested variables (`instance::variable`) after every step, or,
with `signals` empty, steps without reading (for timing).

`simulate()` runs the standalone `ecos` command-line binary that the ecospy wheel ships instead: a
process without Python, which loads the FMUs itself (an SSP of Python-free FMUs only: `export-ssp
--native`). Its CSV prints every real with 6 decimals (std::to_string; its CSV config selects
variables and a decimation, not digits) and every integer exactly; `with_components()` adds
components and connections to an SSP, so that a measuring FMU of the caller's (one that outputs a
difference to a reference, scaled up) reads a value there to more digits than the CSV prints.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


class EcosError(RuntimeError):
    """Ecos or its dependencies are missing, or the simulation failed; the message says which."""


def tbb_library_dir() -> Path:
    """The folder holding oneTBB's libtbb.so.12 (from the `tbb` package)."""
    from importlib import metadata
    try:
        dist = metadata.distribution("tbb")
    except metadata.PackageNotFoundError:
        raise EcosError("Ecos needs oneTBB: pip install tbb") from None
    for f in dist.files or []:
        if f.name.startswith("libtbb.so.12"):
            return Path(dist.locate_file(f)).resolve().parent
    raise EcosError("the tbb package holds no libtbb.so.12")


def environment() -> dict:
    env = dict(os.environ)
    lib = str(tbb_library_dir())
    env["LD_LIBRARY_PATH"] = lib + (os.pathsep + env["LD_LIBRARY_PATH"] if env.get("LD_LIBRARY_PATH") else "")
    return env


def standalone_binary(folder: Path) -> Path:
    """An executable copy, in `folder`, of the `ecos` binary of the ecospy wheel (the wheel does not
    keep its executable bit). Found without importing ecospy, whose import needs oneTBB loaded."""
    from importlib.util import find_spec
    spec = find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise EcosError("the standalone Ecos binary comes with ecospy: pip install ecospy")
    src = Path(next(iter(spec.submodule_search_locations))) / "binaries" / "ecos"
    if not src.is_file():
        raise EcosError(f"the ecospy package holds no binaries/ecos ({src})")
    exe = Path(folder) / "ecos"
    shutil.copyfile(src, exe)
    exe.chmod(0o755)
    return exe


def simulate(exe: Path, ssp_path: Path, step_s: float, n_steps: int, parameter_set: str | None,
             cwd: Path) -> tuple[dict[str, np.ndarray], list[str]]:
    """`ecos simulate` of the SSP for n_steps of step_s, single-threaded, in folder `cwd`; returns the CSV's real columns
    ({"instance::variable": values after initialisation and after every step}) and the paths of
    every shared object the process loaded (the dynamic loader's own list, LD_DEBUG=files)."""
    ssp_path = Path(ssp_path).resolve()
    # it steps while time + step <= stop time, its time a running sum: half a step of margin
    stop_s = (int(n_steps) + 0.5) * float(step_s)
    cmd = [str(exe), "simulate", "--path", str(ssp_path), "--stepSize", repr(float(step_s)),
           "--stopTime", repr(stop_s), "--noParallel", "--logLevel", "warn"]
    if parameter_set:
        cmd += ["--parameterSet", parameter_set]
    r = subprocess.run(cmd, cwd=cwd, env=dict(environment(), LD_DEBUG="files"), capture_output=True, text=True)
    table = Path(cwd) / f"{ssp_path.stem}.csv"
    if r.returncode != 0 or not table.is_file():
        tail = "\n".join(ln for ln in r.stderr.splitlines() if "file=" not in ln)[-2000:]
        raise EcosError(f"ecos simulate {ssp_path} failed (exit {r.returncode}): {tail} {r.stdout[-1000:]}")
    loaded = sorted(set(re.findall(r"file=(\S+?);?\s", r.stderr)))
    return read_csv(table), loaded


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """The real and integer columns of an Ecos CSV, by `instance::variable` (and `time`)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f, skipinitialspace=True))
    head, body = rows[0], rows[1:]
    out = {"time": np.array([float(r[1]) for r in body])}
    for i, h in enumerate(head):
        if h.endswith("[REAL]"):
            out[h[:-len("[REAL]")]] = np.array([float(r[i]) for r in body])
        elif h.endswith("[INT]"):
            out[h[:-len("[INT]")]] = np.array([int(r[i]) for r in body])
    return out


def with_components(ssp_path: Path, out: Path, components: list[tuple[str, Path]],
                    connections: list[tuple[str, str, str, str]]) -> Path:
    """A copy of an SSP from orchestrator.exports.ssp with more components (instance name, FMU file: its
    inputs and outputs as connectors, no parameter set) and more plain connections (start element,
    output, end element, input)."""
    import zipfile
    from fmpy import read_model_description
    with zipfile.ZipFile(ssp_path) as z:
        files = {n: z.read(n) for n in z.namelist()}
    ssd = files["SystemStructure.ssd"].decode()
    elements = []
    for name, fmu in components:
        md = read_model_description(str(fmu))
        resource = f"resources/{name}_{Path(fmu).name}"
        files[resource] = Path(fmu).read_bytes()
        conns = "".join(f'\n          <ssd:Connector name="{v.name}" kind="{v.causality}">'
                        f"<ssc:{v.type}/></ssd:Connector>" for v in md.modelVariables
                        if v.causality in ("input", "output"))
        elements.append(f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
                        f'source="{resource}">\n        <ssd:Connectors>{conns}\n        </ssd:Connectors>\n'
                        "      </ssd:Component>\n")
    ssd = ssd.replace("    </ssd:Elements>", "".join(elements) + "    </ssd:Elements>", 1)
    ssd = ssd.replace("    </ssd:Connections>", "".join(
        f'      <ssd:Connection startElement="{a}" startConnector="{ac}" endElement="{b}" endConnector="{bc}"/>\n'
        for a, ac, b, bc in connections) + "    </ssd:Connections>", 1)
    files["SystemStructure.ssd"] = ssd.encode()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for n, data in files.items():
            z.writestr(n, data)
    return Path(out)


def run(ssp_path: Path, step_s: float, n_steps: int, signals: list[str], parameter_set: str | None) -> dict:
    """Run the SSP in Ecos for n_steps of step_s; returns {"values": array (n_steps, len(signals)),
    "initial": values after initialisation, "wall_s": wall time of the stepping, "cpu_s": CPU time of
    the stepping, all of the child's threads}."""
    with tempfile.TemporaryDirectory(prefix="cathil-ecos-") as d:
        spec = Path(d) / "spec.json"
        out = Path(d) / "out.npz"
        spec.write_text(json.dumps({"ssp": str(Path(ssp_path).resolve()), "step_s": step_s, "n_steps": int(n_steps),
                                    "signals": list(signals), "parameter_set": parameter_set, "out": str(out)}))
        r = subprocess.run([sys.executable, "-m", "orchestrator.exports.ecos", str(spec)], env=environment(),
                           capture_output=True, text=True)
        if r.returncode != 0 or not out.is_file():
            raise EcosError(f"Ecos run of {ssp_path} failed (exit {r.returncode}): {r.stderr.strip()[-2000:]}")
        z = np.load(out)
        return {"values": z["values"], "initial": z["initial"], "wall_s": float(z["wall_s"]),
                "cpu_s": float(z["cpu_s"])}


def _child(spec_path: str) -> int:
    import time
    from ecospy import EcosLib, EcosSimulation
    spec = json.loads(Path(spec_path).read_text())
    EcosLib.set_log_level("warn")
    sigs = spec["signals"]
    n = spec["n_steps"]
    values = np.empty((n, len(sigs)))
    with EcosSimulation(step_size=spec["step_s"], ssp_path=spec["ssp"]) as sim:
        if not sim.init(parameter_set=spec["parameter_set"]):
            raise EcosError(f"Ecos init failed: {EcosLib.get_last_error()}")
        initial = np.array([sim.get_real(s) for s in sigs])
        t0, c0 = time.perf_counter(), time.process_time()
        if sigs:
            get = sim.get_real
            for i in range(n):
                sim.step()
                values[i] = [get(s) for s in sigs]
        else:
            sim.step(n)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        sim.terminate()
    np.savez(spec["out"], values=values, initial=initial, wall_s=wall, cpu_s=cpu)
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1]))
