"""python-control systems as plants: any realisation of the (4.5) transfer functions (issue 9, item 5).

The independent route is python-control itself: ``similarity_transform`` makes the
realisations, ``ss2tf`` and ``minreal`` check that the joint read back has the
same transfer functions.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import ImpedanceController
from forcekit.models import TwoMassJoint, two_mass_from_lti
from forcekit.simulation import simulate

LAW = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)


def full_system(joint: TwoMassJoint) -> control.StateSpace:
    """(tau, load) -> (phi1, phi2) in the coordinates of (4.5)."""
    return control.ss(joint.A, np.column_stack([joint.B, joint.B_load]),
                      np.vstack([joint.C, np.eye(4)[2]]), np.zeros((2, 2)),
                      inputs=["tau", "load"], outputs=["phi1", "phi2"])


def scrambled(sys: control.StateSpace, seed: int) -> control.StateSpace:
    """The same system in random coordinates z = T x."""
    T = np.random.default_rng(seed).normal(size=(sys.nstates, sys.nstates))
    return control.similarity_transform(sys, T)


def random_joints(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        J1, J2 = 10 ** rng.uniform(-3.5, -1.5, 2)
        k = 10 ** rng.uniform(0, 2)
        d, D1, D2 = 10 ** rng.uniform(-4, -2, 3)
        yield TwoMassJoint.from_physical(J1, J2, k, d, D1, D2)


def monic(tf):
    num, den = (np.asarray(p, float) for p in (tf.num[0][0], tf.den[0][0]))
    return num / den[0], den / den[0]


@pytest.mark.parametrize("ins, outs, seventh", [
    (["tau", "load"], ["phi1"], "load"), (["tau"], ["phi1", "phi2"], "phi2"),
    (["tau", "load"], ["phi1", "phi2"], "load"), (["tau"], ["phi1"], "consistency")])
def test_any_realisation_gives_back_the_joint(ins, outs, seventh):
    for i, joint in enumerate(random_joints(6)):
        sys = scrambled(full_system(joint), seed=i)[outs, ins]
        assert not np.allclose(sys.A, joint.A)         # really other coordinates
        conv = two_mass_from_lti(sys)
        assert seventh in conv.seventh
        np.testing.assert_allclose(conv.joint.theta, joint.theta, rtol=1e-7)
        assert conv.discrepancy < 1e-5
        assert len(conv.channels) == len(ins) * len(outs)
        # independently: python-control's transfer function of the joint read back
        num, den = monic(control.ss2tf(conv.joint.to_statespace()))
        num0, den0 = monic(control.minreal(control.ss2tf(sys[0, 0]), verbose=False))
        np.testing.assert_allclose(num[-3:], num0[-3:], rtol=1e-7)   # leading round-off dropped
        np.testing.assert_allclose(den[:-1], den0[:-1], rtol=1e-7)


def test_the_load_input_fixes_an_inconsistent_theta(preset):
    # the preset's free fit is not one physical model (th6/th2 != th7/th1): tau -> phi1
    # alone cannot tell its seventh theta, the load channel can
    assert not preset.is_consistent()
    sys = scrambled(full_system(preset), seed=3)
    np.testing.assert_allclose(TwoMassJoint.from_statespace(sys[0, :]).theta, preset.theta, rtol=1e-9)
    alone = two_mass_from_lti(sys[0, 0])
    assert alone.joint.is_consistent() and alone.discrepancy < 1e-6   # same tau -> phi1, consistent
    assert TwoMassJoint.from_statespace(preset.to_statespace()).theta == preset.theta  # exact as before


def test_non_minimal_and_transfer_function_forms(preset):
    base = full_system(preset)[0, :]
    # an extra state that the output does not see: cancelled before reading
    A = np.block([[base.A, np.zeros((4, 1))], [np.zeros((1, 4)), np.array([[-3.0]])]])
    extra = control.ss(A, np.vstack([base.B, [[1.0, 0.0]]]), np.hstack([base.C, [[0.0]]]), base.D,
                       inputs=["tau", "load"], outputs=["phi1"])
    tf = control.tf(base)
    assert tf.input_labels == ["tau", "load"]
    for sys in (extra, tf):
        np.testing.assert_allclose(TwoMassJoint.from_statespace(sys).theta, preset.theta, rtol=1e-8)


def test_simulate_runs_a_python_control_plant(preset, screen):
    kw = dict(duration=3.0, reference=10.0, contact=screen, surface=0.05)
    ref = simulate(preset, LAW, **kw)
    for plant in (scrambled(full_system(preset), 7)[0, :], control.tf(full_system(preset))):
        res = simulate(plant, LAW, meta={"label": "lti"}, **kw)
        np.testing.assert_allclose(res.x, ref.x, rtol=1e-7, atol=1e-9 * np.abs(ref.x).max())
        assert res.meta["label"] == "lti"
        assert res.meta["plant"]["discrepancy"] < 1e-6
        assert "load" in res.meta["plant"]["seventh_theta_from"]


def test_batch_takes_a_python_control_plant(preset, screen):
    from forcekit.simulation import simulate_batch

    kw = dict(params={"K": [1.0, 5.0]}, duration=1.0, reference=10.0, contact=screen, surface=0.05)
    a = simulate_batch(preset, LAW, **kw)
    b = simulate_batch(scrambled(full_system(preset), 2)[0, :], LAW, **kw)
    np.testing.assert_allclose(b.final_state, a.final_state, rtol=1e-7)


def _ss(A, B, C, D=None, **names):
    A = np.atleast_2d(A)
    D = np.zeros((np.shape(C)[0], np.shape(B)[1])) if D is None else D
    return control.ss(A, B, C, D, **names)


@pytest.mark.parametrize("make, words", [
    (lambda j: _ss([[-1.0]], [[1.0]], [[1.0]]), ["1 poles", "4 states"]),
    (lambda j: control.tf([1.0, 1.0, 1.0, 1.0], [1.0, 2.0, 3.0, 4.0, 0.0]), ["relative degree 1", "expected 2"]),
    (lambda j: control.tf([1.0], [1.0, 2.0, 3.0, 4.0, 5.0]), ["relative degree 4"]),
    (lambda j: control.tf([1.0, 2.0, 3.0], [1.0, 2.0, 3.0, 4.0, 5.0]), ["no pole at s = 0"]),
    (lambda j: _ss(j.A, np.column_stack([j.B, j.B, j.B]), j.C.reshape(1, 4)), ["3 inputs"]),
    (lambda j: control.ss(j.A, j.B.reshape(4, 1), j.C.reshape(1, 4), 0, dt=0.005), ["dt = 0.005", "continuous"]),
    (lambda j: _ss(j.A, np.column_stack([j.B, j.B_load]), j.C.reshape(1, 4), inputs=["tau", "F"]),
     ["input 'F'", "'load'"]),
    (lambda j: _ss(j.A, np.column_stack([j.B, 2 * j.B_load]), j.C.reshape(1, 4), inputs=["tau", "load"]),
     ["channel load -> phi1 differs", "rtol 0.0001"]),
    (lambda j: _ss(j.A, j.B.reshape(4, 1), j.C.reshape(1, 4), inputs=["load"]), ["no input 'tau'"]),
    (lambda j: "a joint", ["sys = str"]),
])
def test_not_a_two_mass_joint_is_refused_naming_why(preset, make, words):
    with pytest.raises(ParameterError) as info:
        TwoMassJoint.from_statespace(make(preset))
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_simulate_refuses_a_plant_that_is_not_a_joint(preset):
    with pytest.raises(ParameterError, match="no pole at s = 0"):
        simulate(control.tf([1.0, 2.0, 3.0], [1.0, 2.0, 3.0, 4.0, 5.0]), LAW, duration=0.1)
    with pytest.raises(ParameterError, match="model = dict: expected a TwoMassJoint"):
        simulate({}, LAW, duration=0.1)
