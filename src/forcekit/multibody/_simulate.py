"""Sampled-data simulation of the planar arm on MuJoCo: controller at Ts, physics at dt.

As in dm_control, the controller period must be a whole multiple of the
physics step (else :class:`~forcekit.SamplingError`); the torque is held over
the period.  The force sensor reads the normal contact force between the tip
and the screen (``mj_contactForce``).  The loop is that of the runtime, without
its clock and supervisor: the law reads the two-joint measurement that
:class:`~forcekit.multibody.SimulatedArm` fills (angles, the tip's wrench) and
the reference, and its torques drive the arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._core import validate as v
from .._core.budget import check_run_size
from .._core.errors import DivergenceError, ParameterError
from .._core.tables import to_pandas, write_csv, write_parquet
from ..control import put_joint, put_time
from ..simulation import sample_count, substeps
from ._arm import PlanarArm
from ._backend import ARM_LAYOUT, SimulatedArm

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


def simulate_arm(arm: PlanarArm, controller, *, duration: float, reference,
                 q0=None, divergence_limit: float = 1e3) -> ArmResult:
    """Simulate ``controller`` on ``arm`` for ``duration`` seconds.

    Parameters
    ----------
    arm : PlanarArm
        The plant (MuJoCo model).
    controller : TaskSpaceImpedance, or any two-joint law
        The law (``Ts``, ``initial_state``, ``step`` and ``n_joints = 2``); its
        ``Ts`` must be a whole multiple of ``arm.physics_dt``.
    duration : float
        Simulated time (s).
    reference : (float, float)
        Tip reference (x, z) (m): the measurement's ``reference[0:2]``.
    q0 : (float, float), optional
        Initial joint angles (rad); default: the tip 0.15 m in front of the screen
        at z = 0, elbow down.
    divergence_limit : float
        Any joint speed beyond this (rad/s) raises :class:`DivergenceError`.

    Returns
    -------
    ArmResult
    """
    if not isinstance(arm, PlanarArm):
        raise ParameterError(f"arm = {arm!r}: expected a PlanarArm")
    if (not all(hasattr(controller, name) for name in ("Ts", "initial_state", "step"))
            or getattr(controller, "n_joints", 1) != 2):
        raise ParameterError(f"controller = {controller!r}: expected a two-joint law "
                             "(e.g. a TaskSpaceImpedance)")
    Ts = controller.Ts
    substeps(Ts, arm.physics_dt)                       # SamplingError before any work
    N = sample_count(duration, Ts)
    # t, q (2), tip (2), force, screen and torque (2): nine floats per sample
    check_run_size(duration, Ts, N + 1, bytes_per_sample=72)
    ref = np.asarray(reference, dtype=float)
    if ref.shape != (2,) or not np.all(np.isfinite(ref)):
        raise ParameterError(f"reference = {reference!r}: expected a finite tip position (x, z) in m")
    v.positive("divergence_limit", divergence_limit)
    plant = SimulatedArm(arm, q0=q0, divergence_limit=divergence_limit)
    plant.start(Ts, N)
    t = np.arange(N + 1) * Ts
    m = np.full(ARM_LAYOUT.size, math.nan)
    state = None
    for k in range(N):
        plant.read(m)
        put_time(m, t[k])
        for j in range(2):
            put_joint(m, 2, j, m[1 + j], m[3 + j], ref[j])
        if state is None:
            state = controller.initial_state(m[1:3].copy(), ref)
        plant.write(controller.step(state, m))
    Q = plant.q
    if not math.isfinite(float(np.sum(Q))):
        raise DivergenceError("the arm's state became non-finite", time=float(t[-1]))
    return ArmResult(t=t, q=Q, tip=plant.tip, force=plant.force, screen=plant.screen,
                     torque=plant.torque)
