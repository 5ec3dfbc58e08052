"""What every task-space law of the arm shares: the model copy, the measurement, the torque.

A task law reads the measured joint angles and the raw six-axis wrench of the
F/T sensor (:class:`~forcekit.control.SignalLayout` ``(n, wrench=True,
wrench_frame="sensor")``) and returns joint torques.  Each sample:

1. the joint velocities, from the :class:`~forcekit.multibody.JointObserver`
   (default), the ramp-invariant filtered derivative ``s/(Tf s + 1)`` of the
   angles, or the true velocities (``velocity="true"``: comparisons only);
2. the wrench the tool exerts on the environment, base frame, at the tool site,
   from the raw sensor reading (``wrench``: a
   :class:`~forcekit.control.WrenchProcessing`; default the model's nominal
   tool load, no tare);
3. the kinematics of the law's own model copy (:meth:`Arm.kinematics`): tool
   position, orientation, Jacobian J, mass matrix M, gravity g and bias
   g + c (Coriolis and centrifugal at the estimated velocity);
4. the law's task-space command ``F`` (3 or 6 values: the force, and torque for
   a pose task, that the tool should exert), subclass by subclass, plus the
   feed-forward ``Lambda a_r`` of the trajectory's acceleration;
5. ``tau = J^T F + g + c + d_v w + N^T tau_0`` (``d_v`` the model's viscous
   joint damping) with the nullspace posture torque
   ``tau_0 = k_n (q_posture - q) - d_n w`` for a redundant arm, projected with
   the dynamically consistent ``N^T = I - J^T Jbar^T``, ``Jbar = M^-1 J^T Lambda``
   (Khatib 1987); clipped to the arm's torque limits; never NaN.

With ``inertia_decoupling=True`` the command is applied through the
task-space inertia ``Lambda = (J M^-1 J^T)^-1`` (Khatib 1987)::

    F' = Lambda Lambda_d^-1 (F - f) + f     (+ Lambda a_r, the feed-forward)

(``f`` the measured wrench, ``a_r`` the reference acceleration,
``Lambda_d = task_mass_kg I`` the desired apparent mass), so the closed loop is
``Lambda_d (xdd - a_r) = F - f`` along every task axis, decoupled, while the
stationary balance ``F = f`` and hence the meaning of the stiffness is kept.
The ``Jdot w`` term of Khatib's mu is left out (small at drawing speeds).
Every inverse near a singularity is damped (:func:`task_inertia`, and
:func:`~forcekit.multibody.damped_pinv` for the admittance's inverse
kinematics).

References
----------
O. Khatib, "A unified approach for motion and force control of robot
manipulators: the operational space formulation", IEEE J. Robotics and
Automation 3(1), 1987; C. W. Wampler, "Manipulator inverse kinematic solutions
based on vector formulations and damped least-squares methods", IEEE Trans.
SMC 16(1), 1986; Y. Nakamura and H. Hanafusa, "Inverse kinematic solutions with
singularity robustness for robot manipulator control", ASME J. Dyn. Syst.
Meas. Control 108, 1986; C. Ott, *Cartesian Impedance Control of Redundant and
Flexible-Joint Robots*, Springer 2008 (nullspace posture).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import KW_ONLY, dataclass, field
from typing import Any, ClassVar

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ..control import Measurement, SignalLayout, Tunable, WrenchProcessing
from ._observer import JointObserver, model_acceleration
from ._trajectory import acceleration_of, orientation_of

__all__ = ["TaskLaw", "VelocitySource", "default_wrench_processing", "task_inertia", "quaternion_error", "rotation_quaternion", "task_matrix"]

_VELOCITY_SOURCES = ("observer", "true", "derivative")


def task_matrix(name: str, value, size: int = 3) -> np.ndarray:
    """A symmetric positive semi-definite ``size x size`` gain from a number, ``size``
    numbers (a diagonal) or a matrix; read-only."""
    try:
        A = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r}: expected a number, {size} numbers or a "
                             f"{size}x{size} matrix") from None
    if A.ndim <= 1:
        try:
            A = np.diag(np.broadcast_to(A, (size,)).astype(float))
        except ValueError:
            raise ParameterError(f"{name} = {A.tolist()!r}: expected a number, {size} numbers or "
                                 f"a {size}x{size} matrix") from None
    if A.shape != (size, size) or not np.all(np.isfinite(A)):
        raise ParameterError(f"{name} = {A.tolist()!r}: expected a finite {size}x{size} matrix "
                             f"(or a number / {size} numbers for a diagonal one)")
    if not np.allclose(A, A.T, rtol=0, atol=1e-12 * max(1.0, np.abs(A).max())):
        raise ParameterError(f"{name} = {A.tolist()!r}: expected a symmetric matrix")
    low = float(np.linalg.eigvalsh(A)[0])
    if low < -1e-12 * max(1.0, np.abs(A).max()):
        raise ParameterError(f"{name} = {A.tolist()!r}: expected positive semi-definite "
                             f"(smallest eigenvalue {low:.3g})")
    A = A.copy()
    A.setflags(write=False)
    return A


def rotation_quaternion(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w >= 0, of the rotation matrix ``R``."""
    from ._arm import mujoco_module

    q = np.empty(4)
    mujoco_module().mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q if q[0] >= 0 else -q


def quaternion_error(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The orientation error (3,) (rad, base frame) that turns ``q`` into ``q_ref``:
    ``2 vec(q_ref q^-1)`` on the shorter way round (the quaternion error of
    Yuan 1988; Siciliano et al. 2009, sec. 3.7.3)."""
    w1, x1, y1, z1 = q_ref
    w2, x2, y2, z2 = q[0], -q[1], -q[2], -q[3]
    e = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                  w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                  w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                  w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    if e[0] < 0:
        e = -e
    return 2.0 * e[1:]


def _pinv(J: np.ndarray, damping: float) -> np.ndarray:
    from ._dls import damped_pinv

    return damped_pinv(J, damping=damping)


def _clearly_regular(G: np.ndarray, floor: float) -> bool:
    """True when the 3x3 positive semi-definite ``G``'s smallest eigenvalue is provably at
    least ``floor``: ``l_min = det / (l_mid l_max) >= det / trace^2`` (each eigenvalue is at
    most the trace), a few multiplications where ``eigvalsh`` costs ~20 us."""
    a, b, c = G[0, 0], G[0, 1], G[0, 2]
    e, f, i = G[1, 1], G[1, 2], G[2, 2]
    det = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
    trace = a + e + i
    return trace > 0.0 and det >= floor * trace * trace * (1.0 + 1e-9)   # a margin for rounding


def task_inertia(J: np.ndarray, M: np.ndarray, damping: float = 0.05) -> np.ndarray:
    """The task-space inertia ``Lambda = (J M^-1 J^T)^-1`` (Khatib 1987), damped near singularities.

    Exact while the smallest singular value ``s_min`` of ``J`` stays above
    ``t = 2 damping`` (the threshold of
    :func:`~forcekit.multibody.damped_pinv`); below it ``(A + mu I)^-1`` with
    ``A = J M^-1 J^T`` and ``mu = e_max lambda^2 / s_max^2``, ``lambda^2 =
    damping^2 (1 - (s_min / t)^2)`` (the rule of Nakamura and Hanafusa 1986,
    scaled into the inverse-mass units of ``A``).  Finite for every finite ``J``
    and positive definite ``M``.
    """
    A = J @ np.linalg.solve(M, J.T)
    A = 0.5 * (A + A.T)
    threshold = 2.0 * damping
    G = J @ J.T
    if G.shape == (3, 3) and _clearly_regular(G, threshold ** 2):
        try:
            return np.linalg.inv(A)          # the exact branch below, without the eigenvalues
        except np.linalg.LinAlgError:
            pass
    # the singular values of J from the (small, symmetric) J J^T: cheaper than an SVD
    s2 = np.linalg.eigvalsh(G)
    s_min, s_max = math.sqrt(max(float(s2[0]), 0.0)), math.sqrt(max(float(s2[-1]), 0.0))
    if s_max <= 0.0:
        return np.zeros_like(A)
    if s_min < threshold:
        lam2 = damping ** 2 * (1.0 - (s_min / threshold) ** 2)
        e_max = float(np.linalg.eigvalsh(A)[-1])
        A = A + (e_max * lam2 / s_max ** 2) * np.eye(A.shape[0])
    try:
        return np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(A)


def _nominal_tool(arm) -> tuple[float, np.ndarray, np.ndarray]:
    # the tool below the sensor in the law's model copy: mass, centre of gravity and the tool
    # site, in the sensor frame, at the home pose
    from ._arm import mujoco_module

    mj = mujoco_module()
    model = arm.rigid().model
    site = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, arm.sensor_site)
    body = int(model.site_bodyid[site])
    data = mj.MjData(model)
    data.qpos[:] = model.qpos0
    for j, name in enumerate(arm.joints):
        jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
        data.qpos[model.jnt_qposadr[jid]] = float(arm.home[j])
    mj.mj_kinematics(model, data)
    mj.mj_comPos(model, data)
    R = data.site_xmat[site].reshape(3, 3)
    p_s = data.site_xpos[site]
    tool = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SITE, arm.tool_site)
    cog = R.T @ (data.subtree_com[body] - p_s)
    offset = R.T @ (data.site_xpos[tool] - p_s)
    return float(model.body_subtreemass[body]), cog, offset


def default_wrench_processing(arm, Ts: float = 0.002) -> WrenchProcessing:
    """The arm's nominal tool load as a wrench processing: the mass below the F/T sensor in
    the law's model copy, its centre of gravity and the tool site in the sensor frame (at the
    home pose), no bias, no tare, no filter."""
    mass, cog, offset = _nominal_tool(arm)
    return WrenchProcessing(tool_mass_kg=mass, tool_cog_m=tuple(cog), tool_offset_m=tuple(offset),
                            Ts=Ts)


class VelocitySource(str):
    """The law's velocity source (``"observer"``, ``"true"`` or ``"derivative"``), a string
    that is also the contract's call ``law.velocity(state)``: the joint-velocity estimate
    (rad/s) held in ``state``."""

    __slots__ = ("_law",)

    def __new__(cls, value: str, law=None):
        obj = super().__new__(cls, value)
        obj._law = law
        return obj

    def __call__(self, state: np.ndarray) -> np.ndarray:
        if self._law is None:
            raise ParameterError(f"velocity {str(self)!r} is not bound to a law")
        return self._law.velocity_estimate(state)

    def __reduce__(self):
        return (str, (str(self),))


@dataclass(frozen=True)
class _Model:
    # the law's model copy and what it derives from it once (shared by a law's retuned copies)
    kin: Any
    wrench: Any
    torque_limits: np.ndarray
    damping: np.ndarray
    posture: np.ndarray
    task_mass: np.ndarray


@dataclass(frozen=True, eq=False)
class TaskLaw:
    """The common part of the task-space laws (see the module text); not used alone.

    Parameters
    ----------
    arm : Arm
        The arm the law believes in; its model copy is ``arm.kinematics()``.
    trajectory : TaskTrajectory or None
        The tool site's reference; None holds the start pose.
    Ts : float
        Controller period (s).
    velocity : {'observer', 'true', 'derivative'}
        The joint-velocity source.  The attribute is a :class:`VelocitySource`:
        the string, and the contract's call ``law.velocity(state)`` (the
        estimate, rad/s).
    observer_bandwidth_hz : float or (n,) array
        The observer's Butterworth radius per joint (Hz).
    derivative_time_constant_s : float
        Tf of the filtered derivative (``velocity='derivative'``).
    wrench : WrenchProcessing or None
        How the raw sensor wrench becomes the exerted wrench (None: the model's
        tool load below the sensor).
    gravity_compensation, coriolis_compensation : bool
        Add g(q), and c(q, w) at the estimated velocity, of the model copy.
    damping_compensation : bool
        Add the model copy's viscous joint damping ``d_v w`` (at the estimated
        velocity), so the task-space damping is the law's ``D`` alone.
    acceleration_feedforward : bool
        Add ``Lambda a_r``, the task inertia times the trajectory's acceleration
        (Khatib 1987): the reference's own inertial forces, including those a
        motion in the surface's plane couples into the normal, are supplied
        ahead of any error.
    inertia_decoupling : bool
        Apply the command through the task-space inertia (Khatib 1987).
    task_mass_kg : float or None
        The desired apparent mass with decoupling (None: the mean diagonal of
        the translational task inertia at the home pose).
    task : {'position', 'pose'} or None
        3-D position, or 6-D pose with a quaternion orientation error; None:
        position for fewer than six joints, pose otherwise.
    nullspace_stiffness_Nm_per_rad, nullspace_damping_Nms_per_rad : float
        The posture torque in the task's nullspace (redundant arms only);
        damping None: ``2 sqrt(k)`` (critical for a unit inertia).
    posture : (n,) array or None
        The posture (rad); None: ``arm.home``.
    dls_damping : float
        The damping factor of the damped least-squares inverses.
    compiled : bool
        Step in compiled code (Numba) where the law, its options, its
        wrench processing and its trajectory have a compiled form (the torque
        laws of a position task; :mod:`forcekit.multibody._task_compiled`): the
        same arithmetic as the Python step, the same torques; False: the Python
        step, the reference.
    """

    command_mode: ClassVar[str] = "torque"
    reference_unit: ClassVar[str] = "m"

    arm: Any
    _: KW_ONLY
    trajectory: Any = None
    Ts: float = 0.002
    velocity: str = "observer"
    observer_bandwidth_hz: Any = 30.0
    derivative_time_constant_s: float = 0.01
    wrench: Any = None
    gravity_compensation: bool = True
    coriolis_compensation: bool = True
    damping_compensation: bool = True
    acceleration_feedforward: bool = True
    inertia_decoupling: bool = False
    task_mass_kg: float | None = None
    task: str | None = None
    nullspace_stiffness_Nm_per_rad: float = 0.0
    nullspace_damping_Nms_per_rad: float | None = None
    posture: Any = None
    dls_damping: float = 0.05
    compiled: bool = True
    n_joints: int = field(init=False)

    # --- construction ------------------------------------------------------
    def _check_base(self) -> None:
        name = type(self).__name__
        arm = self.arm
        if not (hasattr(arm, "kinematics") and hasattr(arm, "n_joints")):
            raise ParameterError(f"{name}.arm = {arm!r}: expected a forcekit.multibody.Arm")
        n = int(arm.n_joints)
        object.__setattr__(self, "n_joints", n)
        object.__setattr__(self, "Ts", v.positive(f"{name}.Ts", self.Ts))
        if not isinstance(self.velocity, str) or self.velocity not in _VELOCITY_SOURCES:
            raise ParameterError(f"{name}.velocity = {self.velocity!r}: expected one of "
                                 f"{', '.join(map(repr, _VELOCITY_SOURCES))}")
        object.__setattr__(self, "velocity", VelocitySource(str(self.velocity), self))
        object.__setattr__(self, "derivative_time_constant_s",
                           v.positive(f"{name}.derivative_time_constant_s",
                                      self.derivative_time_constant_s))
        for flag in ("gravity_compensation", "coriolis_compensation", "damping_compensation",
                     "acceleration_feedforward", "inertia_decoupling", "compiled"):
            if not isinstance(getattr(self, flag), bool):
                raise ParameterError(f"{name}.{flag} = {getattr(self, flag)!r}: expected True or False")
        task = self.task if self.task is not None else ("position" if n < 6 else "pose")
        if task not in ("position", "pose"):
            raise ParameterError(f"{name}.task = {self.task!r}: expected 'position' or 'pose'")
        object.__setattr__(self, "task", task)
        if self.trajectory is not None and not (hasattr(self.trajectory, "position")
                                                and hasattr(self.trajectory, "velocity")):
            raise ParameterError(f"{name}.trajectory = {self.trajectory!r}: expected a "
                                 "TaskTrajectory (position(t), velocity(t)) or None")
        if self.wrench is not None and not all(hasattr(self.wrench, a) for a in
                                               ("process", "state_size", "initial_state")):
            raise ParameterError(f"{name}.wrench = {self.wrench!r}: expected a "
                                 "forcekit.control.WrenchProcessing or None")
        if self.task_mass_kg is not None:
            object.__setattr__(self, "task_mass_kg", v.positive(f"{name}.task_mass_kg",
                                                                self.task_mass_kg))
        object.__setattr__(self, "nullspace_stiffness_Nm_per_rad",
                           v.nonnegative(f"{name}.nullspace_stiffness_Nm_per_rad",
                                         self.nullspace_stiffness_Nm_per_rad))
        if self.nullspace_damping_Nms_per_rad is not None:
            object.__setattr__(self, "nullspace_damping_Nms_per_rad",
                               v.nonnegative(f"{name}.nullspace_damping_Nms_per_rad",
                                             self.nullspace_damping_Nms_per_rad))
        if self.posture is not None:
            p = np.asarray(self.posture, dtype=float).reshape(-1)
            if p.shape != (n,) or not np.all(np.isfinite(p)):
                raise ParameterError(f"{name}.posture = {np.asarray(self.posture).tolist()!r}: "
                                     f"expected {n} finite joint angles (rad)")
            p.setflags(write=False)
            object.__setattr__(self, "posture", p)
        object.__setattr__(self, "dls_damping", v.positive(f"{name}.dls_damping", self.dls_damping))
        if self.velocity == "observer":
            JointObserver(n, self.Ts, self.observer_bandwidth_hz)   # refuse a bad bandwidth now

    # --- the contract ------------------------------------------------------
    @functools.cached_property
    def layout(self) -> SignalLayout:
        """The measurement it reads: n joints and the raw sensor wrench."""
        return SignalLayout(self.n_joints, wrench=True, wrench_frame="sensor")

    @functools.cached_property
    def _slices(self) -> tuple[slice, slice, int, int, int]:
        # (true velocities w1, wrench, velocity offset, wrench offset, law offset), once
        lay = self.layout
        ts = lay.true_state
        return (slice(ts.start + 1, ts.stop, 4), lay.wrench_slice, self._velocity_offset,
                self._wrench_offset, self._law_offset)

    @property
    def uses_true_state(self) -> bool:
        """True iff the law reads the true joint velocities (``velocity='true'``)."""
        return self.velocity == "true"

    @property
    def task_size(self) -> int:
        """3 for a position task, 6 for a pose task."""
        return 3 if self.task == "position" else 6

    @functools.cached_property
    def observer(self) -> JointObserver | None:
        """The joint observer (``velocity='observer'``), else None."""
        if self.velocity != "observer":
            return None
        return JointObserver(self.n_joints, self.Ts, self.observer_bandwidth_hz)

    @functools.cached_property
    def _model(self) -> _Model:
        kin = self.arm.kinematics()
        rigid = self.arm.rigid().model
        from ._arm import mujoco_module

        mj = mujoco_module()
        dofs = [int(rigid.jnt_dofadr[mj.mj_name2id(rigid, mj.mjtObj.mjOBJ_JOINT, j)])
                for j in self.arm.joints]
        wrench = self.wrench if self.wrench is not None else default_wrench_processing(self.arm, self.Ts)
        posture = (np.asarray(self.arm.home, dtype=float) if self.posture is None
                   else np.asarray(self.posture, dtype=float))
        if self.task_mass_kg is not None:
            mass = self.task_mass_kg
        else:
            kin.update(np.asarray(self.arm.home, dtype=float))
            Lam = task_inertia(np.asarray(kin.jacobian)[:3], kin.mass_matrix, self.dls_damping)
            mass = max(float(np.trace(Lam)) / 3.0, 1e-3)
        # rotational apparent inertia with decoupling: the translational mass times 0.01 m^2
        task_mass = np.array([mass] * 3 + [0.01 * mass] * 3)[: self.task_size]
        return _Model(kin, wrench, np.asarray(self.arm.torque_limits, dtype=float),
                      np.asarray(rigid.dof_damping[dofs], dtype=float), posture, task_mass)

    # the state: [hold point (3), hold quaternion (4), velocity source (3n), wrench, law]
    @property
    def _velocity_offset(self) -> int:
        return 7

    @property
    def _wrench_offset(self) -> int:
        return 7 + 3 * self.n_joints

    @property
    def _law_offset(self) -> int:
        return self._wrench_offset + int(self._model.wrench.state_size)

    @property
    def state_names(self) -> tuple[str, ...]:
        """The names of the state's slots."""
        n = self.n_joints
        names = [f"hold.x[{i}]" for i in range(3)] + [f"hold.q[{i}]" for i in range(4)]
        if self.velocity == "observer":
            names += ([f"q_hat[{j}]" for j in range(n)] + [f"w_hat[{j}]" for j in range(n)]
                      + [f"a_model[{j}]" for j in range(n)])
        else:
            names += ([f"q_prev[{j}]" for j in range(n)] + [f"w[{j}]" for j in range(n)]
                      + [f"unused[{j}]" for j in range(n)])
        names += [f"wrench[{i}]" for i in range(int(self._model.wrench.state_size))]
        names += list(self._law_state_names())
        return tuple(names)

    def _law_state_names(self) -> tuple[str, ...]:
        return ()

    def _law_initial_state(self) -> np.ndarray:
        return np.zeros(len(self._law_state_names()))

    def initial_state(self, position0, reference0=None) -> np.ndarray:
        """A fresh state at rest at the measured angles ``position0`` (rad); ``reference0``
        is ignored (the reference is the law's trajectory)."""
        n = self.n_joints
        q0 = np.asarray(position0, dtype=float).reshape(-1)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ParameterError(f"position0 = {np.asarray(position0).tolist()!r}: expected {n} "
                                 "finite joint angles (rad)")
        model = self._model
        model.kin.update(q0)
        hold = np.concatenate([np.asarray(model.kin.position, dtype=float),
                               rotation_quaternion(model.kin.rotation)])
        velocity = np.concatenate([q0, np.zeros(2 * n)])
        return np.concatenate([hold, velocity, np.asarray(model.wrench.initial_state(), dtype=float),
                               self._law_initial_state()])

    def velocity_estimate(self, state: np.ndarray) -> np.ndarray:
        """The joint-velocity estimate (rad/s) held in ``state`` (as :meth:`velocity`)."""
        n, o = self.n_joints, self._velocity_offset
        return np.asarray(state)[..., o + n:o + 2 * n].copy()

    # ``law.velocity`` is the source (a string) and the contract's call ``law.velocity(state)``
    # --- run-time parameters -------------------------------------------------
    def tunable(self) -> dict[str, Tunable]:
        return {}

    def parameters(self) -> np.ndarray:
        """The tunable values packed (the order of :meth:`tunable`), for bumpless ramps."""
        return np.array([t.value for t in self.tunable().values()], dtype=float)

    def _tunable_fields(self) -> dict[str, str]:
        # tunable name -> field name
        return {}

    def with_parameters(self, **values: float):
        """A new law with ``values`` (names of :meth:`tunable`), validated; it shares this law's
        model copy (so a retune builds no new MuJoCo data)."""
        owner, tunables = type(self).__name__, self.tunable()
        checked = {}
        for name, value in values.items():
            if name not in tunables:
                known = ", ".join(f"{t.name} ({t.unit})" if t.unit else t.name for t in tunables.values())
                raise ParameterError(f"{owner} has no run-time parameter {name!r}: expected one of "
                                     f"{known or 'none'}")
            checked[name] = tunables[name].check(value, owner)
        if not checked:
            return self
        fields = self._tunable_fields()
        new = dataclasses.replace(self, **{fields[k]: val for k, val in checked.items()})
        # the same arm and options: the same model copy (a scratch pad, stepped by one law at a
        # time, as a run steps either the old law or the new one in each cycle)
        new.__dict__["_model"] = self._model
        if "_compiled_step" in self.__dict__:     # the same packing: the tunables come in p
            new.__dict__["_compiled_step"] = self.__dict__["_compiled_step"]
        return new

    # --- one sample ----------------------------------------------------------
    def step(self, state: np.ndarray, measurement: Measurement | np.ndarray) -> np.ndarray:
        """One sample: update ``state`` in place and return the joint torques (N m)."""
        return self.step_packed(self._packed, state, measurement)

    @functools.cached_property
    def _packed(self) -> np.ndarray:
        p = self.parameters()
        p.setflags(write=False)
        return p

    def _vector(self, measurement) -> np.ndarray:
        """The measurement as the layout's vector (a Measurement or an array), its size checked."""
        m = measurement.to_array() if isinstance(measurement, Measurement) else np.asarray(measurement)
        if len(m) != self.layout.size:
            self.layout.check(m)
        return m

    @functools.cached_property
    def _compiled_step(self):
        # the packed law of the compiled step, or None (not covered, or compiled=False)
        if not self.compiled:
            return None
        from ._task_compiled import compiled_step

        return compiled_step(self)

    def step_packed(self, p, state: np.ndarray, measurement) -> np.ndarray:
        """As :meth:`step` with the tunable values ``p`` (:meth:`parameters`' layout)."""
        fast = self._compiled_step
        if fast is not None:
            tau = fast.step(p, state, self._vector(measurement))
            if tau is not None:
                return tau
        return self.reference_step(p, state, measurement)

    def reference_step(self, p, state: np.ndarray, measurement) -> np.ndarray:
        """:meth:`step_packed` in Python: the reference the compiled step is checked against."""
        m = self._vector(measurement)
        n, model = self.n_joints, self._model
        kin = model.kin
        true_w, wrench_slice, o, wo, lo = self._slices
        t = float(m[0])
        q = np.array(m[1:1 + n], dtype=float)
        if self.velocity == "observer":
            w = self.observer.correct(state[o:o + 3 * n], q).copy()
        elif self.velocity == "derivative":
            a = math.exp(-self.Ts / self.derivative_time_constant_s)
            w = a * state[o + n:o + 2 * n] + (1.0 - a) / self.Ts * (q - state[o:o + n])
            state[o:o + n] = q
            state[o + n:o + 2 * n] = w
        else:
            w = np.array(m[true_w], dtype=float)          # w1: the measured (motor) side
            state[o:o + n] = q
            state[o + n:o + 2 * n] = w
        if not math.isfinite(float(q.sum() + w.sum())):
            return self._safe_torque(state)
        kin.update(q, w)
        raw = m[wrench_slice]
        ws = state[wo:lo]
        f = (np.asarray(model.wrench.process(ws, raw, kin.sensor_rotation), dtype=float)
             if math.isfinite(float(raw.sum())) else np.zeros(6))
        J = kin.jacobian
        mt = self.task_size
        Jt = J[:mt]
        ctx = _Sample(self, state, t, q, w, kin, f, Jt)
        F = self._task_command(p, state[lo:], ctx)
        M = kin.mass_matrix
        feedforward = self.acceleration_feedforward and bool(ctx.acceleration_r.any())
        k_null = self.nullspace_stiffness_Nm_per_rad
        nullspace = k_null > 0 and n > mt
        # the task inertia once a step, for whichever of the three uses it
        Lam = (task_inertia(Jt, M, self.dls_damping)
               if self.inertia_decoupling or feedforward or nullspace else None)
        if self.inertia_decoupling or feedforward:
            if self.inertia_decoupling:
                fm = f[:mt]
                F = Lam @ ((F - fm) / model.task_mass) + fm
            if feedforward:
                F = F + Lam[:, :3] @ ctx.acceleration_r
        tau = Jt.T @ F
        if self.gravity_compensation and self.coriolis_compensation:
            tau += kin.bias
        elif self.gravity_compensation:
            tau += kin.gravity
        elif self.coriolis_compensation:
            tau += kin.bias - kin.gravity
        if self.damping_compensation:
            tau += model.damping * w
        if nullspace:
            d_null = (2.0 * math.sqrt(k_null) if self.nullspace_damping_Nms_per_rad is None
                      else self.nullspace_damping_Nms_per_rad)
            tau0 = k_null * (model.posture - q) - d_null * w
            Jbar = np.linalg.solve(M, Jt.T) @ Lam
            tau += tau0 - Jt.T @ (Jbar.T @ tau0)
        if not math.isfinite(float(tau.sum())):
            tau = np.where(np.isfinite(tau), tau, 0.0)
        np.clip(tau, -model.torque_limits, model.torque_limits, out=tau)
        if self.velocity == "observer":
            acc = model_acceleration(M, kin.bias, tau, J, f, model.damping, w, self.Ts)
            self.observer.drive(state[o:o + 3 * n], acc)
        return tau

    def _safe_torque(self, state: np.ndarray) -> np.ndarray:
        # a non-finite measurement: no information to act on, so no torque (the supervisor's
        # business), and the observer is not driven by it
        return np.zeros(self.n_joints)

    def _task_command(self, p, law_state: np.ndarray, s: _Sample) -> np.ndarray:
        raise NotImplementedError


class _Sample:
    """One sample's quantities, computed once and read by the law's task command."""

    __slots__ = ("law", "state", "t", "q", "w", "kin", "wrench", "J", "position", "velocity_task",
                 "position_r", "velocity_r", "acceleration_r", "_rot")

    def __init__(self, law: TaskLaw, state, t, q, w, kin, wrench, J) -> None:
        self.law, self.state, self.t, self.q, self.w, self.kin = law, state, t, q, w, kin
        self.wrench, self.J = wrench, J
        self.position = np.asarray(kin.position, dtype=float).copy()
        self.velocity_task = J @ w
        traj = law.trajectory
        if traj is None:
            self.position_r = np.array(state[0:3])
            self.velocity_r = np.zeros(3)
            self.acceleration_r = np.zeros(3)
        else:
            self.position_r = np.asarray(traj.position(t), dtype=float)
            self.velocity_r = np.asarray(traj.velocity(t), dtype=float)
            self.acceleration_r = acceleration_of(traj, t)
        self._rot = None

    def error(self) -> tuple[np.ndarray, np.ndarray]:
        """(pose error (3 or 6,), its rate (3 or 6,)): ``x_r - x`` and ``v_r - xdot``
        (orientation by the quaternion error, angular velocity reference zero)."""
        e = self.position_r - self.position
        de = self.velocity_r - self.velocity_task[:3]
        if self.law.task == "position":
            return e, de
        q_ref = orientation_of(self.law.trajectory, self.t) if self.law.trajectory is not None else None
        if q_ref is None:
            q_ref = np.array(self.state[3:7])
        e_rot = quaternion_error(q_ref, rotation_quaternion(self.kin.rotation))
        return np.concatenate([e, e_rot]), np.concatenate([de, -self.velocity_task[3:6]])
