"""Admittance control for position-controlled arms: the measured force shapes the reference.

An arm whose joints follow position commands (an industrial controller's
servo, :class:`MujocoArm` with ``command_mode="position"``) cannot take a
torque; admittance control gives it a compliance by moving its reference.  The
compliant frame ``x_c = x_r + e`` obeys, per task axis::

    M e'' + D e' + K e = -f                                         (the admittance)

(``f`` the measured wrench the tool exerts, so ``-f`` is what the environment
pushes back with; ``x_r`` the trajectory), and the joints are commanded to
``x_c`` by a damped least-squares inverse-kinematics step from the last
command, ``q_c <- q_c + J^+(q_c) (x_c - x(q_c))`` (Wampler 1986): the command
stays a smooth function of the force, whatever the measured joint noise.
Against a spring surface the rest point is ``K e = -f``: along the normal
``F_inf = K (x_r - x_inf)``, the (5.5)-(5.6) equilibrium of impedance control,
where the position servo is stiff.  The admittance is integrated exactly for
the force held over the period (the 2x2 ``expm`` per axis, diagonal M, D, K).

References
----------
W. S. Newman, "Stability and performance limits of interaction controllers",
ASME J. Dyn. Syst. Meas. Control 114(4), 1992; B. Siciliano, L. Villani,
*Robot Force Control*, Kluwer 1999, sec. 3.4 (admittance control of
position-controlled manipulators); C. W. Wampler 1986 (damped least squares);
ros2_controllers' admittance_controller (the same structure).
"""

from __future__ import annotations

import functools
import math
from dataclasses import KW_ONLY, dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ..control import Tunable
from ._impedance import scale_tunables
from ._task_law import TaskLaw, _pinv

__all__ = ["Admittance"]


def _diagonal(name: str, value, *, positive: bool) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected a number or 3 numbers (one per axis)") from None
    bad = (a <= 0) if positive else (a < 0)
    if not np.all(np.isfinite(a)) or np.any(bad):
        raise ParameterError(f"{name} = {np.asarray(value).tolist()!r}: expected finite numbers "
                             f"{'> 0' if positive else '>= 0'}, one per axis")
    a.setflags(write=False)
    return a


def _admittance_step(M: float, D: float, K: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    # exact zero-order-hold sampling of M e'' + D e' + K e = u: (Phi, Gamma)
    from scipy.linalg import expm   # on first use: building a law needs no SciPy

    A = np.array([[0.0, 1.0, 0.0], [-K / M, -D / M, 1.0 / M], [0.0, 0.0, 0.0]])
    E = expm(A * Ts)
    return E[:2, :2].copy(), E[:2, 2].copy()


@dataclass(frozen=True, eq=False)
class Admittance(TaskLaw):
    """Admittance control: joint position commands (rad) from a force-shaped reference.

    Parameters
    ----------
    arm : Arm
    M_kg, D_Ns_per_m, K_N_per_m : float or (3,)
        The admittance's mass (> 0), damping and stiffness (>= 0) per base axis.
    ik_damping : float
        The damping of the inverse-kinematics step's DLS inverse.
    stiffness_scale, damping_scale : float
        The tunable scales ``K`` and ``D``.
    **common
        See :class:`~forcekit.multibody.TaskLaw` (trajectory, Ts, wrench,
        velocity: the estimate it reports; with ``"observer"`` the observer runs
        without a model input, a kinematic tracking filter, since a
        position-controlled arm's torques are not known).

    Notes
    -----
    ``command_mode = "position"``: :meth:`step` returns the joints' position
    commands (rad), not torques.  A position task only.
    """

    command_mode = "position"

    _: KW_ONLY
    M_kg: Any = 2.0
    D_Ns_per_m: Any = 120.0
    K_N_per_m: Any = 800.0
    ik_damping: float = 0.01
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0

    def __post_init__(self) -> None:
        self._check_base()
        name = type(self).__name__
        if self.task != "position":
            raise ParameterError(f"{name}.task = {self.task!r}: expected 'position' (the "
                                 "admittance shapes the tool's position)")
        object.__setattr__(self, "M_kg", _diagonal(f"{name}.M_kg", self.M_kg, positive=True))
        object.__setattr__(self, "D_Ns_per_m", _diagonal(f"{name}.D_Ns_per_m", self.D_Ns_per_m,
                                                         positive=False))
        object.__setattr__(self, "K_N_per_m", _diagonal(f"{name}.K_N_per_m", self.K_N_per_m,
                                                        positive=False))
        from .._core import validate as v

        object.__setattr__(self, "ik_damping", v.positive(f"{name}.ik_damping", self.ik_damping))
        object.__setattr__(self, "stiffness_scale", v.nonnegative(f"{name}.stiffness_scale",
                                                                  self.stiffness_scale))
        object.__setattr__(self, "damping_scale", v.nonnegative(f"{name}.damping_scale",
                                                                self.damping_scale))

    def _law_state_names(self) -> tuple[str, ...]:
        n = self.n_joints
        return (tuple(f"e[{i}]" for i in range(3)) + tuple(f"e_rate[{i}]" for i in range(3))
                + tuple(f"q_command[{j}]" for j in range(n)))

    def initial_state(self, position0, reference0=None) -> np.ndarray:
        state = super().initial_state(position0, reference0)
        n = self.n_joints
        state[-n:] = np.asarray(position0, dtype=float).reshape(-1)
        return state

    def tunable(self) -> dict[str, Tunable]:
        """``K`` and ``D``: scales of the admittance's stiffness and damping."""
        return {t.name: t for t in scale_tunables(self.stiffness_scale, self.damping_scale,
                                                  "admittance's")}

    def _tunable_fields(self) -> dict[str, str]:
        return {"K": "stiffness_scale", "D": "damping_scale"}

    @functools.lru_cache(maxsize=8)
    def _sampled(self, k_scale: float, d_scale: float):
        return [_admittance_step(float(self.M_kg[i]), d_scale * float(self.D_Ns_per_m[i]),
                                 k_scale * float(self.K_N_per_m[i]), self.Ts) for i in range(3)]

    def step_packed(self, p, state: np.ndarray, measurement) -> np.ndarray:
        """One sample: the joints' position commands (rad); ``state`` updated in place."""
        m = self._vector(measurement)
        layout = self.layout
        n, model = self.n_joints, self._model
        kin = model.kin
        lo = self._law_offset
        e, de, q_c = state[lo:lo + 3], state[lo + 3:lo + 6], state[lo + 6:lo + 6 + n]
        t = float(m[0])
        q = np.array(m[1:1 + n], dtype=float)
        o = self._velocity_offset
        if self.velocity == "observer":
            self.observer.correct(state[o:o + 3 * n], q)
        elif self.velocity == "derivative":
            a = math.exp(-self.Ts / self.derivative_time_constant_s)
            state[o + n:o + 2 * n] = (a * state[o + n:o + 2 * n]
                                      + (1.0 - a) / self.Ts * (q - state[o:o + n]))
            state[o:o + n] = q
        else:
            state[o:o + n] = q
            state[o + n:o + 2 * n] = m[layout.true_state][1::4]
        if not np.all(np.isfinite(q)):
            return q_c.copy()                           # hold the last command
        kin.update(q)
        raw = np.asarray(m[layout.wrench_slice], dtype=float)
        wo = self._wrench_offset
        ws = state[wo:wo + int(model.wrench.state_size)]
        f = (np.asarray(model.wrench.process(ws, raw, np.asarray(kin.sensor_rotation)), dtype=float)
             if np.all(np.isfinite(raw)) else np.zeros(6))
        for i, (Phi, Gam) in enumerate(self._sampled(float(p[0]), float(p[1]))):
            x = Phi @ np.array([e[i], de[i]]) + Gam * (-f[i])
            e[i], de[i] = x
        if self.trajectory is None:
            x_r = np.array(state[0:3])
        else:
            x_r = np.asarray(self.trajectory.position(t), dtype=float)
        target = x_r + e
        kin.update(q_c)
        step = _pinv(np.asarray(kin.jacobian)[:3], self.ik_damping) @ (target - kin.position)
        q_new = q_c + step
        q_c[:] = np.where(np.isfinite(q_new), q_new, q_c)
        return q_c.copy()
