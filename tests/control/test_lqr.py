"""LQR state feedback, thesis eqs. (6.1)-(6.2): analytic references, python-control, thesis numbers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import pytest
from scipy import signal

from forcekit import ParameterError
from forcekit.control import lqr_design
from forcekit.models import TwoMassJoint


@dataclass
class _Plant:
    """A bare model object: lqr_design reads only A and B."""

    A: np.ndarray
    B: np.ndarray


@pytest.mark.parametrize("n", [1, 3, 5])
def test_models_other_than_the_two_mass_joint_are_refused(n):
    """c = (l1 + l3)/K and lr read states 1 and 3 of x = [phi1, w1, phi2, w2]: another layout
    is refused, not answered with an IndexError or a meaningless c."""
    rng = np.random.default_rng(n)
    plant = _Plant(rng.normal(size=(n, n)), rng.normal(size=n))
    with pytest.raises(ParameterError, match=r"lqr_design needs the two-mass layout \(x = \[phi1, w1, phi2, w2\]\)"):
        lqr_design(plant, K=1.0, D=1.0, Qc=np.eye(n))


def test_rigid_mode_gain_is_analytic(preset):
    """The four-state analytic reference: A [1, 0, 1, 0]^T = 0, so v^T (Riccati) v gives
    (l1 + l3)^2 = v^T Qc v / R, including the cross term of a full Qc."""
    for K, q3, R in [(40.0, 0.01, 1000.0), (15.0, 0.5, 10.0), (0.0, 2.0, 1.0)]:
        assert lqr_design(preset, K=K, D=1.0, R=R, q3=q3).servo_stiffness == pytest.approx(
            math.sqrt((K + q3) / R), rel=1e-9)
    Qc = np.diag([40.0, 1.0, 0.01, 0.01])
    Qc[0, 2] = Qc[2, 0] = 0.5
    d = lqr_design(preset, K=0, D=0, Qc=Qc)
    assert d.servo_stiffness == pytest.approx(math.sqrt((40.0 + 0.01 + 1.0) / 1000.0), rel=1e-9)


@pytest.mark.parametrize("K, D, R", [(40.0, 1.0, 1000.0), (5.0, 1.0, 1000.0), (15.0, 0.2, 10.0)])
def test_matches_python_control(preset, K, D, R):
    d = lqr_design(preset, K=K, D=D, R=R)
    Lc, Pc, Ec = control.lqr(preset.A, preset.B.reshape(4, 1), np.diag([K, D, 0.01, 0.01]), R)
    np.testing.assert_allclose(d.L, np.asarray(Lc).ravel(), rtol=1e-8)
    np.testing.assert_allclose(d.Pc, Pc, rtol=1e-8, atol=1e-10 * abs(Pc).max())
    np.testing.assert_allclose(np.sort_complex(d.closed_loop_poles), np.sort_complex(Ec), rtol=1e-8)


def test_riccati_equation_6_2_holds(preset):
    d = lqr_design(preset, K=30, D=1)
    A, B, Pc = preset.A, preset.B.reshape(4, 1), d.Pc
    AL = A - B @ d.L.reshape(1, 4)
    res = Pc @ AL + AL.T @ Pc + d.Qc + Pc @ B @ B.T @ Pc / d.R  # (6.2)
    assert np.abs(res).max() < 1e-9 * np.abs(Pc @ AL).max()
    assert np.all(np.linalg.eigvalsh(Pc) > 0)


def test_force_scaling_of_the_thesis(preset):
    # sec. 6.3: "c = (l1 + l3)/K ... In this case we get c = 0.005" (K = 40, D = 1, R = 1000)
    d = lqr_design(preset, K=40, D=1, R=1000)
    assert d.c == pytest.approx(0.005, rel=0.01)
    assert d.c == pytest.approx((d.L[0] + d.L[2]) / 40.0, rel=1e-15)


@pytest.mark.parametrize("K", [15.0, 30.0])
def test_force_scaling_other_thesis_weights(preset, K):
    # Figs 6.3 (K = 15) and 6.6 (K = 30): c = sqrt((K + 0.01)/1000) / K
    d = lqr_design(preset, K=K, D=1)
    assert d.c == pytest.approx(math.sqrt((K + 0.01) / 1000) / K, rel=1e-9)
    assert d.c > lqr_design(preset, K=40, D=1).c  # softer design, larger force scaling


def test_reference_gain_gives_unit_stationary_gain(preset):
    d = lqr_design(preset, K=40, D=1)
    A_cl = preset.A - np.outer(preset.B, d.L)
    sys = control.ss(A_cl, (preset.B * d.lr).reshape(4, 1), [[0, 0, 1, 0]], 0)
    assert control.dcgain(sys) == pytest.approx(1.0, rel=1e-10)
    # and in time: a unit step of r settles the arm at 1 rad
    t = np.linspace(0, 15, 3001)
    _, y = signal.step((A_cl, (preset.B * d.lr).reshape(4, 1), [[0, 0, 1, 0]], [[0]]), T=t)
    assert y[-1] == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("K, D", [(40, 1), (30, 1), (15, 1), (5, 1), (0, 0), (1e6, 100)])
def test_closed_loop_is_stable(preset, K, D):
    d = lqr_design(preset, K=K, D=D)
    assert np.all(d.closed_loop_poles.real < 0)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(preset.A - np.outer(preset.B, d.L))),
                               d.closed_loop_poles, rtol=1e-9)


def test_design_is_frozen(preset):
    d = lqr_design(preset, K=40, D=1)
    with pytest.raises(ValueError):
        d.L[0] = 1.0
    assert (d.K, d.D) == (40.0, 1.0)


_uncontrollable_B0 = _Plant(np.asarray(TwoMassJoint.from_theta((-11476, -2, -6, 700, -7, 2, 8445)).A), np.zeros(4))
# the torque drives a mass that is decoupled from the second one
_decoupled = _Plant(np.array([[0, 1, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1], [0, 0, -4, -1.0]]),
                    np.array([0, 1.0, 0, 0]))


@pytest.mark.parametrize("kw, match", [
    (dict(Qc=np.diag([-1.0, 1, 1, 1])), r"Qc has eigenvalue -1: expected positive semidefinite"),
    (dict(Qc=[[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), r"Qc = .*expected a symmetric"),
    (dict(Qc=np.eye(3)), r"Qc .*shape"),
    (dict(R=0.0), r"R = 0\.0: expected a positive"),
    (dict(R=-5.0), r"R = -5\.0"),
    (dict(R=math.nan), r"R = nan"),
    (dict(K=-1.0), r"K = -1\.0: expected a number >= 0"),
    (dict(D=math.inf), r"D = inf"),
    (dict(q3=math.nan), r"q3"),
])
def test_bad_weights(preset, kw, match):
    args = dict(K=40.0, D=1.0) | kw
    with pytest.raises(ParameterError, match=match):
        lqr_design(preset, **args)


@pytest.mark.parametrize("model", [_uncontrollable_B0, _decoupled], ids=["B=0", "decoupled"])
def test_uncontrollable_model(model):
    with pytest.raises(ParameterError, match=r"not controllable .*rank"):
        lqr_design(model, K=40, D=1)


@pytest.mark.parametrize("kw", [dict(K=0, D=0, q3=0, q4=0), dict(K=0, D=0, Qc=np.zeros((4, 4)))],
                         ids=["weights", "Qc"])
def test_undetectable_weights(preset, kw):
    # all weights zero: the rigid-body mode (eigenvalue 0) is not seen by Qc.  SciPy returns
    # Pc = 0 and the pole stays at 0 to rounding (-1e-13): that is no stabilising design
    with pytest.raises(ParameterError, match=r"Qc = diag\(0\.0, 0\.0, 0\.0, 0\.0\), R = 1000\.0: the LQR loop "
                                             r"is not stabilising"):
        lqr_design(preset, **kw)


def test_unweighted_rigid_mode_is_rejected(preset):
    # Qc = diag(0, 1, 0, 1) weights no position: the rigid-body mode stays at 0 (-7e-13)
    with pytest.raises(ParameterError, match=r"Qc = diag\(0\.0, 1\.0, 0\.0, 1\.0\).*not stabilising"):
        lqr_design(preset, K=0, D=1, q3=0, q4=1)


def test_full_weight_blind_to_the_rigid_mode_is_rejected(preset):
    # positive diagonal, but v^T Qc v = 0 for v = [1, 0, 1, 0]: the weight sees only the deflection
    Qc = np.zeros((4, 4))
    Qc[0, 0] = Qc[2, 2] = 1.0
    Qc[0, 2] = Qc[2, 0] = -1.0
    with pytest.raises(ParameterError, match=r"Qc = \[\[1\.0, 0\.0, -1\.0, 0\.0\], .*not stabilising"):
        lqr_design(preset, K=0, D=0, Qc=Qc)


def test_slow_but_stabilising_design_is_kept(preset):
    # a tiny rigid-mode weight gives a slow pole (-4.5e-4 rad/s), far beyond the rounding
    # margin (1e-9 times the largest pole, 1.4e-7); lr = l1 + l3 as friction needs no torque at rest
    d = lqr_design(preset, K=0, D=0, q3=1e-6, R=1e4)
    assert -1e-3 < d.closed_loop_poles.real.max() < -1e-4
    assert d.servo_stiffness == pytest.approx(math.sqrt(1e-6 / 1e4), rel=1e-6)
    assert d.lr == pytest.approx(d.servo_stiffness, rel=1e-6)
