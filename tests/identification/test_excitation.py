"""Excitation signals and the open-loop response.

* amplitude and rate limits, exact levels, seed reproducibility;
* the PRBS spectrum against the analytic spectrum of a held binary signal
  (the thesis' 20 Hz dominating frequency, sec. 4.2);
* multisine crest factor and line spectrum (Schroeder 1970);
* chirps against :func:`scipy.signal.chirp`;
* the open-loop response against ``control.forced_response`` on the same
  zero-order-hold model, against ``solve_ivp`` and against the velocity gain
  K T wz^2 / wp^2 of (4.4).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from forcekit import ParameterError, SamplingError
from forcekit.control import ComplianceController
from forcekit.identification import (
    Excitation,
    IODataset,
    Samples,
    chirp,
    multisine,
    open_loop_response,
    prbs,
    ramp,
    sinusoid,
    step,
    thesis_prbs,
)
from forcekit.signals import Table
from forcekit.simulation import simulate


def held_binary_spectrum(f, Ts, m):
    """Spectrum of white +-1 bits held for m samples, normalised to 1 at f = 0."""
    x = np.pi * np.asarray(f) * Ts
    with np.errstate(invalid="ignore", divide="ignore"):
        s = (np.sin(m * x) / (m * np.sin(x))) ** 2
    return np.where(x == 0, 1.0, s)


# ----------------------------------------------------------------------- PRBS
def test_thesis_prbs_settings_and_levels():
    e = thesis_prbs()
    assert (e.N, e.Ts, e.duration) == (5000, 0.005, pytest.approx(25.0))
    assert e.settings["clock_period"] == pytest.approx(0.025)      # 1 / (2 * 20 Hz)
    assert e.settings["clock_samples"] == 5
    assert set(np.unique(e.u)) == {-0.6, 0.6} and e.peak == 0.6    # exactly +-0.6 Nm
    switches = np.flatnonzero(np.diff(e.u)) + 1
    assert np.all(switches % 5 == 0)                               # only on clock edges
    assert e.hold == "zoh" and e.crest_factor == pytest.approx(1.0, abs=0.01)
    with pytest.raises(TypeError):
        e.settings["seed"] = 3


def test_prbs_spectrum_matches_the_dominating_frequency():
    e = thesis_prbs(seed=4)
    f, P = scipy.signal.periodogram(e.u - e.u.mean(), fs=1 / e.Ts)
    theory = held_binary_spectrum(f, e.Ts, 5)

    def band(lo, hi, spec):
        sel = (f >= lo) & (f <= hi)
        return spec[sel].mean()

    low, low_th = band(0.5, 4, P), band(0.5, 4, theory)
    # at f_d = 20 Hz the spectrum has fallen to about 4/pi^2 of its low-frequency level
    ratio = band(19, 21, P) / low
    assert ratio == pytest.approx(band(19, 21, theory) / low_th, rel=0.1)
    assert ratio == pytest.approx(4 / np.pi ** 2, rel=0.1)
    # first zero at 2 f_d = 40 Hz; the half-power edge just below f_d
    assert band(39.5, 40.5, P) / low < 0.01
    smooth = np.convolve(P, np.ones(51) / 51, mode="same")
    edge = f[np.argmax(smooth < 0.5 * low)]
    assert edge == pytest.approx(f[np.argmax(theory < 0.5)], abs=1.5)
    assert 16.0 < edge < 20.0
    # power below f_d and below 2 f_d
    for fc, share in ((20.0, 0.78), (40.0, 0.916)):
        assert P[f <= fc].sum() / P.sum() == pytest.approx(share, abs=0.02)
    # the switching (per-sample change) has its spectral peak at f_d
    fd, Pd = scipy.signal.periodogram(np.diff(e.u), fs=1 / e.Ts)
    Pd_s = np.convolve(Pd, np.ones(41) / 41, mode="same")
    sel = fd <= 40
    assert fd[sel][np.argmax(Pd_s[sel])] == pytest.approx(20.0, abs=1.0)


def test_prbs_mls_is_balanced_over_a_period():
    e = prbs(127 * 0.01, 0.01, amplitude=1.0, nbits=7, seed=3)    # one full period
    assert e.settings["sequence_period"] == pytest.approx(1.27)
    assert np.sum(e.u > 0) == 64 and np.sum(e.u < 0) == 63
    # a maximum-length sequence has a two-valued circular autocorrelation
    r = np.array([np.dot(e.u, np.roll(e.u, k)) for k in range(1, 127)])
    np.testing.assert_allclose(r, -1.0)


def test_prbs_seed_reproducibility():
    a = prbs(5.0, 0.005, amplitude=0.6, dominating_frequency=20, seed=7)
    b = prbs(5.0, 0.005, amplitude=0.6, dominating_frequency=20, seed=7)
    c = prbs(5.0, 0.005, amplitude=0.6, dominating_frequency=20, seed=8)
    np.testing.assert_array_equal(a.u, b.u)
    assert not np.array_equal(a.u, c.u)
    g1 = prbs(5.0, 0.005, amplitude=1.0, method="random", seed=np.random.default_rng(1))
    g2 = prbs(5.0, 0.005, amplitude=1.0, method="random", seed=np.random.default_rng(1))
    np.testing.assert_array_equal(g1.u, g2.u)
    assert g1.settings["seed"] is None and a.settings["seed"] == 7


@settings(max_examples=30, deadline=None)
@given(amplitude=st.floats(0.01, 10), offset=st.floats(-5, 5), m=st.integers(1, 8),
       seed=st.integers(0, 2 ** 31), method=st.sampled_from(["mls", "random"]))
def test_prbs_levels_are_exact(amplitude, offset, m, seed, method):
    e = prbs(2.0, 0.01, amplitude=amplitude, clock_period=m * 0.01, offset=offset,
             method=method, seed=seed)
    assert set(np.unique(e.u)) <= {offset - amplitude, offset + amplitude}
    assert e.max_rate <= 2 * amplitude / 0.01 * (1 + 1e-12)
    runs = np.flatnonzero(np.diff(e.u)) + 1
    assert np.all(runs % m == 0)


def test_prbs_limits_and_bad_settings():
    kw = dict(duration=1.0, Ts=0.005, amplitude=0.6)
    prbs(**kw, limit=0.6, rate_limit=2 * 0.6 / 0.005)              # exactly at the limits
    with pytest.raises(ParameterError, match="beyond limit = 0.5"):
        prbs(**kw, limit=0.5)
    with pytest.raises(ParameterError, match="beyond limit"):
        prbs(**kw, offset=0.1, limit=0.6)
    with pytest.raises(ParameterError, match="rate of 240/s beyond rate_limit = 100/s"):
        prbs(**kw, rate_limit=100.0)
    with pytest.raises(SamplingError, match="not a whole number of samples"):
        prbs(**kw, dominating_frequency=30.0)                     # Tc = 16.7 ms at 5 ms
    with pytest.raises(ParameterError, match="both given"):
        prbs(**kw, dominating_frequency=20.0, clock_period=0.025)
    with pytest.raises(SamplingError, match="duration"):
        prbs(1.0025001, 0.005, amplitude=1.0)
    with pytest.raises(ParameterError, match="amplitude"):
        prbs(1.0, 0.005, amplitude=-1.0)
    with pytest.raises(ParameterError, match="seed"):
        prbs(**kw, seed=-1)
    with pytest.raises(ParameterError, match="method"):
        prbs(**kw, method="gold")
    # the Nyquist frequency is the fastest dominating frequency: one sample per bit
    assert prbs(**kw, dominating_frequency=100.0).settings["clock_samples"] == 1


# ------------------------------------------------------- steps, ramps, sines
def test_step_and_its_rate():
    e = step(4.0, 0.005, amplitude=0.1, start=0.5)              # thesis Fig 4.2, about 0.1 Nm
    assert e.u[99] == 0.0 and e.u[100] == 0.1 and e.peak == 0.1
    assert e.settings["start_sample"] == 100
    with pytest.raises(ParameterError, match="rate_limit"):
        step(4.0, 0.005, amplitude=0.1, rate_limit=10.0)        # 0.1 in 5 ms = 20 /s
    step(4.0, 0.005, amplitude=0.1, rate_limit=20.0)
    with pytest.raises(ParameterError, match="limit"):
        step(4.0, 0.005, amplitude=-0.5, offset=-0.2, limit=0.6)


def test_ramp_saturates_and_respects_its_slope():
    e = ramp(2.0, 0.01, slope=-0.5, start=0.2, offset=0.1, amplitude=0.3)
    t = e.t
    want = 0.1 + np.clip(-0.5 * np.maximum(t - 0.2, 0), -0.3, 0.3)
    np.testing.assert_allclose(e.u, want, atol=1e-15)
    assert e.max_rate == pytest.approx(0.5) and e.u.min() == pytest.approx(-0.2)
    assert e.hold == "linear"
    with pytest.raises(ParameterError, match="slope"):
        ramp(2.0, 0.01, slope=2.0, rate_limit=1.0)
    with pytest.raises(ParameterError, match="limit"):
        ramp(2.0, 0.01, slope=1.0, limit=1.5)                   # reaches 1.99


def test_sinusoid_formula_and_limits():
    e = sinusoid(2.0, 0.005, amplitude=0.6, frequency=3.0, phase=0.4, offset=0.1)
    np.testing.assert_allclose(e.u, 0.1 + 0.6 * np.sin(2 * np.pi * 3 * e.t + 0.4), atol=1e-15)
    assert e.u.max() <= 0.7 and e.u.min() >= -0.5
    assert e.max_rate <= 2 * np.pi * 3 * 0.6
    with pytest.raises(ParameterError, match="rate_limit"):
        sinusoid(2.0, 0.005, amplitude=0.6, frequency=3.0, rate_limit=10.0)   # needs 11.3
    with pytest.raises(SamplingError, match="Nyquist"):
        sinusoid(2.0, 0.005, amplitude=1.0, frequency=100.0)


@pytest.mark.parametrize("method", ["linear", "logarithmic"])
def test_chirp_equals_scipy(method):
    e = chirp(10.0, 0.005, amplitude=0.5, f0=0.5, f1=40.0, method=method, phase=0.3)
    T = (e.N - 1) * e.Ts
    want = 0.5 * scipy.signal.chirp(e.t, 0.5, T, 40.0, method=method, phi=np.degrees(0.3) - 90)
    np.testing.assert_allclose(e.u, want, atol=1e-9)
    assert e.peak <= 0.5
    with pytest.raises(SamplingError, match="f1"):
        chirp(10.0, 0.005, amplitude=0.5, f0=1.0, f1=120.0)
    with pytest.raises(ParameterError, match="rate_limit"):
        chirp(10.0, 0.005, amplitude=0.5, f0=1.0, f1=40.0, rate_limit=50.0)


# ------------------------------------------------------------------ multisine
def test_multisine_schroeder_crest_factor_and_exact_peak():
    kw = dict(duration=10.0, Ts=0.005, amplitude=0.6, f_min=0.5, f_max=30.0)
    sch = multisine(**kw)
    rnd = multisine(**kw, phases="random", seed=2)
    zero = multisine(**kw, phases="zero")
    K = len(sch.settings["frequencies"])
    assert K == 296 and sch.settings["frequencies"][0] == pytest.approx(0.5)
    assert sch.crest_factor < 1.9 < rnd.crest_factor < zero.crest_factor
    assert zero.crest_factor == pytest.approx(math.sqrt(2 * K), rel=1e-9)
    for e in (sch, rnd, zero):
        assert e.peak == 0.6                                     # exactly the amplitude
    again = multisine(**kw, phases="random", seed=2)
    np.testing.assert_array_equal(again.u, rnd.u)


def test_multisine_line_spectrum_and_periodicity():
    e = multisine(4.0, 0.01, amplitude=1.0, f_min=2.0, f_max=10.0, period=1.0, offset=0.2)
    per = e.u[:100]
    np.testing.assert_allclose(e.u.reshape(4, 100), np.tile(per, (4, 1)), atol=1e-15)
    X = np.abs(np.fft.rfft(per - 0.2))
    lines = np.arange(2, 11)
    assert np.allclose(X[lines], X[lines][0], rtol=1e-9)       # flat amplitude spectrum
    others = np.delete(X, lines)
    assert others.max() < 1e-9 * X[lines].max()
    assert e.settings["frequencies"] == tuple(float(k) for k in lines)
    with pytest.raises(ParameterError, match="no harmonic"):
        multisine(1.0, 0.01, amplitude=1.0, f_min=0.2, f_max=0.5)
    with pytest.raises(ParameterError, match="f_max"):
        multisine(1.0, 0.01, amplitude=1.0, f_min=5.0, f_max=2.0)


# --------------------------------------------------- signals and the simulator
def test_samples_hold_and_table_interpolate():
    e = prbs(1.0, 0.1, amplitude=1.0, seed=1)
    s = e.as_signal()
    assert isinstance(s, Samples)
    np.testing.assert_array_equal(s.value(e.t), e.u)
    np.testing.assert_array_equal(s.value(e.t + 0.099), e.u)      # held until the next sample
    assert s.value(np.array([-1.0, 5.0])).tolist() == [e.u[0], e.u[-1]]
    assert not np.any(s.derivative(e.t))
    # 0.7 / 0.1 = 6.999...: a time on the grid still maps to its own sample
    assert s.index(np.array([0.7]))[0] == 7
    lin = sinusoid(1.0, 0.1, amplitude=1.0, frequency=1.0).as_signal()
    assert isinstance(lin, Table)
    assert e.as_signal("linear").value(np.array([0.05]))[0] == pytest.approx(e.u[:2].mean())
    with pytest.raises(ParameterError, match="hold"):
        e.as_signal("cubic")


def test_excitation_drives_the_simulator_as_reference(preset):
    ctrl = ComplianceController(K=0.5, D=0.02, Ts=0.005)
    for e in (prbs(2.0, 0.005, amplitude=1.0, clock_period=0.025, seed=3),
              sinusoid(2.0, 0.005, amplitude=1.0, frequency=2.0)):
        res = simulate(preset, ctrl, duration=e.duration, reference=e.as_signal())
        np.testing.assert_allclose(res.reference[:-1], e.u, atol=1e-12)
        assert res.reference[-1] == e.u[-1]


def test_excitation_value_checks():
    with pytest.raises(ParameterError, match="N >= 2"):
        Excitation([1.0], 0.1)
    with pytest.raises(ParameterError, match=r"u\[1\]"):
        Excitation([1.0, np.nan], 0.1)
    with pytest.raises(SamplingError, match="Ts"):
        Excitation([1.0, 2.0], 0.0)
    e = Excitation([1.0, 2.0, 3.0], 0.5, hold="linear")
    d = e.to_dataset([0.0, 1.0, 2.0])
    assert isinstance(d, IODataset) and d.Ts == 0.5


# ---------------------------------------------------------- open-loop response
def test_open_loop_response_matches_control_forced_response(preset):
    e = thesis_prbs(seed=1)
    d = open_loop_response(preset, e, e.Ts)
    sysd = control.c2d(preset.to_statespace(), e.Ts, "zoh")
    ref = control.forced_response(sysd, T=e.t, U=e.u)
    np.testing.assert_allclose(d.y[:, 0], np.ravel(ref.outputs), rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(d.u[:, 0], e.u)
    assert (d.input_names, d.output_names, d.input_units, d.output_units) == \
        (("tau",), ("phi1",), ("Nm",), ("rad",))


def test_open_loop_response_on_finer_and_coarser_grids(preset):
    e = prbs(2.0, 0.005, amplitude=0.6, dominating_frequency=20, seed=2)
    fine = open_loop_response(preset, e, 0.001)
    sysd = control.c2d(preset.to_statespace(), 0.001, "zoh")
    u_fine = np.repeat(e.u, 5)
    ref = control.forced_response(sysd, T=np.arange(u_fine.size) * 0.001, U=u_fine)
    np.testing.assert_allclose(fine.y[:, 0], np.ravel(ref.outputs), rtol=1e-8, atol=1e-9)
    coarse = open_loop_response(preset, e, 0.01)
    np.testing.assert_allclose(coarse.y[:, 0], fine.y[::10, 0], rtol=1e-8, atol=1e-9)
    assert (fine.N, coarse.N, coarse.Ts) == (2000, 200, 0.01)
    with pytest.raises(SamplingError, match="whole multiple"):
        open_loop_response(preset, e, 0.003)


def test_open_loop_response_matches_solve_ivp_with_held_input(preset):
    e = prbs(0.5, 0.005, amplitude=0.6, dominating_frequency=20, seed=5)
    x0 = [0.1, -2.0, 0.05, 1.0]
    d = open_loop_response(preset, e, x0=x0, C=np.eye(4))
    A, B = preset.A, preset.B
    x = np.array(x0)
    for k, uk in enumerate(e.u):
        np.testing.assert_allclose(d.y[k], x, rtol=1e-7, atol=1e-9)
        sol = solve_ivp(lambda t, z: A @ z + B * uk, (0, e.Ts), x, rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1]


def test_velocity_step_reaches_the_velocity_gain(preset):
    # thesis sec. 4.2: the velocity step response gives the gain K T wz^2 / wp^2 of (4.4)
    tp = preset.transfer_parameters()
    e = step(4.0, 0.005, amplitude=0.1)
    d = open_loop_response(preset, e, C=[0.0, 1.0, 0.0, 0.0])
    assert d.output_names == ("y",)
    assert d.y[-1, 0] == pytest.approx(0.1 * tp.K * tp.T * tp.wz ** 2 / tp.wp ** 2, rel=1e-7)


def test_open_loop_noise_is_seeded(preset):
    e = thesis_prbs()
    clean = open_loop_response(preset, e)
    a = open_loop_response(preset, e, noise_std=1e-3, seed=11)
    b = open_loop_response(preset, e, noise_std=1e-3, seed=11)
    c = open_loop_response(preset, e, noise_std=1e-3, seed=12)
    np.testing.assert_array_equal(a.y, b.y)
    assert not np.array_equal(a.y, c.y)
    assert np.std(a.y - clean.y) == pytest.approx(1e-3, rel=0.05)
    with pytest.raises(ParameterError, match="noise_std"):
        open_loop_response(preset, e, noise_std=-1.0)
    with pytest.raises(ParameterError, match="expected an Excitation"):
        open_loop_response(preset, e.u)
    with pytest.raises(ParameterError, match="x0"):
        open_loop_response(preset, e, x0=[0.0, 0.0])
