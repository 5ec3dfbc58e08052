"""An :class:`~forcekit.multibody.Arm` on MuJoCo as a runtime backend.

Each ``write`` holds the joint torques (clipped to the arm's limits, as its motors
are) over one controller period of whole MuJoCo steps; each ``read`` fills the
measurement of ``SignalLayout(n, wrench=True, wrench_frame="sensor")`` through the
one builder: the measured joint angles (the motor side of flexible joints), no
per-joint force (0.0), the true state ``[phi1, w1, phi2, w2]`` per joint when
allowed, and the RAW six-axis F/T reading in the sensor frame (MuJoCo's ``force``
and ``torque`` sensors: the tool's gravity and inertia included, like a real
sensor).

Sign of the raw reading: MuJoCo's force/torque sensors give the wrench the sensor
site's body (the tool side, the child) receives from its parent (the wrist), in the
sensor frame, about the sensor site.  At rest that wrench holds the tool up: it is
the NEGATIVE of the tool's gravity wrench (force ``+R^T m |g| z``, upward for the
pen); pressing on a board ADDS the wrench the tool exerts on the board (the wrist
pushes the tool into the board), moved to the sensor origin.  So
``raw - raw_at_rest = exerted`` (sensor frame, about the sensor site), which the
tests in ``tests/multibody/test_mujoco_arm.py`` check against the contact.

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012; dm_control's ``Physics`` (whole physics steps per control
step).
"""

from __future__ import annotations

import math

import numpy as np

from .._core import validate as v
from .._core.errors import DivergenceError, ParameterError
from ..control import SignalLayout, put_joint, put_true_state, put_wrench
from ..runtime import RobotBackend
from ..simulation import substeps
from ._description import FORCE_SENSOR, TIP_GEOM, TORQUE_SENSOR, Arm
from ._whiteboard import BOARD_GEOM, BOARD_JOINT

__all__ = ["MujocoArm"]

_SERVO_HZ, _SERVO_ZETA = 15.0, 0.8     # the position servo of command_mode="position"



def _cross(a, b) -> np.ndarray:
    """The cross product of two 3-vectors (``np.cross`` costs ~20 us a call: it is in every
    physics step)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])

class MujocoArm(RobotBackend):
    """The arm of an :class:`Arm` (and its board), stepped by MuJoCo.

    Parameters
    ----------
    arm : Arm
    q0 : array_like (n,), optional
        Initial joint angles (rad; the link side); default ``arm.home``.  Flexible
        joints start at their static equilibrium: the motor side ahead of the link
        by the spring's deflection under gravity, ``g(q0) / k``.
    command_mode : {"torque", "position"}
        What ``write`` takes: joint torques (N m), or joint position references
        (rad) for the arm's own servo (a PD at the physics rate with gravity
        feed-forward from the rigid model, 15 Hz, damping ratio 0.8 per joint).
    divergence_limit : float
        Any joint speed beyond this (rad/s), or a non-finite state, raises
        :class:`~forcekit.DivergenceError`.
    true_state : bool
        Whether ``read`` fills the true state (simulation only).

    Attributes
    ----------
    t, q, link_q, true_velocity, link_velocity, tool_position, normal_force,
    contact_wrench, sensor_wrench, sensor_rotation, board_displacement, torque
        Records per cycle read so far (copies; N+1 rows, the torque N): time (s);
        measured angles (rad); link angles; the measured angles' velocity and the
        links' (rad/s); the tool site (base frame, m); the pen-board normal contact
        force (N, >= 0); the wrench the tool exerts on the board, base frame, about
        the tool site ``[Fx, Fy, Fz, Tx, Ty, Tz]``; the raw sensor wrench (sensor
        frame); base <- sensor rotations; the board's displacement along its
        normal (m, + into the board); the torques applied after clipping (N m).

    References
    ----------
    Todorov, Erez, Tassa 2012; Spong 1987 (the flexible joints' true state).
    """

    provides_true_state = True

    def __init__(self, arm: Arm, *, q0=None, command_mode: str = "torque",
                 divergence_limit: float = 1e3, true_state: bool = True) -> None:
        if not isinstance(arm, Arm):
            raise ParameterError(f"arm = {arm!r}: expected a forcekit.multibody.Arm")
        if command_mode not in ("torque", "position"):
            raise ParameterError(f"command_mode = {command_mode!r}: expected 'torque' or 'position'")
        if not isinstance(true_state, bool):
            raise ParameterError(f"true_state = {true_state!r}: expected True or False")
        self.arm = arm
        self.n_joints = n = arm.n_joints
        q0 = arm.home if q0 is None else q0
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ParameterError(f"q0 = {np.asarray(q0).tolist()!r}: expected {n} finite joint angles (rad)")
        self.q0 = q0
        self.command_mode = command_mode
        self.divergence_limit = v.positive("divergence_limit", divergence_limit)
        self.provides_true_state = true_state
        self._layout = SignalLayout(n, wrench=True, wrench_frame="sensor")
        self._limits = np.array(arm.torque_limits)
        self._push = (np.zeros(3), np.zeros(3))
        self._push_held = self._push_set = False     # a push held; one written into xfrc_applied
        self._data = None
        self.stopped = False

    @property
    def layout(self) -> SignalLayout:
        return self._layout

    # --- set-up -----------------------------------------------------------------------
    def start(self, Ts: float, n_cycles: int) -> None:
        import mujoco as mj

        arm = self.arm
        self._n_sub, _ = substeps(Ts, arm.physics_dt)         # SamplingError unless whole
        model = arm.model
        data = mj.MjData(model)
        self._mj, self._model, self._data, self._Ts = mj, model, data, Ts
        jid = [arm.joint_id(j) for j in arm.joints]
        self._lq = np.array([model.jnt_qposadr[i] for i in jid])
        self._lv = np.array([model.jnt_dofadr[i] for i in jid])
        if arm.motor_joints is not None:
            mid = [arm.joint_id(j) for j in arm.motor_joints]
            self._mq = np.array([model.jnt_qposadr[i] for i in mid])
            self._mv = np.array([model.jnt_dofadr[i] for i in mid])
        else:
            self._mq, self._mv = self._lq, self._lv
        self._act = np.array([mj.mj_name2id(model, mj.mjtObj.mjOBJ_ACTUATOR, a) for a in arm.actuators])
        if np.any(self._act < 0):
            raise ParameterError(f"arm {arm.name!r}: expected forcekit's motors {arm.actuators}")
        self._site = arm.site_id(arm.tool_site)
        self._site_body = int(model.site_bodyid[self._site])
        self._sensor = arm.site_id(arm.sensor_site)
        fs = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SENSOR, FORCE_SENSOR)
        ts = mj.mj_name2id(model, mj.mjtObj.mjOBJ_SENSOR, TORQUE_SENSOR)
        self._fadr, self._tadr = int(model.sensor_adr[fs]), int(model.sensor_adr[ts])
        self._tip = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, TIP_GEOM)
        self._plate = mj.mj_name2id(model, mj.mjtObj.mjOBJ_GEOM, BOARD_GEOM) if arm.board else -1
        bj = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, BOARD_JOINT) if arm.board else -1
        self._board_q = int(model.jnt_qposadr[bj]) if bj >= 0 else -1
        self._kin = arm.kinematics()
        self._set_initial(data)
        # the first reading is of the arm held still (brakes on): the motors' holding torques
        # for the forward pass only; write() sets the law's before the first step
        data.ctrl[self._act] = np.clip(self._kin.update(self.q0).gravity, -self._limits, self._limits)
        mj.mj_forward(model, data)
        self._buf = np.zeros(6)
        from . import _arm_kernels

        self._kernels = _arm_kernels
        n, nj = n_cycles + 1, self.n_joints
        # the records: one row a cycle (filled by _arm_kernels.record_cycle), seen by column
        self._table = table = np.empty((n, _arm_kernels.row_width(nj)))
        c = 4 * nj
        self._Q, self._LQ = table[:, :nj], table[:, nj:2 * nj]
        self._W1, self._W2 = table[:, 2 * nj:3 * nj], table[:, 3 * nj:c]
        self._X, self._SW = table[:, c:c + 3], table[:, c + 3:c + 9]
        self._SR = table[:, c + 9:c + 18].reshape(n, 3, 3)
        self._FN, self._CW, self._B = table[:, c + 18], table[:, c + 19:c + 25], table[:, c + 25]
        self._U = np.empty((n_cycles, nj))
        self._idx = np.concatenate([
            [nj, self._site, self._sensor, self._fadr, self._tadr, self._board_q],
            self._mq, self._lq, self._mv, self._lv]).astype(np.int64)
        self._k, self._n_cycles = 0, n_cycles
        # the MjData arrays the cycle touches, as views taken once (each attribute access of the
        # bindings builds a new array object), and the true-state block's slots in the measurement
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._sensordata, self._site_xpos, self._site_xmat = data.sensordata, data.site_xpos, data.site_xmat
        self._xfrc = data.xfrc_applied
        self._push_set = False                    # a fresh MjData: nothing written yet
        # a period in one compiled call (MuJoCo's C functions) where the library is at hand
        from ._mujoco_c import AVAILABLE, data_layout

        self._one_call = AVAILABLE
        self._addresses = (model._address, data._address)
        # where compiled code finds the contact list (and MuJoCo's counters) in MjData, if known
        layout = data_layout() if AVAILABLE else None
        self._data_layout = None if layout is None else np.array(layout, dtype=np.int64)
        self._plant_floats = np.array([Ts, self.divergence_limit], dtype=float)
        self._badqacc = data.warning[mj.mjtWarning.mjWARN_BADQACC]
        if self.command_mode == "position":
            kin = self._kin.update(self.q0)
            Mii = np.diag(kin.mass_matrix).copy()
            wn = 2 * math.pi * _SERVO_HZ
            self._kp, self._kv = Mii * wn * wn, 2 * _SERVO_ZETA * Mii * wn
        self._record()
        self.stopped = False

    def _set_initial(self, data) -> None:
        model = self._model
        data.qpos[self._lq] = self.q0
        if self.arm.motor_joints is not None:
            # motors ahead of the links by the spring's static deflection: link equilibrium
            # -k (phi2 - phi1) - g = 0 for the spring tendon L = phi2 - phi1
            g = self._kin.update(self.q0).gravity
            k = np.array([self._spring(j) for j in self.arm.joints])
            data.qpos[self._mq] = self.q0 + g / k

    def _spring(self, joint: str) -> float:
        mj, m = self._mj, self._model
        t = mj.mj_name2id(m, mj.mjtObj.mjOBJ_TENDON, joint + "_spring")
        if t < 0:
            raise ParameterError(f"arm {self.arm.name!r}: flexible joint {joint!r} has no spring tendon "
                                 f"{joint + '_spring'!r}")
        return float(m.tendon_stiffness[t])

    def _started(self):
        if self._data is None:
            raise ParameterError("MujocoArm: start(Ts, n_cycles) must come before read/write")
        return self._data

    # --- the world's signals ----------------------------------------------------------
    def _record(self, limit: float = math.inf) -> bool:
        """The signals of the state reached (cycle k); data holds a full forward pass.  False
        (nothing recorded) when a joint speed is beyond ``limit`` or not finite."""
        data, row = self._data, self._table[self._k]
        if not self._kernels.record_cycle(self._qpos, self._qvel, self._sensordata, self._site_xpos,
                                          self._site_xmat, self._idx, row, limit):
            return False
        if self._plate >= 0 and data.ncon:
            self._contact(data, row)
        return True

    def _contact(self, data, row) -> None:
        """The pen-board normal force and the wrench the tool exerts (base frame, tool site)
        into the record ``row``: MuJoCo's contact forces, summed by the compiled copy."""
        if self._data_layout is not None:     # the contact list read in place, in compiled code
            self._kernels.data_contact(*self._addresses, self._data_layout, self._tip, self._plate,
                                       self._site_xpos, self._site, row, 4 * self.n_joints + 18)
            return
        mj, model = self._mj, self._model
        ncon = data.ncon
        forces = np.empty((ncon, 6))
        for i in range(ncon):
            mj.mj_contactForce(model, data, i, forces[i])
        contacts = data.contact
        c = 4 * self.n_joints
        self._kernels.contact_wrench(forces, contacts.frame, contacts.pos, contacts.geom, self._tip,
                                     self._plate, self._site_xpos[self._site], row[c + 18:c + 25])

    def read(self, m: np.ndarray) -> bool:
        self._started()
        k, n = self._k, self.n_joints
        allowed = self.provides_true_state
        if not isinstance(m, np.ndarray) or m.ndim != 1:
            x = np.empty(4)
            for j in range(n):
                put_joint(m, n, j, self._Q[k, j], 0.0, math.nan)    # the reference is the loop's
                x[0], x[1], x[2], x[3] = self._Q[k, j], self._W1[k, j], self._LQ[k, j], self._W2[k, j]
                put_true_state(m, n, j, x, allowed)
            put_wrench(m, n, self._SW[k])
            return True
        # the builder's slots (put_joint, put_true_state, put_wrench), compiled
        if m.size < self._layout.size:       # the kernel writes every slot: refuse a short vector
            self._layout.check(m)
        self._kernels.fill_measurement(self._table[k], n, allowed, m)
        return True

    # --- commands ---------------------------------------------------------------------
    def apply_force(self, force_N, torque_Nm=(0.0, 0.0, 0.0)) -> None:
        """Push the tool at the tool site with ``force_N`` (3,) and ``torque_Nm`` (3,) (base
        frame), held until changed (zeros release it)."""
        f = np.asarray(force_N, dtype=float)
        t = np.asarray(torque_Nm, dtype=float)
        if f.shape != (3,) or t.shape != (3,) or not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            raise ParameterError(f"apply_force({np.asarray(force_N).tolist()!r}, "
                                 f"{np.asarray(torque_Nm).tolist()!r}): expected two finite 3-vectors "
                                 "(N, N m)")
        self._push = (f.copy(), t.copy())
        self._push_held = bool(f.any() or t.any())

    def _apply_push(self, data) -> None:
        # on the tool's body (xfrc_applied acts at its centre of mass: the moment moved there),
        # so the F/T sensor between the wrist and the tool measures the push, as a real one
        # would; a joint-space force (qfrc_applied) would bypass the sensor
        if not self._pushing():
            return                                     # nothing pushes, nothing to clear
        f, t = self._push
        b = self._site_body
        data.xfrc_applied[b, :3] = f
        data.xfrc_applied[b, 3:] = t + _cross(data.site_xpos[self._site] - data.xipos[b], f)
        self._push_set = bool(data.xfrc_applied[b].any())

    def _pushing(self) -> bool:
        """Whether a push is held or one is still to be cleared from ``xfrc_applied``."""
        if not (self._push_held or self._push_set):
            return False                        # nothing held, nothing written: nothing to look at
        f, t = self._push
        return bool(f.any() or t.any() or self._xfrc[self._site_body].any())

    def write(self, command) -> None:
        data = self._started()
        u = np.asarray(command, dtype=float)
        if u.shape != (self.n_joints,):
            raise ParameterError(f"MujocoArm.write(command of shape {u.shape}): expected "
                                 f"({self.n_joints},), one per joint")
        if self._k >= self._n_cycles:         # the world ends with the run it was started for
            return
        mj, model = self._mj, self._model
        if self.command_mode == "torque" and self._one_call and not self._pushing():
            k = self._k
            self._k += 1
            row = self._table[self._k]
            ok = self._kernels.step_period(u, self._limits, self._U[k], self._ctrl, self._act,
                                           *self._addresses, self._n_sub, self._qpos, self._qvel,
                                           self._sensordata, self._site_xpos, self._site_xmat,
                                           self._idx, row, self.divergence_limit)
            if self._badqacc.number > 0 or not ok:
                self._diverged()
            if self._plate >= 0 and data.ncon:
                self._contact(data, row)
            # MuJoCo reports running out of memory as an error the bindings turn into a Python
            # exception, which compiled code cannot pass on: far from the limit only
            if 4 * (data.maxuse_arena + data.maxuse_stack) > model.narena:     # bytes
                self._one_call = False
            return
        if self.command_mode == "torque":
            self._kernels.apply_torque(u, self._limits, self._U[self._k], self._ctrl, self._act)
            if self._pushing():                # the push's moment arm moves: set it every step
                self._apply_push(data)
                mj.mj_step2(model, data)       # the forward pass of the record is this step's first half
                for _ in range(self._n_sub - 1):
                    self._apply_push(data)
                    mj.mj_step(model, data)
            else:                              # the torque held: the period's other steps in one call
                mj.mj_step2(model, data)
                if self._n_sub > 1:
                    mj.mj_step(model, data, nstep=self._n_sub - 1)
        else:
            g = self._kin.update(data.qpos[self._mq]).gravity
            for _ in range(self._n_sub):
                tau = g + self._kp * (u - data.qpos[self._mq]) - self._kv * data.qvel[self._mv]
                tau = np.clip(tau, -self._limits, self._limits)
                data.ctrl[self._act] = tau
                self._apply_push(data)
                mj.mj_step(model, data)
            self._U[self._k] = tau
        self._k += 1
        mj.mj_forward(model, data)
        if self._badqacc.number > 0 or not self._record(self.divergence_limit):
            self._diverged()

    # --- whole cycles in compiled code (simulate_task's loop) -------------------------------
    def _can_run_compiled(self) -> bool:
        """Whether the next cycles can run in one compiled call (torque commands, MuJoCo's
        library and MjData's layout at hand, no push to apply, the run not over)."""
        return (self._data is not None and self.command_mode == "torque" and self._one_call
                and self._data_layout is not None and not self._pushing()
                and self._k < self._n_cycles)

    def _plant_pointers(self, estimate: np.ndarray, sensed: np.ndarray, velocity_offset: int,
                        kernels) -> np.ndarray:
        """The addresses and sizes of the arrays :func:`_task_kernels.run` steps this backend
        with (the caller keeps ``estimate`` and ``sensed`` alive during the call)."""
        k = kernels
        rows, width = self._table.shape
        for a, shape in ((estimate, (rows, self.n_joints)), (sensed, (rows, 6))):
            if a.shape != shape or a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ParameterError(f"the loop's records: expected C-ordered float64 {shape}")
        self._act64 = np.ascontiguousarray(self._act, dtype=np.int64)
        pp = np.zeros(k.P_SIZE, dtype=np.int64)
        pp[k.P_LIMITS], pp[k.P_U] = self._limits.ctypes.data, self._U.ctypes.data
        pp[k.P_CTRL], pp[k.P_NU] = self._ctrl.ctypes.data, self._ctrl.size
        pp[k.P_ACT] = self._act64.ctypes.data
        pp[k.P_MODEL], pp[k.P_DATA] = self._addresses
        pp[k.P_NSUB] = self._n_sub
        pp[k.P_QPOS], pp[k.P_NQ] = self._qpos.ctypes.data, self._qpos.size
        pp[k.P_QVEL], pp[k.P_NV] = self._qvel.ctypes.data, self._qvel.size
        pp[k.P_SENSORDATA], pp[k.P_NSENSORDATA] = self._sensordata.ctypes.data, self._sensordata.size
        pp[k.P_SITE_XPOS], pp[k.P_SITE_XMAT] = self._site_xpos.ctypes.data, self._site_xmat.ctypes.data
        pp[k.P_NSITE] = self._site_xpos.shape[0]
        pp[k.P_IDX], pp[k.P_NIDX] = self._idx.ctypes.data, self._idx.size
        pp[k.P_TABLE], pp[k.P_ROWS], pp[k.P_WIDTH] = self._table.ctypes.data, rows, width
        pp[k.P_ALLOWED] = int(bool(self.provides_true_state))
        pp[k.P_TIP], pp[k.P_PLATE], pp[k.P_NARENA] = self._tip, self._plate, self._model.narena
        pp[k.P_LAYOUT] = self._data_layout.ctypes.data
        pp[k.P_ESTIMATE], pp[k.P_SENSED] = estimate.ctypes.data, sensed.ctypes.data
        pp[k.P_VO], pp[k.P_FLOATS] = velocity_offset, self._plant_floats.ctypes.data
        for a in (self._limits, self._U, self._ctrl, self._qpos, self._qvel, self._sensordata,
                  self._site_xpos, self._site_xmat, self._table, self._plant_floats):
            if not (a.dtype == np.float64 and a.flags.c_contiguous):
                raise ParameterError("MujocoArm: expected C-ordered float64 arrays")
        if self._idx.dtype != np.int64:
            raise ParameterError("MujocoArm: expected int64 indices")
        return pp

    def _run_compiled(self, step, p, state, m, plant: np.ndarray, k_end: int) -> int:
        """The cycles from the current one to ``k_end - 1`` in one call of the law's compiled
        step ``step`` (:class:`~._task_compiled.CompiledStep`) with the arrays ``plant``
        (:meth:`_plant_pointers`), each exactly as ``read`` + the law's step + ``write``;
        returns the cycle reached, where the caller goes on in Python (a sample that needs the
        law's Python step, MuJoCo's arena getting full) or ``k_end``."""
        kernels = step._k
        status, reached = step.run(p, state, m, plant, self._k, min(k_end, self._n_cycles))
        self._k = reached
        if status == kernels.RUN_DIVERGED:
            self._diverged()
        if status == kernels.RUN_ARENA:      # the bindings' calls from here on (see write)
            self._one_call = False
        return reached

    def _diverged(self):
        t = self._k * self._Ts
        raise DivergenceError(f"the arm diverged at t = {t:.6g} s (a joint speed exceeded "
                              f"{self.divergence_limit:g} rad/s or the state became non-finite)",
                              time=t)

    def stop(self) -> None:
        if self._data is not None:
            self._data.ctrl[:] = 0.0
        self.stopped = True

    # --- what happened -------------------------------------------------------------------
    def _rows(self, arr):
        self._started()
        return arr[: self._k + 1].copy()

    @property
    def cycles(self) -> int:
        """Cycles written so far."""
        return 0 if self._data is None else self._k

    @property
    def t(self) -> np.ndarray:
        self._started()
        return np.arange(self._k + 1) * self._Ts

    @property
    def q(self) -> np.ndarray:
        return self._rows(self._Q)

    @property
    def link_q(self) -> np.ndarray:
        return self._rows(self._LQ)

    @property
    def true_velocity(self) -> np.ndarray:
        """The velocity of the measured angles (motor side of flexible joints) (rad/s)."""
        return self._rows(self._W1)

    @property
    def link_velocity(self) -> np.ndarray:
        return self._rows(self._W2)

    @property
    def tool_position(self) -> np.ndarray:
        return self._rows(self._X)

    @property
    def normal_force(self) -> np.ndarray:
        return self._rows(self._FN)

    @property
    def contact_wrench(self) -> np.ndarray:
        return self._rows(self._CW)

    @property
    def sensor_wrench(self) -> np.ndarray:
        return self._rows(self._SW)

    @property
    def sensor_rotation(self) -> np.ndarray:
        return self._rows(self._SR)

    @property
    def board_displacement(self) -> np.ndarray:
        return self._rows(self._B)

    @property
    def torque(self) -> np.ndarray:
        self._started()
        return self._U[: self._k].copy()
