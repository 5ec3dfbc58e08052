"""The controller contract, checked over every registered law (the registry is the list).

A law registered with :func:`forcekit.control.register_kernel` is picked up here
without being named: its ``conformance_examples()`` give the values tried.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

from forcekit.control import (
    USER_KIND,
    Controller,
    Measurement,
    SignalLayout,
    StateField,
    StateView,
    kernel_entry,
    register_kernel,
    registered_laws,
)
from forcekit.control.kernels import M_SIZE
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import SimulatedJoint, run_loop
from forcekit.simulation import simulate



def clipped_pd_step(p, s, m):
    """A user's kernel: PD on the measured position, the derivative a plain difference."""
    w = (m[1] - s[0]) / p[2]
    s[0] = m[1]
    return min(max(p[0] * (m[3] - m[1]) - p[1] * w, -p[3]), p[3])


@register_kernel(clipped_pd_step)
@dataclass(frozen=True)
class ClippedPD(Controller):
    """A law defined outside the package, registered like the built-ins (the suite covers it)."""

    Kp: float = 2.0
    Kd: float = 0.05
    Ts: float = 0.005
    torque_limit: float = 0.4

    state_size = 1
    reads = ("position[0]", "reference[0]")
    state_fields = (StateField("previous_position", "rad", "The position measured at the last sample.",
                               slot=0),)

    def parameters(self):
        return np.array([self.Kp, self.Kd, self.Ts, self.torque_limit])

    def initial_state(self, position0, reference0):
        return np.array([float(position0)])

    @classmethod
    def conformance_examples(cls):
        return (cls(), cls(torque_limit=math.inf))


# importing the package registers the built-in laws; this module registers ClippedPD
EXAMPLES = [law for cls in registered_laws() for law in cls.conformance_examples()]
IDS = [f"{type(law).__name__}-{i}" for i, law in enumerate(EXAMPLES)]
LABELS = set(SignalLayout().labels)


def _measurements(law, n=200, seed=1):
    """A reproducible measurement sequence: a wandering position, a positive force."""
    rng = np.random.default_rng(seed)
    ref = 1.0 if law.reference_unit == "rad" else 2.0
    for i in range(n):
        m = Measurement(t=i * law.Ts, position=0.3 + 0.2 * rng.normal(), force=abs(rng.normal()),
                        reference=ref, true_state=tuple(rng.normal(size=4))).to_array()
        if not law.uses_true_state:
            m[4:] = math.nan  # the truth is NaN unless the law asks for it
        yield m


def test_the_registry_holds_every_built_in_law():
    from forcekit import control

    built_in = {c for c in vars(control).values() if isinstance(c, type) and issubclass(c, Controller)
                and c is not Controller}
    assert built_in == set(registered_laws(builtin=True)) and len(built_in) == 7
    assert ClippedPD in registered_laws(builtin=False)


@pytest.mark.parametrize("law", EXAMPLES, ids=IDS)
def test_contract_attributes(law):
    assert isinstance(law, Controller) and law.has_kernel
    assert isinstance(law.Ts, float) and law.Ts > 0
    assert law.reference_unit in ("rad", "N")
    assert isinstance(law.uses_true_state, bool) and isinstance(law.has_observer, bool)
    assert isinstance(law.state_size, int) and law.state_size >= 1
    assert kernel_entry(law).kind == law.kind
    assert (law.kind == USER_KIND) == (not kernel_entry(law).builtin)
    # reads are labels of the one-joint layout; true-state channels only when the law asks for them
    assert law.reads and set(law.reads) <= LABELS
    truth = {f"{s}[0]" for s in ("phi1", "w1", "phi2", "w2")}
    assert bool(set(law.reads) & truth) == law.uses_true_state
    assert law.writes == ("torque[0]",)
    assert isinstance(law.designed_gains(), dict)
    assert law.law_at(1e9) is law


@pytest.mark.parametrize("law", EXAMPLES, ids=IDS)
def test_initial_state_and_step(law):
    s = law.initial_state(0.3, 1.0)
    assert isinstance(s, np.ndarray) and s.dtype == np.float64 and s.shape == (law.state_size,)
    assert np.all(np.isfinite(s))
    s_id = id(s)
    for m in _measurements(law):
        kept = m.copy()
        u = law.step(s, m)
        assert isinstance(u, float) and math.isfinite(u)
        assert abs(u) <= getattr(law, "torque_limit", math.inf)
        np.testing.assert_array_equal(m, kept)   # the measurement is the caller's, unchanged
    assert id(s) == s_id and np.all(np.isfinite(s))
    # a second state is independent: stepping it leaves the first alone
    s2, frozen = law.initial_state(0.3, 1.0), s.copy()
    law.step(s2, next(_measurements(law)))
    np.testing.assert_array_equal(s, frozen)


@pytest.mark.parametrize("law", EXAMPLES, ids=IDS)
def test_reads_only_what_it_declares(law):
    """NaN in every channel the law does not read changes nothing it commands."""
    unread = [SignalLayout().index(lbl) for lbl in SignalLayout().labels if lbl not in law.reads]
    a, b = law.initial_state(0.3, 1.0), law.initial_state(0.3, 1.0)
    for m in _measurements(law):
        blind = m.copy()
        blind[unread] = math.nan
        assert law.step(a, m) == law.step(b, blind)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("law", EXAMPLES, ids=IDS)
def test_state_view_names_documented_fields(law):
    s = law.initial_state(0.3, 1.0)
    for m in _measurements(law, n=20):
        law.step(s, m)
    view = law.state_view(s)
    assert isinstance(view, StateView) and view.names
    assert len(set(view.names)) == len(view.names)
    for field in view.fields:
        assert isinstance(field, StateField)
        assert re.fullmatch(r"[a-z][a-z0-9_]*", field.name)
        assert field.unit and field.doc.strip().endswith(".")
        value = getattr(view, field.name)
        assert np.all(np.isfinite(value))
    with pytest.raises(AttributeError, match="read only"):
        view.integrator = 1.0
    with pytest.raises(AttributeError, match="no state field"):
        view.no_such_field  # noqa: B018
    # a history of states gives one value per sample
    history = np.tile(s, (3, 1))
    for name in view.names:
        np.testing.assert_array_equal(np.asarray(getattr(law.state_view(history), name))[0],
                                      getattr(view, name))
    # the view reads copies: writing one leaves the state alone
    before = s.copy()
    for value in view.as_dict().values():
        if isinstance(value, np.ndarray):
            value[...] = 99.0
    np.testing.assert_array_equal(s, before)


def test_named_views_say_what_the_slots_held():
    """Spot checks against the laws' equations: the fields are what their docs say."""
    from forcekit.control import ComplianceController, ObserverDirectForceController

    pd = ComplianceController(K=0.2, D=0.02)
    s = pd.initial_state(0.0, 1.0)
    pd.step(s, Measurement(t=0.0, position=0.0, reference=1.0))
    pd.step(s, Measurement(t=pd.Ts, position=1e-3, reference=1.0))
    view = pd.state_view(s)
    assert view.previous_position == 1e-3
    # the filtered derivative of a 0.2 rad/s ramp step, below the raw difference quotient
    assert 0 < view.velocity_estimate < 1e-3 / pd.Ts
    law = next(x for x in EXAMPLES if isinstance(x, ObserverDirectForceController))
    s = law.initial_state(0.3, 2.0)
    for m in _measurements(law, n=5):
        law.step(s, m)
    v = law.state_view(s)
    np.testing.assert_array_equal(v.observer_state, law.estimate(s))
    assert v.velocity_estimate == v.observer_state[1]
    lo, hi = law.position_limits
    assert lo <= v.position_reference <= hi


@pytest.mark.parametrize("law", [x for x in EXAMPLES if kernel_entry(x).builtin],
                         ids=[i for i, x in zip(IDS, EXAMPLES) if kernel_entry(x).builtin])
def test_session_equals_step(law):
    """The runtime's session and the law's step are one implementation (bit for bit)."""
    session, s = law.session(0.3, 1.0), law.initial_state(0.3, 1.0)
    m_buf = np.empty(M_SIZE)
    for m in _measurements(law):
        m_buf[:] = m
        assert session.step(m_buf) == law.step(s, m)
    np.testing.assert_array_equal(session.state, s)


@pytest.mark.parametrize("law", EXAMPLES, ids=IDS)
def test_both_engines_agree_on_a_contact_run(law):
    ref = 3.0 if law.reference_unit == "N" else 0.0
    kw = dict(duration=1.0, reference=ref, contact=ContactSpring(k=5.0, lever_arm=0.006), surface=-0.5,
              x0=[-1.0, 0.0, -1.0, 0.0], allow_true_state=law.uses_true_state)
    a = simulate(irb2000_joint1(), law, engine="compiled", **kw)
    b = simulate(irb2000_joint1(), law, engine="python", **kw)
    assert a.events.shape[0] > 0  # the contact switched inside the run
    np.testing.assert_allclose(a.x, b.x, rtol=1e-9, atol=1e-9 * np.abs(a.x).max())
    np.testing.assert_allclose(a.u[:-1], b.u[:-1], rtol=1e-9, atol=1e-9 * max(np.abs(a.u[:-1]).max(), 1e-12))


@pytest.mark.parametrize("law", EXAMPLES, ids=IDS)
def test_runs_under_the_runtime_loop(law):
    """run_loop over a SimulatedJoint on the simulated clock commands what the compiled engine does."""
    ref = 3.0 if law.reference_unit == "N" else 0.0
    world = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=-0.5, x0=[-1.0, 0.0, -1.0, 0.0])
    sim = simulate(irb2000_joint1(), law, duration=0.5, reference=ref,
                   allow_true_state=law.uses_true_state, **world)
    joint = SimulatedJoint(irb2000_joint1(), allow_true_state=law.uses_true_state, **world)
    rep = run_loop(law, joint, duration=0.5, reference=ref, clock="simulated")
    assert rep.completed
    np.testing.assert_allclose(rep.command[:-1], sim.u[:-1], rtol=0,
                               atol=1e-9 * max(np.abs(sim.u[:-1]).max(), 1e-12))
    np.testing.assert_allclose(joint.states, sim.x, rtol=0, atol=1e-9 * np.abs(sim.x).max())


@pytest.mark.parametrize("law", [x for x in EXAMPLES if kernel_entry(x).builtin],
                         ids=[i for i, x in zip(IDS, EXAMPLES) if kernel_entry(x).builtin])
def test_python_source_of_the_kernel_equals_the_compiled_kernel(law):
    """The kernel's source run by Python and its Numba compilation agree to 1e-12."""
    from forcekit.control import _kernels

    python_step = getattr(_kernels, kernel_entry(law).kernel).py_func
    p = law.parameters()
    sa, sb = law.initial_state(0.3, 1.0), law.initial_state(0.3, 1.0)
    for m in _measurements(law):
        ua, ub = law.step(sa, m), python_step(p, sb, m)
        assert abs(ua - ub) <= 1e-12 * max(1.0, abs(ua))
    np.testing.assert_allclose(sa, sb, rtol=1e-12, atol=1e-12)


def test_registration_refuses_what_it_cannot_run():
    from forcekit import ParameterError

    with pytest.raises(ParameterError, match="kernel = 'no_such_step': expected one of impedance_step"):
        register_kernel("no_such_step")
    with pytest.raises(ParameterError, match="expected a built-in kernel name or a step"):
        register_kernel(3.0)

    @dataclass(frozen=True)
    class Unregistered(ClippedPD):
        pass

    law = Unregistered()
    assert not law.has_kernel
    with pytest.raises(ParameterError, match="register_kernel"):
        simulate(irb2000_joint1(), law, duration=0.1, engine="compiled")
    # a Controller subclass without a kernel defines its own step()
    with pytest.raises(ParameterError, match="no kernel is registered"):
        law.step(law.initial_state(0.0, 0.0), np.zeros(M_SIZE))
