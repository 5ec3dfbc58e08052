"""Resolver ripple (7.1): estimated from a constant-velocity run, compensated by (7.2)."""

import math
import warnings

import numpy as np
import pytest

from forcekit._core.errors import ParameterError
from forcekit.control import (Compensated, ImpedanceController, ResolverCompensation,
                              correct_position)
from forcekit.identification import (IODataset, ResolverRippleEstimator, differentiated_velocity,
                                     velocity_ripple)
from forcekit.models import PositionSensor, irb2000_joint1
from forcekit.simulation import simulate

A2, B2 = 3e-3, 0.5                       # the velocity study's ripple (3 mrad, 0.5 rad)
TS = 0.005


class _ConstantTorque:
    Ts = TS

    def __init__(self, u):
        self.u = u

    def initial_state(self, q, r):
        return np.zeros(1)

    def step(self, state, m):
        return self.u


def _steady(model, u):
    """[phi1, w1, phi2, w2] of the joint coasting at constant torque u: w1 = w2, spring preloaded."""
    A, B = model.A, model.B
    M = np.array([[A[1, 0], A[1, 1] + A[1, 3]], [A[3, 0], A[3, 1] + A[3, 3]]])
    delta, w = np.linalg.solve(M, -B[[1, 3]] * u)
    return [delta, w, 0.0, w]


@pytest.fixture(scope="module")
def joint():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # (4.7)'s known inconsistency, reported elsewhere
        return irb2000_joint1()


def _run(joint, sensor, u=0.5, duration=2.0):
    """A constant-velocity run (the simulator, from the steady state) through ``sensor``."""
    return simulate(joint, _ConstantTorque(u), duration=duration, engine="python",
                    position_sensor=sensor, x0=_steady(joint, u))


# the levels at which the 2 % holds (2 s at 22.6 rad/s, 400 samples); worst seen about 1.5 %
LEVELS = [(0.0, 0.0), (1e-4, 2 * math.pi / 2 ** 16), (3e-4, 2 * math.pi / 2 ** 14)]


@pytest.mark.parametrize("noise,resolution", LEVELS)
def test_recovers_a2_b2_within_2_percent(joint, noise, resolution):
    sensor = PositionSensor(noise_std=noise, resolution=resolution, ripple=((2, A2, B2),), seed=3)
    r = _run(joint, sensor)
    est = ResolverRippleEstimator().fit(IODataset.from_arrays(r.u[:-1], r.position_measured[:-1], TS))  # no command at the end
    a, b = est.ripple_.harmonic(2)
    assert abs(a / A2 - 1) < 0.02 and abs(b / B2 - 1) < 0.02, (a, b)
    assert est.ripple_.velocity == pytest.approx(r.motor_velocity[0], rel=1e-6)
    # the reported standard deviations are of the size of the errors
    assert abs(a - A2) < 5 * est.ripple_.amplitude_std[0] + 1e-12


@pytest.mark.parametrize("noise,resolution", LEVELS)
def test_compensation_cuts_the_velocity_ripple_5x(joint, noise, resolution):
    sensor = PositionSensor(noise_std=noise, resolution=resolution, ripple=((2, A2, B2),), seed=3)
    qm = _run(joint, sensor).position_measured
    comp = ResolverRippleEstimator().fit(qm).ripple_.compensation()
    before, after = velocity_ripple(qm, TS), velocity_ripple(comp.correct(qm), TS)
    assert before == pytest.approx(2 * A2 * 22.56 / math.sqrt(2), rel=0.05)   # k a2 w, RMS
    assert before >= 5 * after, (before, after)


def test_compensation_cuts_the_plain_differentiated_error_5x(joint):
    # without noise the whole error of the differentiated position (Fig 7.1 vs 7.2) drops 5x
    sensor = PositionSensor(resolution=2 * math.pi / 2 ** 16, ripple=((2, A2, B2),))
    r = _run(joint, sensor)
    truth = differentiated_velocity(r.motor_position, TS)
    comp = ResolverRippleEstimator().fit(r.position_measured).ripple_.compensation()
    rms = lambda q: float(np.sqrt(np.mean((differentiated_velocity(q, TS) - truth) ** 2)))  # noqa: E731
    assert rms(r.position_measured) >= 5 * rms(comp.correct(r.position_measured))


def test_higher_harmonics(joint):
    ripple = ((2, A2, B2), (4, 1e-3, -1.0))
    r = _run(joint, PositionSensor(noise_std=1e-4, ripple=ripple, seed=5))
    est = ResolverRippleEstimator(harmonics=(2, 4)).fit(r.position_measured)
    for k, a, b in ripple:
        ea, eb = est.ripple_.harmonic(k)
        assert abs(ea / a - 1) < 0.02 and abs(eb / b - 1) < 0.02
    assert est.score(r.position_measured) > 90


def test_newton_inverts_7_1_and_explicit_is_7_2():
    h = ((2, A2, B2), (3, 1e-3, 0.2))
    q = np.linspace(-10, 10, 1001)
    qm = PositionSensor(ripple=h).measure(q)
    assert np.max(np.abs(correct_position(qm, h) - q)) < 1e-14
    explicit = correct_position(qm, h, "explicit")
    err = np.max(np.abs(explicit - q))
    assert 1e-7 < err < 3 * 3 * (A2 + 1e-3) ** 2          # O(k a^2): not exact, but close
    comp = ResolverCompensation(h)
    assert comp.correct_scalar(float(qm[17])) == pytest.approx(q[17], abs=1e-14)


def test_compensated_law_sees_the_true_position():
    law = ImpedanceController(K=40, D=1, Kc=0.02, Ts=TS)
    h = ((2, A2, B2),)
    wrapped = Compensated(law, resolver=ResolverCompensation(h))
    q = 0.01 * np.arange(200) ** 1.5
    qm = PositionSensor(ripple=h).measure(q)
    s0, s1 = law.initial_state(q[0], 0.0), wrapped.initial_state(qm[0], 0.0)
    for n in range(q.size):
        m0 = np.array([n * TS, q[n], 0.0, 0.5] + [np.nan] * 4)
        m1 = m0.copy()
        m1[1] = qm[n]
        assert wrapped.step(s1, m1) == pytest.approx(law.step(s0, m0), abs=1e-9)


def test_bare_wrapper_is_the_law_bit_for_bit(joint):
    law = ImpedanceController(K=40, D=1, Kc=0.02, Ts=TS)
    sensor = PositionSensor(noise_std=1e-4, ripple=((2, A2, B2),), seed=1)
    a = simulate(joint, law, duration=0.5, reference=1.0, engine="python", position_sensor=sensor)
    b = simulate(joint, Compensated(law), duration=0.5, reference=1.0, engine="python",
                 position_sensor=sensor)
    assert np.array_equal(a.u, b.u, equal_nan=True)


def test_bad_input():
    with pytest.raises(ParameterError, match="harmonics"):
        ResolverRippleEstimator(harmonics=(0,))
    with pytest.raises(ParameterError, match="periods"):
        ResolverRippleEstimator().fit(np.linspace(0, 1.0, 500))        # sweeps 0.3 periods of k = 2
    with pytest.raises(ParameterError, match="finite"):
        ResolverRippleEstimator().fit(np.r_[np.linspace(0, 50, 500), np.nan])
    with pytest.raises(ParameterError, match="invertible"):
        ResolverCompensation(((2, 0.6, 0.0),))
    with pytest.raises(ParameterError, match="Compensated.law"):
        Compensated(object())
