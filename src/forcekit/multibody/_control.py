"""Task-space impedance control of the planar arm, from measured joint angles only.

The law of eq. (5.2) written over vectors and matrices::

    tau = J(q)^T ( K (x_r - x(q)) - D J(q) w ) + g(q)

with the tip position x(q) and Jacobian J(q) from the controller's own copy of
the arm model (MuJoCo kinematics), gravity compensation g(q), and joint
velocities w estimated, as in chapter 5, by the filtered derivative
s/(Tf s + 1) of the measured angles (its ramp-invariant discretisation).  In
contact with a spring k the tip settles where K (x_r - x) = F, so along the
screen's normal x_inf = (K xr + k xc)/(K + k): eqs. (5.5)-(5.6) in 2-D.

The law has the contract of every law (:mod:`forcekit.control`)::

    state = law.initial_state(q0, r0)      # [q_prev1, q_prev2, w1, w2]
    tau = law.step(state, m)               # m: a two-joint Measurement (or its vector)

reading the joints' positions ``position[0], position[1]`` (rad) and the tip
reference (x_r, z_r) (m) from ``reference[0], reference[1]``, and returning the
two joint torques (N m); so it runs under :func:`~forcekit.runtime.run_loop`
like any law.

References
----------
N. Hogan, "Impedance control: an approach to manipulation", ASME J. Dyn. Syst.
Meas. Control 107, 1985; Henriksson 2000, eqs. (5.2), (5.5)-(5.6).
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ..control import Measurement, SignalLayout, put_joint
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

    Notes
    -----
    The law keeps one MuJoCo data buffer for its kinematics (a scratch pad,
    not state): step one value from one thread at a time.
    """

    #: Joints it drives; its reference is the tip position (x, z) in m.
    n_joints: ClassVar[int] = 2
    reference_unit: ClassVar[str] = "m"
    uses_true_state: ClassVar[bool] = False
    #: The names of the state's slots.
    state_names: ClassVar[tuple[str, ...]] = ("q_prev[0]", "q_prev[1]", "w[0]", "w[1]")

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

    @property
    def layout(self) -> SignalLayout:
        """The measurement it reads: two joints (a wrench, if present, is not read)."""
        return SignalLayout(2)

    @functools.cached_property
    def _filter(self) -> tuple[float, float]:
        # the ramp-invariant s/(Tf s + 1): w <- a w + (1 - a)/Ts (q - q_prev)
        a = math.exp(-self.Ts / self.derivative_time_constant)
        return a, (1.0 - a) / self.Ts

    @functools.cached_property
    def _scratch(self):
        mj = mujoco_module()
        model = self.arm.model
        return (mj, mj.MjData(model), mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, "tip"),
                np.zeros((3, model.nv)), np.zeros(model.nv))

    def initial_state(self, position0, reference0=None) -> np.ndarray:
        """A fresh state, at rest at the measured angles ``position0`` (rad):
        ``[q_prev1, q_prev2, w1, w2]``."""
        q0 = np.asarray(position0, dtype=float)
        if q0.shape != (2,) or not np.all(np.isfinite(q0)):
            raise ParameterError(f"q0 = {q0.tolist()!r}: expected two finite joint angles (rad)")
        return np.concatenate([q0, np.zeros(2)])

    def velocity(self, state: np.ndarray) -> np.ndarray:
        """The joint velocity estimate (rad/s) held in ``state``."""
        return np.asarray(state)[2:4].copy()

    def tip(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (x, z) (m) and its 2x2 Jacobian at the angles ``q`` (the law's model)."""
        mj, d, site, jac, _ = self._scratch
        model = self.arm.model
        d.qpos[:2] = q
        d.qvel[:] = 0.0
        mj.mj_kinematics(model, d)
        mj.mj_comPos(model, d)
        mj.mj_jacSite(model, d, jac, None, site)
        return d.site_xpos[site][[0, 2]].copy(), jac[[0, 2], :2].copy()

    def step(self, state: np.ndarray, measurement: Measurement | np.ndarray) -> np.ndarray:
        """One sample: update ``state`` in place and return the joint torques (N m)."""
        m = measurement.to_array() if isinstance(measurement, Measurement) else measurement
        if len(m) < 15:
            raise ParameterError(f"measurement vector of length {len(m)}: expected the two-joint "
                                 "layout (SignalLayout(2), 15 values, or longer with a wrench)")
        q, reference = m[1:3], m[5:7]                  # position[0:2], reference[0:2]
        a, gain = self._filter
        w = a * state[2:4] + gain * (q - state[0:2])
        state[0:2] = q
        state[2:4] = w
        x, J = self.tip(q)
        tau = J.T @ (self.K @ (reference - x) - self.D @ (J @ w))
        if self.gravity_compensation:
            # inverse dynamics at rest: the generalized gravity force of the model
            mj, d, _, _, rne = self._scratch
            mj.mj_rne(self.arm.model, d, 0, rne)
            tau = tau + rne[:2]
        return tau

    def session(self, q0) -> _Session:
        """Deprecated: a stepper with its state, started at rest at the measured angles ``q0`` (rad).

        Use ``state = law.initial_state(q0, r0)`` and ``law.step(state, measurement)``.
        """
        warnings.warn("TaskSpaceImpedance.session(q0) is deprecated: use state = "
                      "law.initial_state(q0, reference) and law.step(state, measurement) "
                      "(a two-joint forcekit.control.Measurement)", DeprecationWarning, stacklevel=2)
        return _Session(self, q0)


class _Session:
    """The old stepper: a law with its state, stepped with (angles, tip reference)."""

    __slots__ = ("law", "state", "_m")

    def __init__(self, law: TaskSpaceImpedance, q0) -> None:
        self.law = law
        self.state = law.initial_state(q0)
        self._m = np.full(SignalLayout(2).size, math.nan)

    def tip(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (x, z) (m) and its 2x2 Jacobian at the angles ``q``."""
        return self.law.tip(q)

    def step(self, q, reference) -> np.ndarray:
        """Joint torques (N m) for this sample's measured angles ``q`` (rad) and tip reference (m)."""
        q, r = np.asarray(q, dtype=float), np.asarray(reference, dtype=float)
        m = self._m
        for j in range(2):
            put_joint(m, 2, j, q[j], 0.0, r[j])
        return self.law.step(self.state, m)

    @property
    def velocity(self) -> np.ndarray:
        """The joint velocity estimate (rad/s)."""
        return self.law.velocity(self.state)
