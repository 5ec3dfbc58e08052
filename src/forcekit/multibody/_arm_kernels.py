"""MujocoArm's per-cycle copies, compiled (Numba): the record of a cycle, the measurement.

A cycle's record is one row of the backend's table (see ``MujocoArm.start``):
``[q (n) | link q (n) | w1 (n) | w2 (n) | tool site (3) | raw sensor wrench (6) |
sensor rotation (9) | normal force (1) | contact wrench (6) | board (1)]``.  These
functions only copy MuJoCo's arrays (no arithmetic but ``|qvel|``), so the records
are MuJoCo's values exactly.

They are defined in :mod:`._task_kernels`, with the law's kernels, because
:func:`~._task_kernels.run` calls both in one compiled loop and Numba's on-disk
cache tracks only the file a function is defined in (a callee in another file
could change without the caller being compiled again).
"""

from __future__ import annotations

from ._task_kernels import (X_BOARD, X_FADR, X_JOINTS, X_N, X_SENSOR, X_SITE, X_TADR, apply_torque,
                            contact_wrench, data_contact, fill_measurement, record_cycle, row_width,
                            step_period)

__all__ = ["X_BOARD", "X_FADR", "X_JOINTS", "X_N", "X_SENSOR", "X_SITE", "X_TADR", "apply_torque",
           "contact_wrench", "data_contact", "fill_measurement", "record_cycle", "row_width",
           "step_period"]
