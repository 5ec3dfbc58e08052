"""Full-order observers, thesis eq. (6.3) and Appendix B.4: pole placement, Kalman, and the
current estimator on the exactly sampled plant."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import pytest
from scipy import signal

from forcekit import ParameterError
from forcekit.control import (
    ComplianceController,
    ObserverComplianceController,
    butterworth_observer,
    butterworth_poles,
    kalman_observer,
    lqr_design,
    place_observer,
)
from forcekit.simulation import replay, simulate


@dataclass
class _Plant:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray


def test_butterworth_poles_of_polybutt_4_110():
    p = butterworth_poles(4, 110.0)
    assert p.shape == (4,)
    np.testing.assert_allclose(np.abs(p), 110.0, rtol=1e-12)
    assert np.all(p.real < 0)
    # analog Butterworth of order 4: angles pi/8 and 3 pi/8 from the negative real axis
    angles = np.sort(np.abs(np.angle(-p)))
    np.testing.assert_allclose(angles, [math.pi / 8, math.pi / 8, 3 * math.pi / 8, 3 * math.pi / 8], atol=1e-12)
    # conjugate pairs
    np.testing.assert_allclose(np.sort_complex(p), np.sort_complex(np.conj(p)), atol=1e-12)
    # and they are the roots of the normalised Butterworth polynomial scaled by 110
    b = [1, 2.6131259297527527, 3.4142135623730949, 2.6131259297527527, 1]
    np.testing.assert_allclose(np.sort_complex(np.roots(b) * 110), np.sort_complex(p), rtol=1e-9)


@pytest.mark.parametrize("order", [1, 2, 3, 5])
def test_butterworth_poles_other_orders(order):
    p = butterworth_poles(order, 2.0)
    np.testing.assert_allclose(np.abs(p), 2.0, rtol=1e-12)
    assert np.all(p.real < 0) and p.size == order


def test_place_observer_puts_the_poles(preset):
    poles = butterworth_poles(4, 110.0)
    o = place_observer(preset, poles)
    eig = np.linalg.eigvals(preset.A - np.outer(o.Ko, preset.C))
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(poles), rtol=1e-8)
    np.testing.assert_allclose(o.poles, np.sort_complex(poles), rtol=1e-8)
    real = place_observer(preset, [-30.0, -40.0, -50.0, -60.0])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(preset.A - np.outer(real.Ko, preset.C)).real),
                               [-60, -50, -40, -30], rtol=1e-8)


def test_butterworth_observer_is_appendix_b4(preset):
    o = butterworth_observer(preset, 110)
    assert o.method == "butterworth" and o.Ts == 0.005
    np.testing.assert_allclose(o.poles, butterworth_poles(4, 110), rtol=1e-8)


def test_discrete_poles_are_exp_of_the_continuous(preset):
    for Ts in (0.005, 0.001, 0.02):
        o = butterworth_observer(preset, 110, Ts=Ts)
        np.testing.assert_allclose(np.sort_complex(o.discrete_poles), np.sort_complex(np.exp(o.poles * Ts)),
                                   rtol=1e-9)


def test_sampled_plant_is_scipy_zoh(preset):
    """Phi, Gu are the plant (A, B) sampled with the command held (not the observer ODE)."""
    for Ts in (0.005, 0.001):
        o = butterworth_observer(preset, 110, Ts=Ts)
        Ad, Bd, *_ = signal.cont2discrete((preset.A, preset.B.reshape(4, 1), np.eye(4), np.zeros((4, 1))), Ts,
                                          method="zoh")
        np.testing.assert_allclose(o.Phi, Ad, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(o.Gu, Bd[:, 0], rtol=1e-10, atol=1e-13)
        np.testing.assert_array_equal(o.Gf, 0.0)  # the thesis' observer: no force input
        assert o.lever_arm == 0.0


def test_force_input_is_the_zoh_of_the_load_column(preset):
    g = 0.006
    o = butterworth_observer(preset, 110, lever_arm=g)
    Ad, Bd, *_ = signal.cont2discrete((preset.A, np.column_stack([preset.B, g * preset.B_load]), np.eye(4),
                                       np.zeros((4, 2))), o.Ts, method="zoh")
    np.testing.assert_allclose(o.Phi, Ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(o.Gu, Bd[:, 0], rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(o.Gf, Bd[:, 1], rtol=1e-10, atol=1e-15)
    assert o.lever_arm == g and np.abs(o.Gf).max() > 0
    # the force input changes neither the continuous design nor the gain
    o0 = butterworth_observer(preset, 110)
    np.testing.assert_array_equal(o.Ko, o0.Ko)
    np.testing.assert_array_equal(o.Kc, o0.Kc)


def test_current_estimator_gain_places_the_error_dynamics(preset):
    """eig((I - Kc C) Phi) = exp(poles Ts), computed here from Phi and Kc afresh."""
    o = butterworth_observer(preset, 110)
    M = (np.eye(4) - np.outer(o.Kc, preset.C)) @ o.Phi
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(M)), np.sort_complex(np.exp(o.poles * o.Ts)),
                               rtol=1e-9)
    np.testing.assert_allclose(np.poly(M), np.real(np.poly(np.exp(o.poles * o.Ts))), rtol=1e-9, atol=1e-12)


def _run_observer(o, run, xh0):
    """The current estimator stepped beside a simulated run: its estimate at every sample."""
    y, u = run.position_measured, run.u
    xh = xh0 + o.Kc * (y[0] - xh0[0])
    out = [xh]
    for k in range(1, run.t.size):
        xbar = o.Phi @ xh + o.Gu * u[k - 1] + o.Gf * run.force_measured[k - 1]  # predict
        xh = xbar + o.Kc * (y[k] - xbar[0])  # correct with this sample
        out.append(xh)
    return np.array(out)


def _error_matrix(o):
    """(I - Kc C) Phi, C = [1, 0, 0, 0]: the estimation error's one-sample map."""
    return (np.eye(4) - np.outer(o.Kc, [1.0, 0.0, 0.0, 0.0])) @ o.Phi


def _error_dynamics(o, e0, n):
    M = _error_matrix(o)
    e = np.empty((n, 4))
    e[0] = e0
    for k in range(1, n):
        e[k] = M @ e[k - 1]
    return e


def _samples_to(o, fraction):
    """Samples after which ||M^k|| <= fraction, implied by the discrete poles: the slowest
    modulus rho and the eigenvector basis V give ||M^k|| <= cond(V) rho^k."""
    z, V = np.linalg.eig(_error_matrix(o))
    rho = np.abs(z).max()
    return rho, math.ceil(math.log(fraction / np.linalg.cond(V)) / math.log(rho))


def test_estimation_error_decays_with_the_discrete_poles(preset):
    """No load torque on the plant: the error obeys e_k = (I - Kc C) Phi e_{k-1} exactly,
    whatever the motion, and dies at the rate of the slowest pole exp(p Ts)."""
    ctrl = ComplianceController(K=0.2, D=0.02)
    run = simulate(preset, ctrl, duration=3.0, reference=1.0)
    assert np.abs(run.x[:, 1]).max() > 3.0  # the joint moves fast
    o = butterworth_observer(preset, 110, Ts=ctrl.Ts)
    xh = _run_observer(o, run, np.array([0.5, 2.0, -0.5, -1.0]))  # wrong; the plant starts at 0
    err = xh - run.x
    e_ref = _error_dynamics(o, err[0], run.t.size)
    np.testing.assert_allclose(err, e_ref, rtol=0, atol=1e-12)
    size = np.linalg.norm(err, axis=1) / np.linalg.norm(err[0])
    rho, n_bound = _samples_to(o, 1e-10)
    assert rho == pytest.approx(math.exp(-110 * math.sin(math.pi / 8) * o.Ts), rel=1e-9)
    n_reached = int(np.argmax(size < 1e-10))
    assert 0 < n_reached <= n_bound  # about 116 samples; the bound is 143
    assert np.all(size[n_bound:] < 1e-10)
    # the decay rate is the slowest pole's: log ||e_k|| has slope log rho (the fast pair,
    # |z| = 0.60, has died out by k = 40; the slow pair's rotation, arg z = 0.51 rad a
    # sample, wobbles log ||e_k|| about the line by a few per cent)
    k = np.arange(40, 121)
    assert np.polyfit(k, np.log(size[k]), 1)[0] == pytest.approx(math.log(rho), rel=1e-2)


def test_estimate_from_the_true_state_stays_exact(preset):
    """The exact sampled model: started on the true state the estimate never leaves it,
    while the joint swings at several rad/s (no half-sample lag of a held y)."""
    ctrl = ComplianceController(K=0.2, D=0.02)
    run = simulate(preset, ctrl, duration=3.0, reference=1.0, x0=[0.2, 0.0, 0.2, 0.0])
    o = butterworth_observer(preset, 110, Ts=ctrl.Ts)
    err = _run_observer(o, run, run.x[0]) - run.x
    scale = np.abs(run.x).max()
    assert np.abs(run.x[:, 1]).max() > 2.0
    assert np.abs(err).max() < 1e-12 * scale


@pytest.mark.parametrize("x0", [[0.3, 2.0, 0.1, -1.0], [0.2, 0.0, 0.2, 0.0]], ids=["wrong-start", "at-rest"])
def test_observer_law_estimate_follows_the_error_dynamics(preset, x0):
    """The compiled law's own observer (replayed): its first estimate is [y0, 0, y0, 0];
    from there the error obeys the designed discrete dynamics; zero if the plant starts at rest."""
    o = butterworth_observer(preset, 110)
    ctrl = ObserverComplianceController(lqr_design(preset, K=5, D=1), o)
    run = simulate(preset, ctrl, duration=3.0, reference=1.0, x0=x0)
    states, u = replay(ctrl, run)
    np.testing.assert_allclose(u, run.u[:-1], rtol=1e-12, atol=1e-15)
    xh = states[:, :4]
    np.testing.assert_array_equal(xh[0], [x0[0], 0.0, x0[0], 0.0])
    err = xh - run.x[:-1]
    e_ref = _error_dynamics(o, err[0], err.shape[0])
    np.testing.assert_allclose(err, e_ref, rtol=0, atol=1e-12)
    if x0[1] == 0.0:
        assert np.abs(err).max() < 1e-12 * np.abs(run.x).max()
    else:
        _, n_bound = _samples_to(o, 1e-10)
        assert np.linalg.norm(err[n_bound]) < 1e-10 * np.linalg.norm(err[0])


@pytest.mark.parametrize("q, r", [(1.0, 1e-8), (1e-2, 1e-6), (10.0, 1e-9)])
def test_kalman_gain_matches_python_control(preset, q, r):
    o = kalman_observer(preset, q, r)
    G = preset.B.reshape(4, 1)
    Lk, P, E = control.lqe(preset.A, G, preset.C.reshape(1, 4), q, r)
    np.testing.assert_allclose(o.Ko, np.asarray(Lk).ravel(), rtol=1e-7)
    np.testing.assert_allclose(np.sort_complex(o.poles), np.sort_complex(E), rtol=1e-7)
    assert o.method == "kalman"


def test_kalman_with_its_own_noise_input(preset):
    Gw = np.array([0.0, 0.0, 0.0, 1.0])  # noise on the arm
    o = kalman_observer(preset, 5.0, 1e-8, process_input=Gw)
    Lk, _, _ = control.lqe(preset.A, Gw.reshape(4, 1), preset.C.reshape(1, 4), 5.0, 1e-8)
    np.testing.assert_allclose(o.Ko, np.asarray(Lk).ravel(), rtol=1e-7)


@pytest.mark.parametrize("poles, match", [
    ([1.0, -2, -3, -4], "open left half-plane"),
    ([0.0, -2, -3, -4], "open left half-plane"),
    ([-1.0, -2, -3], "expected 4 finite poles"),
    ([-1.0, -2, -3, -4, -5], "expected 4 finite poles"),
    ([math.nan, -2, -3, -4], "expected 4 finite poles"),
    ([-1 + 1j * math.inf, -1 - 1j * math.inf, -3, -4], "expected 4 finite poles"),
])
def test_bad_poles(preset, poles, match):
    with pytest.raises(ParameterError, match=match):
        place_observer(preset, poles)


REPEATED = {"fourfold": [-10.0, -10, -10, -10], "double": [-10.0, -10, -20, -30],
            "double-pair": [-50 + 40j, -50 - 40j, -50 + 40j, -50 - 40j]}


@pytest.mark.parametrize("name", list(REPEATED))
def test_repeated_poles_are_placed(preset, name):
    """python-control's place refuses repeated poles; the Ackermann fallback places them.
    (A repeated eigenvalue moves by eps^(1/m) under rounding, so compare polynomials.)"""
    poles = REPEATED[name]
    o = place_observer(preset, poles)
    want = np.real(np.poly(poles))
    np.testing.assert_allclose(np.poly(preset.A - np.outer(o.Ko, preset.C)), want, rtol=1e-8,
                               atol=1e-8 * np.abs(want).max())
    np.testing.assert_allclose(np.poly(o.poles), want, rtol=1e-8, atol=1e-8 * np.abs(want).max())
    assert np.all(np.abs(o.discrete_poles) < 1)
    assert np.all(np.isfinite(o.Kc))


@pytest.mark.parametrize("name", ["fourfold", "double", "double-pair"])
def test_repeated_poles_map_exactly_to_the_discrete_error_dynamics(preset, name):
    poles = REPEATED[name]
    o = place_observer(preset, poles)
    want_d = np.real(np.poly(np.exp(np.asarray(poles, complex) * o.Ts)))
    np.testing.assert_allclose(np.poly(_error_matrix(o)), want_d, rtol=0, atol=1e-10)


def test_unpaired_complex_poles_raise_a_parameter_error(preset):
    try:
        o = place_observer(preset, [-1 + 1j, -2, -3, -4])
    except ParameterError as e:
        assert "poles" in str(e)
        return
    pytest.fail(f"no error; poles placed: {o.poles}")


def test_pathological_sampling_raises_a_parameter_error(preset):
    w = np.abs(np.linalg.eigvals(preset.A).imag).max()
    try:
        o = butterworth_observer(preset, 110, Ts=math.pi / w)
    except ParameterError:
        return
    pytest.fail(f"no error; |Kc| = {np.abs(o.Kc).max():.3g}")


def test_unobservable_model():
    # the motor position does not see the decoupled second mass
    plant = _Plant(A=np.array([[0, 1, 0, 0], [-4, -1, 0, 0], [0, 0, 0, 1], [0, 0, -9, -1.0]]),
                   B=np.array([0, 1.0, 0, 0]), C=np.array([1.0, 0, 0, 0]))
    with pytest.raises(ParameterError, match=r"not observable .*rank 2 < 4"):
        place_observer(plant, [-1, -2, -3, -4])
    with pytest.raises(ParameterError, match="not observable"):
        kalman_observer(plant, 1.0, 1.0)


@pytest.mark.parametrize("kw, match", [
    (dict(process_noise=0.0, measurement_noise=1.0), "process_noise = 0.0"),
    (dict(process_noise=1.0, measurement_noise=-1e-9), "measurement_noise"),
    (dict(process_noise=math.nan, measurement_noise=1.0), "process_noise = nan"),
    (dict(process_noise=1.0, measurement_noise=1.0, Ts=0.0), "Ts = 0.0"),
])
def test_bad_kalman_arguments(preset, kw, match):
    with pytest.raises(ParameterError, match=match):
        kalman_observer(preset, **kw)


@pytest.mark.parametrize("call, match", [
    (lambda m: butterworth_observer(m, radius=-110), "radius = -110"),
    (lambda m: butterworth_observer(m, 110, order=3), "order = 3"),
    (lambda m: butterworth_poles(0, 110), "order = 0"),
    (lambda m: butterworth_poles(2.5, 110), "order = 2.5"),
    (lambda m: place_observer(m, [-1, -2, -3, -4], Ts=-1.0), "Ts = -1.0"),
])
def test_bad_butterworth_arguments(preset, call, match):
    with pytest.raises(ParameterError, match=match):
        call(preset)
