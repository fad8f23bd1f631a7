"""A saved FMU state of the native FMU is data from a file: parsed and checked, never trusted.

The generic layer (fmus/common/native/fmi2_layer.c) refuses, with fmi2Error and a log message, a
state whose integrity (checksum), format, model identity or size is wrong, and one that is
intact but crafted: its checksum recomputed over values no run can produce (n_contacts out of
1..4, a step of 1e-12 s that would hang fmi2DoStep, a step other than the instance's, a NaN
coordinate, a contact point outside the window). Randomly flipped bytes are always refused. An
instance that refused a state stays usable. Other bad arguments of the same layer: a set value
outside the range Python wrote into the step data, a NaN communication point.
"""

from __future__ import annotations

import re
import struct
import zipfile

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from test_native_fmu import Slave, native_fmu  # noqa: E402  (one build per session)

HEAD = 72  # bytes of the state header before the variables (fmi2_layer.c: StateHead up to FmuValues)
CTYPES = {"double": ("d", 8), "int32_t": ("i", 4)}


@pytest.fixture(scope="module")
def unzipped(tmp_path_factory):
    d = tmp_path_factory.mktemp("native-state")
    with zipfile.ZipFile(native_fmu()) as z:
        z.extractall(d)
    return d


def layout(config_h: str) -> dict[str, tuple[int, str]]:
    """{C field: (byte offset in the state, struct format)} of the variables, from config.h."""
    out, offset = {}, HEAD
    for struct_name in ("CfgReal", "CfgInteger", "CfgBoolean"):
        body = re.search(r"typedef struct \{\n([^}]*)\} " + struct_name + ";", config_h).group(1)
        for ctype, name, length in re.findall(r"^\s+(double|int32_t) (\w+)(?:\[(\d+)\])?;", body, re.M):
            fmt, size = CTYPES[ctype]
            offset = (offset + size - 1) // size * size
            out[name] = (offset, fmt)
            offset += size * int(length or 1)
    return out


def fnv1a(data: bytes) -> int:
    h = 1469598103934665603
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def reseal(blob: bytearray) -> bytes:
    """The state with its checksum recomputed: what a careful forger would do."""
    struct.pack_into("<Q", blob, 8, fnv1a(bytes(blob[16:])))
    return bytes(blob)


@pytest.fixture()
def saved(unzipped):
    """(slave after 300 steps, its serialised state, field layout)."""
    s = Slave(unzipped, "forger")
    s.start()
    for k in range(300):
        s.fmu.doStep(k * 1e-3, 1e-3)
    blob = s.fmu.serializeFMUstate(s.fmu.getFMUstate())
    yield s, bytes(blob), layout((unzipped / "sources" / "config.h").read_text())
    s.close()


def crafted(blob: bytes, fields: dict, name: str, value, index: int = 0) -> bytes:
    offset, fmt = fields[name]
    b = bytearray(blob)
    struct.pack_into("<" + fmt, b, offset + index * struct.calcsize(fmt), value)
    return reseal(b)


def test_an_intact_state_round_trips_and_the_layout_reader_is_right(saved):
    s, blob, fields = saved
    assert reseal(bytearray(blob)) == blob  # the checksum is the FNV-1a of the bytes after it
    off, fmt = fields["n_contacts"]
    assert struct.unpack_from("<" + fmt, blob, off)[0] == 1
    off, fmt = fields["step"]
    assert struct.unpack_from("<" + fmt, blob, off)[0] == 0.5e-3
    off, fmt = fields["x_train"]
    assert struct.unpack_from("<" + fmt, blob, off)[0] == s.real("x_train")
    st = s.fmu.deSerializeFMUstate(blob)
    s.fmu.setFMUstate(st)
    s.fmu.freeFMUstate(st)


@pytest.mark.parametrize("name,value,message", [
    ("n_contacts", 1000, "n_contacts = 1000: the parameter must be in [1, 4]"),
    ("n_contacts", 0, "n_contacts = 0: the parameter must be in [1, 4]"),
    ("n_contacts", -5, "n_contacts = -5: the parameter must be in [1, 4]"),
    ("step", 1e-12, "step = 1e-12: the parameter must be in [1e-06,"),
    ("step", 2.5e-4, "internal step 0.00025 s differs from this instance's 0.0005 s"),
    ("speed", float("nan"), "speed = nan is not finite"),
    ("x_train", 1e6, "outside the window"),
])
def test_a_crafted_state_is_refused_with_a_message_and_the_instance_stays_usable(saved, name, value, message):
    s, blob, fields = saved
    z = s.real("contact[1].z")
    with pytest.raises(FMICallException):
        s.fmu.deSerializeFMUstate(crafted(blob, fields, name, value))
    assert message in s.last_error(), s.last_error()
    assert s.real("contact[1].z") == z
    s.fmu.doStep(0.3, 1e-3)  # the refused state changed nothing


def test_a_nan_modal_coordinate_in_a_state_is_refused(saved):
    s, blob, fields = saved
    b = bytearray(blob)
    struct.pack_into("<d", b, len(b) - 8, float("nan"))  # the last modal velocity
    with pytest.raises(FMICallException):
        s.fmu.deSerializeFMUstate(reseal(b))
    assert "model value" in s.last_error() and "not finite" in s.last_error()


def test_randomly_flipped_bytes_are_always_refused(saved):
    s, blob, _ = saved
    rng = np.random.default_rng(20261215)
    for _ in range(300):
        b = bytearray(blob)
        for pos in rng.choice(len(b), size=int(rng.integers(1, 4)), replace=False):
            b[pos] ^= int(rng.integers(1, 256))
        with pytest.raises(FMICallException):
            s.fmu.deSerializeFMUstate(bytes(b))
        assert s.last_error().startswith("fmi2DeSerializeFMUstate: ")
    # cut or padded data, another format version, a state of nothing
    for bad in (blob[:-8], blob + b"\0" * 8, blob[:40]):
        with pytest.raises(FMICallException):
            s.fmu.deSerializeFMUstate(bad)
    b = bytearray(blob)
    struct.pack_into("<I", b, 16, 1)
    with pytest.raises(FMICallException):
        s.fmu.deSerializeFMUstate(reseal(b))
    assert "format version 1" in s.last_error()


def test_set_values_outside_the_builder_ranges_are_refused(unzipped):
    s = Slave(unzipped)
    s.fmu.setupExperiment(startTime=0.0)
    for name, value, message in [("n_contacts", 1000, "(n_contacts) = 1000: the parameter must be in [1, 4]"),
                                 ("n_contacts", 0, "(n_contacts) = 0"), ("x_start", 1e300, "(x_start) = 1e+300"),
                                 ("speed", -1.0, "(speed) = -1: the input must be in [0,")]:
        with pytest.raises(FMICallException):
            if name == "n_contacts":
                s.fmu.setInteger([s.vr[name]], [value])
            else:
                s.set(**{name: value})
        assert message in s.last_error(), s.last_error()
    s.start()
    assert s.integer("n_contacts") == 1 and s.real("x_start") == -1.0
    # a NaN communication point cannot pass the time check
    with pytest.raises(FMICallException):
        s.fmu.doStep(float("nan"), 1e-3)
    assert "currentCommunicationPoint = nan" in s.last_error()
    s.fmu.doStep(0.0, 1e-3)
    s.close()
