"""ARMAX by the prediction-error method: exact recovery, agreement with an independent
least-squares solver (Hypothesis), the stability of C, speed, bad input, the thesis'
Appendix B.1 experiment on simulated PRBS data of the preset (4.7), and the DaISy
flexible robot arm (measured)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal
from scipy.optimize import least_squares

import forcekit
from forcekit import ParameterError
from forcekit.identification import ARMAX, ARX, IODataset, NotFittedError, fit_percent
from forcekit.identification._armax import stabilize_polynomial
from forcekit.identification._arx import _regressors
from forcekit.models import irb2000_joint1

A_TRUE = np.poly([0.9, 0.6 + 0.3j, 0.6 - 0.3j]).real
B_TRUE = np.array([0.0, 1.0, 0.5, -0.3])
C_TRUE = np.poly([-0.5, 0.7]).real                       # 1 - 0.2 q^-1 - 0.35 q^-2


def data_dir() -> Path:
    env = os.environ.get("FORCEKIT_DATA")
    if env:
        return Path(env)
    return Path(forcekit.__file__).resolve().parents[2] / ".." / "shared" / "data"


def armax_data(N=3000, noise=0.0, seed=1, C=C_TRUE, Ts=0.01):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(N)
    y = signal.lfilter(B_TRUE, A_TRUE, u) + signal.lfilter(C, A_TRUE, noise * rng.standard_normal(N))
    return IODataset(u, y, Ts)


def prediction_errors(theta, y, u, na, nb, nc, nk):
    """The criterion written out directly: e = (A y - B u(t-nk)) / C from t0 = max(na, nk+nb-1)."""
    A = np.r_[1.0, theta[:na]]
    B = np.r_[np.zeros(nk), theta[na:na + nb]]
    C = np.r_[1.0, theta[na + nb:]]
    t0 = max(na, nk + nb - 1)
    v = signal.lfilter(A, [1.0], y) - signal.lfilter(B, [1.0], u)
    return signal.lfilter([1.0], C, v[t0:])


def test_noise_free_data_give_a_and_b():
    """Without noise every C gives zero prediction error, so only A and B are determined:
    they come out to rounding; C stays at its start."""
    m = ARMAX(3, 3, 2, 1).fit(armax_data())
    np.testing.assert_allclose(m.A_, A_TRUE, atol=1e-10)
    np.testing.assert_allclose(m.B_, B_TRUE, atol=1e-10)
    assert m.converged_ and m.noise_variance_ < 1e-24
    assert len(m.C_) == 3 and m.param_names[-2:] == ("c1", "c2")


def test_noisy_data_recover_all_three_polynomials_within_their_std():
    m = ARMAX(3, 3, 2, 1).fit(armax_data(N=20000, noise=0.3, seed=2))
    truth = np.r_[A_TRUE[1:], B_TRUE[1:], C_TRUE[1:]]
    assert m.converged_
    z = (m.params_ - truth) / m.std_
    assert np.all(np.abs(z) < 4), z
    assert m.std_.max() < 0.02
    assert m.noise_variance_ == pytest.approx(0.09, rel=0.05)
    assert np.all(np.abs(np.roots(m.C_)) < 1)
    # ARX ignores the coloured noise: biased, and worse in one-step prediction
    val = armax_data(N=5000, noise=0.3, seed=3)
    arx = ARX(3, 3, 1).fit(armax_data(N=20000, noise=0.3, seed=2))
    assert np.max(np.abs(arx.params_ - truth[:6])) > 5 * np.max(m.std_[:6])
    assert m.fit_percent(val) > arx.fit_percent(val)


def test_gradient_by_filtering_matches_finite_differences():
    d = armax_data(N=600, noise=0.3, seed=4)
    m = ARMAX(3, 3, 2, 1)
    u, y = d.u[:, 0], d.y[:, 0]
    Phi = _regressors(y, u, 3, 3, 1, 3)
    theta = np.r_[A_TRUE[1:], B_TRUE[1:], 0.3, -0.2]
    e = m._errors(theta, y[3:], Phi)
    np.testing.assert_allclose(e, prediction_errors(theta, y, u, 3, 3, 2, 1), atol=1e-12)
    J = m._jacobian(theta, e, Phi)
    for i in range(len(theta)):
        h = 1e-6
        dp, dm = theta.copy(), theta.copy()
        dp[i] += h
        dm[i] -= h
        fd = (prediction_errors(dp, y, u, 3, 3, 2, 1) - prediction_errors(dm, y, u, 3, 3, 2, 1)) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, atol=1e-7 * np.abs(fd).max())


def _random_poly(rng, n, rmax):
    roots: list[complex] = []
    while len(roots) < n:
        if n - len(roots) >= 2 and rng.random() < 0.5:
            r = rng.uniform(0.2, rmax) * np.exp(1j * rng.uniform(0.2, 2.8))
            roots += [r, np.conj(r)]
        else:
            roots.append(rng.uniform(-rmax, rmax))
    return np.real(np.poly(roots)) if n else np.array([1.0])


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), na=st.integers(1, 3), nb=st.integers(1, 3),
       nc=st.integers(1, 2), nk=st.integers(0, 2))
def test_agrees_with_scipy_least_squares_on_random_stable_systems(seed, na, nb, nc, nk):
    """An independent solution of the same criterion: MINPACK's Levenberg-Marquardt
    (scipy.optimize.least_squares, finite-difference Jacobian) started at the truth."""
    rng = np.random.default_rng(seed)
    A, C = _random_poly(rng, na, 0.9), _random_poly(rng, nc, 0.8)
    b = rng.uniform(-1, 1, nb)
    b[0] = np.copysign(max(abs(b[0]), 0.3), b[0])
    B = np.r_[np.zeros(nk), b]
    N = 1500
    u = rng.standard_normal(N)
    y = signal.lfilter(B, A, u) + signal.lfilter(C, A, rng.uniform(0.05, 0.5) * rng.standard_normal(N))
    m = ARMAX(na, nb, nc, nk, tol=1e-10).fit(IODataset(u, y, 1.0))
    ref = least_squares(prediction_errors, np.r_[A[1:], b, C[1:]], args=(y, u, na, nb, nc, nk),
                        method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    V_ours = float(np.sum(prediction_errors(m.params_, y, u, na, nb, nc, nk) ** 2))
    V_ref = 2 * ref.cost
    assert V_ours <= V_ref * (1 + 1e-9)
    np.testing.assert_allclose(m.params_, ref.x, atol=1e-6 + 1e-3 * m.std_.min())
    assert V_ours / (N - m._t0) == pytest.approx(m.loss_, rel=1e-12)


def test_c_is_kept_stable_by_reflecting_its_roots():
    """Noise through C = 1 + 2.5 q^-1 + q^-2 (roots -2 and -0.5): the same spectrum as
    C' = (1 + 0.5 q^-1)^2 with 4 times the variance; the predictor needs C'."""
    c_out = np.poly([-2.0, -0.5]).real
    m = ARMAX(3, 3, 2, 1).fit(armax_data(N=20000, noise=0.2, seed=5, C=c_out))
    assert np.all(np.abs(np.roots(m.C_)) < 1)
    np.testing.assert_allclose(m.C_, np.poly([-0.5, -0.5]).real, atol=0.03)
    assert m.noise_variance_ == pytest.approx(4 * 0.04, rel=0.05)
    np.testing.assert_allclose(m.A_, A_TRUE, atol=0.02)


def test_stabilize_polynomial():
    np.testing.assert_allclose(stabilize_polynomial(np.poly([2.0, 0.5])), np.poly([0.5, 0.5]))
    np.testing.assert_allclose(stabilize_polynomial(np.poly([1.25j, -1.25j])).real,
                               np.poly([0.8j, -0.8j]).real)
    on = stabilize_polynomial(np.poly([1.0, 0.3]))
    assert np.max(np.abs(np.roots(on))) == pytest.approx(0.9999)
    inside = np.poly([0.3, -0.7])
    np.testing.assert_array_equal(stabilize_polynomial(inside), inside)


def test_nc_zero_is_the_arx_estimate():
    d = armax_data(N=1000, noise=0.2, seed=6)
    np.testing.assert_allclose(ARMAX(3, 3, 0, 1).fit(d).params_, ARX(3, 3, 1).fit(d).params_,
                               rtol=1e-10)


def test_ten_thousand_samples_converge():
    """Two cases: data of a true ARMAX model (the start is nearly the optimum) and the
    preset (4.7) under PRBS, 100 s at 10 ms, where [4 2 2 1] needs many iterations.
    (Their speed is measured in benchmarks/bench_identification.py.)"""
    d = armax_data(N=10000, noise=0.3, seed=7)
    m = ARMAX(4, 4, 2, 1).fit(d)
    model = irb2000_joint1()
    sysd = signal.cont2discrete((model.A, model.B.reshape(4, 1), model.C.reshape(1, 4),
                                 np.zeros((1, 1))), 0.005, method="zoh")
    b, a = signal.ss2tf(*sysd[:4])
    u = np.repeat(0.6 * (2.0 * signal.max_len_seq(12)[0] - 1.0), 5)[:20000]
    y = signal.lfilter(b[0], a, u) + 1e-3 * np.random.default_rng(8).standard_normal(u.size)
    prbs = IODataset(u, y, 0.005).decimate(2).detrend("constant").detrend("linear")
    assert prbs.N == 10000
    hard = ARMAX(4, 2, 2, 1).fit(prbs)
    assert m.converged_ and hard.converged_ and hard.n_iter_ > 10


def test_unfitted_bad_settings_and_bad_data():
    with pytest.raises(NotFittedError, match="not fitted"):
        ARMAX(2, 2, 1).simulate(np.zeros(5))
    for kwargs, needle in (({"nc": -1}, "ARMAX.nc"), ({"max_iter": -1}, "max_iter"),
                           ({"tol": 0.0}, "ARMAX.tol"), ({"tol": 2}, "ARMAX.tol")):
        with pytest.raises(ParameterError, match=needle):
            ARMAX(**{"na": 2, "nb": 2, "nc": 1, **kwargs})
    with pytest.raises(ParameterError, match=r"12 samples are too few for orders \[4, 4, 4, 1\]"):
        ARMAX(4, 4, 4, 1).fit(armax_data(N=12))
    const = IODataset(np.full(300, 0.5), np.random.default_rng(0).standard_normal(300), 0.01)
    with pytest.raises(ParameterError, match="rank deficient: condition number"):
        ARMAX(2, 2, 1, 1).fit(const)
    short = armax_data(N=400, noise=0.1)
    m = ARMAX(2, 2, 1, 1, max_iter=0).fit(short)
    assert m.n_iter_ == 0 and not m.converged_
    np.testing.assert_array_equal(m.params_, m.initial_params_)


# --- the thesis' experiment (Appendix B.1) on simulated data of the preset (4.7) -----------

@pytest.fixture(scope="module")
def prbs_experiment():
    """PRBS +-0.6 Nm, clock 25 ms, 25 s, into the preset (4.7) ZOH-discretised at 5 ms;
    output noise 1e-3 rad; then as Appendix B.1: to 10 ms (here anti-aliased),
    dtrend(z) and dtrend(z, 1), estimation z(300:1400), validation z(1401:2500)."""
    model = irb2000_joint1()
    sys = signal.cont2discrete((model.A, model.B.reshape(4, 1), model.C.reshape(1, 4),
                                np.zeros((1, 1))), 0.005, method="zoh")
    chips = signal.max_len_seq(10)[0]                       # 1023 chips of 25 ms
    u = np.repeat(0.6 * (2.0 * chips - 1.0), 5)[:5000]
    _, y, _ = signal.dlsim((*sys[:4], 0.005), u)
    y = y[:, 0] + 1e-3 * np.random.default_rng(47).standard_normal(5000)
    dec = IODataset(u, y, 0.005).decimate(2)                  # scipy.signal.decimate, zero phase
    z = dec.detrend("constant").detrend("linear")
    return {"raw": dec, "est": z.window(299, 1400), "val": z.window(1400, 2500)}


def test_appendix_b1_armax_4221_predicts_validation_data(prbs_experiment):
    """One-step prediction fit >= 90 % on validation, as required -- but the output is an
    integrating position: the naive predictor yhat(t) = y(t-1) already scores ~98.7 %,
    so the criterion alone says little.  The ARMAX error is ~7 % of the naive one.

    Simulation fit on the same (detrended) validation data is poor, ~14 %: not the
    estimate's fault -- the exact preset model simulates the detrended data no better
    (~2 %): removing a linear trend from the *input* feeds a ramp into the integrator
    (a parabola in the output) that no initial state removes.  The structure [4 2 2 1]
    is also too small: two B coefficients cannot place the anti-resonance zero pair
    (wz ~ 92 rad/s), which [4 4 2 1] does (simulation fit ~98 % on mean-removed data).
    """
    est, val = prbs_experiment["est"], prbs_experiment["val"]
    assert (est.N, val.N, est.Ts) == (1101, 1100, 0.01)
    m = ARMAX(4, 2, 2, 1).fit(est)
    assert m.converged_
    pred = m.fit_percent(val, "prediction")
    sim = m.fit_percent(val, "simulation")
    sim0 = m.fit_percent(val, "simulation", initial="zero")
    yv = val.y[:, 0]
    naive = fit_percent(yv[1:], yv[:-1])
    e_model = yv[m._t0:] - m.predict(val)[m._t0:]
    ratio = np.linalg.norm(e_model) / np.linalg.norm(np.diff(yv)[m._t0 - 1:])
    print(f"ARMAX [4 2 2 1], validation: prediction fit {pred:.2f} %, simulation fit {sim:.2f} % "
          f"(estimated initial state; {sim0:.2f} % from rest); naive y(t-1) predictor {naive:.2f} %; "
          f"||e_model|| / ||e_naive|| = {ratio:.3f}; {m.n_iter_} iterations")
    assert pred >= 90
    assert ratio < 0.2                                        # far better than the integrator alone
    # the resonance of (4.7): wp ~ 141 rad/s; the poles of the ARMAX model in s = log(z)/h
    s = np.log(m.poles_.astype(complex)) / 0.01
    assert np.max(np.abs(s)) == pytest.approx(141, rel=0.1)
    assert -60 < sim < 60                                    # reported, see the docstring


def test_detrending_not_the_estimator_limits_simulation(prbs_experiment):
    """The diagnosis in the previous test, checked: the exact discretised preset simulates
    the detrended validation data badly, the mean-removed data well; ARMAX [4 4 2 1]
    on mean-removed data simulates well too."""
    import control

    G = control.ss2tf(control.c2d(irb2000_joint1().to_statespace(), 0.01, "zoh"))
    num, den = np.asarray(G.num[0][0]), np.asarray(G.den[0][0])
    exact = ARX(4, 4, 1)
    exact._set_params(np.r_[den[1:] / den[0], num[-4:] / den[0]], np.zeros((8, 8)), 0.0, 0.01)
    detrended = prbs_experiment["val"]
    mean_removed = prbs_experiment["raw"].detrend("constant")
    assert exact.fit_percent(detrended, "simulation") < 30
    assert exact.fit_percent(mean_removed.window(1400, 2500), "simulation") > 95
    m = ARMAX(4, 4, 2, 1).fit(mean_removed.window(299, 1400))
    sim = m.fit_percent(mean_removed.window(1400, 2500), "simulation")
    print(f"ARMAX [4 4 2 1] on mean-removed data: validation simulation fit {sim:.2f} %")
    assert sim > 90


# --- measured data: DaISy 96-009, flexible robot arm -------------------------------

def test_robot_arm_armax_validation_fit():
    """First half estimation, second half validation.  A search over na in {2, 4, 6, 8},
    nb in {na-1, na, na+1}, nc in {1, 2, na}, nk in {0, 1} by validation simulation fit
    put the best models at order 6-8 (97.0-97.6 %); [4 4 2 1] reaches ~20 % and
    second-order models below 20 %: three lightly damped modes are needed.  We take
    [8 8 2 1] and require a validation simulation fit above 90 %."""
    path = data_dir() / "daisy" / "robot_arm.dat"
    if not path.is_file():
        pytest.skip(f"measured data file {path} is not present")
    data = IODataset.from_text(path, columns=(0, 1), Ts=1.0)
    est, val = data.split(512)
    m = ARMAX(8, 8, 2, 1).fit(est)
    sim, pred = m.fit_percent(val, "simulation"), m.fit_percent(val, "prediction")
    low = ARMAX(2, 2, 1, 1).fit(est).fit_percent(val, "simulation")
    print(f"robot arm ARMAX [8 8 2 1]: validation fit simulation {sim:.2f} %, prediction "
          f"{pred:.2f} %, {m.n_iter_} iterations; [2 2 1 1] simulation {low:.1f} %")
    assert m.converged_
    assert sim > 90 and low < 30 and pred > 99
    assert np.all(np.abs(m.poles_) < 1) and np.all(np.abs(np.roots(m.C_)) < 1)
