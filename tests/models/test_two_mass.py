"""Tests of the two-mass joint model, Henriksson 2000, eqs. (4.4)-(4.7)."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from forcekit._core.errors import ModelConsistencyWarning, ParameterError
from forcekit.models._presets import irb2000_joint1
from forcekit.models._two_mass import PhysicalParameters, TransferParameters, TwoMassJoint

# A consistent joint with roughly the preset's magnitudes (J1 = 1/700 kg m^2).
PHYS = dict(J1=1 / 700, J2=0.0019, k=16.4, d=0.003, D1=0.008, D2=0.014)

positive = st.floats(1e-3, 1e3, allow_nan=False, allow_infinity=False)
nonneg = st.one_of(st.just(0.0), st.floats(1e-3, 1e3))


def test_preset_reproduces_eq_4_7():
    # Henriksson 2000, eq. (4.7)
    j = irb2000_joint1()
    A = [[0, 1, 0, 0], [-11476, -8, 11476, 2], [0, 0, 0, 1], [8445, 2, -8445, -9]]
    np.testing.assert_array_equal(j.A, A)
    np.testing.assert_array_equal(j.B, [0, 700, 0, 0])
    np.testing.assert_array_equal(j.C, [1, 0, 0, 0])
    assert j.D == 0.0 and isinstance(j.D, float)
    assert j.theta == (-11476.0, -2.0, -6.0, 700.0, -7.0, 2.0, 8445.0)
    assert "4.7" in j.name
    assert j.state_names == ("phi1", "w1", "phi2", "w2") and j.n_states == 4


def test_matrices_are_read_only():
    j = irb2000_joint1()
    for arr in (j.A, j.B, j.C, j.B_load):
        with pytest.raises(ValueError):
            arr[0] = 1.0


def test_preset_natural_frequencies_match_thesis_and_poles_zeros():
    # Henriksson 2000, Fig. 4.6: wz ~ 92 rad/s, wp ~ 141 rad/s
    wz, wp = irb2000_joint1().natural_frequencies
    assert wz == pytest.approx(92, rel=0.015)
    assert wp == pytest.approx(141, rel=0.015)
    sys = irb2000_joint1().to_statespace()
    zeros, poles = control.zeros(sys), control.poles(sys)
    wz_ind = abs(zeros[np.argmax(zeros.imag)])
    wp_ind = abs(poles[np.argmax(poles.imag)])
    assert wz == pytest.approx(wz_ind, rel=1e-9)
    assert wp == pytest.approx(wp_ind, rel=1e-9)
    zz, zp = irb2000_joint1().damping_ratios
    assert 0 < zz < 0.1 and 0 < zp < 0.1   # "poorly damped"
    assert zp == pytest.approx(-poles[np.argmax(poles.imag)].real / wp_ind, rel=1e-9)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(J1=positive, J2=positive, k=positive, d=nonneg, D1=nonneg, D2=nonneg)
def test_physical_theta_physical_round_trip(J1, J2, k, d, D1, D2):
    j = TwoMassJoint.from_physical(J1, J2, k, d, D1, D2)
    assert j.is_consistent()
    assert j.consistency_residual < 1e-12
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelConsistencyWarning)
        p = j.physical()
    for name, want in dict(J1=J1, J2=J2, k=k, d=d, D1=D1, D2=D2).items():
        assert math.isclose(getattr(p, name), want, rel_tol=1e-12, abs_tol=0.0), name
    assert TwoMassJoint.from_theta(j.theta) == j


def test_zero_spring_damping_is_consistent():
    j = TwoMassJoint.from_physical(**{**PHYS, "d": 0.0})
    assert j.theta[1] == 0.0 and j.theta[5] == 0.0
    assert j.consistency_residual == 0.0 and j.is_consistent()
    assert "th6/th2" in j.consistency_report()


def test_preset_is_inconsistent_and_warns():
    j = irb2000_joint1()
    # th6/th2 = -1, th7/th1 = -0.7359
    assert j.consistency_residual == pytest.approx(abs(2 * -11476 - 8445 * -2) / (2 * 11476))
    assert not j.is_consistent()
    assert j.is_consistent(rtol=0.3)
    with pytest.warns(ModelConsistencyWarning, match="stiffness") as rec:
        p = j.physical()
    assert len(rec) == 1
    assert p.J1 == pytest.approx(1 / 700)
    assert p.J2 == pytest.approx(11476 / 700 / 8445)          # stiffness route
    assert p.d == pytest.approx(2 / 700)                       # motor side
    report = j.consistency_report()
    assert "-1" in report and "-0.735884" in report
    assert "NOT consistent" in report
    assert "0.0019413" in report and "0.00142857" in report   # both J2 routes


def test_b_load_uses_stiffness_route():
    j = TwoMassJoint.from_physical(**PHYS)
    np.testing.assert_allclose(j.B_load, [0, 0, 0, -1 / PHYS["J2"]], rtol=1e-12)
    pre = irb2000_joint1()
    np.testing.assert_allclose(pre.B_load, [0, 0, 0, -8445 * 700 / 11476], rtol=1e-12)


def test_statespace_round_trip():
    for j in (irb2000_joint1(), TwoMassJoint.from_physical(**PHYS)):
        sys = j.to_statespace()
        assert sys.input_labels == ["tau"] and sys.output_labels == ["phi1"]
        assert sys.state_labels == list(j.state_names)
        back = TwoMassJoint.from_statespace(sys, name=j.name)
        # th3 is read back as (th2 + th3) - th2: equal up to rounding
        np.testing.assert_allclose(back.theta, j.theta, rtol=1e-12)
    assert TwoMassJoint.from_statespace(irb2000_joint1().to_statespace()).theta == \
        irb2000_joint1().theta


def _broken(mat, idx, value):
    j = irb2000_joint1()
    m = dict(A=j.A.copy(), B=j.B.reshape(4, 1).copy(), C=j.C.reshape(1, 4).copy(), D=[[0.0]])
    m[mat] = np.array(m[mat], dtype=float)
    m[mat][idx] = value
    return control.ss(m["A"], m["B"], m["C"], m["D"])


@pytest.mark.parametrize("mat, idx, value, why", [
    ("A", (0, 2), 0.5, "no pole at s = 0"), ("A", (1, 2), 1.0, "no pole at s = 0"),
    ("C", (0, 1), 1.0, "relative degree 1"), ("D", (0, 0), 1.0, "relative degree 0")])
def test_from_statespace_rejects_broken_structure(mat, idx, value, why):
    # not a (4.5) transfer function: refused with the reason and the entry that leaves (4.5)
    with pytest.raises(ParameterError, match=rf"{why}.*{mat}\[{idx[0]},{idx[1]}\]"):
        TwoMassJoint.from_statespace(_broken(mat, idx, value))


@pytest.mark.parametrize("mat, idx, value", [("A", (2, 3), 2.0), ("B", (2, 0), 1.0)])
def test_from_statespace_reads_other_coordinates_of_a_45_transfer_function(mat, idx, value):
    # these entries leave the (4.5) coordinates but not its transfer-function form
    # (phi2' = 2 w2 rescales w2; torque into phi2' keeps relative degree 2 and the
    # integrator), so any realisation of the same transfer function is accepted
    sys = _broken(mat, idx, value)
    j = TwoMassJoint.from_statespace(sys)
    w = 1j * np.logspace(0, 4, 200)
    np.testing.assert_allclose(j.to_statespace()(w), sys(w), rtol=1e-6)


def test_from_statespace_rejects_wrong_size():
    with pytest.raises(ParameterError, match="4 states"):
        TwoMassJoint.from_statespace(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))


def _monic_tf(sys):
    """Numerator and denominator of a SISO tf, divided by the leading denominator
    coefficient, with leading round-off coefficients dropped."""
    num, den = (np.asarray(p, dtype=float) for p in (sys.num[0][0], sys.den[0][0]))
    num = num[np.argmax(abs(num) > 1e-9 * abs(num).max()):]
    return num / den[0], den / den[0]


def test_transfer_function_matches_statespace():
    for j in (irb2000_joint1(), TwoMassJoint.from_physical(**PHYS)):
        num_ref, den_ref = _monic_tf(control.tf(j.to_statespace()))
        num, den = _monic_tf(j.transfer_function())
        np.testing.assert_allclose(num, num_ref, rtol=1e-9)
        # the constant term is exactly 0 in ours, round-off in the reference
        np.testing.assert_allclose(den[:-1], den_ref[:-1], rtol=1e-9)
        assert den[-1] == 0.0 and abs(den_ref[-1]) < 1e-9 * abs(den_ref).max()


def test_transfer_parameters_independent_computation():
    for j in (irb2000_joint1(), TwoMassJoint.from_physical(**PHYS)):
        tp = j.transfer_parameters()
        num, den = _monic_tf(control.tf(j.to_statespace()))
        assert tp.K == pytest.approx(num[0], rel=1e-9)
        z = np.roots(num)
        z = z[np.argmax(z.imag)]
        assert tp.wz == pytest.approx(abs(z), rel=1e-9)
        assert tp.zz == pytest.approx(-z.real / abs(z), rel=1e-7)
        p = np.roots(den[:-1])             # drop the pole at s = 0
        pc, pr = p[np.argmax(p.imag)], p[np.argmin(abs(p.imag))]
        assert tp.wp == pytest.approx(abs(pc), rel=1e-9)
        assert tp.zp == pytest.approx(-pc.real / abs(pc), rel=1e-7)
        assert tp.T == pytest.approx(-1 / pr.real, rel=1e-7)


@pytest.mark.parametrize("phys", [PHYS, {**PHYS, "d": 0.0}, {**PHYS, "D2": 0.003},
                                  {**PHYS, "J2": 0.02, "k": 50.0}])
def test_from_transfer_parameters_recovers_consistent_theta(phys):
    j = TwoMassJoint.from_physical(**phys)
    back = TwoMassJoint.from_transfer_parameters(j.transfer_parameters())
    np.testing.assert_allclose(back.theta, j.theta, rtol=1e-6, atol=1e-9)
    assert back.is_consistent()


def test_from_transfer_parameters_of_preset_gives_consistent_equivalent():
    # The 7-theta form has one more parameter than (4.4): a consistent model with
    # the preset's transfer function exists and differs from (4.7) only in theta.
    pre = irb2000_joint1()
    tp = pre.transfer_parameters()
    c = TwoMassJoint.from_transfer_parameters(tp)
    assert c.is_consistent()
    assert not np.allclose(c.theta, pre.theta, rtol=1e-3)
    ctp = c.transfer_parameters()
    for f in ("K", "T", "zz", "wz", "zp", "wp"):
        assert getattr(ctp, f) == pytest.approx(getattr(tp, f), rel=1e-9)


def test_transfer_parameters_rejects_real_poles():
    # Very heavy friction: all poles of the cubic real.
    j = TwoMassJoint.from_physical(J1=1.0, J2=1.0, k=1.0, d=0.0, D1=100.0, D2=100.0)
    with pytest.raises(ParameterError, match="complex pole pair"):
        j.transfer_parameters()


def test_pole_at_zero_gives_infinite_T():
    j = TwoMassJoint.from_physical(**{**PHYS, "D1": 0.0, "D2": 0.0})
    tp = j.transfer_parameters()
    assert tp.T == math.inf
    back = TwoMassJoint.from_transfer_parameters(tp)
    np.testing.assert_allclose(back.theta, j.theta, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("theta, match", [
    ((-1.0, -2.0, -3.0, 4.0, -5.0, 6.0), r"TwoMassJoint\.theta = .*expected 7"),
    ((-1.0, float("nan"), -3.0, 4.0, -5.0, 6.0, 7.0), r"TwoMassJoint\.th2 = nan"),
    ((-1.0, -2.0, -3.0, 0.0, -5.0, 6.0, 7.0), r"TwoMassJoint\.th4 = 0\.0: expected a number > 0"),
    ((-1.0, -2.0, -3.0, -4.0, -5.0, 6.0, 7.0), r"TwoMassJoint\.th4 = -4\.0"),
    ((1.0, -2.0, -3.0, 4.0, -5.0, 6.0, 7.0), r"TwoMassJoint\.th1 = 1\.0: expected a number < 0"),
    ((-1.0, -2.0, -3.0, 4.0, -5.0, 6.0, -7.0), r"TwoMassJoint\.th7 = -7\.0"),
])
def test_bad_theta(theta, match):
    with pytest.raises(ParameterError, match=match):
        TwoMassJoint.from_theta(theta)


def test_bad_physical():
    with pytest.raises(ParameterError, match=r"PhysicalParameters\.J1 = -1\.0: expected .* > 0"):
        TwoMassJoint.from_physical(**{**PHYS, "J1": -1.0})
    with pytest.raises(ParameterError, match=r"PhysicalParameters\.d = -0\.1: expected .* >= 0"):
        PhysicalParameters(**{**PHYS, "d": -0.1})
    with pytest.raises(ParameterError, match=r"PhysicalParameters\.k = nan"):
        PhysicalParameters(**{**PHYS, "k": float("nan")})
    with pytest.raises(ParameterError, match=r"TransferParameters\.wp = 0\.0"):
        TransferParameters(K=700, T=0.15, zz=0.05, wz=92, zp=0.04, wp=0.0)


def test_with_name_and_repr():
    j = irb2000_joint1().with_name("copy")
    assert j.name == "copy" and j.theta == irb2000_joint1().theta
    assert repr(j) == "TwoMassJoint(theta=(-11476, -2, -6, 700, -7, 2, 8445), name='copy')"
