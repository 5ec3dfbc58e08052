"""The tool's load on a wrist F/T sensor from static poses (Kubus, Kroger & Wahl 2008, static rows)."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit import NotFittedError, ParameterError
from forcekit.control import WrenchProcessing, tool_gravity_wrench
from forcekit.identification import ToolLoadEstimator

MASS, COG = 0.3, np.array([0.01, -0.02, 0.06])
BIAS = np.array([0.8, -0.4, 1.5, 0.03, -0.02, 0.01])


def random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


def about(axis: int, angles) -> np.ndarray:
    out = []
    for a in angles:
        c, s = np.cos(a), np.sin(a)
        i, j = [k for k in range(3) if k != axis]
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        out.append(R)
    return np.array(out)


def readings(R: np.ndarray, mass=MASS, cog=COG, bias=BIAS) -> np.ndarray:
    """At rest in free space the sensor reads its bias minus the tool's gravity wrench."""
    return np.array([bias - tool_gravity_wrench(mass, cog, Ri) for Ri in R])


def test_exact_recovery_from_noise_free_poses():
    R = random_rotations(np.random.default_rng(1), 6)
    est = ToolLoadEstimator().fit(R, readings(R))
    assert est.mass_ == pytest.approx(MASS, abs=1e-12)
    np.testing.assert_allclose(est.cog_, COG, atol=1e-12)
    np.testing.assert_allclose(est.bias_, BIAS, atol=1e-12)
    assert est.residual_rms_ < 1e-12 and est.rank_ == 10 and est.n_poses_ == 6
    assert est.score(R, readings(R)) == pytest.approx(100.0, abs=1e-9)


def test_three_tilts_about_one_horizontal_axis_suffice():
    # the three-joint arm turns its wrist about one horizontal axis only (joints 2 and 3)
    R = about(1, np.radians([-60.0, 0.0, 75.0]))
    est = ToolLoadEstimator().fit(R, readings(R))
    assert est.mass_ == pytest.approx(MASS, abs=1e-12)
    np.testing.assert_allclose(est.cog_, COG, atol=1e-12)
    np.testing.assert_allclose(est.bias_, BIAS, atol=1e-12)


def test_the_processing_it_builds_reads_zero_at_rest_at_other_poses():
    R = random_rotations(np.random.default_rng(2), 5)
    proc = ToolLoadEstimator().fit(R, readings(R)).processing(tool_offset_m=(0, 0, 0.1))
    assert isinstance(proc, WrenchProcessing) and proc.tool_offset_m == (0.0, 0.0, 0.1)
    for Ri in random_rotations(np.random.default_rng(3), 4):
        raw = BIAS - tool_gravity_wrench(MASS, COG, Ri)
        np.testing.assert_allclose(proc.process(proc.initial_state(), raw, Ri), 0.0, atol=1e-12)


def test_unbiased_on_noisy_readings_with_the_stated_standard_deviations():
    rng = np.random.default_rng(7)
    R = random_rotations(rng, 10)
    clean = readings(R)
    sd = np.r_[np.full(3, 0.05), np.full(3, 0.005)]
    trials = 400
    estimates, stds = [], []
    for _ in range(trials):
        est = ToolLoadEstimator().fit(R, clean + rng.normal(size=clean.shape) * sd)
        estimates.append(np.r_[est.mass_, est.first_moment_, est.bias_])
        stds.append([est.std_[k] for k in ("mass", "mcx", "mcy", "mcz", "Fx0", "Tz0")])
    estimates = np.array(estimates)
    truth = np.r_[MASS, MASS * COG, BIAS]
    spread = estimates.std(axis=0, ddof=1)
    # the mean error is within 4 standard errors of zero for every unknown (unbiased) ...
    assert np.all(np.abs(estimates.mean(axis=0) - truth) < 4 * spread / np.sqrt(trials))
    # ... and the stated standard deviations match the spread over the trials (within 15 %)
    stated = np.mean(stds, axis=0)
    np.testing.assert_allclose(stated, spread[[0, 1, 2, 3, 4, 9]], rtol=0.15)
    assert spread[0] > 0.0


def test_degenerate_poses_are_refused_naming_the_rank_and_what_is_needed():
    about_vertical = about(2, np.radians([0.0, 40.0, 90.0, 170.0]))   # gravity never moves in the sensor
    with pytest.raises(ParameterError, match=r"4 pose\(s\) with 1 distinct gravity direction\(s\) "
                                             r"give a regressor of rank 6 of 10.*at least 3 static"):
        ToolLoadEstimator().fit(about_vertical, readings(about_vertical))
    two = about(0, np.radians([0.0, 50.0]))
    with pytest.raises(ParameterError, match=r"rank 9 of 10.*not all lie on one line"):
        ToolLoadEstimator().fit(two, readings(two))
    # without biases two directions suffice, one does not
    est = ToolLoadEstimator(fit_bias=False).fit(two, readings(two, bias=np.zeros(6)))
    assert est.mass_ == pytest.approx(MASS, abs=1e-12)
    with pytest.raises(ParameterError, match=r"rank 3 of 4.*at least 2 static poses"):
        ToolLoadEstimator(fit_bias=False).fit(two[:1], readings(two[:1]))


def test_the_estimator_contract_and_bad_input():
    est = ToolLoadEstimator()
    with pytest.raises(NotFittedError, match="not fitted"):
        est.processing()
    assert est.get_params() == {"fit_bias": True, "tolerance": 1e-8}
    with pytest.raises(ParameterError, match="fit_bias"):
        ToolLoadEstimator(fit_bias=1)
    R = random_rotations(np.random.default_rng(4), 4)
    with pytest.raises(ParameterError, match=r"wrenches.*shape \(4, 6\)"):
        est.fit(R, np.zeros((3, 6)))
    skewed = R.copy()
    skewed[2] *= 1.1
    with pytest.raises(ParameterError, match=r"rotations\[2\] is not a rotation"):
        est.fit(skewed, readings(R))
    # a sensor reading the opposite sign identifies a negative mass: refused, with the likely cause
    flipped = est.fit(R, -readings(R, bias=np.zeros(6)))
    with pytest.raises(ParameterError, match=r"mass_ = -0.3 kg.*arm side's wrench"):
        flipped.processing()
