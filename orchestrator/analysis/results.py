"""Results of a run, streamed to disk while it goes: a columnar record, its CSV export and run.json.

- `DIR/results.arrows`: the record, an Arrow IPC stream (pyarrow) of float64 columns, one record
  batch per flush. Columns (orchestrator.analysis.schema): `time` (s) first, `x_train` (m), then every
  recorded port as `<role>.<port>`; each field carries its unit in its metadata. A stream is
  readable up to its last complete batch, so a run killed outright (SIGKILL, power) keeps
  everything flushed before.
- `DIR/results.csv`: the same samples as CSV (header of column names, `%.10g`), exported from the
  record when the run ends, however it ends.
- `DIR/run.json`: scenario, FMUs, columns with units, status (`running`, `completed`, `error`,
  `interrupted`), where the run stopped (step, time, position) and why, rows kept, wall time,
  timings. Its final version can always be written: the space for it is held from the start (a
  reserve file, freed for it when the disk is full), and when even that fails it is rewritten in
  place, in the blocks it already has.

A folder holds one run. `claim(DIR)` takes it for a run: a second run into a folder in use is
refused (an exclusive `fcntl` lock on `DIR/.lock`, held until the run ends), and a folder holding
the results of an earlier run is refused unless `overwrite=True` (`catenary-hil run --overwrite`),
which removes them first. A write that fails (a full disk) raises WriteError; the writer then
records what it kept.

`read(DIR, columns=None)` returns the samples (only the columns asked for) as one structured numpy
array with `time` first; `read_meta(DIR)` returns run.json. A folder from before the columnar
record (results.csv only) is read from its CSV.
"""

from __future__ import annotations

import errno
import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

try:
    import fcntl
except ImportError:  # not POSIX: folders are not locked between processes
    fcntl = None

RECORD = "results.arrows"
CSV = "results.csv"
META = "run.json"
LOCK = ".lock"
# disk space held from the start of a run for its final run.json (freed when the run ends)
RESERVE = ".run.json.reserve"
RESERVE_BYTES = 64 * 1024  # plus twice the first run.json: the final one adds timings, reasons, warnings
# what a run writes into its folder (removed by an overwrite)
RESULT_FILES = (RECORD, CSV, META, "stats.json", "spectra.json", "force.png", "displacement.png", "spectra.png",
                RESERVE)


class WriteError(RuntimeError):
    """Results that cannot be written (a full disk, a folder gone); the message says where and why."""


class FolderError(WriteError):
    """A results folder a run may not use: in use by another run, or holding an earlier run's results."""


# --- the folder ------------------------------------------------------------------------------

class Claim:
    """A results folder taken by one run (the lock is held until `release`)."""

    def __init__(self, folder: str | Path, overwrite: bool = False):
        self.folder = Path(folder)
        created = not self.folder.exists()
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self._lock = open(self.folder / LOCK, "a+")
        except OSError as e:
            raise FolderError(f"results folder {self.folder}: cannot use it: {e}") from None
        self.created = created
        if fcntl is not None:
            try:
                fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                self._lock.seek(0)
                who = self._lock.read().strip() or "another process"
                self._lock.close()
                raise FolderError(f"results folder {self.folder} is in use by another run ({who}); wait for it "
                                  f"to end or give another --out") from None
        self._check_earlier(overwrite)
        self._lock.seek(0)
        self._lock.truncate()
        self._lock.write(f"pid {os.getpid()}, started {time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n")
        self._lock.flush()

    def _check_earlier(self, overwrite: bool) -> None:
        present = [f for f in RESULT_FILES if (self.folder / f).exists()]
        if not present:
            return
        if not overwrite:
            status = _status(self.folder)
            self.release()
            raise FolderError(f"results folder {self.folder} holds the results of an earlier run ({status}); give "
                              f"another --out, or --overwrite to replace them")
        for f in present:
            try:
                (self.folder / f).unlink()
            except OSError as e:
                self.release()
                raise FolderError(f"results folder {self.folder}: cannot remove the earlier {f}: {e}") from None

    def release(self) -> None:
        """Unlock; a folder this claim created and nothing was written into is removed again."""
        if self._lock.closed:
            return
        self._lock.close()
        if self.created and {p.name for p in self.folder.iterdir()} <= {LOCK}:
            (self.folder / LOCK).unlink(missing_ok=True)
            self.folder.rmdir()


def _status(folder: Path) -> str:
    try:
        meta = read_meta(folder)
    except (OSError, ValueError):
        return "no readable run.json"
    if meta.get("status") == "running":
        return "status running, but no run holds the folder: it was killed"
    return f"status {meta.get('status')}, finished {meta.get('finished', '?')}"


# --- writing ---------------------------------------------------------------------------------

class ResultsWriter:
    """Writes samples as they come into a claimed folder; `flush_every` rows are buffered at most
    (and at least every `flush_seconds` of wall time)."""

    def __init__(self, claim: Claim, columns: list[str], units: list[str], meta: dict,
                 flush_every: int = 200, flush_seconds: float = 1.0, export_csv: bool = True):
        if columns[:2] != ["time", "x_train"]:
            raise ValueError(f"results columns must start with time, x_train; got {columns[:2]}")
        self.claim, self.folder = claim, claim.folder
        self.columns, self.export_csv = list(columns), export_csv
        self.meta = dict(meta)
        self.meta.update(columns=[{"name": c, "unit": u} for c, u in zip(columns, units)], status="running",
                         started=time.strftime("%Y-%m-%dT%H:%M:%S%z"), rows=0, record=RECORD)
        self.schema = pa.schema([pa.field(c, pa.float64(), metadata={"unit": u}) for c, u in zip(columns, units)])
        self._buf = np.empty((len(columns), flush_every))  # column-major: a batch is contiguous columns
        # a full batch after the first is written as pyarrow's message header and the buffer's bytes
        self._prefix = batch_prefix(self.schema, flush_every)
        self._started = False  # pyarrow has written the schema (with the first batch)
        self._n = 0
        self.rows = 0
        self.failed: str | None = None  # the write error that stopped the record
        self._flush_seconds = flush_seconds
        self._last_flush = time.monotonic()
        self._finished = False
        try:
            self._file = open(self.folder / RECORD, "wb")
            self._stream = pa.ipc.new_stream(self._file, self.schema)
            self._file.flush()
            self.write_meta()
            self._hold_reserve()
        except OSError as e:  # nothing is recorded yet: leave no run.json that says "running"
            if getattr(self, "_file", None) is not None:
                self._file.close()
            for name in (RESERVE, META, META + ".tmp", RECORD):
                (self.folder / name).unlink(missing_ok=True)
            raise WriteError(f"cannot write the results to {self.folder}: {_oserror(e)}") from None

    def append(self, row) -> None:
        self._buf[:, self._n] = row
        self._n += 1
        if self._n == self._buf.shape[1] or time.monotonic() - self._last_flush > self._flush_seconds:
            self.flush()

    def append_columns(self, cols: np.ndarray) -> None:
        """Append a block of rows given as columns (shape: columns x rows), e.g. from a loop that
        records into arrays of its own; buffered rows go first."""
        self.flush()
        cols = np.asarray(cols, dtype=float)
        if cols.ndim != 2 or cols.shape[0] != len(self.columns):
            raise ValueError(f"a block of {len(self.columns)} columns x rows expected, got shape {cols.shape}")
        for i in range(0, cols.shape[1], self._buf.shape[1]):
            part = cols[:, i:i + self._buf.shape[1]]
            self._buf[:, :part.shape[1]] = part
            self._n = part.shape[1]
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows as one record batch, to the operating system."""
        if self.failed:
            raise WriteError(self.failed)
        try:
            if self._n:
                self._write_batch(self._buf[:, :self._n])
                self.rows += self._n
                self._n = 0
            self._file.flush()
        except OSError as e:
            self.failed = f"cannot write the results to {self.folder}: {_oserror(e)}"
            raise WriteError(self.failed) from None
        self._last_flush = time.monotonic()

    def _write_batch(self, cols: np.ndarray) -> None:
        if self._started and self._prefix is not None and cols.shape[1] == self._buf.shape[1] and \
                cols.flags.c_contiguous:
            self._file.write(self._prefix)
            self._file.write(cols.data)
            return
        self._stream.write_batch(pa.record_batch(list(cols), schema=self.schema))
        self._started = True

    def write_meta(self) -> None:
        """Write run.json: atomically (a reader never sees half a file); on a full disk again with
        the reserve freed, and at last in place (OSError only when that fails too)."""
        self.meta["rows"] = self.rows
        text = json.dumps(self.meta, indent=2, default=_jsonable).encode()
        try:
            return self._replace_meta(text)
        except OSError as e:
            err = e
        if self._free_reserve():
            try:
                return self._replace_meta(text)
            except OSError as e:
                err = e
        if not (self.folder / META).is_file():
            raise err
        try:
            self._rewrite_meta(text)
        except OSError:
            raise err from None

    def _replace_meta(self, text: bytes) -> None:
        tmp = self.folder / (META + ".tmp")
        try:
            with open(tmp, "wb") as f:
                f.write(text)
            os.replace(tmp, self.folder / META)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise

    def _rewrite_meta(self, text: bytes) -> None:
        # the same file, the same blocks: no new space is needed unless the text outgrows them
        with open(self.folder / META, "r+b") as f:
            f.write(text)
            f.truncate()
            f.flush()
            os.fsync(f.fileno())

    def _hold_reserve(self) -> None:
        size = RESERVE_BYTES + 2 * (self.folder / META).stat().st_size
        with open(self.folder / RESERVE, "wb") as f:
            try:
                os.posix_fallocate(f.fileno(), 0, size)  # the blocks themselves, not a sparse promise
            except (AttributeError, OSError) as e:
                if isinstance(e, OSError) and e.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                    raise
                f.write(bytes(size))
                f.flush()
                os.fsync(f.fileno())

    def _free_reserve(self) -> bool:
        """Remove the reserve file; False when there was none."""
        try:
            (self.folder / RESERVE).unlink()
            return True
        except OSError:  # none (freed before), or the folder is gone
            return False

    def finish(self, status: str, **info) -> None:
        """Write what is buffered, close the record, export the CSV and record how the run ended
        (status, stopped_at, reason, ...). After a write error the rows written before are kept
        and run.json says so. Raises WriteError when even run.json cannot be written."""
        if self._finished:
            return
        self._finished = True
        try:
            self.flush()
        except WriteError:
            status = "error"
        self._close_stream()
        if self.failed:
            said = info.get("reason") or ""
            info["reason"] = said if self.failed in said else "; ".join(r for r in (said, self.failed) if r)
            info["status_before_write_error"] = status
            status = "error"
        self.meta.update(status=status, finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **info)
        try:
            if self.export_csv:  # run.json first: a run killed during a long export still says how it ended
                self.meta["csv"] = "being exported"
                self.write_meta()
                self.meta["csv"] = self._export()
            self.write_meta()
        except OSError as e:
            raise WriteError(f"cannot write {self.folder / META} ({_oserror(e)}); {self.rows} rows are kept in "
                             f"{self.folder / RECORD}") from None
        finally:
            self._free_reserve()
            self.claim.release()

    def _close_stream(self) -> None:
        try:
            self._stream.close()
            self._file.close()
        except OSError as e:
            self.failed = self.failed or f"cannot write the results to {self.folder}: {_oserror(e)}"
            self._file.close()

    def _export(self) -> str:
        try:
            export_csv(self.folder)
            return CSV
        except OSError as e:
            (self.folder / CSV).unlink(missing_ok=True)
            return f"not written: {_oserror(e)}"

    def __enter__(self) -> "ResultsWriter":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if isinstance(exc, KeyboardInterrupt) and not self._finished:  # a stop signal outside the loop
            self.finish("interrupted", reason=f"interrupted by {exc or 'SIGINT (Ctrl-C)'} outside the stepping loop; "
                                              f"{self.rows} rows kept")
        elif exc is not None and not self._finished:  # a bug in the loop: keep what is written, then raise
            self.finish("error", reason=f"{kind.__name__}: {exc}")
        self._free_reserve()
        self.claim.release()


def batch_prefix(schema: pa.Schema, rows: int) -> bytes | None:
    """The bytes pyarrow's IPC stream writes before the body of a record batch of `rows` rows of
    `schema` (float64 columns, no nulls) after its first batch: the body is then the columns' values
    one after the other, so a C-contiguous (columns x rows) block is written as prefix + its bytes.
    Taken from pyarrow itself and checked on two batches of other values; None when its message is
    not of that form (then every batch goes through pyarrow)."""
    if rows < 1 or any(f.type != pa.float64() for f in schema):
        return None
    rng = np.random.default_rng(0)
    blocks = [rng.standard_normal((len(schema), rows)) for _ in range(3)]
    sink = pa.BufferOutputStream()
    writer = pa.ipc.new_stream(sink, schema)
    ends = []
    for b in blocks:
        writer.write_batch(pa.record_batch(list(b), schema=schema))
        ends.append(sink.tell())
    writer.close()
    data = sink.getvalue().to_pybytes()
    prefixes = set()
    for b, start, end in zip(blocks[1:], ends, ends[1:]):
        message, body = data[start:end], b.tobytes()
        if not message.endswith(body):
            return None
        prefixes.add(message[:-len(body)])
    return prefixes.pop() if len(prefixes) == 1 else None


def _oserror(e: OSError) -> str:
    return f"{errno.errorcode.get(e.errno, 'error')}: {e.strerror or e}" if e.errno else str(e)


def _jsonable(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# --- reading ---------------------------------------------------------------------------------

def batches(folder: str | Path, columns: list[str] | None = None):
    """The record's complete batches (a pyarrow.RecordBatch each, only `columns` when given);
    a batch cut by a kill mid-write ends the iteration. One batch is in memory at a time."""
    with pa.OSFile(str(Path(folder) / RECORD), "rb") as f:
        try:
            reader = pa.ipc.open_stream(f)
        except pa.ArrowInvalid:  # killed before the schema was written
            return
        names = reader.schema.names if columns is None else list(columns)
        missing = [c for c in names if c not in reader.schema.names]
        if missing:
            raise KeyError(f"{folder}: no column(s) {missing} in the record")
        while True:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                return
            except (pa.ArrowInvalid, OSError):  # a partial last batch
                return
            yield batch.select(names)


def record_columns(folder: str | Path) -> list[str]:
    with pa.OSFile(str(Path(folder) / RECORD), "rb") as f:
        return pa.ipc.open_stream(f).schema.names


def read(folder: str | Path, columns: list[str] | None = None) -> np.ndarray:
    """The samples of a results folder as a structured array (fields = columns, `time` first)."""
    folder = Path(folder)
    if not (folder / RECORD).is_file() and (folder / CSV).is_file():
        data = _read_csv(folder / CSV)
        return data if columns is None else data[list(columns)]
    names = record_columns(folder) if columns is None else list(columns)
    n = sum(b.num_rows for b in batches(folder, names[:1]))
    out = np.empty(n, dtype=[(c, "f8") for c in names])
    i = 0
    for b in batches(folder, names):  # copied batch by batch: the record is never held whole
        if i + b.num_rows > n:  # a batch completed since the count
            break
        for c, col in zip(names, b.columns):
            out[c][i:i + b.num_rows] = col.to_numpy()
        i += b.num_rows
    return out[:i]


def read_columns(folder: str | Path, columns: list[str]) -> dict[str, np.ndarray]:
    """{column: contiguous float64 array} of the record's complete batches, only these columns."""
    names = list(columns)
    if not (Path(folder) / RECORD).is_file():
        data = read(folder, names)
        return {c: np.ascontiguousarray(data[c]) for c in names}
    n = sum(b.num_rows for b in batches(folder, names[:1]))
    out = {c: np.empty(n) for c in names}
    i = 0
    for b in batches(folder, names):
        if i + b.num_rows > n:  # a batch completed since the count
            break
        for c, col in zip(names, b.columns):
            out[c][i:i + b.num_rows] = col.to_numpy()
        i += b.num_rows
    return {c: a[:i] for c, a in out.items()}


def export_csv(folder: str | Path, path: str | Path | None = None) -> Path:
    """Write the record as CSV (header of column names, `%.10g`), batch by batch."""
    folder = Path(folder)
    path = Path(path) if path else folder / CSV
    names = record_columns(folder)
    fmt = ",".join(["%.10g"] * len(names)) + "\n"
    with open(path, "w", buffering=1 << 16) as f:
        f.write(",".join(names) + "\n")
        for b in batches(folder):
            rows = np.column_stack([c.to_numpy() for c in b.columns]).tolist()
            f.write("".join([fmt % tuple(r) for r in rows]))
    return path


def _read_csv(path: Path) -> np.ndarray:
    with open(path) as f:
        header = f.readline().strip().split(",")
        lines = f.read().split("\n")
    # a run killed while writing can leave a partial last line: keep complete rows only
    rows = [ln for ln in lines if ln and ln.count(",") == len(header) - 1]
    if rows:
        try:
            [float(v) for v in rows[-1].split(",")]
        except ValueError:
            rows = rows[:-1]
    data = np.loadtxt(rows, delimiter=",", ndmin=2) if rows else np.empty((0, len(header)))
    out = np.empty(data.shape[0], dtype=[(name, "f8") for name in header])
    for i, name in enumerate(header):
        out[name] = data[:, i]
    return out


def read_meta(folder: str | Path) -> dict:
    return json.loads((Path(folder) / META).read_text())


def units(meta: dict) -> dict[str, str]:
    return {c["name"]: c["unit"] for c in meta.get("columns", [])}
