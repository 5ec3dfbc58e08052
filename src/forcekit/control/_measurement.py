"""The measurement a controller receives each sample, as a value and as a vector.

The vector layout is shared by the compiled kernels, the simulator and the
real-time loop::

    m[M_T]        time (s)
    m[M_Q]        measured motor position (motor rad)
    m[M_F]        measured contact force (N)
    m[M_R]        reference (rad for position laws, N for force laws)
    m[M_X:M_X+4]  true plant state [phi1, w1, phi2, w2]; NaN unless the run
                  allows controllers to read it (analysis comparisons)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v

M_T, M_Q, M_F, M_R, M_X = 0, 1, 2, 3, 4
M_SIZE = 8

__all__ = ["Measurement", "M_T", "M_Q", "M_F", "M_R", "M_X", "M_SIZE"]


@dataclass(frozen=True)
class Measurement:
    """One sample of what the controller is given.

    Parameters
    ----------
    t : float
        Time (s).
    position : float
        Measured motor position (motor rad).
    force : float
        Measured contact force (N).
    reference : float
        Position (rad) or force (N) reference, depending on the law.
    true_state : tuple of 4 float, optional
        The plant's true state, for analysis comparisons only.
    """

    t: float
    position: float
    force: float = 0.0
    reference: float = 0.0
    true_state: tuple[float, float, float, float] | None = None

    def __post_init__(self) -> None:
        for name in ("t", "position", "force", "reference"):
            object.__setattr__(self, name, v.real(f"Measurement.{name}", getattr(self, name)))

    def to_array(self, out: np.ndarray | None = None) -> np.ndarray:
        """Write the measurement vector into ``out`` (allocated if None)."""
        if out is None:
            out = np.empty(M_SIZE)
        out[M_T], out[M_Q], out[M_F], out[M_R] = self.t, self.position, self.force, self.reference
        out[M_X:M_X + 4] = self.true_state if self.true_state is not None else math.nan
        return out
