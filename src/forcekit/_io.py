"""Atomic file output: write to a temporary file beside the target, then rename.

A crash or a bad input therefore never leaves a half-written file behind.  Also
:func:`json_safe`, the one conversion of results to strict JSON (non-finite
numbers as null) used by the command line and the flight log.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._errors import ScenarioError

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes", "read_toml", "json_safe"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path; on success it replaces ``path``, on error it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # keep the real suffix: writers such as matplotlib pick the format from it
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the file the permissions open() would
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; ScenarioError naming the file (and line/column) otherwise.

    ``what`` names the kind of file in the messages ("scenario", "model", ...).
    """
    import tomllib

    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {what} file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read the {what} file: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: malformed TOML: {exc}") from None


def json_safe(obj: Any, fallback: Callable[[Any], Any] | None = None) -> Any:
    """A copy that ``json.dumps(..., allow_nan=False)`` accepts.

    Mappings become dicts with str keys, tuples and arrays lists, NumPy scalars
    Python ones, dataclasses dicts of their public fields, and non-finite floats
    None (strict JSON has no NaN or inf).  Anything else passes through
    unchanged (``json.dumps`` then rejects it), or through ``fallback`` (e.g. str).
    """
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v, fallback) for k, v in obj.items()}
    if isinstance(obj, (np.ndarray, np.generic)):
        obj = obj.tolist()
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, fallback) for v in obj]
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (str, int, bool)):
        return obj
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_safe({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)
                          if not f.name.startswith("_")}, fallback)
    return obj if fallback is None else fallback(obj)
