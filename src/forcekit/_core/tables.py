"""Named columns (units in the names) to CSV, Parquet and pandas, written atomically.

Every result with a ``columns()`` method exports through these three functions, so
the files of a one-joint run, a sweep and the 2-D arm agree in format: CSV with a
header row and 17 significant digits (a float survives the round trip), Parquet
with the result's metadata as JSON under the schema key ``forcekit``, and a
:class:`pandas.DataFrame` with the same metadata in ``DataFrame.attrs``.
pandas is optional (``pip install 'forcekit[pandas]'``) and imported only here.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .io import atomic_path, json_safe

__all__ = ["write_csv", "write_parquet", "to_pandas", "require_pandas"]


def write_csv(path: str | Path, columns: dict[str, np.ndarray]) -> Path:
    """Write equal-length columns to a CSV file (atomically); returns the path."""
    data = np.column_stack([np.asarray(c, dtype=float) for c in columns.values()])
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")
    return Path(path)


def write_parquet(path: str | Path, columns: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write columns to a Parquet file (atomically), ``meta`` as JSON in the schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({name: np.asarray(c) for name, c in columns.items()})
    table = table.replace_schema_metadata({b"forcekit": json.dumps(json_safe(meta, repr)).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def require_pandas():
    """The pandas module, or an ImportError saying how to install it."""
    try:
        import pandas
    except ImportError:
        raise ImportError(
            "to_pandas() needs pandas, an optional dependency of forcekit: install it with "
            "pip install 'forcekit[pandas]' (or use to_csv / to_parquet, which need nothing more)"
        ) from None
    return pandas


def to_pandas(columns: dict[str, np.ndarray], meta: dict[str, Any]):
    """A :class:`pandas.DataFrame` of the columns (copies), ``meta`` in ``attrs``."""
    pd = require_pandas()
    frame = pd.DataFrame({name: np.array(c) for name, c in columns.items()})
    frame.attrs.update(meta)
    return frame
