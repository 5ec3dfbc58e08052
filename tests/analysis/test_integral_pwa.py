"""The integral-action observer law with contact as a piecewise affine system, certified."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.analysis import (
    certify,
    integral_impedance_loop,
    observer_integral_impedance_pwa,
)
from forcekit.control import (
    ObserverIntegralImpedanceController,
    butterworth_observer,
    load_observer,
    lqr_design,
)
from forcekit.models import ContactSpring
from forcekit.simulation import replay, simulate

FIG_6_3 = dict(k=5.0, xc=-3.0, xr=0.0)     # sec. 6.3
LEVER_ARM = 0.006                           # m, as the scenarios (fig5.4.toml)


@pytest.fixture(scope="module")
def designs(preset):
    return lqr_design(preset, K=15, D=1, R=1000), load_observer(preset, 110)


@pytest.fixture(scope="module")
def loop(preset, designs):
    return observer_integral_impedance_pwa(preset, *designs, lever_arm=LEVER_ARM, **FIG_6_3)


def _cell(system, label):
    return next(c for c in system.cells if c.label == label)


@pytest.mark.parametrize("lever_arm", [0.0, LEVER_ARM, 0.05])
def test_stationary_point_is_the_designed_one_for_any_lever_arm(preset, designs, lever_arm):
    # (5.5)-(5.6) with K = 15, k = 5: x_inf = (K xr + k xc)/(K + k) = -0.75 rad; the load
    # state takes up the torque g F on the arm, so g does not move it
    system = observer_integral_impedance_pwa(preset, *designs, lever_arm=lever_arm, **FIG_6_3)
    assert "x3 = -0.75;" in system.description + ";"
    np.testing.assert_allclose(_cell(system, "contact").a, 0.0, atol=1e-12)
    m = integral_impedance_loop(preset, *designs, xr=0.0, lever_arm=lever_arm)
    M, a = m.cell(5.0, -3.0, contact=True)
    z = np.linalg.solve(M, -a)
    assert z[2] == pytest.approx(-0.75, abs=1e-12)
    assert z[8] == pytest.approx(lever_arm * 11.25, abs=1e-12)    # the estimated load g F_inf


def test_free_cell_separates_into_feedback_and_observer_poles(preset, designs, loop):
    fb, ob = designs
    want = np.concatenate([np.linalg.eigvals(preset.A - np.outer(preset.B, fb.L)), ob.poles])
    got = np.linalg.eigvals(_cell(loop, "no contact").A)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-8, atol=1e-8)


def test_structure_is_free_matrix_plus_k_force_column_times_position_row(preset, designs, loop):
    m = integral_impedance_loop(preset, *designs, xr=0.0, lever_arm=LEVER_ARM)
    np.testing.assert_array_equal(m.position_row, np.eye(9)[2])
    np.testing.assert_allclose(_cell(loop, "no contact").A, m.A_free, atol=0)
    np.testing.assert_allclose(_cell(loop, "contact").A, m.A_free + 5.0 * np.outer(m.force_input, m.position_row),
                               rtol=1e-15, atol=1e-12)
    # the force enters the plant through g B_load and the law's -c F (motor), not the load state
    c = designs[0].c
    np.testing.assert_allclose(m.force_input[:4], LEVER_ARM * preset.B_load - c * preset.B, atol=1e-15)
    assert m.force_input[8] == 0.0


def test_the_implemented_loop_rests_at_the_pwa_origin(preset, designs, loop):
    # two implementations: the compiled discrete law (sampled observer, kernel) and the
    # continuous matrices written here must share the rest point [x, xhat, dhat]
    fb, ob = designs
    law = ObserverIntegralImpedanceController(fb, ob, torque_limit=0.6)
    run = simulate(preset, law, duration=6.0, reference=0.0, contact=ContactSpring(k=5.0, lever_arm=LEVER_ARM),
                   surface=-3.0, x0=[-3.5, 0.0, -3.5, 0.0])
    states, _ = replay(law, run)
    z_sim = np.concatenate([run.x[-2], law.estimate(states[-1])])
    m = integral_impedance_loop(preset, fb, ob, xr=0.0, lever_arm=LEVER_ARM)
    M, a = m.cell(5.0, -3.0, contact=True)
    z_eq = np.linalg.solve(M, -a)
    np.testing.assert_allclose(z_sim, z_eq, rtol=0, atol=1e-6 * np.abs(z_eq).max())


def test_certified_at_fig_6_3_and_verified(loop):
    for cell in loop.cells:
        assert np.all(np.linalg.eigvals(cell.A).real < 0)
    cert = certify(loop, method="piecewise")
    assert cert.status == "certified" and cert.verification.passed


def test_too_much_force_feedback_is_never_certified(preset, designs):
    system = observer_integral_impedance_pwa(preset, *designs, lever_arm=LEVER_ARM, force_scaling=5.0,
                                             **FIG_6_3)
    assert np.any(np.linalg.eigvals(_cell(system, "contact").A).real > 0)
    for method in ("quadratic", "piecewise"):
        assert certify(system, method=method).status != "certified"


def test_refuses_the_four_state_observer(preset, designs):
    with pytest.raises(ParameterError, match="expected a LoadObserverDesign"):
        observer_integral_impedance_pwa(preset, designs[0], butterworth_observer(preset, 110), **FIG_6_3)
