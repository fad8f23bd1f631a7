"""The native FMUs keep the promises of their port table (fmus/common/ports.py) in C.

- One doStep asks for at most ports.MAX_SUBSTEPS internal steps (the model description says so):
  config.h carries the same number, a step of one internal step more is refused at once, with the
  limit in the message (it was 1e9 in C: doStep(0, 500) ran 44 s).
- fmi2SetReal refuses inputs beyond the port's min/max (|contact[k].force| <= MAX_CONTACT_FORCE;
  1e300 was accepted and gave contact.z = 8e292); the bounds are in the model description too.
- A restored FMU state must be one the model could have reached. The states here are forged with
  this file's own encoder of the state block (StateHead in fmu_core.c, the field order of the
  FMU's config.h) and a valid FNV-1a checksum, so only the physical checks can refuse them:
  x_train, outputs, modal coordinates, FE displacements and rates, times, counters and forces
  far beyond any run. Each is refused with fmi2Error and a message naming the value; the
  untouched state is accepted (the control).
"""

from __future__ import annotations

import re
import struct
import time
from pathlib import Path

import pytest
from fmpy import extract
from fmpy.fmi1 import FMICallException

from fmus import build
from fmus.common import ports

from fmu_instance import Instance

NATIVE = [n for n in ("catenary_modal_native", "catenary_fe_window_native") if build.REGISTRY[n].missing() is None]
HEAD = struct.Struct("<8sQIIQQQQdd")  # StateHead up to the variables (fmu_core.c)


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory, fmu_cache):
    return {n: extract(str(p), str(tmp_path_factory.mktemp(n))) for n, p in build.ensure(NATIVE, fmu_cache).items()}


def _instance(folder, **params) -> Instance:
    inst = Instance(folder)
    inst.init(**params)
    return inst


def _error(inst: Instance, call, *args) -> str:
    """The log message of a call that must be refused with fmi2Error."""
    n = len(inst.log)
    with pytest.raises(FMICallException) as e:
        call(*args)
    assert e.value.status == 3
    return " | ".join(m for s, m in inst.log[n:] if s >= 3)


@pytest.mark.parametrize("name", NATIVE)
def test_one_dostep_asks_for_at_most_max_substeps(unzipped, name):
    config = (Path(unzipped[name]) / "sources" / "config.h").read_text()
    assert re.search(r"#define CFG_MAX_SUBSTEPS (\d+)", config).group(1) == str(ports.MAX_SUBSTEPS)
    inst = _instance(unzipped[name])
    step = inst.get("step")
    t = time.perf_counter()
    msg = _error(inst, inst.fmu.doStep, 0.0, (ports.MAX_SUBSTEPS + 1) * step)
    assert time.perf_counter() - t < 1.0  # refused before any stepping (1e5 steps take seconds)
    assert f"1..{ports.MAX_SUBSTEPS}" in msg, msg
    msg = _error(inst, inst.fmu.doStep, 0.0, 500.0)
    assert "communicationStepSize = 500" in msg
    inst.step(10 * step)  # the instance still steps
    inst.close()


@pytest.mark.parametrize("name", NATIVE)
def test_set_real_refuses_a_contact_force_beyond_the_port_table(unzipped, name):
    inst = _instance(unzipped[name])
    vr = inst.vr["contact[1].force"]
    real = vr.min, vr.max  # the model description states the port table's bounds
    assert tuple(float(x) for x in real) == (-ports.MAX_CONTACT_FORCE, ports.MAX_CONTACT_FORCE)
    for bad in (1e300, -1e300, ports.MAX_CONTACT_FORCE * (1 + 1e-12), -ports.MAX_CONTACT_FORCE - 1):
        msg = _error(inst, inst.setv, "contact[1].force", bad)
        assert "contact[1].force" in msg and "5000" in msg, msg
    inst.setv("contact[1].force", ports.MAX_CONTACT_FORCE)  # the bound itself is a valid force
    step = inst.get("step")
    inst.setv("contact[1].force", 150.0)
    inst.step(step)
    assert abs(inst.get("contact[1].z")) < 1.0
    inst.close()


# --- forged states ---------------------------------------------------------------------------

def _fnv1a(data: bytes) -> int:
    h = 1469598103934665603  # SD_FNV_BASIS of stepdata.h
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


class StateBlock:
    """A serialised native FMU state, its fields by name (config.h's field order), re-sealed on bytes()."""

    def __init__(self, blob: bytes, config_h: str):
        self.b = bytearray(blob)
        structs = dict(re.findall(r"typedef struct \{\n(.*?)\n\} (Cfg\w+);", config_h, re.S)[i][::-1]
                       for i in range(3))
        self.offsets: dict[str, int] = {}
        pos = HEAD.size
        for struct_name, size in (("CfgReal", 8), ("CfgInteger", 4), ("CfgBoolean", 4)):
            for ctype, ident, length in re.findall(r"(double|int32_t) (\w+)(?:\[(\d+)\])?;", structs[struct_name]):
                for k in range(int(length or 1)):
                    self.offsets[f"{ident}[{k}]" if length else ident] = pos
                    pos += size
        self.model = (pos + 7) // 8 * 8  # the model's doubles follow FmuValues

    def head(self) -> list:
        return list(HEAD.unpack_from(self.b, 0))

    def set_head(self, index: int, value) -> None:
        fields = self.head()
        fields[index] = value
        HEAD.pack_into(self.b, 0, *fields)

    def set(self, name: str, value) -> None:
        fmt = "<i" if isinstance(value, int) else "<d"
        struct.pack_into(fmt, self.b, self.offsets[name], value)

    def set_model(self, index: int, value: float) -> None:
        struct.pack_into("<d", self.b, self.model + 8 * index, value)

    def modal_n(self) -> int:
        """n of the modal model's doubles (x_window, n_shifts, q (n), v (n))."""
        return ((len(self.b) - self.model) // 8 - 2) // 2

    def model_value(self, index: int) -> float:
        return struct.unpack_from("<d", self.b, self.model + 8 * index)[0]

    def sealed(self) -> bytes:
        struct.pack_into("<Q", self.b, 8, _fnv1a(bytes(self.b[16:])))
        return bytes(self.b)


def _saved_state(unzipped, name):
    inst = _instance(unzipped[name], **{"contact[1].offset": 0.0})
    step = inst.get("step")
    inst.setv("contact[1].force", 150.0)
    for _ in range(40):
        inst.step(step)
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    config = (Path(unzipped[name]) / "sources" / "config.h").read_text()
    return inst, blob, config


def _restore(inst: Instance, data: bytes) -> tuple[int, str]:
    n = len(inst.log)
    try:
        state = inst.fmu.deSerializeFMUstate(data)
    except FMICallException as e:
        return e.status, " | ".join(m for s, m in inst.log[n:] if s >= 3)
    inst.fmu.setFMUstate(state)
    inst.fmu.freeFMUstate(state)
    return 0, ""


# (what is forged, how, a word the refusal must name); `s` is a StateBlock
COMMON_FORGERIES = [
    ("x_train", lambda s: s.set("x_train", 1e300), "x_train"),
    ("contact z", lambda s: s.set("contact_z[0]", 1e300), "contact[1].z"),
    ("contact vz", lambda s: s.set("contact_vz[0]", -1e3), "contact[1].vz"),
    ("uplift", lambda s: s.set("uplift_support", 7.0), "uplift_support"),
    ("time", lambda s: s.set_head(8, 1e300), "time"),
    ("time before start", lambda s: s.set_head(8, -1.0), "time"),
    ("start time", lambda s: (s.set_head(9, -1e300)), "start time"),
    ("n_slack", lambda s: s.set("n_slack", 2**30), "n_slack"),
]
MODAL_FORGERIES = [  # model doubles: x_window, n_shifts, q (n), v (n)
    ("window", lambda s: s.set_model(0, 1e300), "x_window"),
    ("shift count", lambda s: s.set_model(1, float(2**62)), "shift count"),
    ("q", lambda s: s.set_model(2, 1e300), "q[0]"),
    ("v", lambda s: s.set_model(2 + s.modal_n(), -1e5), "v[0]"),
]
FEWIN_FORGERIES = [  # model doubles: s0, shifts, unconverged, time, x_train, speed, n, offsets[4], forces[4], u, v, acc
    ("shift count", lambda s: s.set_model(1, float(2**62)), "shift count"),
    ("unconverged", lambda s: s.set_model(2, float(2**62)), "unconverged"),
    ("model time", lambda s: s.set_model(3, 1e300), "model time"),
    ("force", lambda s: s.set_model(11, 1e300), "force"),
    ("u", lambda s: s.set_model(15, 1e300), "displacement u[0]"),
]


@pytest.mark.parametrize("name", NATIVE)
def test_a_restored_state_must_be_one_the_model_could_reach(unzipped, name):
    inst, blob, config = _saved_state(unzipped, name)
    assert _restore(inst, StateBlock(blob, config).sealed()) == (0, "")  # the control: the state as saved
    forgeries = COMMON_FORGERIES + (MODAL_FORGERIES if name == "catenary_modal_native" else FEWIN_FORGERIES)
    if name == "catenary_fe_window_native":
        from fmus.common.native import stepdata

        fe_n = int(stepdata.read(next((Path(unzipped[name]) / "resources").glob("*.bin")))["n"])
        forgeries = forgeries + [("v", lambda s: s.set_model(15 + fe_n, 1e300), "velocity v[0]"),
                                 ("acc", lambda s: s.set_model(15 + 2 * fe_n, 1e300), "acceleration acc[0]")]
    for what, forge, word in forgeries:
        s = StateBlock(blob, config)
        forge(s)
        status, msg = _restore(inst, s.sealed())
        assert status == 3, f"{name}: a state with {what} forged was accepted"
        assert word in msg, f"{name}: {what}: {msg}"
    inst.step(inst.get("step"))  # a refused state changes nothing: the instance steps on
    inst.close()


PANTOGRAPH = "pantograph_lumped_native"


def test_a_restored_pantograph_state_must_be_one_the_pantograph_could_reach(tmp_path_factory, fmu_cache):
    """The native pantograph's model doubles (n_strips, x[3], v[3], strip z, vz, tilt, tilt rate,
    lateral wire, pneumatic force and reference, head start height, strip forces, contact flags,
    losses, time out of contact, forces on wire 2): a forged body or strip position, velocity, force
    or time out of contact beyond any run is refused, naming it; the state as saved is accepted."""
    if build.REGISTRY[PANTOGRAPH].missing() is not None:
        pytest.skip("no native pantograph here")
    fmu = build.ensure([PANTOGRAPH], fmu_cache)[PANTOGRAPH]
    folder = extract(str(fmu), str(tmp_path_factory.mktemp("unzip")))
    inst = _instance(folder)
    for _ in range(40):
        inst.setv("strip[1].z_wire", 0.0)
        inst.setv("strip[1].vz_wire", 0.0)
        inst.step(inst.get("step"))
    assert inst.get("strip[1].force") > 0  # a loaded pantograph
    state = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    config = (Path(folder) / "sources" / "config.h").read_text()
    n_strips = int(re.search(r"#define CFG_LEN_strip_force (\d+)", config).group(1))
    bodies = 3
    forces = 1 + 2 * bodies + 5 * n_strips + 3
    forgeries = [("body position", 1, 1e300, "body position 1"), ("body velocity", 1 + bodies, -1e4, "body velocity 1"),
                 ("strip position", 1 + 2 * bodies, 60.0, "strip position 1"),
                 ("strip velocity", 1 + 2 * bodies + n_strips, 1e3, "strip velocity 1"),
                 ("pneumatic force", 1 + 2 * bodies + 5 * n_strips, 1e300, "pneumatic force"),
                 ("strip force", forces, -1e300, "strip force"),
                 ("time out of contact", forces + 3 * n_strips, 1e300, "out of contact"),
                 ("force on wire 2", forces + 4 * n_strips, -1e300, "force on wire 2")]
    assert _restore(inst, StateBlock(blob, config).sealed()) == (0, "")  # the control
    for what, index, value, word in forgeries:
        s = StateBlock(blob, config)
        s.set_model(index, value)
        status, msg = _restore(inst, s.sealed())
        assert status == 3, f"a pantograph state with its {what} forged was accepted"
        assert word in msg, f"{what}: {msg}"
    inst.step(inst.get("step"))  # a refused state changes nothing: the instance steps on
    inst.close()
