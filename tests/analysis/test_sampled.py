"""The sampled loop: the discrete PWA map against the simulator, and its certificates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import DivergenceError, ParameterError
from forcekit.analysis import (certify_sampled, certify_sampled_law, impedance_contact_loop,
                               sampled_contact_loop, sampled_k_limit, spectral_radius_limit)
from forcekit.analysis._sampled import (NOT_PIECEWISE_AFFINE, _check_lmis, _cell_data, _cells_geometry,
                                        initial_loop_state, iterate_loop)
from forcekit.control import (ImpedanceController, ObserverImpedanceController, butterworth_observer,
                              lqr_design)
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.simulation import simulate

MODEL = irb2000_joint1()
XC, XR = 7.0, 10.0


def _thesis_pi(velocity="true"):
    return ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, velocity=velocity)


def _observer_law():
    return ObserverImpedanceController(lqr_design(MODEL, 40.0, 1.0, 1000.0, 0.01, 0.01),
                                       butterworth_observer(MODEL, Ts=0.005))


LAWS = [_thesis_pi(), _thesis_pi("derivative"), ImpedanceController(K=5.0, D=1.0, Kc=0.02),
        ImpedanceController(K=5.0, D=1.0, Kc=0.02, velocity="true"), _observer_law()]


@pytest.mark.parametrize("law", LAWS, ids=lambda law: f"{type(law).__name__}-{getattr(law, 'velocity', '')}"
                         f"-{getattr(law, 'Ti', '')}")
@pytest.mark.parametrize("k", [5.0, 60.0])
def test_discrete_loop_equals_the_simulated_law_step_by_step(law, k):
    loop = sampled_contact_loop(law, MODEL, surface=XC, reference=XR)
    run = simulate(MODEL, law, duration=2.0, reference=XR, contact=ContactSpring.measuring_only(k=k), surface=XC)
    Z = iterate_loop(loop, initial_loop_state(law, loop, None, XR), len(run.t) - 1, k)
    scale = np.abs(run.x).max()
    assert run.force.max() > 0          # the arm reached the surface: both cells were visited
    assert np.abs(Z[:, :4] - run.x).max() <= 1e-9 * scale


def test_lever_arm_is_not_piecewise_affine():
    with pytest.raises(ParameterError, match="lever_arm = 0.006"):
        sampled_contact_loop(_thesis_pi(), MODEL, surface=XC, reference=XR, lever_arm=0.006)
    cert = certify_sampled_law(_thesis_pi(), MODEL, surface=XC, reference=XR, lever_arm=0.006, k=5.0)
    assert cert.status == "not certified" and cert.reason == NOT_PIECEWISE_AFFINE


def test_bad_arguments_are_refused():
    loop = sampled_contact_loop(_thesis_pi(), MODEL, surface=XC, reference=XR)
    with pytest.raises(ParameterError, match="exactly one"):
        certify_sampled(loop, k=5.0, k_range=(1.0, 5.0))
    with pytest.raises(ParameterError, match="method"):
        certify_sampled(loop, k=5.0, method="cubic")
    continuous = impedance_contact_loop(MODEL, controller="pi", Kc=0.02, K=5.0, D=1.0, xc=XC, xr=XR, Ti=2.0)
    with pytest.raises(ParameterError, match="continuous"):
        certify_sampled(continuous, k=5.0)


@pytest.mark.parametrize("method", ["piecewise", "quadratic"])
def test_thesis_pi_example_sampled_is_certified_and_V_decreases_from_rest(method):
    law = _thesis_pi()
    loop = sampled_contact_loop(law, MODEL, surface=XC, reference=XR)
    cert = certify_sampled(loop, k=5.0, method=method)
    assert cert.certified, cert.reason
    assert cert.verification.passed and cert.verification.max_relative_increase < 0
    assert all(entry["passed"] for entry in cert.verification.lmi.values())
    # V along the implemented loop from rest (Fig 5.4's start): strictly decreasing
    Z = iterate_loop(loop, initial_loop_state(law, loop, None, XR), 1500, 5.0)
    V = cert.value_at(Z, 5.0)
    assert np.all(np.diff(V) < 0)


def test_box_certificate_holds_inside_and_is_checked_there():
    loop = sampled_contact_loop(_thesis_pi(), MODEL, surface=XC, reference=XR)
    cert = certify_sampled(loop, k_range=(1.0, 20.0), interior_samples=3)
    assert cert.certified, cert.reason
    inside = [p for p in cert.verification.points if 1.0 < p[0] < 20.0]
    assert len(inside) >= 3
    # the verification is not a formality: a wrong P fails it
    geometry = _cells_geometry(cert.system)
    data = _cell_data(loop.normalized(10.0))
    wrong = tuple(-P for P in cert.P)
    ok = _check_lmis(geometry, data, "piecewise", np.ones(loop.n), wrong, {}, loop.sampling_period,
                     "k=10", 1e-9)[1]
    assert not ok


def test_past_the_spectral_radius_limit_never_certified():
    loop = sampled_contact_loop(_thesis_pi(), MODEL, surface=XC, reference=XR)
    limit = spectral_radius_limit(loop)
    assert 100.0 < limit < 1e4
    rho = lambda k: np.abs(np.linalg.eigvals(loop.contact_matrix(k))).max()  # noqa: E731
    assert rho(limit * 0.999) < 1.0 <= rho(limit * 1.001)
    for k in (limit * 1.01, limit * 3.0):
        assert not certify_sampled(loop, k=k).certified
    assert not certify_sampled(loop, k_range=(1.0, limit * 1.01)).certified


def test_k_limit_lies_below_the_spectral_limit():
    loop = sampled_contact_loop(ImpedanceController(K=5.0, D=1.0, Kc=0.02, velocity="true"), MODEL,
                                surface=XC, reference=XR)
    res = sampled_k_limit(loop, k_min=1.0, k_max=5e3, rtol=0.2, method="quadratic", trajectories=4,
                          converges=lambda ks: np.array([_converges(loop, None, k) for k in ks]), grid=12)
    assert res.certificate is not None and res.certificate.certified
    assert res.certificate.k_range == (1.0, res.certified_kmax)
    assert 1.0 <= res.certified_kmax < res.spectral_limit
    assert res.simulated_limit is not None and res.certified_kmax < res.simulated_limit


def _converges(loop, law, k, steps=3000) -> bool:
    z0 = np.zeros(loop.n) if law is None else initial_loop_state(law, loop, None, XR)
    Z = iterate_loop(loop, z0, steps, k)
    if not np.all(np.isfinite(Z)) or np.abs(Z).max() > 1e6:
        return False
    err = np.abs(Z[:, 2] - loop.equilibrium(k)[2])
    return bool(err[-steps // 5:].max() < 0.5 * err[: steps // 5].max())


def test_property_no_sampled_certificate_where_simulation_diverges():
    """Seeded random laws and stiffnesses: a certificate implies the simulated loop converges."""
    rng = np.random.default_rng(13)
    certified = 0
    for trial in range(30):
        Ti = math.inf if rng.random() < 0.4 else float(rng.uniform(0.3, 5.0))
        law = ImpedanceController(K=float(rng.uniform(1, 60)), D=float(rng.uniform(0.1, 5)),
                                  Kc=float(10 ** rng.uniform(-2.5, -0.7)), Ti=Ti,
                                  velocity="true" if rng.random() < 0.5 else "derivative")
        k = float(10 ** rng.uniform(0, 3.5))
        loop = sampled_contact_loop(law, MODEL, surface=XC, reference=XR)
        try:
            cert = certify_sampled(loop, k=k, method="quadratic" if trial % 2 else "piecewise",
                                   trajectories=4, trajectory_steps=150, interior_samples=0)
        except ParameterError:          # the rest point on the surface: nothing to certify
            continue
        if not cert.certified:
            continue
        certified += 1
        try:
            run = simulate(MODEL, law, duration=8.0, reference=XR, contact=ContactSpring.measuring_only(k=k),
                           surface=XC, divergence_limit=1e4)
        except DivergenceError:
            pytest.fail(f"certified but diverged: {law}, k = {k:g}")
        err = np.abs(run.x[:, 2] - loop.equilibrium(k)[2])
        n = len(err) // 5
        assert err[-n:].max() < err[:n].max(), f"certified but not converging: {law}, k = {k:g}"
    assert certified >= 5           # the test exercises certificates, not only refusals
