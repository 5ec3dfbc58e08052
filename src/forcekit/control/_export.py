"""The linear part of a built-in law as a discrete-time ``control.StateSpace``.

Every built-in law is affine in its state and its measurement as long as nothing
saturates (the torque limit, the position-reference limits of the force laws)
and its logic flags are settled (the observer has started; the impedance law's
force term is switched on).  The exported system is read off the law's own
compiled step function, the one the simulator and the real-time loop call: one
unit perturbation per state and per input, on a copy of the law without limits.
So it cannot drift from what the law does, and a test steps both side by side.

    x[k+1] = A x[k] + B v[k],   torque[k] = C x[k] + D v[k],   dt = Ts,

with inputs ``v = [position_measured (rad), force_measured (N), reference (rad
or N)]`` (and ``motor_velocity`` (rad/s) for ``velocity='true'``) and the law's
internal states (filters, integrators; for the observer laws the estimate
[phi1, w1, phi2, w2] and the last command and force).  States that influence
nothing (records such as the limited position reference) are left out.

References
----------
Henriksson 2000, eqs. (5.2)-(5.4), (6.3), (6.8)-(6.10); Appendix C.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._core.errors import ParameterError
from ._kernels import controller_step
from ._measurement import M_F, M_Q, M_R, M_SIZE, M_T, M_X

__all__ = ["linear_part", "INPUT_NAMES"]

INPUT_NAMES = ("position_measured", "force_measured", "reference")


def _unlimited(law):
    """The same law without saturation (the linear regime)."""
    changes = {"torque_limit": math.inf}
    if any(f.name == "position_limits" for f in dataclasses.fields(law)):
        changes["position_limits"] = (-math.inf, math.inf)
    return dataclasses.replace(law, **changes)


def linear_part(law):
    """(A, B, C, D, kept state indices, input names) of the law's linear part."""
    lin = _unlimited(law)
    p = lin.parameters()
    ns, kind = lin.state_size, lin.kind
    logic = dict(lin._logic_states)
    inputs = [M_Q, M_F, M_R] + ([M_X + 1] if lin.uses_true_state else [])
    names = list(INPUT_NAMES) + (["motor_velocity"] if lin.uses_true_state else [])
    s0 = np.zeros(ns)
    for i, value in logic.items():
        s0[i] = value
    m0 = np.zeros(M_SIZE)
    m0[M_T] = math.inf               # after any switch time

    def step(s, m):
        s = s.copy()
        u = controller_step(kind, p, s, m)
        return s, u

    base_s, base_u = step(s0, m0)
    free = [j for j in range(ns) if j not in logic]
    if base_u != 0 or np.any(base_s[free] != 0):
        raise ParameterError(f"{type(law).__name__}: the law is not linear about rest "
                             "(a nonzero command or state from zero input)")
    A, C = np.zeros((ns, ns)), np.zeros(ns)
    for j in free:
        s = s0.copy()
        s[j] += 1.0
        s1, u1 = step(s, m0)
        A[:, j], C[j] = s1 - base_s, u1 - base_u
    B, D = np.zeros((ns, len(inputs))), np.zeros(len(inputs))
    for i, idx in enumerate(inputs):
        m = m0.copy()
        m[idx] = 1.0
        s1, u1 = step(s0, m)
        B[:, i], D[i] = s1 - base_s, u1 - base_u
    # keep the states that influence the command or another state
    keep = [j for j in free
            if C[j] != 0 or np.any(np.delete(A[:, j], j) != 0)]
    _check_affine(step, s0, m0, inputs, keep, A, B, C, D, law)
    return A[np.ix_(keep, keep)], B[keep], C[keep].reshape(1, -1), D.reshape(1, -1), keep, names


def _check_affine(step, s0, m0, inputs, keep, A, B, C, D, law) -> None:
    """One random state and input: the matrices must reproduce the step (else not affine)."""
    rng = np.random.default_rng(0)
    s = s0.copy()
    s[keep] = rng.normal(size=len(keep))
    m = m0.copy()
    v = rng.normal(size=len(inputs))
    m[inputs] = v
    s1, u1 = step(s, m)
    x = s[keep]
    want_u = C[keep] @ x + D @ v
    want_s = A[np.ix_(keep, keep)] @ x + B[keep] @ v
    scale = 1.0 + np.abs(s1[keep]).max(initial=0.0) + abs(u1)
    if abs(u1 - want_u) > 1e-9 * scale or np.any(np.abs(s1[keep] - want_s) > 1e-9 * scale):
        raise ParameterError(f"{type(law).__name__}: the law is not affine in its state and "
                             "inputs, so it has no state-space form")
