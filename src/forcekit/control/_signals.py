"""The measurement vector a law reads: its named channels, sized for n joints, and its one builder.

Every engine fills the vector through the functions below (the compiled
simulator through their Numba twins, the Python simulator, the runtime loop and
replay directly), so the layout is written down once.  For ``n`` joints::

    m[0]                    time (s)
    m[1 : 1+n]              measured motor positions (motor rad)
    m[1+n : 1+2n]           measured contact forces along each joint's line (N)
    m[1+2n : 1+3n]          references (rad for position laws, N for force laws)
    m[1+3n : 1+7n]          true plant states [phi1, w1, phi2, w2] per joint; NaN
                            unless the run lets the law read them (analysis only)
    m[1+7n : 7+7n]          optional six-axis wrench [Fx, Fy, Fz, Tx, Ty, Tz]
                            (N, Nm) in the layout's ``wrench_frame``

The one-joint case is ``n = 1`` of the same layout: time, position, force,
reference at 0-3 and the true state at 4-7 (``M_SIZE = 8``).  The functions
are plain Python; :mod:`forcekit.control._kernels` compiles the same source.

References
----------
python-control's named signals (``input_labels``/``state_labels``); dm_control's
single loop owner, which builds the observation in one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._core.errors import ParameterError

__all__ = ["SignalLayout", "STATE_NAMES", "put_time", "put_joint", "put_true_state", "put_wrench"]

#: The names of one joint's plant state, in the order of (4.7).
STATE_NAMES = ("phi1", "w1", "phi2", "w2")


@dataclass(frozen=True)
class SignalLayout:
    """Where each named channel of the measurement vector sits, for ``n_joints`` joints.

    Parameters
    ----------
    n_joints : int
        Number of joints (1 for the thesis' joint).
    wrench : bool
        Whether the vector ends with a six-axis force/torque measurement.
    wrench_frame : str
        The frame the wrench is expressed in (``"sensor"``, ``"tool"``, ``"base"``).
    """

    n_joints: int = 1
    wrench: bool = False
    wrench_frame: str = "sensor"

    def __post_init__(self) -> None:
        if isinstance(self.n_joints, bool) or not isinstance(self.n_joints, int) or self.n_joints < 1:
            raise ParameterError(f"SignalLayout.n_joints = {self.n_joints!r}: expected an integer >= 1")
        if self.wrench_frame not in ("sensor", "tool", "base"):
            raise ParameterError(f"SignalLayout.wrench_frame = {self.wrench_frame!r}: "
                                 "expected 'sensor', 'tool' or 'base'")

    # --- offsets -------------------------------------------------------------
    @property
    def time(self) -> int:
        """Index of the time channel (s)."""
        return 0

    @property
    def position(self) -> slice:
        """Measured motor positions (motor rad)."""
        return slice(1, 1 + self.n_joints)

    @property
    def force(self) -> slice:
        """Measured contact forces (N), one per joint's line."""
        n = self.n_joints
        return slice(1 + n, 1 + 2 * n)

    @property
    def reference(self) -> slice:
        """References (rad or N, per the law)."""
        n = self.n_joints
        return slice(1 + 2 * n, 1 + 3 * n)

    @property
    def true_state(self) -> slice:
        """True plant states, four per joint (NaN unless allowed)."""
        n = self.n_joints
        return slice(1 + 3 * n, 1 + 7 * n)

    @property
    def wrench_slice(self) -> slice | None:
        """The six-axis wrench [Fx, Fy, Fz, Tx, Ty, Tz] (N, Nm), or None."""
        n = self.n_joints
        return slice(1 + 7 * n, 7 + 7 * n) if self.wrench else None

    @property
    def size(self) -> int:
        """Length of the measurement vector."""
        return 1 + 7 * self.n_joints + (6 if self.wrench else 0)

    @property
    def labels(self) -> tuple[str, ...]:
        """One name per slot, as python-control labels signals (``position[0]``, ...)."""
        n = self.n_joints
        names = ["time"]
        for channel in ("position", "force", "reference"):
            names += [f"{channel}[{j}]" for j in range(n)]
        names += [f"{s}[{j}]" for j in range(n) for s in STATE_NAMES]
        if self.wrench:
            names += [f"wrench.{c}" for c in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")]
        return tuple(names)

    def index(self, label: str) -> int:
        """The slot of a named channel; ParameterError naming the known labels otherwise."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise ParameterError(f"channel {label!r}: expected one of {', '.join(self.labels)}") from None

    def check(self, m) -> None:
        """Refuse a vector whose length does not match this layout."""
        size = len(m)
        if size != self.size:
            raise ParameterError(f"measurement vector of length {size}: expected {self.size} "
                                 f"for {self.n_joints} joint(s){' with a wrench' if self.wrench else ''}")


# --- the builder: plain functions, compiled unchanged by the kernels ------------
def put_time(m, t):
    """Write the sample time (s)."""
    m[0] = t


def put_joint(m, n, j, q, f, r):
    """Write joint ``j`` of ``n``: measured position (rad), force (N) and reference."""
    m[1 + j] = q
    m[1 + n + j] = f
    m[1 + 2 * n + j] = r


def put_true_state(m, n, j, x, allowed):
    """Write joint ``j``'s true state ``x[0:4]``, or NaN when the law may not read it."""
    base = 1 + 3 * n + 4 * j
    if allowed:
        for i in range(4):
            m[base + i] = x[i]
    else:
        m[base:base + 4] = math.nan


def put_wrench(m, n, w):
    """Write the six-axis wrench ``w[0:6]`` (N, Nm) after the joints' channels."""
    base = 1 + 7 * n
    for i in range(6):
        m[base + i] = w[i]
