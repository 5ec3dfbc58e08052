"""Turning a model, a contact and a controller into the arrays the loop runs on.

The plant between two internal steps is linear with held inputs
``w = [u, -(k xc + c xc'), F_ext]``::

    x' = A_m x + E w,   A_0 = A,   A_1 = A + g B_load [0, 0, k, c],
    E = [B, g B_load, g B_load]

(m = 1 in contact, g the contact's lever arm (m); the external force pushes like the
contact force, against +x), so one internal step is exactly
``x+ = Phi_m x + Gam_m w`` with ``[Phi_m Gam_m] = [I 0] expm([[A_m, E], [0, 0]] h)``
(Van Loan 1978).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from .._core.errors import SamplingError

__all__ = ["mode_matrices", "friction_modes", "discretise", "step_matrices", "substeps", "sample_count"]


def mode_matrices(A, B, B_load, k, damping, lever_arm):
    """Generators A_m (2, n, n) and input matrix E (n, 3) of the two contact modes."""
    A = np.asarray(A, float)
    n = A.shape[0]
    sel = np.zeros(n)
    sel[2], sel[3] = k, damping
    A1 = A + lever_arm * np.outer(B_load, sel)
    E = np.column_stack([B, lever_arm * np.asarray(B_load), lever_arm * np.asarray(B_load)])
    return np.stack([A, A1]), E


def friction_modes(Am, E, viscous):
    """The motor modes of stick-slip friction, from the contact modes' generators.

    Returns ``(Am_slip, Maug_stuck, hold_row)``: the slipping generators with
    the extra viscous term (``-b w1`` acts like the torque input, E[:, 0] = B),
    the augmented generators with the motor held (rows 0 and 1 of the flow
    zeroed), and the row r for which ``-(r x) - u`` is the torque friction must
    supply to hold the motor at x under u (row 1 of the flow at w1 = 0, over B[1]).
    """
    b = E[1, 0]
    Am = np.array(Am, dtype=float)
    Am[:, 1, 1] -= b * viscous
    As, Es = Am.copy(), np.array(E, dtype=float)
    As[:, :2, :] = 0.0
    Es[:2, :] = 0.0
    return Am, augmented(As, Es), np.ascontiguousarray(Am[0, 1] / b)


def augmented(Am, E):
    """Maug (2, n+3, n+3): [[A_m, E], [0, 0]] for both modes (stacked over leading axes)."""
    Am = np.asarray(Am)
    n, r = Am.shape[-1], E.shape[-1]
    M = np.zeros(Am.shape[:-2] + (n + r, n + r))
    M[..., :n, :n] = Am
    M[..., :n, n:] = E[..., None, :, :] if E.ndim == 3 else E
    return M


def discretise(Maug, h, n):
    """(Phi, Gam) for every stacked augmented generator, exact at step h."""
    T = expm(Maug * h)
    return np.ascontiguousarray(T[..., :n, :n]), np.ascontiguousarray(T[..., :n, n:])


@dataclass(frozen=True)
class StepMatrices:
    """The exact internal-step matrices of one plant, contact, friction and step h (read-only)."""

    Am: np.ndarray
    E: np.ndarray
    Maug: np.ndarray
    Phi: np.ndarray
    Gam: np.ndarray
    Phi_stick: np.ndarray | None
    Gam_stick: np.ndarray | None
    Maug_stick: np.ndarray | None
    hold_row: np.ndarray | None


def step_matrices(A, B, B_load, k, damping, lever_arm, viscous, h) -> StepMatrices:
    """:func:`mode_matrices`, :func:`friction_modes` and :func:`discretise`, computed once per value.

    Keyed by the exact bits of every input (the plant's arrays and the scalars; ``viscous``
    None without friction), so that an equal plant at an equal step reuses the matrix
    exponentials and any change, even of one bit, computes them anew.  The arrays are
    read-only and shared: copy them before handing them to code that may write.
    """
    A, B, B_load = (np.ascontiguousarray(a, dtype=float) for a in (A, B, B_load))
    scalars = np.array([k, damping, lever_arm, 0.0 if viscous is None else viscous, h], dtype=float)
    key = (A.shape, A.tobytes(), B.shape, B.tobytes(), B_load.shape, B_load.tobytes(),
           viscous is None, scalars.tobytes())
    return _step_matrices(key)


@lru_cache(maxsize=64)   # a few plants x contacts x steps; each entry is a few hundred bytes
def _step_matrices(key) -> StepMatrices:
    a_shape, a_bytes, b_shape, b_bytes, l_shape, l_bytes, no_friction, scalar_bytes = key
    A = np.frombuffer(a_bytes).reshape(a_shape)
    B, B_load = np.frombuffer(b_bytes).reshape(b_shape), np.frombuffer(l_bytes).reshape(l_shape)
    k, damping, lever_arm, viscous, h = np.frombuffer(scalar_bytes).tolist()
    n = A.shape[0]
    Am, E = mode_matrices(A, B, B_load, k, damping, lever_arm)
    stick, hold_row = (None, None, None), None
    if not no_friction:
        Am, Ms, hold_row = friction_modes(Am, E, viscous)
        stick = (*discretise(Ms, h, n), Ms)
    Maug = augmented(Am, E)
    Phi, Gam = discretise(Maug, h, n)
    out = StepMatrices(Am, E, Maug, Phi, Gam, *stick, hold_row)
    for value in vars(out).values():
        if value is not None:
            value.setflags(write=False)
    return out


def substeps(Ts: float, dt: float | None) -> tuple[int, float]:
    """Internal steps per controller period; SamplingError unless Ts is a whole multiple of dt."""
    if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
        raise SamplingError(f"Ts = {Ts!r}: expected a controller period > 0 (s)")
    if dt is None:
        return 1, float(Ts)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise SamplingError(f"dt = {dt!r}: expected an internal step > 0 (s)")
    ratio = Ts / dt
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * max(ratio, 1.0):
        raise SamplingError(
            f"Ts = {Ts!r} s is not a whole multiple of the internal step dt = {dt!r} s "
            f"(Ts/dt = {ratio:.9g}): expected dt = Ts/n for a whole n"
        )
    return n, Ts / n


def sample_count(duration: float, Ts: float) -> int:
    """Controller samples covering ``duration`` (s)."""
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise SamplingError(f"duration = {duration!r}: expected a positive, finite time (s)")
    return max(1, math.ceil(duration / Ts - 1e-9))


@dataclass(frozen=True)
class Grid:
    """Time grids of a run: controller samples and internal steps."""

    Ts: float
    h: float
    n_sub: int
    n_samples: int

    @property
    def t_samples(self) -> np.ndarray:
        return np.arange(self.n_samples + 1) * self.Ts

    @property
    def t_internal(self) -> np.ndarray:
        return np.arange(self.n_samples * self.n_sub + 1) * self.h
