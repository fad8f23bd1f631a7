"""The pythonfmu FMUs against a hostile importer: saved states are parsed and checked, never
executed; bad strings and junk states cannot corrupt an instance; the work an instantiation or a
doStep may ask for is bounded and said before anything is allocated; absurd inputs are refused
naming value and rule; the model descriptions say what FMI engines need (calculated outputs,
no direct feedthrough, base units); kernels are loaded in initialisation; the guard layer needs
glibc 2.17 at most."""

from __future__ import annotations

import json
import math
import os
import pickle
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract
from fmpy.validation import validate_fmu

from fmus import build
from fmus.catenary_modal.fmu import CatenaryModal
from fmus.catenary_fe.fmu import CatenaryFE
from fmus.catenary_fe_window.fmu import CatenaryFEWindow
from fmus.pantograph_lumped.fmu import PantographLumped
from fmus.common import fmu_state
from fmus.common.compiler import zig_compiler
from fmus.common.fmi import REFUSED_STATE
from fmus.common.fmu_build import GUARD_TARGET, INNER_LIB, elf_version_needs
from fmus.common.ports import MAX_SUBSTEPS

sys.path.insert(0, str(Path(__file__).parent))
from fmu_instance import Instance, step_times_in_a_fresh_process  # noqa: E402

NAMES = ("pantograph_lumped", "catenary_modal", "catenary_fe")


@pytest.fixture(scope="module")
def fmus(fmu_cache):
    return build.ensure(list(NAMES), fmu_cache)


@pytest.fixture(scope="module")
def unzipped(fmus):
    return {n: extract(str(p)) for n, p in fmus.items()}


_LIVE: list[Instance] = []


@pytest.fixture
def instance(unzipped):
    def make(name, init=True, **params):
        inst = Instance(unzipped[name], name)
        _LIVE.append(inst)
        if init:
            inst.init(**params)
        return inst
    yield make
    while _LIVE:
        try:
            _LIVE.pop().close()
        except Exception:
            pass


def run(inst, n, dt=0.5e-3, out="strip[1].force"):
    got = []
    for _ in range(n):
        inst.step(dt)
        got.append(inst.get(out))
    return got


# ---- saved states: parsed and checked, never executed ---------------------------------------

class _RunsCode:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (os.mkdir, (self.path,))  # what an unpickler would run


def test_a_crafted_pickle_is_refused_and_does_not_run(instance, tmp_path):
    inst = instance("pantograph_lumped")
    marker = str(tmp_path / "code_ran")
    blob = pickle.dumps(_RunsCode(marker))
    pickle.loads(pickle.dumps(_RunsCode(str(tmp_path / "probe"))))  # the payload does run when unpickled...
    assert (tmp_path / "probe").exists()
    assert inst.status(inst.fmu.deSerializeFMUstate, blob) == 3  # ...but the FMU refuses it
    assert not Path(marker).exists()
    assert "do not start with the state marker" in inst.errors()
    assert len(run(inst, 3)) == 3  # the instance is still usable


def test_flipped_or_truncated_bytes_are_refused_and_a_round_trip_repeats_the_run(instance):
    inst = instance("pantograph_lumped")
    inst.setv("strip[1].z_wire", 0.01)
    run(inst, 10)
    saved_t = inst.t
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    ref = run(inst, 40)
    head, n = 52, len(blob)
    for pos, words in ((0, "state marker"), (8, "format version"), (head + 3, "belongs to model"), (n // 2, "checksum"),
                       (n - 1, "checksum")):
        bad = bytearray(blob)
        bad[pos] ^= 0x10
        inst.log.clear()
        assert inst.status(inst.fmu.deSerializeFMUstate, bytes(bad)) == 3, pos
        assert words in inst.errors(), (pos, inst.errors())
    assert inst.status(inst.fmu.deSerializeFMUstate, blob[:-7]) == 3 and "header says" in inst.errors()
    state = inst.fmu.deSerializeFMUstate(blob)
    inst.fmu.setFMUstate(state)
    inst.fmu.freeFMUstate(state)
    inst.t = saved_t
    assert run(inst, 40) == ref  # bit for bit


def test_a_state_of_another_model_is_refused(instance):
    pan = instance("pantograph_lumped")
    blob = pan.fmu.serializeFMUstate(pan.fmu.getFMUstate())
    cat = instance("catenary_modal")
    assert cat.status(cat.fmu.deSerializeFMUstate, blob) == 3
    assert "belongs to model 'pantograph_lumped', not 'catenary_modal'" in cat.errors()


def _recode(blob, ports, change):
    ident, build_id = fmu_state.identity(blob)
    snap = fmu_state.decode(blob, ports, ident, build_id)
    change(snap)
    return fmu_state.encode(snap, ports, ident, build_id)  # a valid checksum: only the checks stand between


@pytest.mark.parametrize("change, words", [
    (lambda s: s.model.update(q=np.zeros(5)), "a state of another model size"),
    (lambda s: s.model["v"].__setitem__(0, math.nan), "non-finite"),
    (lambda s: s.model["xs"].__setitem__(0, 1e300), "window"),
    (lambda s: s.model.pop("counters"), "model entries"),
    (lambda s: s.values.__setitem__(0, 1e160), "speed = 1e+160"),
])
def test_a_crafted_state_with_a_valid_checksum_is_refused_at_restore(instance, change, words):
    inst = instance("catenary_modal")
    run(inst, 4, out="contact[1].z")
    blob = _recode(inst.fmu.serializeFMUstate(inst.fmu.getFMUstate()), CatenaryModal.PORTS, change)
    state = inst.fmu.deSerializeFMUstate(blob)
    assert inst.status(inst.fmu.setFMUstate, state) == 3
    assert words in inst.errors()
    inst.fmu.freeFMUstate(state)
    assert len(run(inst, 2, out="contact[1].z")) == 2


def test_a_state_of_other_parameters_is_refused_naming_the_parameter(instance):
    a = instance("catenary_modal")
    blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
    b = instance("catenary_modal", n_modes_contact=40)
    state = b.fmu.deSerializeFMUstate(blob)
    assert b.status(b.fmu.setFMUstate, state) == 3
    assert "n_modes_contact = 115" in b.errors() and "same parameters" in b.errors()
    b.fmu.freeFMUstate(state)


def test_fe_state_with_dropper_segments_outside_the_law_is_refused(instance):
    inst = instance("catenary_fe", n_spans=6)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    blob = _recode(blob, CatenaryFE.PORTS, lambda s: s.model["seg"].__setitem__(0, 1000))
    state = inst.fmu.deSerializeFMUstate(blob)
    assert inst.status(inst.fmu.setFMUstate, state) == 3 and "dropper segments" in inst.errors()
    inst.fmu.freeFMUstate(state)


@pytest.fixture(scope="module")
def window_unzipped(fmu_cache):
    fmu = build.ensure(["catenary_fe_window"], fmu_cache)["catenary_fe_window"]
    return extract(str(fmu))


@pytest.mark.parametrize("change, words", [
    (lambda s: s.model["seg"].__setitem__(0, 1000), "dropper segments"),
    (lambda s: s.model.update(s0=99), "s0 = 99 is outside 0..3"),
    (lambda s: s.model.update(s0=3), "outside its window [171, 570] m"),  # the train is 2 spans in, s0 = 0
    (lambda s: s.model.update(shifts=-1), "shifts = -1"),
    (lambda s: s.model.update(unconverged_steps=-2), "unconverged_steps = -2"),
    (lambda s: s.model.update(shifts=2**62), "has shifted 0 times"),
    (lambda s: s.model["v"].__setitem__(0, 1e300), "v (every 4th from 0"),
    (lambda s: s.model.update(time=-1e300), "model time -1e+300 s differs"),
])
def test_fe_window_crafted_state_is_refused_and_the_instance_runs_on(window_unzipped, change, words):
    inst = Instance(window_unzipped, "catenary_fe_window")
    _LIVE.append(inst)
    inst.init(n_spans=10, element_length=1.0)  # a window of 7 spans: first spans 0..3
    run(inst, 4, out="contact[1].z")
    blob = _recode(inst.fmu.serializeFMUstate(inst.fmu.getFMUstate()), CatenaryFEWindow.PORTS, change)
    state = inst.fmu.deSerializeFMUstate(blob)
    assert inst.status(inst.fmu.setFMUstate, state) == 3
    assert words in inst.errors()
    inst.fmu.freeFMUstate(state)
    assert len(run(inst, 2, out="contact[1].z")) == 2
    _LIVE.remove(inst)
    inst.close()


# ---- restored states must be reachable: bounds, clocks, outputs ------------------------------

def _port(ports, name):
    return [p.name for p in ports].index(name)


def _set_output(ports, name, value):
    return lambda s: s.values.__setitem__(_port(ports, name), value)


def _set_time(value):
    return lambda s: setattr(s, "time", value)


def _set_start(value):
    return lambda s: setattr(s, "start_time", value)


def _item(entry, index, value):
    return lambda s: s.model[entry].__setitem__(index, value)


PAN = PantographLumped.PORTS
MODAL = CatenaryModal.PORTS
FE = CatenaryFE.PORTS
UNREACHABLE = {  # (model, change, words): each accepted before, though no run could reach it
    "pantograph x = 1e300": ("pantograph_lumped", _item("x", 0, 1e300), "x[0] = 1e+300 is outside -50..50"),
    "pantograph v": ("pantograph_lumped", _item("v", 1, -1e5), "v[1] = -100000.0 is outside -500..500"),
    "pantograph output force": ("pantograph_lumped", _set_output(PAN, "strip[1].force", 1e300), "differ from its model"),
    "pantograph output z_head": ("pantograph_lumped", _set_output(PAN, "z_head", 1e300), "output z_head = 1e+300"),
    "pantograph events 2^62": ("pantograph_lumped", _item("events", 0, 2**62), "at most one loss of contact per"),
    "pantograph t_off": ("pantograph_lumped", _item("t_off", 0, 1e9), "time out of contact is at most"),
    "pantograph time +1e300": ("pantograph_lumped", _set_time(1e300), "outside its run's range"),
    "pantograph time -1e300": ("pantograph_lumped", _set_time(-1e300), "outside its run's range"),
    "pantograph start -1e300": ("pantograph_lumped", _set_start(-1e300), "start time -1e+300 s is outside"),
    "pantograph model clock": ("pantograph_lumped", lambda s: s.model.update(time=s.model["time"] + 1.0),
                               "differs from its FMU time"),
    "pantograph force off contact": ("pantograph_lumped", lambda s: (s.model["contact"].__setitem__(0, 0),
                                                 s.model["force"].__setitem__(0, 100.0)),
                                     "out of contact carries none"),
    "modal q = 1e300": ("catenary_modal", _item("q", 0, 1e300), "q[0] = 1e+300 is outside -50..50"),
    "modal v": ("catenary_modal", _item("v", 3, 1e4), "v[3] = 10000.0 is outside -500..500"),
    "modal output z": ("catenary_modal", _set_output(MODAL, "contact[1].z", 1e300), "output contact[1].z = 1e+300"),
    "modal output x_train": ("catenary_modal", _set_output(MODAL, "x_train", 1e300), "differs from"),
    "modal shifts 2^62": ("catenary_modal", _item("counters", 1, 2**62), "after counters[1] = 4611686018427387904"),
    "modal slack 2^62": ("catenary_modal", _item("counters", 0, 2**62), "counters[0] (slack droppers)"),
    "modal time": ("catenary_modal", _set_time(1e300), "outside its run's range"),
    "modal travel": ("catenary_modal", lambda s: s.model["xs"].__setitem__(0, s.model["xs"][0] + 5.0),
                     "moves forward only, at most 200 m/s"),
    "modal speed": ("catenary_modal", lambda s: s.model.update(speed=1e300), "speed = 1e+300 is outside"),
    "FE u = 1e300": ("catenary_fe", _item("u", 8, 1e300), "u (every 4th from 0"),
    "FE unconverged 2^62": ("catenary_fe", lambda s: s.model.update(unconverged_steps=2**62), "at most one per internal"),
    "FE output vz": ("catenary_fe", _set_output(FE, "contact[1].vz", -1e300), "output contact[1].vz = -1e+300"),
    "FE forces": ("catenary_fe", _item("forces", 0, 1e300), "forces[0] = 1e+300"),
}


@pytest.mark.parametrize("case", UNREACHABLE)
def test_an_unreachable_state_is_refused_naming_entry_value_and_rule(instance, case):
    name, change, words = UNREACHABLE[case]
    ports = {"pantograph_lumped": PAN, "catenary_modal": MODAL, "catenary_fe": FE}[name]
    inst = instance(name, **({"n_spans": 6} if name == "catenary_fe" else {}))
    if name == "pantograph_lumped":
        inst.setv("strip[1].z_wire", 0.01)
    run(inst, 4, out="x_train" if name != "pantograph_lumped" else "strip[1].force")
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    state = inst.fmu.deSerializeFMUstate(_recode(blob, ports, change))
    assert inst.status(inst.fmu.setFMUstate, state) == 3
    assert words in inst.errors(), inst.errors()
    inst.fmu.freeFMUstate(state)
    good = inst.fmu.deSerializeFMUstate(blob)  # the state as saved is one the run reached
    inst.log.clear()
    assert inst.status(inst.fmu.setFMUstate, good) == 0, inst.errors()
    inst.fmu.freeFMUstate(good)


@pytest.mark.parametrize("preset", ["3mass-hs", "3mass-hw"])
def test_a_pantograph_state_reached_under_the_harshest_inputs_is_accepted(instance, preset):
    """The range is one the harshest port-legal run stays inside: a pantograph (lumped, or hardware-like with
    rolling strips) hit by wires jumping anywhere in their ports' ranges (+-5 m, +-50 m/s) every step for 2 s,
    at the top speed, steps on and its state restores."""
    inst = instance("pantograph_lumped", preset=preset)
    rng = np.random.default_rng(7)
    inst.setv("speed", 200.0)
    for _ in range(4000):
        inst.setv("strip[1].z_wire", float(rng.uniform(-5, 5)))
        inst.setv("strip[1].vz_wire", float(rng.uniform(-50, 50)))
        inst.step(0.5e-3)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    state = inst.fmu.deSerializeFMUstate(blob)
    inst.log.clear()
    assert inst.status(inst.fmu.setFMUstate, state) == 0, inst.errors()
    snap = fmu_state.decode(blob, PAN, *fmu_state.identity(blob))
    x, v = ("x", "v") if "x" in snap.model else ("xf", "vf")
    assert np.abs(snap.model[x]).max() < fmu_state.MAX_STATE_HEIGHT and np.abs(snap.model[v]).max() < \
        fmu_state.MAX_STATE_VELOCITY


def test_a_step_that_leaves_the_models_range_fails_and_every_state_reached_restores(instance):
    """The range a restored state is checked against is the one a step may not leave: four 5 kN contacts at one
    point of a slack modal catenary (both tensions 3 kN) push its contact wire past 50 m within 0.6 s; that step
    fails naming the value and the rule, and the last state before it restores into a fresh instance (and fails
    the same step the same way)."""
    params = {"contact_wire.tension": 3000.0, "messenger.tension": 3000.0, "n_contacts": 4, "speed": 0.0,
              **{f"contact[{k}].force": 5000.0 for k in range(1, 5)}}
    inst = instance("catenary_modal", **params)
    last, code = None, 0
    for _ in range(60):
        last = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())  # the state before the step
        code = inst.status(inst.step, 0.05)
        if code:
            break
    assert code == 3 and last is not None, inst.errors()
    assert "the step takes the model out of its range" in inst.errors() and "is outside -50..50" in inst.errors()
    fresh = instance("catenary_modal", **params)
    t = fmu_state.decode(last, MODAL, *fmu_state.identity(last)).time
    fresh.log.clear()
    state = fresh.fmu.deSerializeFMUstate(last)
    assert fresh.status(fresh.fmu.setFMUstate, state) == 0, fresh.errors()
    fresh.fmu.freeFMUstate(state)
    fresh.t = t
    assert fresh.status(fresh.step, 0.05) == 3  # and from it the same step fails the same way
    assert "the step takes the model out of its range" in fresh.errors()


def test_a_state_beyond_the_instances_stop_time_is_refused(instance):
    inst = instance("pantograph_lumped", init=False)
    inst.fmu.setupExperiment(startTime=0.0, stopTime=0.01)
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    run(inst, 4)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    late = _recode(blob, PAN, lambda s: (setattr(s, "time", 0.5), s.model.update(time=0.5)))
    state = inst.fmu.deSerializeFMUstate(late)
    assert inst.status(inst.fmu.setFMUstate, state) == 3
    assert "beyond this instance's stop time 0.01 s" in inst.errors()
    inst.fmu.freeFMUstate(state)


def test_bad_strings_and_junk_states_leave_the_process_sound(fmus):
    """Each call twice (pythonfmu's C wrapper corrupts an instance on the second such failure), then a normal
    run, free and exit, in a fresh process: no crash, and every refusal says why."""
    script = textwrap.dedent(f"""
        import ctypes, sys, json
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from fmpy import extract
        from fmpy.fmi1 import FMICallException
        from fmu_instance import Instance
        inst = Instance(extract({str(fmus["pantograph_lumped"])!r}))
        f = inst.fmu
        vr = (ctypes.c_uint * 1)(inst.vr["preset"].valueReference)
        codes = []
        def call(fn, *args):
            try:
                return fn(f.component, *args)
            except FMICallException as e:
                return e.status
        for _ in range(2):
            codes.append(call(f.fmi2SetString, vr, 1, (ctypes.c_char_p * 1)(b"\\xff\\xfe")))
            codes.append(call(f.fmi2SetString, vr, 1, (ctypes.c_char_p * 1)(None)))
            st = ctypes.c_void_p()
            codes.append(call(f.fmi2DeSerializeFMUstate, b"junk" * 16, 64, ctypes.byref(st)))
            codes.append(call(f.fmi2DeSerializeFMUstate, {REFUSED_STATE!r} + b"x" * 60, 81, ctypes.byref(st)))
        inst.init()
        for _ in range(20):
            inst.step(0.5e-3)
        force = inst.get("strip[1].force")
        inst.close()
        print(json.dumps([codes, force, inst.errors()]))
        """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    codes, force, errors = json.loads(res.stdout.strip().splitlines()[-1])
    assert codes == [3] * 8 and force > 0
    assert "not UTF-8 text (byte 0xff at offset 0)" in errors and "is NULL" in errors
    assert "do not start with the state marker" in errors


def test_instantiate_with_null_arguments_is_refused(instance):
    import ctypes

    inst = instance("pantograph_lumped", init=False)
    guid, res = inst.md.guid.encode(), b"file:///nonexistent"
    for args in ((None, guid, res), (b"x", None, res), (b"x", guid, None)):
        inst.log.clear()
        assert not inst.fmu.fmi2Instantiate(args[0], 1, args[1], args[2], ctypes.byref(inst._cb), 0, 0)
        assert "fmi2Instantiate failed" in inst.errors() and "is NULL" in inst.errors()


# ---- bounded work and absurd inputs ----------------------------------------------------------

@pytest.mark.parametrize("name, param, value, words", [
    ("pantograph_lumped", "step", 1e-12, ("step = 1e-12", "1e-06")),
    ("catenary_modal", "step", 1e-12, ("step = 1e-12", "1e-06")),
    ("catenary_modal", "x_start", 1e300, ("x_start = 1e+300", "1e+06")),
    ("catenary_modal", "contact[1].force", 1e7, ("contact[1].force = 10000000.0 N", "-5000..5000 N")),
    ("catenary_fe", "speed", -1.0, ("speed = -1.0 m/s", "0..200 m/s")),
    ("pantograph_lumped", "speed", 1e160, ("speed = 1e+160 m/s", "0..200 m/s")),
    ("pantograph_lumped", "strip[1].z_wire", 1e3, ("strip[1].z_wire = 1000.0 m", "-5..5 m")),
])
def test_absurd_values_are_refused_when_set_naming_value_and_range(instance, name, param, value, words):
    inst = instance(name, init=False)
    assert inst.status(inst.setv, param, value) == 3
    assert all(w in inst.errors() for w in words), inst.errors()


def test_a_tiny_step_is_refused_at_initialisation_too():
    from fmus.common.fmi import FmuError, check_step

    with pytest.raises(FmuError, match=r"step = 1e-12 s is below the smallest internal step 1e-06 s.*5e\+08"):
        check_step(1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_nan_times_and_huge_steps_are_refused_and_the_instance_stays_usable(instance, name):
    inst = instance(name, init=False)
    for t0 in (math.nan, math.inf):
        inst.log.clear()
        assert inst.status(inst.fmu.setupExperiment, startTime=t0) == 3 and "startTime" in inst.errors()
    inst.init(**({"n_spans": 6} if name == "catenary_fe" else {}))
    inst.log.clear()
    assert inst.status(inst.fmu.doStep, math.nan, 0.5e-3) == 3 and "currentCommunicationPoint = nan" in inst.errors()
    inst.log.clear()
    assert inst.status(inst.fmu.doStep, 0.0, 1e300) == 3
    assert f"at most {MAX_SUBSTEPS} per call" in inst.errors()
    assert inst.status(inst.fmu.doStep, 0.0, 0.5e-3) == 0  # not latched into error


@pytest.mark.parametrize("param, value", [("n_spans", 2147483647), ("n_spans", 2000), ("element_length", 1e-3)])
def test_fe_size_is_bounded_before_assembly(instance, param, value):
    import time

    inst = instance("catenary_fe", init=False)
    t = time.perf_counter()
    assert inst.status(inst.init, **{param: value}) == 3
    assert time.perf_counter() - t < 5.0  # said before allocating, not after minutes
    errors = inst.errors()  # the line's own bound (n_spans) or the mesh's (dofs), whichever is met first
    assert f"{param} = " in errors and ("at most 200,000" in errors or "at most 1000" in errors)


def test_fe_dof_count_of_an_absurd_element_length_reads_as_a_number():
    from fmus.catenary_fe.parameters import FEParameterError, FEParameters, check_size
    from fmus.common.line import preset

    line = preset("c270")
    # 4 dofs per node, line.length / h nodes: 4 x 1140 m / 1e-300 m = 4.56e+303
    with pytest.raises(FEParameterError) as e:
        check_size(line, FEParameters(element_length=1e-300))
    assert "about 4.6e+303 dofs" in str(e.value) and len(str(e.value)) < 250, str(e.value)
    with pytest.raises(FEParameterError, match=r"more than 1.8e\+308 dofs"):  # line.length / h overflows
        check_size(line, FEParameters(element_length=1e-320))
    with pytest.raises(FEParameterError, match=r"about 456,808 dofs"):  # below a billion: every digit
        check_size(line, FEParameters(element_length=0.01))


@pytest.mark.parametrize("params", [{"element_length": 1e-5}, {"element_length": 1e-300}, {"n_spans": 1000}])
def test_fe_window_size_is_bounded_before_assembly(window_unzipped, params):
    """The window solves the static design on the whole section's mesh: the full FE's dof limit holds."""
    import time

    inst = Instance(window_unzipped, "catenary_fe_window")
    _LIVE.append(inst)
    t = time.perf_counter()
    assert inst.status(inst.init, **params) == 3
    assert time.perf_counter() - t < 5.0  # said before allocating (1e-5 m ran 46 s to 1.9 GB before the bound)
    errors = inst.errors()
    name = next(iter(params))
    assert f"{name} = " in errors and "at most 200,000" in errors and "dofs" in errors, errors
    _LIVE.remove(inst)
    inst.close()


def test_fe_window_model_checks_the_size_before_meshing():
    from fmus.catenary_fe.parameters import FEParameterError, FEParameters
    from fmus.catenary_fe_window.model import FEWindowCatenary

    with pytest.raises(FEParameterError, match="element_length = 1e-05 m .* about 456,000,804 dofs"):
        FEWindowCatenary("c270", FEParameters(element_length=1e-5))


# ---- what FMI engines read ------------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_model_structure_units_and_initial_values(fmus, unzipped, name):
    assert validate_fmu(str(fmus[name])) == []
    root = ET.parse(Path(unzipped[name]) / "modelDescription.xml").getroot()
    svs = root.find("ModelVariables").findall("ScalarVariable")
    by_index = {i + 1: sv for i, sv in enumerate(svs)}
    outputs = [i for i, sv in by_index.items() if sv.get("causality") == "output"]
    structure = root.find("ModelStructure")
    unknowns = structure.find("Outputs").findall("Unknown")
    assert [int(u.get("index")) for u in unknowns] == outputs
    assert all(u.get("dependencies") == "" for u in unknowns)  # no direct feedthrough
    calculated = [i for i in outputs if by_index[i].get("initial") == "calculated"]
    assert [int(u.get("index")) for u in structure.find("InitialUnknowns").findall("Unknown")] == calculated
    assert calculated == outputs  # every output is set by initialisation from the parameters
    for i in calculated:
        assert all(child.get("start") is None for child in by_index[i]), by_index[i].get("name")
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.find("UnitDefinitions")}
    assert units["m/s"] == {"m": "1", "s": "-1"}
    if "N" in units:
        assert units["N"] == {"kg": "1", "m": "1", "s": "-2"}
    speed = next(sv for sv in svs if sv.get("name") == "speed").find("Real")
    assert float(speed.get("min")) == 0.0 and float(speed.get("max")) == 200.0


# ---- initialisation does the slow work -------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_first_step_is_not_slower_than_the_others(fmus, name):
    """In a fresh process (kernels not yet loaded): the first doStep within 20 times the median of
    the next 100, or under 50 ms (kernels loaded in the first doStep would cost 0.4-1.5 s)."""
    times = step_times_in_a_fresh_process(fmus[name], {"n_spans": 6} if name == "catenary_fe" else {})
    first, median = times[0], float(np.median(times[1:]))
    assert first < 20 * median or first < 0.05, (first, median)


# ---- old Linux --------------------------------------------------------------------------------

def _glibc(versions):
    return max((tuple(int(x) for x in v.split("_")[1].split(".")) for v in versions if v.startswith("GLIBC_")),
               default=(0,))


@pytest.mark.skipif(zig_compiler(GUARD_TARGET) is None, reason="the guard is built for glibc 2.17 with zig (the ziglang package)")
@pytest.mark.parametrize("name", NAMES)
def test_guard_needs_glibc_2_17_at_most(fmus, tmp_path, name):
    assert GUARD_TARGET.endswith("2.17")
    with zipfile.ZipFile(fmus[name]) as z:
        guard = tmp_path / "guard.so"
        guard.write_bytes(z.read(f"binaries/linux64/{name}.so"))
    needs = elf_version_needs(guard)
    assert _glibc(needs["libc.so.6"]) <= (2, 17), needs
    assert set(needs) <= {"libc.so.6", "libdl.so.2"}  # no C++ runtime


@pytest.mark.xfail(strict=True, reason="pythonfmu 0.7.0 ships a prebuilt binary that needs GLIBC_2.32 and "
                   "GLIBCXX_3.4.30 (GCC 12's libstdc++) and its wheel has no C++ sources; its GitHub sources built "
                   "with zig c++ for glibc 2.17 need only GLIBC_2.16 but crash at process exit (C++ statics)")
def test_pythonfmu_binary_needs_glibc_2_17_at_most(fmus, tmp_path):
    with zipfile.ZipFile(fmus["pantograph_lumped"]) as z:
        inner = tmp_path / INNER_LIB
        inner.write_bytes(z.read(f"binaries/linux64/{INNER_LIB}"))
    needs = elf_version_needs(inner)
    assert _glibc(needs["libc.so.6"]) <= (2, 17) and "libstdc++.so.6" not in needs, needs
