"""The native (C) modal catenary FMU against the Python model, through fmpy.

Groups: the step-data resource (round trip, entry by entry equal to the assembly); the
modelDescription contract with the pythonfmu catenary_modal.fmu; parity of full runs (shifts and
slack droppers) with the numba model and the pythonfmu FMU; FMU state bit for bit; error paths.
The binaries, the C importer, `fmpy compile` and the cross-compiled files: test_native_binaries.py.
"""

from __future__ import annotations

import atexit
import ctypes
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
    fmi2CallbackFreeMemoryTYPE
from fmpy.model_description import read_model_description

from fmus.catenary_modal.assembly import assemble
from fmus.catenary_modal.fmu import CatenaryModal
from fmus.catenary_modal.model import ModalCatenary
from fmus.catenary_modal.native import build as nb
from fmus.common.native import stepdata
from fmus.catenary_modal.parameters import PRESETS, ModalParameters
from fmus.catenary_modal.parameters import modal_catenary_ports
from fmus.common.ports import MAX_CONTACTS, fmi_initial, static_force_ports

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def native_fmu(preset=None, overrides=None) -> Path:
    """The host platform's (linux64) build of these options in the session's FMU folder
    (tests/conftest.py: once a session, shared with the other test modules and the runs); the
    cross-compiled binaries come from `full_fmu()`."""
    from fmus.build import ensure, options
    from orchestrator.run import fmu_dir

    return ensure(["catenary_modal_native"], fmu_dir().absolute(), options(preset, overrides))["catenary_modal_native"]


# The complete build (linux64, win64, darwin64) starts in a child process when this module is
# collected: with a cold zig cache the win64 cross-compilation first builds the MinGW runtime
# (a minute or two, once per machine), which then overlaps the rest of the test session.
_FULL: dict = {}


def _start_full_build() -> None:
    d = Path(tempfile.mkdtemp(prefix="cathil-native-full-"))
    code = "import sys; from fmus.catenary_modal.native.build import build; build(sys.argv[1])"
    proc = subprocess.Popen([sys.executable, "-c", code, str(d)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    _FULL.update(dir=d, proc=proc)

    def cleanup():
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        shutil.rmtree(d, ignore_errors=True)

    atexit.register(cleanup)


_start_full_build()


def full_fmu() -> Path:
    """The complete default build (all three platforms), waiting for the child process."""
    proc = _FULL["proc"]
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, f"the native build failed:\n{out.decode(errors='replace')[-4000:]}"
    return _FULL["dir"] / "catenary_modal_native.fmu"


@pytest.fixture(scope="session")
def fmu_path():
    return native_fmu()


@pytest.fixture(scope="session")
def unzipped(fmu_path, tmp_path_factory):
    d = tmp_path_factory.mktemp("native-unzipped")
    with zipfile.ZipFile(fmu_path) as z:
        z.extractall(d)
    return d


class Slave:
    """An fmpy FMU2Slave of the unzipped native FMU that records its log messages."""

    def __init__(self, unzipdir: Path, name="native"):
        self.md = read_model_description(str(unzipdir))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def log(env, inst, status, category, message):
            self.messages.append((status, message.decode()))

        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(log)
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(self._cb))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._cb)

    def start(self, **params):
        f = self.fmu
        f.setupExperiment(startTime=0.0)
        self.set(**params)
        f.enterInitializationMode()
        f.exitInitializationMode()

    def set(self, **values):
        for name, value in values.items():
            if isinstance(value, str):
                self.fmu.setString([self.vr[name]], [value])
            elif isinstance(value, (int, np.integer)) and not isinstance(value, bool) and name in ("n_contacts", "window_spans",
                                                                                                  "n_modes_contact",
                                                                                                  "n_modes_messenger"):
                self.fmu.setInteger([self.vr[name]], [int(value)])
            else:
                self.fmu.setReal([self.vr[name]], [float(value)])

    def real(self, name):
        return self.fmu.getReal([self.vr[name]])[0]

    def integer(self, name):
        return self.fmu.getInteger([self.vr[name]])[0]

    def last_error(self) -> str:
        errs = [m for s, m in self.messages if s >= 3]
        return errs[-1] if errs else ""

    def close(self):
        try:
            self.fmu.terminate()
        except Exception:
            pass
        self.fmu.freeInstance()


def reference_run(p: ModalParameters, t_end: float, dt: float, speed: float, forces):
    """The numba model (ModalCatenary) on the fmpy output grid: rows of outputs at t = k dt."""
    m = ModalCatenary(p)
    m.set_speed(speed)
    m.set_forces(forces[: p.n_contacts])
    n_sub = m.steps_in(dt)
    rows = [_row(m)]
    for _ in range(int(round(t_end / dt))):
        m.advance_steps(n_sub)
        rows.append(_row(m))
    return np.array(rows), m


def _row(m):
    pad = [0.0] * (MAX_CONTACTS - m.n_contacts)
    return [m.x_train, *m.contact_z, *pad, *m.contact_vz, *pad, m.uplift_support, m.x_support, m.n_slack, m.n_shifts]


def rel_err(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


# --- the resource ----------------------------------------------------------------------------

def test_resource_round_trip_equals_the_assembly_entry_by_entry(unzipped):
    data = stepdata.read(unzipped / "resources" / nb.STEPDATA_FILE)
    ref = assemble(ModalParameters.preset("3s-75-115"))
    arrays = ref.arrays()
    # the shift projections travel in the kernel's layout, P^T (kernels.py, step 8)
    arrays["shift_ct"], arrays["shift_mt"] = arrays.pop("shift_c").T, arrays.pop("shift_m").T
    for name, value in arrays.items():
        assert data[name].shape == value.shape, name
        assert np.array_equal(data[name], value), f"{name} differs from the assembly"
    for name in ("nc", "nm", "n_spans"):
        assert int(data[name]) == getattr(ref, name)
    for name in ("span", "window_length", "s_shift", "k_arm", "c_arm", "k_sup", "c_sup", "mass_arm", "bay_curvature"):
        assert float(data[name]) == getattr(ref, name), name
    # the shift projection is there and is not trivial (a real shift, not the identity)
    assert data["shift_ct"].shape == (115, 115) and not np.allclose(data["shift_ct"], np.eye(115))


def test_resource_format_rules(tmp_path, unzipped):
    arrays = {"a": np.arange(6.0).reshape(2, 3), "n": np.int64(7), "s": "text", "x": np.float64(2.5)}
    back = stepdata.read(stepdata.write(tmp_path / "r.bin", arrays))
    assert np.array_equal(back["a"], arrays["a"]) and back["a"].dtype == np.float64
    assert back["n"].shape == () and int(back["n"]) == 7 and back["s"] == "text" and float(back["x"]) == 2.5
    raw = bytearray((tmp_path / "r.bin").read_bytes())
    raw[8] = 3  # the version whose String spellings were separated by line breaks
    (tmp_path / "v3.bin").write_bytes(bytes(raw))
    with pytest.raises(stepdata.StepDataError, match=f"format version 3, this reader knows only {stepdata.FORMAT_VERSION}"):
        stepdata.read(tmp_path / "v3.bin")
    with pytest.raises(stepdata.StepDataError, match="non-finite"):
        stepdata.write(tmp_path / "bad.bin", {"a": np.array([np.nan])})
    with pytest.raises(stepdata.StepDataError, match="at most"):
        stepdata.write(tmp_path / "many.bin", {f"a{i}": np.float64(i) for i in range(stepdata.MAX_ARRAYS + 1)})
    # the version is the C reader's from config.h (stepdata.py's, stepdata.h no number), and so is the size
    # of its index: the arrays of the build's own step data, however many a model has
    config = (Path(unzipped) / "sources" / "config.h").read_text()
    own = stepdata.read(next((Path(unzipped) / "resources").glob("*.bin")))
    assert f"#define CFG_SD_MAX_ARRAYS {len(own)}\n" in config
    assert f"#define CFG_SD_FORMAT_VERSION {stepdata.FORMAT_VERSION}u\n" in config
    header = (Path(stepdata.__file__).parent / "stepdata.h").read_text()
    assert "#define SD_FORMAT_VERSION CFG_SD_FORMAT_VERSION" in header and "CATHILSD" not in header


def test_instantiate_refuses_a_resource_of_another_version_or_build(unzipped, tmp_path):
    bad = tmp_path / "fmu"
    shutil.copytree(unzipped, bad)
    res = bad / "resources" / nb.STEPDATA_FILE
    raw = bytearray(res.read_bytes())
    for version in (3, 9):  # the version with line-break separated String spellings, and a later one
        raw[8] = version
        res.write_bytes(bytes(raw))
        with pytest.raises(Exception, match="instantiate"):
            Slave(bad)
    # a resource truncated by a broken copy is refused, not read past its end
    res.write_bytes(bytes(raw[:1000]))
    with pytest.raises(Exception, match="instantiate"):
        Slave(bad)


# --- the modelDescription contract -----------------------------------------------------------

def test_model_description_fixes_the_line_and_model_and_ships_its_sources(unzipped):
    # validation and the shared ports' causality, variability, unit and start: tests/test_fmu_contract.py
    md = read_model_description(str(unzipped), validate=True)
    assert md.coSimulation.needsExecutionTool is False
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == list(nb.C_SOURCES)
    ports = modal_catenary_ports()
    # the pythonfmu FMU's ports, then the start from equilibrium's contact[k].static_force, which the
    # native build lacks (it starts from rest; the master refuses start = "equilibrium" for it)
    static = [p.name for p in static_force_ports()]
    assert [p.name for p in ports] + static == [p.name for p in CatenaryModal.PORTS]
    assert [v.name for v in md.modelVariables] == [p.name for p in ports]
    fixed = []
    for vr, (v, p) in enumerate(zip(md.modelVariables, ports)):
        assert v.valueReference == vr and v.description.startswith(p.description), p.name
        if "fixed by this native build" in v.description:
            # what the build fixes is a constant (FMI 2.0 has no constant parameter)
            fixed.append(p.name)
            assert p.causality == "parameter" and (v.causality, v.variability) == ("local", "constant"), p.name
    assert len(fixed) == 16 and {"line", "preset", "contact_wire.tension", "n_modes_contact", "shift"} <= set(fixed)
    for runtime in ("n_contacts", "x_start", "step", "contact[1].offset"):
        assert runtime not in fixed
    # outputs: no direct feedthrough, and those set by initialisation are initial unknowns
    outputs = [p.name for p in ports if p.causality == "output"]
    assert [u.variable.name for u in md.outputs] == outputs
    assert all(u.dependencies == [] for u in md.outputs)
    calculated = [p.name for p in ports if p.causality == "output" and fmi_initial(p) == "calculated"]
    assert "x_train" in calculated and "contact[1].vz" in calculated and "x_support" in calculated
    assert [u.variable.name for u in md.initialUnknowns] == calculated
    # units carry their SI base units
    base = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert (base["N"].kg, base["N"].m, base["N"].s) == (1, 1, -2)
    assert (base["m/s"].m, base["m/s"].s) == (1, -1) and base["N.m2"].m == 3
    assert all(base[p.unit] is not None for p in ports if p.type == "Real" and p.unit)


# --- parity with the numba model -------------------------------------------------------------

def test_default_experiment_matches_the_numba_model_with_shifts_and_slack(fmu_path):
    md = read_model_description(str(fmu_path))
    stop = float(md.defaultExperiment.stopTime)
    dt = 2e-3
    r = fmpy.simulate_fmu(str(fmu_path), stop_time=stop, output_interval=dt)
    p = ModalParameters.preset("3s-75-115")
    ref, m = reference_run(p, stop, dt, 300 / 3.6, [120.0])
    n = len(ref)
    assert len(r) == n
    assert m.n_shifts >= 3, "the default experiment must include shifts forward"
    assert ref[:, -2].max() >= 1, "the default experiment must slacken droppers"
    for col, name in [(0, "x_train"), (1, "contact[1].z"), (1 + MAX_CONTACTS, "contact[1].vz"),
                      (1 + 2 * MAX_CONTACTS, "uplift_support"), (2 + 2 * MAX_CONTACTS, "x_support")]:
        assert rel_err(r[name], ref[:n, col]) <= 1e-9, name
    assert np.array_equal(r["n_slack"], ref[:, 3 + 2 * MAX_CONTACTS].astype(int))


@pytest.mark.parametrize("preset", [p for p in PRESETS if p != "3s-75-115"])
def test_every_table2_preset_matches_the_numba_model(preset):
    """The other Table 2 configurations (3 and 5 spans, shift under the mast and at mid-span) and
    rt-best (absorbing window ends), 200 N so that droppers slacken (paper Fig. 4), 2 s through
    several shifts."""
    fmu = native_fmu(preset=preset)
    dt = 2e-3
    r = fmpy.simulate_fmu(str(fmu), stop_time=2.0, output_interval=dt, start_values={"contact[1].force": 200.0})
    ref, m = reference_run(ModalParameters.preset(preset), 2.0, dt, 300 / 3.6, [200.0])
    assert m.n_shifts >= 2 and ref[:, -2].max() >= 1
    for col, name in [(1, "contact[1].z"), (1 + MAX_CONTACTS, "contact[1].vz"), (1 + 2 * MAX_CONTACTS, "uplift_support")]:
        assert rel_err(r[name], ref[:, col]) <= 1e-9, name
    assert np.array_equal(r["n_slack"], ref[:, 3 + 2 * MAX_CONTACTS].astype(int))


def test_absorbing_shift_scheme_matches_the_numba_model():
    """shift_scheme 'absorbing' (kernels.advance_absorbing: the classic step, then the end layers'
    dashpots): the native build carries the layers' rows and steps them in the same order."""
    fmu = native_fmu(overrides={"shift_scheme": "absorbing"})
    md = read_model_description(str(fmu))
    assert next(v.start for v in md.modelVariables if v.name == "shift_scheme") == "absorbing"
    dt = 2e-3
    r = fmpy.simulate_fmu(str(fmu), stop_time=3.0, output_interval=dt)
    p = ModalParameters.preset("3s-75-115", shift_scheme="absorbing")
    ref, m = reference_run(p, 3.0, dt, 300 / 3.6, [120.0])
    classic, _ = reference_run(ModalParameters.preset("3s-75-115"), 3.0, dt, 300 / 3.6, [120.0])
    assert m.n_shifts >= 3 and ref[:, -2].max() >= 1
    assert rel_err(ref[:, 1], classic[:, 1]) > 1e-3, "the layers must change the response (a real test of them)"
    for col, name in [(1, "contact[1].z"), (1 + MAX_CONTACTS, "contact[1].vz"), (1 + 2 * MAX_CONTACTS, "uplift_support")]:
        assert rel_err(r[name], ref[:, col]) <= 1e-9, name
    assert np.array_equal(r["n_slack"], ref[:, 3 + 2 * MAX_CONTACTS].astype(int))


def test_two_contacts_and_an_overridden_build_match_the_numba_model(tmp_path_factory):
    over = {"contact_wire.tension": 25000.0, "n_modes_contact": 60, "n_modes_messenger": 30, "window_spans": 5,
            "shift": "tms"}
    fmu = native_fmu(preset="5s-75-115", overrides=over)
    md = read_model_description(str(fmu))
    start = {v.name: v.start for v in md.modelVariables}
    assert start["n_modes_contact"] == "60" and start["contact_wire.tension"] == "25000.0" and start["shift"] == "tms"
    with zipfile.ZipFile(fmu) as z:
        d = tmp_path_factory.mktemp("ovr")
        z.extractall(d)
    s = Slave(d)
    s.start(n_contacts=2, x_start=30.0, step=2.5e-4, **{"contact[1].offset": 0.0, "contact[2].offset": -10.0,
                                                        "contact[1].force": 130.0, "contact[2].force": 90.0})
    p = ModalParameters.preset("5s-75-115", line=ModalParameters.preset("3s-75-115").line.with_overrides(
        **{"contact_wire.tension": 25000.0}), n_modes_contact=60, n_modes_messenger=30, n_spans=5, shift="tms",
        n_contacts=2, offsets=(0.0, -10.0), x_start=30.0, step=2.5e-4)
    ref, m = reference_run(p, 2.0, 1e-3, 300 / 3.6, [130.0, 90.0])
    got = []
    for k in range(len(ref)):
        got.append([s.real("x_train"), s.real("contact[1].z"), s.real("contact[2].z"), s.real("contact[2].vz"),
                    s.real("uplift_support")])
        if k < len(ref) - 1:
            s.fmu.doStep(k * 1e-3, 1e-3)
    got = np.array(got)
    s.close()
    assert m.n_shifts >= 2
    for j, col in enumerate([0, 1, 2, 2 + MAX_CONTACTS, 1 + 2 * MAX_CONTACTS]):
        assert rel_err(got[:, j], ref[:, col]) <= 1e-9, j


def test_default_experiment_matches_the_pythonfmu_fmu(fmu_path, fmu_cache):
    from fmus.build import ensure

    py = ensure(["catenary_modal"], fmu_cache)["catenary_modal"]
    dt = 2e-3
    a = fmpy.simulate_fmu(str(fmu_path), output_interval=dt)
    b = fmpy.simulate_fmu(str(py), output_interval=dt)
    assert a.dtype.names == b.dtype.names
    assert len(a) == len(b)
    for name in a.dtype.names:
        if name == "n_slack":
            assert np.array_equal(a[name], b[name])
        elif np.max(np.abs(b[name])) > 0:
            assert rel_err(a[name], b[name]) <= 1e-9, name
        else:
            assert np.all(a[name] == 0), name


def test_a_line_file_build_matches_the_pythonfmu_fmu_given_the_lines_toml_text(tmp_path, fmu_cache,
                                                                                monkeypatch):
    """`catenary-hil build --line FILE` for a line with its own stiffness and clamp masses per
    dropper (the conventional presag line under a name that is no preset): the native FMU fixes
    `line` at the line's TOML text, accepts exactly that text, and its run equals the pythonfmu
    FMU given the same text (1e-9) and the numba model, whose response the per-dropper values
    change."""
    from functools import partial

    from fmus.build import ensure
    from fmus.common.line import LINES_DIR, load
    from orchestrator.cli import main as cli

    text = (LINES_DIR / "conventional-12kn-50m-presag.toml").read_text(encoding="utf-8")
    assert 'name = "conventional-12kn-50m-presag"' in text
    line_file = tmp_path / "my-line.toml"
    line_file.write_text(text.replace('name = "conventional-12kn-50m-presag"', 'name = "my-line"'), encoding="utf-8")
    line = load(str(line_file))
    assert np.ptp(line.dropper_k()) > 0 and np.ptp(line.clamp_masses()[0]) > 0 and np.ptp(line.clamp_masses()[1]) > 0
    # the command line's whole path (fmus.build.main, build_all, the native builder), linux64 only
    monkeypatch.setattr(nb, "build", partial(nb.build, platforms=("linux64",)))
    out = tmp_path / "fmus"
    assert cli(["build", "--only", "catenary_modal_native", "--line", str(line_file), "--out", str(out)]) == 0
    built = list(out.rglob("catenary_modal_native.fmu"))
    assert len(built) == 1 and built[0].parent.parent.name == "variants"  # a line of its own: an options variant
    fmu = built[0]
    start = {v.name: v.start for v in read_model_description(str(fmu)).modelVariables}
    assert start["line"] == line.to_toml() and "\n" in start["line"]
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp_path / "unzipped")
    s = Slave(tmp_path / "unzipped")
    s.set(line=line.to_toml())  # the text the scenario sets (Scenario.line_parameter)
    assert not s.last_error()
    with pytest.raises(Exception):
        s.set(line=line.to_toml().splitlines()[0])  # one line of the text names another line
    assert "(line)" in s.last_error()
    s.close()

    py = ensure(["catenary_modal"], fmu_cache)["catenary_modal"]
    dt, stop, force = 2e-3, 2.0, 200.0
    a = fmpy.simulate_fmu(str(fmu), stop_time=stop, output_interval=dt, start_values={"contact[1].force": force})
    b = fmpy.simulate_fmu(str(py), stop_time=stop, output_interval=dt,
                          start_values={"line": line.to_toml(), "contact[1].force": force})
    assert a.dtype.names == b.dtype.names and len(a) == len(b)
    for name in a.dtype.names:
        if name == "n_slack":
            assert np.array_equal(a[name], b[name])
        elif np.max(np.abs(b[name])) > 0:
            assert rel_err(a[name], b[name]) <= 1e-9, name
        else:
            assert np.all(a[name] == 0), name
    p = ModalParameters.preset("3s-75-115", line=line)
    ref, m = reference_run(p, stop, dt, 300 / 3.6, [force])
    assert m.n_shifts >= 2 and ref[:, -2].max() >= 1
    assert rel_err(a["contact[1].z"], ref[:, 1]) <= 1e-9
    uniform, _ = reference_run(ModalParameters.preset("3s-75-115", line=line.with_overrides(
        dropper_stiffness=float(np.mean(line.dropper_k())), contact_clamp_mass=0.0, messenger_clamp_mass=0.0)),
        stop, dt, 300 / 3.6, [force])
    assert rel_err(uniform[:, 1], ref[:, 1]) > 1e-4, "the per-dropper values must change the response"


# --- FMU state -------------------------------------------------------------------------------

def _run(s: Slave, t0: float, n: int, dt: float, forces=None):
    out = []
    for k in range(n):
        if forces is not None:
            s.set(**{"contact[1].force": forces(t0 + k * dt)})
        s.fmu.doStep(t0 + k * dt, dt)
        out.append([s.real("contact[1].z"), s.real("contact[1].vz"), s.real("x_train"), s.real("uplift_support"),
                    s.integer("n_slack")])
    return np.array(out)


def test_state_restore_and_serialisation_repeat_a_run_bit_for_bit(unzipped):
    dt = 1e-3
    force = lambda t: 120.0 + 80.0 * np.sin(2 * np.pi * 3.0 * t)  # noqa: E731 - slackens droppers
    s = Slave(unzipped, "a")
    s.start()
    _run(s, 0.0, 500, dt, force)  # past the first shift
    state = s.fmu.getFMUstate()
    first = _run(s, 0.5, 1500, dt, force)
    s.fmu.setFMUstate(state)
    assert s.real("contact[1].z") != first[-1, 0]
    again = _run(s, 0.5, 1500, dt, force)
    assert np.array_equal(first, again)
    assert first[:, 4].max() >= 1, "the repeated run must slacken droppers"
    blob = s.fmu.serializeFMUstate(state)  # the state at t = 0.5 s
    # given an existing state, fmi2GetFMUstate overwrites it in place (a per-step rollback allocates once)
    kept = state.value
    s.fmu.fmi2GetFMUstate(s.fmu.component, ctypes.byref(state))  # now the state at t = 2.0 s
    assert state.value == kept
    later = _run(s, 2.0, 20, dt, force)
    s.fmu.setFMUstate(state)
    assert np.array_equal(_run(s, 2.0, 20, dt, force), later)
    s.fmu.freeFMUstate(state)
    s.close()
    # a fresh instance continues the serialised state with the same numbers
    t = Slave(unzipped, "b")
    t.start()
    st = t.fmu.deSerializeFMUstate(blob)
    t.fmu.setFMUstate(st)
    t.fmu.freeFMUstate(st)
    third = _run(t, 0.5, 1500, dt, force)
    t.close()
    assert np.array_equal(first, third)


def test_two_instances_do_not_disturb_each_other(unzipped):
    a, b = Slave(unzipped, "a"), Slave(unzipped, "b")
    a.start()
    b.start(**{"contact[1].force": 200.0})
    for k in range(300):
        a.fmu.doStep(k * 1e-3, 1e-3)
        b.fmu.doStep(k * 1e-3, 1e-3)
    za, zb = a.real("contact[1].z"), b.real("contact[1].z")
    a.close()
    b.close()
    c = Slave(unzipped, "c")
    c.start()
    for k in range(300):
        c.fmu.doStep(k * 1e-3, 1e-3)
    assert c.real("contact[1].z") == za and zb > za
    c.close()


# --- errors ----------------------------------------------------------------------------------

def test_error_paths_return_fmi2error_with_a_message_naming_the_value(unzipped):
    from fmpy.fmi1 import FMICallException

    s = Slave(unzipped)
    vr = s.vr
    # wrong state: a step before initialisation
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 1e-3)
    assert "fmi2DoStep is not allowed in instantiated" in s.last_error()
    # a fixed parameter set to another value; its own value is accepted
    s.set(**{"contact_wire.tension": 30000.0, "line": "c270", "preset": "3s-75-115"})
    with pytest.raises(FMICallException):
        s.set(**{"contact_wire.tension": 20000.0})
    assert f"value reference {vr['contact_wire.tension']} (contact_wire.tension) = 20000" in s.last_error()
    assert "fixed by the build" in s.last_error() and "--set contact_wire.tension=" in s.last_error()
    with pytest.raises(FMICallException):
        s.fmu.setInteger([vr["n_modes_contact"]], [60])
    assert "(n_modes_contact) = 60" in s.last_error()
    with pytest.raises(FMICallException):
        s.set(line="en50318")
    assert '(line) = "en50318"' in s.last_error()
    # NaN input, output not settable, unknown value reference
    with pytest.raises(FMICallException):
        s.set(**{"contact[1].force": float("nan")})
    assert f"value reference {vr['contact[1].force']} (contact[1].force) = nan" in s.last_error()
    with pytest.raises(FMICallException):
        s.set(**{"contact[1].z": 0.1})
    assert "is an output" in s.last_error()
    with pytest.raises(FMICallException):
        s.fmu.setReal([9999], [1.0])
    assert "value reference 9999 does not exist" in s.last_error()
    with pytest.raises(FMICallException):
        s.fmu.getReal([vr["x_train"]])
    assert "fmi2GetReal is not allowed in instantiated" in s.last_error()
    s.start()
    # bad communication step, wrong communication point
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 7e-4)
    assert "communicationStepSize = 0.0007" in s.last_error() and "integer multiple" in s.last_error()
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.5, 1e-3)
    assert "currentCommunicationPoint = 0.5" in s.last_error()
    # a parameter after initialisation
    with pytest.raises(FMICallException):
        s.set(x_start=10.0)
    assert "(x_start) is a fixed parameter" in s.last_error()
    # speed at the wave speed: refused with the bound Python computed
    c = ModalParameters.preset("3s-75-115").line.wave_speed()
    with pytest.raises(FMICallException):
        s.set(speed=c)
    assert "wave speed" in s.last_error() and f"(speed) = {c:.16g}" in s.last_error()
    s.fmu.doStep(0.0, 1e-3)  # the refused value changed nothing
    s.fmu.terminate()
    s.fmu.freeInstance()
    # a model error at the end of initialisation puts the instance in its error state
    s = Slave(unzipped)
    s.fmu.setupExperiment(startTime=0.0)
    s.set(n_contacts=2, **{"contact[2].offset": -200.0})
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException):
        s.fmu.exitInitializationMode()
    assert "contact offsets spread over 200 m" in s.last_error()
    with pytest.raises(FMICallException):
        s.fmu.doStep(0.0, 1e-3)
    assert "not allowed in error" in s.last_error()
    s.fmu.terminate()
    s.fmu.freeInstance()


def test_step_beyond_the_stability_bound_is_refused_with_the_bound(unzipped):
    from fmpy.fmi1 import FMICallException

    data = stepdata.read(unzipped / "resources" / nb.STEPDATA_FILE)
    h_max = float(data["h_max"])
    s = Slave(unzipped)
    s.fmu.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException):
        s.set(step=2 * h_max)
    assert "stability bound" in s.last_error() and f"{h_max:.6g}" in s.last_error()
    # a step so small that a communication step would ask for billions of internal steps
    with pytest.raises(FMICallException):
        s.set(step=1e-12)
    assert "(step) = 1e-12" in s.last_error() and "at least 1e-06 s" in s.last_error()
    s.fmu.freeInstance()
    # the bound is that of the Python model for the same parameters
    m = ModalCatenary(ModalParameters.preset("3s-75-115"))
    assert h_max == m.step_bound
    assert float(data["fmu:max"][s.vr["step"]]) == h_max


def test_build_refuses_unknown_or_bad_overrides(tmp_path):
    with pytest.raises(nb.NativeBuildError, match="not a parameter"):
        nb.parameters(overrides={"tension": 1.0})
    with pytest.raises(nb.NativeBuildError, match="n_spans"):
        nb.parameters(overrides={"window_spans": 7})
    # the no-shift study window is not a real-time configuration: not ported, said so
    with pytest.raises(nb.NativeBuildError, match="ports the real-time configurations only"):
        nb.build(tmp_path, overrides={"shift": "none", "window_spans": 10}, platforms=("linux64",))


def test_a_state_restores_only_into_the_same_build_and_reset_repeats_a_run(unzipped, tmp_path_factory):
    from fmpy.fmi1 import FMICallException

    s = Slave(unzipped, "a")
    s.start()
    first = _run(s, 0.0, 200, 1e-3)
    blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    # fmi2Reset: back to instantiated with the start values; the same run again, bit for bit
    s.fmu.reset()
    s.start()
    assert np.array_equal(_run(s, 0.0, 200, 1e-3), first)
    s.close()
    other = native_fmu(preset="5s-75-115",
                       overrides={"contact_wire.tension": 25000.0, "n_modes_contact": 60, "n_modes_messenger": 30,
                                  "window_spans": 5, "shift": "tms"})
    d = tmp_path_factory.mktemp("other")
    with zipfile.ZipFile(other) as z:
        z.extractall(d)
    t = Slave(d, "b")
    t.start()
    with pytest.raises(FMICallException):
        t.fmu.deSerializeFMUstate(blob)
    assert "saved by another model or a build with other step data" in t.last_error()
    with pytest.raises(FMICallException):
        t.fmu.deSerializeFMUstate(b"\0" * 256)
    assert "not an FMU state of a catenary-hil native FMU" in t.last_error()
    with pytest.raises(FMICallException):
        t.fmu.setDebugLogging(True, ["logEverything"])
    assert "category logEverything" in t.last_error()
    t.close()


def test_fixed_strings_accept_every_spelling_the_pythonfmu_fmu_accepts(tmp_path_factory):
    """ModalParameters.preset lower-cases and resolves aliases: a native build of 5s-75-115-tum
    takes 'preset' = '5s-75-115' or '5S-75-115-TUM' like the pythonfmu FMU, and no other preset."""
    from fmpy.fmi1 import FMICallException

    fmu = native_fmu(preset="5s-75-115", overrides={"n_modes_contact": 40,
                                                                               "n_modes_messenger": 20})
    d = tmp_path_factory.mktemp("alias")
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    s = Slave(d)
    assert next(v.start for v in s.md.modelVariables if v.name == "preset") == "5s-75-115-tum"
    s.set(preset="5s-75-115")
    s.set(preset="5S-75-115-TUM")
    with pytest.raises(FMICallException):
        s.set(preset="5s-75-115-tms")
    assert '(preset) = "5s-75-115-tms": fixed by the build' in s.last_error()
    with pytest.raises(FMICallException):
        s.set(line="C270")  # line presets are case-sensitive in fmus.common.line
    s.fmu.freeInstance()
