"""Independent joints: n one-joint laws side by side, as one n-joint law.

Joint ``j``'s law sees exactly the one-joint measurement it would see alone
(time, its own position, force, reference and true state, written by the one
builder), steps its own slice of the shared state, and writes ``torque[j]``.
So n independent joints run together equal n single-joint runs, bit for bit.

References
----------
Henriksson 2000, ch. 8 (each joint of the IRB 2000 controlled on its own:
decentralised joint control); python-control's ``append`` of systems.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._core.errors import ParameterError
from ._measurement import Command, Measurement
from ._signals import SignalLayout, put_joint, put_time, put_true_state

__all__ = ["Independent"]


@dataclass(frozen=True, eq=False)
class Independent:
    """An n-joint law made of ``n`` one-joint laws, one per joint.

    Parameters
    ----------
    laws : sequence of laws
        One one-joint law per joint (anything with ``Ts``, ``initial_state``
        and ``step``, e.g. :class:`~forcekit.control.ImpedanceController`); all
        with the same period ``Ts``.

    Notes
    -----
    The state is the laws' states end to end (a float array the caller owns);
    :meth:`joint_state` is joint ``j``'s slice of it.  :meth:`step` returns a
    vector of ``n`` torques (Nm), named ``torque[j]`` (:class:`Command`).
    """

    laws: tuple

    def __post_init__(self) -> None:
        laws = self.laws
        if isinstance(laws, str | bytes) or not isinstance(laws, Sequence) or len(laws) == 0:
            raise ParameterError(f"Independent(laws={laws!r}): expected a non-empty sequence of "
                                 "one-joint laws")
        laws = tuple(laws)
        for j, law in enumerate(laws):
            if not all(hasattr(law, name) for name in ("Ts", "initial_state", "step")):
                raise ParameterError(f"Independent.laws[{j}] = {law!r}: expected a law with Ts, "
                                     "initial_state and step")
            if getattr(law, "n_joints", 1) != 1:
                raise ParameterError(f"Independent.laws[{j}] has n_joints = {law.n_joints}: "
                                     "expected one-joint laws")
            if float(law.Ts) != float(laws[0].Ts):
                raise ParameterError(f"Independent.laws[{j}].Ts = {law.Ts!r}: expected the period "
                                     f"of laws[0], {laws[0].Ts!r} (one loop runs them all)")
        object.__setattr__(self, "laws", laws)

    # --- what it reads and writes -----------------------------------------------
    @property
    def Ts(self) -> float:
        """The common period (s)."""
        return float(self.laws[0].Ts)

    @property
    def n_joints(self) -> int:
        """Number of joints, one per law."""
        return len(self.laws)

    @property
    def layout(self) -> SignalLayout:
        """The measurement it reads: ``n_joints`` joints (a wrench, if present, is ignored)."""
        return SignalLayout(self.n_joints)

    @property
    def uses_true_state(self) -> bool:
        """True if any joint's law reads the true state."""
        return any(getattr(law, "uses_true_state", False) for law in self.laws)

    @property
    def reference_unit(self) -> tuple[str, ...]:
        """Each joint's reference unit (``"rad"`` or ``"N"``)."""
        return tuple(str(getattr(law, "reference_unit", "rad")) for law in self.laws)

    # --- the contract ------------------------------------------------------------
    @functools.cached_property
    def _bounds(self) -> tuple[tuple[int, int], ...]:
        # each law's state size, probed once on a throw-away start
        sizes = [np.asarray(law.initial_state(0.0, 0.0), dtype=float).size for law in self.laws]
        ends = np.cumsum(sizes).tolist()
        return tuple((end - size, end) for size, end in zip(sizes, ends))

    def initial_state(self, position0, reference0) -> np.ndarray:
        """The joints' fresh states end to end, for a start at ``position0`` (rad) per joint."""
        n = self.n_joints
        q0 = np.broadcast_to(np.asarray(position0, dtype=float), (n,))
        r0 = np.broadcast_to(np.asarray(reference0, dtype=float), (n,))
        parts = []
        for j, (law, (lo, hi)) in enumerate(zip(self.laws, self._bounds)):
            s = np.asarray(law.initial_state(float(q0[j]), float(r0[j])), dtype=float)
            if s.ndim != 1 or s.size != hi - lo:
                raise ParameterError(f"Independent.laws[{j}].initial_state returned a state of shape "
                                     f"{s.shape}: expected ({hi - lo},), the same size at every start")
            parts.append(s)
        return np.concatenate(parts)

    def joint_state(self, state: np.ndarray, j: int) -> np.ndarray:
        """Joint ``j``'s law's state: a view into ``state``."""
        lo, hi = self._bounds[j]
        return state[lo:hi]

    def step(self, state: np.ndarray, measurement: Measurement | np.ndarray) -> np.ndarray:
        """One sample: each joint's law on its own one-joint measurement; ``n`` torques (Nm)."""
        n = self.n_joints
        m = measurement.to_array() if isinstance(measurement, Measurement) else measurement
        if len(m) < 1 + 7 * n:
            raise ParameterError(f"measurement vector of length {len(m)}: expected at least "
                                 f"{1 + 7 * n} for {n} joints")
        if state.size != self._bounds[-1][1]:
            raise ParameterError(f"state of size {state.size}: expected {self._bounds[-1][1]} "
                                 "(from Independent.initial_state)")
        u = np.empty(n)
        one = np.empty(8)
        for j, (law, (lo, hi)) in enumerate(zip(self.laws, self._bounds)):
            put_time(one, m[0])
            put_joint(one, 1, 0, m[1 + j], m[1 + n + j], m[1 + 2 * n + j])
            base = 1 + 3 * n + 4 * j
            put_true_state(one, 1, 0, m[base:base + 4], True)   # NaN stays NaN when not allowed
            u[j] = float(law.step(state[lo:hi], one))
        return u

    def command(self, u) -> Command:
        """The torques of :meth:`step` as a named :class:`Command`."""
        return Command(Command.torques(u, self.n_joints))
