"""Replaying a controller on a recorded run, to see its internal states.

A controller's step depends only on what it measured, so feeding it the
measurements of a result again reproduces its states (an observer's estimate,
an integrator) sample by sample, and its commands exactly.
"""

from __future__ import annotations

import math

import numpy as np

from .._core.errors import ParameterError
from ..control._measurement import M_F, M_Q, M_R, M_SIZE, M_T, M_X
from ._result import SimulationResult

__all__ = ["replay"]


def replay(controller, result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """Step ``controller`` through the measurements of ``result``.

    Returns
    -------
    states : ndarray (N, state_size)
        The controller state after it processed each sample: for an observer
        law, ``states[k]`` holds the estimate it used for ``u[k]``.
    u : ndarray (N,)
        The commands; equal to ``result.u[:-1]`` when the controller is the one
        that produced the run (and no actuator limit below its own cut in).
    """
    if not isinstance(result, SimulationResult):
        raise ParameterError(f"result = {type(result).__name__}: expected a SimulationResult")
    N = result.t.size - 1
    state = controller.initial_state(float(result.x[0, 0]), float(result.reference[0]))
    states, u = np.empty((N, state.size)), np.empty(N)
    m = np.empty(M_SIZE)
    truth = bool(getattr(controller, "uses_true_state", False))
    for kk in range(N):
        m[M_T], m[M_Q], m[M_F], m[M_R] = (result.t[kk], result.position_measured[kk],
                                          result.force_measured[kk], result.reference[kk])
        m[M_X:M_X + 4] = result.x[kk] if truth else math.nan
        u[kk] = controller.step(state, m)
        states[kk] = state
    return states, u
