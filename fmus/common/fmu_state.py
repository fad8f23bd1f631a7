"""Serialised FMU state of the pythonfmu FMUs: a versioned binary format, parsed and checked.

A serialised state is data an importer may have read from a file, so it is parsed, never
executed (no pickle). Layout (little-endian throughout)::

    header   magic b"CATHILST" | format version u16 | header size u16 | payload size u64
             | SHA-256 of the payload (32 bytes) | model identifier (u16 length + UTF-8)
             | build identity (u16 length + UTF-8) | port-table digest (32 bytes)
    payload  call-sequence state u8 | time f64 (NaN: none) | start time f64
             | port count u32 | per port in value-reference order: Real f64, Integer i64,
               Boolean u8, String u32 length + UTF-8 | importer-set flags, one u8 per port
             | model entry count u32 | per entry: name (u16 length + UTF-8) | kind u8
               (0 float64, 1 int64, 2 bool scalar; 3 array) | for an array: dtype code u8,
               ndim u8, shape u64 x ndim, raw little-endian data | for a scalar: 8 bytes

`encode(...)` writes one; `decode(data, model_identifier, build, ports_digest)` returns a
`Snapshot` or raises `StateError` naming what is wrong (magic, version, sizes, checksum, model,
build, port table, or a malformed entry). A wrong checksum catches damaged bytes; a state crafted
with a correct checksum still passes through the same parser and the caller's checks of every
value against its port and of every array against the model's own (name, dtype, shape).

A state that parses must also be one the model could have reached: `check_times` (the run's time
range), and the bounds the models' state checks use (`within`, `check_clock`, `check_travel`,
the catenary ports and inputs), each with the reason beside it.
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass

import numpy as np

from .ports import (MAX_CONTACT_FORCE, MAX_CONTACTS, MAX_SPEED, MAX_WIRE_HEIGHT, MAX_WIRE_VELOCITY,
                    contact)

MAGIC = b"CATHILST"
VERSION = 1
_HEAD = struct.Struct("<8sHHQ32s")
# array dtypes a model state may hold (code -> numpy dtype, little-endian)
_DTYPES = {0: np.dtype("<f8"), 1: np.dtype("<i8"), 2: np.dtype("|b1"), 3: np.dtype("<i4"), 4: np.dtype("|i1"),
           5: np.dtype("<f4"), 6: np.dtype("|u1")}
_CODES = {dt: code for code, dt in _DTYPES.items()}
_MAX_NDIM = 4
FSM_CODES = ("instantiated", "initialization mode", "step mode", "terminated")


class StateError(ValueError):
    """A serialised FMU state that is refused; the message says what is wrong."""


@dataclass
class Snapshot:
    """A parsed FMU state: port values in value-reference order, the importer-set flags, the
    call-sequence state, times and the model's arrays/scalars (None before initialisation)."""

    fsm: str
    time: float | None
    start_time: float
    values: list
    set_flags: list
    model: dict | None


def ports_digest(ports) -> bytes:
    """SHA-256 of the port table's names, types and causalities (what a state's values mean)."""
    h = hashlib.sha256()
    for p in ports:
        h.update(f"{p.name}\0{p.type}\0{p.causality}\0".encode())
    return h.digest()


def _text(s: str) -> bytes:
    b = s.encode("utf-8")
    if len(b) > 0xFFFF:
        raise StateError(f"text of {len(b)} bytes is too long for a state field")
    return struct.pack("<H", len(b)) + b


def encode(snapshot: Snapshot, ports, model_identifier: str, build: str) -> bytes:
    """The serialised bytes of `snapshot` (see the module docstring)."""
    out = [struct.pack("<Bdd", FSM_CODES.index(snapshot.fsm),
                       math.nan if snapshot.time is None else snapshot.time, snapshot.start_time),
           struct.pack("<I", len(ports))]
    for p, v in zip(ports, snapshot.values):
        if p.type == "Real":
            out.append(struct.pack("<d", v))
        elif p.type == "Integer":
            out.append(struct.pack("<q", v))
        elif p.type == "Boolean":
            out.append(struct.pack("<B", 1 if v else 0))
        else:
            b = v.encode("utf-8")
            out.append(struct.pack("<I", len(b)) + b)
    out.append(bytes(1 if f else 0 for f in snapshot.set_flags))
    model = snapshot.model
    if model is None:
        out.append(struct.pack("<I", 0xFFFFFFFF))
    else:
        out.append(struct.pack("<I", len(model)))
        for name, value in model.items():
            out.append(_text(name))
            if isinstance(value, np.ndarray):
                dt = value.dtype.newbyteorder("<") if value.dtype.byteorder not in "|<=" else value.dtype
                dt = np.dtype(dt.str.replace("=", "<"))
                code = _CODES.get(dt)
                if code is None or value.ndim > _MAX_NDIM:
                    raise StateError(f"model state entry {name!r}: dtype {value.dtype} / {value.ndim} dimensions "
                                     f"cannot be serialised")
                arr = np.ascontiguousarray(value, dtype=dt)
                out.append(struct.pack("<BBB", 3, code, arr.ndim) + struct.pack(f"<{arr.ndim}Q", *arr.shape))
                out.append(arr.tobytes())
            elif isinstance(value, (bool, np.bool_)):
                out.append(struct.pack("<Bq", 2, 1 if value else 0))
            elif isinstance(value, (int, np.integer)):
                out.append(struct.pack("<Bq", 1, int(value)))
            elif isinstance(value, (float, np.floating)):
                out.append(struct.pack("<Bd", 0, float(value)))
            else:
                raise StateError(f"model state entry {name!r} of type {type(value).__name__} cannot be serialised")
    payload = b"".join(out)
    tail = _text(model_identifier) + _text(build) + ports_digest(ports)
    head = _HEAD.pack(MAGIC, VERSION, _HEAD.size + len(tail), len(payload), hashlib.sha256(payload).digest())
    return head + tail + payload


class _Reader:
    def __init__(self, data: bytes, start: int, end: int):
        self.data, self.pos, self.end = data, start, end

    def take(self, n: int, what: str) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise StateError(f"the state ends inside {what} (needs {n} bytes at offset {self.pos}, "
                             f"{self.end - self.pos} left)")
        b = self.data[self.pos:self.pos + n]
        self.pos += n
        return b

    def unpack(self, fmt: str, what: str):
        s = struct.Struct("<" + fmt)
        return s.unpack(self.take(s.size, what))

    def text(self, what: str) -> str:
        (n,) = self.unpack("H", what)
        try:
            return self.take(n, what).decode("utf-8")
        except UnicodeDecodeError:
            raise StateError(f"{what} is not UTF-8 text") from None


def identity(data: bytes) -> tuple[str, str]:
    """(model identifier, build identity) written in a state's header (StateError if there is none)."""
    data = bytes(data)
    if len(data) < _HEAD.size or data[:8] != MAGIC:
        raise StateError("the bytes do not start with an FMU state header")
    _, _, head_size, _, _ = _HEAD.unpack_from(data)
    r = _Reader(data, _HEAD.size, min(head_size, len(data)))
    return r.text("the model identifier"), r.text("the build identity")


def decode(data: bytes, ports, model_identifier: str, build: str) -> Snapshot:
    """Parse and check serialised bytes; a `Snapshot`, or StateError naming what is wrong."""
    data = bytes(data)
    if len(data) < _HEAD.size:
        raise StateError(f"{len(data)} bytes are too few for an FMU state (header alone {_HEAD.size} bytes)")
    magic, version, head_size, payload_size, digest = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise StateError(f"the bytes do not start with the state marker {MAGIC!r} (found {magic!r}): not an FMU "
                         f"state of a catenary-hil FMU")
    if version != VERSION:
        raise StateError(f"state format version {version}; this FMU reads version {VERSION}")
    if head_size + payload_size != len(data):
        raise StateError(f"the header says {head_size} + {payload_size} bytes, the state has {len(data)}")
    if hashlib.sha256(data[head_size:]).digest() != digest:
        raise StateError("the payload's SHA-256 checksum does not match: the state is damaged")
    r = _Reader(data, _HEAD.size, head_size)
    ident, build_of_state = r.text("the model identifier"), r.text("the build identity")
    if ident != model_identifier:
        raise StateError(f"the state belongs to model {ident!r}, not {model_identifier!r}")
    if build_of_state != build:
        raise StateError(f"the state comes from build {build_of_state!r} of {ident}; this FMU is build {build!r}")
    if r.take(32, "the port-table digest") != ports_digest(ports):
        raise StateError("the state's port table differs from this FMU's")
    r = _Reader(data, head_size, len(data))
    fsm_code, t, t0 = r.unpack("Bdd", "the call-sequence state")
    if fsm_code >= len(FSM_CODES):
        raise StateError(f"call-sequence state code {fsm_code} is not one of 0..{len(FSM_CODES) - 1}")
    (n,) = r.unpack("I", "the port count")
    if n != len(ports):
        raise StateError(f"the state holds {n} port values, this FMU has {len(ports)} ports")
    values = _port_values(r, ports)
    flags = list(r.take(len(ports), "the importer-set flags"))
    if any(f > 1 for f in flags):
        raise StateError("an importer-set flag is not 0 or 1")
    model = _model_entries(r)
    if r.pos != r.end:
        raise StateError(f"{r.end - r.pos} bytes left over after the last entry")
    return Snapshot(FSM_CODES[fsm_code], None if math.isnan(t) else t, t0, values, [bool(f) for f in flags], model)


def _port_values(r: _Reader, ports) -> list:
    """The port values of a state, in port order, each read as its port's type."""
    values = []
    for p in ports:
        what = f"the value of {p.name}"
        if p.type == "Real":
            values.append(r.unpack("d", what)[0])
        elif p.type == "Integer":
            values.append(r.unpack("q", what)[0])
        elif p.type == "Boolean":
            (b,) = r.unpack("B", what)
            if b > 1:
                raise StateError(f"{p.name}: Boolean byte {b} is not 0 or 1")
            values.append(bool(b))
        else:
            (m,) = r.unpack("I", what)
            try:
                values.append(r.take(m, what).decode("utf-8"))
            except UnicodeDecodeError:
                raise StateError(f"{p.name}: the string is not UTF-8") from None
    return values


def _model_entries(r: _Reader) -> dict | None:
    """The model part of a state: {name: float, int, bool or array}, or None when the state has none.
    An array's size is checked against the bytes left before anything is allocated."""
    (count,) = r.unpack("I", "the model entry count")
    model = None
    if count != 0xFFFFFFFF:
        model = {}
        for _ in range(count):
            name = r.text("a model entry name")
            if name in model:
                raise StateError(f"model entry {name!r} appears twice")
            (kind,) = r.unpack("B", f"the kind of model entry {name!r}")
            if kind == 0:
                model[name] = r.unpack("d", name)[0]
            elif kind == 1:
                model[name] = r.unpack("q", name)[0]
            elif kind == 2:
                model[name] = bool(r.unpack("q", name)[0])
            elif kind == 3:
                code, ndim = r.unpack("BB", f"the dtype of {name!r}")
                if code not in _DTYPES or ndim > _MAX_NDIM:
                    raise StateError(f"model entry {name!r}: dtype code {code} / {ndim} dimensions not allowed")
                shape = r.unpack(f"{ndim}Q", f"the shape of {name!r}")
                dt = _DTYPES[code]
                size = dt.itemsize
                for s in shape:
                    size *= s
                    if size > r.end - r.pos:  # checked before any allocation
                        raise StateError(f"model entry {name!r}: shape {shape} needs more bytes than the state has")
                model[name] = np.frombuffer(r.take(size, name), dtype=dt).reshape(shape).copy()
            else:
                raise StateError(f"model entry {name!r}: kind {kind} is not 0..3")
    return model


# ---- reachability: a restored state must be one the model could have reached -------------------

# The longest simulated time a state may hold: at 1e6 s (11.6 days) a double still resolves 1e-10 s,
# a ten-thousandth of the smallest internal step (ports.MIN_STEP); no run of these models lasts hours.
MAX_TIME = 1.0e6  # s


@dataclass(frozen=True)
class Restoring:
    """What a model's state check sees of the state being restored besides its model part: the port
    values (already checked against their ports) and the time it holds since its start time (s)."""

    values: dict
    elapsed: float


def check_times(time: float | None, start_time: float, stop_time: float | None) -> None:
    """StateError unless the state's times lie in the run's range: |start time| <= MAX_TIME and, after
    initialisation, start time <= time <= stop time (the instance's, when it has one), at most MAX_TIME
    after the start."""
    if not (math.isfinite(start_time) and abs(start_time) <= MAX_TIME):
        raise StateError(f"the state's start time {start_time!r} s is outside -{MAX_TIME:g}..{MAX_TIME:g} s "
                         f"(fmu_state.MAX_TIME: beyond it a double cannot resolve the smallest internal step)")
    if time is None:
        return
    tol = 1e-9 * max(1.0, abs(start_time))  # the communication points' tolerance (fmi.PortSlave.do_step)
    if not (math.isfinite(time) and start_time - tol <= time <= start_time + MAX_TIME):
        raise StateError(f"the state's time {time!r} s is outside its run's range {start_time:g}..{start_time:g} + "
                         f"{MAX_TIME:g} s (a run starts at its start time and goes forward)")
    if stop_time is not None and time > stop_time + 1e-9 * max(1.0, abs(stop_time)):
        raise StateError(f"the state's time {time!r} s is beyond this instance's stop time {stop_time!r} s")


def within(name: str, value, lo: float, hi: float, why: str, prefix: str = "the state's ") -> None:
    """StateError naming model state entry `name`, its worst value, the range and why, unless every
    value of `value` (a scalar or an array) lies in lo..hi. `prefix` says whose value it is."""
    a = np.asarray(value, dtype=float)
    if a.size == 0:
        return
    bad = (a < lo) | (a > hi)
    if bad.any():
        worst = float(a.ravel()[np.flatnonzero(bad.ravel())[0]])
        where = f"[{int(np.flatnonzero(bad.ravel())[0])}]" if a.ndim else ""
        raise StateError(f"{prefix}{name}{where} = {worst!r} is outside {lo:g}..{hi:g}: {why}")


def check_clock(model_time: float, elapsed: float, step: float) -> int:
    """The internal steps a model's clock `model_time` has counted; StateError unless it agrees with
    the FMU's time since the start within half a step (both count the same whole steps)."""
    if not (abs(model_time - elapsed) <= 0.5 * step and model_time >= -0.5 * step):
        raise StateError(f"the state's model time {model_time!r} s differs from its FMU time since the start "
                         f"{elapsed!r} s by more than half a step ({step:g} s): the two clocks count the same steps")
    return max(int(round(model_time / step)), 0)


# The models' range: ten times the port table's bounds of what an importer may feed them (wire
# heights 5 m, wire velocities 50 m/s). Beyond it every model here has left its linear range long
# before (a wire 5 m off its height has torn its droppers), so a step that takes a model beyond it
# fails (`AFTER_STEP`) and a restored state beyond it is refused: every state a model reaches
# restores. Measured: a pantograph under wires jumping anywhere in +-5 m, +-50 m/s every step for
# 10 s stays within 15 m and 150 m/s; four 5 kN contacts at one point of the modal catenary, in
# phase at its resonance, pump it to about 50 m after 20 s (that run stops there).
STATE_MARGIN = 10.0
MAX_STATE_HEIGHT = STATE_MARGIN * MAX_WIRE_HEIGHT  # m, any displacement of a wire or a pantograph body
MAX_STATE_VELOCITY = STATE_MARGIN * MAX_WIRE_VELOCITY  # m/s, any velocity of them


def check_travel(x_train: float, x_start: float, model_elapsed: float) -> None:
    """The train starts at x_start and moves forward at 0..MAX_SPEED (the speed port's range)."""
    hi = x_start + MAX_SPEED * model_elapsed
    tol = 1e-9 * max(1.0, abs(hi)) + 1e-9
    if not x_start - tol <= x_train <= hi + tol:
        raise StateError(f"the state's train position x_train = {x_train!r} m is outside {x_start:g}..{hi:g} m: "
                         f"from x_start = {x_start:g} m the train moves forward only, at most {MAX_SPEED:g} m/s "
                         f"for the state's {model_elapsed:g} s")


AFTER_STEP = "the step takes the model out of its range (fmu_state.STATE_MARGIN): "
# the catenary outputs check_catenary_ports bounds, with their limits (a step's quick check)
CATENARY_OUTPUT_LIMITS = tuple([(contact(k, "z"), MAX_STATE_HEIGHT) for k in range(1, MAX_CONTACTS + 1)]
                               + [(contact(k, "vz"), MAX_STATE_VELOCITY + MAX_SPEED) for k in range(1, MAX_CONTACTS + 1)]
                               + [("uplift_support", MAX_STATE_HEIGHT)])


def check_catenary_ports(values: dict, *, x_train: float, offsets, span: float, n_droppers: int,
                         prefix: str = "the state's ") -> None:
    """The catenary ports of a restored state (fmus/common/ports.py catenary_ports): outputs that the
    model state gives (x_train, contact x), heights and velocities within their reachable bounds, the
    nearest support within a span of contact point 1, n_slack within the droppers there are."""
    def same(name, want):
        got = values[name]
        if abs(got - want) > 1e-9 * max(1.0, abs(want)):
            raise StateError(f"{prefix}output {name} = {got!r} differs from {want!r}, what its model state "
                             "gives (outputs are a function of the state)")

    same("x_train", x_train)
    for k, off in enumerate(offsets, 1):
        same(contact(k, "x"), x_train + float(off))
    for k in range(1, MAX_CONTACTS + 1):
        within(f"output {contact(k, 'z')}", values[contact(k, "z")], -MAX_STATE_HEIGHT, MAX_STATE_HEIGHT,
               "no wire height a catenary reaches (fmu_state.MAX_STATE_HEIGHT)", prefix)
        # dz/dt plus speed times a slope of at most 1
        vz = MAX_STATE_VELOCITY + MAX_SPEED
        within(f"output {contact(k, 'vz')}", values[contact(k, "vz")], -vz, vz,
               "dz/dt within MAX_STATE_VELOCITY plus the largest speed times a slope of 1", prefix)
    within("output uplift_support", values["uplift_support"], -MAX_STATE_HEIGHT, MAX_STATE_HEIGHT,
           "no wire height a catenary reaches (fmu_state.MAX_STATE_HEIGHT)", prefix)
    x1 = x_train + float(offsets[0])
    within("output x_support", values["x_support"], x1 - span, x1 + span,
           "the support nearest to contact point 1 lies within a span of it", prefix)
    within("output n_slack", values["n_slack"], 0, n_droppers, f"at most the {n_droppers} droppers there are", prefix)


def check_catenary_inputs(speed: float, forces, wave_speed: float) -> None:
    """The inputs a catenary's state holds: a speed in the port's range and below the contact wire's
    wave speed (the models refuse it), forces within the port's range."""
    within("speed", speed, 0.0, min(MAX_SPEED, wave_speed),
           f"the speed port's range, below the contact wire's wave speed {wave_speed:.1f} m/s")
    within("forces", forces, -MAX_CONTACT_FORCE, MAX_CONTACT_FORCE, "the contact force port's range")
