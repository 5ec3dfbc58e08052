"""Contact spring (5.1) and sensor models (7.1)-(7.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.models import ContactSpring, ForceSensor, PositionSensor


def test_one_sided_spring_eq_5_1():
    c = ContactSpring(k=5.0)
    np.testing.assert_array_equal(c.force([6.0, 7.0, 8.5], [0.0, 0.0, 0.0], 7.0), [0.0, 0.0, 7.5])


def test_damped_surface_never_pulls():
    c = ContactSpring(k=5.0, damping=2.0)
    assert c.force(7.1, -10.0, 7.0) == 0.0  # separating faster than the spring pushes
    assert c.force(7.1, 1.0, 7.0) == pytest.approx(0.5 + 2.0)


def test_resolver_ripple_eq_7_2():
    s = PositionSensor(ripple=((2, 0.01, 0.4),))
    q = np.linspace(0, 6, 50)
    np.testing.assert_allclose(s.measure(q), q + 0.01 * np.sin(2 * q + 0.4))


def test_quantisation_and_seeded_noise():
    s = PositionSensor(noise_std=0.1, resolution=0.01, seed=3)
    n1, n2 = s.noise(1000), PositionSensor(noise_std=0.1, seed=3).noise(1000)
    np.testing.assert_array_equal(n1, n2)
    assert np.std(n1) == pytest.approx(0.1, rel=0.1)
    qm = s.measure(np.zeros(1000), n1)
    np.testing.assert_allclose(qm / 0.01, np.round(qm / 0.01), atol=1e-9)


def test_force_sensor_pole():
    assert ForceSensor(time_constant=0.4).pole(0.005) == pytest.approx(math.exp(-0.005 / 0.4))
    assert ForceSensor().pole(0.005) == 0.0


@pytest.mark.parametrize("make, match", [
    (lambda: ContactSpring(k=5.0, damping=-1.0), r"ContactSpring\.damping = -1\.0"),
    (lambda: ContactSpring(k=5.0, lever_arm=math.nan), r"ContactSpring\.lever_arm"),
    (lambda: PositionSensor(noise_std=-0.1), r"PositionSensor\.noise_std"),
    (lambda: PositionSensor(ripple=((0, 0.1, 0.0),)), r"ripple\[0\]"),
    (lambda: ForceSensor(time_constant=-1.0), r"ForceSensor\.time_constant"),
])
def test_bad_models(make, match):
    with pytest.raises(ParameterError, match=match):
        make()
