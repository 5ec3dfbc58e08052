"""Stability maps as values: the grid of parameters and the records over it.

Inside: :data:`MAP_KINDS` (the defaults and the sweepable parameters of each
kind), :func:`parse_axis` (axis values from the command line),
:func:`point_key` (the store key of a grid point), :class:`MapSpec` (kind,
axes, fixed parameters and model, with its fingerprint), :class:`StabilityMap`
(the records in grid order, their counts, table, CSV and Parquet) and
its figure is drawn by :func:`forcekit.report.plot_map`.  The points
are evaluated in :mod:`forcekit.studies._map_points` and run, stored and
resumed in :mod:`forcekit.studies._maps`, whose notes describe the map and its
store.

References
----------
Henriksson 2000, sec. 5.4 and Appendix A (piecewise-quadratic certificate of
(5.8)/(5.9)), sec. 6.3 and Fig 6.2 (Popov); M. Johansson, *Piecewise linear
control systems*, PhD thesis, Lund 1999, Thm 4.1.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._core.errors import ParameterError

__all__ = ["MapSpec", "StabilityMap", "plot_map", "MAP_KINDS", "parse_axis", "point_key"]

#: kind -> (default fixed parameters, names that may be swept)
MAP_KINDS: dict[str, tuple[dict[str, Any], tuple[str, ...]]] = {
    "pwq": ({"controller": "pi", "Kc": 0.02, "Ti": 2.0, "K": 5.0, "D": 1.0, "k": 5.0, "xc": 7.0,
             "xr": 10.0, "method": "piecewise", "solver": "CLARABEL", "duration": 20.0,
             "Ts": 0.005, "x0": 0.0},
            ("Kc", "Ti", "K", "D", "k", "xc", "xr")),
    "popov": ({"K": 40.0, "D": 1.0, "R": 1000.0, "q3": 0.01, "q4": 0.01, "k": 5.0, "xc": 7.0,
               "xr": 10.0, "observer": 110.0, "method": "sweep", "solver": "CLARABEL",
               "duration": 5.0, "Ts": 0.005, "x0": 0.0},
              ("K", "D", "R", "q3", "q4", "k", "xc", "xr", "observer")),
    # the environment's box [kmin, kmax] x [cmin, cmax]; see forcekit.studies._safe_gains
    "safe-gains": ({"controller": "pi", "Kc": 0.02, "Ti": 2.0, "R": 1000.0, "q3": 0.01, "q4": 0.01,
                    "observer": 110.0, "K": 5.0, "D": 1.0, "kmin": 1.0, "kmax": 500.0, "cmin": 0.0,
                    "cmax": 0.0, "xc": 7.0, "xr": 10.0, "method": "piecewise", "solver": "CLARABEL",
                    "refine": 2, "verify_samples": 2000, "seed": 0, "duration": 20.0, "Ts": 0.005,
                    "x0": 0.0},
                   ("K", "D")),
}
_TEXT = {"controller", "method", "solver"}


# --- the grid -----------------------------------------------------------------------

def parse_axis(name: str, text: str) -> tuple[float, ...]:
    """``"1:20:12"`` (linspace), ``"1:1000:12:log"`` (geomspace), ``"1,2,5"`` or ``"5"``."""
    s = str(text).strip()

    def bad(why: str) -> ParameterError:
        return ParameterError(f"--{name} = {text!r}: {why}: expected a number, a list 'a,b,c', "
                              "'START:STOP:NUM' or 'START:STOP:NUM:log'")
    try:
        if ":" in s:
            parts = s.split(":")
            if len(parts) not in (3, 4) or (len(parts) == 4 and parts[3].strip().lower() != "log"):
                raise bad("malformed range")
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1:
                raise bad("NUM must be >= 1")
            if len(parts) == 4:
                if a <= 0 or b <= 0:
                    raise bad("a log range needs START, STOP > 0")
                values = np.geomspace(a, b, n)
            else:
                values = np.linspace(a, b, n)
        else:
            values = np.array([float(x) for x in s.split(",")])
    except ValueError:
        raise bad("not a number") from None
    if values.size == 0 or not np.all(np.isfinite(values)):
        raise bad("values must be finite")
    return tuple(float(x) for x in values)


def point_key(point: Mapping[str, float]) -> str:
    """The store key of a grid point: ``"K=5.0;D=1.0"`` (axis order, exact float repr)."""
    return ";".join(f"{name}={float(value)!r}" for name, value in point.items())


def _jsonable(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    return x


@dataclass(frozen=True, eq=False)
class MapSpec:
    """A stability map: its kind, its axes and the fixed parameters.

    Parameters
    ----------
    kind : {'pwq', 'popov', 'safe-gains'}
        'pwq': chapter-5 impedance control (5.8)/(5.9), parameters ``controller``
        ('p' or 'pi'), Kc, Ti, K, D, k, xc, xr, ``method`` ('piecewise' or
        'quadratic'), ``solver``.  'popov': observer-based impedance control
        (6.8), parameters K, D, R, q3, q4, k, xc, xr, ``observer`` (Butterworth
        radius, rad/s), ``method`` ('sweep' or 'both').  'safe-gains': robust
        certificates over a box of walls, axes K and D (see
        :mod:`forcekit.studies._safe_gains`).  All: ``duration`` (s),
        ``Ts`` (s) and ``x0`` (start at rest, rad) of the simulation.
    axes : mapping of name -> sequence of float
        The swept parameters in order (first = x axis of the figure).
    fixed : mapping
        Values of the other parameters; defaults in :data:`MAP_KINDS`.
    model : TwoMassJoint, optional
        The plant; default the thesis' eq. (4.7).
    """

    kind: str
    axes: Mapping[str, Sequence[float]]
    fixed: Mapping[str, Any] = field(default_factory=dict)
    model: Any = None

    def __post_init__(self) -> None:
        if self.kind not in MAP_KINDS:
            raise ParameterError(f"kind = {self.kind!r}: expected one of {', '.join(MAP_KINDS)}")
        defaults, sweepable = MAP_KINDS[self.kind]
        if not isinstance(self.axes, Mapping) or not self.axes:
            raise ParameterError(f"axes = {self.axes!r}: expected a non-empty mapping name -> values")
        axes = {}
        for name, values in self.axes.items():
            if name not in sweepable:
                raise ParameterError(f"axis {name!r}: expected one of {', '.join(sweepable)} for a "
                                     f"{self.kind!r} map")
            arr = np.atleast_1d(np.asarray(values, dtype=float))
            if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)):
                raise ParameterError(f"axis {name!r} = {values!r}: expected a non-empty list of finite numbers")
            axes[name] = tuple(float(x) for x in arr)
        fixed = dict(defaults)
        for name, value in dict(self.fixed).items():
            if name not in defaults:
                raise ParameterError(f"fixed parameter {name!r}: expected one of {', '.join(defaults)}")
            if name in axes:
                raise ParameterError(f"parameter {name!r} is both an axis and fixed")
            fixed[name] = value if name in _TEXT else float(value)
        for name in axes:                      # the axes replace their defaults
            fixed.pop(name, None)
        if self.kind == "pwq":
            if fixed["controller"] not in ("p", "pi"):
                raise ParameterError(f"controller = {fixed['controller']!r}: expected 'p' or 'pi'")
            if fixed["method"] not in ("piecewise", "quadratic"):
                raise ParameterError(f"method = {fixed['method']!r}: expected 'piecewise' or 'quadratic'")
            if fixed["controller"] == "p":
                fixed.pop("Ti", None)
                if "Ti" in axes:
                    raise ParameterError("axis 'Ti' needs controller = 'pi'")
        elif self.kind == "safe-gains":
            from ._safe_gains import check_safe_gain_fixed

            check_safe_gain_fixed(fixed, axes)
        elif fixed["method"] not in ("sweep", "both"):
            raise ParameterError(f"method = {fixed['method']!r}: expected 'sweep' or 'both'")
        for name in ("duration", "Ts"):
            if not fixed[name] > 0:
                raise ParameterError(f"{name} = {fixed[name]!r}: expected a number > 0")
        if self.model is None:
            from ..models import irb2000_joint1

            object.__setattr__(self, "model", irb2000_joint1())
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "fixed", fixed)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def points(self) -> list[dict[str, float]]:
        """Every grid point (axis values only), first axis fastest."""
        names = list(self.axes)
        grids = np.meshgrid(*(np.asarray(self.axes[n]) for n in names), indexing="ij")
        flat = [g.ravel(order="F") for g in grids]
        return [{n: float(f[i]) for n, f in zip(names, flat)} for i in range(self.size)]

    def parameters(self, point: Mapping[str, float]) -> dict[str, Any]:
        """Fixed parameters with the point's values."""
        return {**self.fixed, **point}

    def fingerprint(self) -> str:
        """Hash of kind, fixed parameters and model (not the axes)."""
        m = self.model
        doc = {"kind": self.kind, "fixed": _jsonable(self.fixed),
               "model": [np.asarray(m.A).tolist(), np.asarray(m.B).tolist(), np.asarray(m.C).tolist(),
                         np.asarray(getattr(m, "B_load", np.zeros(1))).tolist()]}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "axes": {k: list(v) for k, v in self.axes.items()},
                "fixed": _jsonable(self.fixed), "fingerprint": self.fingerprint()}


# --- the map -----------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class StabilityMap:
    """The records of a map, in grid order.

    Attributes
    ----------
    spec : MapSpec
    records : tuple of dict
        One per grid point (see the notes of :mod:`forcekit.studies._maps` for the fields).
    computed, reused : int
        Points evaluated by this run and points read back from the store.
    seconds : float
        Wall time of the run.
    store : Path or None
    """

    spec: MapSpec
    records: tuple[dict[str, Any], ...]
    computed: int
    reused: int
    seconds: float
    store: Path | None = None

    def field(self, name: str) -> np.ndarray:
        """A record field as an array of the grid's shape (object dtype)."""
        arr = np.empty(self.spec.size, dtype=object)
        for i, r in enumerate(self.records):
            arr[i] = r.get(name)
        return arr.reshape(self.spec.shape, order="F")

    @property
    def counts(self) -> dict[str, int]:
        """Points by (certificate, simulation) outcome, plus the disagreements."""
        out: dict[str, int] = {}
        for r in self.records:
            cert = {True: "certified", False: "not certified"}.get(r.get("certified"), str(r.get("status")))
            key = f"{cert} / {r.get('simulated')}"
            out[key] = out.get(key, 0) + 1
        if self.spec.kind == "safe-gains":
            from ._safe_gains import safe_gain_counts

            return safe_gain_counts(self)
        out["certified but not settled"] = sum(1 for r in self.records
                                               if r.get("certified") is True and r.get("simulated") != "settled")
        return out

    def table(self) -> list[dict[str, Any]]:
        """Rows of plain values: the axes, then the outcome columns."""
        cols = ["certified", "status", "margin", "simulated", "settling_time", "final_x3", "x_inf",
                "max_force", "solve_seconds", "seconds"]
        if self.spec.kind == "popov":
            cols[2:3] = ["kmax", "slope", "c", "circle_kmax", "margin", "multiplier"]
        elif self.spec.kind == "safe-gains":
            cols = ["certified", "status", "reason", "simulated", "solve_seconds", "certificate_seconds",
                    "seconds"]
        rows = []
        for r in self.records:
            rows.append({**r["point"], **{c: r.get(c) for c in cols}})
        return rows

    def to_csv(self, path: str | os.PathLike | None = None) -> str:
        """The table as CSV text (written to ``path`` when given)."""
        rows = self.table()
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else [], lineterminator="\n")
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else v) for k, v in row.items()})
        text = buf.getvalue()
        if path is not None:
            from .._core.io import atomic_write_text

            atomic_write_text(Path(path), text)
        return text

    def to_parquet(self, path: str | os.PathLike) -> None:
        """The table as a Parquet file."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = self.table()
        columns = {k: [row[k] for row in rows] for k in (rows[0] if rows else {})}
        pq.write_table(pa.table(columns), str(path))

    def plot(self, **kwargs):
        """Deprecated: the report draws maps, ``forcekit.report.plot_map(smap)``."""
        return plot_map(self, **kwargs)


def plot_map(smap: StabilityMap, *, title: str | None = None):
    """Deprecated: use :func:`forcekit.report.plot_map` (the report draws, the studies compute)."""
    warnings.warn("forcekit.studies.plot_map and StabilityMap.plot() are deprecated: use "
                  "forcekit.report.plot_map(smap)", DeprecationWarning, stacklevel=3)
    # looked up at call time, by name: the studies stage does not build on the report
    import importlib

    return importlib.import_module("forcekit.report").plot_map(smap, title=title)
