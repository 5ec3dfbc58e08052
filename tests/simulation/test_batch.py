"""Batch mode: every row equals a single run; failures are reported per row."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import ComplianceController, ImpedanceController
from forcekit.simulation import STATUS_NAMES, simulate, simulate_batch

PI = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6)


def test_rows_equal_single_runs(preset, screen):
    K = np.array([0.5, 1.0, 5.0, 9.0])
    D = np.array([0.2, 1.0, 1.0, 3.0])
    b = simulate_batch(preset, PI, params={"K": K, "D": D}, duration=3.0, reference=10.0,
                       contact=screen, surface=7.0, record=True)
    for i in range(K.size):
        r = simulate(preset, dataclasses.replace(PI, K=K[i], D=D[i]), duration=3.0, reference=10.0,
                     contact=screen, surface=7.0)
        np.testing.assert_array_equal(b.final_state[i], r.x[-1])
        np.testing.assert_array_equal(b.signals["x"][i], r.x)
        assert b.final_force[i] == pytest.approx(r.force[-1], abs=1e-12)
        assert b.max_force[i] == pytest.approx(r.force.max(), abs=1e-12)
        assert b.switches[i] == len(r.events)


def test_rows_equal_single_runs_with_friction(preset, screen):
    from forcekit.models import JointFriction

    fr = JointFriction(coulomb=0.1, static=0.3, viscous=1e-4)     # Fig 7.3's levels
    K = np.array([1.0, 5.0, 9.0])
    k = np.array([2.0, 5.0, 20.0])
    b = simulate_batch(preset, PI, params={"K": K, "k": k}, duration=3.0, reference=10.0,
                       contact=screen, surface=7.0, record=True, friction=fr)
    for i in range(K.size):
        r = simulate(preset, dataclasses.replace(PI, K=K[i]), duration=3.0, reference=10.0,
                     contact=dataclasses.replace(screen, k=k[i]), surface=7.0, friction=fr)
        np.testing.assert_array_equal(b.signals["x"][i], r.x)
        assert np.any(r.x[1:, 1] == 0)                       # the motor sticks somewhere


def test_contact_and_surface_sweep(preset, screen):
    k = np.array([1.0, 5.0, 20.0])
    xc = np.array([6.0, 7.0, 8.0])
    b = simulate_batch(preset, PI, params={"k": k, "xc": xc}, duration=20.0, reference=10.0,
                       contact=screen)
    # eq. (5.6): x_inf = (K xr + k xc) / (K + k) (load torque shifts it by < 0.1 %)
    x_inf = (5.0 * 10.0 + k * xc) / (5.0 + k)
    np.testing.assert_allclose(b.final_state[:, 2], x_inf, rtol=2e-3)
    assert np.all(b.ok)


def test_diverging_rows_are_reported_not_raised(preset, screen):
    b = simulate_batch(preset, ImpedanceController(K=5, D=1), params={"Kc": [0.02, 100.0]},
                       duration=5.0, reference=10.0, contact=screen, surface=7.0)
    assert [STATUS_NAMES[s] for s in b.status] == ["ok", "diverged"]
    assert np.isnan(b.final_state[1]).all() and b.t_end[1] < 5.0
    assert len(b) == 2 and set(b.columns()) >= {"Kc", "final_phi2_rad", "status"}


def test_compliance_controller_batch(preset, screen):
    ctrl = ComplianceController(K=0.1, D=0.01, torque_limit=1.0)
    b = simulate_batch(preset, ctrl, params={"K": [0.05, 0.1, 0.2]}, duration=10.0,
                       reference=10.0, contact=screen, surface=7.0)
    # stiffer servo, larger force: strictly increasing
    assert np.all(np.diff(b.final_force) > 0)


@pytest.mark.parametrize("params, match", [
    ({"nosuch": [1.0]}, "nosuch"),
    ({"K": [1.0, -1.0]}, "K"),
    ({"K": [1.0, np.nan]}, "finite"),
    ({"K": [1.0, 2.0], "D": [1.0, 2.0, 3.0]}, "broadcast"),
    ({}, "non-empty"),
    ({"k": [0.0, 1.0]}, "k"),
])
def test_bad_params(preset, screen, params, match):
    with pytest.raises(ParameterError, match=match):
        simulate_batch(preset, PI, params=params, duration=1.0, reference=10.0,
                       contact=screen, surface=7.0)
