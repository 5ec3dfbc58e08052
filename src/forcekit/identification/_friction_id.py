"""Friction levels from dedicated runs: a torque ramp (Fig 7.3) and constant-velocity runs.

Two experiments, two estimators (sec. 7.2 of the thesis):

* **Torque ramp** (:class:`TorqueRampFriction`): the open-loop torque rises
  slowly from rest and falls back, as in Fig 7.3.  The joint breaks away when
  the torque exceeds the static level Fs: the *break-away* torque is the
  command of the last sample before the position leaves its rest by more than
  ``threshold``.  It sticks again on the way down: the *stick* torque is the
  command of the last sample at which the position is still more than
  ``threshold`` from where it comes to rest -- the figure's "about 0.1 Nm".
  That reading is below the sliding (Coulomb) level Fc, since the joint coasts
  on its inertia while the torque falls; so Fc is also estimated from the
  moving part of the ramp by least squares on the rigid-body balance
  ``u = Fc sign(v) + Fv v + J a`` (velocity and acceleration by a
  Savitzky-Golay filter of the position), and ``stick_predicted = Fc - r J / Fv``
  (``r`` the ramp's rate) says what the reading should be: the lag of a first
  order system (time constant ``J / Fv``) behind a ramp.
* **Constant velocity** (:class:`ConstantVelocityFriction`): several runs each
  held at one speed (a velocity servo); after ``settle`` seconds the mean torque
  and the velocity (the slope of the position) give one point of the
  torque-velocity curve; a least-squares line per direction,
  ``u = Fc+ + Fv+ v`` (``v > 0``) and ``u = -Fc- + Fv- v`` (``v < 0``), gives the
  Coulomb and viscous levels.  The viscous slope is the whole linear damping of
  the joint at constant speed (the model's D1, D2 and spring damping as seen at
  the motor, plus any extra viscous friction).

References
----------
Henriksson 2000, sec. 7.2, Fig 7.3; B. Armstrong-Helouvry, P. Dupont,
C. Canudas de Wit, "A survey of models, analysis tools and compensation
methods for the control of machines with friction", Automatica 30(7), 1994,
sec. 4 (break-away experiments, the Stribeck curve from constant-velocity runs).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from .._core.validate import _fail, positive
from ._arx import _siso, fit_percent_value
from ._base import Estimator

__all__ = ["RampFriction", "TorqueRampFriction", "CoulombViscous", "ConstantVelocityFriction"]


@dataclass(frozen=True)
class RampFriction:
    """Friction levels read from a torque ramp (Nm, magnitudes; Nm s/rad; kg m^2).

    Attributes
    ----------
    breakaway : float
        Torque at which the joint starts to move (the static level Fs).
    stick : float
        Torque at which it gets stuck again on the way down (Fig 7.3's reading).
    coulomb, viscous, inertia : float
        Fc, Fv and J of ``u = Fc sign(v) + Fv v + J a`` over the moving part.
    stick_predicted : float
        ``coulomb - rate * inertia / viscous``: where the stick reading should be.
    direction : float
        +1.0 or -1.0, the way the joint moved.
    start_time, stop_time : float
        When it broke away and when it stuck (s).
    """

    breakaway: float
    stick: float
    coulomb: float
    viscous: float
    inertia: float
    stick_predicted: float
    direction: float
    start_time: float
    stop_time: float


def _derivatives(q: np.ndarray, Ts: float, window: int) -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import savgol_filter

    return (savgol_filter(q, window, 3, deriv=1, delta=Ts),
            savgol_filter(q, window, 3, deriv=2, delta=Ts))


class TorqueRampFriction(Estimator):
    """Break-away and stick levels (and Fc, Fv, J) from an open-loop torque ramp.

    An :class:`~forcekit.identification.Estimator`: ``fit(data)`` takes an
    :class:`IODataset` with the torque (Nm) as input and the measured position
    (rad) as output, the joint at rest at the start, and sets ``levels_``;
    :meth:`score` is the fit (%) of the rigid-body balance to the torque over
    the moving part.

    Parameters
    ----------
    threshold : float
        Displacement (rad) that counts as motion: well above the sensor's noise
        and quantisation, well below what one sample of motion covers.
    smoothing : int
        Odd window (samples) of the Savitzky-Golay filter (cubic) that gives
        velocity and acceleration.

    Attributes
    ----------
    levels_ : RampFriction
    params_, std_ : dict
        The levels of ``levels_`` by name (std NaN: the readings have no noise model).
    moving_ : slice
        The samples used for the least squares.

    Raises
    ------
    ParameterError
        From :meth:`fit`: the joint never moves, never stops again, or moves
        for too few samples for the least squares.
    """

    _fitted_attribute = "levels_"

    def __init__(self, threshold: float = 1e-3, smoothing: int = 21) -> None:
        positive("TorqueRampFriction.threshold", threshold)
        if isinstance(smoothing, bool) or not isinstance(smoothing, int) or smoothing < 5 or smoothing % 2 == 0:
            raise _fail("TorqueRampFriction.smoothing", smoothing, "an odd integer >= 5")
        self.threshold = threshold
        self.smoothing = smoothing

    def _moving(self, q: np.ndarray, owner: str) -> tuple[int, int]:
        away = np.abs(q - q[0]) > self.threshold
        if not away.any():
            raise ParameterError(f"{owner}: the position never leaves its start by more than "
                                 f"threshold = {self.threshold!r} rad: the torque never broke the joint away")
        start = int(np.argmax(away))
        if start == 0:
            raise ParameterError(f"{owner}: the joint moves from the first sample: expected a run "
                                 "that starts at rest")
        unsettled = np.abs(q - q[-1]) > self.threshold
        stop = q.size - 1 - int(np.argmax(unsettled[::-1]))
        if stop >= q.size - 2:
            raise ParameterError(f"{owner}: the joint is still moving at the end of the run: "
                                 "expected the torque to fall until it sticks")
        return start, stop

    def fit(self, data: Any) -> TorqueRampFriction:
        """Read the levels off a torque ramp; returns self."""
        owner = "TorqueRampFriction.fit"
        u, q, Ts = _siso(data, owner)
        start, stop = self._moving(q, owner)
        margin = self.smoothing
        lo, hi = start + margin, stop - margin // 2
        if hi - lo < 10 * 3:
            raise _fail(f"{owner}: moving samples", stop - start,
                        f"at least {30 + margin + margin // 2} (30 for the least squares, the filter's window)")
        v, a = _derivatives(q, Ts, self.smoothing)
        sl = slice(lo, hi)
        direction = 1.0 if q[stop] > q[0] else -1.0
        W = np.column_stack([np.full(hi - lo, direction), v[sl], a[sl]])
        (fc, fv, J), *_ = np.linalg.lstsq(W, u[sl], rcond=None)
        rate = abs(u[stop] - u[stop - margin]) / (margin * Ts)       # how fast the torque falls there
        self.moving_ = sl
        self._W, self._u = W, u[sl]
        self.levels_ = RampFriction(
            breakaway=float(abs(u[start - 1])), stick=float(abs(u[stop])), coulomb=float(fc),
            viscous=float(fv), inertia=float(J),
            stick_predicted=float(fc - rate * J / fv) if fv > 0 else math.nan,
            direction=direction, start_time=float((start - 1) * Ts), stop_time=float(stop * Ts))
        self.params_ = {n: float(getattr(self.levels_, n))
                        for n in ("breakaway", "stick", "coulomb", "viscous", "inertia", "stick_predicted")}
        self.std_ = {n: math.nan for n in self.params_}      # read off thresholds: no variance model
        return self

    def score(self, data: Any) -> float:
        """Fit (%) of ``Fc sign(v) + Fv v + J a`` to the torque over the moving part of ``data``."""
        self._check_fitted()
        u, q, Ts = _siso(data, "TorqueRampFriction.score")
        start, stop = self._moving(q, "TorqueRampFriction.score")
        v, a = _derivatives(q, Ts, self.smoothing)
        sl = slice(start + self.smoothing, stop - self.smoothing // 2)
        L = self.levels_
        return fit_percent_value(u[sl], L.direction * L.coulomb + L.viscous * v[sl] + L.inertia * a[sl])


@dataclass(frozen=True)
class CoulombViscous:
    """Coulomb (Nm) and viscous (Nm s/rad) levels per direction, from constant-velocity runs.

    ``u = coulomb_pos + viscous_pos v`` for ``v > 0``, ``u = -coulomb_neg + viscous_neg v``
    for ``v < 0``; a direction without runs has NaN levels.  ``velocities`` and
    ``torques`` are the points of the runs (rad/s, Nm).
    """

    coulomb_pos: float
    viscous_pos: float
    coulomb_neg: float
    viscous_neg: float
    velocities: tuple[float, ...]
    torques: tuple[float, ...]

    @property
    def coulomb(self) -> float:
        """Mean of the directions measured (Nm)."""
        return float(np.nanmean([self.coulomb_pos, self.coulomb_neg]))

    @property
    def viscous(self) -> float:
        """Mean of the directions measured (Nm s/rad)."""
        return float(np.nanmean([self.viscous_pos, self.viscous_neg]))

    def torque(self, velocity):
        """The steady torque at ``velocity`` (rad/s) on the fitted lines (NaN at 0)."""
        w = np.asarray(velocity, dtype=float)
        out = np.where(w > 0, self.coulomb_pos + self.viscous_pos * w,
                       np.where(w < 0, -self.coulomb_neg + self.viscous_neg * w, np.nan))
        return float(out) if out.ndim == 0 else out


class ConstantVelocityFriction(Estimator):
    """Coulomb and viscous levels from runs each held at one speed (a line per direction).

    An :class:`~forcekit.identification.Estimator`: ``fit(runs)`` takes a
    sequence of :class:`IODataset` (input torque in Nm, output position in
    rad), each at a constant speed after ``settle`` seconds, at least two per
    direction measured; sets ``levels_``; :meth:`score` is the fit (%) of the
    lines to the mean torques of a sequence of runs.

    Parameters
    ----------
    settle : float
        Seconds skipped at the start of every run (the servo's transient).

    Attributes
    ----------
    levels_ : CoulombViscous
    """

    _fitted_attribute = "levels_"

    def __init__(self, settle: float = 1.0) -> None:
        if isinstance(settle, bool) or not isinstance(settle, int | float) or not settle >= 0:
            raise _fail("ConstantVelocityFriction.settle", settle, "a number of seconds >= 0")
        self.settle = settle

    def points(self, runs: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        """(velocity, mean torque) of each run after ``settle`` (rad/s, Nm)."""
        if isinstance(runs, str | bytes) or not isinstance(runs, Sequence) or not runs:
            raise _fail("ConstantVelocityFriction: runs", runs, "a non-empty sequence of IODataset")
        vel, tau = [], []
        for i, run in enumerate(runs):
            u, q, Ts = _siso(run, f"ConstantVelocityFriction: runs[{i}]")
            k = int(round(self.settle / Ts))
            if q.size - k < 10:
                raise _fail(f"ConstantVelocityFriction: runs[{i}] samples after settle", q.size - k,
                            "at least 10")
            t = np.arange(q.size - k) * Ts
            vel.append(float(np.polyfit(t, q[k:], 1)[0]))
            tau.append(float(np.mean(u[k:])))
        return np.array(vel), np.array(tau)

    def fit(self, runs: Sequence[Any]) -> ConstantVelocityFriction:
        """Fit a torque-velocity line per direction; returns self."""
        w, u = self.points(runs)
        if np.any(w == 0):
            raise _fail("ConstantVelocityFriction.fit: run velocity", 0.0, "runs that move (v != 0)")
        levels = {}
        for name, sel, sign in (("pos", w > 0, 1.0), ("neg", w < 0, -1.0)):
            n = int(sel.sum())
            if n == 0:
                levels[name] = (math.nan, math.nan)
                continue
            if n < 2 or np.ptp(w[sel]) == 0:
                raise _fail(f"ConstantVelocityFriction.fit: distinct speeds moving {'+' if sign > 0 else '-'}",
                            n, "at least 2 (a line needs two points)")
            slope, intercept = np.polyfit(w[sel], u[sel], 1)
            levels[name] = (float(sign * intercept), float(slope))
        self.levels_ = CoulombViscous(levels["pos"][0], levels["pos"][1], levels["neg"][0], levels["neg"][1],
                                      tuple(w.tolist()), tuple(u.tolist()))
        return self

    def score(self, runs: Sequence[Any]) -> float:
        """Fit (%) of the lines to the runs' mean torques."""
        self._check_fitted()
        w, u = self.points(runs)
        return fit_percent_value(u, self.levels_.torque(w))
