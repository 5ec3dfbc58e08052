"""IDIM-LS of a rigid joint with friction and its closed-loop validation.

EMPS benchmark: Janot, Gautier & Brunot 2019.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import io

import forcekit
from forcekit import ParameterError
from forcekit.identification import (IODataset, NotFittedError, RigidJointIDIM, RigidJointModel,
                                     load_emps, simulate_emps, simulate_rigid_closed_loop)

# the EMPS drive (DATA_EMPS.mat): gtau N/V, kp 1/s, kv V/(m/s), 1 kHz
GTAU, KP, KV, TS = 35.15065188, 160.18, 243.45, 1e-3


def data_dir() -> Path:
    env = os.environ.get("FORCEKIT_DATA")
    if env:
        return Path(env)
    return Path(forcekit.__file__).resolve().parents[2] / ".." / "shared" / "data"


def emps_file(name: str) -> Path:
    path = data_dir() / "emps" / name
    if not path.is_file():
        pytest.skip(f"measured data not available: {path}")
    return path


def trajectory(N: int = 12000, Ts: float = TS) -> np.ndarray:
    """Back-and-forth moves with constant-velocity stretches (like the EMPS reference)."""
    t = np.arange(N) * Ts
    v = 0.12 * np.sign(np.sin(2 * np.pi * t / 3.0)) * (np.abs(np.sin(2 * np.pi * t / 3.0)) > 0.2)
    v = v * (1 + 0.5 * (t > N * Ts / 2))
    # smooth the velocity steps (finite accelerations) and integrate
    kernel = np.ones(150) / 150
    v = np.convolve(v, kernel, mode="same")
    return np.cumsum(v) * Ts


@pytest.fixture(scope="module")
def true_model():
    return RigidJointModel.symmetric(M=90.0, Fv=180.0, Fc=18.0, offset=-2.5)


@pytest.fixture(scope="module")
def synthetic(true_model):
    sim = simulate_rigid_closed_loop(true_model, trajectory(), TS, kp=KP, kv=KV, gtau=GTAU)
    q = np.round(sim.q / 1e-7) * 1e-7                         # encoder-like quantisation
    return IODataset(sim.force, q, TS, input_names=("force",), output_names=("qm",))


def test_idim_recovers_a_simulated_joint(synthetic, true_model):
    est = RigidJointIDIM(cutoff_hz=100.0).fit(synthetic)
    p = est.params_
    assert p["M"] == pytest.approx(true_model.M, rel=0.02)
    assert p["Fv"] == pytest.approx(true_model.Fv, rel=0.02)
    assert p["Fc"] == pytest.approx(true_model.Fc, rel=0.03)
    assert p["offset"] == pytest.approx(true_model.offset, abs=0.2)
    assert est.decimate_ == 10 and est.cutoff_hz_ == 100.0
    assert all(est.relative_error_[n] < 10 for n in ("M", "Fv", "Fc"))
    assert isinstance(est.model_, RigidJointModel)


def test_asymmetric_form_is_the_symmetric_one_reparameterised(synthetic):
    sym = RigidJointIDIM().fit(synthetic)
    asym = RigidJointIDIM(asymmetric=True).fit(synthetic)
    assert asym.param_names_ == ("M", "Fv", "Fc_pos", "Fc_neg")
    # moving, Fc sign(qd) + offset = Fc+ [qd > 0] - Fc- [qd < 0]
    assert 0.5 * (asym.params_["Fc_pos"] + asym.params_["Fc_neg"]) == pytest.approx(
        sym.params_["Fc"], rel=1e-9)
    assert 0.5 * (asym.params_["Fc_pos"] - asym.params_["Fc_neg"]) == pytest.approx(
        sym.params_["offset"], rel=1e-9)
    assert asym.params_["M"] == pytest.approx(sym.params_["M"], rel=1e-12)


def per_channel_observation(data, cutoff_hz, q, asymmetric, trim):
    """The parallel filtering as written before the stacked call: one decimate per channel."""
    from scipy import signal

    force, pos, Ts = np.asarray(data.u, float).ravel(), np.asarray(data.y, float).ravel(), data.Ts
    b, a = signal.butter(4, cutoff_hz / (0.5 / Ts))
    qf = signal.filtfilt(b, a, pos)
    qd, qdd = np.empty_like(qf), np.empty_like(qf)
    qd[1:-1] = (qf[2:] - qf[:-2]) / (2 * Ts)
    qdd[1:-1] = (qf[2:] - 2 * qf[1:-1] + qf[:-2]) / Ts ** 2
    qd[0], qd[-1], qdd[0], qdd[-1] = qd[1], qd[-2], qdd[1], qdd[-2]
    cols = ([qdd, qd, (qd > 0).astype(float), -(qd < 0).astype(float)] if asymmetric
            else [qdd, qd, np.sign(qd), np.ones_like(qd)])
    W, y = np.column_stack(cols), force
    if q > 1:
        W = np.column_stack([signal.decimate(c, q, ftype="iir", zero_phase=True) for c in W.T])
        y = signal.decimate(force, q, ftype="iir", zero_phase=True)
    return W[trim:-trim], y[trim:-trim]


@pytest.mark.parametrize("asymmetric, q", [(False, None), (True, None), (False, 3), (False, 1)])
def test_stacked_decimation_is_the_per_channel_one_bit_for_bit(synthetic, asymmetric, q):
    est = RigidJointIDIM(decimate=q, asymmetric=asymmetric)
    W, y, info = est.observation(synthetic)
    W_ref, y_ref = per_channel_observation(synthetic, info["cutoff_hz"], info["decimate"],
                                           asymmetric, info["trim"])
    assert W.flags.c_contiguous and W.shape == W_ref.shape and y.shape == y_ref.shape
    assert np.array_equal(W, W_ref) and np.array_equal(y, y_ref)
    fitted = est.fit(synthetic)
    theta_ref = np.linalg.lstsq(W_ref, y_ref, rcond=None)[0]
    assert np.array_equal(np.array([fitted.params_[n] for n in fitted.param_names_]), theta_ref)


def test_exact_integration_against_a_fine_step_reference():
    # open loop (kp = kv = 0): the pulses alone drive the joint, with sticking phases
    model = RigidJointModel(M=2.0, Fv=1.5, Fc_pos=0.8, Fc_neg=1.1, offset=0.2)
    N = 120
    t = np.arange(N) * 0.01
    wave = np.sin(2 * np.pi * t / 0.6)
    volts = 3.0 * np.sign(wave) * (np.abs(wave) > 0.5) / GTAU   # +-3 N pushes, pauses between
    sim = simulate_rigid_closed_loop(model, np.zeros(N), 0.01, kp=0.0, kv=0.0, gtau=GTAU,
                                     pulses=volts)
    # reference: semi-implicit Euler with 4000 steps per sample and stick logic
    q, v, ref = 0.0, 0.0, []
    h = 0.01 / 4000
    for k in range(N):
        ref.append(q)
        F = GTAU * volts[k] - model.offset
        for _ in range(4000):
            if v == 0.0 and -model.Fc_neg <= F <= model.Fc_pos:
                continue
            s = math.copysign(1.0, v) if v != 0 else math.copysign(1.0, F)
            fc = model.Fc_pos if s > 0 else -model.Fc_neg
            v_new = (v + h * (F - fc) / model.M) / (1 + h * model.Fv / model.M)
            if v != 0 and v_new * v < 0:
                v_new = 0.0
            v = v_new
            q += h * v
    ref = np.array(ref)
    assert np.ptp(ref) > 0.02
    assert np.any(sim.qd[5:] == 0.0)                       # it sticks at times
    np.testing.assert_allclose(sim.q, ref, atol=2e-4 * np.ptp(ref))


def test_constant_force_from_rest_has_the_closed_form():
    model = RigidJointModel.symmetric(M=2.0, Fv=1.0, Fc=0.5)
    N = 50
    sim = simulate_rigid_closed_loop(model, np.zeros(N), 0.02, kp=0.0, kv=0.0, gtau=1.0,
                                     pulses=np.full(N, 3.0))
    t = np.arange(N) * 0.02
    a = model.Fv / model.M
    v_inf = (3.0 - 0.5) / model.Fv
    np.testing.assert_allclose(sim.qd, v_inf * -np.expm1(-a * t), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(sim.q, v_inf * (t + np.expm1(-a * t) / a), rtol=1e-10, atol=1e-15)
    stuck = simulate_rigid_closed_loop(model, np.zeros(N), 0.02, kp=0.0, kv=0.0, gtau=1.0,
                                       pulses=np.full(N, 0.4))
    assert np.all(stuck.q == 0.0)                           # below the Coulomb force


def test_bad_input_is_refused(synthetic):
    with pytest.raises(ParameterError, match="finite"):
        IODataset(np.r_[1.0, np.nan, 2.0], np.zeros(3), TS)
    bad = SimpleNamespace(u=np.r_[synthetic.u[:, 0]], y=synthetic.y[:, 0].copy(), Ts=TS)
    bad.y[500] = np.nan
    with pytest.raises(ParameterError, match=r"\[500\]"):
        RigidJointIDIM().fit(bad)
    with pytest.raises(ParameterError, match="at least"):
        RigidJointIDIM().fit(synthetic.window(0, 300))
    # one direction only: sign(qd) equals the constant column
    t = np.arange(6000) * TS
    q = 0.05 * t + 0.005 * np.sin(2 * np.pi * t)             # qd > 0 throughout
    one_way = IODataset(np.random.default_rng(0).standard_normal(t.size), q, TS)
    with pytest.raises(ParameterError, match="condition number"):
        RigidJointIDIM().fit(one_way)
    standing = IODataset(np.ones(6000), np.zeros(6000), TS)
    with pytest.raises(ParameterError, match="condition number"):
        RigidJointIDIM().fit(standing)
    with pytest.raises(ParameterError, match="Nyquist"):
        RigidJointIDIM(cutoff_hz=600.0).fit(synthetic)
    for kwargs in (dict(cutoff_hz=-1.0), dict(decimate=0), dict(asymmetric="yes"), dict(order=0)):
        with pytest.raises(ParameterError):
            RigidJointIDIM(**kwargs)
    with pytest.raises(NotFittedError):
        RigidJointIDIM().report()


def test_load_emps_names_missing_variables(tmp_path):
    path = tmp_path / "partial.mat"
    io.savemat(path, {"t": np.arange(3.0), "qm": np.zeros(3)})
    with pytest.raises(ParameterError, match="lacks .*it has"):
        load_emps(path)
    with pytest.raises(ParameterError, match="cannot read"):
        load_emps(tmp_path / "nosuch.mat")


# --- measured data ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def emps():
    return load_emps(emps_file("DATA_EMPS.mat"))


@pytest.fixture(scope="module")
def pulses():
    return load_emps(emps_file("DATA_EMPS_PULSES.mat"))


@pytest.fixture(scope="module")
def emps_fit(emps):
    return RigidJointIDIM().fit(emps.dataset())


def test_stored_drive_input_is_the_cascade_output(emps, pulses):
    # vir = kv (kp (qg - qm) - v), v the two-tap filtered difference: to the stored precision
    assert (emps.gtau, emps.kp, emps.kv) == pytest.approx((GTAU, KP, KV))
    np.testing.assert_allclose(emps.vir[5:], emps.controller_output()[5:], atol=0.02)
    # in the pulses file the pulses are part of vir (coefficient 1 within 2 %)
    r = pulses.vir[5:] - pulses.controller_output()[5:]
    c = float(np.linalg.lstsq(pulses.pulses[5:, None], r, rcond=None)[0][0])
    assert c == pytest.approx(1.0, rel=0.02)


def test_idim_on_emps(emps_fit):
    est = emps_fit
    p, rel = est.params_, est.relative_error_
    # Janot, Gautier & Brunot 2019 report about M = 95 kg, Fv = 200 N s/m, Fc = 20 N,
    # offset = -3 N: a sanity range here, not a target
    assert 85 < p["M"] < 105 and 170 < p["Fv"] < 230 and 16 < p["Fc"] < 24
    assert -5 < p["offset"] < -1
    assert all(rel[n] < 10 for n in est.param_names_), rel
    assert all(est.std_[n] > 0 for n in est.param_names_)
    assert est.condition_number_ < 100
    assert est.cutoff_hz_ == pytest.approx(100.0) and est.decimate_ == 10
    assert est.force_fit_percent() > 90
    assert "offset" in est.report()


def test_identified_emps_model_follows_the_pulses_experiment(emps_fit, pulses):
    sim = simulate_emps(emps_fit.model_, pulses)
    assert sim.fit_percent(pulses.qm) > 99.9
    assert sim.max_error(pulses.qm) < 1e-4                  # 0.1 mm over a 0.25 m stroke
    # the tracking error qg - qm, which the loop keeps small, is followed too
    from forcekit.identification import fit_percent

    track = fit_percent(pulses.qg - pulses.qm, pulses.qg - sim.q)
    assert track > 95
    # without the pulses the simulation misses them
    import dataclasses

    bare = simulate_emps(emps_fit.model_, dataclasses.replace(pulses, pulses=None))
    assert bare.max_error(pulses.qm) > 3 * sim.max_error(pulses.qm)


def test_the_data_set_reader_gives_the_same_estimate(emps, emps_fit):
    # IODataset.from_mat: input vir scaled by the file's gtau, output qm, times t
    data = IODataset.from_mat(emps_file("DATA_EMPS.mat"), input="vir", output="qm", time="t",
                              input_scale="gtau")
    est = RigidJointIDIM().fit(data)
    for n in est.param_names_:
        assert est.params_[n] == pytest.approx(emps_fit.params_[n], rel=1e-6), n
