"""The velocity estimators of the velocity-estimation study and their error metrics.

Three estimates of the motor velocity x2 from the same measured run: the
filtered derivative s/(Tf s + 1) of the position as the chapter-5 laws compute
it (:func:`filtered_derivative`), the implemented observer (6.3) run on a
recorded run (:func:`observer_estimates`), and the stationary error of that
observer under a constant contact force (:func:`observer_load_bias`).  Their
errors against the truth are held by :class:`VelocityEstimates` (RMS values
and ratios); :class:`SensitivityCase` and :class:`VelocityStudyOutcome` carry
the study's numbers.  The study itself, the scenario ``velocity-estimation``,
is :class:`~forcekit.studies._velocity_study.VelocityEstimationStudy`.

References
----------
Henriksson 2000, ch. 5 and Appendix C (the filter s/(0.01 s + 1)), sec. 6.3
and eqs. (4.7), (6.3) (the observer), Figs 5.5 and 6.3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg

from .._core import validate as v
from ..control import ObserverDesign
from ..models import PositionSensor
from ..simulation import SimulationResult
from ..studies import ScenarioOutcome

__all__ = ["VelocityEstimates", "VelocityStudyOutcome", "SensitivityCase", "filtered_derivative",
           "observer_estimates", "observer_load_bias"]


def filtered_derivative(q, Ts: float, Tf: float = 0.01, initial: float | None = None,
                        method: str = "foh") -> np.ndarray:
    """Velocity as the chapter-5 laws compute it: ``s/(Tf s + 1)`` of the position.

    ``method="foh"`` (default) is the ramp-invariant (first-order-hold)
    equivalent that forcekit's kernels use (``_derivative`` in
    :mod:`forcekit.control._kernels`), with the same recursion and arithmetic:
    with ``a = exp(-Ts/Tf)`` and ``b = 1 - (Tf/Ts)(1 - a)``,

        xf[k] = a xf[k-1] + (1 - a) q[k-1] + b (q[k] - q[k-1]),
        w[k]  = (q[k] - xf[k]) / Tf,

    i.e. ``((1 - a)/Ts)(z - 1)/(z - a)``: exact when q varies linearly between
    samples, unit gain on a ramp.

    ``method="zoh"`` is the step-invariant (zero-order-hold) equivalent that the
    kernels used before,

        w[k] = (q[k] - xf[k]) / Tf,    xf[k+1] = a xf[k] + (1 - a) q[k],

    i.e. ``(1/Tf)(z - 1)/(z - a)``; it treats the sampled position as a held
    signal and on a ramp of slope v settles at ``v Ts / ((1 - a) Tf)``, 1.27 v at
    Ts = 5 ms, Tf = 10 ms.

    Both start at rest on ``initial`` (default ``q[0]``, the first measurement,
    so there is no derivative kick).  The laws start at rest on the initial
    position the simulator gives them (the true x1(0)).

    Parameters
    ----------
    q : array_like (N,)
        Measured positions at the samples (rad).
    Ts : float
        Sample period (s).
    Tf : float
        Filter time constant (s); the thesis uses 0.01 (Appendix C).
    initial : float, optional
        Position (rad) the filter is at rest on before the first sample.
    method : {'foh', 'zoh'}
        Ramp-invariant (forcekit's kernels) or step-invariant discretisation.

    Returns
    -------
    ndarray (N,)
        Velocity estimate at each sample (rad/s).

    References
    ----------
    Henriksson 2000, ch. 5 and Appendix C (s/(0.01 s + 1)).
    """
    q = np.asarray(q, dtype=float).reshape(-1)
    Ts, Tf = v.positive("Ts", Ts), v.positive("Tf", Tf)
    if method not in ("foh", "zoh"):
        raise v._fail("method", method, "'foh' or 'zoh'")
    if q.size == 0:
        return np.empty(0)
    q0 = float(q[0]) if initial is None else v.real("initial", initial)
    # the same expressions as the controllers' packed parameters and the kernel
    a = math.exp(-Ts / Tf)
    inv_tf = 1.0 / Tf
    b = 1.0 - (Tf / Ts) * (1.0 - math.exp(-Ts / Tf))
    w = np.empty(q.size)
    xf = ep = q0
    if method == "foh":
        for k, e in enumerate(q.tolist()):
            xf = a * xf + (1.0 - a) * ep + b * (e - ep)
            ep = e
            w[k] = (e - xf) * inv_tf
    else:
        for k, e in enumerate(q.tolist()):
            w[k] = (e - xf) * inv_tf
            xf = a * xf + (1.0 - a) * e
    return w


def observer_estimates(observer: ObserverDesign, result: SimulationResult,
                       initial: float | None = None) -> np.ndarray:
    """Run an observer on a recorded run: its estimate at each sample.

    The implemented observer (6.3) of forcekit's kernels, a current estimator on
    the exactly sampled plant (:mod:`forcekit.control._observer`), with the same
    arithmetic::

        xbar_k = Phi xhat_{k-1} + Gu u_{k-1} + Gf F_{k-1},
        xhat_k = xbar_k + Kc (y_k - xbar_k[0]),

    fed with the commands applied to the plant (``result.u``), the measured
    positions y and the measured forces F (used only if the observer has a
    ``lever_arm``).  It starts at rest on ``initial`` (default the true x1(0),
    the position the simulator starts the laws on).  For the observer of the
    law that made the run this is that law's estimate (what
    :func:`~forcekit.simulation.replay` returns); for any other observer it is
    what that observer would have estimated from the same data.

    Parameters
    ----------
    observer : ObserverDesign
    result : SimulationResult
        The run; its Ts must be the observer's.
    initial : float, optional
        Motor and arm position (rad) of the initial estimate.

    Returns
    -------
    ndarray (N, 4)
        ``xhat`` at the N controller samples (one less than ``result.t``).
    """
    if not isinstance(observer, ObserverDesign):
        raise v._fail("observer", observer, "an ObserverDesign")
    if not isinstance(result, SimulationResult):
        raise v._fail("result", result, "a SimulationResult")
    if not math.isclose(observer.Ts, result.Ts, rel_tol=1e-12):
        raise v._fail("observer.Ts", observer.Ts, f"the run's Ts = {result.Ts:g}")
    N = result.t.size - 1
    y = result.position_measured[:N].tolist()
    u = result.u[:N].tolist()
    F = result.force_measured[:N].tolist()
    Phi = observer.Phi.tolist()
    Gu, Gf, Kc = observer.Gu.tolist(), observer.Gf.tolist(), observer.Kc.tolist()
    p0 = float(result.x[0, 0]) if initial is None else v.real("initial", initial)
    x = [p0, 0.0, p0, 0.0]
    out = np.empty((N, 4))
    for k in range(N):
        if k > 0:
            x0, x1, x2, x3 = x
            uk, fk = u[k - 1], F[k - 1]
            x = [P[0] * x0 + P[1] * x1 + P[2] * x2 + P[3] * x3 + gu * uk + gf * fk
                 for P, gu, gf in zip(Phi, Gu, Gf)]
        innovation = y[k] - x[0]
        x = [xi + kc * innovation for xi, kc in zip(x, Kc)]
        out[k] = x
    return out


def observer_load_bias(model, observer: ObserverDesign, force: float,
                       lever_arm: float) -> np.ndarray:
    """Stationary error ``xhat - x`` of the implemented observer under a constant force.

    The plant at rest feels the force F through the lever arm ``lever_arm`` g; the
    observer feeds it in through its own lever (``observer.lever_arm``, 0 for the
    thesis' observer).  With both at rest on the sampled model
    (``x = Phi x + Gu u + g G1 F``, ``G1`` the sampled load-torque column), the
    current estimator's error settles at

        e = (I - (I - Kc C) Phi)^-1 (I - Kc C) (Gf - g G1) F,

    whatever the command and the loop around it.  Its velocity entry is a
    nonzero motor-velocity estimate while the motor stands still; it vanishes
    when the observer knows the lever.

    Parameters
    ----------
    model : TwoMassJoint
    observer : ObserverDesign
    force : float
        F (N), positive like a contact force pushing the arm back.
    lever_arm : float
        The plant's lever arm g (m, motor side: Nm per N).

    Returns
    -------
    ndarray (4,)
        Error of [phi1, w1, phi2, w2] (rad, rad/s).
    """
    A, Bl = np.asarray(model.A, float), np.asarray(model.B_load, float)
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = A, Bl
    G1 = linalg.expm(M * observer.Ts)[:n, n]
    C = np.zeros(n)
    C[0] = 1.0
    IKC = np.eye(n) - np.outer(observer.Kc, C)
    rhs = IKC @ (np.asarray(observer.Gf, float) - v.nonnegative("lever_arm", lever_arm) * G1)
    return np.linalg.solve(np.eye(n) - IKC @ observer.Phi, rhs * v.real("force", force))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else math.nan


@dataclass(frozen=True, eq=False)
class VelocityEstimates:
    """The three velocity estimates of one run against the true motor velocity.

    Attributes
    ----------
    t : ndarray (N,)
        Sample times (s).
    true : ndarray (N,)
        True motor velocity x2 at the samples (rad/s).
    observer : ndarray (N,)
        The forcekit observer's estimate (measured force as input).
    thesis_observer : ndarray (N,)
        The thesis' observer's estimate (no force input).
    derivative : ndarray (N,)
        The filtered derivative s/(Tf s + 1) of the same measured positions.
    derivative_method : str
        Its discretisation ('foh' as the chapter-5 laws, or 'zoh').
    """

    t: np.ndarray
    true: np.ndarray
    observer: np.ndarray
    thesis_observer: np.ndarray
    derivative: np.ndarray
    derivative_method: str = "foh"

    @property
    def observer_error(self) -> np.ndarray:
        return self.observer - self.true

    @property
    def thesis_observer_error(self) -> np.ndarray:
        return self.thesis_observer - self.true

    @property
    def derivative_error(self) -> np.ndarray:
        return self.derivative - self.true

    def rms(self, start: float = -math.inf, stop: float = math.inf) -> tuple[float, float, float]:
        """(observer, thesis observer, derivative) RMS errors (rad/s) over start <= t < stop."""
        keep = (self.t >= start) & (self.t < stop)
        return (_rms(self.observer_error[keep]), _rms(self.thesis_observer_error[keep]),
                _rms(self.derivative_error[keep]))

    @property
    def rms_observer(self) -> float:
        """RMS error of the forcekit observer's velocity over the run (rad/s)."""
        return self.rms()[0]

    @property
    def rms_thesis_observer(self) -> float:
        """RMS error of the thesis' observer's velocity over the run (rad/s)."""
        return self.rms()[1]

    @property
    def rms_derivative(self) -> float:
        """RMS error of the filtered derivative over the run (rad/s)."""
        return self.rms()[2]

    @property
    def ratio(self) -> float:
        """rms_derivative / rms_observer: how many times smaller the forcekit observer's error is."""
        return self.rms_derivative / self.rms_observer

    @property
    def thesis_ratio(self) -> float:
        """rms_derivative / rms_thesis_observer (below 1: the derivative is the better)."""
        return self.rms_derivative / self.rms_thesis_observer


@dataclass(frozen=True)
class SensitivityCase:
    """The study's numbers with one setting changed (RMS errors in rad/s)."""

    label: str
    rms_observer: float
    rms_thesis_observer: float
    rms_derivative: float
    ratio: float
    thesis_ratio: float
    position_sensor: PositionSensor
    lever_arm: float
    observer_lever_arm: float
    loop: str = "forcekit"
    derivative_method: str = "foh"


@dataclass(frozen=True, eq=False)
class VelocityStudyOutcome(ScenarioOutcome):
    """A :class:`ScenarioOutcome` with the study's numbers.

    Attributes
    ----------
    estimates : VelocityEstimates
        The nominal run's signals.
    sensitivity : tuple of SensitivityCase
        The nominal case first, then one changed setting each.
    transient_until : float
        End (s) of the free-motion-and-impact window of :attr:`windows`.
    load_bias : ndarray (4,)
        Predicted stationary error of the thesis' observer at the nominal run's
        final force (:func:`observer_load_bias`).
    """

    estimates: VelocityEstimates | None = None
    sensitivity: tuple[SensitivityCase, ...] = ()
    transient_until: float = 1.0
    load_bias: np.ndarray | None = None

    @property
    def ratio(self) -> float:
        """rms(derivative) / rms(forcekit observer) of the nominal run."""
        return self.estimates.ratio

    @property
    def thesis_ratio(self) -> float:
        """rms(derivative) / rms(thesis' observer) of the nominal run."""
        return self.estimates.thesis_ratio

    @property
    def windows(self) -> dict[str, tuple[float, float, float]]:
        """(observer, thesis observer, derivative) RMS errors in the transient and in
        contact afterwards."""
        tu = self.transient_until
        return {f"t < {tu:g} s": self.estimates.rms(stop=tu),
                f"t >= {tu:g} s": self.estimates.rms(start=tu)}

    def table(self) -> list[dict[str, Any]]:
        """The sensitivity table as rows of plain values."""
        return [{"case": c.label, "rms_observer": c.rms_observer,
                 "rms_thesis_observer": c.rms_thesis_observer,
                 "rms_derivative": c.rms_derivative, "ratio": c.ratio,
                 "thesis_ratio": c.thesis_ratio} for c in self.sensitivity]
