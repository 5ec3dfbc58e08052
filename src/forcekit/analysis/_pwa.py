"""Piecewise affine systems: polyhedral cells with affine dynamics.

A piecewise affine (PWA) system is a finite set of cells

    X_i = {x : G_i x + g_i >= 0},     x' = A_i x + a_i   for x in X_i,

closed polyhedra with disjoint interiors.  Stability is analysed about the
origin, so a system built for analysis has its equilibrium there: every cell
that contains the origin has a_i = 0.  A partition made by an arrangement of
hyperplanes ``h_k . x + h0_k = 0`` keeps them (``hyperplanes``) and each cell is
the set of points on given sides of them (a sign vector); this is the form of
PWLTOOL's ``addhp``/``addhcell`` and lets the Lyapunov analysis build its
continuity matrices directly.

References
----------
M. Johansson, *Piecewise linear control systems*, PhD thesis, Lund Institute of
Technology, 1999 (cells, cell partitions, the PWLTOOL toolbox);
M. Johansson and A. Rantzer, "Computation of piecewise quadratic Lyapunov
functions for hybrid systems", IEEE Trans. Automatic Control 43(4), 1998.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from . import _polyhedra as poly

__all__ = ["Cell", "PiecewiseAffineSystem"]

#: |g_k| <= ORIGIN_RTOL |G_k| counts as a hyperplane through the origin.
ORIGIN_RTOL = 1e-12
#: Membership tolerance of cell_of (relative to |G_k| |x| + |g_k|).
MEMBER_RTOL = 1e-10
#: Largest number of hyperplanes for which from_hyperplanes checks that every
#: nonempty cell of the arrangement has dynamics (2^p small LPs).
COVERAGE_MAX_HYPERPLANES = 8
#: Largest |entry| of A, a, G, g and the hyperplanes.  The LMIs multiply entries
#: (A^T P, Kronecker products, norms of squares): beyond this they leave the range
#: where double precision and the solvers' tolerances mean anything (1e300 squared
#: overflows).  Rescale the states or the time unit for larger values.
MAX_MAGNITUDE = 1e15


def check_magnitude(name: str, arr: np.ndarray) -> None:
    """ParameterError naming the first entry of ``arr`` with ``|x| > MAX_MAGNITUDE``."""
    big = np.argwhere(np.abs(arr) > MAX_MAGNITUDE)
    if big.size:
        idx = "".join(f"[{int(k)}]" for k in big[0])
        raise ParameterError(f"{name}{idx} = {float(arr[tuple(big[0])]):.6g}: expected "
                             f"|entry| <= {MAX_MAGNITUDE:g} (rescale the states or the time unit)")


def _array(name: str, value: Any) -> np.ndarray:
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected a numeric array") from None


def _vector(name: str, value: Any, n: int) -> np.ndarray:
    """A finite float vector of length n (read-only copy)."""
    arr = _array(name, value)
    if arr.ndim != 1 or arr.shape[0] != n:
        raise ParameterError(f"{name}: shape {arr.shape}: expected a vector of length {n}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} = {arr.tolist()!r}: expected finite entries")
    arr.setflags(write=False)
    return arr


def _rows(name: str, value: Any, n: int) -> np.ndarray:
    """A finite (m, n) matrix; an empty input gives shape (0, n)."""
    arr = _array(name, value)
    if arr.size == 0:
        out = np.zeros((0, n))
        out.setflags(write=False)
        return out
    return v.matrix(name, arr, (None, n))


@dataclass(frozen=True, eq=False)
class Cell:
    """One cell ``{x : G x + g >= 0}`` with dynamics ``x' = A x + a``.

    Parameters
    ----------
    A : ndarray (n, n)
    a : ndarray (n,)
    G : ndarray (m, n)
        Bounding rows (each with a nonzero normal); ``m = 0`` is the whole space.
    g : ndarray (m,)
    label : str
        Name used in reports (e.g. ``"contact"``).

    References
    ----------
    Johansson 1999 (cells and their descriptions).
    """

    A: np.ndarray
    a: np.ndarray
    G: np.ndarray
    g: np.ndarray
    label: str = ""

    def __post_init__(self) -> None:
        A = v.matrix("Cell.A", self.A, (None, None))
        if A.shape[0] != A.shape[1]:
            raise ParameterError(f"Cell.A: shape {A.shape}: expected a square matrix")
        n = A.shape[0]
        if n == 0:
            raise ParameterError("Cell.A: shape (0, 0): expected at least one state")
        a = _vector("Cell.a", self.a, n)
        G = _rows("Cell.G", self.G, n)
        g = _vector("Cell.g", self.g, G.shape[0]) if G.shape[0] else np.zeros(0)
        if not G.shape[0] and _array("Cell.g", self.g).size:
            raise ParameterError(f"Cell.g: {_array('Cell.g', self.g).size} entries: expected 0 like G")
        if G.shape[0]:
            zero = np.flatnonzero(~np.any(G != 0.0, axis=1))
            if zero.size:
                raise ParameterError(f"Cell.G row {int(zero[0])} = 0: expected a nonzero normal")
        if not isinstance(self.label, str):
            raise ParameterError(f"Cell.label = {self.label!r}: expected a str")
        for name, val in (("A", A), ("a", a), ("G", G), ("g", g)):
            check_magnitude(f"Cell.{name}", val)
        for name, val in (("A", A), ("a", a), ("G", G), ("g", g)):
            val = np.array(val, dtype=float)
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def contains_origin(self) -> bool:
        """True if the origin lies in the (closed) cell."""
        norms = np.linalg.norm(self.G, axis=1)
        return bool(np.all(self.g >= -ORIGIN_RTOL * norms))

    @property
    def homogeneous_rows(self) -> np.ndarray:
        """Boolean mask of the rows whose hyperplane passes through the origin."""
        return np.abs(self.g) <= ORIGIN_RTOL * np.linalg.norm(self.G, axis=1)

    def contains(self, x: np.ndarray) -> np.ndarray:
        """Membership of the rows of ``x`` (N, n), with a small relative tolerance."""
        x = np.atleast_2d(x)
        r = x @ self.G.T + self.g
        tol = MEMBER_RTOL * (np.abs(x) @ np.abs(self.G).T + np.abs(self.g) + 1e-300)
        return np.all(r >= -tol, axis=1)

    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-friendly mapping (nested lists)."""
        return {"label": self.label, "A": self.A.tolist(), "a": self.a.tolist(),
                "G": self.G.tolist(), "g": self.g.tolist()}


def _signs_against(cell: Cell, H: np.ndarray) -> np.ndarray | None:
    """The sign vector s with G = s H[:, :n], g = s H[:, n] (rows in order), or None."""
    if cell.G.shape[0] != H.shape[0]:
        return None
    s = np.empty(H.shape[0])
    for k in range(H.shape[0]):
        row = np.append(cell.G[k], cell.g[k])
        if np.array_equal(row, H[k]):
            s[k] = 1.0
        elif np.array_equal(row, -H[k]):
            s[k] = -1.0
        else:
            return None
    return s


@dataclass(frozen=True, eq=False)
class PiecewiseAffineSystem:
    """Cells with affine dynamics, ``x' = A_i x + a_i`` on ``G_i x + g_i >= 0``.

    Parameters
    ----------
    cells : tuple of Cell
        Nonempty, with disjoint interiors (checked with small LPs).
    state_names : tuple of str
        Empty or one name per state.
    description : str
        Free text (e.g. the equation the system reproduces).
    hyperplanes : ndarray (p, n+1), optional
        Rows ``[h, h0]`` of an arrangement; then every cell's rows must be
        ``s_k [h_k, h0_k]`` for a sign vector s (see :meth:`from_hyperplanes`).

    Raises
    ------
    ParameterError
        Mismatched sizes, non-finite entries, an empty cell, overlapping cells,
        or cells that do not match the hyperplanes.

    References
    ----------
    Johansson 1999; Johansson and Rantzer 1998.
    """

    cells: tuple[Cell, ...]
    state_names: tuple[str, ...] = ()
    description: str = ""
    hyperplanes: np.ndarray | None = None

    def __post_init__(self) -> None:
        try:
            cells = tuple(self.cells)
        except TypeError:
            raise ParameterError(f"cells = {self.cells!r}: expected a sequence of Cell") from None
        if not cells:
            raise ParameterError("cells = (): expected at least one cell")
        for i, c in enumerate(cells):
            if not isinstance(c, Cell):
                raise ParameterError(f"cells[{i}] = {c!r}: expected a Cell")
        n = cells[0].n
        for i, c in enumerate(cells):
            if c.n != n:
                raise ParameterError(f"cells[{i}].A: {c.n} states: expected {n} like cells[0]")
        names = tuple(self.state_names)
        if names and (len(names) != n or not all(isinstance(s, str) for s in names)):
            raise ParameterError(f"state_names = {names!r}: expected {n} strings (or none)")
        if not isinstance(self.description, str):
            raise ParameterError(f"description = {self.description!r}: expected a str")
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "state_names", names)
        signs = None
        if self.hyperplanes is not None:
            H = v.matrix("hyperplanes", self.hyperplanes, (None, n + 1))
            check_magnitude("hyperplanes", H)
            if not np.all(np.any(H[:, :n] != 0.0, axis=1)):
                raise ParameterError("hyperplanes: a row has a zero normal h: expected h != 0")
            object.__setattr__(self, "hyperplanes", H)
            signs = []
            for i, c in enumerate(cells):
                s = _signs_against(c, H)
                if s is None:
                    raise ParameterError(f"cells[{i}]: G, g are not s * hyperplanes for a sign "
                                         "vector s of +-1 (one row per hyperplane, in order)")
                signs.append(s)
            signs = np.array(signs, dtype=int).reshape(len(cells), H.shape[0])
            signs.setflags(write=False)
        object.__setattr__(self, "_signs", signs)
        self._check_partition()

    # --- validation ---------------------------------------------------------
    def _check_partition(self) -> None:
        for i, c in enumerate(self.cells):
            if poly.interior_ball(c.G, c.g)[0] <= poly.RADIUS_TOL:
                raise ParameterError(f"cells[{i}] ({c.label or 'unlabelled'}): the cell "
                                     "{x : G x + g >= 0} is empty (no interior): expected a "
                                     "full-dimensional cell")
        rows = [np.hstack([c.G, c.g[:, None]]) / np.linalg.norm(c.G, axis=1)[:, None]
                if c.G.shape[0] else np.zeros((0, self.n + 1)) for c in self.cells]
        for i, j in itertools.combinations(range(len(self.cells)), 2):
            if self._signs is not None and np.any(self._signs[i] != self._signs[j]):
                continue  # different sides of some hyperplane
            if rows[i].size and rows[j].size:
                d = np.linalg.norm(rows[i][:, None, :] + rows[j][None, :, :], axis=2)
                if np.any(d <= 1e-12):
                    continue  # opposite sides of a shared hyperplane
            ci, cj = self.cells[i], self.cells[j]
            r = poly.interior_ball(np.vstack([ci.G, cj.G]), np.concatenate([ci.g, cj.g]))[0]
            if r > poly.RADIUS_TOL:
                raise ParameterError(f"cells[{i}] and cells[{j}] overlap (their intersection has "
                                     "an interior): expected cells with disjoint interiors")

    # --- construction -------------------------------------------------------
    @classmethod
    def from_hyperplanes(cls, hyperplanes: Any, dynamics: Mapping[tuple, Any], *,
                         state_names: Sequence[str] = (), description: str = "",
                         labels: Mapping[tuple, str] | None = None) -> PiecewiseAffineSystem:
        """Cells of a hyperplane arrangement, as PWLTOOL's ``addhp``/``addhcell``.

        Parameters
        ----------
        hyperplanes : array (p, n+1)
            Rows ``[h, h0]``: the hyperplane ``h . x + h0 = 0``.
        dynamics : mapping
            Sign vector (tuple of p values +1/-1: the cell where ``s_k (h_k . x +
            h0_k) >= 0``) to ``(A, a)`` or just ``A`` (then ``a = 0``).  Every
            nonempty cell of the arrangement needs an entry (checked for
            ``p <= COVERAGE_MAX_HYPERPLANES``).
        state_names, description
            As for the class.
        labels : mapping, optional
            Sign vector to cell label (default: the signs as text).

        References
        ----------
        Johansson 1999 (PWLTOOL: ``addhp``, ``addhcell``); Henriksson 2000, Appendix B.3.
        """
        H = v.matrix("hyperplanes", _array("hyperplanes", hyperplanes), (None, None))
        check_magnitude("hyperplanes", H)
        n = H.shape[1] - 1
        if n < 1:
            raise ParameterError(f"hyperplanes: shape {H.shape}: expected rows [h, h0] with h "
                                 "of length >= 1")
        p = H.shape[0]
        if not isinstance(dynamics, Mapping) or not dynamics:
            raise ParameterError(f"dynamics = {dynamics!r}: expected a nonempty mapping "
                                 "sign vector -> (A, a)")
        labels = dict(labels or {})
        cells = []
        seen = set()
        for key, val in dynamics.items():
            s = _sign_key(key, p)
            if s in seen:
                raise ParameterError(f"dynamics[{key!r}]: the sign vector appears twice")
            seen.add(s)
            A, a = (val, np.zeros(n)) if _is_matrix_like(val) else _pair(key, val)
            sv = np.array(s, dtype=float)
            try:
                cells.append(Cell(A=A, a=a, G=sv[:, None] * H[:, :n] + 0.0, g=sv * H[:, n] + 0.0,
                                  label=str(labels.get(key, labels.get(s, _sign_text(s))))))
            except ParameterError as e:
                raise ParameterError(f"dynamics[{key!r}]: {e}") from None
        if p <= COVERAGE_MAX_HYPERPLANES:
            for s in itertools.product((1, -1), repeat=p):
                if s in seen:
                    continue
                sv = np.array(s, dtype=float)
                if poly.interior_ball(sv[:, None] * H[:, :n], sv * H[:, n])[0] > poly.RADIUS_TOL:
                    raise ParameterError(f"dynamics: the cell with signs {s} is nonempty but has "
                                         "no dynamics: expected an entry for every cell")
        return cls(cells=tuple(cells), state_names=tuple(state_names), description=description,
                   hyperplanes=H)

    def split(self, hyperplane: Any, *, suffixes: tuple[str, str] = ("+", "-")) -> PiecewiseAffineSystem:
        """Cut every cell that ``h . x + h0 = 0`` passes through into two (same dynamics).

        The hyperplane is appended to ``hyperplanes`` (or, for a system of
        explicit cells, a row is appended to every cell it bounds).  Used to
        refine a partition when no Lyapunov function is found.
        """
        h = _vector("hyperplane", hyperplane, self.n + 1)
        if not np.any(h[:self.n] != 0.0):
            raise ParameterError("hyperplane: zero normal: expected [h, h0] with h != 0")
        new = []
        for c in self.cells:
            sd = poly.side(c.G, c.g, h)
            for s, suf in ((1, suffixes[0]), (-1, suffixes[1])):
                if sd in (0, s):
                    new.append(Cell(A=c.A, a=c.a, G=np.vstack([c.G, s * h[None, :self.n] + 0.0]),
                                    g=np.append(c.g, s * h[self.n] + 0.0),
                                    label=f"{c.label}{suf}" if sd == 0 else c.label))
        H = None if self.hyperplanes is None else np.vstack([self.hyperplanes, h[None, :]])
        return PiecewiseAffineSystem(cells=tuple(new), state_names=self.state_names,
                                     description=self.description, hyperplanes=H)

    # --- properties ---------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of states."""
        return self.cells[0].n

    @property
    def signs(self) -> np.ndarray | None:
        """(cells, p) sign matrix of an arrangement (None for explicit cells)."""
        return self._signs

    # --- evaluation ---------------------------------------------------------
    def _indices(self, X: np.ndarray) -> np.ndarray:
        """First cell containing each row of X (N, n); -1 where none does."""
        out = np.full(X.shape[0], -1, dtype=int)
        for i in range(len(self.cells) - 1, -1, -1):
            out[self.cells[i].contains(X)] = i
        return out

    def cell_of(self, x: Any) -> int:
        """Index of the (first) cell containing the point ``x``.

        Raises
        ------
        ParameterError
            If ``x`` is not a finite n-vector or lies in no cell.
        """
        x = _vector("x", x, self.n)
        i = int(self._indices(x[None, :])[0])
        if i < 0:
            raise ParameterError(f"x = {x.tolist()!r}: lies in no cell of the partition")
        return i

    def uncovered_point(self) -> np.ndarray | None:
        """A point that no cell holds, or None if the cells cover R^n (exact, by LPs).

        :func:`~._lyapunov.certify` refuses a partition with a gap, naming this point.
        The answer is kept on the (immutable) system: a bisection over decay rates
        certifies one partition many times.
        """
        if "_uncovered" not in self.__dict__:
            from ._sliding import uncovered_point
            self.__dict__["_uncovered"] = uncovered_point(self)
        gap = self.__dict__["_uncovered"]
        return None if gap is None else gap.copy()

    def flow(self, x: Any) -> np.ndarray:
        """The vector field ``x' = A_i x + a_i`` at ``x`` (first cell containing it)."""
        x = _vector("x", x, self.n)
        c = self.cells[self.cell_of(x)]
        return c.A @ x + c.a

    # --- serialisation ------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-friendly mapping; :meth:`from_dict` reads it back exactly.

        ``{"description", "state_names", "hyperplanes"?, "cells": [{"label",
        "A", "a", "G", "g", "signs"?}]}`` (``hyperplanes`` and ``signs`` for an
        arrangement only).
        """
        d: dict[str, Any] = {"description": self.description, "state_names": list(self.state_names)}
        if self.hyperplanes is not None:
            d["hyperplanes"] = self.hyperplanes.tolist()
        cells = []
        for i, c in enumerate(self.cells):
            cd = c.to_dict()
            if self._signs is not None:
                cd["signs"] = [int(s) for s in self._signs[i]]
            cells.append(cd)
        d["cells"] = cells
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, origin: str = "system") -> PiecewiseAffineSystem:
        """Build from the mapping of :meth:`to_dict` (or a TOML ``[system]`` table).

        Errors name the offending key, e.g. ``system.cells[1].A``.
        """
        from ._pwa_io import system_from_mapping
        return system_from_mapping(d, origin=origin)


def _sign_key(key: Any, p: int) -> tuple[int, ...]:
    try:
        s = tuple(int(k) for k in key)
        ok = all(k in (1, -1) and float(k0) == k for k, k0 in zip(s, key))
    except (TypeError, ValueError):
        ok, s = False, ()
    if not ok or len(s) != p:
        raise ParameterError(f"dynamics key {key!r}: expected a tuple of {p} values +1/-1")
    return s


def _sign_text(s: tuple[int, ...]) -> str:
    return "".join("+" if k > 0 else "-" for k in s)


def _is_matrix_like(val: Any) -> bool:
    if isinstance(val, np.ndarray):
        return val.ndim == 2
    try:
        arr = np.asarray(val, dtype=float)
    except (TypeError, ValueError):
        return False
    return arr.ndim == 2


def _pair(key: Any, val: Any) -> tuple[Any, Any]:
    try:
        A, a = val
    except (TypeError, ValueError):
        raise ParameterError(f"dynamics[{key!r}] = {val!r}: expected (A, a) or A") from None
    return A, a
