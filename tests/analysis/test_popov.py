"""Popov and circle criteria: the thesis' contact loop (Fig 6.2) and textbook Lur'e systems.

Analytic references are derived in the tests themselves (Routh-Hurwitz for the
linear-gain limit, closed-form minima of Re G and of the Popov function), for
Lur'e loops G(s) in negative feedback with phi in the sector [0, k], as in
Khalil, *Nonlinear Systems*, 3rd ed., 2002, sec. 7.1 (circle criterion,
sec. 7.1.1; Popov criterion, sec. 7.1.2; the third-order plants with real poles
there, e.g. G = 24/((s+1)(s+2)(s+3)) = 4/((s+1)(s/2+1)(s/3+1))).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forcekit import ParameterError
from forcekit.analysis import (LureSystem, circle_criterion, contact_lure_system, contact_slope,
                               hurwitz_limit, impedance_popov, plot_popov, popov_criterion, popov_lmi,
                               popov_sweep)
from forcekit.control import lqr_design


@pytest.fixture(scope="module")
def thesis(preset):
    """K = 40, D = 1, R = 1000 on model (4.7): the case of Fig 6.2."""
    return impedance_popov(preset, 40.0, 1.0, 1000.0, k=5.0)


# --- the thesis' case (sec. 6.3, Fig 6.2) ------------------------------------------------

def test_thesis_force_scaling_and_slope(thesis):
    # sec. 6.3: "In this case we get c = 0.005"; slope c k with k = 5 N/rad
    assert thesis.c == pytest.approx(0.005, rel=0.01)
    assert thesis.slope == pytest.approx(thesis.c * 5.0, rel=1e-15)
    assert thesis.slope == pytest.approx(0.025, rel=0.01)


def test_thesis_kmax_far_above_contact_slope(thesis):
    # sec. 6.3: "we conclude that we have a large stability margin"
    assert thesis.certified
    assert thesis.slope / thesis.kmax <= 0.1
    assert thesis.margin > 50
    # the Fig 6.2 window (-0.8 .. 0.4) shows -1/kmax: it lies inside it
    assert -0.8 < -1.0 / thesis.kmax < 0.0


def test_thesis_sweep_and_lmi_agree(thesis):
    a = thesis.analysis
    assert a.status == "optimal"
    assert a.relative_difference <= 0.01
    assert a.relative_difference < 1e-4       # in practice far better than the required 1 %
    assert a.lmi.multiplier == pytest.approx(a.sweep.multiplier, rel=0.01)


def test_thesis_circle_popov_hurwitz_order(thesis):
    a = thesis.analysis
    assert thesis.slope < a.circle.kmax < a.kmax < a.hurwitz
    # the circle limit is -1/min Re G: check the minimum on an independent dense grid
    w = np.linspace(0.0, 400.0, 400001)
    G = a.system.frequency_response(w)
    assert a.circle.min_real <= G.real.min() + 1e-12
    assert a.circle.min_real == pytest.approx(G.real.min(), rel=1e-6)


def test_thesis_popov_inequality_holds_on_a_dense_grid(thesis):
    # Re[(1 + j w q) G(jw)] + 1/k > 0 for k just below kmax, on a grid the sweep never saw
    a = thesis.analysis
    q, k = a.multiplier, a.kmax * (1 - 1e-6)
    w = np.concatenate([np.linspace(0, 1000, 200001), np.geomspace(1e3, 1e6, 3001)])
    G = a.system.frequency_response(w)
    assert np.all((G * (1 + 1j * w * q)).real + 1.0 / k > 0)
    # ... and no multiplier does better: slightly above kmax the inequality fails for every q
    for qq in np.linspace(0.0, 10 * q, 201):
        assert np.min((G * (1 + 1j * w * qq)).real) + 1.0 / (a.kmax * 1.001) < 0


def test_sign_convention_against_the_closed_loop(preset):
    """u = -L x - c F, F = k (x3 - xc) in contact: the loop matrix is A - B L - c k B e3^T."""
    fb = lqr_design(preset, 40.0, 1.0, 1000.0)
    sys = contact_lure_system(preset, fb)
    A, B = np.asarray(preset.A), np.asarray(preset.B)
    e3 = np.array([0.0, 0.0, 1.0, 0.0])
    k_env = 5.0
    contact_loop = A - np.outer(B, fb.L) - fb.c * k_env * np.outer(B, e3)
    np.testing.assert_allclose(sys.closed_loop(contact_slope(fb.c, k_env)), contact_loop, rtol=0, atol=1e-12)
    kmax = popov_sweep(sys).kmax
    # every linear gain in the certified sector gives a Hurwitz loop (the sector contains them)
    for s in np.linspace(0.0, kmax, 60):
        assert np.all(np.linalg.eigvals(A - np.outer(B, fb.L) - s * np.outer(B, e3)).real < 0)
    # with the opposite sign (positive feedback) the same slopes would not all be stable
    # (G(0) > 0: positive feedback with gain 1/G(0) puts a pole at the origin)
    g0 = float(sys.frequency_response([0.0])[0].real)
    assert g0 > 0 and 1.0 / g0 < kmax
    assert np.max(np.linalg.eigvals(sys.closed_loop(-1.5 / g0)).real) > 0
    # above the linear-gain limit the loop is unstable: kmax is below that limit
    h = hurwitz_limit(sys)
    assert kmax < h
    assert np.max(np.linalg.eigvals(sys.closed_loop(h * 1.01)).real) > 0
    assert np.max(np.linalg.eigvals(sys.closed_loop(h * 0.99)).real) < 0


def test_thesis_to_dict_is_the_cli_document(thesis):
    d = thesis.to_dict()
    for key in ("kmax", "multiplier", "slope", "c", "circle_kmax"):
        assert isinstance(d[key], float)
    json.dumps(d, allow_nan=False)
    assert d["kmax_lmi"] == pytest.approx(d["kmax"], rel=0.01)


def test_popov_plot_thesis_style(thesis):
    fig = plot_popov(thesis)
    ax = fig.axes[0]
    assert ax.get_title() == "Popov plot for ss(A-B*L,B,[0 0 1 0],0)"
    assert "Re G" in ax.get_xlabel() and "Im G" in ax.get_ylabel()
    # the Popov line passes through -1/kmax on the real axis with slope 1/q
    line = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"][0]
    x, y = line.get_data()
    slope = (y[1] - y[0]) / (x[1] - x[0])
    assert slope == pytest.approx(1.0 / thesis.multiplier, rel=1e-9)
    assert y[0] - slope * (x[0] + 1.0 / thesis.kmax) == pytest.approx(0.0, abs=1e-9)
    lo, hi = ax.get_xlim()
    assert lo < -1.0 / thesis.kmax < hi


# --- textbook Lur'e systems with known limits ----------------------------------------------

def test_triple_pole():
    """G = 1/(s+1)^3.

    Routh on (s+1)^3 + k = s^3 + 3 s^2 + 3 s + 1 + k: 9 > 1 + k, so the
    linear-gain limit is 8 (Nyquist: G(j sqrt 3) = -1/8).  Re G = (1 - 3 w^2)/(1 + w^2)^3
    is smallest at w = 1, -1/4: circle limit 4.  With q = 1 the Popov function is
    (1 - w^2)/(1 + w^2)^2, smallest at w^2 = 3, -1/8: Popov attains 8.
    """
    sys = LureSystem.from_transfer_function([1.0], [1.0, 3.0, 3.0, 1.0])
    a = popov_criterion(sys)
    assert a.hurwitz == pytest.approx(8.0, rel=1e-9)
    assert a.circle.kmax == pytest.approx(4.0, rel=1e-9)
    assert a.circle.frequency == pytest.approx(1.0, rel=1e-4)
    assert a.kmax == pytest.approx(8.0, rel=1e-8)
    assert a.multiplier == pytest.approx(1.0, rel=1e-3)
    assert a.lmi.kmax == pytest.approx(8.0, rel=1e-5)
    assert a.relative_difference <= 0.01
    assert math.sqrt(3.0) == pytest.approx(a.sweep.critical_frequencies[0], rel=1e-4)
    w = np.geomspace(1e-3, 1e3, 20001)
    h = (1 - w ** 2) / (1 + w ** 2) ** 2
    G = sys.frequency_response(w)
    np.testing.assert_allclose((G * (1 + 1j * w)).real, h, rtol=1e-9, atol=1e-15)


def _min_rational(num_u: np.ndarray, den_u: np.ndarray) -> float:
    """min over u = w^2 >= 0 of num(u)/den(u): the real roots of num' den - num den' = 0."""
    d = np.polysub(np.polymul(np.polyder(num_u), den_u), np.polymul(num_u, np.polyder(den_u)))
    roots = [r.real for r in np.roots(d) if abs(r.imag) < 1e-9 and r.real >= 0] + [0.0]
    return min(np.polyval(num_u, u) / np.polyval(den_u, u) for u in roots)


@pytest.mark.parametrize("gain", [1.0, 24.0])
def test_three_real_poles(gain):
    """G = g/((s+1)(s+2)(s+3)), den = s^3 + 6 s^2 + 11 s + 6.

    Routh: 6 * 11 > 6 + g k, so the linear-gain limit is 60/g (Nyquist crosses
    at w^2 = 11 where G = g/(6 - 66)).  Re G = g (6 - 6u)/((6 - 6u)^2 + u (11 - u)^2),
    u = w^2; its minimum gives the circle limit.  Popov reaches the Nyquist limit
    with q = 6/11 (the tangent at the crossing).
    """
    sys = LureSystem.from_transfer_function([gain], [1.0, 6.0, 11.0, 6.0])
    a = popov_criterion(sys)
    assert a.hurwitz == pytest.approx(60.0 / gain, rel=1e-9)
    num_u = gain * np.array([-6.0, 6.0])
    den_u = np.polyadd(np.polymul([-6.0, 6.0], [-6.0, 6.0]), np.polymul([1.0, 0.0], np.polymul([-1.0, 11.0], [-1.0, 11.0])))
    circle = -1.0 / _min_rational(num_u, den_u)
    assert a.circle.kmax == pytest.approx(circle, rel=1e-9)
    assert a.kmax == pytest.approx(60.0 / gain, rel=1e-8)
    assert a.multiplier == pytest.approx(6.0 / 11.0, rel=1e-3)
    assert a.relative_difference <= 0.01
    assert a.circle.kmax < a.kmax


def test_second_order_popov_unbounded_circle_finite():
    """G = 1/((s+1)(s+2)): Re[(1 + j w q) G] = (2 + (3q - 1) w^2)/|D|^2 >= 0 for q >= 1/3,
    so every finite slope is certified (kmax = inf), as the linear gains all are
    (s^2 + 3 s + 2 + k); the circle criterion is finite: Re G = (2 - u)/((2 - u)^2 + 9 u)."""
    sys = LureSystem.from_transfer_function([1.0], [1.0, 3.0, 2.0])
    a = popov_criterion(sys)
    assert math.isinf(a.kmax) and math.isinf(a.lmi.kmax) and math.isinf(a.hurwitz)
    assert a.relative_difference == 0.0
    assert a.multiplier == pytest.approx(1.0 / 3.0, rel=1e-3)
    num_u = np.array([-1.0, 2.0])
    den_u = np.polyadd(np.polymul([-1.0, 2.0], [-1.0, 2.0]), [9.0, 0.0])
    assert a.circle.kmax == pytest.approx(-1.0 / _min_rational(num_u, den_u), rel=1e-9)
    assert a.to_dict()["kmax"] is None        # JSON: inf is null


def test_from_control_and_realisation_invariance():
    import control

    G = control.tf([24.0], [1.0, 6.0, 11.0, 6.0])
    s1 = LureSystem.from_control(G)
    T = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 3.0], [1.0, 0.0, 1.0]])
    Ti = np.linalg.inv(T)
    s2 = LureSystem(Ti @ s1.A @ T, Ti @ s1.B, s1.C @ T)
    assert popov_sweep(s2).kmax == pytest.approx(popov_sweep(s1).kmax, rel=1e-9)
    assert popov_lmi(s2).kmax == pytest.approx(2.5, rel=1e-5)


def test_scs_agrees_with_clarabel():
    sys = LureSystem.from_transfer_function([1.0], [1.0, 3.0, 3.0, 1.0])
    assert popov_lmi(sys, solver="SCS").kmax == pytest.approx(8.0, rel=1e-3)


# --- property: random stable Lur'e systems ---------------------------------------------------

@st.composite
def stable_systems(draw):
    n = draw(st.integers(2, 5))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    # poles: real ones and lightly to well damped pairs, magnitudes 0.1 .. 100
    poles = []
    while len(poles) < n:
        mag = 10 ** rng.uniform(-1, 2)
        if n - len(poles) >= 2 and rng.random() < 0.6:
            zeta = 10 ** rng.uniform(-2, 0)
            wd = mag * math.sqrt(1 - zeta ** 2)
            poles += [complex(-zeta * mag, wd), complex(-zeta * mag, -wd)]
        else:
            poles.append(complex(-mag, 0))
    den = np.real(np.poly(poles))
    m = int(rng.integers(0, n))                # relative degree >= 1
    num = rng.normal(size=m + 1)
    num[0] = abs(num[0]) + 0.1
    return LureSystem.from_transfer_function(num * den[-1] / max(abs(num[-1]), 1e-3), den)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(stable_systems())
def test_random_systems_circle_popov_hurwitz_and_two_methods(sys):
    a = popov_criterion(sys)
    assert a.sweep.status == "optimal"
    # circle <= Popov <= linear-gain limit
    assert a.circle.kmax <= a.kmax * (1 + 1e-9)
    assert a.kmax <= a.hurwitz * (1 + 1e-6)
    if a.lmi.ok and math.isfinite(a.kmax) and not a.sweep.multiplier_at_bound:
        assert a.relative_difference <= 0.01
    # every linear gain in the certified sector is stabilising
    top = a.kmax if math.isfinite(a.kmax) else 1e3
    for k in np.linspace(0.0, top * (1 - 1e-6), 12):
        assert np.max(np.linalg.eigvals(sys.closed_loop(k)).real) < 0


# --- errors ----------------------------------------------------------------------------------

def test_unstable_linear_part_is_refused():
    sys = LureSystem.from_transfer_function([1.0], [1.0, 0.0, 1.0])   # poles on the axis
    with pytest.raises(ParameterError, match="Hurwitz"):
        popov_sweep(sys)
    with pytest.raises(ParameterError, match="Hurwitz"):
        circle_criterion(sys)


def test_unknown_solver_names_the_installed_ones():
    sys = LureSystem.from_transfer_function([1.0], [1.0, 3.0, 3.0, 1.0])
    with pytest.raises(ParameterError, match="installed solvers .*CLARABEL"):
        popov_lmi(sys, solver="NO_SUCH_SOLVER")


def test_solver_failure_is_reported_not_a_result():
    sys = LureSystem.from_transfer_function([1.0], [1.0, 3.0, 3.0, 1.0])
    r = popov_lmi(sys, solver_options={"max_iter": 2})
    assert r.status == "numerical trouble" and math.isnan(r.kmax) and not r.ok
    assert not r.certifies(0.1)
    assert "status" in r.message


def test_bad_systems():
    with pytest.raises(ParameterError):
        LureSystem.from_transfer_function([1.0, 0.0], [1.0, 1.0])     # not strictly proper
    with pytest.raises(ParameterError):
        LureSystem(np.eye(2), [1.0, 0.0, 0.0], [1.0, 0.0])
    with pytest.raises(ParameterError):
        LureSystem(-np.eye(2), [1.0, np.nan], [1.0, 0.0])
