"""A law's run-time parameters: names, units, safe ranges, and the law with new values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import (ComplianceController, DirectForceController, ImpedanceController,
                              ObserverComplianceController, ObserverDirectForceController,
                              ObserverImpedanceController, ObserverIntegralImpedanceController,
                              Tunable, butterworth_observer, load_observer, lqr_design)
from forcekit.models import irb2000_joint1


@pytest.fixture(scope="module")
def designs():
    joint = irb2000_joint1()
    return joint, lqr_design(joint, K=40, D=1), butterworth_observer(joint, 110)


def test_impedance_law_lists_its_gains_with_units_and_ranges():
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0)
    t = law.tunable()
    assert list(t) == ["K", "D", "Kc", "Ti"]
    assert isinstance(t["K"], Tunable) and t["K"].unit == "N/rad" and t["K"].value == 5.0
    assert t["Ti"].low == law.Ts and t["Ti"].contains(math.inf)       # inf: P control
    assert not t["K"].contains(0.0) and t["D"].contains(0.0)


def test_with_parameters_returns_a_new_validated_law_and_keeps_the_old():
    law = ImpedanceController(K=5.0, D=1.0, Ti=2.0, torque_limit=0.6)
    new = law.with_parameters(K=60.0, Ti=math.inf)
    assert (new.K, new.Ti, new.torque_limit) == (60.0, math.inf, 0.6) and law.K == 5.0
    assert not new.is_pi


@pytest.mark.parametrize("values, words", [
    ({"Q": 1.0}, ["no run-time parameter 'Q'", "K (N/rad)", "D (N s/rad)", "Kc (Nm/N)", "Ti (s)"]),
    ({"K": -1.0}, ["K = -1.0", "0 < K < inf N/rad"]),
    ({"Ti": 0.001}, ["Ti = 0.001", "0.005 <= Ti <= inf s"]),
    ({"D": math.nan}, ["D = nan", "0 <= D < inf"]),
    ({"K": "60"}, ["K = '60'", "expected a real number"]),
])
def test_bad_values_are_refused_naming_the_range_or_the_tunable_names(values, words):
    with pytest.raises(ParameterError) as err:
        ImpedanceController(K=5.0, D=1.0).with_parameters(**values)
    for word in words:
        assert word in str(err.value)


def test_chapter_5_laws_other_than_impedance():
    assert list(ComplianceController(K=0.2, D=0.02).tunable()) == ["K", "D"]
    df = DirectForceController(0.2, 0.1, 1.0, 0.05)
    assert set(df.tunable()) == {"force_gain", "force_integral_time", "position_gain", "velocity_gain"}
    assert df.with_parameters(force_gain=0.4).force_gain == 0.4


def test_observer_law_change_of_K_is_a_new_lqr_design(designs):
    joint, fb, ob = designs
    law = ObserverImpedanceController(fb, ob, torque_limit=0.6)
    t = law.tunable()
    assert t["K"].value == 40.0 and "LQR" in t["K"].redesign
    new = law.with_parameters(K=60.0)
    expected = lqr_design(joint, K=60, D=1)
    np.testing.assert_allclose(new.feedback.L, expected.L, rtol=1e-12)
    assert new.c == pytest.approx(expected.c, rel=1e-12) and new.torque_limit == 0.6
    assert new.observer is ob and law.feedback is fb                    # the observer kept


def test_observer_laws_all_list_K_and_D(designs):
    joint, fb, ob = designs
    for law in (ObserverComplianceController(fb, ob), ObserverDirectForceController(fb, ob),
                ObserverIntegralImpedanceController(fb, load_observer(joint, 110))):
        assert {"K", "D"} <= set(law.tunable())
        new = law.with_parameters(D=2.0)
        assert new.feedback.D == 2.0 and type(new) is type(law)
    force = ObserverDirectForceController(fb, ob).with_parameters(K=20.0)
    assert force.reference_gain_value == pytest.approx(lqr_design(joint, K=20, D=1).lr, rel=1e-12)


def test_step_packed_with_the_law_s_own_parameters_equals_step():
    law = ImpedanceController(K=5.0, D=1.0, Ti=2.0)
    m = np.zeros(8)
    m[1], m[2], m[3] = 0.1, 2.0, 1.0
    a, b = law.initial_state(0.0, 1.0), law.initial_state(0.0, 1.0)
    for _ in range(3):
        assert law.step_packed(law.parameters(), a, m) == law.step(b, m)
    np.testing.assert_array_equal(a, b)
