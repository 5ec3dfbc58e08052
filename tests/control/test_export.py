"""Every built-in law's linear part exports as a control.StateSpace that steps like the law.

Conformance over all laws in forcekit.control (issue 9, item 5): python-control's
``forced_response`` of the exported system on a random input sequence equals the
law's own ``step()`` on the same sequence, while the law stays linear.
"""

from __future__ import annotations

import inspect
import math

import control
import numpy as np
import pytest

import forcekit.control as design
from forcekit.control import (
    ComplianceController,
    Controller,
    DirectForceController,
    ImpedanceController,
    ObserverComplianceController,
    ObserverDirectForceController,
    ObserverImpedanceController,
    ObserverIntegralImpedanceController,
    butterworth_observer,
    load_observer,
    lqr_design,
)
from forcekit.control import SignalLayout, put_joint, put_time, put_true_state
from forcekit.models import irb2000_joint1

JOINT = irb2000_joint1()
FEEDBACK = lqr_design(JOINT, K=40, D=1, R=1000)
OBSERVER = butterworth_observer(JOINT, 110)
OBSERVER_LOAD = butterworth_observer(JOINT, 110, lever_arm=0.006)   # the force enters the observer

LAWS = {
    ImpedanceController: [ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0),
                          ImpedanceController(K=5, D=1, Kc=0.02),                       # P (5.3)
                          ImpedanceController(K=5, D=1, Ti=2.0, prefilter_time_constant=0.05),
                          ImpedanceController(K=5, D=1, Ti=2.0, velocity="true")],
    ComplianceController: [ComplianceController(K=0.2, D=0.02),
                           ComplianceController(K=0.2, D=0.02, prefilter_time_constant=0.1,
                                                velocity="true")],
    DirectForceController: [DirectForceController(0.01, 0.5, 0.2, 0.02),
                            DirectForceController(0.01, 0.5, 0.2, 0.02, prefilter_time_constant=0.1)],
    ObserverImpedanceController: [ObserverImpedanceController(FEEDBACK, OBSERVER),
                                  ObserverImpedanceController(FEEDBACK, OBSERVER_LOAD)],
    ObserverComplianceController: [ObserverComplianceController(FEEDBACK, OBSERVER)],
    ObserverDirectForceController: [ObserverDirectForceController(FEEDBACK, OBSERVER_LOAD)],
    ObserverIntegralImpedanceController: [
        ObserverIntegralImpedanceController(FEEDBACK, load_observer(JOINT, 110)),
        ObserverIntegralImpedanceController(FEEDBACK, load_observer(JOINT, 110, lever_arm=0.006))],
}
CASES = [law for laws in LAWS.values() for law in laws]


def test_every_built_in_law_is_covered():
    built_in = {obj for name in design.__all__ if inspect.isclass(obj := getattr(design, name))
                and issubclass(obj, Controller) and not inspect.isabstract(obj)}
    assert built_in == set(LAWS)


def _inputs(law, n, seed):
    rng = np.random.default_rng(seed)
    v = np.column_stack([np.cumsum(rng.normal(0, 0.05, n)) + 0.3,      # position (rad)
                         np.abs(rng.normal(5.0, 2.0, n)),               # force (N)
                         np.repeat(rng.normal(1.0, 0.5, n // 50), 50)])  # reference, stepwise
    if law.uses_true_state:
        v = np.column_stack([v, rng.normal(0, 0.5, n)])                  # motor velocity (rad/s)
    return v


@pytest.mark.parametrize("law", CASES, ids=lambda c: type(c).__name__)
def test_exported_system_steps_like_the_law(law):
    ss = law.to_statespace()
    assert ss.dt == law.Ts and ss.output_labels == ["torque"]
    assert ss.input_labels[:3] == ["position_measured", "force_measured", "reference"]
    n = 300
    v = _inputs(law, n, seed=CASES.index(law))
    state = law.initial_state(float(v[0, 0]), float(v[0, 2]))
    x0 = law.linear_state(state)
    u_law = np.empty(n)
    m = np.full(SignalLayout(1).size, math.nan)
    for kk in range(n):
        put_time(m, kk * law.Ts)
        put_joint(m, 1, 0, v[kk, 0], v[kk, 1], v[kk, 2])
        if law.uses_true_state:         # only the motor velocity w1 is an input
            put_true_state(m, 1, 0, (math.nan, v[kk, 3], math.nan, math.nan), True)
        u_law[kk] = law.step(state, m)
    resp = control.forced_response(ss, T=np.arange(n) * law.Ts, U=v.T, X0=x0)
    np.testing.assert_allclose(np.ravel(resp.outputs), u_law, rtol=0, atol=1e-9 * np.abs(u_law).max())


def test_export_is_the_linear_part_of_a_saturating_law():
    # the limits are left out: the same system as the unlimited law's
    limited = ImpedanceController(K=5, D=1, Ti=2.0, torque_limit=0.6).to_statespace()
    free = ImpedanceController(K=5, D=1, Ti=2.0).to_statespace()
    for a, b in zip((limited.A, limited.B, limited.C, limited.D), (free.A, free.B, free.C, free.D)):
        np.testing.assert_array_equal(a, b)


def test_exported_poles_are_the_laws_own():
    # PI impedance: the integrator (z = 1), the derivative filter exp(-Ts/Tf), the
    # ramp-invariant filter's memory of the last error (z = 0)
    law = ImpedanceController(K=5, D=1, Ti=2.0)
    poles = np.sort(np.abs(law.to_statespace().poles()))
    np.testing.assert_allclose(poles, [0.0, math.exp(-law.Ts / law.derivative_time_constant), 1.0],
                               atol=1e-12)
    # observer laws: the observer's error dynamics are among the poles (current estimator,
    # (I - Kc C) Phi), the exact discretisation of the continuous design (6.3)
    ss = ObserverComplianceController(FEEDBACK, OBSERVER).to_statespace()
    Phi, Kc = OBSERVER.Phi, OBSERVER.Kc
    est = np.linalg.eigvals((np.eye(4) - np.outer(Kc, [1.0, 0, 0, 0])) @ Phi)
    assert ss.nstates == 5 and ss.state_labels[:4] == ["phi1_hat", "w1_hat", "phi2_hat", "w2_hat"]
    # the input-to-state map of the estimate is (I - Kc C) Phi when the command is fixed
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ss.A[:4, :4])), np.sort_complex(est),
                               atol=1e-12)
