"""The record's bytes: a full batch after the first is written as pyarrow's own message header and
the batch's values (results.batch_prefix), so the file is byte for byte the Arrow IPC stream
pyarrow writes of the same rows, with full batches, a partial last one and single rows, NaN and
signed zeros among the values; cut anywhere (a kill mid-write) it reads back to its last complete
batch."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from orchestrator.analysis import results

COLUMNS = ["time", "x_train", "catenary.contact[1].force", "pantograph1.strip[1].in_contact"]
UNITS = ["s", "m", "N", ""]


def _rows(n: int, seed: int) -> np.ndarray:
    rows = np.random.default_rng(seed).standard_normal((n, len(COLUMNS)))
    rows[::7, 2] = np.nan
    rows[1::5, 3] = -0.0
    return rows


def _pyarrow_stream(schema: pa.Schema, blocks: list[np.ndarray]) -> bytes:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, schema) as w:
        for cols in blocks:
            w.write_batch(pa.record_batch([pa.array(c) for c in cols], schema=schema))
    return sink.getvalue().to_pybytes()


@pytest.mark.parametrize("flush_every", [1, 7, 500])
def test_the_record_is_pyarrows_stream_of_the_same_batches(tmp_path, flush_every):
    claim = results.Claim(tmp_path / "out")
    w = results.ResultsWriter(claim, COLUMNS, UNITS, {}, flush_every=flush_every)
    assert w._prefix is not None  # float64 columns: the header path is taken
    rows = _rows(5 * flush_every + 3, 1)
    w.append_columns(rows[:3 * flush_every].T)  # three full batches
    for r in rows[3 * flush_every:]:  # then row by row: full batches and a partial last one
        w.append(r)
    w.finish("completed")
    blocks = [rows[i:i + flush_every].T for i in range(0, len(rows), flush_every)]
    assert (tmp_path / "out" / results.RECORD).read_bytes() == _pyarrow_stream(w.schema, blocks)
    back = results.read(tmp_path / "out")
    for j, c in enumerate(COLUMNS):
        assert back[c].tobytes() == np.ascontiguousarray(rows[:, j]).tobytes()


def test_a_cut_record_reads_back_to_its_last_complete_batch(tmp_path):
    claim = results.Claim(tmp_path / "out")
    w = results.ResultsWriter(claim, COLUMNS, UNITS, {}, flush_every=50, export_csv=False)
    rows = _rows(150, 2)
    w.append_columns(rows.T)
    w.flush()
    data = (tmp_path / "out" / results.RECORD).read_bytes()
    w.finish("completed")
    batch = len(w._prefix) + 50 * len(COLUMNS) * 8
    end2 = len(data) - batch  # the end of the second batch
    for cut in (end2, end2 + 1, end2 + len(w._prefix) - 1, end2 + len(w._prefix) + 8, len(data) - 1):
        (tmp_path / "out" / results.RECORD).write_bytes(data[:cut])
        back = results.read(tmp_path / "out")
        assert len(back) == 100 and back["time"].tobytes() == rows[:100, 0].tobytes()


def test_a_schema_not_all_float64_has_no_header_path():
    schema = pa.schema([pa.field("time", pa.float64()), pa.field("n", pa.int32())])
    assert results.batch_prefix(schema, 10) is None
    assert results.batch_prefix(pa.schema([pa.field("time", pa.float64())]), 0) is None
