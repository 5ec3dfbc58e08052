"""Choosing K and D of Qc = diag(K, D, q3, q4) for a stiffness and a damping ratio."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forcekit import ParameterError
from forcekit.analysis import observer_loop_equilibrium
from forcekit.control import (
    ObserverImpedanceController,
    butterworth_observer,
    dominant_damping_ratio,
    lqr_design,
    tune_weights,
)


def _zeta_of(design):
    """Damping ratio of the two slowest (smallest-modulus) poles, from eig(A - B L) afresh."""
    p = np.linalg.eigvals(design.A - np.outer(design.B, design.L))
    p = p[np.argsort(np.abs(p))]
    p1 = p[0]
    p2 = np.conj(p1) if abs(p1.imag) > 1e-9 * abs(p1) else next(q for q in p[1:] if abs(q.imag) <= 1e-9 * abs(q))
    return float(-(p1 + p2).real / (2 * np.sqrt((p1 * p2).real)))


# --- dominant_damping_ratio ---------------------------------------------------

def test_damping_ratio_of_a_complex_pair():
    z, w = dominant_damping_ratio([-3 + 4j, -3 - 4j, -50 + 200j, -50 - 200j])
    assert (z, w) == pytest.approx((0.6, 5.0))


def test_damping_ratio_of_two_real_poles_is_that_of_the_factor():
    # (s + 1)(s + 4) = s^2 + 5 s + 4: w = 2, zeta = 5 / 4
    z, w = dominant_damping_ratio([-4.0, -1.0, -30 + 100j, -30 - 100j])
    assert (z, w) == pytest.approx((1.25, 2.0))
    # the real partner is the next real pole, even when a complex pole is closer
    z, _ = dominant_damping_ratio([-1.0, -2 + 3j, -2 - 3j, -9.0])
    assert z == pytest.approx(10 / (2 * 3))


def test_the_smallest_modulus_picks_the_pair_not_the_real_part():
    # the thesis' plant at K = 40, D = 0: flexible pair -5.24 +- 141j has the smaller real part
    z, w = dominant_damping_ratio([-6.371 + 4.332j, -6.371 - 4.332j, -5.241 + 141.0j, -5.241 - 141.0j])
    assert w == pytest.approx(abs(-6.371 + 4.332j))
    assert z == pytest.approx(6.371 / abs(-6.371 + 4.332j))


def test_damping_ratio_is_continuous_at_the_double_pole():
    assert dominant_damping_ratio([-2 + 1e-6j, -2 - 1e-6j, -40, -50])[0] == pytest.approx(1.0, abs=1e-9)
    assert dominant_damping_ratio([-2 - 1e-6, -2 + 1e-6, -40, -50])[0] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("poles, match", [
    ([0.0, -1.0], "pole at 0"),
    ([-1.0, -2 + 3j, -2 - 3j], "no real partner"),
    ([-1.0], "at least two"),
    ([np.nan, -1.0], "finite"),
])
def test_damping_ratio_bad_poles(poles, match):
    with pytest.raises(ParameterError, match=match):
        dominant_damping_ratio(poles)


# --- the stiffness identity and monotonicity ----------------------------------

@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(K=st.floats(0.0, 1e4), D=st.floats(0.0, 100.0), R=st.floats(1.0, 1e4),
       q3=st.floats(1e-3, 1.0), q4=st.floats(0.0, 1.0))
def test_servo_stiffness_is_sqrt_of_rigid_mode_weight(preset, K, D, R, q3, q4):
    """v = [1, 0, 1, 0] spans ker A; v^T (Riccati) v gives (l1 + l3)^2 = (K + q3)/R exactly."""
    d = lqr_design(preset, K=K, D=D, R=R, q3=q3, q4=q4)
    # exact in theory; 1e-6 leaves room for the Riccati solver where the velocity
    # weight dwarfs the position weight (K = 0, q3 = 0.002, D = 22, R = 1 gives 1e-8)
    assert d.servo_stiffness == pytest.approx(math.sqrt((K + q3) / R), rel=1e-6)


def test_stiffness_grows_with_K_and_damping_with_D(preset):
    s = [lqr_design(preset, K=K, D=1).servo_stiffness for K in np.logspace(-3, 6, 40)]
    assert np.all(np.diff(s) > 0)
    z = [_zeta_of(lqr_design(preset, K=40, D=D)) for D in np.concatenate([[0], np.logspace(-4, 5, 40)])]
    assert np.all(np.diff(z) > 0)


# --- round trips ----------------------------------------------------------------

@pytest.mark.parametrize("stiffness, zeta", [(0.2, 0.9), (0.2, 2.0), (0.0708, 1.5), (0.12, 1.0), (1.0, 0.8)])
def test_compliance_round_trip(preset, stiffness, zeta):
    r = tune_weights(preset, stiffness, zeta)
    assert r.law == "compliance" and (r.K, r.D) == (r.design.K, r.design.D)
    assert r.design.servo_stiffness == pytest.approx(stiffness, rel=1e-6)
    assert _zeta_of(r.design) == pytest.approx(zeta, rel=1e-6)
    assert r.achieved_stiffness == pytest.approx(stiffness, rel=1e-9)
    assert r.achieved_damping_ratio == pytest.approx(zeta, rel=1e-9)
    # the analytic weight: l1 + l3 = sqrt((K + q3)/R)
    assert r.K == pytest.approx(1000 * stiffness**2 - 0.01, rel=1e-7)


def test_compliance_stiffness_is_the_static_torque_per_radian(preset):
    r = tune_weights(preset, 0.15)
    dx = 0.3  # rad of static deflection from the reference, arm and motor together
    u = -r.design.L @ np.array([dx, 0.0, dx, 0.0])
    assert -u / dx == pytest.approx(0.15, rel=1e-9)
    assert r.D == 1.0  # no damping request: the thesis' D


@pytest.mark.parametrize("K, zeta", [(15.0, 1.0), (40.0, 0.9), (5.0, 1.2), (30.0, 3.0)])
def test_impedance_round_trip(preset, K, zeta):
    r = tune_weights(preset, K, zeta, law="impedance")
    assert r.K == K
    assert _zeta_of(r.design) == pytest.approx(zeta, rel=1e-6)
    assert r.achieved_stiffness == pytest.approx(K, rel=1e-12)
    # the meaning of (5.6): a force F held against the loop deflects it by F / K
    ctrl = ObserverImpedanceController(r.design, butterworth_observer(preset, 110))
    eq = observer_loop_equilibrium(preset, ctrl, reference=0.0, lever_arm=0.0, external_force=2.0)
    assert eq.x[2] == pytest.approx(-2.0 / K, rel=1e-9)


# --- unreachable requests -------------------------------------------------------

def _range(msg):
    lo, hi = re.search(r"reachable range \[([-0-9.e+]+), ([-0-9.e+]+)\]", msg).groups()
    return float(lo), float(hi)


def test_stiffness_below_the_reachable_range(preset):
    with pytest.raises(ParameterError, match=r"stiffness = 0\.0001 Nm/rad: outside the reachable range") as e:
        tune_weights(preset, 1e-4)
    lo, hi = _range(str(e.value))
    assert lo == pytest.approx(math.sqrt(0.01 / 1000), rel=1e-5)  # K = 0
    assert hi > 1e3


def test_stiffness_above_the_reachable_range(preset):
    with pytest.raises(ParameterError, match=r"stiffness = 1e\+06 Nm/rad: outside the reachable range"):
        tune_weights(preset, 1e6)


def test_damping_below_the_reachable_range(preset):
    zeta0 = _zeta_of(lqr_design(preset, K=39.99, D=0.0))  # D = 0 is the least damping
    with pytest.raises(ParameterError, match=r"damping_ratio = 0\.5: outside the reachable range") as e:
        tune_weights(preset, 0.2, 0.5)
    lo, _ = _range(str(e.value))
    assert lo == pytest.approx(zeta0, rel=1e-5)
    # just inside the range works
    assert tune_weights(preset, 0.2, zeta0 * 1.001).D > 0


def test_compliance_at_K_5_cannot_be_underdamped(preset):
    # the thesis' compliance design (K = 5, R = 1000) is overdamped even at D = 0
    with pytest.raises(ParameterError, match=r"damping_ratio = 0\.7: outside the reachable range \[1\.01"):
        tune_weights(preset, 5.0, 0.7, law="impedance")


def test_damping_above_the_reachable_range(preset):
    with pytest.raises(ParameterError, match=r"damping_ratio = 100000: outside the reachable range"):
        tune_weights(preset, 0.2, 1e5)


@pytest.mark.parametrize("kw, match", [
    (dict(stiffness=-1.0), "stiffness = -1.0"),
    (dict(stiffness=0.2, damping_ratio=math.nan), "damping_ratio"),
    (dict(stiffness=0.2, law="direct"), "law = 'direct'"),
    (dict(stiffness=0.2, R=0.0), "R = 0.0"),
    (dict(stiffness=0.2, q3=-1.0), "q3"),
])
def test_bad_arguments(preset, kw, match):
    with pytest.raises(ParameterError, match=match):
        tune_weights(preset, **kw)
