"""The continuous contact loop of every built-in law: equal to the thesis' loops where they exist,
resting where the law rests, and the limit of the sampled implementation as Ts -> 0."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.linalg as sl

from forcekit import ParameterError
from forcekit.analysis import (ContactLoop, contact_loop, impedance_contact_loop, impedance_pwa,
                               observer_contact_loop, observer_loop_equilibrium)
from forcekit.control import _registry  # the fixture restores the shared registry
from forcekit.control import (ComplianceController, Controller, DirectForceController, ImpedanceController,
                              Independent, ObserverComplianceController, ObserverDirectForceController,
                              ObserverImpedanceController, butterworth_observer, lqr_design, place_observer,
                              register_kernel, registered_laws)
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.simulation import simulate

JOINT = irb2000_joint1()
BUILT_IN = [law for cls in registered_laws(builtin=True) for law in cls.conformance_examples()]
IDS = [f"{type(law).__name__}-{i}" for i, law in enumerate(BUILT_IN)]
LEVER = 0.014          # larger than the scenarios' 0.006, so the load on the arm shows


def _reference(law) -> float:
    return 2.0 if law.reference_unit == "N" else 10.0


def _same_loop(a: ContactLoop, b: ContactLoop) -> None:
    for name in ("M", "m", "force_input"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12)
    assert (a.position, a.velocity, a.surface) == (b.position, b.velocity, b.surface)


def _same_pwa(a, b, atol: float) -> None:
    assert [c.label for c in a.cells] == [c.label for c in b.cells]
    for ca, cb in zip(a.cells, b.cells):
        for name in ("A", "a", "G", "g"):
            np.testing.assert_allclose(getattr(ca, name), getattr(cb, name), atol=atol)


# --- equal to the loops of the thesis ------------------------------------------------------

@pytest.mark.parametrize("Ti", [math.inf, 2.0])
@pytest.mark.parametrize("lever", [0.0, LEVER])
def test_true_velocity_impedance_is_the_loop_5_8_and_5_9(Ti, lever):
    law = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=Ti, velocity="true")
    loop = contact_loop(law, JOINT, surface=7.0, reference=10.0, lever_arm=lever)
    pi = math.isfinite(Ti)
    thesis = impedance_contact_loop(JOINT, controller="pi" if pi else "p", Kc=0.02, K=5.0, D=1.0, xc=7.0,
                                    xr=10.0, Ti=Ti if pi else None, lever_arm=lever)
    _same_loop(loop, thesis)
    if lever == 0.0:
        for k in (1.0, 50.0, 500.0):
            _same_pwa(loop.at(k), impedance_pwa(JOINT, controller="pi" if pi else "p", Kc=0.02, K=5.0, D=1.0,
                                                k=k, xc=7.0, xr=10.0, Ti=Ti if pi else None), atol=1e-9 * k)


@pytest.mark.parametrize("lever, observer_lever", [(0.0, 0.0), (LEVER, 0.0), (LEVER, LEVER)])
def test_observer_laws_are_the_loop_6_8(lever, observer_lever):
    fb = lqr_design(JOINT, K=15, D=1, R=1000)
    ob = butterworth_observer(JOINT, 110, lever_arm=observer_lever)
    for law, c in ((ObserverImpedanceController(fb, ob), None), (ObserverImpedanceController(fb, ob, 0.02), 0.02),
                   (ObserverComplianceController(fb, ob), 0.0)):
        loop = contact_loop(law, JOINT, surface=-3.0, reference=0.0, lever_arm=lever)
        _same_loop(loop, observer_contact_loop(JOINT, fb, ob, xc=-3.0, xr=0.0, force_scaling=c, lever_arm=lever))


def test_the_derivative_filter_is_a_state_of_the_loop():
    true = contact_loop(ImpedanceController(K=5.0, D=1.0, velocity="true"), JOINT, surface=7.0, reference=10.0)
    law = ImpedanceController(K=5.0, D=1.0, velocity="derivative", derivative_time_constant=0.01)
    loop = contact_loop(law, JOINT, surface=7.0, reference=10.0)
    assert loop.state_names == ("x1", "x2", "x3", "x4", "derivative_filter")
    # the filter's pole is a pole of the loop; as Tf -> 0 the loop tends to the true-velocity one
    fast = contact_loop(dataclasses.replace(law, derivative_time_constant=1e-5), JOINT, surface=7.0,
                        reference=10.0)
    slow_poles = lambda lp: np.sort_complex([p for p in np.linalg.eigvals(lp.contact_matrix(5.0))
                                             if abs(p) < 1e3])
    np.testing.assert_allclose(slow_poles(fast), slow_poles(true), rtol=1e-3)
    assert not np.allclose(slow_poles(loop)[:4], slow_poles(true), rtol=1e-2)


# --- at rest where the law rests ------------------------------------------------------------

@pytest.mark.parametrize("law", [law for law in BUILT_IN if isinstance(law, ImpedanceController)],
                         ids=lambda law: f"Ti={law.Ti:g}-{law.velocity}")
@pytest.mark.parametrize("xr", [10.0, 5.0])
def test_rest_point_is_the_laws_own_equilibrium(law, xr):
    loop = contact_loop(law, JOINT, surface=7.0, reference=xr)
    for k in (1.0, 5.0, 500.0):
        x_inf, F_inf = law.equilibrium(contact=ContactSpring.measuring_only(k), reference=xr, surface=7.0)
        z = loop.equilibrium(k)
        assert z[0] == pytest.approx(x_inf, rel=1e-12) and z[2] == pytest.approx(x_inf, rel=1e-12)
        assert k * max(z[2] - 7.0, 0.0) == pytest.approx(F_inf, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("lever", [0.0, LEVER])
def test_observer_rest_point_is_the_implemented_observers(lever):
    fb = lqr_design(JOINT, K=40, D=1)
    ob = butterworth_observer(JOINT, 110, lever_arm=lever)   # the observer's model matches the plant's
    laws = (ObserverImpedanceController(fb, ob), ObserverComplianceController(lqr_design(JOINT, K=5, D=1), ob),
            ObserverDirectForceController(fb, ob, force_gain=0.1, force_integral_time=0.5))
    for law in laws:
        ref = _reference(law)
        loop = contact_loop(law, JOINT, surface=7.0, reference=ref, lever_arm=lever)
        for k in (5.0, 500.0):
            want = observer_loop_equilibrium(JOINT, law, reference=ref, lever_arm=lever, k=k, xc=7.0)
            z = loop.equilibrium(k)
            np.testing.assert_allclose(z[:4], want.x, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(z[4:8], want.xhat, rtol=1e-9, atol=1e-9)


def _unlimited(law):
    changes = {"torque_limit": math.inf}
    names = {f.name for f in dataclasses.fields(law)}
    if "position_limits" in names:
        changes["position_limits"] = (-math.inf, math.inf)
    if "prefilter_time_constant" in names:
        changes["prefilter_time_constant"] = 0.0
    if "switch_time" in names:
        changes["switch_time"] = -math.inf
    return dataclasses.replace(law, **changes)


@pytest.mark.parametrize("law", [law for law in BUILT_IN if isinstance(law, (ComplianceController,
                                                                            DirectForceController))],
                         ids=lambda law: f"{type(law).__name__}-{law.velocity}")
def test_rest_point_is_where_the_law_comes_to_rest(law):
    # no closed form for these laws: the law, simulated against the contact, ends at the rest point
    # (at Ts = 0.5 ms: at the default 5 ms the direct force law bounces on k = 50, see the pole test)
    law = _at_period(_unlimited(law), 0.0005)
    for k in (5.0, 50.0):
        loop = contact_loop(law, JOINT, surface=7.0, reference=_reference(law), lever_arm=LEVER,
                            start_position=6.0)
        res = simulate(JOINT, law, duration=12.0, reference=_reference(law),
                       contact=ContactSpring(k=k, lever_arm=LEVER), surface=7.0, x0=[6.0, 0.0, 6.0, 0.0])
        np.testing.assert_allclose(res.x[-1], loop.equilibrium(k)[:4], rtol=1e-6, atol=1e-6)


def test_a_force_integrator_rests_in_contact_only_for_a_positive_force():
    fb, ob = lqr_design(JOINT, K=40, D=1), butterworth_observer(JOINT, 110)
    for law in (DirectForceController(0.2, 0.1, 1.0, 0.05), ObserverDirectForceController(fb, ob)):
        loop = contact_loop(law, JOINT, surface=7.0, reference=2.0)
        for k in (1.0, 5.0, 500.0):
            assert loop.distance(k) == pytest.approx(-2.0 / k, rel=1e-9)   # F = k (x3 - xc) = Fr
            assert loop.normalized(k).hyperplanes[0, -1] == pytest.approx(1.0)
        with pytest.raises(ParameterError, match="no rest point in free space"):
            loop.free_equilibrium()
        for ref in (0.0, -1.0):
            with pytest.raises(ParameterError, match="expected > 0"):
                contact_loop(law, JOINT, surface=7.0, reference=ref).equilibrium(5.0)


@pytest.mark.parametrize("law", BUILT_IN, ids=IDS)
def test_every_laws_normalised_loop_has_the_fixed_partition_and_is_affine_in_k_and_c(law):
    loop = contact_loop(law, JOINT, surface=7.0, reference=_reference(law), lever_arm=LEVER)
    lo, hi, mid = loop.normalized(2.0, 0.1), loop.normalized(80.0, 0.5), loop.normalized(41.0, 0.3)
    side = 1.0 if loop.rests_in_contact() else -1.0           # xi_p = -1 in contact, +1 in free space
    for system in (lo, hi, mid):
        np.testing.assert_allclose(system.hyperplanes[0, :-1], np.eye(loop.n)[2], atol=1e-12)
        assert system.hyperplanes[0, -1] == pytest.approx(side, rel=1e-9)
    for cl, ch, cm in zip(lo.cells, hi.cells, mid.cells):
        np.testing.assert_allclose(cm.A, 0.5 * (cl.A + ch.A), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cm.a, 0.5 * (cl.a + ch.a), rtol=1e-9, atol=1e-9)


# --- the limit of the sampled implementation ------------------------------------------------

def _at_period(law, Ts: float):
    from forcekit.control import LoadObserverDesign, load_observer

    if isinstance(law.observer if law.has_observer else None, LoadObserverDesign):
        return dataclasses.replace(law, observer=load_observer(JOINT, Ts=Ts, poles=law.observer.poles,
                                                               lever_arm=law.observer.lever_arm))
    if law.has_observer:
        # the same continuous observer (its poles), implemented at Ts
        return dataclasses.replace(law, observer=place_observer(JOINT, law.observer.poles, Ts,
                                                                lever_arm=law.observer.lever_arm))
    return dataclasses.replace(law, Ts=Ts)


def _sampled_poles(law, k: float, c: float, lever: float, Ts: float) -> np.ndarray:
    """Poles of the implemented loop in contact: exact ZOH plant (contact included), the exported law."""
    ss = _at_period(law, Ts).to_statespace()
    Ad, Bd, Cd, Dd = (np.asarray(a, float) for a in (ss.A, ss.B, ss.C, ss.D))
    contact = np.array([0.0, 0.0, k, c])                                 # F = k x3 + c x4 (+ const)
    A = np.asarray(JOINT.A) + lever * np.outer(JOINT.B_load, contact)     # the plant in contact
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4] = A, JOINT.B
    E = sl.expm(aug * Ts)
    Phi, Gu = E[:4, :4], E[:4, 4]
    # the law's inputs [position, force, reference (, motor velocity)] from the plant state
    rows = [np.asarray(JOINT.C, float), contact, np.zeros(4)] + ([np.array([0.0, 1, 0, 0])] if law.uses_true_state
                                                                 else [])
    Cv = np.array(rows)
    loop_inputs = [0, 1] + ([3] if law.uses_true_state else [])
    # states nothing in the loop drives (start offset, prefilter, bumpless offset) are exogenous: their
    # modes are not the loop's, and the block-triangular loop keeps its poles without them
    keep = [i for i in range(Ad.shape[0])
            if np.any(Bd[i, loop_inputs] != 0) or np.any(np.delete(Ad[i], i) != 0)]
    Ad, Bd, Cd = Ad[np.ix_(keep, keep)], Bd[keep], Cd[:, keep]
    M = np.block([[Phi + np.outer(Gu, Dd @ Cv), np.outer(Gu, Cd)], [Bd @ Cv, Ad]])
    return np.linalg.eigvals(M)


def _continuous_poles(law, k, c, lever):
    loop = contact_loop(law, JOINT, surface=7.0, reference=_reference(law), lever_arm=lever)
    return np.linalg.eigvals(loop.contact_matrix(k, c))


def _pole_errors(law, k, c, lever, Ts, poles):
    """Distance of each continuous pole to the nearest sampled one, mapped by log(z)/Ts."""
    equivalent = np.log(_sampled_poles(law, k, c, lever, Ts).astype(complex)) / Ts
    return np.array([np.min(np.abs(equivalent - p)) for p in poles]), equivalent


@pytest.mark.parametrize("law", BUILT_IN, ids=IDS)
@pytest.mark.parametrize("k, c, lever", [(5.0, 0.0, 0.0), (50.0, 0.5, LEVER)])
def test_the_sampled_loops_poles_converge_to_the_continuous_ones(law, k, c, lever):
    """Tolerance: the sampled law holds its command over a period, a delay of about Ts/2, which turns
    a pole's phase by |lambda| Ts/2 and, through the loop, moves every pole by about
    |lambda| w Ts/2, w the fastest dominant mode (the joint's resonance, ~145 rad/s).  The error must
    stay below that first-order bound at Ts = 0.5 ms (3.6 % of |lambda|; the errors found are 0.1 % to
    1 %) and fall as Ts does (first order: 4 x smaller Ts, about 4 x smaller error; allowed 0.35)."""
    Ts = 0.0005
    lam = _continuous_poles(law, k, c, lever)
    band = 0.2 / Ts        # |lambda| Ts <= 0.2: where z = exp(lambda Ts) resolves a mode well
    dominant = lam[np.abs(lam) < band]
    assert dominant.size == lam.size             # every pole of these loops is dominant at 0.5 ms
    errors, equivalent = _pole_errors(law, k, c, lever, Ts, dominant)
    # as many sampled poles in the band as continuous ones (the extra, delay-like states sit near z = 0)
    assert np.sum(np.abs(equivalent) < band) == dominant.size
    w = np.abs(dominant).max()
    assert np.all(errors <= np.abs(dominant) * w * Ts / 2), (dominant, errors)
    slow = lam[np.abs(lam) < band / 4]           # resolved at 4 Ts = 2 ms as well
    coarse, _ = _pole_errors(law, k, c, lever, 4 * Ts, slow)
    fine, _ = _pole_errors(law, k, c, lever, Ts, slow)
    assert fine.max() <= 0.35 * coarse.max(), (slow, fine, coarse)


@pytest.mark.parametrize("law", BUILT_IN, ids=IDS)
def test_free_space_step_matches_the_simulated_law(law):
    """From rest, away from the surface: the continuous loop's response and the law's, simulated at
    Ts = 0.5 ms, agree to O(Ts): the hold's delay Ts/2 = 0.25 ms against rise times of 0.1 s or more
    is about 0.25 % of the swing (found: 0.02 % to 0.22 %); allowed 1 %."""
    law = _at_period(_unlimited(law), 0.0005)
    ref = _reference(law)
    loop = contact_loop(law, JOINT, surface=1e3, reference=ref)
    res = simulate(JOINT, law, duration=0.6, reference=ref, contact=None)
    # the law's initial state at rest at 0: filter at rest (no derivative kick), integrators and estimate 0
    z0 = np.zeros(loop.n)
    if "derivative_filter" in loop.state_names and isinstance(law, ImpedanceController):
        z0[loop.state_names.index("derivative_filter")] = ref     # xf = xr - x1
    aug = np.zeros((loop.n + 1, loop.n + 1))
    aug[:loop.n, :loop.n], aug[:loop.n, loop.n] = loop.M, loop.m
    step = sl.expm(aug * law.Ts)
    z, traj = np.append(z0, 1.0), []
    for _ in res.t:
        traj.append(z[:4])
        z = step @ z
    traj = np.array(traj)
    swing = np.abs(traj[:, 0]).max()
    assert swing > 0.01
    np.testing.assert_allclose(res.x[:, [0, 2]], traj[:, [0, 2]], atol=0.01 * swing)


# --- what it refuses ------------------------------------------------------------------------

def _user_step(p, s, m):
    return p[0] * (m[3] - m[1])


@dataclass(frozen=True)
class _UserP(Controller):
    """A law with a user's kernel: no continuous model to read."""

    Kp: float = 1.0
    Ts: float = 0.005
    state_size = 1

    def parameters(self):
        return np.array([self.Kp])

    def initial_state(self, position0, reference0):
        return np.zeros(1)


@pytest.fixture
def user_law():
    """_UserP registered with its kernel for one test (the registry is shared by the whole run)."""
    saved = dict(_registry._ENTRIES)
    register_kernel(_user_step)(_UserP)
    yield _UserP()
    _registry._ENTRIES.clear()
    _registry._ENTRIES.update(saved)


def test_a_law_without_a_continuous_model_is_refused_by_name(user_law):
    with pytest.raises(ParameterError, match=r"_UserP.*user's step.*supports ImpedanceController"):
        contact_loop(user_law, JOINT, surface=7.0, reference=1.0)
    for law in (object(), Independent([ImpedanceController(K=5.0, D=1.0)])):
        with pytest.raises(ParameterError, match=rf"law = {type(law).__name__}: no continuous model.*"
                                                 "ObserverDirectForceController"):
            contact_loop(law, JOINT, surface=7.0, reference=1.0)


def test_every_registered_law_has_a_loop_or_a_clear_refusal(user_law):
    assert _UserP in registered_laws(builtin=False)
    for cls in registered_laws():
        if cls not in registered_laws(builtin=True):
            with pytest.raises(ParameterError, match=f"law = {cls.__name__}: no continuous model"):
                contact_loop(cls(), JOINT, surface=7.0, reference=1.0)
            continue
        for law in cls.conformance_examples():
            loop = contact_loop(law, JOINT, surface=7.0, reference=_reference(law))
            assert isinstance(loop, ContactLoop) and loop.n >= 4
            assert "saturation" in loop.description and "prefilter" in loop.description
            assert "switch" in loop.description and type(law).__name__ in loop.description


def test_bad_numbers_and_models_are_refused():
    law = ImpedanceController(K=5.0, D=1.0)
    for kwargs, what in (({"surface": math.nan, "reference": 1.0}, "surface"),
                         ({"surface": 7.0, "reference": math.inf}, "reference"),
                         ({"surface": 7.0, "reference": 1.0, "lever_arm": -0.1}, "lever_arm"),
                         ({"surface": 7.0, "reference": 1.0, "start_position": "0"}, "start_position")):
        with pytest.raises(ParameterError, match=what):
            contact_loop(law, JOINT, **kwargs)
    with pytest.raises(ParameterError, match="two-mass joint"):
        contact_loop(law, object(), surface=7.0, reference=1.0)


@pytest.mark.parametrize("lever", [0.0, LEVER])
def test_the_integral_action_law_rests_at_its_designed_equilibrium(lever):
    from forcekit.analysis import observer_integral_impedance_pwa
    from forcekit.control import ObserverIntegralImpedanceController, load_observer

    fb = lqr_design(JOINT, K=40, D=1)
    law = ObserverIntegralImpedanceController(fb, load_observer(JOINT, 110, Ts=0.005))
    loop = contact_loop(law, JOINT, surface=-3.0, reference=0.0, lever_arm=lever)
    for k in (5.0, 50.0):
        x_inf, _ = law.equilibrium(contact=ContactSpring(k=k, lever_arm=lever), reference=0.0, surface=-3.0)
        assert loop.equilibrium(k)[2] == pytest.approx(x_inf, rel=1e-9)
        want = observer_integral_impedance_pwa(JOINT, fb, law.observer, k=k, xc=-3.0, xr=0.0, lever_arm=lever)
        for got, cell in zip(loop.at(k).cells, want.cells):
            np.testing.assert_allclose(got.A, cell.A, atol=1e-9 * max(1.0, np.abs(cell.A).max()))
            np.testing.assert_allclose(got.a, cell.a, atol=1e-6)
