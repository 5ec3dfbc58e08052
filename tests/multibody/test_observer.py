"""The joint observer: its discrete poles, exactness on the model, and bad input."""

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import JointObserver, model_acceleration


def test_discrete_poles_are_the_butterworth_pattern_mapped_exactly():
    obs = JointObserver(3, 0.002, (30.0, 20.0, 45.0))
    for j in range(3):
        p = obs.continuous_poles[j]
        assert abs(abs(p[0]) - 2 * math.pi * obs.bandwidth_hz[j]) < 1e-9
        assert math.isclose(np.angle(p[0]), 3 * math.pi / 4)
        np.testing.assert_allclose(np.sort_complex(obs.discrete_poles[j]),
                                   np.sort_complex(np.exp(p * 0.002)), atol=1e-12)


def test_the_estimate_is_exact_on_the_sampled_model_after_the_transient():
    # a double integrator under a held acceleration: the observer's own model
    Ts, n = 0.002, 2
    obs = JointObserver(n, Ts, 30.0)
    rng = np.random.default_rng(1)
    q, w = np.array([0.3, -0.2]), np.array([0.5, -1.0])     # the observer starts at rest: wrong
    s = obs.initial_state(q)
    errors = []
    for k in range(400):
        a = np.array([math.sin(3 * k * Ts), math.cos(5 * k * Ts)]) + 0.1 * rng.standard_normal(n)
        w_hat = obs.correct(s, q)
        errors.append(np.abs(w_hat - w).max())
        obs.drive(s, a)
        q, w = q + Ts * w + 0.5 * Ts ** 2 * a, w + Ts * a
    assert errors[0] > 0.5
    assert max(errors[-100:]) < 1e-9


def test_model_acceleration_solves_the_rigid_body_equation():
    M = np.array([[2.0, 0.3], [0.3, 1.0]])
    J = np.array([[1.0, 0.5], [0.0, 1.0], [0.2, 0.0]])
    tau, b, f = np.array([1.0, 2.0]), np.array([0.5, -0.1]), np.array([3.0, 0.0, -1.0])
    a = model_acceleration(M, b, tau, J, f, damping=np.array([0.1, 0.2]), velocity=np.array([1.0, 2.0]))
    np.testing.assert_allclose(M @ a, tau - b - J.T @ f - np.array([0.1, 0.4]))


@pytest.mark.parametrize("kwargs, word", [
    (dict(n_joints=2, Ts=0.002, bandwidth_hz=300.0), "Nyquist"),
    (dict(n_joints=2, Ts=0.002, bandwidth_hz=(30.0, -1.0)), "observer_bandwidth_hz"),
    (dict(n_joints=0, Ts=0.002), "n_joints"),
])
def test_bad_observer_input_is_refused(kwargs, word):
    with pytest.raises(ParameterError, match=word):
        JointObserver(**kwargs)
