"""The task laws' per-sample arithmetic, compiled (Numba), on preallocated arrays.

:class:`~forcekit.multibody.TaskLaw` keeps its Python step as the reference;
:mod:`._task_compiled` packs a law once into the arrays these functions read and
runs a sample as: :func:`velocity_step` (the observer, the filtered derivative or
the true velocities), MuJoCo's calls on the law's model copy
(:meth:`ArmKinematics.evaluate_raw`), then :func:`torque_step` (the gathers of the
kinematics, the wrench processing, the trajectory, the law's command, the task
inertia with its damped inverse, the torque, clipping and the observer's drive).
:func:`run` does a whole sample in one call (the model copy's MuJoCo functions
called by name, :mod:`._mujoco_c`), and with a :class:`MujocoArm` whole cycles:
the measurement, the sample, the backend's period (physics, forward pass, records,
the pen-board contact), cycle after cycle, the arrays found by address.

Every expression mirrors the Python reference operation for operation, and the
matrix products, solves and inverses go through the same BLAS/LAPACK routines as
NumPy's (``np.dot`` on contiguous operands, ``solve`` for ``inv``), so the
torques are the reference's to the last bit where the reference's branches are
taken (``tests/multibody/test_task_compiled.py`` checks it law by law).  Powers
take their exponents at run time (:func:`_pow`): with a constant exponent the
compiler turns ``pow`` into multiplications, which round otherwise than Python's
``x ** 2``.  Inverses and solves return C-ordered arrays, as NumPy's do, so the
products that follow call BLAS with the same operands.  The small helpers are
inlined where they are called (``inline="always"``: compiled on their own, Numba
would compile one copy per literal argument); the larger functions stay
separate (inlined into :func:`run`, LLVM takes longer over the one large
function than over the parts).

Layout of the packed law (``icfg`` int64, ``fcfg`` float64): see the ``I_*``
and ``F_*`` offsets below and :func:`forcekit.multibody._task_compiled.pack`.

References
----------
O. Khatib 1987 (task inertia); Y. Nakamura, H. Hanafusa 1986 (the damping
near singularities); G. F. Franklin, J. D. Powell, M. Workman 1998, sec. 8.2.2
(the current estimator).
"""

from __future__ import annotations

import math

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

# MuJoCo's C functions (loaded by ._mujoco_c), declared here so that this file's cache holds them
_P, _I, _V = types.uintp, types.intc, types.void
mj_kinematics = types.ExternalFunction("mj_kinematics", _V(_P, _P))
mj_comPos = types.ExternalFunction("mj_comPos", _V(_P, _P))
mj_crb = types.ExternalFunction("mj_crb", _V(_P, _P))
mj_fullM = types.ExternalFunction("mj_fullM", _V(_P, _P, _P))          # (m, d, dst): MuJoCo >= 3.3
mj_jacSite = types.ExternalFunction("mj_jacSite", _V(_P, _P, _P, _P, _I))
mj_comVel = types.ExternalFunction("mj_comVel", _V(_P, _P))
mj_rne = types.ExternalFunction("mj_rne", _V(_P, _P, _I, _P))
mj_step = types.ExternalFunction("mj_step", _V(_P, _P))
mj_step2 = types.ExternalFunction("mj_step2", _V(_P, _P))
mj_forward = types.ExternalFunction("mj_forward", _V(_P, _P))
mj_contactForce = types.ExternalFunction("mj_contactForce", _V(_P, _P, _I, _P))

# --- icfg slots -------------------------------------------------------------------------
I_LAW, I_VELOCITY, I_N, I_FLAGS, I_TRAJ, I_NPARTS, I_WRENCH_OFFSET, I_LAW_OFFSET = range(8)
I_TARE, I_LOWPASS, I_NULLSPACE = 8, 9, 10
I_SITE, I_SENSOR, I_NV, I_DOFS = 11, 12, 13, 14    # site ids, nv, the n dof then n qpos addresses
LAW_IMPEDANCE, LAW_DIRECT, LAW_HYBRID, LAW_PARALLEL = 0, 1, 2, 3
VEL_OBSERVER, VEL_DERIVATIVE, VEL_TRUE = 0, 1, 2
FLAG_GRAVITY, FLAG_CORIOLIS, FLAG_DAMPING, FLAG_FEEDFORWARD, FLAG_DECOUPLING = 1, 2, 4, 8, 16
TRAJ_HOLD_STATE, TRAJ_COMPILED, TRAJ_GIVEN = 0, 1, 2
PART_HOLD, PART_CIRCLE, PART_APPROACH = 0.0, 1.0, 2.0
PART_SIZE = 16                                   # floats per trajectory part

# --- fcfg: named scalars first, then arrays at offsets held in the scalars' tail -------------
(F_TS, F_TF, F_DLS, F_KNULL, F_DNULL, F_FORCE_GAIN, F_TI, F_INT_LIMIT, F_CONTACT, F_KD_NORMAL,
 F_SMOOTHING, F_KN_UNSCALED, F_TI_FINITE) = range(13)
F_EXPONENTS = 13           # 2.0, 3.0, 4.0, 5.0: powers with run-time exponents (see _pow)
F_ARRAYS = 20
# array offsets (set by pack, stored in fcfg[F_ARRAYS + i] as floats)
A_GAINS, A_K1, A_K2, A_PLANE, A_DIR, A_TASK_MASS, A_LIMITS, A_DAMPING, A_POSTURE, A_G, A_S, \
    A_GRAV, A_KC, A_SWITCH, A_PARTS = range(15)
N_ARRAYS = 15


@njit(cache=True, inline="always")
def _arr(fcfg, which, size):
    # a view of a packed array (read only by the kernels)
    start = int(fcfg[F_ARRAYS + which])
    return fcfg[start:start + size]


@njit(cache=True, inline="always")
def _mat(fcfg, which, rows, cols):
    start = int(fcfg[F_ARRAYS + which])
    return fcfg[start:start + rows * cols].reshape((rows, cols))


@njit(cache=True, inline="always")
def _pow(fcfg, x, k):
    # x ** k as Python computes it (libm's pow): with a constant exponent LLVM rewrites pow
    # into multiplications, which round differently
    return x ** fcfg[F_EXPONENTS + k - 2]


@njit(cache=True, inline="always")
def _sum_finite(x) -> bool:
    s = 0.0
    for v in x:
        s += v
    return math.isfinite(s)


@njit(cache=True)
def velocity_step(icfg, fcfg, state, m, w_out) -> bool:
    """The velocity source's update (state in place), ``w`` into ``w_out``; False when the
    angles or the velocities are not finite (the law then returns zero torque)."""
    n = icfg[I_N]
    o = 7
    Ts = fcfg[F_TS]
    q = m[1:1 + n].copy()
    kind = icfg[I_VELOCITY]
    if kind == VEL_OBSERVER:
        K = _mat(fcfg, A_GAINS, n, 2)
        qh, wh, a = state[o:o + n], state[o + n:o + 2 * n], state[o + 2 * n:o + 3 * n]
        q_bar = qh + Ts * wh + 0.5 * Ts * Ts * a
        w_bar = wh + Ts * a
        err = q - q_bar
        state[o:o + n] = q_bar + K[:, 0] * err
        state[o + n:o + 2 * n] = w_bar + K[:, 1] * err
        w = state[o + n:o + 2 * n].copy()
    elif kind == VEL_DERIVATIVE:
        a = math.exp(-Ts / fcfg[F_TF])
        w = a * state[o + n:o + 2 * n] + (1.0 - a) / Ts * (q - state[o:o + n])
        state[o:o + n] = q
        state[o + n:o + 2 * n] = w
    else:
        base = 1 + 3 * n + 1
        w = np.empty(n)
        for j in range(n):
            w[j] = m[base + 4 * j]
        state[o:o + n] = q
        state[o + n:o + 2 * n] = w
    w_out[:] = w
    s = 0.0
    for j in range(n):
        s += q[j]
    t = 0.0
    for j in range(n):
        t += w[j]
    return math.isfinite(s + t)


@njit(cache=True, inline="always")
def _smoothstep_integral(fcfg, tau):
    return (_pow(fcfg, tau, 3) - 0.5 * _pow(fcfg, tau, 4), 3.0 * _pow(fcfg, tau, 2) - 2.0 * _pow(fcfg, tau, 3),
            6.0 * tau - 6.0 * _pow(fcfg, tau, 2))


@njit(cache=True)
def _part(fcfg, start, t, out):
    """One part (Hold, Circle, Approach) at ``t``: position, velocity, acceleration into out."""
    kind = fcfg[start]
    P = fcfg[start + 1:start + PART_SIZE]
    if kind == PART_HOLD:
        out[0:3] = P[0:3]
        out[3:9] = 0.0
    elif kind == PART_CIRCLE:
        centre, u, v = P[0:3], P[3:6], P[6:9]
        r, W, T, t0 = P[9], P[10], P[11], P[12]
        tl = t - t0
        if tl <= 0.0:
            phi, dphi, ddphi = 0.0, 0.0, 0.0
        elif tl < T:
            i, s, ds = _smoothstep_integral(fcfg, tl / T)
            phi, dphi, ddphi = W * T * i, W * s, W * ds / T
        else:
            phi, dphi, ddphi = W * (0.5 * T + (tl - T)), W, 0.0
        c, s_ = math.cos(phi), math.sin(phi)
        out[0:3] = centre + r * (c * u + s_ * v)
        out[3:6] = r * dphi * (-s_ * u + c * v)
        tangent, radial = -s_ * u + c * v, c * u + s_ * v
        out[6:9] = r * (ddphi * tangent - _pow(fcfg, dphi, 2) * radial)
    else:
        a, b = P[0:3], P[3:6]
        T, t0 = P[6], P[7]
        tau = min(max((t - t0) / T, 0.0), 1.0)
        if tau <= 0.0 or tau >= 1.0:
            s, ds, dds = tau, 0.0, 0.0
        else:
            p2, p3, p4 = _pow(fcfg, tau, 2), _pow(fcfg, tau, 3), _pow(fcfg, tau, 4)
            s = 10.0 * p3 - 15.0 * p4 + 6.0 * _pow(fcfg, tau, 5)
            ds = (30.0 * p2 - 60.0 * p3 + 30.0 * p4) / T
            dds = (60.0 * tau - 180.0 * p2 + 120.0 * p3) / _pow(fcfg, T, 2)
        out[0:3] = a + s * (b - a)
        out[3:6] = ds * (b - a)
        out[6:9] = dds * (b - a)


@njit(cache=True)
def _reference(icfg, fcfg, state, t, ref):
    kind = icfg[I_TRAJ]
    if kind == TRAJ_HOLD_STATE:
        ref[0:3] = state[0:3]
        ref[3:9] = 0.0
    elif kind == TRAJ_COMPILED:
        parts = icfg[I_NPARTS]
        sw_start = int(fcfg[F_ARRAYS + A_SWITCH])
        i = 0
        while i < parts - 1 and t >= fcfg[sw_start + i]:
            i += 1
        _part(fcfg, int(fcfg[F_ARRAYS + A_PARTS]) + PART_SIZE * i, t, ref)
    # TRAJ_GIVEN: the caller filled ref


@njit(cache=True, inline="always")
def _force_integral(fcfg, ls, error, scale, F_n, limit):
    # the Python laws' _integrate and _force_integral (DirectForce's limit in metres)
    if fcfg[F_TI_FINITE] == 0.0:
        return 0.0
    if F_n >= fcfg[F_CONTACT]:
        ls[0] += fcfg[F_TS] * error
    elif ls[0] < 0.0:
        ls[0] = 0.0
    term = scale * ls[0]
    if abs(term) > limit and scale > 0:
        term = math.copysign(limit, term)
        ls[0] = term / scale
    return term


@njit(cache=True)
def _inverse(A):
    # NumPy's inv is LAPACK's gesv against the identity (Numba's own inv is getri: other bits);
    # a singular A raises, and the caller steps in Python (the reference's pinv)
    return np.ascontiguousarray(np.linalg.solve(A, np.eye(A.shape[0])))


@njit(cache=True, inline="always")
def _clearly_regular(G, floor):
    a, b, c = G[0, 0], G[0, 1], G[0, 2]
    e, f, i = G[1, 1], G[1, 2], G[2, 2]
    det = a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c)
    trace = a + e + i
    return trace > 0.0 and det >= floor * trace * trace * (1.0 + 1e-9)


@njit(cache=True)
def task_inertia(fcfg, J, M, damping):
    """``(J M^-1 J^T)^-1`` where the 3x3 ``J J^T`` is provably regular (the exact branch of
    :func:`~forcekit.multibody.task_inertia`), else an empty array: near a singularity the
    caller steps in Python, whose damped inverse needs the eigenvalues."""
    X = np.ascontiguousarray(np.linalg.solve(M, np.ascontiguousarray(J.T)))
    A = np.dot(J, X)
    A = 0.5 * (A + A.T)
    threshold = 2.0 * damping
    G = np.dot(J, J.T)
    if G.shape[0] == 3 and _clearly_regular(G, _pow(fcfg, threshold, 2)):
        return _inverse(A)
    return np.empty((0, 0))


@njit(cache=True)
def _gather(icfg, site_xpos, site_xmat, raw, out, nv):
    # ArmKinematics.update's copies: position, rotation, J, M, bias, gravity, sensor pose
    n = icfg[I_N]
    site, sensor = icfg[I_SITE], icfg[I_SENSOR]
    out[0:3] = site_xpos[site]
    out[3:12] = site_xmat[site]
    J0, M0 = 12, 12 + 6 * n
    B0, G0 = M0 + n * n, M0 + n * n + n
    S0 = G0 + n
    for j in range(n):
        dj = icfg[I_DOFS + j]
        for r in range(3):
            out[J0 + r * n + j] = raw[r * nv + dj]
            out[J0 + (3 + r) * n + j] = raw[3 * nv + r * nv + dj]
        for k in range(n):
            out[M0 + j * n + k] = raw[6 * nv + dj * nv + icfg[I_DOFS + k]]
        out[G0 + j] = raw[6 * nv + nv * nv + dj]
        out[B0 + j] = raw[7 * nv + nv * nv + dj]
    out[S0:S0 + 3] = site_xpos[sensor]
    out[S0 + 3:S0 + 12] = site_xmat[sensor]


@njit(cache=True)
def _process_wrench(icfg, fcfg, ws, raw, R):
    # WrenchProcessing.process: gravity and offset removed, low-passed, moved to the tool site
    G, S, g = _mat(fcfg, A_G, 6, 3), _mat(fcfg, A_S, 3, 3), _arr(fcfg, A_GRAV, 3)
    w = raw + np.dot(G, np.dot(g, R))
    if ws[0] == 0.0:
        if icfg[I_TARE]:
            ws[1:7] = w
        ws[7:13] = w - ws[1:7]
        ws[0] = 1.0
    w -= ws[1:7]
    if icfg[I_LOWPASS]:
        filtered = ws[7:13]
        filtered += fcfg[F_SMOOTHING] * (w - filtered)
        w = filtered.copy()
    out = np.empty(6)
    f3 = np.ascontiguousarray(w[:3])
    out[:3] = np.dot(R, f3)
    out[3:] = np.dot(R, w[3:] - np.dot(S, f3))
    return out


@njit(cache=True)
def _task_command(icfg, fcfg, p, ls, f, x, vt3, ref):
    law = icfg[I_LAW]
    x_r, v_r = ref[0:3], ref[3:6]
    if law == LAW_IMPEDANCE:
        K, D = _mat(fcfg, A_K1, 3, 3), _mat(fcfg, A_K2, 3, 3)
        e = x_r - x
        de = v_r - vt3
        f_imp = p[0] * np.dot(K, e) + p[1] * np.dot(D, de)
        Kc = _arr(fcfg, A_KC, 3)
        if not np.any(Kc > 0):
            return f_imp
        y = f_imp - f[:3]
        f_cmd = f_imp + Kc * y
        if fcfg[F_TI_FINITE] != 0.0:
            Ti, bound = fcfg[F_TI], fcfg[F_INT_LIMIT]
            integral = ls[:3]
            integral += fcfg[F_TS] * y
            term = Kc / Ti * integral
            clipped = np.empty(3)
            for i in range(3):
                clipped[i] = min(max(term[i], -bound), bound)
            for i in range(3):
                if term[i] != clipped[i]:
                    integral[i] = clipped[i] * Ti / (Kc[i] if Kc[i] > 0 else 1.0)
            f_cmd = f_cmd + clipped
        return f_cmd
    d = _arr(fcfg, A_DIR, 3)
    F_ref = p[2]
    f3 = np.ascontiguousarray(f[:3])
    F_n = np.dot(d, f3)
    e_F = F_ref - F_n
    kf = fcfg[F_FORCE_GAIN]
    Ti = fcfg[F_TI]
    finite = fcfg[F_TI_FINITE] != 0.0
    if law == LAW_DIRECT:
        K = p[0] * _mat(fcfg, A_K1, 3, 3)
        D = p[1] * _mat(fcfg, A_K2, 3, 3)
        K_n = np.dot(np.dot(d, K), d)
        ff = F_ref / K_n if K_n > 0 else 0.0
        limit_m = fcfg[F_INT_LIMIT] / fcfg[F_KN_UNSCALED]
        integral = _force_integral(fcfg, ls, e_F, kf / Ti if finite else 0.0, F_n, limit_m)
        shift = ff + kf * e_F + integral
        x_r2 = x_r + shift * d
        return (np.dot(K, x_r2 - x) + np.dot(D, v_r - vt3)
                - p[1] * fcfg[F_KD_NORMAL] * np.dot(d, vt3) * d)
    Kp, Kd = _mat(fcfg, A_K1, 3, 3), _mat(fcfg, A_K2, 3, 3)
    integral_scale = 1.0 / Ti if finite else 0.0
    if law == LAW_HYBRID:
        P = _mat(fcfg, A_PLANE, 3, 3)
        position = np.dot(P, p[0] * np.dot(Kp, x_r - x) + p[1] * np.dot(Kd, v_r - vt3))
        integral = _force_integral(fcfg, ls, e_F, integral_scale, F_n, fcfg[F_INT_LIMIT])
        force = F_ref + kf * e_F + integral - p[1] * fcfg[F_KD_NORMAL] * np.dot(d, vt3)
        return position + force * d
    f_r = F_ref * d
    position = p[0] * np.dot(Kp, x_r - x) + p[1] * np.dot(Kd, v_r - vt3)
    integral = _force_integral(fcfg, ls, e_F, integral_scale, F_n, fcfg[F_INT_LIMIT])
    damping = p[1] * fcfg[F_KD_NORMAL] * np.dot(d, vt3)
    force = f_r + kf * (f_r - f3) + (integral - damping) * d
    return position + force


@njit(cache=True)
def torque_step(icfg, fcfg, p, state, m, w, site_xpos, site_xmat, raw, kin_out, ref):
    """The rest of the sample after the model copy's MuJoCo calls: the joint torques (new
    array); ``state``, ``kin_out`` (the ArmKinematics results) and ``ref`` updated.  An empty
    array (or LAPACK's error on a singular matrix) where the sample needs a branch the kernels
    leave to the Python step (the damped task inertia near a singularity)."""
    n = icfg[I_N]
    _gather(icfg, site_xpos, site_xmat, raw, kin_out, icfg[I_NV])
    x = kin_out[0:3]                      # views: nothing below writes kin_out or m
    J = kin_out[12:12 + 6 * n].reshape((6, n))
    M = kin_out[12 + 6 * n:12 + 6 * n + n * n].reshape((n, n))
    B0 = 12 + 6 * n + n * n
    bias, gravity = kin_out[B0:B0 + n], kin_out[B0 + n:B0 + 2 * n]
    S0 = B0 + 2 * n
    Rs = kin_out[S0 + 3:S0 + 12].reshape((3, 3))
    t = m[0]
    q = m[1:1 + n]
    raw_w = m[1 + 7 * n:7 + 7 * n]
    wo, lo = icfg[I_WRENCH_OFFSET], icfg[I_LAW_OFFSET]
    if _sum_finite(raw_w):
        f = _process_wrench(icfg, fcfg, state[wo:lo], raw_w, Rs)
    else:
        f = np.zeros(6)
    Jt = np.ascontiguousarray(J[:3])
    vt = np.dot(J, w)
    _reference(icfg, fcfg, state, t, ref)
    F = _task_command(icfg, fcfg, p, state[lo:], f, x, np.ascontiguousarray(vt[:3]), ref)
    flags = icfg[I_FLAGS]
    a_r = ref[6:9]
    feedforward = (flags & FLAG_FEEDFORWARD) != 0 and (a_r[0] != 0.0 or a_r[1] != 0.0
                                                      or a_r[2] != 0.0)
    decoupling = (flags & FLAG_DECOUPLING) != 0
    nullspace = icfg[I_NULLSPACE] != 0 and n > 3
    if decoupling or feedforward or nullspace:
        Lam = task_inertia(fcfg, Jt, M, fcfg[F_DLS])
        if Lam.size == 0:
            return np.empty(0)              # near a singularity: the Python step's damped inverse
        if decoupling:
            fm = f[:3]
            F = np.dot(Lam, (F - fm) / _arr(fcfg, A_TASK_MASS, 3)) + fm
        if feedforward:
            F = F + np.dot(Lam, a_r.copy())
    else:
        Lam = np.zeros((3, 3))
    tau = np.dot(Jt.T, F)
    grav, cor = (flags & FLAG_GRAVITY) != 0, (flags & FLAG_CORIOLIS) != 0
    if grav and cor:
        tau += bias
    elif grav:
        tau += gravity
    elif cor:
        tau += bias - gravity
    damping = _arr(fcfg, A_DAMPING, n)
    if (flags & FLAG_DAMPING) != 0:
        tau += damping * w
    if nullspace:
        k_null = fcfg[F_KNULL]
        tau0 = k_null * (_arr(fcfg, A_POSTURE, n) - q) - fcfg[F_DNULL] * w
        Jbar = np.dot(np.ascontiguousarray(np.linalg.solve(M, np.ascontiguousarray(Jt.T))), Lam)
        tau += tau0 - np.dot(Jt.T, np.dot(Jbar.T, tau0))
    if not _sum_finite(tau):
        for j in range(n):
            if not math.isfinite(tau[j]):
                tau[j] = 0.0
    limits = _arr(fcfg, A_LIMITS, n)
    for j in range(n):
        tau[j] = min(max(tau[j], -limits[j]), limits[j])
    if icfg[I_VELOCITY] == VEL_OBSERVER:
        rhs = tau - bias
        if _sum_finite(f):
            rhs = rhs - np.dot(J.T, f)
        rhs = rhs - damping * w
        M2 = M + np.diag(fcfg[F_TS] * damping)
        # the right-hand side as one column: the solve of task_inertia (one compiled solve; LAPACK's
        # gesv with one right-hand side either way); singular: raises, the caller steps in Python
        acc = np.ascontiguousarray(np.linalg.solve(M2, rhs.reshape((n, 1)))[:, 0])
        o = 7 + 2 * n
        if _sum_finite(acc):
            state[o:o + n] = acc
        else:
            for j in range(n):
                state[o + j] = acc[j] if math.isfinite(acc[j]) else 0.0
    return tau


# --- the backend's cycle (MujocoArm): the records, the measurement, the period ----------------
# (here rather than in a module of their own: Numba's cache tracks only the file a function is
# in, and the compiled run below calls these and the law's functions together)
# idx slots: n, tool site, sensor site, force sensor adr, torque sensor adr, board qpos adr (-1:
# none), then the measured (motor) qpos, link qpos, measured dof and link dof addresses (n each)
X_N, X_SITE, X_SENSOR, X_FADR, X_TADR, X_BOARD, X_JOINTS = range(7)


def row_width(n: int) -> int:
    return 4 * n + 3 + 6 + 9 + 1 + 6 + 1


@njit(cache=True)
def record_cycle(qpos, qvel, sensordata, site_xpos, site_xmat, idx, row, limit) -> bool:
    """Copy the state reached into ``row``; False (and nothing copied) when a joint speed is
    beyond ``limit`` or not finite (the backend raises DivergenceError)."""
    top = 0.0
    for v in qvel:
        a = abs(v)
        if not a <= limit:                # NaN fails the comparison
            return False
        top = max(top, a)
    n = idx[X_N]
    j0 = X_JOINTS
    for j in range(n):
        row[j] = qpos[idx[j0 + j]]
        row[n + j] = qpos[idx[j0 + n + j]]
        row[2 * n + j] = qvel[idx[j0 + 2 * n + j]]
        row[3 * n + j] = qvel[idx[j0 + 3 * n + j]]
    c = 4 * n
    site, sensor = idx[X_SITE], idx[X_SENSOR]
    for i in range(3):
        row[c + i] = site_xpos[site, i]
        row[c + 3 + i] = sensordata[idx[X_FADR] + i]
        row[c + 6 + i] = sensordata[idx[X_TADR] + i]
    for i in range(9):
        row[c + 9 + i] = site_xmat[sensor, i]
    row[c + 18] = 0.0                     # no contact: the caller adds the pen-board contact
    for i in range(6):
        row[c + 19 + i] = 0.0
    board = idx[X_BOARD]
    row[c + 25] = qpos[board] if board >= 0 else 0.0
    return True


@njit(cache=True)
def fill_measurement(row, n, allowed, m) -> None:
    """The builder's slots of ``SignalLayout(n, wrench=True, wrench_frame="sensor")`` from a
    record row: angles, no per-joint force, the reference NaN (the loop's), the true state
    ``[phi1, w1, phi2, w2]`` per joint (NaN unless allowed), the raw sensor wrench."""
    for j in range(n):
        m[1 + j] = row[j]
        m[1 + n + j] = 0.0
        m[1 + 2 * n + j] = math.nan
        b = 1 + 3 * n + 4 * j
        if allowed:
            m[b] = row[j]
            m[b + 1] = row[2 * n + j]
            m[b + 2] = row[n + j]
            m[b + 3] = row[3 * n + j]
        else:
            for i in range(4):
                m[b + i] = math.nan
    for i in range(6):
        m[1 + 7 * n + i] = row[4 * n + 3 + i]


@njit(cache=True)
def apply_torque(u, limits, U_row, ctrl, act) -> None:
    """The motors' torques: ``u`` clipped to the limits (as ``np.clip``), recorded, written
    to ``ctrl`` at the actuators ``act``."""
    for j in range(u.size):
        v = u[j]
        lo, hi = -limits[j], limits[j]
        v = lo if v < lo else v
        v = hi if v > hi else v
        U_row[j] = v
        ctrl[act[j]] = v


@njit(cache=True)
def contact_wrench(forces, frames, positions, geoms, tip, plate, site, out) -> None:
    """The pen-board contacts' normal force and the wrench the tool exerts (base frame, about
    the tool site) into ``out`` (7,): ``forces`` (ncon, 6) from ``mj_contactForce`` (the
    contact frame), ``frames`` (ncon, 9), ``positions`` (ncon, 3), ``geoms`` (ncon, 2)."""
    normal = 0.0
    w = np.zeros(6)
    for i in range(forces.shape[0]):
        g1, g2 = geoms[i, 0], geoms[i, 1]
        if not ((g1 == tip and g2 == plate) or (g1 == plate and g2 == tip)):
            continue
        normal += forces[i, 0]
        f = np.empty(3)
        for r in range(3):              # frame^T @ force: on geom2, base frame
            f[r] = frames[i, r] * forces[i, 0] + frames[i, 3 + r] * forces[i, 1] + frames[i, 6 + r] * forces[i, 2]
        if g2 != plate:                 # on the board: the tool exerts it
            for r in range(3):
                f[r] = -f[r]
        for r in range(3):
            w[r] += f[r]
        a0, a1, a2 = positions[i, 0] - site[0], positions[i, 1] - site[1], positions[i, 2] - site[2]
        w[3] += a1 * f[2] - a2 * f[1]
        w[4] += a2 * f[0] - a0 * f[2]
        w[5] += a0 * f[1] - a1 * f[0]
    out[0] = normal
    out[1:7] = w


@njit(cache=True)
def step_period(u, limits, U_row, ctrl, act, model, data, n_sub, qpos, qvel, sensordata, site_xpos,
                site_xmat, idx, row, limit) -> bool:
    """One controller period with the torque held, in one call: :func:`apply_torque`, the
    second half of the physics step whose first half the last record's forward pass did
    (``mj_step2``), the period's other ``mj_step``, the forward pass of the state reached and
    :func:`record_cycle` (its result).  ``model``/``data``: the ``MjModel``/``MjData``
    addresses (MuJoCo's C functions, :mod:`._mujoco_c`)."""
    apply_torque(u, limits, U_row, ctrl, act)
    mj_step2(model, data)
    for _ in range(n_sub - 1):
        mj_step(model, data)
    mj_forward(model, data)
    return record_cycle(qpos, qvel, sensordata, site_xpos, site_xmat, idx, row, limit)


# --- memory by address: the loop's arrays and MjData's fields --------------------------------
def _pointer_cast(dtype):
    """An intrinsic casting an int64 address to a pointer to ``dtype`` (the loop's arrays and
    MjData's fields, by address)."""
    @intrinsic
    def cast(typingctx, address):
        sig = types.CPointer(dtype)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
        return sig, codegen
    return cast


_f64_pointer = _pointer_cast(types.float64)
_i32_pointer = _pointer_cast(types.int32)
_i64_pointer = _pointer_cast(types.int64)


@njit(cache=True, inline="always")
def _f64(address, n):
    return carray(_f64_pointer(address), n)


@njit(cache=True, inline="always")
def _f64_2d(address, rows, cols):
    return carray(_f64_pointer(address), (rows, cols))


@njit(cache=True, inline="always")
def _i64(address, n):
    return carray(_i64_pointer(address), n)


@njit(cache=True, inline="always")
def _i32_at(address) -> int:
    return carray(_i32_pointer(address), 1)[0]


@njit(cache=True, inline="always")
def _i64_at(address) -> int:
    return carray(_i64_pointer(address), 1)[0]


# slots of data_layout()'s vector (forcekit.multibody._mujoco_c: byte offsets into MjData)
D_NCON, D_CONTACT, D_STRIDE, D_POS, D_FRAME, D_GEOM, D_BADQACC, D_ARENA_USE, D_STACK_USE = range(9)


@njit(cache=True)
def data_contact(model, data, layout, tip, plate, site_xpos, site, row, start) -> None:
    """:func:`contact_wrench` of MuJoCo's contact list read in place: the list and its size
    from the MjData at ``data`` (the byte offsets ``layout``), each contact's force from
    ``mj_contactForce`` (the same numbers as the bindings' ``data.contact`` and
    ``mj_contactForce``); about ``site_xpos[site]``, into ``row[start:start + 7]``."""
    ncon = _i32_at(data + layout[D_NCON])
    first = _i64_at(data + layout[D_CONTACT])
    stride = layout[D_STRIDE]
    forces = np.empty((ncon, 6))
    frames = np.empty((ncon, 9))
    positions = np.empty((ncon, 3))
    geoms = np.empty((ncon, 2), dtype=np.int32)
    for i in range(ncon):
        record = first + i * stride
        mj_contactForce(model, data, i, forces[i].ctypes.data)
        frames[i] = _f64(record + layout[D_FRAME], 9)
        positions[i] = _f64(record + layout[D_POS], 3)
        geoms[i, 0] = _i32_at(record + layout[D_GEOM])
        geoms[i, 1] = _i32_at(record + layout[D_GEOM] + 4)
    contact_wrench(forces, frames, positions, geoms, tip, plate, site_xpos[site], row[start:start + 7])


# --- a whole run: law, torque, physics, records, period after period --------------------------
# the law's arrays (lp: addresses and sizes, set by _task_compiled)
(L_BEFORE, L_W, L_MODEL, L_DATA, L_QPOS, L_NQ, L_QVEL, L_SITE_XPOS, L_SITE_XMAT, L_NSITE, L_RAW,
 L_NRAW, L_KIN, L_NKIN, L_REF, L_GRAVITY) = range(16)
# the backend's (pp: set by MujocoArm)
(P_LIMITS, P_U, P_CTRL, P_NU, P_ACT, P_MODEL, P_DATA, P_NSUB, P_QPOS, P_NQ, P_QVEL, P_NV,
 P_SENSORDATA, P_NSENSORDATA, P_SITE_XPOS, P_SITE_XMAT, P_NSITE, P_IDX, P_NIDX, P_TABLE, P_ROWS,
 P_WIDTH, P_ALLOWED, P_TIP, P_PLATE, P_NARENA, P_LAYOUT, P_ESTIMATE, P_SENSED, P_VO,
 P_FLOATS) = range(31)
P_SIZE = 31
F_PLANT_TS, F_PLANT_LIMIT = 0, 1          # the float64 pair at pp[P_FLOATS]: Ts, divergence limit
# what run() returns
RUN_DONE, RUN_PYTHON, RUN_DIVERGED, RUN_ARENA = 0, 1, 2, 3


@njit(cache=True)
def run(icfg, fcfg, p, state, m, tau_out, lp, pp, k0, k1, progress) -> int:
    """The law's sample, then (``pp`` not empty) the backend's period, for the cycles k0 to
    k1 - 1: the measurement of cycle k from its record (``fill_measurement``, the time
    ``k Ts``), the sensor reading and the law's estimate recorded, the law's sample (as
    :meth:`CompiledStep.step`'s), then ``step_period`` and the pen-board contact (:func:`data_contact`).
    With ``pp`` empty: the law's sample of ``m`` alone, its torques into ``tau_out``.

    Returns RUN_DONE, or where the caller takes over at cycle ``progress[0]``: RUN_PYTHON (the
    sample needs the Python step: the state is as it came, the measurement filled),
    RUN_DIVERGED (the record of cycle ``progress[0]`` failed or MuJoCo warned of a bad
    acceleration), RUN_ARENA (MuJoCo's arena is getting full: the rest in Python, whose
    bindings report running out as an error).  A LAPACK error on a singular matrix propagates
    (the caller restores the state from ``before`` and steps in Python)."""
    n = icfg[I_N]
    nv = icfg[I_NV]
    before = _f64(lp[L_BEFORE], state.size)
    w = _f64(lp[L_W], n)
    kmodel, kdata = lp[L_MODEL], lp[L_DATA]
    qpos, qvel = _f64(lp[L_QPOS], lp[L_NQ]), _f64(lp[L_QVEL], nv)
    site_xpos = _f64_2d(lp[L_SITE_XPOS], lp[L_NSITE], 3)
    site_xmat = _f64_2d(lp[L_SITE_XMAT], lp[L_NSITE], 9)
    raw = _f64(lp[L_RAW], lp[L_NRAW])
    kin_out = _f64(lp[L_KIN], lp[L_NKIN])
    ref = _f64(lp[L_REF], 9)
    gravity = lp[L_GRAVITY] != 0
    loop = pp.size > 0
    if loop:
        rows, width = pp[P_ROWS], pp[P_WIDTH]
        limits = _f64(pp[P_LIMITS], n)
        U = _f64_2d(pp[P_U], rows - 1, n)
        ctrl = _f64(pp[P_CTRL], pp[P_NU])
        act = _i64(pp[P_ACT], n)
        pmodel, pdata, n_sub = pp[P_MODEL], pp[P_DATA], pp[P_NSUB]
        pqpos, pqvel = _f64(pp[P_QPOS], pp[P_NQ]), _f64(pp[P_QVEL], pp[P_NV])
        sensordata = _f64(pp[P_SENSORDATA], pp[P_NSENSORDATA])
        psite_xpos = _f64_2d(pp[P_SITE_XPOS], pp[P_NSITE], 3)
        psite_xmat = _f64_2d(pp[P_SITE_XMAT], pp[P_NSITE], 9)
        idx = _i64(pp[P_IDX], pp[P_NIDX])
        table = _f64_2d(pp[P_TABLE], rows, width)
        allowed = pp[P_ALLOWED] != 0
        tip, plate, narena = pp[P_TIP], pp[P_PLATE], pp[P_NARENA]
        layout = _i64(pp[P_LAYOUT], 9)
        estimate = _f64_2d(pp[P_ESTIMATE], rows, n)
        sensed = _f64_2d(pp[P_SENSED], rows, 6)
        vo = pp[P_VO]
        floats = _f64(pp[P_FLOATS], 2)
        Ts, limit = floats[F_PLANT_TS], floats[F_PLANT_LIMIT]
        site = idx[X_SITE]
        c = 4 * n
    k = k0
    while True:
        progress[0] = k
        if loop:
            if k >= k1:
                return RUN_DONE
            fill_measurement(table[k], n, allowed, m)
            m[0] = k * Ts
            for i in range(6):
                sensed[k, i] = m[1 + 7 * n + i]
        # the law's sample: velocity_step, the model copy's MuJoCo calls, torque_step
        before[:] = state
        if not velocity_step(icfg, fcfg, state, m, w):
            tau = np.zeros(n)
        else:
            for j in range(n):
                qpos[icfg[I_DOFS + n + j]] = m[1 + j]
            qvel[:] = 0.0
            base = lp[L_RAW]
            mj_kinematics(kmodel, kdata)
            mj_comPos(kmodel, kdata)
            mj_crb(kmodel, kdata)
            mj_fullM(kmodel, kdata, base + 8 * 6 * nv)
            mj_jacSite(kmodel, kdata, base, base + 8 * 3 * nv, icfg[I_SITE])
            if gravity:
                mj_comVel(kmodel, kdata)
                mj_rne(kmodel, kdata, 0, base + 8 * (6 * nv + nv * nv))
            for j in range(n):
                qvel[icfg[I_DOFS + j]] = w[j]
            mj_comVel(kmodel, kdata)
            mj_rne(kmodel, kdata, 0, base + 8 * (7 * nv + nv * nv))
            tau = torque_step(icfg, fcfg, p, state, m, w, site_xpos, site_xmat, raw, kin_out, ref)
            if tau.size == 0:
                state[:] = before
                return RUN_PYTHON
        if not loop:
            tau_out[:] = tau
            return RUN_DONE
        for j in range(n):
            estimate[k, j] = state[vo + j]
        # the backend's period (MujocoArm.write's)
        row = table[k + 1]
        progress[0] = k + 1
        ok = step_period(tau, limits, U[k], ctrl, act, pmodel, pdata, n_sub, pqpos, pqvel, sensordata,
                         psite_xpos, psite_xmat, idx, row, limit)
        if _i32_at(pdata + layout[D_BADQACC]) > 0 or not ok:
            return RUN_DIVERGED
        if plate >= 0 and _i32_at(pdata + layout[D_NCON]) > 0:
            data_contact(pmodel, pdata, layout, tip, plate, psite_xpos, site, row, c + 18)
        if 4 * (_i64_at(pdata + layout[D_ARENA_USE]) + _i64_at(pdata + layout[D_STACK_USE])) > narena:
            return RUN_ARENA
        k += 1
