"""Task-space references: positions, their derivatives, smooth starts, bad input."""

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import Approach, Circle, Hold, Sequence, TaskTrajectory


def _numeric_derivative(f, t, h=1e-6):
    return (np.asarray(f(t + h)) - np.asarray(f(t - h))) / (2 * h)


def test_hold_stays_and_keeps_its_orientation():
    h = Hold((0.1, 0.2, 0.3), orientation=(2.0, 0.0, 0.0, 0.0))
    assert isinstance(h, TaskTrajectory)
    np.testing.assert_array_equal(h.position(5.0), [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(h.velocity(5.0), np.zeros(3))
    np.testing.assert_allclose(h.orientation(0.0), [1.0, 0, 0, 0])
    assert Hold((0, 0, 0)).orientation(1.0) is None


def test_circle_lies_on_its_circle_and_its_velocity_is_the_derivative():
    c = Circle((0.5, 0.0, 0.8), 0.05, (0, 1, 0), (0, 0, 1), period_s=4.0, start_s=0.5, ramp_s=1.0)
    for t in (0.0, 0.7, 1.2, 1.5, 3.0, 7.1):
        p = c.position(t)
        assert abs(np.linalg.norm(p - c.centre_m) - 0.05) < 1e-12
        np.testing.assert_allclose(c.velocity(t), _numeric_derivative(c.position, t), atol=1e-7)
        np.testing.assert_allclose(c.acceleration(t), _numeric_derivative(c.velocity, t), atol=1e-5)
    # rest at phase 0 before the start, full rate after the ramp
    np.testing.assert_allclose(c.position(0.2), [0.5, 0.05, 0.8])
    assert c.phase(0.5) == 0.0
    assert math.isclose(_numeric_derivative(c.phase, 3.0), 2 * math.pi / 4.0, rel_tol=1e-8)


def test_circle_starts_from_rest_without_a_velocity_or_acceleration_step():
    c = Circle((0, 0, 0), 0.1, (1, 0, 0), (0, 1, 0), period_s=2.0, start_s=1.0)
    for t in (1.0 + 1e-9, 1.0 + c.ramp_s - 1e-9, 1.0 + c.ramp_s + 1e-9):
        before, after = c.velocity(t - 1e-7), c.velocity(t + 1e-7)
        np.testing.assert_allclose(before, after, atol=1e-6)
        np.testing.assert_allclose(c.acceleration(t - 1e-7), c.acceleration(t + 1e-7), atol=1e-4)
    assert np.linalg.norm(c.velocity(1.0 + 1e-6)) < 1e-8
    # a step start (ramp 0) is a step in velocity
    step = Circle((0, 0, 0), 0.1, (1, 0, 0), (0, 1, 0), period_s=2.0, start_s=1.0, ramp_s=0.0)
    assert np.linalg.norm(step.velocity(1.0 + 1e-9)) == pytest.approx(0.1 * math.pi)


def test_approach_is_minimum_jerk_and_ends_at_rest():
    a = Approach((0, 0, 0), (0.1, 0.0, -0.2), duration_s=2.0, start_s=1.0)
    np.testing.assert_allclose(a.position(0.0), [0, 0, 0])
    np.testing.assert_allclose(a.position(2.0), [0.05, 0.0, -0.1])   # halfway at mid-time
    np.testing.assert_allclose(a.position(9.0), [0.1, 0.0, -0.2])
    for t in (1.3, 2.0, 2.9):
        np.testing.assert_allclose(a.velocity(t), _numeric_derivative(a.position, t), atol=1e-7)
        np.testing.assert_allclose(a.acceleration(t), _numeric_derivative(a.velocity, t), atol=1e-5)
    np.testing.assert_allclose(a.velocity(3.0), 0.0)


def test_sequence_switches_parts():
    c = Circle((0, 0, 0), 0.1, (1, 0, 0), (0, 1, 0), period_s=2.0, start_s=2.0)
    seq = Sequence((Approach((0, 0, 0.2), (0.1, 0, 0), 1.5), c), (2.0,))
    np.testing.assert_allclose(seq.position(1.9), [0.1, 0, 0])
    np.testing.assert_allclose(seq.position(2.5), c.position(2.5))
    assert seq.orientation(0.0) is None


@pytest.mark.parametrize("build, word", [
    (lambda: Circle((0, 0, 0), 0.1, (1, 0, 0), (1, 1, 0), 1.0), "orthogonal"),
    (lambda: Circle((0, 0, 0), -0.1, (1, 0, 0), (0, 1, 0), 1.0), "radius_m"),
    (lambda: Hold((0, 0)), "three"),
    (lambda: Hold((0, 0, 0), orientation=(0, 0, 0, 0)), "quaternion"),
    (lambda: Sequence((Hold((0, 0, 0)),), (1.0,)), "switch"),
])
def test_bad_input_is_refused_by_name(build, word):
    with pytest.raises(ParameterError, match=word):
        build()
