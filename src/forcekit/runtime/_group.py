"""Several backends side by side, as one robot of several joints.

:class:`JointGroup` joins independent backends (each one joint, e.g. a
:class:`~forcekit.runtime.SimulatedJoint`, or several) into one backend whose
joints are theirs in order: ``read`` fills each member's channels of the joint
measurement through the one builder, ``write`` hands each member its torques.
Members do not interact, so a loop over the group equals one loop per member.

References
----------
ros2_control's hardware interfaces: a system made of independent actuator
components, each with its own state and command interfaces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._core.errors import ParameterError
from ..control import SignalLayout, put_joint, put_true_state
from ._backend import RobotBackend

__all__ = ["JointGroup"]


class JointGroup(RobotBackend):
    """One backend made of independent backends, their joints in order.

    Parameters
    ----------
    members : sequence of RobotBackend
        The backends; joint ``j`` of the group is the ``j``-th joint counted
        over the members in order.

    Notes
    -----
    A read is fresh when every member's is.  The group provides the true
    state when every member does.  ``stop`` stops every member, even if one
    of them raises (the first error is raised after all were asked).
    """

    def __init__(self, members: Sequence[RobotBackend]) -> None:
        if isinstance(members, str | bytes) or not isinstance(members, Sequence) or not members:
            raise ParameterError(f"JointGroup(members={members!r}): expected a non-empty sequence "
                                 "of RobotBackends")
        for i, b in enumerate(members):
            if not isinstance(b, RobotBackend):
                raise ParameterError(f"JointGroup.members[{i}] = {b!r}: expected a RobotBackend "
                                     "(e.g. forcekit.runtime.SimulatedJoint)")
        if len({id(b) for b in members}) != len(members):
            raise ParameterError("JointGroup.members: a backend appears twice; expected distinct "
                                 "backends, one per joint (or group of joints)")
        self.members = tuple(members)
        self._layouts = tuple(SignalLayout(b.n_joints) for b in self.members)
        self._first = tuple(np.cumsum([0] + [b.n_joints for b in self.members[:-1]]).tolist())
        self.n_joints = sum(b.n_joints for b in self.members)
        self.provides_true_state = all(b.provides_true_state for b in self.members)
        self._buffers = tuple(np.full(layout.size, math.nan) for layout in self._layouts)

    def start(self, Ts: float, n_cycles: int) -> None:
        for b in self.members:
            b.start(Ts, n_cycles)

    def warm_up(self) -> None:
        for b in self.members:
            b.warm_up()

    def read(self, m: np.ndarray) -> bool:
        n = self.n_joints
        fresh = True
        truth = self.provides_true_state
        for b, layout, first, buf in zip(self.members, self._layouts, self._first, self._buffers):
            fresh = bool(b.read(buf)) and fresh
            nb = layout.n_joints
            for jj in range(nb):
                base = 1 + 3 * nb + 4 * jj
                put_joint(m, n, first + jj, buf[1 + jj], buf[1 + nb + jj], math.nan)
                put_true_state(m, n, first + jj, buf[base:base + 4], truth)
        return fresh

    def write(self, torque) -> None:
        u = np.asarray(torque, dtype=float)
        if u.size != self.n_joints or u.ndim > 1:
            raise ParameterError(f"JointGroup.write(torque of shape {u.shape}): expected "
                                 f"({self.n_joints},), one torque per joint (Nm)")
        u = u.reshape(self.n_joints)
        for b, first in zip(self.members, self._first):
            b.write(float(u[first]) if b.n_joints == 1 else u[first:first + b.n_joints].copy())

    def stop(self) -> None:
        error = None
        for b in self.members:
            try:
                b.stop()
            except Exception as exc:         # noqa: BLE001 - every member must be told to stop
                error = error or exc
        if error is not None:
            raise error
