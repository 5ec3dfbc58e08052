"""The discrete force-control laws: analytic references (the contract: test_conformance.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from forcekit import ParameterError
from forcekit.control import (
    ComplianceController,
    DirectForceController,
    ImpedanceController,
    Measurement,
    impedance_equilibrium,
)


def meas(q=0.0, F=0.0, r=0.0, t=0.0, truth=None):
    return Measurement(t=t, position=q, force=F, reference=r, true_state=truth).to_array()


def test_p_impedance_is_kc_times_yi():
    # eqs. (5.2)-(5.3) with a constant error: the filtered derivative is zero
    c = ImpedanceController(K=5.0, D=1.0, Kc=0.02)
    s = c.initial_state(2.0, 10.0)
    for _ in range(3):
        u = c.step(s, meas(q=2.0, F=1.5, r=10.0))
        assert u == pytest.approx(0.02 * (5.0 * 8.0 - 1.5))


def test_pi_impedance_integrates_yi():
    # eq. (5.4): u_n = Kc (yi + n Ts yi / Ti) for a constant yi
    c = ImpedanceController(K=2.0, D=0.0, Kc=0.05, Ti=0.5)
    s = c.initial_state(0.0, 1.0)
    yi = 2.0 * 1.0
    for n in range(5):
        assert c.step(s, meas(q=0.0, r=1.0)) == pytest.approx(0.05 * (yi + n * c.Ts * yi / 0.5))


def test_back_calculation_bounds_the_integrator():
    # saturated with a persistent error, back-calculation settles where
    # Kc yi / Ti + (u - v) / Tt = 0, i.e. v = umax + Tt Kc yi / Ti
    Kc, Ti, Tt, umax, yi = 0.02, 2.0, 0.5, 0.1, 50.0
    c = ImpedanceController(K=5.0, D=0.0, Kc=Kc, Ti=Ti, torque_limit=umax, tracking_time=Tt)
    s = c.initial_state(0.0, 10.0)
    for _ in range(5000):
        u = c.step(s, meas(q=0.0, r=10.0))
    assert u == umax
    assert Kc * yi + s[0] == pytest.approx(umax + Tt * Kc * yi / Ti, rel=1e-6)


def test_filtered_derivative_is_the_ramp_invariant_equivalent_of_s_over_tf_s_plus_1():
    Tf, Ts = 0.01, 0.005
    c = ImpedanceController(K=0.0, D=1.0, Kc=1.0, Ts=Ts, derivative_time_constant=Tf)
    rng = np.random.default_rng(0)
    q = np.cumsum(rng.normal(size=200)) * 0.01
    s = c.initial_state(q[0], 0.0)
    u = np.array([c.step(s, meas(q=qi, r=0.0)) for qi in q])
    # independent route: SciPy's first-order-hold (ramp-invariant) discretisation on e = -q
    ss = tuple(np.array([[x / Tf]]) for x in (-1.0, 1.0, -1.0, 1.0))
    sysd = signal.cont2discrete(ss, Ts, method="foh")
    _, y, _ = signal.dlsim(sysd[:4] + (Ts,), -q, x0=[-q[0]])
    # SciPy's FOH state is a shifted one, so the start differs; the difference
    # decays as a^k = exp(-k Ts / Tf): compare once it is below 1e-12
    np.testing.assert_allclose(u[60:], y.ravel()[60:], atol=1e-9)


def test_prefilter_is_first_order_lag():
    Tp, Ts = 0.4, 0.005
    c = ImpedanceController(K=1.0, D=0.0, Kc=1.0, Ts=Ts, prefilter_time_constant=Tp)
    s = c.initial_state(0.0, 1.0)
    u = np.array([c.step(s, meas(q=0.0, r=1.0)) for _ in range(100)])
    t = np.arange(100) * Ts
    np.testing.assert_allclose(u, 1 - np.exp(-t / Tp), atol=1e-12)


def test_true_velocity_reads_state_only_when_asked():
    c = ImpedanceController(K=0.0, D=2.0, Kc=1.0, velocity="true")
    s = c.initial_state(0.0, 0.0)
    assert c.step(s, meas(truth=(0.0, 3.0, 0.0, 0.0))) == pytest.approx(-6.0)


def test_direct_force_stationary_and_antiwindup():
    c = DirectForceController(force_gain=0.1, force_integral_time=0.2, position_gain=1.0,
                              velocity_gain=0.05, torque_limit=0.5)
    s = c.initial_state(3.0, 4.0)
    # at the reference force and at rest: the integrator holds, no torque
    assert c.step(s, meas(q=3.0 + 0.1 * 0.0, F=4.0, r=4.0)) == pytest.approx(0.0)
    # no contact (F = 0) and the arm blocked: torque saturates, integrator frozen
    integ = []
    for _ in range(400):
        u = c.step(s, meas(q=3.0, F=0.0, r=4.0))
        integ.append(s[0])
    assert u == 0.5
    assert integ[-1] == integ[-2]  # conditional integration stopped it
    assert abs(integ[-1]) < 0.5 / 1.0 + 1e-9  # bounded by what the torque limit allows


def test_impedance_equilibrium_thesis_numbers():
    # thesis 5.5: K = 5, k = 5, xr = 10, xc = 7 -> x_inf = 8.5 rad, F_inf = 7.5 N
    assert impedance_equilibrium(5, 5, 10, 7) == pytest.approx((8.5, 7.5))
    assert impedance_equilibrium(1, 5, 10, 7) == pytest.approx((7.5, 2.5))
    assert impedance_equilibrium(5, 5, 6, 7) == (6.0, 0.0)  # reference before the surface


# the contract (finite, limited, in place, blind to the truth, both engines, the runtime)
# is checked over every registered law in test_conformance.py


@pytest.mark.parametrize("make, match", [
    (lambda: ImpedanceController(K=-1.0, D=1.0), r"ImpedanceController\.K = -1\.0"),
    (lambda: ImpedanceController(K=1.0, D=math.nan), r"ImpedanceController\.D"),
    (lambda: ImpedanceController(K=1.0, D=1.0, Kc=0.0), r"Kc = 0\.0: expected a number > 0"),
    (lambda: ImpedanceController(K=1.0, D=1.0, velocity="guess"), "velocity"),
    (lambda: ImpedanceController(K=1.0, D=1.0, torque_limit=-1), "torque_limit"),
    (lambda: ComplianceController(K="stiff", D=1.0), r"ComplianceController\.K"),
    (lambda: DirectForceController(0.1, 0.1, 1.0, 0.1, position_limits=(5, 1)), "position_limits"),
    (lambda: Measurement(t=0.0, position=math.nan), r"Measurement\.position"),
])
def test_bad_parameters(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_position_limits_of_wrong_length():
    with pytest.raises(ParameterError, match="position_limits"):
        DirectForceController(0.1, 0.1, 1.0, 0.1, position_limits=(1, 2, 3))


def test_filtered_derivative_reads_a_ramp_slope_exactly():
    # s/(Tf s + 1) on a ramp of slope v settles at v; a zero-order-hold
    # discretisation would give Ts / ((1 - a) Tf) v = 1.27 v at Ts = 5 ms, Tf = 10 ms
    c = ImpedanceController(K=0.0, D=1.0, Kc=1.0)
    s = c.initial_state(0.0, 0.0)
    u = [c.step(s, meas(q=0.3 * k * c.Ts, r=0.0)) for k in range(200)]
    assert u[-1] == pytest.approx(-0.3, rel=1e-9)
