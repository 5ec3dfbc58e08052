"""The sampled loop of a task-space law on a MuJoCo arm: law at ``Ts``, physics at ``dt``.

:func:`simulate_task` drives a :class:`~forcekit.multibody.MujocoArm` (optionally
wrapped by a wrench-sensor effect) with a law's torques: without ``limits`` a
tight loop that fills the measurement through the same builder as the runtime
(time, then each joint's channels); with ``limits`` the runtime's own
:func:`~forcekit.runtime.run_loop` with the simulated clock and its supervisor.

The tight loop runs whole cycles in one compiled call where nothing else must
happen between them (a task law with its compiled step on a plain MujocoArm with
torque commands, no sensor effect, no push, a trajectory with a compiled form):
the same measurement, sample, torques, physics and records as the loop in
Python, to the last bit (``tests/multibody/test_task_loop.py``); a cycle it
cannot do (a sample left to the law's Python step) is done by the Python loop,
which then hands back; once MuJoCo's arena gets close to full the Python loop
runs the rest (the bindings report running out as an error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._core.budget import check_run_size
from .._core.errors import ParameterError
from .._core.tables import to_pandas, write_csv, write_parquet
from ..control import put_time
from ..simulation import sample_count, substeps
from ._description import Arm
from ._mujoco_arm import MujocoArm
from ._task_law import TaskLaw

__all__ = ["TaskResult", "simulate_task"]


@dataclass(frozen=True, eq=False)
class TaskResult:
    """Sampled signals of a task-space run (one row per controller sample).

    Attributes
    ----------
    t : ndarray (N+1,)
        Time (s).
    q, link_q : ndarray (N+1, n)
        Measured joint angles (motor side when flexible) and link angles (rad).
    true_velocity, velocity_estimate : ndarray (N+1, n)
        The measured angles' true velocity and the law's estimate of it (rad/s; the
        estimate after each step, NaN in the last row).
    tool_position : ndarray (N+1, 3)
        The tool site (base frame, m).
    normal_force : ndarray (N+1,)
        Pen-board normal contact force (N, >= 0).
    contact_wrench, sensor_wrench : ndarray (N+1, 6)
        The exerted wrench (base frame, at the tool site) and the raw sensor reading
        (sensor frame) the law read (after any sensor effect).
    board_displacement : ndarray (N+1,)
        Along the board's normal (m).
    torque : ndarray (N, n)
        Joint torques applied (N m), after clipping.
    fault : str or None
        The supervisor's fault (runs with ``limits`` only), e.g. "force limit".
    """

    t: np.ndarray
    q: np.ndarray
    link_q: np.ndarray
    true_velocity: np.ndarray
    velocity_estimate: np.ndarray
    tool_position: np.ndarray
    normal_force: np.ndarray
    contact_wrench: np.ndarray
    sensor_wrench: np.ndarray
    board_displacement: np.ndarray
    torque: np.ndarray
    fault: str | None = None

    @property
    def n_joints(self) -> int:
        return self.q.shape[1]

    def columns(self) -> dict[str, np.ndarray]:
        """The signals as named columns, units in the names; the held torques' last row NaN."""
        n = self.n_joints
        tau = np.vstack([self.torque, np.full((1, n), np.nan)])
        cols: dict[str, np.ndarray] = {"t_s": self.t}
        for j in range(n):
            cols[f"q{j + 1}_rad"] = self.q[:, j]
        for j in range(n):
            cols[f"link_q{j + 1}_rad"] = self.link_q[:, j]
        for j in range(n):
            cols[f"w{j + 1}_rad_s"] = self.true_velocity[:, j]
        for j in range(n):
            cols[f"w{j + 1}_estimate_rad_s"] = self.velocity_estimate[:, j]
        for i, c in enumerate("xyz"):
            cols[f"tool_{c}_m"] = self.tool_position[:, i]
        cols["normal_force_N"] = self.normal_force
        for name, w in (("contact", self.contact_wrench), ("sensor", self.sensor_wrench)):
            for i, c in enumerate(("Fx_N", "Fy_N", "Fz_N", "Tx_Nm", "Ty_Nm", "Tz_Nm")):
                cols[f"{name}_{c}"] = w[:, i]
        cols["board_displacement_m"] = self.board_displacement
        for j in range(n):
            cols[f"tau{j + 1}_Nm"] = tau[:, j]
        return cols

    def _meta(self) -> dict:
        return {"Ts": float(self.t[1] - self.t[0]) if self.t.size > 1 else None}

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` to a CSV file (atomically); returns the path."""
        return write_csv(path, self.columns())

    def to_parquet(self, path: str | Path) -> Path:
        return write_parquet(path, self.columns(), self._meta())

    def to_pandas(self):
        return to_pandas(self.columns(), self._meta())


class _Recording:
    """The law, recording ``velocity(state)`` after each step (the runtime loop's path)."""

    def __init__(self, law, n_rows: int, n: int) -> None:
        self._law = law
        self.rows = np.full((n_rows, n), np.nan)
        self.k = 0

    def __getattr__(self, name):
        return getattr(self._law, name)

    def initial_state(self, *args, **kwargs):
        return self._law.initial_state(*args, **kwargs)

    def step(self, state, m):
        u = self._law.step(state, m)
        if self.k < self.rows.shape[0] and hasattr(self._law, "velocity"):
            self.rows[self.k] = self._law.velocity(state)
        self.k += 1
        return u


def _overridden(law) -> bool:
    """Whether the law's class changes how its velocity estimate is read."""
    return type(law).velocity_estimate is not TaskLaw.velocity_estimate


def _compiled_loop(law, plant, outer, velocity_offset):
    """The law's compiled step where whole cycles can run in compiled code (the law's own
    step on a MujocoArm, nothing between the two: no sensor effect, no subclass), else None."""
    if (outer is not plant or type(plant) is not MujocoArm or not isinstance(law, TaskLaw)
            or velocity_offset is None or type(law).step is not TaskLaw.step
            or type(law).step_packed is not TaskLaw.step_packed):
        return None
    fast = law._compiled_step
    # a trajectory with no compiled form is evaluated in Python each sample: not in the loop
    return fast if fast is not None and fast._one_call and not fast._given else None


def _steppable(state) -> bool:
    """Whether the compiled loop can update ``state`` in place (as the law's compiled step)."""
    return (isinstance(state, np.ndarray) and state.dtype == np.float64 and state.ndim == 1
            and state.flags.c_contiguous and state.flags.writeable)


def _check_law(arm: Arm, law) -> None:
    for name in ("Ts", "initial_state", "step"):
        if not hasattr(law, name):
            raise ParameterError(f"law = {law!r}: expected a task-space law with Ts, initial_state "
                                 "and step")
    n = getattr(law, "n_joints", 1)
    if n != arm.n_joints:
        raise ParameterError(f"law drives {n} joint(s); arm {arm.name!r} has {arm.n_joints}")


def simulate_task(arm: Arm, law, *, duration: float, q0=None, sensor=None, limits=None,
                  backend: MujocoArm | None = None) -> TaskResult:
    """Simulate ``law`` on ``arm`` for ``duration`` seconds.

    Parameters
    ----------
    arm : Arm
        The plant (with its board, if any).
    law : task-space law
        ``Ts`` (a whole multiple of ``arm.physics_dt``), ``initial_state``, ``step``,
        ``n_joints = arm.n_joints``; ``velocity(state)`` if it has one;
        ``command_mode`` ("torque" or "position").
    duration : float
        Simulated time (s).
    q0 : array_like (n,), optional
        Start pose (rad); default ``arm.home``.
    sensor : callable, optional
        A wrench-sensor effect: ``sensor(backend) -> backend`` (e.g.
        ``functools.partial(forcekit.runtime.WrenchSensorEffects, noise_N=0.1)``).
    limits : SafetyLimits, optional
        Run under :func:`~forcekit.runtime.run_loop` (simulated clock) with this
        supervisor; the result ends where a fault stopped it (``fault``).
    backend : MujocoArm, optional
        A backend to drive instead of a new one (e.g. to push it with ``apply_force``
        from a callback); it must be of ``arm``.

    Returns
    -------
    TaskResult

    References
    ----------
    Todorov, Erez, Tassa 2012; dm_control's ``Physics`` (whole physics steps per
    control period).
    """
    if not isinstance(arm, Arm):
        raise ParameterError(f"arm = {arm!r}: expected a forcekit.multibody.Arm")
    _check_law(arm, law)
    Ts = law.Ts
    substeps(Ts, arm.physics_dt)                       # SamplingError before any work
    N = sample_count(duration, Ts)
    n = arm.n_joints
    check_run_size(duration, Ts, N + 1, bytes_per_sample=8 * (1 + 9 * n + 17))
    plant = backend if backend is not None else MujocoArm(
        arm, q0=q0, command_mode=getattr(law, "command_mode", "torque"))
    if plant.arm is not arm:
        raise ParameterError("backend: expected a MujocoArm of this arm")
    outer = plant if sensor is None else sensor(plant)
    fault = None
    if limits is not None:
        from ..runtime import run_loop

        rec = _Recording(law, N + 1, n)
        report = run_loop(rec, outer, duration=duration, limits=limits, clock="simulated")
        fault = None if report.fault is None else report.fault.kind
        estimate = rec.rows
        sensed = None
    else:
        layout = outer.layout
        m = np.full(layout.size, math.nan)
        outer.start(Ts, N)
        estimate = np.full((N + 1, n), np.nan)
        sensed = np.full((N + 1, 6), np.nan)
        W = layout.wrench_slice
        has_velocity = hasattr(law, "velocity")
        # a task law's estimate is a slice of its state (velocity_estimate): read it in place
        vo = (law._velocity_offset + n) if isinstance(law, TaskLaw) and not _overridden(law) else None
        state = None
        fast = _compiled_loop(law, plant, outer, vo)
        plant_pointers = None
        try:
            k = 0
            while k < N:
                if fast is not None and _steppable(state) and plant._can_run_compiled():
                    # whole cycles in one compiled call, exactly as the body below
                    if plant_pointers is None:
                        plant_pointers = plant._plant_pointers(estimate, sensed, vo, fast._k)
                    k = plant._run_compiled(fast, law._packed, state, m, plant_pointers, N)
                    if k >= N:
                        break
                outer.read(m)                  # positions, forces, wrench; the reference NaN
                put_time(m, k * Ts)
                if W is not None:
                    sensed[k] = m[W]
                if state is None:
                    state = law.initial_state(m[1:1 + n].copy(), None)
                outer.write(law.step(state, m))
                if vo is not None:
                    estimate[k] = state[vo:vo + n]
                elif has_velocity:
                    estimate[k] = law.velocity(state)
                k += 1
            outer.read(m)
            if W is not None:
                sensed[N] = m[W]
        finally:
            outer.stop()
    rows = plant.cycles + 1
    return TaskResult(t=plant.t, q=plant.q, link_q=plant.link_q, true_velocity=plant.true_velocity,
                      velocity_estimate=estimate[:rows], tool_position=plant.tool_position,
                      normal_force=plant.normal_force, contact_wrench=plant.contact_wrench,
                      sensor_wrench=plant.sensor_wrench if sensed is None else sensed[:rows],
                      board_displacement=plant.board_displacement, torque=plant.torque, fault=fault)
