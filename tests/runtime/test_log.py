"""The flight recorder: exact round trip, survival of SIGKILL and of a cut at any byte."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import forcekit
from forcekit import ParameterError
from forcekit.runtime import _log
from forcekit.runtime._log import LOG_SUFFIX, FlightLog, FlightRecorder, read_log

COLUMNS = [("t", "float64"), ("x", "float64"), ("k", "int64"), ("mode", "int8")]


def _table(n: int, seed: int = 7) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    x[[3, 5, 8]] = [np.nan, np.inf, -0.0]
    k = rng.integers(np.iinfo(np.int64).min, np.iinfo(np.int64).max, n, endpoint=True)
    k[:2] = [np.iinfo(np.int64).min, np.iinfo(np.int64).max]
    mode = rng.integers(-128, 127, n, endpoint=True).astype(np.int8)
    return {"t": np.arange(n) * 1e-3, "x": x, "k": k, "mode": mode}


def _write(path: Path, data: dict[str, np.ndarray], **kwargs) -> None:
    with FlightRecorder(path, COLUMNS, **kwargs) as rec:
        rec.event("start", gain=np.float32(2.5), limit=float("nan"), axes=np.arange(2))
        for row in zip(*data.values()):
            rec.append(row)


def _assert_bits_equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype
    # compare the bits, so NaN payloads and the sign of zero count too
    np.testing.assert_array_equal(a.view(f"u{a.dtype.itemsize}"), b.view(f"u{b.dtype.itemsize}"))


def test_round_trip_is_exact(tmp_path):
    data = _table(1234)
    path = tmp_path / "runs" / f"a{LOG_SUFFIX}"  # the parent is created
    meta = {"controller": "PI", "Ts": 0.004, "gains": [5.0, 1.0]}
    with FlightRecorder(path, COLUMNS, meta=meta, batch_rows=100) as rec:
        rec.event("start", gain=np.float32(2.5), limit=float("nan"), axes=np.arange(2))
        for row in zip(*data.values()):
            rec.append(row)
        assert rec.rows == 1234 and rec.path == path
        rec.close(reason="done", peak=np.float64(1.5))
    log = read_log(path)
    assert isinstance(log, FlightLog) and log.path == path
    assert list(log.columns) == [name for name, _ in COLUMNS]
    for name, dtype in COLUMNS:
        assert log.columns[name].dtype == np.dtype(dtype)
        assert not log.columns[name].flags.writeable
        _assert_bits_equal(log.columns[name], data[name])
    assert log.meta == meta
    assert (log.complete, log.truncated, log.rows) == (True, False, 1234)
    assert [e["event"] for e in log.events] == ["start", "close"]
    start, close = log.events
    assert (start["gain"], start["limit"], start["axes"]) == (2.5, None, [0, 1])
    assert (close["rows"], close["reason"], close["peak"]) == (1234, "done", 1.5)
    assert "error" not in close
    assert start["wall_time"] <= close["wall_time"]
    # a plain Arrow IPC stream: any Arrow reader sees the same batches
    batches = list(pa.ipc.open_stream(path.read_bytes()))
    assert [b.num_rows for b in batches] == [100] * 12 + [34]
    assert pa.Table.from_batches(batches).column("k").to_numpy().tolist() == data["k"].tolist()


def test_log_without_rows_reads_back(tmp_path):
    path = tmp_path / "empty.fklog"
    rec = FlightRecorder(path, COLUMNS, meta={"run": 3})
    # the schema is on disk from the start: a crash before the first batch loses no structure
    log = read_log(path)
    assert (log.rows, log.complete, log.truncated, log.meta) == (0, False, False, {"run": 3})
    assert [log.columns[n].dtype for n, _ in COLUMNS] == [np.dtype(d) for _, d in COLUMNS]
    rec.close()
    log = read_log(path)
    assert (log.rows, log.complete, log.truncated) == (0, True, False)
    assert log.summary()["duration_s"] is None


def test_a_new_log_does_not_inherit_stale_events(tmp_path):
    # a log replaced with --overwrite (or deleted by hand) may leave its events file: the
    # new log's events must be its own, not appended to the old run's
    path = tmp_path / "run.fklog"
    _write(path, _table(10))
    path.unlink()
    _write(path, _table(10))
    assert [e["event"] for e in read_log(path).events].count("start") == 1


def test_flush_makes_a_partial_batch_readable(tmp_path):
    path = tmp_path / "f.fklog"
    with FlightRecorder(path, COLUMNS, batch_rows=100, fsync_interval=10.0) as rec:
        for i in range(130):
            rec.append((i, 2.0 * i, -i, i % 3))
        rec.flush()
        log = read_log(path)
        assert (log.rows, log.complete, log.truncated) == (130, False, False)
        np.testing.assert_array_equal(log.columns["k"], -np.arange(130))
        rec.append((130, 0.0, 0, 0))
    assert read_log(path).rows == 131


_CHILD = textwrap.dedent("""
    import itertools, math, os, sys, time
    from forcekit.runtime._log import FlightRecorder
    columns = [("t", "float64"), ("i", "int64"), ("sqrt", "float64"), ("m", "int8")]
    rec = FlightRecorder(sys.argv[1], columns, batch_rows=50, fsync_interval=0.0)
    rec.event("start", pid=os.getpid())
    for i in itertools.count():
        rec.append((i * 0.001, i, math.sqrt(i), i % 256 - 128))
        if i % 10 == 0:
            time.sleep(0.001)
""")


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL is POSIX")
def test_survives_sigkill(tmp_path):
    path = tmp_path / "killed.fklog"
    src = str(Path(forcekit.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    child = subprocess.Popen([sys.executable, "-c", _CHILD, str(path)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60.0
        while child.poll() is None and time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > 12_000:  # several 50-row batches
                break
            time.sleep(0.01)
        assert child.poll() is None, child.stderr.read().decode()
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.kill()
        child.communicate()
    assert child.returncode == -signal.SIGKILL
    log = read_log(path)
    assert log.rows >= 100 and log.rows % 50 == 0  # whole batches only
    i = np.arange(log.rows)
    np.testing.assert_array_equal(log.columns["i"], i)
    np.testing.assert_array_equal(log.columns["t"], i * 0.001)
    np.testing.assert_array_equal(log.columns["sqrt"], np.sqrt(i))
    np.testing.assert_array_equal(log.columns["m"], (i % 256 - 128).astype(np.int8))
    assert not log.complete
    kinds = [e["event"] for e in log.events]
    assert kinds == ["start"] and log.events[0]["pid"] == child.pid


def test_cut_at_any_byte_reads_the_intact_prefix(tmp_path):
    data = _table(30)
    full = tmp_path / "full.fklog"
    _write(full, data, batch_rows=7)
    raw = full.read_bytes()
    # message boundaries, from Arrow's own reader: schema, each batch, end-of-stream marker
    reader = pa.ipc.open_stream(raw)
    ends, rows = [reader.schema.serialize().size], [0]
    for batch in reader:
        ends.append(ends[-1] + batch.serialize().size)
        rows.append(rows[-1] + batch.num_rows)
    assert ends[-1] + 8 == len(raw) and rows[-1] == 30
    cut = tmp_path / "cut.fklog"
    for size in range(len(raw) + 1):
        cut.write_bytes(raw[:size])
        if size < ends[0]:
            with pytest.raises(ParameterError, match="flight log"):
                read_log(cut)
            continue
        log = read_log(cut)
        n = rows[np.searchsorted(ends, size, side="right") - 1]
        assert log.rows == n, size
        for name, column in data.items():
            _assert_bits_equal(log.columns[name], column[:n])
        assert log.truncated == (size not in ends and size != len(raw)), size
        assert not log.complete  # the cut copy has no events, so no close event
    assert (log.truncated, log.rows) == (False, 30)


def test_complete_needs_the_marker_and_a_close_event(tmp_path):
    path = tmp_path / "a.fklog"
    _write(path, _table(20), batch_rows=5)
    events = Path(str(path) + ".events.jsonl")
    assert read_log(path).complete
    text = events.read_text()
    # a line torn by a crash is ignored
    events.write_text(text + '{"event": "fau')
    assert [e["event"] for e in read_log(path).events] == ["start", "close"]
    events.write_text(text.splitlines(keepends=True)[0])
    log = read_log(path)
    assert (log.complete, log.truncated) == (False, False)
    raw = path.read_bytes()
    events.write_text(text)
    path.write_bytes(raw[:-8])  # no end-of-stream marker, cut at a batch boundary
    log = read_log(path)
    assert (log.complete, log.truncated, log.rows) == (False, False, 20)
    path.write_bytes(raw + b"\0" * 8)  # bytes after the marker: not a clean end either
    log = read_log(path)
    assert (log.complete, log.rows) == (False, 20)
    path.write_bytes(raw)
    assert read_log(path).complete


def test_summary(tmp_path):
    path = tmp_path / "s.fklog"
    with FlightRecorder(path, COLUMNS, batch_rows=8) as rec:
        rec.event("start")
        for i in range(11):
            rec.append((0.5 + 0.25 * i, 0.0, i, 0))
        rec.event("fault", code="force_limit", value=np.float64(12.5))
        rec.event("fault", code="watchdog")
    s = read_log(path).summary()
    assert s["rows"] == 11 and s["complete"] and not s["truncated"]
    assert s["duration_s"] == 2.5
    assert s["events"] == ["start", "fault", "fault", "close"]
    assert s["fault"]["code"] == "watchdog"


def test_bad_recorder_input(tmp_path):
    path = tmp_path / "a.fklog"
    path.write_bytes(b"keep")
    with pytest.raises(ParameterError, match="a.fklog.*exists; expected a new log file"):
        FlightRecorder(path, COLUMNS)
    assert path.read_bytes() == b"keep"
    new = tmp_path / "new.fklog"
    cases = [
        ({"columns": []}, r"\[\]"),
        ({"columns": [("a", "float64"), ("a", "int64")]}, "'a'.*twice"),
        ({"columns": [("a", "float16")]}, "'float16'"),
        ({"columns": [(3, "float64")]}, "name 3"),
        ({"meta": {"f": object()}}, "meta.*object"),
        ({"meta": [1, 2]}, r"meta = \[1, 2\]"),
        ({"batch_rows": 0}, "batch_rows = 0"),
        ({"batch_rows": 2.5}, "batch_rows = 2.5"),
        ({"fsync_interval": -1.0}, "fsync_interval = -1.0"),
        ({"fsync_interval": float("nan")}, "fsync_interval = nan"),
    ]
    for kwargs, message in cases:
        kwargs = {"columns": COLUMNS, **kwargs}
        with pytest.raises(ParameterError, match=message):
            FlightRecorder(new, kwargs.pop("columns"), **kwargs)
        assert not new.exists()  # checked before anything is created
    with FlightRecorder(new, COLUMNS) as rec:
        with pytest.raises(ParameterError, match=r"3 values; expected 4"):
            rec.append((1.0, 2.0, 3))
        with pytest.raises(ParameterError, match="'abc'"):
            rec.append((1.0, "abc", 3, 4))
        with pytest.raises(ParameterError, match="300"):
            rec.append((1.0, 2.0, 3, 300))  # does not fit int8
        with pytest.raises(ParameterError, match="wall_time"):
            rec.event("start", wall_time=3.0)
        with pytest.raises(ParameterError, match="object"):
            rec.event("start", what=object())
        rec.append((1.0, 2.0, 3, 4))
    assert read_log(new).rows == 1  # the rejected rows left no trace


def test_read_log_rejects_what_is_not_a_log(tmp_path):
    with pytest.raises(ParameterError, match="missing.fklog.*no such file"):
        read_log(tmp_path / "missing.fklog")
    cases = {"empty": b"", "garbage": np.random.default_rng(1).bytes(500)}
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, pa.schema([("t", pa.float64())])) as writer:
        writer.write_batch(pa.record_batch([pa.array([1.0])], names=["t"]))
    cases["foreign"] = sink.getvalue().to_pybytes()
    for name, raw in cases.items():
        (tmp_path / name).write_bytes(raw)
        with pytest.raises(ParameterError, match=f"{name}.*expected a forcekit flight log"):
            read_log(tmp_path / name)


def test_exports_are_exact_and_atomic(tmp_path):
    data = _table(50)
    path = tmp_path / "a.fklog"
    _write(path, data, meta={"run": "x"}, batch_rows=16)
    log = read_log(path)
    assert log.to_parquet(tmp_path / "a.parquet") == tmp_path / "a.parquet"
    table = pq.read_table(tmp_path / "a.parquet")
    assert table.column_names == list(data)
    for name, column in data.items():
        _assert_bits_equal(table.column(name).to_numpy(), column)
    assert json.loads(table.schema.metadata[b"forcekit"])["meta"] == {"run": "x"}
    assert log.to_csv(tmp_path / "a.csv") == tmp_path / "a.csv"
    assert (tmp_path / "a.csv").read_text().splitlines()[0] == "t,x,k,mode"
    floats = np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1, usecols=(0, 1))
    ints = np.loadtxt(tmp_path / "a.csv", delimiter=",", skiprows=1, usecols=(2, 3), dtype=np.int64)
    np.testing.assert_array_equal(floats[:, 0], data["t"])  # full precision
    np.testing.assert_array_equal(floats[:, 1], data["x"])
    np.testing.assert_array_equal(ints[:, 0], data["k"])
    np.testing.assert_array_equal(ints[:, 1], data["mode"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.fklog", "a.fklog.events.jsonl",
                                                          "a.parquet"]


def test_context_manager_records_the_exception(tmp_path):
    path = tmp_path / "a.fklog"
    with pytest.raises(RuntimeError, match="boom"):
        with FlightRecorder(path, COLUMNS, batch_rows=4) as rec:
            for i in range(10):
                rec.append((i, 0.0, i, 0))
            raise RuntimeError("boom")
    assert rec.rows == 10
    rec.close()  # idempotent
    with pytest.raises(ParameterError, match="closed"):
        rec.append((0.0, 0.0, 0, 0))
    with pytest.raises(ParameterError, match="closed"):
        rec.event("late")
    log = read_log(path)
    assert (log.rows, log.complete) == (10, True)
    assert log.events[-1]["error"] == repr(RuntimeError("boom"))
    assert log.events[-1]["rows"] == 10


class _FullDisk:
    def __init__(self, file):
        self._file = file

    def write(self, data):
        raise OSError(28, "No space left on device")

    def __getattr__(self, name):
        return getattr(self._file, name)


def test_writer_failure_reaches_the_caller(tmp_path):
    path = tmp_path / "a.fklog"
    rec = FlightRecorder(path, COLUMNS, batch_rows=5)
    for i in range(5):
        rec.append((i, 0.0, i, 0))
    rec.flush()
    rec._file = _FullDisk(rec._file)
    for i in range(5):
        rec.append((i, 0.0, i, 0))
    with pytest.raises(OSError, match="No space"):
        rec.flush()
    with pytest.raises(OSError, match="No space"):
        rec.append((0.0, 0.0, 0, 0))
    with pytest.raises(OSError, match="No space"):
        rec.close()
    log = read_log(path)
    assert (log.rows, log.complete, log.truncated) == (5, False, False)
    assert "No space" in log.events[-1]["error"]


def test_append_reuses_its_buffers(tmp_path, monkeypatch):
    made = []
    new_buffer = FlightRecorder._new_buffer
    monkeypatch.setattr(FlightRecorder, "_new_buffer", lambda self: made.append(1) or new_buffer(self))
    with FlightRecorder(tmp_path / "a.fklog", COLUMNS, batch_rows=10, fsync_interval=10.0) as rec:
        for i in range(30):
            rec.append((i, 0.0, i, 0))
        rec.flush()
        warm = len(made)
        for _ in range(50):  # steady state: the writer keeps up between flushes
            for i in range(30):
                rec.append((i, 0.0, i, 0))
            rec.flush()
        assert len(made) == warm
    assert warm <= _log._SPARES + 3
    assert read_log(tmp_path / "a.fklog").rows == 30 * 51
