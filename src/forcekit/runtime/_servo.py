"""The robot's own joint servo: position or velocity references turned into motor torque.

Each joint of the IRB2000 has a built-in cascaded controller (Henriksson 2000,
ch. 3): a position loop whose output is the velocity reference of an inner
velocity loop, the velocity being the differentiated, low-pass filtered
position.  The excitation tool of the thesis (Exc_handler) plays position or
velocity references through it, or bypasses it with a torque input.
:class:`ServoJoint` is that servo around any torque backend: it takes
references in :meth:`~ServoJoint.write` and writes torques to the backend it
wraps, once per period::

    w_hat[k]  = a w_hat[k-1] + (1 - a) (q[k] - q[k-1]) / Ts        a = exp(-Ts / Tf)
    w_ref[k]  = kp (r[k] - q[k])        (position mode: the outer P loop)
              = r[k]                    (velocity mode: the reference itself)
    e[k]      = w_ref[k] - w_hat[k]
    tau[k]    = sat(kv e[k] + ki I[k])   I[k+1] = I[k] + Ts e[k] (held while saturated)

with ``sat`` the servo's torque limit and slew-rate limit (the drive's own
limits).  The torque actually applied each cycle is kept
(:attr:`ServoJoint.applied`): it, not the reference, is the input of an
identification experiment.  The data are then closed-loop data; the plant is
still identifiable from (applied torque, measured position), because the
torque is what drives the plant: without measurement noise any consistent
estimator recovers it (an output-error fit is exact), with noise the
prediction-error method with a noise model (``TwoMassPEM(method="innovation")``,
the direct approach) stays consistent where output error is biased by the
feedback (Ljung 1999, sec. 13.4).

References
----------
Henriksson 2000, ch. 3 (the IRB2000's cascaded joint controllers, the
Exc_handler), sec. 4.2 (the experiments); L. Ljung, *System Identification:
Theory for the User*, 2nd ed., 1999, sec. 13.4 (identification in closed loop:
the direct approach); K. J. Åström and T. Hägglund, *Advanced PID Control*,
2006, sec. 3.5 (anti-windup by conditional integration).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._backend import RobotBackend

__all__ = ["ServoJoint", "SERVO_MODES"]

ServoMode = Literal["position", "velocity"]
SERVO_MODES = ("position", "velocity")


class ServoJoint(RobotBackend):
    """A one-joint torque backend behind the robot's cascaded position/velocity servo.

    ``write(r)`` takes a position reference (rad, ``mode="position"``) or a
    velocity reference (rad/s, ``mode="velocity"``) and writes the servo's
    torque to the wrapped backend; ``read`` passes the wrapped backend's
    measurement through (the servo keeps the position it needs).

    Parameters
    ----------
    backend : RobotBackend
        A one-joint backend taking motor torque (e.g. :class:`SimulatedJoint`).
    mode : {'position', 'velocity'}
        What :meth:`write` takes.
    kp : float
        Position-loop gain (1/s), > 0: velocity reference per rad of position error.
    kv : float
        Velocity-loop gain (Nm s/rad), > 0.
    ki : float
        Velocity-loop integral gain (Nm/rad), >= 0.
    velocity_filter : float
        Time constant Tf of the low-pass filter on the differentiated position (s), > 0.
    torque_limit : float
        The drive's saturation (Nm), > 0 (inf: none).
    torque_rate : float
        The drive's slew-rate limit (Nm/s), > 0 (inf: none).

    Attributes
    ----------
    applied : ndarray
        The torque written to the wrapped backend at each cycle so far (Nm).
    references : ndarray
        The references taken at each cycle so far (rad or rad/s).

    Notes
    -----
    The default gains suit the joint of eq. (4.7) at 200 Hz: a velocity loop of
    about 30 rad/s on the rigid-body inertia J1 + J2 = 3.4e-3 kg m^2 and a
    position loop of 10 rad/s, both well below the joint's resonance (about
    92 and 141 rad/s), so the servo does not excite it by itself.
    A stop removes the torque (``stop()`` writes zero to the wrapped backend,
    then stops it); the runtime loop knows a reference backend by
    :attr:`command_mode` and never writes it a zero reference on stopping.
    """

    def __init__(self, backend: RobotBackend, *, mode: ServoMode = "position", kp: float = 10.0,
                 kv: float = 0.1, ki: float = 0.5, velocity_filter: float = 0.01,
                 torque_limit: float = math.inf, torque_rate: float = math.inf) -> None:
        if not isinstance(backend, RobotBackend):
            raise ParameterError(f"backend = {backend!r:.80}: expected a RobotBackend "
                                 "(e.g. forcekit.runtime.SimulatedJoint)")
        if isinstance(backend, ServoJoint):
            raise ParameterError("backend: a ServoJoint: expected a torque backend (one servo "
                                 "per joint)")
        if backend.n_joints != 1 or getattr(backend, "command_mode", "torque") != "torque":
            raise ParameterError(f"backend: {backend.n_joints} joint(s) taking "
                                 f"{getattr(backend, 'command_mode', 'torque')}: expected one "
                                 "joint taking motor torque")
        if mode not in SERVO_MODES:
            raise ParameterError(f"ServoJoint.mode = {mode!r}: expected 'position' or 'velocity'")
        self.backend = backend
        self.mode = mode
        self.command_mode = mode
        self.kp = v.positive("ServoJoint.kp", kp)
        self.kv = v.positive("ServoJoint.kv", kv)
        self.ki = v.nonnegative("ServoJoint.ki", ki)
        self.velocity_filter = v.positive("ServoJoint.velocity_filter", velocity_filter)
        self.torque_limit = v.positive("ServoJoint.torque_limit", torque_limit, allow_inf=True)
        self.torque_rate = v.positive("ServoJoint.torque_rate", torque_rate, allow_inf=True)
        self.provides_true_state = backend.provides_true_state
        self._Ts = math.nan
        self._applied: list[float] = []
        self._references: list[float] = []

    @property
    def layout(self):
        return self.backend.layout

    # --- RobotBackend --------------------------------------------------------------------
    def start(self, Ts: float, n_cycles: int) -> None:
        self._Ts = v.positive("Ts", Ts)
        self._a = math.exp(-self._Ts / self.velocity_filter)
        self._q = self._q_last = math.nan
        self._w_hat = 0.0
        self._integral = 0.0
        self._last_torque = 0.0
        self._applied, self._references = [], []
        self.backend.start(Ts, n_cycles)

    def warm_up(self) -> None:
        self.backend.warm_up()

    def read(self, m: np.ndarray) -> bool:
        fresh = self.backend.read(m)
        q = float(m[self.backend.layout.position][0])
        if fresh and math.isfinite(q):           # a held reading gives the servo no news
            if math.isfinite(self._q_last):
                rate = (q - self._q_last) / self._Ts
                self._w_hat = self._a * self._w_hat + (1.0 - self._a) * rate
            self._q_last = self._q = q
        return fresh

    def write(self, reference) -> None:
        r = float(reference)
        if not math.isfinite(r):
            raise ParameterError(f"ServoJoint.write: reference = {r!r}: expected a finite "
                                 f"{self.mode} reference")
        if math.isnan(self._q):
            raise ParameterError("ServoJoint.write: no measurement yet: expected read() first")
        w_ref = self.kp * (r - self._q) if self.mode == "position" else r
        e = w_ref - self._w_hat
        wanted = self.kv * e + self.ki * self._integral
        torque = min(max(wanted, -self.torque_limit), self.torque_limit)
        du = self.torque_rate * self._Ts
        torque = min(max(torque, self._last_torque - du), self._last_torque + du)
        if torque == wanted or (wanted - torque) * e < 0:   # integrate unless it winds up
            self._integral += self._Ts * e
        self.backend.write(torque)
        self._last_torque = torque
        self._applied.append(torque)
        self._references.append(r)

    def stop(self) -> None:
        try:
            self.backend.write(0.0)               # the servo lets go: no torque, then the brakes
        finally:
            self.backend.stop()

    # --- records -------------------------------------------------------------------------
    @property
    def applied(self) -> np.ndarray:
        return np.array(self._applied)

    @property
    def references(self) -> np.ndarray:
        return np.array(self._references)

    def __getattr__(self, name: str):
        # the wrapped backend's own records (states, forces, events of a SimulatedJoint)
        if name.startswith("_") or name == "backend":
            raise AttributeError(name)
        return getattr(self.backend, name)
