"""Sampled-data simulation of the planar arm on MuJoCo: controller at Ts, physics at dt.

As in dm_control, the controller period must be a whole multiple of the
physics step (else :class:`~forcekit.SamplingError`); the torque is held over
the period.  The force sensor reads the normal contact force between the tip
and the screen (``mj_contactForce``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._core import validate as v
from .._core.errors import DivergenceError, ParameterError
from .._core.tables import to_pandas, write_csv, write_parquet
from .._core.budget import check_run_size
from ..simulation._plan import sample_count, substeps
from ._arm import PlanarArm, mujoco_module
from ._control import TaskSpaceImpedance

__all__ = ["ArmResult", "simulate_arm"]


@dataclass(frozen=True, eq=False)
class ArmResult:
    """Sampled signals of an arm run (one row per controller sample).

    Attributes
    ----------
    t : ndarray (N+1,)
        Time (s).
    q : ndarray (N+1, 2)
        Joint angles (rad).
    tip : ndarray (N+1, 2)
        Tip position (x, z) (m).
    force : ndarray (N+1,)
        Normal contact force on the screen (N).
    screen : ndarray (N+1,)
        Screen displacement from rest (m).
    torque : ndarray (N, 2)
        Joint torques applied (N m), after saturation.
    """

    t: np.ndarray
    q: np.ndarray
    tip: np.ndarray
    force: np.ndarray
    screen: np.ndarray
    torque: np.ndarray

    def final(self) -> dict[str, float]:
        return {"x": float(self.tip[-1, 0]), "z": float(self.tip[-1, 1]),
                "force": float(self.force[-1]), "screen": float(self.screen[-1])}

    # --- export -----------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """The signals as named columns, units in the names (as the one-joint result's).

        The torques are held from each sample to the next, so the last row's are NaN.
        """
        tau = np.vstack([self.torque, np.full((1, 2), np.nan)])
        return {
            "t_s": self.t,
            "q1_rad": self.q[:, 0],
            "q2_rad": self.q[:, 1],
            "tip_x_m": self.tip[:, 0],
            "tip_z_m": self.tip[:, 1],
            "force_N": self.force,
            "screen_m": self.screen,
            "tau1_Nm": tau[:, 0],
            "tau2_Nm": tau[:, 1],
        }

    def _meta(self) -> dict:
        return {"Ts": float(self.t[1] - self.t[0]) if self.t.size > 1 else None}

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` to a CSV file (atomically); returns the path."""
        return write_csv(path, self.columns())

    def to_parquet(self, path: str | Path) -> Path:
        """Write :meth:`columns` to a Parquet file (atomically), the period in the metadata."""
        return write_parquet(path, self.columns(), self._meta())

    def to_pandas(self):
        """:meth:`columns` as a :class:`pandas.DataFrame` (needs ``forcekit[pandas]``)."""
        return to_pandas(self.columns(), self._meta())


def _contact_force(mj, model, data, tip_geom, plate_geom, buf) -> float:
    total = 0.0
    for i in range(data.ncon):
        c = data.contact[i]
        if {int(c.geom1), int(c.geom2)} == {tip_geom, plate_geom}:
            mj.mj_contactForce(model, data, i, buf)
            total += buf[0]                      # normal component, contact frame
    return total


def simulate_arm(arm: PlanarArm, controller: TaskSpaceImpedance, *, duration: float, reference,
                 q0=None, divergence_limit: float = 1e3) -> ArmResult:
    """Simulate ``controller`` on ``arm`` for ``duration`` seconds.

    Parameters
    ----------
    arm : PlanarArm
        The plant (MuJoCo model).
    controller : TaskSpaceImpedance
        The law; its ``Ts`` must be a whole multiple of ``arm.physics_dt``.
    duration : float
        Simulated time (s).
    reference : (float, float)
        Tip reference (x, z) (m).
    q0 : (float, float), optional
        Initial joint angles (rad); default: the tip 0.15 m in front of the screen
        at z = 0, elbow down.
    divergence_limit : float
        Any joint speed beyond this (rad/s) raises :class:`DivergenceError`.

    Returns
    -------
    ArmResult
    """
    mj = mujoco_module()
    if not isinstance(arm, PlanarArm):
        raise ParameterError(f"arm = {arm!r}: expected a PlanarArm")
    if not isinstance(controller, TaskSpaceImpedance):
        raise ParameterError(f"controller = {controller!r}: expected a TaskSpaceImpedance")
    n_sub, _ = substeps(controller.Ts, arm.physics_dt)
    N = sample_count(duration, controller.Ts)
    # t, q (2), tip (2), force, screen and torque (2): nine floats per sample
    check_run_size(duration, controller.Ts, N + 1, bytes_per_sample=72)
    ref = np.asarray(reference, dtype=float)
    if ref.shape != (2,) or not np.all(np.isfinite(ref)):
        raise ParameterError(f"reference = {reference!r}: expected a finite tip position (x, z) in m")
    q0 = arm.inverse_kinematics((arm.screen_position - 0.15, 0.0)) if q0 is None else np.asarray(q0, float)
    v.positive("divergence_limit", divergence_limit)
    model = arm.model
    data = mj.MjData(model)
    data.qpos[:2] = q0
    mj.mj_forward(model, data)
    session = controller.session(data.qpos[:2].copy())
    tip_geom = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, "tip")
    plate_geom = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, "plate")
    site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, "tip")
    buf = np.zeros(6)
    t = np.arange(N + 1) * controller.Ts
    Q, TIP, F, S, U = (np.empty((N + 1, 2)), np.empty((N + 1, 2)), np.empty(N + 1),
                       np.empty(N + 1), np.empty((N, 2)))
    lim = arm.torque_limit
    for k in range(N + 1):
        Q[k] = data.qpos[:2]
        TIP[k] = data.site_xpos[site][[0, 2]]
        F[k] = _contact_force(mj, model, data, tip_geom, plate_geom, buf)
        S[k] = data.qpos[2]
        if k == N:
            break
        tau = np.clip(session.step(Q[k].copy(), ref), -lim, lim)
        U[k] = tau
        data.ctrl[:2] = tau
        for _ in range(n_sub):
            mj.mj_step(model, data)
        if not np.all(np.abs(data.qvel[:2]) <= divergence_limit):
            raise DivergenceError(f"the arm diverged at t = {(k + 1) * controller.Ts:.6g} s (a joint "
                                  f"speed exceeded {divergence_limit:g} rad/s)",
                                  time=(k + 1) * controller.Ts)
    if not math.isfinite(float(np.sum(Q))):
        raise DivergenceError("the arm's state became non-finite", time=float(t[-1]))
    return ArmResult(t=t, q=Q, tip=TIP, force=F, screen=S, torque=U)
