"""Atomic file output: write to a temporary file beside the target, then rename.

A crash or a bad input therefore never leaves a half-written file behind.  Also
:func:`json_safe`, the one conversion of results to strict JSON (non-finite
numbers as null) used by the command line and the flight log.

One rule for every output path:

* a FILE given on the command line (``--plot p.png``, ``--csv x.csv``, ``--log
  run.fklog``, ``--store``): its parent folder must exist -- nothing creates it (a
  typo in a folder name is an error, not a new folder at the filesystem root);
* a FOLDER given with ``--out``: created (with its parents) when missing; every
  file is joined under it by :func:`join_under`, which refuses a name that
  would leave it, and :func:`output_folder` also refuses, while it is active,
  any atomic write outside the folder;
* an existing file is replaced only when asked (``--overwrite``), and inside an
  ``--out`` folder only when forcekit wrote it (recorded in the folder's
  ``.forcekit-outputs`` manifest), never a file of someone else;
* an error of an atomic write names the path asked for, not the hidden
  temporary file beside it.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from .errors import ParameterError, ScenarioError

__all__ = ["atomic_path", "atomic_write_text", "atomic_write_bytes", "read_toml", "json_safe",
           "join_under", "output_folder", "check_output_file", "require_parent", "MANIFEST_NAME"]

#: the record, in an ``--out`` folder, of the files forcekit wrote there
MANIFEST_NAME = ".forcekit-outputs"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _named(exc: OSError, path: Path) -> OSError:
    """The same error, naming ``path`` (not the temporary file the system call saw)."""
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path))


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path; on success it replaces ``path``, on error it is removed.

    Missing parent folders are created (the library's writers, e.g.
    ``result.to_csv("runs/a.csv")``); the command line checks a FILE it is given
    first (:func:`check_output_file`: its folder must exist).  Inside an active
    :func:`output_folder` the write is guarded.  An ``OSError`` names ``path``.
    """
    path = Path(path)
    folder = _ACTIVE.get()
    if folder is not None:
        folder.admit(path)
    try:    # an --out folder appears with its first file, not before (errors leave no trace)
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _named(exc, path.parent) from None
    try:
        # keep the real suffix: writers such as matplotlib pick the format from it
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.tmp-", suffix=path.suffix, dir=path.parent)
    except OSError as exc:
        raise _named(exc, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600; give the file the permissions open() would
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except OSError as exc:
        tmp_path.unlink(missing_ok=True)
        if exc.filename is None or Path(os.fsdecode(exc.filename)).name.startswith(f".{path.stem}.tmp-"):
            raise _named(exc, path) from None     # about our temporary file: name the target
        raise
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    if folder is not None:
        folder.record(path)


def join_under(folder: str | Path, name: str | os.PathLike, *, option: str = "--out") -> Path:
    """``folder / name``, refusing a ``name`` that is absolute or leaves ``folder``.

    Raises
    ------
    ParameterError
        ``name`` is empty, absolute, or resolves outside ``folder`` (``..``, a link).
    """
    folder = Path(folder)
    text = os.fspath(name)
    if not text or Path(text).is_absolute() or Path(text).drive:
        raise ParameterError(f"output name {text!r}: expected a relative file name under {option} {folder}")
    target = folder / text
    if not _inside(target, folder):
        raise ParameterError(f"output name {text!r}: leaves {option} {folder} (it would write "
                             f"{os.path.normpath(target.resolve())}); expected a name inside it")
    return target


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def check_output_file(path: str | Path, *, option: str, overwrite: bool = False) -> Path:
    """Check a FILE output the user named: its folder exists; it is new unless ``overwrite``.

    Raises
    ------
    ParameterError
        The parent folder is missing, the path is a folder, or the file exists and
        ``overwrite`` is false; the message names ``option`` and the path.
    """
    path = Path(path)
    if path.is_dir():
        raise ParameterError(f"{option} {path}: is a folder; expected a file name")
    require_parent(path, option=option)
    if path.exists() and not overwrite:
        raise ParameterError(f"{option} {path}: exists; pass --overwrite to replace it")
    return path


def require_parent(path: Path, *, option: str) -> None:
    """ParameterError naming ``option`` unless the folder of the FILE ``path`` exists."""
    if not path.parent.is_dir():
        raise ParameterError(f"{option} {path}: folder {path.parent} does not exist (create it "
                             "first: an output file's folder is not created)")


class _OutFolder:
    """The --out folder of one command: where its writes may go, and what they may replace."""

    def __init__(self, folder: Path, option: str, overwrite: bool) -> None:
        self.folder, self.option, self.overwrite = folder, option, overwrite
        self.manifest = folder / MANIFEST_NAME
        try:
            names = json.loads(self.manifest.read_text(encoding="utf-8"))["files"]
            self.known = {str(n) for n in names}
        except (OSError, ValueError, KeyError, TypeError):
            self.known = set()
        self.written: set[str] = set()

    def _name(self, path: Path) -> str:
        return path.resolve().relative_to(self.folder.resolve()).as_posix()

    def admit(self, path: Path) -> None:
        if not _inside(path, self.folder):
            raise ParameterError(f"{path}: outside {self.option} {self.folder}; forcekit writes only "
                                 "inside the folder it is given")
        name = self._name(path)
        if path.exists() and name not in self.written:
            if not self.overwrite:
                raise ParameterError(f"{self.option} {self.folder}: {name} exists; pass --overwrite "
                                     "to replace forcekit's earlier output")
            if name not in self.known:
                raise ParameterError(f"{self.option} {self.folder}: {name} exists and forcekit did not "
                                     f"write it (not in {MANIFEST_NAME}); it is not replaced: move it "
                                     f"away or choose another {self.option}")

    def record(self, path: Path) -> None:
        self.written.add(self._name(path))

    def save(self) -> None:
        if not self.written:
            return
        # called after the guard is released, so this write is not itself guarded
        atomic_write_text(self.manifest, json.dumps({"files": sorted(self.known | self.written)},
                                                    indent=1) + "\n")


_ACTIVE: contextvars.ContextVar[_OutFolder | None] = contextvars.ContextVar("forcekit_out", default=None)


@contextlib.contextmanager
def output_folder(folder: str | Path, *, option: str = "--out", overwrite: bool = False,
                  names: Iterable[str] = ()) -> Iterator[Path]:
    """Guard every atomic write made inside the block to ``folder`` (created by the first).

    While active, :func:`atomic_path` refuses a path outside ``folder``, refuses
    to replace an existing file unless ``overwrite`` (and then only one recorded
    in the folder's manifest as forcekit's), and records what it writes.
    ``names`` (relative) are checked up front, before any work is spent.

    Raises
    ------
    ParameterError
        ``folder`` is a file, a name leaves it, or an existing file may not be replaced.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ParameterError(f"{option} {folder}: is a file; expected a folder")
    guard = _OutFolder(folder, option, overwrite)
    for name in names:
        guard.admit(join_under(folder, name, option=option))
    token = _ACTIVE.set(guard)
    try:
        yield folder
    finally:
        _ACTIVE.reset(token)
        with contextlib.suppress(OSError):   # a lost record only makes --overwrite stricter
            guard.save()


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
    np = sys.modules.get("numpy")     # an array exists only if NumPy is loaded: no import here
    if np is not None and isinstance(obj, (np.ndarray, np.generic)):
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
