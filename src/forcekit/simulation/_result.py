"""The immutable result of a simulation, and its export to CSV, Parquet and pandas."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._core.tables import to_pandas, write_csv, write_parquet
from .._core.validate import frozen

__all__ = ["SimulationResult"]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Signals of one sampled-data run, on the controller's sample grid.

    Attributes
    ----------
    t : ndarray, shape (N+1,)
        Sample times (s).
    x : ndarray, shape (N+1, 4)
        True plant state [phi1, w1, phi2, w2] (motor rad, rad/s) at the samples.
    u : ndarray, shape (N+1,)
        Torque command held from each sample to the next (Nm); NaN at the end.
    force : ndarray, shape (N+1,)
        True force on the end effector (N): the contact force plus any external force.
    position_measured, force_measured : ndarray, shape (N+1,)
        What the sensors gave the controller (rad, N).
    reference : ndarray, shape (N+1,)
        The controller's reference (rad or N).
    surface : ndarray, shape (N+1,)
        Surface position xc (rad).
    events : ndarray, shape (E, 2)
        Located contact switches: time (s) and new mode (1 contact, 0 free).
        Recorded when the contact acts on the plant (``lever_arm > 0``).
    Ts : float
        Controller period (s).
    meta : dict
        What was simulated (scenario, labels, parameters).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    force: np.ndarray
    position_measured: np.ndarray
    force_measured: np.ndarray
    reference: np.ndarray
    surface: np.ndarray
    events: np.ndarray
    Ts: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("t", "x", "u", "force", "position_measured", "force_measured",
                     "reference", "surface", "events"):
            object.__setattr__(self, name, frozen(getattr(self, name), float))

    @classmethod
    def _owned(cls, **fields: Any) -> SimulationResult:
        """A result of float64 arrays the caller hands over (no one else holds them writable).

        They are made read-only in place instead of copied; arrays already read-only may
        be shared between results (a plan's time grid), as neither can change.
        """
        obj = cls.__new__(cls)
        for value in fields.values():
            if isinstance(value, np.ndarray) and value.flags.writeable:
                value.setflags(write=False)
        obj.__dict__.update(fields)   # what object.__setattr__ does for each field, at once
        return obj

    # --- named views ------------------------------------------------------
    @property
    def motor_position(self) -> np.ndarray:
        return self.x[:, 0]

    @property
    def motor_velocity(self) -> np.ndarray:
        return self.x[:, 1]

    @property
    def arm_position(self) -> np.ndarray:
        return self.x[:, 2]

    @property
    def arm_velocity(self) -> np.ndarray:
        return self.x[:, 3]

    def final(self) -> dict[str, float]:
        """The state and force at the end of the run."""
        x = self.x[-1]
        return {"x1": float(x[0]), "x2": float(x[1]), "x3": float(x[2]), "x4": float(x[3]),
                "force": float(self.force[-1])}

    # --- export -----------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """The signals as named columns with units in the names."""
        return {
            "t_s": self.t,
            "phi1_rad": self.x[:, 0],
            "w1_rad_per_s": self.x[:, 1],
            "phi2_rad": self.x[:, 2],
            "w2_rad_per_s": self.x[:, 3],
            "u_Nm": self.u,
            "force_N": self.force,
            "position_measured_rad": self.position_measured,
            "force_measured_N": self.force_measured,
            "reference": self.reference,
            "surface_rad": self.surface,
        }

    def to_csv(self, path: str | Path) -> Path:
        """Write the columns to a CSV file (atomically); returns the path."""
        return write_csv(path, self.columns())

    def to_parquet(self, path: str | Path) -> Path:
        """Write the columns to a Parquet file (atomically), metadata included."""
        return write_parquet(path, self.columns(), {"Ts": self.Ts, **_jsonable(self.meta)})

    def to_pandas(self):
        """The columns as a :class:`pandas.DataFrame` (one row per sample).

        ``attrs`` holds ``Ts`` (s), ``meta`` and the contact ``events`` (time in s,
        new mode).  Needs pandas (``pip install 'forcekit[pandas]'``).
        """
        return to_pandas(self.columns(), {"Ts": self.Ts, "meta": dict(self.meta),
                                          "events": self.events.tolist()})


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else str(f)
    if isinstance(obj, (np.integer, int, str, bool)) or obj is None:
        return obj.item() if isinstance(obj, np.generic) else obj
    return repr(obj)

