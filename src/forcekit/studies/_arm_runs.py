"""The experiments behind the arm studies: holding still, pushing and releasing, pressing the board.

Each experiment runs a task-space law of :mod:`forcekit.multibody` over
:class:`~forcekit.multibody.MujocoArm` in the sampled loop (the law at its
period ``Ts``, the torque held over whole physics steps) and returns its
records.  The push-and-release test needs an external force scheduled during
the run (``MujocoArm.apply_force``), so it has its own loop, the loop of
:func:`~forcekit.multibody.simulate_task` with the pushes added.  The runs are
cached per process (they are pure functions of their arguments), so the
studies that share one (the push test with observers in ``arm-push`` and
``arm-observers``) run it once in ``forcekit reproduce``.

References
----------
Hogan 1985 (impedance control); Henriksson 2000, eqs. (5.2)-(5.6) and ch. 8.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from .._core.errors import ParameterError

__all__ = ["PushRun", "HoldRun", "OneAxisRun", "push_schedule", "run_pushes", "hold_run", "push_run",
           "one_axis_run", "measured_stiffness", "task_inertia", "fit_release", "critical_damping",
           "ARM_KINDS", "make_arm"]

AXES = ("x", "y", "z")
#: the arms the studies use: rigid (the default) and the two-mass flexible joints of (4.7)
ARM_KINDS = ("rigid", "flexible")


@functools.lru_cache(maxsize=None)
def make_arm(kind: str = "rigid"):
    """The shipped three-joint arm in free space (no board): rigid or with flexible joints."""
    from ..multibody import irb2000_arm

    if kind not in ARM_KINDS:
        raise ParameterError(f"arm kind = {kind!r}: expected one of {', '.join(ARM_KINDS)}")
    return irb2000_arm(board=None, flexible=(kind == "flexible"))


def task_inertia(arm, q) -> np.ndarray:
    """The translational task-space inertia (J M^-1 J^T)^-1 (kg, 3x3) at the joint angles ``q``."""
    kin = arm.kinematics()
    kin.update(np.asarray(q, float))
    J = np.asarray(kin.jacobian)[:3]
    return np.linalg.inv(J @ np.linalg.solve(np.asarray(kin.mass_matrix), J.T))


def critical_damping(arm, q, K, zeta: float) -> np.ndarray:
    """D_i = 2 zeta sqrt(K_i Lambda_ii) (N s/m) per axis at the pose ``q``: the task-space
    damping of a law that cancels the joints' own viscous damping (the laws' default)."""
    lam = np.diag(task_inertia(arm, q))
    return 2.0 * zeta * np.sqrt(np.asarray(K, float) * lam)


# --- the sampled loop with scheduled pushes ------------------------------------------------

@dataclass(frozen=True, eq=False)
class PushRun:
    """The records of a run with external pushes at the tool.

    Attributes
    ----------
    t : (N+1,) s;  tool : (N+1, 3) tool-site position (m, base frame);
    q : (N+1, n) measured angles (rad);  true_velocity, velocity_estimate : (N+1, n) rad/s;
    push : (N+1, 3) the external force applied at the tool at each sample (N);
    reference : (3,) the law's held tool point (m); torque : (N, n) N m;
    sensor_wrench : (N+1, 6) the raw F/T reading the law read (sensor frame).
    """

    t: np.ndarray
    tool: np.ndarray
    q: np.ndarray
    true_velocity: np.ndarray
    velocity_estimate: np.ndarray
    push: np.ndarray
    reference: np.ndarray
    torque: np.ndarray
    sensor_wrench: np.ndarray | None = None

    @property
    def velocity_rms_error(self) -> float:
        """RMS over samples and joints of the law's velocity estimate minus the true one (rad/s)."""
        e = (self.velocity_estimate - self.true_velocity)[:-1]   # no estimate after the last read
        return float(np.sqrt(np.mean(e ** 2)))


class _Pushes:
    """A backend wrapper that applies the scheduled pushes (``apply_force``) as the loop reads."""

    def __init__(self, backend, schedule) -> None:
        self._backend, self._schedule = backend, schedule
        self.applied: list[np.ndarray] = []

    def __getattr__(self, name):
        return getattr(self._backend, name)

    def start(self, Ts: float, n_cycles: int) -> None:
        self._Ts, self._i, self._current = Ts, 0, np.zeros(3)
        self.applied = []
        self._backend.start(Ts, n_cycles)

    def read(self, m) -> bool:
        t = len(self.applied) * self._Ts
        while self._i < len(self._schedule) and self._schedule[self._i][0] <= t + 1e-9:
            self._current = self._schedule[self._i][1]
            self._backend.apply_force(self._current)
            self._i += 1
        self.applied.append(self._current)
        return self._backend.read(m)


def run_pushes(arm, law, *, q0, duration: float, pushes=()) -> PushRun:
    """:func:`~forcekit.multibody.simulate_task` of ``law`` on ``arm`` from ``q0`` with ``pushes``.

    ``pushes``: (time s, force (3,) N) pairs, each held until the next (the last
    one to the end): ``MujocoArm.apply_force`` at the first sample at or after
    its time, before that sample's measurement is read.
    """
    from ..multibody import simulate_task

    schedule = sorted(((float(t), np.asarray(f, float)) for t, f in pushes), key=lambda p: p[0])
    wrapped: list[_Pushes] = []

    def sensor(backend):
        wrapped.append(_Pushes(backend, schedule))
        return wrapped[0]

    res = simulate_task(arm, law, duration=duration, q0=np.asarray(q0, float), sensor=sensor)
    applied = np.array(wrapped[0].applied)
    return PushRun(res.t, res.tool_position, res.q, res.true_velocity, res.velocity_estimate,
                   applied, np.array(res.tool_position[0]), res.torque, res.sensor_wrench)


def push_schedule(force_N: float, *, start_s: float, level_s: float, release_s: float,
                  axes=(0, 1, 2)) -> tuple[tuple, float, tuple]:
    """Pushes along each axis in turn: half the force, the whole force, then released.

    Returns ``(pushes, duration, windows)``; ``windows[a]`` = (half-level end,
    full-level end, release end) times (s) of axis ``axes[a]``: the steady
    states are read just before them.
    """
    pushes, windows, t = [], [], start_s
    for a in axes:
        e = np.zeros(3)
        e[a] = 1.0
        pushes += [(t, 0.5 * force_N * e), (t + level_s, force_N * e), (t + 2 * level_s, 0.0 * e)]
        t += 2 * level_s + release_s
        windows.append((t - release_s - level_s, t - release_s, t))
    return tuple(pushes), t, tuple(windows)


def _mean_before(run: PushRun, t_end: float, span: float) -> np.ndarray:
    sel = (run.t > t_end - span - 1e-9) & (run.t <= t_end - 1e-9)
    return run.tool[sel].mean(axis=0)


def measured_stiffness(run: PushRun, force_N: float, windows, *, span: float = 0.1):
    """Stiffness from the steady states of a push schedule: per axis and as a 3x3 matrix.

    Along axis a the push steps from F/2 to F: K_a = (F/2) / (x_a(F) - x_a(F/2)),
    each x the mean tool position over the last ``span`` s of its level.  The
    increment between two levels reached from the same side cancels the
    deadband that joint friction leaves around each static equilibrium (as
    the thesis' K is read off (5.6), a slope).  The three increments (columns)
    give the full stiffness by least squares, K dX = (F/2) I (exact with three
    pushes).  Also the deflections from the reference at F and the residual
    offsets after each release (m).
    """
    dX, deflection, residual = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    windows = tuple(windows)
    for a, (half_end, full_end, release_end) in enumerate(windows):
        x_half, x_full = _mean_before(run, half_end, span), _mean_before(run, full_end, span)
        dX[:, a] = x_full - x_half
        deflection[:, a] = x_full - run.reference
        residual[:, a] = _mean_before(run, release_end, span) - run.reference
    if len(windows) < 3:
        # fewer pushes than axes: the stiffness along the pushed axes only
        return (0.5 * force_N / np.diag(dX)[:len(windows)], None, deflection[:, :len(windows)],
                residual[:, :len(windows)])
    per_axis = 0.5 * force_N / np.diag(dX)
    full = np.linalg.lstsq(dX.T, 0.5 * force_N * np.eye(3), rcond=None)[0].T
    return per_axis, full, deflection, residual


def fit_release(run: PushRun, axis: int, t0: float, t1: float, K: float) -> tuple[float, float]:
    """Damping of the release transient along ``axis``: (zeta, D in N s/m).

    Least squares of x'' + a x' + b x = 0 over [t0, t1] (x: the tool's offset
    from where it settles, derivatives by central differences); then
    zeta = a / (2 sqrt(b)) and, with the effective mass K / b, D = a K / b.
    """
    sel = (run.t >= t0) & (run.t <= t1)
    t, x = run.t[sel], run.tool[sel, axis]
    x = x - x[-1]
    v = np.gradient(x, t)
    acc = np.gradient(v, t)
    core = slice(2, -2)
    A = np.column_stack([v[core], x[core]])
    (a, b), *_ = np.linalg.lstsq(A, -acc[core], rcond=None)
    if not (b > 0):
        return float("nan"), float("nan")
    return float(a / (2.0 * np.sqrt(b))), float(a * K / b)


# --- holding still --------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class HoldRun:
    """A run from rest with no push: times (s), tool positions (m), drift from the start (m)."""

    t: np.ndarray
    tool: np.ndarray
    velocity_rms_error: float

    @property
    def drift(self) -> np.ndarray:
        return np.linalg.norm(self.tool - self.tool[0], axis=1)

    @property
    def max_drift(self) -> float:
        return float(self.drift.max())

    def time_to(self, distance_m: float) -> float:
        """First time the drift reaches ``distance_m`` (inf if it never does)."""
        hit = np.nonzero(self.drift >= distance_m)[0]
        return float(self.t[hit[0]]) if hit.size else float("inf")


@functools.lru_cache(maxsize=None)
def hold_run(kind: str, q0: tuple, duration: float, gravity_compensation: bool = True,
             velocity: str = "observer") -> HoldRun:
    """The arm under Cartesian impedance with K = D = 0 (zero commanded wrench) from ``q0``."""
    from ..multibody import CartesianImpedance

    arm = make_arm(kind)
    law = CartesianImpedance(arm, K_N_per_m=(0.0, 0.0, 0.0), D_Ns_per_m=(0.0, 0.0, 0.0),
                             gravity_compensation=gravity_compensation, velocity=velocity)
    run = run_pushes(arm, law, q0=np.asarray(q0), duration=duration)
    return HoldRun(run.t, run.tool, run.velocity_rms_error)


@functools.lru_cache(maxsize=None)
def push_run(kind: str, q0: tuple, K: tuple, D: tuple, force_N: float, level_s: float,
             release_s: float, velocity: str = "observer", axes: tuple = (0, 1, 2)):
    """The push-and-release test along ``axes`` in turn: (run, schedule windows)."""
    from ..multibody import CartesianImpedance

    arm = make_arm(kind)
    law = CartesianImpedance(arm, K_N_per_m=K, D_Ns_per_m=D, velocity=velocity)
    pushes, duration, windows = push_schedule(force_N, start_s=0.2, level_s=level_s, release_s=release_s,
                                              axes=axes)
    run = run_pushes(arm, law, q0=np.asarray(q0), duration=round(duration / law.Ts) * law.Ts,
                     pushes=pushes)
    return run, windows


# --- the one-axis reduction: pressing the untilted board along its normal -------------------

@dataclass(frozen=True, eq=False)
class OneAxisRun:
    """A press on the board along its normal, in the thesis' units: x / r (r-units) and force (N).

    ``x`` is the tool's travel along the board's normal from its start, over the
    length per motor radian r; ``force`` the pen-board contact force (N).
    """

    t: np.ndarray
    x: np.ndarray
    force: np.ndarray
    lateral_m: np.ndarray

    def final(self, span: float = 0.1) -> tuple[float, float]:
        """Mean x (r-units) and force (N) over the last ``span`` s."""
        sel = self.t >= self.t[-1] - span - 1e-9
        return float(self.x[sel].mean()), float(self.force[sel].mean())


def _board_at(board, point, distance_m: float):
    """``board`` moved along its normal so that ``point`` lies ``distance_m`` in front of it."""
    moved = dataclasses.replace(board, distance_m=board.distance_m + board.depth(point) + distance_m)
    if abs(moved.depth(point) + distance_m) > 1e-9:
        raise ParameterError(f"board distance: the start point is {-moved.depth(point):.6g} m in front "
                             f"of the moved board, expected {distance_m:.6g} m")
    return moved


@functools.lru_cache(maxsize=None)
def one_axis_run(r_m: float, K: float, D: float, k: float, xc: float, xr: float, *,
                 duration: float, force_gain: float, Ti_s: float, lateral_K: float,
                 lateral_D: float, joint_friction_Nm: float | None = None) -> OneAxisRun:
    """(5.2) along the untilted board's normal with the thesis' numbers scaled by r (m/rad).

    ``K``, ``k`` in N/rad and ``D`` in N s/rad, ``xc``, ``xr`` in rad (the
    thesis' units) become K / r, k / r (N/m), D / r (N s/m), xc r, xr r (m);
    the forces stay in N.  The board's plane is held by a stiff impedance
    (``lateral_K`` N/m, ``lateral_D`` N s/m) so only the normal axis is the thesis'.
    """
    from ..multibody import CartesianImpedance, Hold, Whiteboard, irb2000_arm, simulate_task

    rigid = make_arm("rigid")
    q0 = np.asarray(rigid.home, float)
    kin = rigid.kinematics()
    kin.update(q0)
    p0 = np.array(kin.position, float)
    board = dataclasses.replace(Whiteboard(), tilt_deg=0.0, stiffness_N_per_m=k / r_m)
    board = _board_at(board, p0, xc * r_m)
    arm = irb2000_arm(board=board) if joint_friction_Nm is None else \
        irb2000_arm(board=board, joint_friction_Nm=joint_friction_Nm)
    d = np.asarray(board.push_direction, float)
    P = np.outer(d, d)
    lateral = np.eye(3) - P
    law = CartesianImpedance(arm, K_N_per_m=(K / r_m) * P + lateral_K * lateral,
                             D_Ns_per_m=(D / r_m) * P + lateral_D * lateral,
                             force_gain=force_gain, Ti_s=Ti_s, trajectory=Hold(p0 + xr * r_m * d))
    res = simulate_task(arm, law, duration=duration, q0=q0)
    tool = np.asarray(res.tool_position, float) - p0
    return OneAxisRun(np.asarray(res.t, float), tool @ d / r_m, np.asarray(res.normal_force, float),
                      np.linalg.norm(tool @ lateral, axis=1))
