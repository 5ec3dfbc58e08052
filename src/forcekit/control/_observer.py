"""Full-order observers for the joint: Butterworth pole placement and Kalman filter.

Design is continuous, eq. (6.3): ``xhat' = A xhat + B u + Ko (y - C xhat)``,
with the observer poles ``p_i`` = eig(A - Ko C).

Implementation at the controller period Ts.  The command is held between
samples, so the plant is sampled exactly by ``x+ = Phi x + Gu u`` with
``Phi = expm(A Ts)``.  The observer runs on that exact model in current-estimator
form (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
sec. 8.2.2), which uses each measurement at once::

    xbar_k = Phi xhat_{k-1} + Gu u_{k-1} + Gf F_{k-1}      (predict)
    xhat_k = xbar_k + Kc (y_k - C xbar_k)                   (correct)

with Kc placing eig((I - Kc C) Phi) at ``exp(p_i Ts)``: the continuous design's
poles, mapped exactly.  Why this and not a discretised observer ODE: the
measurement y is a sample of a moving position, not a held signal, so
integrating (6.3) with y held (or even linearly interpolated) makes the estimate
lag by about half a sample, a velocity error proportional to the acceleration;
on the exact sampled model the estimation error obeys the designed dynamics
whatever the motion.

Optionally the observer also takes the measured force as a known input through
the arm's load-torque column (``Gf = g * integral expm(A s) ds B_load``, the force
held over the sample).  The thesis' observer omits it (its model (4.7) has no
load input); without it a constant contact force biases the estimate, the
velocity included.

References
----------
Henriksson 2000, eq. (6.3) and Appendix B.4 (``polybutt(4, 110)``, ``place``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import warnings

from .._core import validate as v
from .._core.lazy import lazy_module
from .._core.deprecation import renamed_keyword
from .._core.errors import ParameterError

linalg = lazy_module("scipy.linalg")   # imported on first use: reading a scenario needs none

__all__ = ["ObserverDesign", "butterworth_poles", "place_observer", "butterworth_observer",
           "kalman_observer"]


@dataclass(frozen=True, eq=False)
class ObserverDesign:
    """A full-order observer and its exact discrete implementation.

    Attributes
    ----------
    Ko : ndarray (4,)
        Continuous observer gain of (6.3).
    poles : ndarray (4,) complex
        Eigenvalues of A - Ko C (rad/s).
    method : str
        How Ko was found ('butterworth', 'poles' or 'kalman').
    Ts : float
        Sample period of the implementation (s).
    Phi, Gu : ndarray
        The exactly sampled plant, x+ = Phi x + Gu u.
    Gf : ndarray (4,)
        Force input of the sampled model (zero unless ``lever_arm`` > 0).
    Kc : ndarray (4,)
        Current-estimator gain: eig((I - Kc C) Phi) = exp(poles Ts).
    lever_arm : float
        Lever arm (m, motor side; Nm of arm torque per newton) through which the
        measured force enters the observer as a load torque on the arm, like
        :attr:`ContactSpring.lever_arm <forcekit.models.ContactSpring.lever_arm>`;
        0 (the thesis' observer) leaves the force out.
    """

    Ko: np.ndarray
    poles: np.ndarray
    method: str
    Ts: float
    Phi: np.ndarray
    Gu: np.ndarray
    Gf: np.ndarray
    Kc: np.ndarray
    lever_arm: float = 0.0

    @property
    def load_gain(self) -> float:
        """Deprecated name of :attr:`lever_arm`."""
        warnings.warn("ObserverDesign.load_gain is deprecated: use lever_arm", DeprecationWarning,
                      stacklevel=2)
        return self.lever_arm

    @property
    def discrete_poles(self) -> np.ndarray:
        """Eigenvalues of the estimation error's dynamics (I - Kc C) Phi: exp(poles Ts)."""
        C = np.zeros(self.Phi.shape[0])
        C[0] = 1.0
        return np.sort_complex(np.linalg.eigvals((np.eye(C.size) - np.outer(self.Kc, C)) @ self.Phi))


def butterworth_poles(order: int, radius: float) -> np.ndarray:
    """Poles of an analog Butterworth filter of cut-off ``radius`` (rad/s): MATLAB's ``polybutt``.

    They lie on the left half of the circle of that radius, evenly spaced.
    """
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ParameterError(f"order = {order!r}: expected a whole number >= 1")
    radius = v.positive("radius", radius)
    from scipy.signal import buttap  # scipy.signal costs ~1 s to import: only here

    _, p, _ = buttap(int(order))
    return np.sort_complex(p * radius)


def _check_observable(A, C) -> None:
    n = A.shape[0]
    obsv = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(n)])
    s = np.linalg.svd(obsv, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        raise ParameterError(
            f"the model is not observable from the motor position (observability matrix rank "
            f"{int(np.sum(s > 1e-10 * s[0]))} < {n}): no observer reconstructs every state")


def _sampled_plant(A, B, Bf, Ts):
    """Phi, Gu, Gf of the plant sampled with held inputs (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = A
    M[:n, n] = B
    M[:n, n + 1] = Bf
    T = linalg.expm(M * Ts)
    return T[:n, :n], T[:n, n], T[:n, n + 1]


def _place(A, C, poles) -> np.ndarray:
    """Gain K with eig(A - K C) = poles, for one output (repeated poles included)."""
    import control  # here, not at import: python-control loads matplotlib and scipy.signal

    try:
        return np.asarray(control.place(A.T, C.T, poles)).reshape(-1)
    except ValueError:
        # python-control's place refuses repeated poles; Ackermann's formula does not
        try:
            return np.asarray(control.acker(A.T, C.T, poles)).reshape(-1)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ParameterError(f"poles = {np.asarray(poles).tolist()}: cannot be placed ({exc})") from None


def _check_conjugate_pairs(poles: np.ndarray) -> None:
    """Complex poles of a real system come in conjugate pairs."""
    rest = list(poles[np.abs(poles.imag) > 1e-12 * np.maximum(1.0, np.abs(poles))])
    while rest:
        p = rest.pop()
        match = [i for i, q in enumerate(rest) if abs(q - np.conj(p)) <= 1e-9 * max(1.0, abs(p))]
        if not match:
            raise ParameterError(f"poles: {p} has no complex conjugate: expected conjugate pairs")
        rest.pop(match[0])


def _finish(model, Ko, method, Ts, lever_arm, target=None) -> ObserverDesign:
    A, B, C = (np.asarray(a, float) for a in (model.A, model.B, model.C))
    C = C.reshape(1, -1)
    Ts = v.positive("Ts", Ts)
    lever_arm = v.nonnegative("lever_arm", lever_arm)
    poles = np.linalg.eigvals(A - np.outer(Ko, C))
    if not np.all(poles.real < 0):
        raise ParameterError(f"observer poles {poles}: expected all in the open left half-plane")
    Bf = lever_arm * np.asarray(model.B_load, float) if lever_arm else np.zeros(A.shape[0])
    Phi, Gu, Gf = _sampled_plant(A, B, Bf, Ts)
    # sampling loses observability when two modes alias onto one discrete eigenvalue
    # (Kalman, Ho & Narendra 1963): exp(l_i Ts) = exp(l_j Ts) for l_i != l_j
    lam = np.linalg.eigvals(A)
    z = np.exp(lam * Ts)
    scale_l, scale_z = max(1.0, np.abs(lam).max()), max(1.0, np.abs(z).max())
    aliased = any(abs(z[i] - z[j]) <= 1e-6 * scale_z and abs(lam[i] - lam[j]) > 1e-6 * scale_l
                  for i in range(lam.size) for j in range(i))
    if aliased:
        raise ParameterError(
            f"Ts = {Ts!r}: the plant sampled at this period is not observable from the motor "
            "position (a sample period at a multiple of pi over a mode frequency hides that mode)")
    # current estimator: eig((I - Kc C) Phi) = eig(Phi - Kp C) with Kp = Phi Kc; aim at the
    # requested poles (not their computed values) so repeated poles map exactly
    Kp = _place(Phi, C, np.exp((poles if target is None else target) * Ts))
    Kc = np.linalg.solve(Phi, Kp)
    return ObserverDesign(Ko=v.frozen(Ko), poles=v.frozen(np.sort_complex(poles)), method=method,
                          Ts=Ts, Phi=v.frozen(Phi), Gu=v.frozen(Gu), Gf=v.frozen(Gf), Kc=v.frozen(Kc),
                          lever_arm=lever_arm)


def place_observer(model, poles, Ts: float = 0.005, *, lever_arm: float = 0.0,
                   method: str = "poles", load_gain: float | None = None) -> ObserverDesign:
    """Observer gain placing the eigenvalues of A - Ko C at ``poles`` (rad/s).

    ``lever_arm`` (m) feeds the measured force into the observer through the
    arm's load-torque column, as the contact's lever arm loads the plant; 0 is
    the thesis' observer.  ``load_gain`` is its deprecated name.
    """
    lever_arm = renamed_keyword("place_observer", "lever_arm", lever_arm, "load_gain", load_gain,
                                new_default=0.0)
    A, C = np.asarray(model.A, float), np.asarray(model.C, float).reshape(1, -1)
    poles = np.asarray(poles, dtype=complex).reshape(-1)
    if poles.size != A.shape[0] or not np.all(np.isfinite(poles)):
        raise ParameterError(f"poles = {poles.tolist()}: expected {A.shape[0]} finite poles")
    if not np.all(poles.real < 0):
        raise ParameterError(f"poles = {poles.tolist()}: expected all in the open left half-plane")
    _check_conjugate_pairs(poles)
    _check_observable(A, C)
    Ko = _place(A, C, poles)
    return _finish(model, Ko, method, Ts, lever_arm, target=poles)


def butterworth_observer(model, radius: float = 110.0, order: int = 4, Ts: float = 0.005,
                         *, lever_arm: float = 0.0, load_gain: float | None = None) -> ObserverDesign:
    """Observer with poles on a Butterworth pattern of ``radius`` (rad/s), as Appendix B.4.

    ``lever_arm`` (m) as for :func:`place_observer` (``load_gain``: its deprecated name).
    """
    lever_arm = renamed_keyword("butterworth_observer", "lever_arm", lever_arm, "load_gain", load_gain,
                                new_default=0.0)
    if order != np.asarray(model.A).shape[0]:
        raise ParameterError(f"order = {order}: expected the model order {np.asarray(model.A).shape[0]}")
    return place_observer(model, butterworth_poles(order, radius), Ts, lever_arm=lever_arm,
                          method="butterworth")


def kalman_observer(model, process_noise: float, measurement_noise: float, Ts: float = 0.005,
                    *, process_input=None, lever_arm: float = 0.0,
                    load_gain: float | None = None) -> ObserverDesign:
    """Steady-state Kalman filter gain: Ko = P C^T / r with the filter Riccati equation.

    Parameters
    ----------
    process_noise : float
        Intensity of white torque noise on the motor (Nm^2 s), entering through
        ``process_input`` (default the torque input B).
    measurement_noise : float
        Intensity of the position noise (rad^2 s); for a sampled sensor of
        variance sigma^2 at period Ts, about sigma^2 Ts.
    process_input : array_like (4,), optional
        Where the process noise enters.
    lever_arm : float
        Feed the measured force in through the arm's lever arm (m); 0 as the thesis.
    load_gain : float, optional
        Deprecated name of ``lever_arm``.
    """
    lever_arm = renamed_keyword("kalman_observer", "lever_arm", lever_arm, "load_gain", load_gain,
                                new_default=0.0)
    A, B, C = (np.asarray(a, float) for a in (model.A, model.B, model.C))
    q = v.positive("process_noise", process_noise)
    r = v.positive("measurement_noise", measurement_noise)
    G = B if process_input is None else np.asarray(process_input, float).reshape(-1)
    _check_observable(A, C.reshape(1, -1))
    P = linalg.solve_continuous_are(A.T, C.reshape(-1, 1), q * np.outer(G, G), np.array([[r]]))
    Ko = (P @ C) / r
    return _finish(model, Ko, "kalman", Ts, lever_arm)
