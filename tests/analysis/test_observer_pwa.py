"""The observer-based loop (6.8) with contact as a piecewise affine system, certified."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit.analysis import certify, observer_impedance_pwa
from forcekit.control import butterworth_observer, lqr_design


@pytest.fixture(scope="module")
def loop(preset):
    fb = lqr_design(preset, K=15, D=1, R=1000)
    return observer_impedance_pwa(preset, fb, butterworth_observer(preset, 110), k=5.0, xc=-3.0, xr=0.0)


def test_stationary_point_is_5_6_in_the_analysis_model(preset, loop):
    # sec. 6.3: with c = (l1 + l3)/K and the force not acting on the arm,
    # x_inf = (K xr + k xc)/(K + k) = -0.75 rad
    assert "x3 = -0.75" in loop.description
    contact = [c for c in loop.cells if c.label == "contact"][0]
    np.testing.assert_allclose(contact.a, 0.0, atol=1e-12)  # the equilibrium lies in the contact cell


def test_both_cells_hurwitz_and_certified(loop):
    for cell in loop.cells:
        assert np.all(np.linalg.eigvals(cell.A).real < 0)
    cert = certify(loop, method="piecewise")
    assert cert.status == "certified" and cert.verification.passed


def test_too_much_force_feedback_is_never_certified(preset):
    # a force scaling far above the Popov limit makes the contact cell unstable
    fb = lqr_design(preset, K=40, D=1, R=1000)
    loop = observer_impedance_pwa(preset, fb, butterworth_observer(preset, 110), k=5.0, xc=-3.0,
                                  xr=0.0, force_scaling=5.0)
    contact = [c for c in loop.cells if c.label == "contact"][0]
    assert np.any(np.linalg.eigvals(contact.A).real > 0)
    for method in ("quadratic", "piecewise"):
        assert certify(loop, method=method).status != "certified"
