"""Speed of reading a large CSV data set: ``IODataset.from_csv`` against pyarrow.csv itself.

The case: 500 000 rows of (t, u, y) at 1 kHz, written with every digit
(``%.17g``) by ``IODataset.to_csv`` into a temporary folder (its first line is
the forcekit metadata comment). Three readers of the same file, side by side:

* ``IODataset.from_csv(path)``: forcekit's reader (pyarrow.csv underneath) and the
  checks of ``IODataset.from_arrays`` (uniform time stamps, NaN policy);
* ``pyarrow.csv.read_csv`` of the same bytes after the comment line, each column
  ``to_numpy()``: the baseline (target: forcekit within 2x of it);
* the line-by-line parser (``csv`` module and ``float()``): what forcekit used
  before, and still uses to name the row and column of a cell that is not a number.

Every time is the best of several repeats (``time.perf_counter``, after a warm-up
that also brings the file into the page cache); compare the ratios, taken in the
same process, not the absolute times. Memory: ``py peak MiB`` is the tracemalloc
peak of Python-side allocations (NumPy arrays included, pyarrow's own buffers not)
during one extra, untimed call. Nothing here asserts.

Run:  PYTHONPATH=src python benchmarks/bench_io.py [--rows N] [--skip-python]
"""

from __future__ import annotations

import argparse
import datetime
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import platform
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit.identification import IODataset
from forcekit.identification import _data_files
from _harness import best_of, cpu_name, python_peak, ratio_text, rss_mib  # noqa: E402

console = Console(width=150, highlight=False, markup=False)


def make_file(folder: Path, rows: int) -> Path:
    rng = np.random.default_rng(3)
    u = rng.standard_normal(rows)
    y = np.cumsum(u) * 1e-3 + 1e-4 * rng.standard_normal(rows)
    return IODataset(u, y, 1e-3, input_names=("u",), output_names=("y",)).to_csv(folder / "big.csv")


def forcekit_read(path: Path):
    return IODataset.from_csv(path)


def arrow_read(path: Path):
    data = path.read_bytes()
    body = data[data.index(b"\n") + 1:]                      # after the metadata comment
    table = pacsv.read_csv(pa.BufferReader(body))
    return {name: table.column(name).to_numpy() for name in table.column_names}


def python_read(path: Path):
    meta, header, body = _data_files._csv_head(path, path.read_bytes())
    return _data_files._csv_columns_python(path, header, body)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=500_000)
    parser.add_argument("--skip-python", action="store_true",
                        help="leave out the line-by-line parser (about 8 s per read)")
    args = parser.parse_args()
    console.print(f"forcekit CSV read benchmark, {datetime.datetime.now():%Y-%m-%d %H:%M}")
    console.print(f"machine: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), "
                  f"{cpu_name()}; Python {platform.python_version()}, numpy {np.__version__}, "
                  f"pyarrow {pa.__version__}, forcekit {forcekit.__version__}; "
                  f"pyarrow threads {pa.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        path = make_file(Path(tmp), args.rows)
        size = path.stat().st_size / 2**20
        forcekit_read(path)                                   # warm-up, page cache
        arrow_read(path)
        t_fk, data = best_of(lambda: forcekit_read(path), 5)
        t_pa, cols = best_of(lambda: arrow_read(path), 5)
        np.testing.assert_array_equal(data.y[:, 0], cols["y"])   # the same numbers
        rows = [("IODataset.from_csv", t_fk, python_peak(lambda: forcekit_read(path)),
                 ratio_text(t_pa, t_fk) + " than pyarrow"),
                ("pyarrow.csv.read_csv + to_numpy", t_pa, python_peak(lambda: arrow_read(path)),
                 "baseline")]
        if not args.skip_python:
            t_py, _ = best_of(lambda: python_read(path), 1)
            rows.append(("csv module + float() (before)", t_py, python_peak(lambda: python_read(path)),
                         ratio_text(t_pa, t_py) + " than pyarrow"))
        table = Table(title=f"CSV read: {args.rows} rows x 3 columns ({size:.1f} MiB), target "
                            "IODataset.from_csv within 2x of pyarrow.csv")
        for col in ("reader", "best time s", "py peak MiB", "ratio"):
            table.add_column(col, justify="left" if col in ("reader", "ratio") else "right")
        for name, t, py_peak, ratio in rows:
            table.add_row(name, f"{t:.3f}", f"{py_peak:.1f}", ratio)
        console.print(table)
        console.print(f"forcekit / pyarrow time ratio: {t_fk / t_pa:.2f} (target <= 2); "
                      f"process peak RSS so far {rss_mib():.0f} MiB")


if __name__ == "__main__":
    main()
