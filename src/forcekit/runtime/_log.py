"""A flight recorder: a per-cycle log of a control loop that survives a crash.

Rows go into preallocated NumPy buffers on the loop's thread; full buffers go
to one writer thread, which appends each as a record batch to an Arrow IPC
*stream* and hands it to the operating system at once.  A stream needs no
footer, so however the process dies (``SIGKILL`` included) every batch written
before stays readable: :func:`read_log` returns the intact prefix.  Rare events
(start, fault, stop) go, one JSON line each, to the side file
``<log>.events.jsonl``, synced to disk as they are written.

References
----------
Apache Arrow, Columnar Format specification, "Encapsulated message format" and
"IPC Streaming Format": a schema message, record batch messages, then the
end-of-stream marker (continuation token 0xFFFFFFFF and a zero length).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import queue
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from .._core.errors import ParameterError
from .._core.io import atomic_path, json_safe
from .._core.validate import nonnegative

__all__ = ["FlightRecorder", "FlightLog", "read_log", "LOG_SUFFIX"]

LOG_SUFFIX = ".fklog"
_DTYPES = {"float64": pa.float64(), "int64": pa.int64(), "int8": pa.int8()}
_NUMPY = {str(t): name for name, t in _DTYPES.items()}  # Arrow type name -> NumPy dtype
_FORMAT, _VERSION, _KEY = "forcekit-flight-log", 1, b"forcekit"
_EOS = b"\xff\xff\xff\xff\x00\x00\x00\x00"
_RESERVED = ("event", "wall_time")
_SPARES = 4  # buffers in the pool at the start; more only while the disk lags
_STOP = object()


def _events_path(path: Path) -> Path:
    return Path(str(path) + ".events.jsonl")


def _dumps(obj: Any, what: str) -> str:
    try:
        return json.dumps(json_safe(obj), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{what} = {obj!r}: {exc}; expected JSON-serialisable values") from None


def _header(meta: dict) -> bytes:
    return json.dumps({"format": _FORMAT, "version": _VERSION, "meta": meta}).encode()


def _schema(columns: Any, meta: Any) -> pa.Schema:
    pairs = list(columns.items()) if isinstance(columns, Mapping) else columns
    if isinstance(pairs, str) or not isinstance(pairs, Sequence) or not pairs:
        raise ParameterError(f"columns = {columns!r}: expected a non-empty sequence of (name, dtype) pairs")
    fields: dict[str, pa.Field] = {}
    for pair in pairs:
        name, dtype = pair if isinstance(pair, Sequence) and len(pair) == 2 else (pair, None)
        if not isinstance(name, str) or not name or name in fields:
            raise ParameterError(f"column name {name!r}: empty, not a str or appears twice; "
                                 "expected unique non-empty str names")
        if dtype not in _DTYPES:
            raise ParameterError(f"column {name!r} dtype {dtype!r}: expected one of {sorted(_DTYPES)}")
        fields[name] = pa.field(name, _DTYPES[dtype], nullable=False)
    if not isinstance(meta, Mapping | None):
        raise ParameterError(f"meta = {meta!r}: expected a dict or None")
    meta = json.loads(_dumps(dict(meta or {}), "meta"))
    return pa.schema(list(fields.values()), metadata={_KEY: _header(meta)})


def _sync_dir(path: Path) -> None:
    """Make a new file's directory entry durable too (POSIX; skipped where unsupported)."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class FlightRecorder:
    """Append the rows of a control loop to a crash-safe Arrow IPC stream.

    Parameters
    ----------
    path : str or Path
        The log to create (suffix :data:`LOG_SUFFIX` suggested); it must not exist.
    columns : sequence of (name, dtype)
        Column names and dtypes, each one of ``"float64"``, ``"int64"``, ``"int8"``.
    meta : dict, optional
        JSON-serialisable description of the run, kept in the schema metadata.
    batch_rows : int
        Rows per record batch: a crash loses at most the batch in progress.
    fsync_interval : float
        Seconds between ``fsync`` of the log (0: after every batch).  Each batch
        reaches the operating system at once; this only matters for power loss.

    Notes
    -----
    :meth:`append` takes about a microsecond and never calls pyarrow.  If the
    writer thread fails (disk full), the next :meth:`append`, :meth:`flush` or
    :meth:`close` raises its exception.  As a context manager the recorder is
    closed on leaving, with the exception, if any, in the ``close`` event.
    """

    def __init__(self, path: str | Path, columns: Sequence[tuple[str, str]], *,
                 meta: dict | None = None, batch_rows: int = 100, fsync_interval: float = 0.5) -> None:
        path = Path(path)
        schema = _schema(columns, meta)
        if isinstance(batch_rows, bool) or not isinstance(batch_rows, int | np.integer) or batch_rows < 1:
            raise ParameterError(f"batch_rows = {batch_rows!r}: expected an int >= 1")
        self._fsync_interval = nonnegative("fsync_interval", fsync_interval, allow_inf=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(path, "xb")  # exclusive: never overwrite a log
        except FileExistsError:
            raise ParameterError(f"log file {str(path)!r}: exists; expected a new log file") from None
        try:
            # pa.ipc.new_stream would write these same bytes, but only with the first
            # batch; written now, a log killed before its first batch still reads back
            self._file.write(schema.serialize())
            self._file.flush()
            os.fsync(self._file.fileno())
            _sync_dir(path.parent)
            # the log is new, so an events file beside it is a stale one of an earlier log
            self._events = open(_events_path(path), "w", encoding="utf-8")
        except BaseException:
            self._file.close()
            path.unlink()
            raise
        self._path, self._schema, self._batch_rows = path, schema, int(batch_rows)
        self._dtype = np.dtype([(f.name, _NUMPY[str(f.type)]) for f in schema])
        self._buf, self._n, self._rows = self._new_buffer(), 0, 0
        self._spare: queue.SimpleQueue = queue.SimpleQueue()
        for _ in range(_SPARES - 1):
            self._spare.put(self._new_buffer())
        self._full: queue.Queue = queue.Queue()
        self._error: BaseException | None = None  # the writer's failure; after close, "closed"
        self._closed = False
        self._events_lock = threading.Lock()  # events come from the loop and from the writer
        # pay pyarrow's first-call costs here, not in the writer thread while a loop runs
        self._record_batch(self._buf, 1)
        self._thread = threading.Thread(target=self._drain, name="forcekit-flight-recorder", daemon=True)
        self._thread.start()

    @property
    def path(self) -> Path:
        """The log file."""
        return self._path

    @property
    def rows(self) -> int:
        """Rows appended so far."""
        return self._rows

    def _new_buffer(self) -> np.ndarray:
        # a record array: a row is stored by one assignment, several times faster than per column
        return np.zeros(self._batch_rows, self._dtype)

    def append(self, values: Sequence[float]) -> None:
        """Append one row: one number per column, in column order."""
        if self._error is not None:
            raise self._error
        width = len(values) if hasattr(values, "__len__") else None
        if width != len(self._dtype):
            raise ParameterError(f"row {values!r}: {width} values; expected {len(self._dtype)}, "
                                 f"one per column of {self._dtype.names}")
        try:
            self._buf[self._n] = tuple(values)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ParameterError(f"row {values!r}: {exc}; expected numbers that fit "
                                 f"{self._dtype.descr}") from None
        self._n += 1
        self._rows += 1
        if self._n == self._batch_rows:
            self._hand_over(sync=False)

    def append_row(self, row: tuple) -> None:
        """Append one row built by its caller as a tuple of Python numbers, one per column.

        :meth:`append` without its checks of the row's width and values (about
        half its cost): for a loop whose rows are its own numbers, e.g.
        :func:`~forcekit.runtime.run_loop`'s.  A row numpy cannot store raises
        its ``TypeError``/``ValueError``/``OverflowError`` unwrapped, and nothing
        is appended.
        """
        if self._error is not None:
            raise self._error
        self._buf[self._n] = row
        self._n += 1
        self._rows += 1
        if self._n == self._batch_rows:
            self._hand_over(sync=False)

    def _hand_over(self, sync: bool) -> None:
        if not self._n:  # nothing to write; still a request to sync
            self._full.put((None, 0, sync))
            return
        self._full.put((self._buf, self._n, sync))
        try:
            self._buf = self._spare.get_nowait()
        except queue.Empty:
            self._buf = self._new_buffer()  # the writer lags: grow the pool rather than stall the loop
        self._n = 0

    def _record_batch(self, buf: np.ndarray, n: int):
        arrays = [pa.array(buf[name][:n]) for name in self._dtype.names]
        return pa.RecordBatch.from_arrays(arrays, schema=self._schema).serialize()

    def _write_batch(self, buf: np.ndarray, n: int) -> None:
        """Append the first ``n`` rows of ``buf`` to the stream and hand them to the OS."""
        self._file.write(self._record_batch(buf, n))
        self._file.flush()

    def _drain(self) -> None:
        """The writer thread: one record batch per buffer, flushed at once."""
        last_sync = time.monotonic()
        while (item := self._full.get()) is not _STOP:
            buf, n, sync = item
            try:
                if isinstance(buf, str):  # an event queued by event(..., wait=False)
                    self._write_line(buf, sync=False)
                elif self._error is None:  # after a failure only drain, so that flush() returns
                    if n:
                        self._write_batch(buf, n)
                    if sync or time.monotonic() - last_sync >= self._fsync_interval:
                        os.fsync(self._file.fileno())
                        last_sync = time.monotonic()
            except BaseException as exc:
                self._error = exc
            finally:
                if buf is not None and not isinstance(buf, str):
                    self._spare.put(buf)
                self._full.task_done()

    def _line(self, kind: str, fields: dict, reserved: tuple[str, ...] = _RESERVED) -> str:
        if not isinstance(kind, str) or not kind:
            raise ParameterError(f"event kind {kind!r}: expected a non-empty str")
        for key in reserved:
            if key in fields:
                raise ParameterError(f"event field {key!r} = {fields[key]!r}: reserved; expected another name")
        return _dumps({"event": kind, "wall_time": time.time(), **fields}, f"event {kind!r}") + "\n"

    def _write_line(self, line: str, sync: bool = True) -> None:
        with self._events_lock:
            self._events.write(line)
            self._events.flush()
            if sync:
                os.fsync(self._events.fileno())

    def event(self, kind: str, *, wait: bool = True, **fields: Any) -> None:
        """Record a rare event (start, fault, stop) in the side file.

        ``wait=True`` writes and syncs it at once; ``wait=False`` (for a loop that
        must not block on the disk) queues it to the writer thread, which writes
        it after the rows handed over before it.
        """
        if self._closed:
            raise ParameterError(f"flight recorder {str(self._path)!r}: closed; expected an open one")
        line = self._line(kind, fields)
        if wait:
            self._write_line(line)
        else:
            self._full.put((line, 0, False))

    def flush(self) -> None:
        """Hand over the batch in progress and wait until everything is on disk."""
        if self._error is not None:
            raise self._error
        self._hand_over(sync=True)
        self._full.join()
        if self._error is not None:
            raise self._error

    def close(self, **summary: Any) -> None:
        """Write all rows, end the stream and record a ``close`` event: ``summary`` and ``rows``.

        Idempotent; a failure of the writer thread is recorded as ``error``, then raised.
        """
        if self._closed:
            return
        self._line("close", summary, _RESERVED + ("rows",))  # a bad summary leaves the recorder open
        self._closed = True
        if self._error is None:
            self._hand_over(sync=True)
        self._full.put(_STOP)
        self._thread.join()
        error = self._error
        try:
            if error is None:  # after a failed write the stream may end in a torn message: no marker
                self._file.write(_EOS)
                self._file.flush()
                os.fsync(self._file.fileno())
        except OSError as exc:
            error = exc
        finally:
            self._file.close()
        if error is not None:
            summary.setdefault("error", repr(error))
        try:
            self._write_line(self._line("close", {**summary, "rows": self._rows}))
        finally:
            self._events.close()
            self._error = ParameterError(f"flight recorder {str(self._path)!r}: closed; expected an open one")
        if error is not None:
            raise error

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, kind, exc, traceback) -> None:
        if exc is None:
            return self.close()
        try:
            self.close(error=repr(exc))
        except BaseException as err:
            if err is not exc:  # the writer's failure that ended the block is already on its way
                raise


@dataclass(frozen=True, eq=False)
class FlightLog:
    """A flight log read back by :func:`read_log`.

    Attributes
    ----------
    path : Path
        The log file.
    columns : dict of ndarray
        One read-only array of the declared dtype per column, in column order.
    meta : dict
        The ``meta`` given to the :class:`FlightRecorder`.
    events : tuple of dict
        The events in order; a last line torn by a crash is left out.
    complete : bool
        The stream ends with its end-of-stream marker, and a ``close`` event exists.
    truncated : bool
        The stream ends inside a message (a crash mid-write); the rows are the intact prefix.
    """

    path: Path
    columns: dict[str, np.ndarray]
    meta: dict
    events: tuple[dict, ...]
    complete: bool
    truncated: bool

    @property
    def rows(self) -> int:
        """Number of rows."""
        return len(next(iter(self.columns.values())))

    def to_parquet(self, path: str | Path) -> Path:
        """Write the columns to a Parquet file (atomically), the meta in its schema metadata."""
        import pyarrow.parquet as pq

        table = pa.table(self.columns).replace_schema_metadata({_KEY: _header(self.meta)})
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return Path(path)

    @property
    def units(self) -> dict[str, str]:
        """Unit of each column (``''`` for counts and codes), from the log's meta where recorded."""
        known = self.meta.get("units") if isinstance(self.meta.get("units"), dict) else {}
        return {name: str(known.get(name, "")) for name in self.columns}

    def csv_names(self) -> list[str]:
        """Column names with their units, as the CSV export writes them (``t`` -> ``time_s``)."""
        units = self.units
        return [("time" if name == "t" else name) + f"_{units[name]}" if units[name] else name
                for name in self.columns]

    def to_csv(self, path: str | Path) -> Path:
        """Write the columns to a CSV file (atomically), under a header of names with units
        (:meth:`csv_names`: ``time_s, position_rad, force_N, torque_Nm``, ...)."""
        with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(self.csv_names())
            # csv writes str() of a Python float: its shortest repr that reads back exactly
            writer.writerows(zip(*(col.tolist() for col in self.columns.values())))
        return Path(path)

    def summary(self) -> dict[str, Any]:
        """Rows, state, duration (from a ``t`` column), event kinds and the last fault."""
        t = self.columns.get("t")
        faults = [e for e in self.events if e.get("event") == "fault"]
        return {"rows": self.rows, "complete": self.complete, "truncated": self.truncated,
                "duration_s": float(t[-1] - t[0]) if t is not None and t.size else None,
                "events": [e.get("event") for e in self.events], "fault": faults[-1] if faults else None}


def _meta(schema: pa.Schema, path: Path) -> dict:
    """The user meta of one of our logs; ParameterError for any other stream."""
    try:
        doc = json.loads((schema.metadata or {})[_KEY])
    except (KeyError, ValueError):
        doc = None
    ours = isinstance(doc, dict) and doc.get("format") == _FORMAT and len(set(schema.names)) == len(schema)
    if not ours or any(str(f.type) not in _NUMPY for f in schema):
        raise ParameterError(f"{str(path)!r}: schema {schema.names} without our metadata; "
                             "expected a forcekit flight log")
    if doc.get("version") != _VERSION:
        raise ParameterError(f"{str(path)!r}: flight log version {doc.get('version')!r}; expected {_VERSION}")
    return doc.get("meta", {})


def _read_events(path: Path) -> tuple[dict, ...]:
    try:
        *lines, torn = path.read_bytes().split(b"\n")  # torn: empty, or a line cut by a crash
    except FileNotFoundError:
        return ()
    events = []
    for number, line in enumerate(lines, 1):
        try:
            events.append(json.loads(line))
        except ValueError:
            raise ParameterError(f"{str(path)!r} line {number}: {line[:80]!r}; expected a JSON event") from None
    with contextlib.suppress(ValueError):
        events.append(json.loads(torn))
    return tuple(e for e in events if isinstance(e, dict))


def read_log(path: str | Path) -> FlightLog:
    """Read a flight log, also one cut short by a crash.

    Reading stops at the first record batch that is cut short or unreadable;
    the rows before it are returned, with ``truncated`` set.

    Raises
    ------
    ParameterError
        The file does not exist, or holds no readable forcekit flight log schema.
    """
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"flight log {str(path)!r}: no such file; expected an existing log")
    with pa.OSFile(str(path)) as src:
        try:
            reader = pa.ipc.open_stream(src)
        except (pa.ArrowException, OSError):
            raise ParameterError(f"{str(path)!r}: no Arrow IPC stream schema; "
                                 "expected a forcekit flight log") from None
        meta = _meta(reader.schema, path)
        chunks: list[list[np.ndarray]] = [[] for _ in reader.schema]
        end, truncated = src.tell(), False
        while True:
            try:
                batch = reader.read_next_batch()
            except StopIteration:
                break
            except (pa.ArrowException, OSError):
                truncated = True
                break
            for chunk, column in zip(chunks, batch.columns):
                chunk.append(column.to_numpy())
            end = src.tell()
        src.seek(end)
        tail = src.read(len(_EOS) + 1)  # the marker and nothing after it: a clean end
    columns = {}
    for field, chunk in zip(reader.schema, chunks):
        columns[field.name] = np.concatenate(chunk + [np.empty(0, _NUMPY[str(field.type)])])
        columns[field.name].setflags(write=False)
    events = _read_events(_events_path(path))
    complete = tail == _EOS and any(e.get("event") == "close" for e in events)
    return FlightLog(path, columns, meta, events, complete, truncated)
