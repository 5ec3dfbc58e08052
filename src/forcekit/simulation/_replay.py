"""Replaying a controller on a recorded run, to see its internal states.

A controller's step depends only on what it measured, so feeding it the
measurements of a result again reproduces its states (an observer's estimate,
an integrator) sample by sample, and its commands exactly.
"""

from __future__ import annotations

import numpy as np

from .._core.errors import ParameterError
from ..control import SignalLayout, put_joint, put_time, put_true_state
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
    m = np.empty(SignalLayout(1).size)
    truth = bool(getattr(controller, "uses_true_state", False))
    for kk in range(N):
        put_time(m, result.t[kk])
        put_joint(m, 1, 0, result.position_measured[kk], result.force_measured[kk], result.reference[kk])
        put_true_state(m, 1, 0, result.x[kk], truth)
        u[kk] = controller.step(state, m)
        states[kk] = state
    return states, u
