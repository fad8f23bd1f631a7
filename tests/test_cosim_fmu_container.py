"""A third engine runs our coupled system: the FMU Manipulation Toolbox (`fmucontainer`) turns the SSP
that `export-ssp` writes into one container FMU, which fmpy validates and simulates, and whose
contact force is our master's Jacobi run; `fmutool -check` finds the container and every FMU in it
compliant. Both SSPs: `--catenary native` (native catenary, pythonfmu pantograph) and `--native`.

The container steps its FMUs in parallel mode from the values of the previous communication point
(Jacobi) and exchanges the coupled values during initialisation in its order (catenary first), as our
master does: the same numbers, to round-off. Its SSP reader takes the components and connections
but none of the parameter sets, so the embedded FMUs run on their declared start values; the test
checks first that the scenario's every parameter is that start value (true of the shipped default),
which makes the container's system the scenario's.
"""

import math
import shutil
import subprocess
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from orchestrator import scenario
from orchestrator.analysis import results
from orchestrator.cosim import master
from orchestrator.exports import ssp
from orchestrator.run import ensure_fmus
from orchestrator.scenario import START_SPANS

pytest.importorskip("fmu_manipulation_toolbox")

NS = {"ssd": ssp.SSD, "ssv": ssp.SSV}


def _tool(name: str) -> str:
    exe = Path(sys.executable).parent / name
    found = str(exe) if exe.is_file() else shutil.which(name)
    if not found:
        pytest.skip(f"{name} (fmu-manipulation-toolbox) is not on the path")
    return found


def _scenario(native: bool) -> scenario.Scenario:
    sc = scenario.load("default").with_changes(catenary="native", coupling="jacobi")
    sc.x_end_m = sc.x_start_m + 0.4 * sc.speed  # 0.4 s: 800 steps
    sc.analysis_from_m, sc.analysis_to_m = sc.x_start_m, sc.x_end_m
    return ssp.native_scenario(sc) if native else sc


def _parameters_not_at_their_start(path: Path, x_start_default: float) -> list[str]:
    """`component.parameter = value (start s)` of every SSP parameter whose value is not the FMU's
    declared start, coupled inputs excepted (the container sets those from their connection). The
    catenary's x_start starts negative, which means START_SPANS spans into the line: `x_start_default`."""
    bad = []
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        coupled = {(c.get("endElement"), c.get("endConnector")) for c in root.iterfind(".//ssd:Connection", NS)}
        for comp in root.iterfind(".//ssd:Component", NS):
            with z.open(comp.get("source")) as f, open(path.with_name(Path(comp.get("source")).name), "wb") as g:
                shutil.copyfileobj(f, g)
            md = read_model_description(str(path.with_name(Path(comp.get("source")).name)))
            starts = {v.name: v.start for v in md.modelVariables}
            for p in comp.iterfind(".//ssv:Parameter", NS):
                name, value = p.get("name"), p[0].get("value")
                if (comp.get("name"), name) in coupled:
                    continue
                start = starts[name]
                if name == "x_start" and float(start) < 0:
                    start = x_start_default
                same = (str(start).lower() == value.lower() if not p[0].tag.endswith(("Real", "Integer"))
                        else math.isclose(float(start), float(value), rel_tol=1e-12, abs_tol=1e-15))
                if not same:
                    bad.append(f"{comp.get('name')}.{name} = {value} (start {start})")
    return bad


@pytest.mark.parametrize("native", [False, True], ids=["catenary-native", "native"])
def test_the_toolbox_container_of_our_ssp_runs_like_our_jacobi_run(tmp_path, native):
    sc = _scenario(native)
    fmus = ensure_fmus(sc)
    path = ssp.export(sc, fmus, tmp_path / "default.ssp")
    assert _parameters_not_at_their_start(path, START_SPANS * sc.base_line().span_length) == []

    r = subprocess.run([_tool("fmucontainer"), "-container", f"default.ssp:{sc.step_s!r}"], cwd=tmp_path,
                       capture_output=True, text=True)
    container = tmp_path / "default.fmu"
    assert r.returncode == 0 and container.is_file(), r.stdout[-2000:] + r.stderr[-2000:]
    assert validate_fmu(str(container)) == []

    embedded = sorted((tmp_path / "default.dir").glob("*.fmu"))
    pantograph = "pantograph_lumped_native" if native else "pantograph_lumped"
    assert [f.stem for f in embedded] == ["catenary_modal_native", pantograph]
    for fmu in [container, *embedded]:
        chk = subprocess.run([_tool("fmutool"), "-input", str(fmu), "-check"], capture_output=True, text=True)
        text = chk.stdout + chk.stderr
        assert chk.returncode == 0, text
        assert "seems to be compliant with FMI-2.0" in text and "No semantic error" in text, (fmu.name, text)

    name = f"{pantograph}.strip[1].force"
    res = simulate_fmu(str(container), stop_time=sc.n_steps * sc.step_s, step_size=sc.step_s,
                       output_interval=sc.step_s, output=[name])
    rep = master.run(sc, fmus, out=tmp_path / "ours", progress=False)
    assert rep.ok, rep.reason
    F_ours = results.read(tmp_path / "ours")["pantograph1.strip[1].force"]
    F_container = res[name]
    assert len(F_container) == len(F_ours) == sc.n_steps + 1  # after initialisation, then every step
    np.testing.assert_allclose(res["time"], np.arange(sc.n_steps + 1) * sc.step_s, rtol=0, atol=1e-9)
    assert np.max(np.abs(F_container - F_ours)) < 1e-9
    assert np.ptp(F_ours) > 10.0  # a live pantograph
