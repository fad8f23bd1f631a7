"""The versioned binary step data of a native FMU: what Python computed, carried into the C model.

The builder (codegen.py) writes them at build time, either as `resources/<model>.bin`, read once
by the C reader (stepdata.c) at fmi2Instantiate, or, in an embedded build, as a constant array
compiled into the sources and indexed in place. Layout, all little-endian:

    offset 0   8 bytes   magic b"CATHILSD"
           8   uint32    format version (FORMAT_VERSION)
          12   uint32    number of arrays n
          16   uint64    total file size in bytes (a truncated file is refused)
          24   n entries of ENTRY_SIZE bytes:
                 48 bytes  name, UTF-8, NUL-padded (at most 47 bytes)
                  1 byte   dtype: b'f' float64, b'i' int64, b'u' uint8 (text)
                  1 byte   ndim (0..4)
                  6 bytes  zero padding
                 4 x int64 shape (unused dimensions 1)
                 uint64    byte offset of the data from the start of the file (multiple of 8)
                 uint64    byte count of the data
          then the data blocks, each 8-byte aligned, C (row-major) order. Arrays of equal dtype and
          bytes share one block (entries may point at the same offset): a route's section windows
          carry the same matrices once.

Version 4 (current): besides the model's arrays, the generic layer's tables: `fmu:start`,
`fmu:min`, `fmu:max` (one float64 per variable, value-reference order: start values and the
ranges a set value and a restored state must respect), `rule:<name>` (what a range stands for),
`const:<name>`, `accept:<name>`, `foldcase:<name>` (String constants fixed by the build and the
spellings that name them, separated by the unit separator 0x1F: a spelling may hold line breaks,
as a line's TOML text does) and `guid`. Version 3 separated the spellings by line breaks. A
reader refuses any other version than its own with a message naming both, so an FMU never steps
on data it misreads.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

MAGIC = b"CATHILSD"
FORMAT_VERSION = 4
SPELLING_SEPARATOR = "\x1f"  # between the spellings of `accept:<name>` (fmu_core.c names_constant)
HEADER = struct.Struct("<8sIIQ")
ENTRY = struct.Struct("<48sBB6x4qQQ")
ENTRY_SIZE = ENTRY.size  # 104
MAX_NDIM = 4
MAX_ARRAYS = 65535  # the most arrays one step data file holds; a build's C reader indexes its own count
NAME_BYTES = 47  # the longest array name; its field has one byte more, for the NUL
DTYPES = {b"f"[0]: np.dtype("<f8"), b"i"[0]: np.dtype("<i8"), b"u"[0]: np.dtype("u1")}


def c_constants(n_arrays: int) -> dict[str, str]:
    """The format's constants as C text, which config.h gives stepdata.c and stepdata.h as
    CFG_SD_<NAME> (codegen.config_h): the reader and this writer hold each of them once, here.
    `n_arrays`: the arrays of the build's own step data, the most its reader indexes."""
    if not 1 <= n_arrays <= MAX_ARRAYS:
        raise StepDataError(f"{n_arrays} arrays: a step data file holds 1 to {MAX_ARRAYS}")
    return {"MAGIC": '"' + MAGIC.decode("ascii") + '"', "FORMAT_VERSION": f"{FORMAT_VERSION}u",
            "MAX_ARRAYS": str(n_arrays), "MAX_NDIM": str(MAX_NDIM), "NAME_BYTES": str(NAME_BYTES + 1),
            "HEADER_SIZE": f"{HEADER.size}u", "ENTRY_SIZE": f"{ENTRY.size}u"}


class StepDataError(ValueError):
    """Step data that cannot be written or read; the message names the array and the rule."""


def _code(name: str, a: np.ndarray) -> int:
    if a.dtype.kind == "f":
        return b"f"[0]
    if a.dtype.kind in "iub" and a.dtype != np.uint8:
        return b"i"[0]
    if a.dtype == np.uint8:
        return b"u"[0]
    raise StepDataError(f"step data array {name!r}: dtype {a.dtype} is not float, integer or uint8 text")


def write(path: str | Path, arrays: dict[str, np.ndarray | float | int | str]) -> Path:
    """Write `arrays` (name -> array, scalar or str) to `path` in format FORMAT_VERSION."""
    path = Path(path)
    path.write_bytes(encode(arrays))
    return path


def encode(arrays: dict[str, np.ndarray | float | int | str]) -> bytes:
    """The step data `arrays` (name -> array, scalar or str) in format FORMAT_VERSION."""
    if len(arrays) > MAX_ARRAYS:
        raise StepDataError(f"{len(arrays)} arrays: a step data file holds at most {MAX_ARRAYS}")
    items = []
    for name, value in arrays.items():
        raw = name.encode("utf-8")
        if not raw or len(raw) > NAME_BYTES or b"\0" in raw:
            raise StepDataError(f"step data array name {name!r} must be 1..{NAME_BYTES} bytes of UTF-8 without NUL")
        if isinstance(value, str):
            a = np.frombuffer(value.encode("utf-8"), dtype=np.uint8)
        else:
            a = np.asarray(value)
        if a.ndim > MAX_NDIM:
            raise StepDataError(f"step data array {name!r}: {a.ndim} dimensions, at most {MAX_NDIM}")
        code = _code(name, a)
        a = np.array(a, dtype=DTYPES[code], order="C")  # keeps 0-d scalars 0-d
        if code == b"f"[0] and not np.all(np.isfinite(a)):
            raise StepDataError(f"step data array {name!r} holds non-finite values")
        items.append((raw, code, a))
    offset = HEADER.size + ENTRY_SIZE * len(items)
    entries, blobs, placed = [], [], {}
    for raw, code, a in items:
        data = a.tobytes()
        at = placed.get((code, data)) if data else None
        if at is None:
            offset = (offset + 7) // 8 * 8
            at = placed[(code, data)] = offset
            blobs.append((offset, data))
            offset += a.nbytes
        shape = list(a.shape) + [1] * (MAX_NDIM - a.ndim)
        entries.append(ENTRY.pack(raw, code, a.ndim, *shape, at, a.nbytes))
    total = (offset + 7) // 8 * 8
    buf = bytearray(total)
    buf[:HEADER.size] = HEADER.pack(MAGIC, FORMAT_VERSION, len(items), total)
    pos = HEADER.size
    for e in entries:
        buf[pos:pos + ENTRY_SIZE] = e
        pos += ENTRY_SIZE
    for off, b in blobs:
        buf[off:off + len(b)] = b
    return bytes(buf)


def read(path: str | Path) -> dict[str, np.ndarray]:
    """Read step data back (name -> array; text arrays come back as str)."""
    return decode(Path(path).read_bytes(), str(path))


def decode(data: bytes, path: str = "step data") -> dict[str, np.ndarray]:
    """The arrays of step data `data` (see read)."""
    if len(data) < HEADER.size:
        raise StepDataError(f"{path}: {len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, n, total = HEADER.unpack_from(data, 0)
    if magic != MAGIC:
        raise StepDataError(f"{path}: magic {magic!r} is not {MAGIC!r}")
    if version != FORMAT_VERSION:
        raise StepDataError(f"{path}: format version {version}, this reader knows only {FORMAT_VERSION}")
    if total != len(data):
        raise StepDataError(f"{path}: header says {total} bytes, file has {len(data)}")
    out: dict[str, np.ndarray] = {}
    for j in range(n):
        raw, code, ndim, *rest = ENTRY.unpack_from(data, HEADER.size + j * ENTRY_SIZE)
        shape, offset, nbytes = rest[:MAX_NDIM], rest[MAX_NDIM], rest[MAX_NDIM + 1]
        name = raw.rstrip(b"\0").decode("utf-8")
        dt = DTYPES.get(code)
        if dt is None or ndim > MAX_NDIM or offset % 8 or offset + nbytes > total:
            raise StepDataError(f"{path}: array {name!r} has a corrupt entry")
        a = np.frombuffer(data, dtype=dt, count=nbytes // dt.itemsize, offset=offset).reshape(shape[:ndim]).copy()
        out[name] = a.tobytes().decode("utf-8") if code == b"u"[0] else a
    return out
