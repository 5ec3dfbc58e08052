"""Set-up paid once: simulate()'s plan cache returns bit-identical results and is never stale.

The uncached path is simulate() with its plan cache switched off (the plain
prepare -> compiled kernel path); a cached result must equal it bit for bit, and a
changed input (K, Ts, contact stiffness, surface) must never be served an old plan.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from forcekit.control import ImpedanceController
from forcekit.models import ContactSpring, ForceSensor, irb2000_joint1
from forcekit.simulation import World, clear_plan_cache, plan, prepare, simulate
from forcekit.simulation import _plan, _setup, _simulator

MODEL = irb2000_joint1()
CTRL = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)
CONTACT = ContactSpring(k=5, lever_arm=0.006)
CASE = dict(duration=0.5, reference=10.0)
FIELDS = ("t", "x", "u", "force", "position_measured", "force_measured", "reference", "surface", "events")


def assert_bit_identical(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), f"{name} differs"
        assert not x.flags.writeable, name
    assert a.Ts == b.Ts and a.meta == b.meta


def uncached(world, controller, **kw):
    """simulate() on the plain path: no plan or World cache, the step matrices computed afresh."""
    saved = _simulator.cached_plan
    _simulator.cached_plan = lambda *args: None
    try:
        _plan._step_matrices.cache_clear()
        _simulator._WORLDS.clear()          # the older form's World built afresh too
        return simulate(world, controller, **kw)
    finally:
        _simulator.cached_plan = saved


@pytest.fixture(autouse=True)
def fresh_cache():
    clear_plan_cache()
    yield
    clear_plan_cache()


def test_repeated_call_is_bit_identical_to_the_first_and_to_the_uncached_path():
    world = World(MODEL, contact=CONTACT, surface=7.0)
    first = simulate(world, CTRL, **CASE)
    assert len(_setup._PLANS) == 1          # the first call built and kept its plan
    again = simulate(world, CTRL, **CASE)   # served from the plan
    assert len(first.events) == 1           # the contact switch is located in both
    assert_bit_identical(first, again)
    assert_bit_identical(first, uncached(world, CTRL, **CASE))
    assert_bit_identical(first, plan(world, CTRL, **CASE).run())


def test_the_keyword_form_reuses_its_world_and_plan():
    first = simulate(MODEL, CTRL, contact=CONTACT, surface=7.0, **CASE)
    again = simulate(MODEL, CTRL, contact=CONTACT, surface=7.0, **CASE)
    assert len(_setup._PLANS) == 1 and len(_simulator._WORLDS) == 1
    assert_bit_identical(first, again)
    assert_bit_identical(first, uncached(MODEL, CTRL, contact=CONTACT, surface=7.0, **CASE))
    for kw in (dict(contact=CONTACT, surface=8.0), dict(contact=ContactSpring(k=9.0, lever_arm=0.006),
               surface=7.0), dict(contact=CONTACT, surface=7.0, x0=(0.1, 0.0, 0.0, 0.0))):
        assert_bit_identical(simulate(MODEL, CTRL, **kw, **CASE), uncached(MODEL, CTRL, **kw, **CASE))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(K=st.floats(0.5, 20.0), Ts=st.sampled_from([0.002, 0.004, 0.005, 0.01]),
       k=st.floats(1.0, 50.0), surface=st.floats(5.0, 9.0))
def test_a_changed_input_is_never_served_from_a_stale_plan(K, Ts, k, surface):
    base = World(MODEL, contact=CONTACT, surface=7.0)
    simulate(base, CTRL, **CASE)            # a warm cache of other inputs
    simulate(MODEL, CTRL, contact=CONTACT, surface=7.0, **CASE)
    ctrl = dataclasses.replace(CTRL, K=K, Ts=Ts)
    world = dataclasses.replace(base, contact=ContactSpring(k=k, lever_arm=0.006), surface=surface)
    for w, c in ((base, ctrl), (world, CTRL), (world, ctrl)):   # one input changed, then both
        assert_bit_identical(simulate(w, c, **CASE), uncached(w, c, **CASE))
    got = simulate(world, ctrl, **CASE)
    got_kw = simulate(MODEL, ctrl, contact=world.contact, surface=surface, **CASE)
    assert_bit_identical(got_kw, got)
    assert_bit_identical(simulate(base, CTRL, **CASE), uncached(base, CTRL, **CASE))


def test_other_options_are_part_of_the_key():
    world = World(MODEL, contact=CONTACT, surface=7.0)
    for kw in (dict(duration=0.3, reference=10.0), dict(duration=0.5, reference=9.0),
               dict(duration=0.5, reference=10.0, torque_limit=0.3), dict(duration=0.5, reference=10)):
        simulate(world, CTRL, **CASE)
        assert_bit_identical(simulate(world, CTRL, **kw), uncached(world, CTRL, **kw))


def test_inputs_that_may_change_are_not_cached():
    world = World(MODEL, contact=CONTACT, surface=7.0)
    level = [10.0]
    r = simulate(world, CTRL, duration=0.5, reference=lambda t: level[0])
    level[0] = 9.0                          # a function may read state: prepared afresh
    r2 = simulate(world, CTRL, duration=0.5, reference=lambda t: level[0])
    assert len(_setup._PLANS) == 0
    assert r.reference[0] == 10.0 and r2.reference[0] == 9.0
    noisy = dataclasses.replace(world, force_sensor=ForceSensor(noise_std=0.1, seed=None))
    simulate(noisy, CTRL, **CASE)
    assert len(_setup._PLANS) == 0


def test_prepare_hands_out_copies_of_the_cached_matrices():
    world = World(MODEL, contact=CONTACT, surface=7.0)
    first = simulate(world, CTRL, **CASE)
    run = prepare(world, CTRL.Ts, duration=0.5, reference=10.0)
    run.Phi[...] = 0.0                       # the caller's arrays are the caller's
    _setup._PLANS.clear()                    # keep the step matrices, rebuild the plan
    assert_bit_identical(first, simulate(world, CTRL, **CASE))


def test_the_caches_are_bounded():
    world = World(MODEL, contact=CONTACT, surface=7.0)
    for i in range(_setup._CACHE_SIZE + 8):
        simulate(world, dataclasses.replace(CTRL, K=1.0 + i), duration=0.02)
        simulate(MODEL, CTRL, contact=ContactSpring(k=1.0 + i), surface=7.0, duration=0.02)
    assert len(_setup._PLANS) <= _setup._CACHE_SIZE
    assert len(_simulator._WORLDS) <= _simulator._WORLD_CACHE_SIZE
    assert _plan._step_matrices.cache_info().currsize <= _plan._step_matrices.cache_info().maxsize
    # a run whose arrays exceed the limit is prepared but not kept
    long = simulate(world, CTRL, duration=0.005 * 45_000, reference=10.0)
    assert all(entry[1].nbytes <= _setup._MAX_PLAN_BYTES for entry in _setup._PLANS.values())
    assert not any(p.run_data.grid.n_samples == long.t.size - 1 for _, p in _setup._PLANS.values())


def test_one_plan_runs_in_several_threads_at_once():
    import threading

    world = World(MODEL, contact=CONTACT, surface=7.0)
    first = simulate(world, CTRL, **CASE)
    results, errors = [], []

    def work():
        try:
            for _ in range(20):
                results.append(simulate(world, CTRL, **CASE))
        except Exception as exc:   # reported below, not lost in the thread
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert not errors and len(results) == 60
    for r in results:
        assert_bit_identical(first, r)
