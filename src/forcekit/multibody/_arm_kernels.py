"""MujocoArm's per-cycle copies, compiled (Numba): the record of a cycle, the measurement.

A cycle's record is one row of the backend's table (see ``MujocoArm.start``):
``[q (n) | link q (n) | w1 (n) | w2 (n) | tool site (3) | raw sensor wrench (6) |
sensor rotation (9) | normal force (1) | contact wrench (6) | board (1)]``.  These
functions only copy MuJoCo's arrays (no arithmetic but ``|qvel|``), so the records
are MuJoCo's values exactly; the contact force (``mj_contactForce``, per contact)
stays in Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types

# MuJoCo's C functions (loaded by ._mujoco_c), declared here so that this file's cache holds them
_P, _V = types.uintp, types.void
mj_step = types.ExternalFunction("mj_step", _V(_P, _P))
mj_step2 = types.ExternalFunction("mj_step2", _V(_P, _P))
mj_forward = types.ExternalFunction("mj_forward", _V(_P, _P))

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
