"""A task law packed once for its compiled step (:mod:`._task_kernels`).

:func:`compiled_step` returns a :class:`CompiledStep` for the laws, options and
trajectories the kernels cover (the four torque laws of a position task:
:class:`CartesianImpedance`, :class:`DirectForce`, :class:`HybridForcePosition`,
:class:`ParallelForcePosition`; every velocity source; a
:class:`~forcekit.control.WrenchProcessing`; the trajectories :class:`Hold`,
:class:`Circle`, :class:`Approach` and a :class:`Sequence` of them compiled, any
other evaluated in Python), else None: the law then steps in Python (its
reference).  A sample is one compiled call (:func:`._task_kernels.run`), the model
copy's MuJoCo functions called from it by name (three calls where the library is not
at hand: the bindings between the two kernels).
"""

from __future__ import annotations

import math

import numpy as np

from ..control import GRAVITY, WrenchProcessing

__all__ = ["CompiledStep", "compiled_step"]


def _skew(a) -> np.ndarray:
    x, y, z = (float(c) for c in a)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _part(k, part) -> np.ndarray | None:
    from ._trajectory import Approach, Circle, Hold

    out = np.zeros(k.PART_SIZE)
    if type(part) is Hold:
        out[0] = k.PART_HOLD
        out[1:4] = part.point_m
    elif type(part) is Circle:
        out[0] = k.PART_CIRCLE
        out[1:4], out[4:7], out[7:10] = part.centre_m, part.axis_u, part.axis_v
        out[10:14] = (part.radius_m, part.rate, part.ramp_s, part.start_s)
    elif type(part) is Approach:
        out[0] = k.PART_APPROACH
        out[1:4], out[4:7] = part.start_m, part.end_m
        out[7:9] = (part.duration_s, part.start_s)
    else:
        return None
    return out


def _trajectory(k, trajectory) -> tuple[int, list[float], list[np.ndarray]]:
    """(kind, switch times, parts) of the law's trajectory."""
    from ._trajectory import Sequence

    if trajectory is None:
        return k.TRAJ_HOLD_STATE, [], []
    parts, switches = ((trajectory.parts, list(trajectory.switch_s)) if type(trajectory) is Sequence
                       else ((trajectory,), []))
    packed = [_part(k, p) for p in parts]
    if any(p is None for p in packed):
        return k.TRAJ_GIVEN, [], []
    return k.TRAJ_COMPILED, switches, packed


class CompiledStep:
    """One law's packed configuration and scratch arrays; :meth:`step` is its sample."""

    def __init__(self, law, kernels, icfg: np.ndarray, fcfg: np.ndarray) -> None:
        self._k = kernels
        self._law = law
        self._kin = law._model.kin
        self._icfg, self._fcfg = icfg, fcfg
        self._n = law.n_joints
        self._w = np.zeros(self._n)
        self._ref = np.zeros(9)
        self._before = np.zeros(0)
        self._given = int(icfg[kernels.I_TRAJ]) == kernels.TRAJ_GIVEN
        # the gravity torques alone enter only with one of the two compensations
        self._gravity = bool(law.gravity_compensation != law.coriolis_compensation)
        # one call a sample (the model copy's MuJoCo calls from compiled code) where MuJoCo's
        # library is at hand (a trajectory with no compiled form evaluated before); else three
        from ._mujoco_c import AVAILABLE

        kin = self._kin
        self._one_call = AVAILABLE and kin.fullM_takes_data
        # the kernels see the same array types whatever the caller passes (one compiled
        # specialisation): the tunables and the measurement copied into these
        self._p = np.zeros(0)
        self._m = np.zeros(0)
        self._tau = np.zeros(self._n)
        self._progress = np.zeros(1, dtype=np.int64)
        self._no_plant = np.zeros(0, dtype=np.int64)
        self._lp = None

    def _law_pointers(self, state_size: int) -> np.ndarray:
        """The addresses (and sizes) of the law's arrays for :func:`_task_kernels.run`."""
        if self._lp is None or self._before.size != state_size:
            k, kin = self._k, self._kin
            self._before = np.empty(state_size)
            lp = np.zeros(16, dtype=np.int64)
            lp[k.L_BEFORE], lp[k.L_W] = self._before.ctypes.data, self._w.ctypes.data
            lp[k.L_MODEL], lp[k.L_DATA] = kin.model._address, kin.data._address
            lp[k.L_QPOS], lp[k.L_NQ] = kin._qpos.ctypes.data, kin._qpos.size
            lp[k.L_QVEL] = kin._qvel.ctypes.data
            lp[k.L_SITE_XPOS], lp[k.L_SITE_XMAT] = kin.site_xpos.ctypes.data, kin.site_xmat.ctypes.data
            lp[k.L_NSITE] = kin.site_xpos.shape[0]
            lp[k.L_RAW], lp[k.L_NRAW] = kin.raw.ctypes.data, kin.raw.size
            lp[k.L_KIN], lp[k.L_NKIN] = kin.results.ctypes.data, kin.results.size
            lp[k.L_REF], lp[k.L_GRAVITY] = self._ref.ctypes.data, int(self._gravity)
            for a in (kin._qpos, kin._qvel, kin.site_xpos, kin.site_xmat, kin.raw, kin.results):
                if not (a.dtype == np.float64 and a.flags.c_contiguous):
                    raise TypeError("the model copy's arrays: expected C-ordered float64")
            self._lp = lp
        return self._lp

    def _tunables(self, p) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64).reshape(-1)
        if self._p.shape != p.shape:
            self._p = np.empty(p.shape)
        self._p[:] = p
        return self._p

    def run(self, p, state, m, plant: np.ndarray, k0: int, k1: int) -> tuple[int, int]:
        """Cycles ``k0`` to ``k1 - 1`` of a run on the backend whose arrays ``plant`` points
        at (:func:`_task_kernels.run`): (status, the cycle reached)."""
        k = self._k
        lp = self._law_pointers(state.size)
        try:
            status = k.run(self._icfg, self._fcfg, self._tunables(p), state, m, self._tau, lp, plant,
                           k0, k1, self._progress)
        except np.linalg.LinAlgError:         # a singular matrix: the reference's fallbacks
            state[:] = self._before
            return k.RUN_PYTHON, int(self._progress[0])
        return status, int(self._progress[0])

    def _given_reference(self, t: float) -> None:
        """The reference of a trajectory with no compiled form, evaluated in Python."""
        from ._trajectory import acceleration_of

        ref, traj = self._ref, self._law.trajectory
        ref[0:3] = np.asarray(traj.position(t), dtype=float)
        ref[3:6] = np.asarray(traj.velocity(t), dtype=float)
        ref[6:9] = acceleration_of(traj, t)

    def step(self, p, state, m):
        """The joint torques of one sample (``state`` updated in place), or None when the
        arrays are not the float64 vectors the kernels take (the caller steps in Python)."""
        if not (isinstance(state, np.ndarray) and state.dtype == np.float64 and state.ndim == 1
                and state.flags.c_contiguous and state.flags.writeable):
            return None
        if self._m.shape != np.shape(m):
            self._m = np.empty(np.shape(m))
        self._m[:] = m
        m = self._m
        k, icfg, fcfg, w, kin = self._k, self._icfg, self._fcfg, self._w, self._kin
        if self._one_call:
            lp = self._law_pointers(state.size)
            if self._given:
                self._given_reference(float(m[0]))
            try:
                status = k.run(icfg, fcfg, self._tunables(p), state, m, self._tau, lp,
                               self._no_plant, 0, 0, self._progress)
            except np.linalg.LinAlgError:     # a singular matrix: the reference's fallbacks
                state[:] = self._before
                return None
            return self._tau.copy() if status == k.RUN_DONE else None
        p = self._tunables(p)
        if self._before.shape != state.shape:
            self._before = np.empty_like(state)
            self._lp = None
        before = self._before
        before[:] = state                     # to step again in Python from the same state
        if not k.velocity_step(icfg, fcfg, state, m, w):
            return np.zeros(self._n)
        kin.evaluate_raw(m[1:1 + self._n], w, self._gravity)
        ref = self._ref
        if self._given:
            self._given_reference(float(m[0]))
        try:
            tau = k.torque_step(icfg, fcfg, p, state, m, w, kin.site_xpos, kin.site_xmat, kin.raw,
                                kin.results, ref)
        except np.linalg.LinAlgError:         # a singular matrix: the reference's fallbacks
            tau = None
        if tau is None or tau.size == 0:      # a branch the kernels leave to Python
            state[:] = before
            return None
        return tau


def compiled_step(law) -> CompiledStep | None:
    """The compiled step of ``law``, or None where the kernels do not cover it."""
    from ._force_laws import DirectForce, HybridForcePosition, ParallelForcePosition
    from ._impedance import CartesianImpedance

    kinds = {CartesianImpedance: 0, DirectForce: 1, HybridForcePosition: 2, ParallelForcePosition: 3}
    if type(law) not in kinds or law.task != "position" or law.command_mode != "torque":
        return None
    model = law._model
    wrench = model.wrench
    if type(wrench) is not WrenchProcessing:
        return None
    from . import _task_kernels as k

    n = law.n_joints
    kin = model.kin
    traj_kind, switches, parts = _trajectory(k, law.trajectory)
    impedance = kinds[type(law)] == k.LAW_IMPEDANCE
    if impedance:
        K1, K2 = law.stiffness, law.damping
        plane, direction = np.zeros((3, 3)), np.zeros(3)
        Kc = law.force_gain
    else:
        K1, K2 = ((law.K_N_per_m, law.D_Ns_per_m) if type(law) is DirectForce
                  else (law.Kp_N_per_m, law.Kd_Ns_per_m))
        plane, direction = law.plane_selection, law.push_direction
        Kc = np.zeros(3)
    gains = law.observer._gains if law.velocity == "observer" else np.zeros((n, 2))
    G = wrench.tool_mass_kg * np.vstack((np.eye(3), _skew(wrench.tool_cog_m)))
    arrays = [gains, K1, K2, plane, direction, model.task_mass, model.torque_limits, model.damping,
              model.posture, G, _skew(wrench.tool_offset_m), np.asarray(GRAVITY, dtype=float), Kc,
              np.asarray(switches, dtype=float)] + parts
    scalars = np.zeros(k.F_ARRAYS + k.N_ARRAYS)
    Ti = float(law.Ti_s)
    k_null = float(law.nullspace_stiffness_Nm_per_rad)
    d_null = (2.0 * math.sqrt(k_null) if law.nullspace_damping_Nms_per_rad is None
              else float(law.nullspace_damping_Nms_per_rad))
    scalars[k.F_TS], scalars[k.F_TF], scalars[k.F_DLS] = law.Ts, law.derivative_time_constant_s, law.dls_damping
    scalars[k.F_KNULL], scalars[k.F_DNULL] = k_null, d_null
    scalars[k.F_FORCE_GAIN] = 0.0 if impedance else float(law.force_gain)
    scalars[k.F_TI], scalars[k.F_INT_LIMIT] = Ti, float(law.integral_limit_N)
    scalars[k.F_TI_FINITE] = 1.0 if math.isfinite(Ti) else 0.0
    if not impedance:
        scalars[k.F_CONTACT], scalars[k.F_KD_NORMAL] = law.contact_threshold_N, law.Kd_normal_Ns_per_m
    if type(law) is DirectForce:
        d = law.push_direction
        scalars[k.F_KN_UNSCALED] = float(d @ law.K_N_per_m @ d)
    scalars[k.F_SMOOTHING] = wrench.smoothing
    scalars[k.F_EXPONENTS:k.F_EXPONENTS + 4] = (2.0, 3.0, 4.0, 5.0)
    chunks, start = [scalars], scalars.size
    for i, a in enumerate(arrays[:k.N_ARRAYS - 1]):
        scalars[k.F_ARRAYS + i] = start
        flat = np.ascontiguousarray(a, dtype=float).reshape(-1)
        chunks.append(flat)
        start += flat.size
    scalars[k.F_ARRAYS + k.A_PARTS] = start
    chunks += [np.asarray(p, dtype=float) for p in parts]
    fcfg = np.concatenate(chunks)
    flags = ((k.FLAG_GRAVITY if law.gravity_compensation else 0)
             | (k.FLAG_CORIOLIS if law.coriolis_compensation else 0)
             | (k.FLAG_DAMPING if law.damping_compensation else 0)
             | (k.FLAG_FEEDFORWARD if law.acceleration_feedforward else 0)
             | (k.FLAG_DECOUPLING if law.inertia_decoupling else 0))
    velocity = {"observer": k.VEL_OBSERVER, "derivative": k.VEL_DERIVATIVE, "true": k.VEL_TRUE}
    icfg = np.zeros(k.I_DOFS + 2 * n, dtype=np.int64)
    icfg[k.I_LAW], icfg[k.I_VELOCITY], icfg[k.I_N] = kinds[type(law)], velocity[str(law.velocity)], n
    icfg[k.I_FLAGS], icfg[k.I_TRAJ], icfg[k.I_NPARTS] = flags, traj_kind, len(parts)
    icfg[k.I_WRENCH_OFFSET], icfg[k.I_LAW_OFFSET] = law._wrench_offset, law._law_offset
    icfg[k.I_TARE], icfg[k.I_LOWPASS] = int(wrench.tare), int(wrench.lowpass_hz is not None)
    icfg[k.I_NULLSPACE] = int(k_null > 0)
    icfg[k.I_SITE], icfg[k.I_SENSOR], icfg[k.I_NV] = kin._site, kin._sensor, kin.model.nv
    icfg[k.I_DOFS:k.I_DOFS + n] = kin._dadr
    icfg[k.I_DOFS + n:] = kin._qadr
    return CompiledStep(law, k, icfg, fcfg)
