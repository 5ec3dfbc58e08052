"""Resolver ripple (7.1) from a constant-velocity run, by least squares.

The resolver's angle is ``qm = q + sum_k a_k sin(k q + b_k)`` (7.1): an error
periodic in the true angle ``q``.  A joint moving at a (nearly) constant speed
has ``q`` close to a low-order polynomial in time, so the measured samples are

    qm[n] = c_0 + c_1 t_n (+ ... + c_d t_n^d) + sum_k (alpha_k sin(k q_n) + beta_k cos(k q_n)) + e_n

with ``alpha_k = a_k cos b_k`` and ``beta_k = a_k sin b_k``: linear in the
unknowns once ``q_n`` is known.  :class:`ResolverRippleEstimator` takes the
trend of ``qm`` as the first ``q``, solves that least-squares problem, takes the
new trend as ``q`` and repeats (the ripple biases the first trend by
``O(a)``; each pass divides the error by about ``k a``).  Then
``a_k = hypot(alpha_k, beta_k)``, ``b_k = atan2(beta_k, alpha_k)``.

Which harmonics: the thesis found the fundamental ``k = 2`` dominant by Fourier
analysis (eq. (7.2)); ``harmonics=(1, 2, 3, 4)`` estimates more.  The run must
sweep at least :data:`MIN_PERIODS` periods of the lowest harmonic, so that the
sines are not confused with the trend.

The compensation of (7.2) is :class:`~forcekit.control.ResolverCompensation`
(Newton's method on (7.1), started at the explicit (7.2) correction), built by
:meth:`ResolverRipple.compensation`; wrap a law in
:class:`~forcekit.control.Compensated` to correct the position before the law
differentiates it.

References
----------
Henriksson 2000, sec. 7.1, eqs. (7.1)-(7.2), Figs 7.1-7.2 (and its ref. [14]
for the Fourier analysis of the resolver).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from .._core.validate import _fail
from ._arx import _siso, fit_percent_value
from ._base import Estimator

__all__ = ["ResolverRipple", "ResolverRippleEstimator", "differentiated_velocity", "velocity_ripple",
           "MIN_PERIODS"]

#: Periods of the lowest harmonic a run must sweep.
MIN_PERIODS = 2.0


@dataclass(frozen=True)
class ResolverRipple:
    """An identified resolver ripple: the harmonics of (7.1) with their uncertainty.

    Attributes
    ----------
    harmonics : tuple of (k, a_k, b_k)
        Amplitude ``a_k`` (rad) >= 0 and phase ``b_k`` in (-pi, pi] (rad), in the
        form :class:`~forcekit.models.PositionSensor` takes as ``ripple``.
    amplitude_std, phase_std : tuple of float
        Standard deviations of ``a_k`` and ``b_k`` (first order, from the
        least-squares covariance).
    velocity : float
        Mean velocity of the run (rad/s), the trend's slope.
    residual_std : float
        Standard deviation of what the trend and the ripple leave (rad).
    """

    harmonics: tuple[tuple[int, float, float], ...]
    amplitude_std: tuple[float, ...]
    phase_std: tuple[float, ...]
    velocity: float
    residual_std: float

    def harmonic(self, k: int) -> tuple[float, float]:
        """``(a_k, b_k)`` of harmonic ``k``."""
        for kk, a, b in self.harmonics:
            if kk == k:
                return a, b
        raise ParameterError(f"ResolverRipple.harmonic: k = {k!r}: expected one of "
                             f"{[h[0] for h in self.harmonics]}")

    def compensation(self, method: str = "newton"):
        """The :class:`~forcekit.control.ResolverCompensation` of (7.2) for this ripple.

        See :func:`~forcekit.control.correct_position` for ``method``.
        """
        from ..control import ResolverCompensation     # the laws load where they are used

        return ResolverCompensation(self.harmonics, method)

    def __call__(self, q):
        """The ripple ``sum_k a_k sin(k q + b_k)`` at true angle(s) ``q`` (rad)."""
        q = np.asarray(q, dtype=float)
        return sum((a * np.sin(k * q + b) for k, a, b in self.harmonics), np.zeros_like(q))


def _positions(data: Any, owner: str) -> tuple[np.ndarray, float]:
    if hasattr(data, "y"):
        _, y, Ts = _siso(data, owner)
        return y, Ts
    y = np.asarray(data, dtype=float)
    if y.ndim != 1:
        raise ParameterError(f"{owner}: data of shape {y.shape}: expected an IODataset or a 1-D "
                             "array of measured positions")
    if not np.all(np.isfinite(y)):
        bad = int(np.flatnonzero(~np.isfinite(y))[0])
        raise ParameterError(f"{owner}: data[{bad}] = {y[bad]}: expected finite samples")
    return y, 1.0


class ResolverRippleEstimator(Estimator):
    """Least-squares estimate of the resolver ripple (7.1) from a constant-velocity run.

    An :class:`~forcekit.identification.Estimator`; ``fit(data)`` takes the
    measured position of a joint moving at a (nearly) constant speed (an
    :class:`IODataset` whose output is the position, or a 1-D array of
    samples) and sets ``ripple_``; :meth:`score` is the fit (%) of the ripple
    model to the detrended position.

    Parameters
    ----------
    harmonics : tuple of int
        The ``k`` to estimate (whole, >= 1, distinct); (7.2) is ``(2,)``.
    trend_degree : int
        Degree of the polynomial in time taken as the true angle (1: constant
        velocity; 2 allows a slow, steady change of speed).
    iterations : int
        Passes of the least squares with the refined angle (>= 1).

    Attributes
    ----------
    ripple_ : ResolverRipple
    params_, std_ : dict
        ``a2``, ``b2`` (``a{k}``, ``b{k}`` per harmonic) and their standard deviations (rad).
    trend_ : ndarray
        The estimated true angle at the samples (rad).
    n_samples_ : int

    Raises
    ------
    ParameterError
        From :meth:`fit`: non-finite samples, too few samples, or a run that
        sweeps fewer than :data:`MIN_PERIODS` periods of the lowest harmonic.
    """

    _fitted_attribute = "ripple_"

    def __init__(self, harmonics: Sequence[int] = (2,), trend_degree: int = 1, iterations: int = 3) -> None:
        if (isinstance(harmonics, str | bytes) or not isinstance(harmonics, Sequence) or not harmonics
                or any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in harmonics)
                or len(set(harmonics)) != len(harmonics)):
            raise _fail("ResolverRippleEstimator.harmonics", harmonics,
                        "a non-empty sequence of distinct whole numbers >= 1, e.g. (2,)")
        if isinstance(trend_degree, bool) or not isinstance(trend_degree, int) or not 1 <= trend_degree <= 5:
            raise _fail("ResolverRippleEstimator.trend_degree", trend_degree, "an integer in 1..5")
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise _fail("ResolverRippleEstimator.iterations", iterations, "an integer >= 1")
        self.harmonics = harmonics
        self.trend_degree = trend_degree
        self.iterations = iterations

    def _trend_basis(self, n: int) -> np.ndarray:
        s = np.linspace(-1.0, 1.0, n)       # scaled time: a well-conditioned polynomial basis
        return np.vander(s, self.trend_degree + 1, increasing=True)

    def _basis(self, q: np.ndarray) -> np.ndarray:
        cols = []
        for k in self.harmonics:
            cols += [np.sin(k * q), np.cos(k * q)]
        return np.column_stack(cols)

    def fit(self, data: Any) -> ResolverRippleEstimator:
        """Estimate the ripple from a constant-velocity run; returns self."""
        owner = "ResolverRippleEstimator.fit"
        qm, Ts = _positions(data, owner)
        n_par = self.trend_degree + 1 + 2 * len(self.harmonics)
        if qm.size < 10 * n_par:
            raise _fail(f"{owner}: data.N", qm.size, f"at least {10 * n_par} samples (10 per parameter)")
        T = self._trend_basis(qm.size)
        c, *_ = np.linalg.lstsq(T, qm, rcond=None)
        q = T @ c
        swept = min(self.harmonics) * abs(q[-1] - q[0]) / (2 * math.pi)
        if swept < MIN_PERIODS:
            raise _fail(f"{owner}: periods of harmonic {min(self.harmonics)} swept", round(swept, 3),
                        f"at least {MIN_PERIODS:g} (move the joint over a longer angle, at least "
                        f"{MIN_PERIODS * 2 * math.pi / min(self.harmonics):.3g} rad)")
        for _ in range(self.iterations):
            W = np.hstack([T, self._basis(q)])
            theta, *_ = np.linalg.lstsq(W, qm, rcond=None)
            q = T @ theta[:T.shape[1]]
        W = np.hstack([T, self._basis(q)])
        theta, *_ = np.linalg.lstsq(W, qm, rcond=None)
        r = qm - W @ theta
        sigma2 = float(r @ r) / max(1, qm.size - theta.size)
        cov = sigma2 * np.linalg.pinv(W.T @ W)
        out, a_std, b_std = [], [], []
        for i, k in enumerate(self.harmonics):
            j = T.shape[1] + 2 * i
            al, be = float(theta[j]), float(theta[j + 1])
            a, b = math.hypot(al, be), math.atan2(be, al)
            # first-order propagation through (a, b) = (hypot, atan2)(alpha, beta)
            C = cov[j:j + 2, j:j + 2]
            ga = np.array([al, be]) / a if a > 0 else np.zeros(2)
            gb = np.array([-be, al]) / a ** 2 if a > 0 else np.zeros(2)
            out.append((k, a, b))
            a_std.append(float(math.sqrt(max(0.0, ga @ C @ ga))))
            b_std.append(float(math.sqrt(max(0.0, gb @ C @ gb))) if a > 0 else math.inf)
        self.params_ = {f"{n}{k}": float(x) for k, a, b in out for n, x in (("a", a), ("b", b))}
        self.std_ = {f"{n}{k}": x for (k, _, _), sa, sb in zip(out, a_std, b_std)
                     for n, x in (("a", sa), ("b", sb))}
        self.trend_ = q
        self.n_samples_ = int(qm.size)
        duration = (qm.size - 1) * Ts
        self.ripple_ = ResolverRipple(tuple(out), tuple(a_std), tuple(b_std),
                                      float((q[-1] - q[0]) / duration), math.sqrt(sigma2))
        return self

    def score(self, data: Any) -> float:
        """Fit (%) of the fitted ripple to ``data``'s position less its own trend.

        ``100 (1 - ||d - ripple(q)|| / ||d - mean d||)``, with ``q`` the polynomial
        trend of ``data``'s position refined as in :meth:`fit` (the fitted
        amplitudes kept) and ``d`` the position less that trend.
        """
        self._check_fitted()
        qm, _ = _positions(data, "ResolverRippleEstimator.score")
        T = self._trend_basis(qm.size)
        q = T @ np.linalg.lstsq(T, qm, rcond=None)[0]
        for _ in range(self.iterations):
            q = T @ np.linalg.lstsq(T, qm - self.ripple_(q), rcond=None)[0]
        return fit_percent_value(qm - q, self.ripple_(q))


def differentiated_velocity(position, Ts: float) -> np.ndarray:
    """The thesis' "Diff. pos.": backward differences of the position over ``Ts`` (rad/s).

    One value less than ``position`` (the first sample has no predecessor).
    """
    q = np.asarray(position, dtype=float)
    return np.diff(q) / float(Ts)


def velocity_ripple(position, Ts: float, harmonics: Sequence[int] = (1, 2, 3, 4), degree: int = 1) -> float:
    """RMS (rad/s) of the part of the differentiated position that is periodic in the angle.

    The ripple (7.1) differentiated is ``w sum_k k a_k cos(k q + b_k)``: periodic in
    the angle, scaled by the velocity (Figs 7.1, 7.2).  The differentiated
    position ``w_n`` (:func:`differentiated_velocity`) is fitted by least squares
    with a polynomial trend ``w~`` of ``degree`` in time (1 for a
    constant-velocity run, more for a sweep of speeds) plus ``w~ sin(k q)``,
    ``w~ cos(k q)`` for each ``k`` in ``harmonics``, with ``q`` the midpoint of
    the two positions differenced (the measured angle is within the ripple of
    the true one); the value is the RMS of the periodic part.  White noise and
    quantisation contribute only what projects on those few columns, so the
    number measures the ripple, not the noise floor.

    Parameters
    ----------
    position : array
        Measured (or compensated) positions (rad), at least 20 samples.
    Ts : float
        Sample period (s).
    harmonics : sequence of int
        The angle harmonics counted as ripple.
    degree : int
        Degree of the velocity trend in time.
    """
    q = np.asarray(position, dtype=float)
    if q.ndim != 1 or q.size < 20:
        raise _fail("velocity_ripple: position", f"array of shape {q.shape}", "a 1-D array of at least 20 samples")
    w = differentiated_velocity(q, Ts)
    angle = 0.5 * (q[1:] + q[:-1])
    s = np.linspace(-1.0, 1.0, w.size)
    T = np.vander(s, degree + 1, increasing=True)
    trend = T @ np.linalg.lstsq(T, w, rcond=None)[0]
    basis = np.column_stack([f(k * angle) * trend for k in harmonics for f in (np.sin, np.cos)])
    theta = np.linalg.lstsq(np.hstack([T, basis]), w, rcond=None)[0]
    periodic = basis @ theta[T.shape[1]:]
    return float(np.sqrt(np.mean(periodic ** 2)))
