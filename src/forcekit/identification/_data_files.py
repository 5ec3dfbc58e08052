"""Input-output data sets from files and back: CSV, Parquet, MATLAB ``.mat``, text.

The bodies of the :class:`~forcekit.identification.IODataset` readers
``from_csv``, ``from_parquet``, ``from_mat`` and ``from_text`` and of its
writers ``to_csv``, ``to_parquet`` and ``to_mat``; those methods carry the
parameters and errors and delegate here.  Every reader ends in
:meth:`IODataset.from_arrays`, which checks the time stamps for uniform
sampling and repairs gaps (``nan_policy``).  A file written by forcekit keeps
the labels, units and Ts as JSON under the key ``forcekit.iodataset`` (a
leading ``#`` comment in CSV, the schema metadata in Parquet); the readers take
the channel roles from it when ``input``/``output`` are omitted.

References
----------
A. Janot, M. Gautier, M. Brunot, "Data set and reference models of EMPS",
Workshop on Nonlinear System Identification Benchmarks, 2019 (the .mat layout).
B. De Moor (ed.), DaISy: Database for the Identification of Systems, KU Leuven,
entry 96-009 (flexible robot arm; the plain text layout).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._core.errors import ParameterError, ScenarioError
from .._core.io import atomic_path

if TYPE_CHECKING:
    from ._data import IODataset

__all__ = ["read_csv", "read_parquet", "read_mat", "read_text", "write_csv", "write_parquet",
           "write_mat"]

_META_KEY = "forcekit.iodataset"      # Parquet schema metadata / CSV comment tag


# ------------------------------------------------------------------ readers
def read_csv(cls: type[IODataset], path: str | Path, *, input: str | Sequence[str] | None,
             output: str | Sequence[str] | None, time: str | None, Ts: float | None,
             input_scale: float | Sequence[float], kwargs: dict[str, Any]) -> IODataset:
    """Body of :meth:`IODataset.from_csv` (parameters and errors there).

    The numbers are parsed by ``pyarrow.csv`` (multi-threaded, ~20x the ``csv``
    module); a file it refuses (a ragged row, a cell that is not a number, spaces
    around a number) is read again by the line-by-line parser, which accepts
    what ``float()`` accepts and names the row and column of what it does not.
    """
    path = Path(path)
    # numbers that pyarrow parses are ASCII: only the header and the slow path decode
    data = _read_bytes(path, "CSV")
    meta, header, body = _csv_head(path, data)
    try:
        columns = _csv_columns_arrow(header, body)
    except _ArrowRefused:
        columns = _csv_columns_python(path, header, body)
    return _from_columns(cls, path, "column", columns, input, output, time, Ts, input_scale,
                         meta, kwargs)


class _ArrowRefused(Exception):
    """pyarrow.csv did not parse the body: the exact parser says why (or reads it)."""


_COMMENT_OR_BLANK = re.compile(rb"(?m)^[ \t]*(?:#[^\n]*)?\r?(?:\n|\Z)")


def _csv_head(path: Path, data: bytes) -> tuple[dict[str, Any], list[str], bytes]:
    """(forcekit metadata, header names, the bytes after the header line)."""
    meta: dict[str, Any] = {}
    pos = 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        end = len(data) if end < 0 else end + 1
        line = _decode(path, "CSV", data[pos:end])
        stripped = line.strip()
        if stripped.startswith("#"):
            if stripped.startswith(f"# {_META_KEY}:"):
                meta = _parse_meta(path, stripped.split(":", 1)[1])
        elif stripped:
            header = [h.strip() for h in next(csv.reader([line]))]
            return meta, header, data[end:]
        pos = end
    raise ScenarioError(f"{path}: no header row: expected a CSV file with named columns")


def _csv_columns_arrow(header: list[str], body: bytes) -> dict[str, np.ndarray]:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    if b"#" in body:
        body = _COMMENT_OR_BLANK.sub(b"", body)          # comment lines after the header
    names = [f"c{i}" for i in range(len(header))]       # the header may repeat a name
    try:
        table = pacsv.read_csv(
            pa.BufferReader(body),
            read_options=pacsv.ReadOptions(column_names=names),
            parse_options=pacsv.ParseOptions(ignore_empty_lines=True),
            convert_options=pacsv.ConvertOptions(column_types={n: pa.float64() for n in names},
                                                 null_values=[""], strings_can_be_null=False,
                                                 quoted_strings_can_be_null=True))
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        raise _ArrowRefused from None
    # a later column of the same name wins, as in the line-by-line parser
    return {col: table.column(i).to_numpy() for i, col in enumerate(header)}


def _csv_columns_python(path: Path, header: list[str], body: bytes) -> dict[str, np.ndarray]:
    lines = [line for line in _decode(path, "CSV", body).splitlines()
             if line.strip() and not line.strip().startswith("#")]
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    for r, row in enumerate(rows):
        if len(row) != len(header):
            raise ScenarioError(f"{path}: data row {r + 1} has {len(row)} cells: "
                                f"expected {len(header)} (one per header column {header})")
    columns: dict[str, np.ndarray] = {}
    for c, col in enumerate(header):
        vals = np.empty(len(rows))
        for r, row in enumerate(rows):
            cell = row[c].strip()
            try:
                vals[r] = float(cell) if cell else math.nan
            except ValueError:
                raise ScenarioError(f"{path}: data row {r + 1}, column {col!r}: {cell!r:.40} "
                                    "is not a number") from None
        columns[col] = vals
    return columns


def read_parquet(cls: type[IODataset], path: str | Path, *,
                 input: str | Sequence[str] | None, output: str | Sequence[str] | None,
                 time: str | None, Ts: float | None, input_scale: float | Sequence[float],
                 kwargs: dict[str, Any]) -> IODataset:
    """Body of :meth:`IODataset.from_parquet` (parameters and errors there)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such Parquet file")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise ScenarioError(f"{path}: not a readable Parquet file ({exc})") from None
    raw = (table.schema.metadata or {}).get(_META_KEY.encode())
    meta = _parse_meta(path, raw.decode()) if raw else {}
    columns: dict[str, np.ndarray] = {}
    for col in table.column_names:
        columns[col] = table.column(col)   # converted lazily (only the columns used)
    return _from_columns(cls, path, "column", columns, input, output, time, Ts, input_scale,
                         meta, kwargs)


def read_mat(cls: type[IODataset], path: str | Path, *, input: str | Sequence[str],
             output: str | Sequence[str], time: str | None, Ts: float | None,
             input_scale: float | str | Sequence[float | str],
             kwargs: dict[str, Any]) -> IODataset:
    """Body of :meth:`IODataset.from_mat` (parameters and errors there)."""
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such .mat file")
    try:
        content = scipy.io.loadmat(path)
    except NotImplementedError:
        raise ScenarioError(f"{path}: a MATLAB v7.3 (HDF5) file, which scipy.io.loadmat "
                            "cannot read: expected a file saved with -v7 or older") from None
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError, ...
        raise ScenarioError(f"{path}: not a MATLAB .mat file ({type(exc).__name__}: {exc})") \
            from None
    variables = {k: v for k, v in content.items() if not k.startswith("__")}
    names = list(_as_names("input", input)) if input is not None else []
    many = isinstance(input_scale, (list, tuple))
    scales = input_scale if many else [input_scale] * len(names)
    resolved = []
    for s in scales:
        if isinstance(s, str):
            if s not in variables:
                raise ScenarioError(f"{path}: no variable {s!r} (input_scale); variables "
                                    f"present: {', '.join(sorted(variables)) or 'none'}")
            arr = _numeric(path, "variable", s, variables[s])
            if arr.size != 1:
                raise ScenarioError(f"{path}: variable {s!r} (input_scale) has shape "
                                    f"{np.shape(variables[s])}: expected a scalar")
            resolved.append(float(arr.reshape(-1)[0]))
        else:
            resolved.append(s)
    scale_arg = resolved if many else \
        (resolved[0] if resolved else 1.0)
    return _from_columns(cls, path, "variable", variables, input, output, time, Ts, scale_arg,
                         {}, kwargs)


def read_text(cls: type[IODataset], path: str | Path, *,
              columns: tuple[int | Sequence[int], int | Sequence[int]], Ts: float | None,
              time: int | None, input_scale: float | Sequence[float],
              kwargs: dict[str, Any]) -> IODataset:
    """Body of :meth:`IODataset.from_text` (parameters and errors there)."""
    path = Path(path)
    text = _read_text(path, "text")
    rows = []
    for n, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s[0] in "#%":
            continue
        cells = s.replace(",", " ").split()
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise ScenarioError(f"{path}: line {n}: {s!r:.60} is not a row of "
                                "numbers") from None
        if len(rows[-1]) != len(rows[0]):
            raise ScenarioError(f"{path}: line {n} has {len(rows[-1])} numbers: expected "
                                f"{len(rows[0])} like the first row")
    if not rows:
        raise ScenarioError(f"{path}: no rows of numbers")
    table = np.array(rows)
    try:
        cin, cout = columns
    except (TypeError, ValueError):
        raise ParameterError(f"columns = {columns!r}: expected (input column(s), output "
                             "column(s))") from None
    picked = {}
    for role, idx in (("input", cin), ("output", cout), ("time", time)):
        if idx is None:
            continue
        for i in np.atleast_1d(idx):
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or \
                    not 0 <= i < table.shape[1]:
                raise ScenarioError(f"{path}: {role} column {i} does not exist: the file "
                                    f"has {table.shape[1]} columns (0-based indices)")
        picked[role] = table[:, np.atleast_1d(idx)]
    u = picked["input"] * np.asarray(input_scale, dtype=float)
    t = picked["time"][:, 0] if time is not None else None
    kwargs.setdefault("name", path.name)
    return cls.from_arrays(u, picked["output"], Ts, t=t, **kwargs)


def _from_columns(cls: type[IODataset], path: Path, kind: str, columns: dict[str, Any], input,
                  output, time, Ts, input_scale, meta: dict[str, Any],
                  kwargs: dict[str, Any]) -> IODataset:
    if input is None or output is None:
        if not meta:
            raise ParameterError(f"{path}: input and output {kind}s are required (the file "
                                 "carries no forcekit labels)")
        input = meta["inputs"] if input is None else input
        output = meta["outputs"] if output is None else output
        if time is None and Ts is None:
            time = meta.get("time")
        if "name" in meta:
            kwargs.setdefault("name", meta["name"])
    in_names, out_names = _as_names("input", input), _as_names("output", output)
    if meta:
        _labels_from_meta(meta, in_names, out_names, kwargs)

    def get(col: str) -> np.ndarray:
        if col not in columns:
            raise ScenarioError(f"{path}: no {kind} {col!r}; {kind}s present: "
                                f"{', '.join(sorted(columns)) or 'none'}")
        return _numeric(path, kind, col, columns[col])

    u = [get(c) for c in in_names]
    y = [get(c) for c in out_names]
    t = get(time) if time is not None else None
    lengths = {c: a.size for c, a in zip((*in_names, *out_names), (*u, *y))}
    if t is not None:
        lengths[time] = t.size
    if len(set(lengths.values())) > 1:
        raise ParameterError(f"{path}: the {kind}s have different lengths {lengths}: "
                             "expected one sample per row for every channel")
    scale = np.asarray(input_scale, dtype=float)
    if scale.ndim > 1 or (scale.ndim == 1 and scale.size != len(u)):
        raise ParameterError(f"input_scale = {input_scale!r}: expected one number or one "
                             f"per input ({len(u)})")
    kwargs.setdefault("input_names", in_names)
    kwargs.setdefault("output_names", out_names)
    kwargs.setdefault("name", path.name)
    return cls.from_arrays(np.column_stack(u) * scale, np.column_stack(y), Ts, t=t, **kwargs)


def _labels_from_meta(meta: dict[str, Any], in_names: tuple[str, ...],
                      out_names: tuple[str, ...], kwargs: dict[str, Any]) -> None:
    """The labels and units forcekit wrote for the chosen columns (a subset of the file's
    channels, such as one of several outputs, keeps its own), where the file names them all."""
    columns = [*meta.get("inputs", ()), *meta.get("outputs", ())]
    labels: dict[str, dict[str, Any]] = {}
    names = [*meta.get("input_names", meta.get("inputs", ())),
             *meta.get("output_names", meta.get("outputs", ()))]
    units = [*meta.get("input_units", ()), *meta.get("output_units", ())]
    if len(names) == len(columns):
        labels["names"] = dict(zip(columns, names))
    if len(units) == len(columns):
        labels["units"] = dict(zip(columns, units))
    for role, chosen in (("input", in_names), ("output", out_names)):
        for kind in ("names", "units"):
            table = labels.get(kind, {})
            if all(c in table for c in chosen):
                kwargs.setdefault(f"{role}_{kind}", tuple(str(table[c]) for c in chosen))


def _as_names(role: str, value: Any) -> tuple[str, ...]:
    names = (value,) if isinstance(value, str) else tuple(value)
    if not names or not all(isinstance(n, str) for n in names):
        raise ParameterError(f"{role} = {value!r}: expected a name or a list of names")
    return names


def _read_bytes(path: Path, what: str) -> bytes:
    """The file's bytes without a UTF-8 byte-order mark (refused if binary; the caller
    decodes them, :func:`_read_text`, or hands them to a parser that does)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {what} file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the {what} file: {exc}") from None
    if b"\x00" in data[:4096]:
        raise ScenarioError(f"{path}: a binary file: expected a {what} file")
    return data[3:] if data.startswith(b"\xef\xbb\xbf") else data


def _decode(path: Path, what: str, data: bytes) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 {what} file ({exc})") from None


def _read_text(path: Path, what: str) -> str:
    return _decode(path, what, _read_bytes(path, what))


def _parse_meta(path: Path, text: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"{path}: malformed {_META_KEY} metadata: {exc}") from None
    if not isinstance(meta, dict) or not {"inputs", "outputs"} <= set(meta):
        raise ScenarioError(f"{path}: {_META_KEY} metadata without 'inputs' and 'outputs'")
    return meta


def _numeric(path: Path, kind: str, name: str, value: Any) -> np.ndarray:
    """A column or variable as a 1-D float array (vectors only)."""
    if hasattr(value, "to_numpy") and not isinstance(value, np.ndarray):   # pyarrow column
        try:
            value = value.to_numpy()
        except Exception as exc:
            raise ScenarioError(f"{path}: {kind} {name!r} is not numeric ({exc})") from None
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ScenarioError(f"{path}: {kind} {name!r} holds {arr.dtype} data: expected numbers")
    arr = arr.astype(float)
    if arr.ndim > 1 and sum(s > 1 for s in arr.shape) > 1:
        raise ScenarioError(f"{path}: {kind} {name!r} has shape {arr.shape}: expected a vector")
    return arr.reshape(-1)


# ------------------------------------------------------------------ writers
def _columns_for_writing(data: IODataset, time_column: str) -> list[tuple[str, np.ndarray]]:
    names = [time_column, *data.input_names, *data.output_names]
    if len(set(names)) != len(names):
        raise ParameterError(f"column names {names}: expected unique names (rename the "
                             "channels or choose another time_column)")
    return list(zip(names, [data.t, *data.u.T, *data.y.T]))


def _meta(data: IODataset, time_column: str) -> str:
    return json.dumps({"Ts": data.Ts, "time": time_column, "inputs": list(data.input_names),
                       "outputs": list(data.output_names),
                       "input_names": list(data.input_names),
                       "output_names": list(data.output_names),
                       "input_units": list(data.input_units),
                       "output_units": list(data.output_units), "name": data.name})


def write_csv(data: IODataset, path: str | Path, *, time_column: str) -> Path:
    """Body of :meth:`IODataset.to_csv`."""
    cols = _columns_for_writing(data, time_column)
    buf = io.StringIO()
    buf.write(f"# {_META_KEY}: {_meta(data, time_column)}\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([c for c, _ in cols])
    rows = np.column_stack([a for _, a in cols])
    writer.writerows([[f"{x:.17g}" for x in row] for row in rows])
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    return Path(path)


def write_parquet(data: IODataset, path: str | Path, *, time_column: str) -> Path:
    """Body of :meth:`IODataset.to_parquet`."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = _columns_for_writing(data, time_column)
    table = pa.table({c: pa.array(a) for c, a in cols})
    table = table.replace_schema_metadata({_META_KEY: _meta(data, time_column)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def write_mat(data: IODataset, path: str | Path, *, time_column: str) -> Path:
    """Body of :meth:`IODataset.to_mat`."""
    import scipy.io

    cols = _columns_for_writing(data, time_column)
    if "Ts" in (c for c, _ in cols):
        raise ParameterError("a channel is named 'Ts': expected that name free for the "
                             "sample time variable")
    content = {c: np.asarray(a).reshape(-1, 1) for c, a in cols}
    content["Ts"] = np.array([[data.Ts]])
    with atomic_path(path) as tmp:
        scipy.io.savemat(tmp, content)
    return Path(path)
