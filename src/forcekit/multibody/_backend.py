"""The planar arm on MuJoCo as a runtime backend: two joints and a wrench at the tip.

Each ``write`` holds the two joint torques (clipped to the arm's
``torque_limit``, as its actuators are) over one controller period of whole
MuJoCo steps; each ``read`` fills the two-joint measurement of
:class:`~forcekit.control.SignalLayout` through the one builder: the joint
angles, no force along the joints' lines (the arm has no such sensors: 0) and
the wrench the screen exerts on the tip, in the base frame.  The same object
drives :func:`~forcekit.multibody.simulate_arm`, so a runtime loop over it
reproduces that simulation.

References
----------
dm_control's ``Physics``: n physics steps per control step, the control
period a whole multiple of the physics step.
"""

from __future__ import annotations

import math

import numpy as np

from .._core import validate as v
from .._core.errors import DivergenceError, ParameterError
from ..control import SignalLayout, put_joint, put_true_state, put_wrench
from ..runtime import RobotBackend
from ..simulation import substeps
from ._arm import PlanarArm, mujoco_module

__all__ = ["SimulatedArm", "ARM_LAYOUT"]

#: The arm's measurement: two joints and the tip's wrench in the base frame.
ARM_LAYOUT = SignalLayout(2, wrench=True, wrench_frame="base")
_NO_STATE = (math.nan,) * 4


class SimulatedArm(RobotBackend):
    """The two-link arm of :class:`PlanarArm` and its screen, stepped by MuJoCo.

    Parameters
    ----------
    arm : PlanarArm
    q0 : (float, float), optional
        Initial joint angles (rad); default: the tip 0.15 m in front of the
        screen at z = 0, elbow down.
    divergence_limit : float
        Any joint speed beyond this (rad/s) raises :class:`~forcekit.DivergenceError`.

    Attributes
    ----------
    q, tip, force, screen : ndarray
        Per cycle read so far: joint angles (rad), tip position (x, z) (m),
        normal contact force on the screen (N), screen displacement (m).
    torque : ndarray (cycles, 2)
        The joint torques applied (N m), after the actuators' saturation.
    """

    n_joints = 2

    def __init__(self, arm: PlanarArm, *, q0=None, divergence_limit: float = 1e3) -> None:
        if not isinstance(arm, PlanarArm):
            raise ParameterError(f"arm = {arm!r}: expected a PlanarArm")
        self.arm = arm
        q0 = arm.inverse_kinematics((arm.screen_position - 0.15, 0.0)) if q0 is None else q0
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (2,) or not np.all(np.isfinite(q0)):
            raise ParameterError(f"q0 = {q0.tolist()!r}: expected two finite joint angles (rad)")
        self.q0 = q0
        self.divergence_limit = v.positive("divergence_limit", divergence_limit)
        self._data = None
        self.stopped = False

    @property
    def layout(self) -> SignalLayout:
        return ARM_LAYOUT

    def start(self, Ts: float, n_cycles: int) -> None:
        mj = mujoco_module()
        self._n_sub, _ = substeps(Ts, self.arm.physics_dt)     # SamplingError unless whole
        model = self.arm.model
        data = mj.MjData(model)
        data.qpos[:2] = self.q0
        mj.mj_forward(model, data)
        self._mj, self._model, self._data, self._Ts = mj, model, data, Ts
        self._tip_geom = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, "tip")
        self._plate_geom = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, "plate")
        self._site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, "tip")
        self._buf = np.zeros(6)
        n = n_cycles + 1
        self._Q, self._TIP = np.empty((n, 2)), np.empty((n, 2))
        self._F, self._S, self._W = np.empty(n), np.empty(n), np.empty((n, 6))
        self._U = np.empty((n_cycles, 2))
        self._k, self._n_cycles = 0, n_cycles
        self._record()
        self.stopped = False

    def _started(self):
        if self._data is None:
            raise ParameterError("SimulatedArm: start(Ts, n_cycles) must come before read/write")
        return self._data

    def _record(self) -> None:
        """The signals of the state reached (cycle k)."""
        mj, model, data, k = self._mj, self._model, self._data, self._k
        self._Q[k] = data.qpos[:2]
        self._TIP[k] = data.site_xpos[self._site][[0, 2]]
        normal, wrench = 0.0, np.zeros(6)
        centre = data.geom_xpos[self._tip_geom]
        for i in range(data.ncon):
            c = data.contact[i]
            if {int(c.geom1), int(c.geom2)} != {self._tip_geom, self._plate_geom}:
                continue
            mj.mj_contactForce(model, data, i, self._buf)
            normal += self._buf[0]                     # normal component, contact frame
            # the force on geom2 in the base frame; the tip's is its opposite when it is geom1
            f = c.frame.reshape(3, 3).T @ self._buf[:3]
            f = -f if int(c.geom1) == self._tip_geom else f
            wrench[:3] += f
            wrench[3:] += np.cross(c.pos - centre, f)
        self._F[k], self._S[k], self._W[k] = normal, data.qpos[2], wrench

    def read(self, m: np.ndarray) -> bool:
        self._started()
        k = self._k
        for j in range(2):
            put_joint(m, 2, j, self._Q[k, j], 0.0, math.nan)   # the reference is the loop's
            put_true_state(m, 2, j, _NO_STATE, False)
        put_wrench(m, 2, self._W[k])
        return True

    def write(self, torque) -> None:
        data = self._started()
        if self._k >= self._n_cycles:         # the world ends with the run it was started for
            return
        lim = self.arm.torque_limit
        tau = np.clip(np.asarray(torque, dtype=float), -lim, lim)
        if tau.shape != (2,):
            raise ParameterError(f"SimulatedArm.write(torque of shape {tau.shape}): expected (2,), "
                                 "one torque per joint (N m)")
        self._U[self._k] = tau
        data.ctrl[:2] = tau
        for _ in range(self._n_sub):
            self._mj.mj_step(self._model, data)
        self._k += 1
        if not np.all(np.abs(data.qvel[:2]) <= self.divergence_limit):
            t = self._k * self._Ts
            raise DivergenceError(f"the arm diverged at t = {t:.6g} s (a joint speed exceeded "
                                  f"{self.divergence_limit:g} rad/s)", time=t)
        self._record()

    def stop(self) -> None:
        self.stopped = True

    # --- what happened ----------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        self._started()
        return self._Q[: self._k + 1].copy()

    @property
    def tip(self) -> np.ndarray:
        self._started()
        return self._TIP[: self._k + 1].copy()

    @property
    def force(self) -> np.ndarray:
        self._started()
        return self._F[: self._k + 1].copy()

    @property
    def screen(self) -> np.ndarray:
        self._started()
        return self._S[: self._k + 1].copy()

    @property
    def wrench(self) -> np.ndarray:
        """The wrench on the tip per cycle, ``[Fx, Fy, Fz, Tx, Ty, Tz]`` (N, N m), base frame."""
        self._started()
        return self._W[: self._k + 1].copy()

    @property
    def torque(self) -> np.ndarray:
        self._started()
        return self._U[: self._k].copy()
