"""The controller's own model of the arm: kinematics and rigid-body dynamics from MuJoCo.

:class:`ArmKinematics` holds a private ``MjData`` on the arm's rigid copy
(:meth:`~forcekit.multibody.Arm.rigid`): one :meth:`~ArmKinematics.update` at the
measured joint angles (and a velocity estimate) computes the tool site's pose and
Jacobian, the joint-space mass matrix (``mj_fullM``), and the bias and gravity
torques (``mj_rne`` at zero acceleration), read as arrays valid until the next
update.  Not thread safe: one per law.

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012; R. Featherstone, *Rigid Body Dynamics Algorithms*, Springer
2008 (the recursive Newton-Euler and composite-rigid-body algorithms it runs).
"""

from __future__ import annotations

import numpy as np

from .._core.errors import ParameterError

__all__ = ["ArmKinematics", "full_mass_matrix"]


def full_mass_matrix(model, data, out: np.ndarray) -> np.ndarray:
    """The dense joint-space inertia (nv, nv) from ``data`` after ``mj_crb``, into ``out``.

    ``mj_fullM`` takes ``(m, d, dst)`` since MuJoCo 3.3 and ``(m, dst, qM)`` before.
    """
    import mujoco

    try:
        mujoco.mj_fullM(model, data, out)
    except TypeError:
        mujoco.mj_fullM(model, out, data.qM)
    return out


def _as_slice(index: np.ndarray):
    """``index`` as a slice where it is a contiguous increasing range, else itself."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def _full_mass_matrix_call(model, data, out: np.ndarray):
    """(a no-argument call that fills ``out`` as :func:`full_mass_matrix` does, its MuJoCo
    signature resolved once; whether that signature is ``(m, d, dst)``, MuJoCo >= 3.3)."""
    import mujoco

    try:
        mujoco.mj_fullM(model, data, out)
        return (lambda: mujoco.mj_fullM(model, data, out)), True
    except TypeError:
        return (lambda: mujoco.mj_fullM(model, out, data.qM)), False


class ArmKinematics:
    """Pose, Jacobian, mass matrix and bias torques of an arm's rigid model.

    Parameters
    ----------
    arm : Arm
        Its rigid copy is used (``arm.rigid()``): rigid joints, no board.

    Attributes
    ----------
    n : int
        Number of actuated joints.
    joints : tuple of str
    position : ndarray (3,)
        The tool site (base frame, m).
    rotation : ndarray (3, 3)
        The tool site's orientation, base <- tool.
    jacobian : ndarray (6, n)
        ``[linear; angular]`` at the tool site (base frame), over the actuated joints.
    mass_matrix : ndarray (n, n)
        Joint-space inertia (with the joints' armature).
    bias : ndarray (n,)
        Gravity + Coriolis + centrifugal torques at ``(q, w)`` (N m): ``M(q) qdd + bias = tau``.
    gravity : ndarray (n,)
        Gravity torques at ``q`` (N m): ``tau = gravity`` holds the arm still.
    sensor_position : ndarray (3,), sensor_rotation : ndarray (3, 3)
        The F/T sensor site (base <- sensor).

    Notes
    -----
    Joints of the description that are not actuated stay at their ``qpos0``.

    References
    ----------
    Todorov, Erez, Tassa 2012 (MuJoCo's ``mj_jacSite``, ``mj_fullM``, ``mj_rne``);
    Featherstone 2008.
    """

    def __init__(self, arm) -> None:
        import mujoco

        rigid = arm.rigid()
        if rigid.motor_joints is not None:
            raise ParameterError(f"arm {arm.name!r}: its rigid copy still has motor joints")
        self._mj = mujoco
        self.arm = rigid
        self.model = m = rigid.model
        self.data = mujoco.MjData(m)
        self.joints = rigid.joints
        self.n = n = len(self.joints)
        ids = [rigid.joint_id(j) for j in self.joints]
        self._qadr = np.array([m.jnt_qposadr[i] for i in ids])
        self._dadr = np.array([m.jnt_dofadr[i] for i in ids])
        self._site = rigid.site_id(rigid.tool_site)
        self._sensor = rigid.site_id(rigid.sensor_site)
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._M = np.zeros((m.nv, m.nv))
        self._rne = np.zeros(m.nv)
        self._J = np.zeros((6, n))
        # the results, one writable buffer (the compiled task step fills it) seen through
        # read-only views; and the MuJoCo outputs the compiled step gathers them from
        sizes = {"position": (3,), "rotation": (3, 3), "jacobian": (6, n), "mass_matrix": (n, n),
                 "bias": (n,), "gravity": (n,), "sensor_position": (3,), "sensor_rotation": (3, 3)}
        self.results = np.zeros(sum(int(np.prod(shape)) for shape in sizes.values()))
        self._slots, start = {}, 0
        for name, shape in sizes.items():
            size = int(np.prod(shape))
            view = self.results[start:start + size].reshape(shape)
            view.flags.writeable = False
            setattr(self, name, view)
            self._slots[name] = (start, start + size)
            start += size
        self._J = np.zeros((6, n))
        self._set("rotation", np.eye(3))
        self._set("sensor_rotation", np.eye(3))
        nv = m.nv
        self.raw = np.zeros(6 * nv + nv * nv + 2 * nv)     # jacp, jacr, M, rne(q, 0), rne(q, w)
        self._jacp = self.raw[:3 * nv].reshape(3, nv)
        self._jacr = self.raw[3 * nv:6 * nv].reshape(3, nv)
        self._M = self.raw[6 * nv:6 * nv + nv * nv].reshape(nv, nv)
        self._rne_gravity = self.raw[6 * nv + nv * nv:7 * nv + nv * nv]
        self._rne = self.raw[7 * nv + nv * nv:]
        self._ix = np.ix_(self._dadr, self._dadr)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self.site_xpos, self.site_xmat = self.data.site_xpos, self.data.site_xmat
        self.indices = np.concatenate([[self._site, self._sensor], self._dadr]).astype(np.int64)
        # the joints' slots as slices where they are contiguous (a slice assignment costs a
        # third of a fancy-indexed one)
        self._qslot = _as_slice(self._qadr)
        self._dslot = _as_slice(self._dadr)
        self._fullM, self.fullM_takes_data = _full_mass_matrix_call(m, self.data, self._M)

    def _set(self, name, value) -> None:
        start, stop = self._slots[name]
        self.results[start:stop] = np.reshape(value, -1)

    def evaluate_raw(self, q: np.ndarray, w: np.ndarray, gravity: bool = True) -> None:
        """MuJoCo's part of :meth:`update` at angles ``q`` and velocities ``w`` (both (n,),
        float, checked by the caller): the model copy's data and :attr:`raw` (the Jacobians,
        the mass matrix and the two bias vectors) filled, :attr:`results` left to the caller.
        ``gravity=False`` skips the gravity torques (``rne`` at zero velocity): the bias at
        ``w`` is the same, the gravity slot of :attr:`raw` keeps its last value."""
        mj, m, d = self._mj, self.model, self.data
        qvel = self._qvel
        self._qpos[self._qslot] = q
        qvel[:] = 0.0
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_crb(m, d)
        self._fullM()
        mj.mj_jacSite(m, d, self._jacp, self._jacr, self._site)
        if gravity:
            mj.mj_comVel(m, d)
            mj.mj_rne(m, d, 0, self._rne_gravity)
        qvel[self._dslot] = w
        mj.mj_comVel(m, d)
        mj.mj_rne(m, d, 0, self._rne)

    def update(self, q, w=None) -> ArmKinematics:
        """Evaluate everything at joint angles ``q`` (n,) (rad) and velocities ``w`` (rad/s;
        default zero).  Returns self."""
        mj, m, d = self._mj, self.model, self.data
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ParameterError(f"q of shape {q.shape}: expected ({self.n},) joint angles (rad)")
        d.qpos[self._qadr] = q
        d.qvel[:] = 0.0
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_crb(m, d)
        full_mass_matrix(m, d, self._M)
        mj.mj_jacSite(m, d, self._jacp, self._jacr, self._site)
        # gravity: rne at zero velocity and acceleration
        mj.mj_comVel(m, d)
        mj.mj_rne(m, d, 0, self._rne)
        self._set("gravity", self._rne[self._dadr])
        if w is not None:
            w = np.asarray(w, dtype=float)
            if w.shape != (self.n,):
                raise ParameterError(f"w of shape {w.shape}: expected ({self.n},) joint velocities (rad/s)")
            d.qvel[self._dadr] = w
            mj.mj_comVel(m, d)
            mj.mj_rne(m, d, 0, self._rne)
        self._set("bias", self._rne[self._dadr])
        self._set("position", d.site_xpos[self._site])
        self._set("rotation", d.site_xmat[self._site].reshape(3, 3))
        self._set("sensor_position", d.site_xpos[self._sensor])
        self._set("sensor_rotation", d.site_xmat[self._sensor].reshape(3, 3))
        self._J[:3] = self._jacp[:, self._dadr]
        self._J[3:] = self._jacr[:, self._dadr]
        self._set("jacobian", self._J)
        self._set("mass_matrix", self._M[self._ix])
        return self

    def solve_position(self, target, q_start, *, tolerance_m: float = 1e-9,
                       iterations: int = 200, damping: float = 0.01) -> np.ndarray:
        """Joint angles (n,) that put the tool site at ``target`` (3,) (m), by damped
        least-squares steps from ``q_start`` (Wampler 1986); ParameterError when it
        does not get within 0.1 mm (out of reach)."""
        from ._dls import damped_pinv

        target = np.asarray(target, dtype=float)
        q = np.array(q_start, dtype=float)
        err = np.inf
        for _ in range(iterations):
            self.update(q)
            e = target - self.position
            err = float(np.linalg.norm(e))
            if err < tolerance_m:
                return q
            step = damped_pinv(self.jacobian[:3], damping=damping) @ e
            q = q + step * min(1.0, 0.2 / max(float(np.max(np.abs(step))), 1e-12))
        if err < 1e-4:
            return q
        raise ParameterError(f"target = {target.tolist()!r}: the tool site gets no closer than "
                             f"{err:.4g} m; expected a point within the arm's reach")
