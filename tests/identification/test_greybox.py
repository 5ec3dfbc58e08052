"""Grey-box continuous-time PEM of the two-mass joint.

Henriksson 2000, sec. 4.4 and Appendix B.2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from forcekit import ParameterError
from forcekit.identification import (IODataset, NotFittedError, TwoMassPEM, open_loop_response,
                                     sample_two_mass, simulate_two_mass, thesis_prbs)
from forcekit.models import PhysicalParameters, TwoMassJoint

PHYSICAL = ("J1", "J2", "k", "d", "D1", "D2")
TRANSFER = ("K", "T", "zz", "wz", "zp", "wp")


@pytest.fixture(scope="module")
def plant(preset):
    # (4.7) is not physically consistent; this joint has the same transfer function
    return TwoMassJoint.from_transfer_parameters(preset.transfer_parameters())


@pytest.fixture(scope="module")
def clean(plant):
    return open_loop_response(plant, thesis_prbs(seed=1))


@pytest.fixture(scope="module")
def noisy(plant):
    return open_loop_response(plant, thesis_prbs(seed=1), noise_std=5e-4, seed=2)


@pytest.fixture(scope="module")
def validation(plant):
    return open_loop_response(plant, thesis_prbs(seed=7), noise_std=5e-4, seed=9)


@pytest.fixture(scope="module")
def start(plant):
    # a start 3-8 % off, as read off the experiments (see test_initial.py)
    p = plant.physical()
    return PhysicalParameters(J1=p.J1 * 1.03, J2=p.J2 * 0.96, k=p.k * 1.02, d=p.d * 0.92,
                              D1=p.D1 * 1.08, D2=p.D2 * 0.95)


@pytest.fixture(scope="module")
def noisy_fit(noisy, start):
    return TwoMassPEM(initial=start).fit(noisy)


def errors(model: TwoMassJoint, plant: TwoMassJoint) -> dict[str, float]:
    tp, te = plant.physical(), model.physical()
    out = {n: getattr(te, n) / getattr(tp, n) - 1 for n in PHYSICAL}
    fp, fe = plant.transfer_parameters(), model.transfer_parameters()
    out.update({n: getattr(fe, n) / getattr(fp, n) - 1 for n in TRANSFER})
    return out


def test_exact_sampling_matches_scipy_expm(preset):
    Phi, Gam = sample_two_mass(preset, 0.005)
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = preset.A, preset.B
    E = linalg.expm(M * 0.005)
    np.testing.assert_allclose(Phi, E[:4, :4], atol=1e-11)
    np.testing.assert_allclose(Gam, E[:4, 4], rtol=1e-10)


def test_transfer_function_simulation_matches_the_state_recursion(plant, clean):
    # two implementations: lfilter on the sampled transfer function vs the
    # state recursion of open_loop_response
    y = simulate_two_mass(plant, clean.Ts, clean.u[:, 0])
    np.testing.assert_allclose(y, clean.y[:, 0], atol=1e-8 * np.ptp(y))
    x0 = [0.3, 1.0, -0.2, 0.5]
    ref = open_loop_response(plant, thesis_prbs(seed=1), x0=x0)
    np.testing.assert_allclose(simulate_two_mass(plant, clean.Ts, clean.u[:, 0], x0=x0),
                               ref.y[:, 0], atol=1e-8 * np.ptp(ref.y))


def test_noise_free_recovery_within_0_1_percent(clean, start, plant):
    pem = TwoMassPEM(initial=start).fit(clean)
    err = errors(pem.model_, plant)
    assert max(abs(e) for e in err.values()) < 1e-3, err
    assert pem.model_.is_consistent()
    assert pem.fit_percent(clean) > 99.99
    assert pem.converged_ and pem.jacobian_rank_ == 6


def test_noisy_recovery_within_2_percent_and_std_is_honest(noisy_fit, plant, validation):
    pem = noisy_fit
    err = errors(pem.model_, plant)
    assert max(abs(e) for e in err.values()) < 0.02, err
    tp = plant.physical()
    for n in PHYSICAL:
        s = pem.std_[n]
        assert 0 < s < 0.01 * abs(pem.params_[n])
        assert abs(pem.params_[n] - getattr(tp, n)) < 5 * s, n          # errors of a few sigma
    assert pem.covariance_.shape == (6, 6)
    np.testing.assert_allclose(np.sqrt(np.diag(pem.covariance_)), [pem.std_[n] for n in PHYSICAL])
    assert pem.noise_variance_ == pytest.approx(5e-4 ** 2, rel=0.1)
    assert pem.fit_percent(validation) >= 90
    assert pem.fit_percent(validation, initial_state="zero") >= 90
    assert set(pem.relative_std_) == set(PHYSICAL)
    assert "J1" in pem.report()


def test_start_values_are_read_off_the_data(noisy, plant):
    pem = TwoMassPEM().fit(noisy)                    # initial=None: frequency response + (4.6)
    err = errors(pem.model_, plant)
    assert max(abs(e) for e in err.values()) < 0.02, err
    assert set(pem.initial_params_) == set(PHYSICAL)


def test_seven_theta_form_is_not_identifiable(noisy, preset, plant):
    # the thesis' free seven thetas, started at (4.7): the transfer function is recovered,
    # the unidentifiable direction is left where the start put it (inconsistent)
    pem = TwoMassPEM(parameterisation="theta", initial=preset).fit(noisy)
    assert pem.jacobian_rank_ == 6 and pem.null_space_.shape == (1, 7)
    assert math.isfinite(pem.std_["th4"]) and math.isfinite(pem.std_["th7"])
    assert all(math.isinf(pem.std_[n]) for n in ("th2", "th3", "th5", "th6"))
    err = errors(TwoMassJoint.from_transfer_parameters(pem.model_.transfer_parameters()), plant)
    assert max(abs(err[n]) for n in TRANSFER) < 0.02
    assert not pem.model_.is_consistent(1e-3)


def test_initial_state_offset_is_estimated(plant):
    # the thesis' par(8): x0 = [par8, 0, par8, 0] is a constant offset of the angle
    data = open_loop_response(plant, thesis_prbs(seed=3), x0=[-25.0, 0.0, -25.0, 0.0],
                              noise_std=5e-4, seed=4)
    pem = TwoMassPEM(estimate_x0=True, initial=plant).fit(data)
    assert pem.params_["x0"] == pytest.approx(-25.0, abs=1e-3)
    assert pem.std_["x0"] < 1e-3
    np.testing.assert_allclose(pem.x0_, [pem.params_["x0"], 0, pem.params_["x0"], 0])
    assert pem.fit_percent(data, initial_state="fitted") > 99.9


def test_innovation_form_estimates_the_noise_ratio(plant):
    # torque disturbance w (std 0.05 Nm) held over each sample, position noise 5e-4 rad:
    # noise ratio var(w)/var(v) = 1e4
    rng = np.random.default_rng(5)
    exc = thesis_prbs(seed=1)
    Phi, Gam = sample_two_mass(plant, exc.Ts)
    w = 0.05 * rng.standard_normal(exc.N)
    x = np.zeros(4)
    y = np.empty(exc.N)
    for k in range(exc.N):
        y[k] = x[0]
        x = Phi @ x + Gam * (exc.u[k] + w[k])
    data = IODataset(exc.u, y + 5e-4 * rng.standard_normal(exc.N), exc.Ts)
    pem = TwoMassPEM(method="innovation", initial=plant).fit(data)
    assert pem.params_["noise_ratio"] == pytest.approx(1e4, rel=0.25)
    err = errors(pem.model_, plant)
    assert max(abs(err[n]) for n in PHYSICAL) < 0.05
    assert np.linalg.norm(pem.predictor_gain_) > 0
    assert pem.fit_percent(data, "prediction") > pem.fit_percent(data, "simulation")
    fixed = TwoMassPEM(method="innovation", noise_ratio=1e4, initial=plant).fit(data)
    assert "noise_ratio" not in fixed.params_ and fixed.noise_ratio_ == 1e4


def test_bounds_are_respected(noisy, start, plant):
    J1 = plant.physical().J1
    pem = TwoMassPEM(initial=start, bounds={"J1": (1.02 * J1, 1.1 * J1)}).fit(noisy)
    assert pem.params_["J1"] == pytest.approx(1.02 * J1, rel=1e-6)
    with pytest.raises(ParameterError, match="within its bounds"):
        TwoMassPEM(initial=start, bounds={"J1": (2 * J1, 3 * J1)}).fit(noisy)
    with pytest.raises(ParameterError, match="one of"):
        TwoMassPEM(bounds={"nosuch": (0, 1)})
    with pytest.raises(ParameterError, match=">= 0"):
        TwoMassPEM(bounds={"d": (-1, 1)})


def test_inconsistent_joint_as_start_for_the_physical_form(noisy, preset, plant):
    # (4.7) as start: replaced by the consistent joint with its transfer function
    pem = TwoMassPEM(initial=preset).fit(noisy)
    err = errors(pem.model_, plant)
    assert max(abs(e) for e in err.values()) < 0.02


def test_settings_and_data_are_validated(noisy, plant):
    for kwargs, match in ((dict(parameterisation="seven"), "parameterisation"),
                          (dict(method="arx"), "method"), (dict(estimate_x0=1), "estimate_x0"),
                          (dict(noise_ratio=1.0), "output-error"),
                          (dict(method="innovation", noise_ratio=-1.0), "noise_ratio"),
                          (dict(max_nfev=0), "max_nfev"), (dict(tol=2.0), "tol")):
        with pytest.raises(ParameterError, match=match):
            TwoMassPEM(**kwargs)
    with pytest.raises(NotFittedError):
        TwoMassPEM().fit_percent(noisy)
    two = IODataset(noisy.u, np.hstack([noisy.y, noisy.y]), noisy.Ts)
    with pytest.raises(ParameterError, match="output"):
        TwoMassPEM(initial=plant).fit(two)
    with pytest.raises(ParameterError, match="samples"):
        TwoMassPEM(initial=plant).fit(noisy.window(0, 30))
    with pytest.raises(ParameterError, match="missing"):
        TwoMassPEM(initial={"J1": 1.0}).fit(noisy)
    with pytest.raises(ParameterError, match="initial"):
        TwoMassPEM(initial="thesis").fit(noisy)


def test_theta_form_converges_from_the_thesis_appendix_b2_start(noisy, plant):
    # Appendix B.2: par = [-10000 0 -10 100 -10 0 10000 -25] (x0 = [par8, 0, par8, 0]);
    # th4 starts 7 times too small, yet the transfer function is found
    par = [-10000, 0, -10, 100, -10, 0, 10000]
    pem = TwoMassPEM(parameterisation="theta", estimate_x0=True,
                     initial={**{f"th{i + 1}": v for i, v in enumerate(par)}, "x0": -25.0})
    pem.fit(noisy)
    assert set(pem.params_) == {*(f"th{i}" for i in range(1, 8)), "x0"}
    assert pem.jacobian_rank_ == 7                      # 8 parameters, one null direction
    err = errors(TwoMassJoint.from_transfer_parameters(pem.model_.transfer_parameters()), plant)
    assert max(abs(err[n]) for n in TRANSFER) < 0.02
    assert pem.params_["x0"] == pytest.approx(0.0, abs=1e-4)
