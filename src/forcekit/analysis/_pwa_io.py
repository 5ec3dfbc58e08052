"""Piecewise affine systems as mappings and TOML files.

The file format is one ``[system]`` table::

    [system]
    description = "two cells split by x1 = 1"     # optional free text
    state_names = ["x1", "x2"]                    # optional, one per state
    hyperplanes = [[1.0, 0.0, -1.0]]              # optional: rows [h, h0] of h.x + h0 = 0

    [[system.cells]]
    label = "left"                                # optional
    signs = [-1]                                  # side of each hyperplane: s_k (h_k.x + h0_k) >= 0
    A = [[-1.0, 1.0], [-1.0, -1.0]]               # dynamics x' = A x + a
    a = [0.0, 0.0]                                # optional, zeros by default

    [[system.cells]]
    label = "right"
    signs = [1]
    A = [[-2.0, 1.0], [-1.0, -1.0]]
    a = [1.0, 0.0]

With ``hyperplanes`` every cell gives ``signs`` (a cell may also repeat its
``G``/``g``; they must then equal ``signs * hyperplanes``).  Without it, every
cell gives its bounding rows explicitly, ``G = [[...], ...]`` and ``g = [...]``
meaning ``G x + g >= 0`` (an empty ``G`` is the whole space; ``G`` then needs
``n`` columns, so give ``G = []`` only together with ``A``).  Errors name the
key, e.g. ``file.toml: system.cells[1].A``.

References
----------
Johansson 1999 (cell partitions, PWLTOOL).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ._pwa import Cell, PiecewiseAffineSystem, check_magnitude

__all__ = ["load_pwa_system", "system_from_mapping"]

_SYSTEM_KEYS = {"description", "state_names", "hyperplanes", "cells"}
_CELL_KEYS = {"label", "signs", "A", "a", "G", "g"}


def _err(origin: str, key: str, msg: str) -> ParameterError:
    return ParameterError(f"{origin}.{key}: {msg}")


def _matrix(origin: str, key: str, value: Any, *, ncols: int | None = None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _err(origin, key, f"{value!r}: expected a numeric matrix (list of rows)") from None
    if arr.size == 0 and ncols is not None:
        return np.zeros((0, ncols))
    if arr.ndim != 2:
        raise _err(origin, key, f"shape {arr.shape}: expected a matrix (list of rows)")
    if not np.all(np.isfinite(arr)):
        raise _err(origin, key, "expected finite entries")
    check_magnitude(f"{origin}.{key}", arr)
    return arr


def _vector(origin: str, key: str, value: Any, n: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _err(origin, key, f"{value!r}: expected a list of numbers") from None
    if arr.ndim != 1 or arr.shape[0] != n:
        raise _err(origin, key, f"shape {arr.shape}: expected {n} numbers")
    if not np.all(np.isfinite(arr)):
        raise _err(origin, key, "expected finite entries")
    check_magnitude(f"{origin}.{key}", arr)
    return arr


def system_from_mapping(d: Mapping[str, Any], *, origin: str = "system") -> PiecewiseAffineSystem:
    """A :class:`PiecewiseAffineSystem` from the mapping of ``to_dict`` / a ``[system]`` table."""
    if not isinstance(d, Mapping):
        raise ParameterError(f"{origin} = {d!r}: expected a table (mapping)")
    unknown = set(d) - _SYSTEM_KEYS
    if unknown:
        raise _err(origin, sorted(unknown)[0], f"unknown key: expected one of {sorted(_SYSTEM_KEYS)}")
    desc = d.get("description", "")
    if not isinstance(desc, str):
        raise _err(origin, "description", f"{desc!r}: expected a string")
    names = d.get("state_names", [])
    if not isinstance(names, (list, tuple)) or not all(isinstance(s, str) for s in names):
        raise _err(origin, "state_names", f"{names!r}: expected a list of strings")
    cells_in = d.get("cells")
    if not isinstance(cells_in, (list, tuple)) or not cells_in:
        raise _err(origin, "cells", f"{cells_in!r}: expected a nonempty list of cell tables")
    H = None
    if "hyperplanes" in d:
        H = _matrix(origin, "hyperplanes", d["hyperplanes"])
        if H.shape[1] < 2:
            raise _err(origin, "hyperplanes", f"shape {H.shape}: expected rows [h, h0] with h nonempty")
    cells = []
    n = None if H is None else H.shape[1] - 1
    for i, cd in enumerate(cells_in):
        key = f"cells[{i}]"
        if not isinstance(cd, Mapping):
            raise _err(origin, key, f"{cd!r}: expected a table")
        unknown = set(cd) - _CELL_KEYS
        if unknown:
            raise _err(origin, f"{key}.{sorted(unknown)[0]}",
                       f"unknown key: expected one of {sorted(_CELL_KEYS)}")
        if "A" not in cd:
            raise _err(origin, f"{key}.A", "missing: expected the cell's dynamics matrix")
        A = _matrix(origin, f"{key}.A", cd["A"])
        if A.shape[0] != A.shape[1]:
            raise _err(origin, f"{key}.A", f"shape {A.shape}: expected a square matrix")
        if n is None:
            n = A.shape[0]
        if A.shape[0] != n:
            raise _err(origin, f"{key}.A", f"shape {A.shape}: expected ({n}, {n})")
        a = _vector(origin, f"{key}.a", cd["a"], n) if "a" in cd else np.zeros(n)
        label = cd.get("label", "")
        if not isinstance(label, str):
            raise _err(origin, f"{key}.label", f"{label!r}: expected a string")
        if H is not None:
            if "signs" not in cd:
                raise _err(origin, f"{key}.signs", "missing: expected one +1/-1 per hyperplane")
            s = cd["signs"]
            if (not isinstance(s, (list, tuple)) or len(s) != H.shape[0]
                    or not all(not isinstance(k, bool) and k in (1, -1) for k in s)):
                raise _err(origin, f"{key}.signs", f"{s!r}: expected {H.shape[0]} values +1/-1")
            sv = np.array(s, dtype=float)
            G, g = sv[:, None] * H[:, :n], sv * H[:, n]
            for k, want in (("G", G), ("g", g)):
                if k in cd:
                    got = (_matrix(origin, f"{key}.G", cd["G"], ncols=n) if k == "G"
                           else _vector(origin, f"{key}.g", cd["g"], H.shape[0]))
                    if got.shape != want.shape or not np.array_equal(got, want):
                        raise _err(origin, f"{key}.{k}", "does not equal signs * hyperplanes")
        else:
            if "signs" in cd:
                raise _err(origin, f"{key}.signs", "given without hyperplanes: expected G and g")
            if "G" not in cd or "g" not in cd:
                raise _err(origin, f"{key}.{'G' if 'G' not in cd else 'g'}",
                           "missing: expected bounding rows G x + g >= 0 (or hyperplanes and signs)")
            G = _matrix(origin, f"{key}.G", cd["G"], ncols=n)
            if G.shape[1] != n:
                raise _err(origin, f"{key}.G", f"shape {G.shape}: expected {n} columns")
            g = _vector(origin, f"{key}.g", cd["g"], G.shape[0])
        try:
            cells.append(Cell(A=A, a=a, G=G, g=g, label=label))
        except ParameterError as e:
            raise _err(origin, key, str(e)) from None
    try:
        return PiecewiseAffineSystem(cells=tuple(cells), state_names=tuple(names),
                                     description=desc, hyperplanes=H)
    except ParameterError as e:
        raise ParameterError(f"{origin}: {e}") from None


def load_pwa_system(path: str | Path) -> PiecewiseAffineSystem:
    """Read a piecewise affine system from a TOML file.

    The file holds one ``[system]`` table: optional ``description``,
    ``state_names`` and ``hyperplanes`` (rows ``[h, h0]`` of ``h.x + h0 = 0``),
    and a list ``[[system.cells]]``, each with ``A`` (n x n), optional ``a``
    (zeros by default) and ``label``, and either ``signs`` (one +1/-1 per
    hyperplane: the cell ``s_k (h_k.x + h0_k) >= 0``) or explicit bounding
    rows ``G``, ``g`` (the cell ``G x + g >= 0``; used when there are no
    ``hyperplanes``)::

        [system]
        state_names = ["x1", "x2"]
        hyperplanes = [[1.0, 0.0, -1.0]]          # x1 = 1

        [[system.cells]]
        label = "left"
        signs = [-1]                              # x1 <= 1
        A = [[-1.0, 1.0], [-1.0, -1.0]]

        [[system.cells]]
        label = "right"
        signs = [1]                               # x1 >= 1
        A = [[-2.0, 1.0], [-1.0, -1.0]]
        a = [1.0, 0.0]

    :meth:`PiecewiseAffineSystem.to_dict` gives the same table (it also
    repeats ``G`` and ``g``, which must then equal ``signs * hyperplanes``).

    Parameters
    ----------
    path : str or Path
        A TOML file with a ``[system]`` table.

    Returns
    -------
    PiecewiseAffineSystem

    Raises
    ------
    ParameterError
        The file is missing, is not TOML, or a key is malformed (the message
        names the file and the key, e.g. ``system.cells[1].A``).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise ParameterError(f"{path}: cannot read the file ({e.strerror or e})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ParameterError(f"{path}: not a valid TOML file ({e})") from None
    if "system" not in data:
        raise ParameterError(f"{path}: missing table [system]: expected a piecewise affine system")
    extra = set(data) - {"system"}
    if extra:
        raise ParameterError(f"{path}: unknown top-level key {sorted(extra)[0]!r}: expected only [system]")
    return system_from_mapping(data["system"], origin=f"{path}: system")
