"""The separation certificate of Appendix B.4 (compute_fb), thesis eqs. (6.4)-(6.7)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import linalg
from scipy.integrate import quad_vec

from forcekit import ParameterError
from forcekit.analysis import SeparationCertificate, separation_certificate
from forcekit.control import butterworth_observer, kalman_observer, lqr_design
from forcekit.models import TwoMassJoint


def _cert(model, K, D=1.0, radius=110.0, **kw):
    return separation_certificate(model, lqr_design(model, K=K, D=D), butterworth_observer(model, radius), **kw)


# the designs of chapter 6: impedance K = 40 (Figs 6.4/6.5), 30 (Fig 6.6), 15 (Fig 6.3),
# compliance K = 5 (Figs 6.7/6.8); D = 1, R = 1000, q3 = q4 = 0.01, polybutt(4, 110).
# Sec. 6.3: "The weighting matrices P0 and Q are verified to be positive definite."
@pytest.mark.parametrize("K", [40.0, 30.0, 15.0, 5.0])
def test_thesis_designs_are_certified(preset, K):
    c = _cert(preset, K)
    assert isinstance(c, SeparationCertificate)
    assert c.positive_definite
    assert c.min_eigenvalue_P > 0 and c.min_eigenvalue_Q > 0
    assert c.margin_P > 1e3 * c.threshold and c.margin_Q > 1e3 * c.threshold
    assert max(c.residuals.values()) < 1e-11
    assert c.verify()


def test_transcription_of_compute_fb(preset):
    fb, ob = lqr_design(preset, K=40, D=1), butterworth_observer(preset, 110)
    c = separation_certificate(preset, fb, ob)
    A, B, C = preset.A, preset.B.reshape(4, 1), preset.C.reshape(1, 4)
    L, R = fb.L.reshape(1, 4), fb.R
    np.testing.assert_allclose(c.P[:4, :4], fb.Pc, rtol=1e-12)
    Pco = B @ np.linalg.inv(B.T @ B) * R @ L
    np.testing.assert_allclose(c.P[:4, 4:], Pco, rtol=1e-12, atol=1e-12 * abs(Pco).max())
    Qcc = fb.Qc + fb.Pc @ B @ B.T @ fb.Pc / R
    np.testing.assert_allclose(c.Q[:4, :4], Qcc, rtol=1e-10)
    assert c.Ps[-1, -1] == R and not c.Ps[-1, :-1].any()
    AK = A - ob.Ko.reshape(4, 1) @ C
    np.testing.assert_array_equal(c.As[4:8, 4:8], AK)
    np.testing.assert_array_equal(c.As[8], np.concatenate([-fb.L, -fb.L, [0.0]]))
    np.testing.assert_array_equal(c.As[:4, 8], B.ravel())


def test_lyapunov_equation_in_matlab_convention(preset):
    """Po = lyap(AK', W) means AK' Po + Po AK + W = 0 (MATLAB: A X + X A' + Q = 0)."""
    fb, ob = lqr_design(preset, K=15, D=1), butterworth_observer(preset, 110)
    c = separation_certificate(preset, fb, ob)
    AK = preset.A - np.outer(ob.Ko, preset.C)
    LRL = fb.R * np.outer(fb.L, fb.L)
    Po, Qo = c.P[4:, 4:], c.Q[4:, 4:]
    W = Qo - 2 * LRL
    res = AK.T @ Po + Po @ AK + W
    assert np.linalg.norm(res) < 1e-11 * np.linalg.norm(W)
    # the other convention is far off, so the check above can tell them apart
    wrong = AK @ Po + Po @ AK.T + W
    assert np.linalg.norm(wrong) > 1e-3 * np.linalg.norm(W)


def test_extended_equation_has_the_block_form_of_6_7(preset):
    """Qs = -(Ps As + As^T Ps) = blkdiag(Q, 0): the control-error state carries no weight."""
    c = _cert(preset, 40)
    Qt = linalg.block_diag(c.Q, 0.0)
    assert np.abs(c.Qs - Qt).max() < 1e-10 * np.abs(c.Qs).max()
    assert c.extended_residual < 1e-11


def test_lyapunov_function_decreases_along_trajectories(preset):
    """V = X^T Ps X along dX/dt = As X: non-increasing, and V(0) - V(T) = int X^T Q~ X dt."""
    c = _cert(preset, 40)
    As, Ps = c.As, c.Ps
    Qt = linalg.block_diag(c.Q, 0.0)
    rng = np.random.default_rng(7)
    T = 2.0
    for _ in range(3):
        X0 = rng.normal(size=9)
        t = np.linspace(0.0, T, 801)
        E = linalg.expm(As * (t[1] - t[0]))
        X = np.empty((t.size, 9))
        X[0] = X0
        for i in range(1, t.size):
            X[i] = E @ X[i - 1]
        V = np.einsum("ti,ij,tj->t", X, Ps, X)
        assert np.all(np.diff(V) <= 1e-12 * V[0])
        assert V[-1] < V[0]
        # the decrease is the integral of X^T Q~ X (adaptive quadrature, its own expm)
        integral, _ = quad_vec(lambda s: (lambda x: x @ Qt @ x)(linalg.expm(As * s) @ X0), 0.0, T,
                               epsrel=1e-11, limit=500)
        assert V[0] - V[-1] == pytest.approx(integral, rel=1e-7)


@pytest.mark.parametrize("radius, which", [(0.5, "P"), (3000.0, "Q")])
def test_ill_conditioned_observers_are_not_certified(preset, radius, which):
    """A very slow (0.5 rad/s) or very fast (3000 rad/s) observer: positivity is not
    established at double precision.  (In exact arithmetic P and Q are positive
    definite for every stable observer -- see the SeparationCertificate notes -- so the
    failure is one of conditioning: the margin falls far below the threshold.)"""
    c = _cert(preset, 40, radius=radius)
    assert not c.positive_definite
    assert not c.verify()
    margin, other = (c.margin_P, c.margin_Q) if which == "P" else (c.margin_Q, c.margin_P)
    assert margin < 1e-2 * c.threshold
    assert other > 1e2 * c.threshold  # only one of the two fails
    assert c.threshold == max(c.rtol, 10 * max(c.residuals.values()))


def test_rtol_decides_when_the_residuals_allow(preset):
    c = _cert(preset, 40, radius=3000.0)
    assert c.margin_Q > 0  # a positive margin, but far below the default 1e-12
    loose = _cert(preset, 40, radius=3000.0, rtol=1e-2 * c.margin_Q)
    assert loose.threshold == pytest.approx(10 * max(loose.residuals.values()))
    assert loose.positive_definite == (loose.margin_Q > loose.threshold)


def test_singular_state_weight_breaks_the_procedure(preset):
    """q3 = q4 = 0 makes Qcc = Qc + Pc B R^-1 B^T Pc rank 3: Qcc^-1 does not exist (the
    thesis requires Qc > 0, sec. 6.2)."""
    fb = lqr_design(preset, K=40, D=1, q3=0.0, q4=0.0)
    with pytest.raises(ParameterError, match=r"Qcc .* singular"):
        separation_certificate(preset, fb, butterworth_observer(preset, 110))


def test_minimum_eigenvalues_are_reported_correctly(preset):
    c = separation_certificate(preset, lqr_design(preset, K=30, D=1), kalman_observer(preset, 1.0, 1e-8))
    assert c.min_eigenvalue_P == pytest.approx(np.linalg.eigvalsh(c.P)[0], rel=1e-6)
    assert c.min_eigenvalue_Q == pytest.approx(np.linalg.eigvalsh(c.Q)[0], rel=1e-3, abs=1e-9)
    # the scaled margins by another route: the pencil (M, diag(M))
    for M, margin in ((c.P, c.margin_P), (c.Q, c.margin_Q)):
        ref = linalg.eigh(M, np.diag(np.diag(M)), eigvals_only=True)[0]
        assert margin == pytest.approx(ref, rel=1e-3)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(K=st.floats(0.1, 500.0), D=st.floats(0.01, 30.0), radius=st.floats(20.0, 200.0))
def test_well_conditioned_designs_are_always_certified(preset, K, D, radius):
    c = _cert(preset, K, D, radius)
    assert c.positive_definite
    assert c.verify()


def test_bad_arguments(preset):
    fb, ob = lqr_design(preset, K=40, D=1), butterworth_observer(preset, 110)
    with pytest.raises(ParameterError, match="feedback"):
        separation_certificate(preset, "L", ob)
    with pytest.raises(ParameterError, match="observer"):
        separation_certificate(preset, fb, fb)
    with pytest.raises(ParameterError, match="rtol"):
        separation_certificate(preset, fb, ob, rtol=-1.0)
    other = TwoMassJoint.from_physical(J1=0.002, J2=0.003, k=20.0, d=0.01, D1=0.01, D2=0.02)
    with pytest.raises(ParameterError, match="another model"):
        separation_certificate(other, fb, butterworth_observer(other, 110))
    unstable = dataclasses.replace(ob, Ko=-ob.Ko)
    with pytest.raises(ParameterError, match="observer poles"):
        separation_certificate(preset, fb, unstable)
