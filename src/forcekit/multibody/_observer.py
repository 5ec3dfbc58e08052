"""The joint-velocity observer of the task-space laws: the rigid-body model, per-joint error dynamics.

Which observer
--------------
An observer on the **rigid-body model** of the arm (the law's own model copy,
:meth:`Arm.rigid`), with the model's acceleration as a known input::

    a = M(q)^-1 ( tau - b(q, w_hat) - J(q)^T f - d_v w_hat )          (the model's qdd)
    q_hat' = w_hat + l1 (q - q_hat)
    w_hat' = a     + l2 (q - q_hat)

``tau`` the commanded (clipped) joint torques, ``b`` gravity + Coriolis +
centrifugal (``mj_rne``), ``f`` the measured wrench the tool exerts (base
frame, tool site: the environment pushes back with ``-f``), ``d_v`` the model's
joint damping.  Where the model is right the estimation error of every joint
obeys its own linear second-order dynamics ``e'' + l1 e' + l2 e = 0``,
decoupled from the others and from the motion: the feedback linearisation
puts the nonlinearity in the known input.  The gains place each joint's pair
of poles on a second-order Butterworth pattern at ``observer_bandwidth_hz``
(``l1 = sqrt(2) w0``, ``l2 = w0^2``), the thesis' chapter-6 design (Appendix
B.4, ``polybutt``) applied joint by joint.  A model error (friction,
flexibility, load) enters as an acceleration disturbance ``delta`` and leaves a
velocity bias ``sqrt(2) delta / w0``: a faster observer is less biased but
passes more measurement noise.

Discretisation
--------------
The torque is held over each period, so over one period the acceleration is
held too (to first order) and the model is sampled exactly as a double
integrator, ``Phi = [[1, Ts], [0, 1]]``, ``Gamma = [Ts^2/2, Ts]``.  The observer
runs in current-estimator form (Franklin, Powell and Workman, sec. 8.2.2) as
:class:`forcekit.control.ObserverDesign` does for the joint::

    x_bar_k = Phi x_hat_{k-1} + Gamma a_{k-1}                 (predict)
    x_hat_k = x_bar_k + Kc (q_k - q_bar_k)                     (correct)

with ``Kc`` placing eig((I - Kc C) Phi) at ``exp(p_i Ts)``, the continuous
poles mapped exactly; it uses each measured angle in the period it arrives,
so the estimate does not lag the sampled measurement by half a period.

References
----------
Henriksson 2000, ch. 6, eq. (6.3), Appendix B.4; G. F. Franklin, J. D.
Powell, M. Workman, *Digital Control of Dynamic Systems*, 3rd ed., 1998,
sec. 8.2.2; the rigid-body model as the observer's input as in e.g. B.
Siciliano et al., *Robotics: Modelling, Planning and Control*, Springer 2009,
sec. 8.5 (decentralised vs centralised control with model feed-forward).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError

__all__ = ["JointObserver", "model_acceleration"]


def _bandwidths(value, n: int) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise ParameterError(f"observer_bandwidth_hz = {value!r}: expected a number or one per "
                             f"joint ({n}), each > 0 (Hz)") from None
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ParameterError(f"observer_bandwidth_hz = {np.asarray(value).tolist()!r}: expected "
                             "finite numbers > 0 (Hz)")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class JointObserver:
    """Per-joint position/velocity observer driven by the rigid-body model's acceleration.

    Parameters
    ----------
    n_joints : int
        Number of joints.
    Ts : float
        Controller period (s).
    bandwidth_hz : float or (n,) array
        The radius of each joint's Butterworth pole pair (Hz); must stay below
        the Nyquist frequency 1/(2 Ts).

    Notes
    -----
    State, ``3 n`` values: ``q_hat`` (n, rad), ``w_hat`` (n, rad/s) and the
    model acceleration ``a`` (n, rad/s^2) to be applied over the coming period.
    See the module's text for the model, the gains and the discretisation.
    """

    n_joints: int
    Ts: float
    bandwidth_hz: np.ndarray | float = 30.0

    def __post_init__(self) -> None:
        if isinstance(self.n_joints, bool) or not isinstance(self.n_joints, int) or self.n_joints < 1:
            raise ParameterError(f"JointObserver.n_joints = {self.n_joints!r}: expected an integer >= 1")
        object.__setattr__(self, "Ts", v.positive("JointObserver.Ts", self.Ts))
        bw = _bandwidths(self.bandwidth_hz, self.n_joints)
        nyquist = 0.5 / self.Ts
        if np.any(bw >= nyquist):
            raise ParameterError(f"observer_bandwidth_hz = {bw.tolist()}: expected below the Nyquist "
                                 f"frequency 1/(2 Ts) = {nyquist:g} Hz")
        object.__setattr__(self, "bandwidth_hz", bw)

    @property
    def state_size(self) -> int:
        return 3 * self.n_joints

    @property
    def continuous_poles(self) -> np.ndarray:
        """(n, 2) complex: each joint's Butterworth pole pair (rad/s)."""
        w0 = 2.0 * math.pi * self.bandwidth_hz
        c = np.exp(1j * 3.0 * math.pi / 4.0)
        return np.stack([w0 * c, w0 * np.conj(c)], axis=1)

    @property
    def continuous_gains(self) -> np.ndarray:
        """(n, 2): ``l1 = sqrt(2) w0``, ``l2 = w0^2`` of the continuous observer."""
        w0 = 2.0 * math.pi * self.bandwidth_hz
        return np.stack([math.sqrt(2.0) * w0, w0 ** 2], axis=1)

    @property
    def gains(self) -> np.ndarray:
        """(n, 2): the current-estimator gain ``Kc = (k1, k2)`` of each joint."""
        z = np.exp(self.continuous_poles * self.Ts)
        a1 = -(z[:, 0] + z[:, 1]).real          # z^2 + a1 z + a0
        a0 = (z[:, 0] * z[:, 1]).real
        # (I - Kc C) Phi = [[1 - k1, Ts (1 - k1)], [-k2, 1 - k2 Ts]]: det = 1 - k1,
        # trace = 2 - k1 - k2 Ts
        k1 = 1.0 - a0
        k2 = (2.0 - k1 + a1) / self.Ts
        return np.stack([k1, k2], axis=1)

    @property
    def discrete_poles(self) -> np.ndarray:
        """(n, 2) complex: eig((I - Kc C) Phi) per joint (= exp(poles Ts))."""
        out = []
        Ts = self.Ts
        for k1, k2 in self.gains:
            F = np.array([[1 - k1, Ts * (1 - k1)], [-k2, 1 - k2 * Ts]])
            out.append(np.sort_complex(np.linalg.eigvals(F)))
        return np.array(out)

    # --- the state ---------------------------------------------------------
    def initial_state(self, q0) -> np.ndarray:
        """At rest at the measured angles ``q0`` (rad): ``[q_hat, w_hat = 0, a = 0]``."""
        q0 = np.asarray(q0, dtype=float)
        n = self.n_joints
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ParameterError(f"q0 = {q0.tolist()!r}: expected {n} finite joint angles (rad)")
        return np.concatenate([q0, np.zeros(2 * n)])

    def correct(self, state: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Predict over the past period with the held acceleration, correct with the measured
        angles ``q`` (rad); updates ``state`` (its ``3 n`` slots) and returns ``w_hat``."""
        n, Ts = self.n_joints, self.Ts
        qh, wh, a = state[:n], state[n:2 * n], state[2 * n:3 * n]
        q_bar = qh + Ts * wh + 0.5 * Ts * Ts * a
        w_bar = wh + Ts * a
        err = q - q_bar
        K = self._gains
        state[:n] = q_bar + K[:, 0] * err
        state[n:2 * n] = w_bar + K[:, 1] * err
        return state[n:2 * n]

    def drive(self, state: np.ndarray, acceleration: np.ndarray) -> None:
        """Set the model acceleration (rad/s^2) held over the coming period."""
        n = self.n_joints
        a = np.asarray(acceleration, dtype=float)
        # a non-finite model acceleration (a singular mass matrix) is not a measurement
        state[2 * n:3 * n] = np.where(np.isfinite(a), a, 0.0)

    @functools.cached_property
    def _gains(self) -> np.ndarray:
        return self.gains


def model_acceleration(mass_matrix: np.ndarray, bias: np.ndarray, torque: np.ndarray,
                       jacobian: np.ndarray | None = None, wrench_exerted: np.ndarray | None = None,
                       damping: np.ndarray | None = None, velocity: np.ndarray | None = None
                       ) -> np.ndarray:
    """The rigid-body model's joint acceleration ``M^-1 (tau - b - J^T f - d_v w)`` (rad/s^2).

    ``jacobian`` (6, n) or (3, n) at the tool site, ``wrench_exerted`` the
    wrench the tool exerts (base frame, its first rows matching the
    Jacobian's); ``damping`` the model's joint damping (N m s/rad) at
    ``velocity``.
    """
    rhs = np.asarray(torque, dtype=float) - bias
    if jacobian is not None and wrench_exerted is not None:
        f = np.asarray(wrench_exerted, dtype=float)[: jacobian.shape[0]]
        if np.all(np.isfinite(f)):
            rhs = rhs - jacobian.T @ f
    if damping is not None and velocity is not None:
        rhs = rhs - damping * velocity
    try:
        return np.linalg.solve(mass_matrix, rhs)
    except np.linalg.LinAlgError:
        return np.zeros_like(rhs)
