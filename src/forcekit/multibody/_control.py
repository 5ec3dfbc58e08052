"""Task-space impedance control of the planar arm, from measured joint angles only.

The law of eq. (5.2) written over vectors and matrices::

    tau = J(q)^T ( K (x_r - x(q)) - D J(q) w ) + g(q)

with the tip position x(q) and Jacobian J(q) from the controller's own copy of
the arm model (MuJoCo kinematics), gravity compensation g(q), and joint
velocities w estimated, as in chapter 5, by the filtered derivative
s/(Tf s + 1) of the measured angles (its ramp-invariant discretisation).  In
contact with a spring k the tip settles where K (x_r - x) = F, so along the
screen's normal x_inf = (K xr + k xc)/(K + k): eqs. (5.5)-(5.6) in 2-D.

References
----------
N. Hogan, "Impedance control: an approach to manipulation", ASME J. Dyn. Syst.
Meas. Control 107, 1985; Henriksson 2000, eqs. (5.2), (5.5)-(5.6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._arm import PlanarArm, mujoco_module

__all__ = ["TaskSpaceImpedance"]


def _spd(name: str, M, *, semi: bool) -> np.ndarray:
    A = np.asarray(M, dtype=float)
    if A.ndim == 0 or A.ndim == 1:
        A = np.diag(np.broadcast_to(A, (2,)).astype(float))
    if A.shape != (2, 2) or not np.all(np.isfinite(A)):
        raise ParameterError(f"{name} = {np.asarray(M).tolist()!r}: expected a finite 2x2 matrix "
                             "(or a number / two numbers for a diagonal one)")
    if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, np.abs(A).max())):
        raise ParameterError(f"{name} = {A.tolist()!r}: expected a symmetric matrix")
    low = np.linalg.eigvalsh(A)[0]
    if low < 0 or (not semi and low <= 0):
        raise ParameterError(f"{name} = {A.tolist()!r}: expected positive {'semi-' if semi else ''}"
                             f"definite (smallest eigenvalue {low:.3g})")
    A = A.copy()
    A.setflags(write=False)
    return A


@dataclass(frozen=True, eq=False)
class TaskSpaceImpedance:
    """Cartesian impedance control of the tip (N/m, N s/m), velocity from positions.

    Parameters
    ----------
    arm : PlanarArm
        The arm the controller believes in (kinematics, gravity).
    K : 2x2 array or float
        Desired stiffness (N/m), symmetric positive definite.
    D : 2x2 array or float
        Desired damping (N s/m), symmetric positive semi-definite.
    Ts : float
        Sample period (s).
    derivative_time_constant : float
        Tf of the filtered derivative s/(Tf s + 1) (s).
    gravity_compensation : bool
        Add g(q) of the controller's model.
    """

    arm: PlanarArm
    K: np.ndarray = field(default_factory=lambda: np.diag([200.0, 200.0]))
    D: np.ndarray = field(default_factory=lambda: np.diag([20.0, 20.0]))
    Ts: float = 0.005
    derivative_time_constant: float = 0.01
    gravity_compensation: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.arm, PlanarArm):
            raise ParameterError(f"arm = {self.arm!r}: expected a PlanarArm")
        object.__setattr__(self, "K", _spd("TaskSpaceImpedance.K", self.K, semi=False))
        object.__setattr__(self, "D", _spd("TaskSpaceImpedance.D", self.D, semi=True))
        object.__setattr__(self, "Ts", v.positive("TaskSpaceImpedance.Ts", self.Ts))
        object.__setattr__(self, "derivative_time_constant",
                           v.positive("TaskSpaceImpedance.derivative_time_constant",
                                      self.derivative_time_constant))
        if not isinstance(self.gravity_compensation, bool):
            raise ParameterError(f"gravity_compensation = {self.gravity_compensation!r}: "
                                 "expected True or False")

    def session(self, q0) -> _Session:
        """A stepper with its state, started at rest at the measured angles ``q0`` (rad)."""
        return _Session(self, np.asarray(q0, dtype=float))


class _Session:
    """The controller's state: its model data, the last angles and the velocity estimate."""

    __slots__ = ("law", "_mj", "_data", "_site", "_jac", "_rne", "_q_prev", "_w", "_a", "_gain")

    def __init__(self, law: TaskSpaceImpedance, q0: np.ndarray) -> None:
        mj = mujoco_module()
        self.law, self._mj = law, mj
        self._data = mj.MjData(law.arm.model)
        self._site = mj.mj_name2id(law.arm.model, mj.mjtObj.mjOBJ_SITE, "tip")
        self._jac = np.zeros((3, law.arm.model.nv))
        self._rne = np.zeros(law.arm.model.nv)
        if q0.shape != (2,) or not np.all(np.isfinite(q0)):
            raise ParameterError(f"q0 = {q0.tolist()!r}: expected two finite joint angles (rad)")
        self._q_prev, self._w = q0.copy(), np.zeros(2)
        self._a = math.exp(-law.Ts / law.derivative_time_constant)
        self._gain = (1.0 - self._a) / law.Ts          # ramp-invariant s/(Tf s + 1)

    def tip(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (x, z) (m) and its 2x2 Jacobian at the angles ``q``."""
        mj, d, arm = self._mj, self._data, self.law.arm
        d.qpos[:2] = q
        d.qvel[:] = 0.0
        mj.mj_kinematics(arm.model, d)
        mj.mj_comPos(arm.model, d)
        mj.mj_jacSite(arm.model, d, self._jac, None, self._site)
        return d.site_xpos[self._site][[0, 2]].copy(), self._jac[[0, 2], :2].copy()

    def step(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Joint torques (N m) for this sample's measured angles ``q`` (rad) and tip reference (m)."""
        law = self.law
        self._w = self._a * self._w + self._gain * (q - self._q_prev)
        self._q_prev = q.copy()
        x, J = self.tip(q)
        tau = J.T @ (law.K @ (reference - x) - law.D @ (J @ self._w))
        if law.gravity_compensation:
            # inverse dynamics at rest: the generalized gravity force of the model
            self._mj.mj_rne(law.arm.model, self._data, 0, self._rne)
            tau = tau + self._rne[:2]
        return tau

    @property
    def velocity(self) -> np.ndarray:
        """The joint velocity estimate (rad/s)."""
        return self._w.copy()
