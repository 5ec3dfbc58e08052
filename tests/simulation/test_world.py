"""The World value: one place for the plant and what it meets, taken by every engine."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from forcekit import ParameterError, SamplingError
from forcekit.control import ImpedanceController
from forcekit.models import ContactSpring, ForceSensor, JointFriction, PositionSensor
from forcekit.runtime import SimulatedJoint, run_loop
from forcekit.signals import Constant, Sinusoid, Steps
from forcekit.simulation import World, prepare, sample_count, simulate, simulate_batch, substeps

PI = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6)


def _rich(preset, screen) -> dict:
    """Every World field away from its default."""
    return dict(contact=screen, surface=Sinusoid(mean=7.0, amplitude=0.2, period=1.5),
                friction=JointFriction(coulomb=0.05, static=0.1),
                position_sensor=PositionSensor(resolution=1e-4, ripple=((2, 3e-3, 0.0),)),
                force_sensor=ForceSensor(noise_std=0.05, time_constant=0.01, seed=3),
                external_force=Steps(0.0, (1.0,), (2.0,)), dt=0.001, x0=(0.01, 0.0, 0.01, 0.0))


def _same_result(a, b) -> None:
    for name in ("t", "x", "u", "force", "position_measured", "force_measured", "reference", "surface",
                 "events"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("engine", ["compiled", "python"])
def test_the_world_form_equals_the_keyword_form_bit_for_bit(preset, screen, engine):
    kw = _rich(preset, screen)
    world = World(preset, **kw)
    new = simulate(world, PI, duration=3.0, reference=10.0, engine=engine)
    old = simulate(preset, PI, duration=3.0, reference=10.0, engine=engine, **kw)
    _same_result(new, old)
    assert len(new.events) > 0 and np.any(new.force > 0)     # the contact acted


def test_defaults_are_free_motion_at_rest_with_ideal_sensors(preset):
    world = World(preset)
    assert world.contact is None and world.friction is None and world.dt is None and world.x0 is None
    assert world.surface == Constant(math.inf) and world.external_force == Constant(0.0)
    assert world.position_sensor == PositionSensor() and world.force_sensor == ForceSensor()
    # a contact given without a lever arm pushes the arm back (it is not measuring only)
    assert World(preset, contact=ContactSpring(k=5.0), surface=7.0).contact.acts_on_arm


def test_a_surface_without_a_contact_is_refused_not_dropped(preset):
    # the keyword form used to replace the surface by inf without a word
    with pytest.raises(ParameterError, match=r"World\.surface = 7 rad is given but contact = None"):
        simulate(preset, PI, duration=1.0, surface=7.0)
    with pytest.raises(ParameterError, match=r"World\.surface"):
        World(preset, surface=Sinusoid(mean=1.0, amplitude=1.0, period=1.0))
    World(preset, surface=math.inf)                       # no surface: free motion


@pytest.mark.parametrize("field, value, error, text", [
    ("plant", "joint", ParameterError, r"World\.plant: model = str"),
    ("contact", "spring", ParameterError, r"World\.contact = 'spring': expected a ContactSpring"),
    ("friction", 0.1, ParameterError, r"World\.friction = 0\.1: expected a JointFriction"),
    ("position_sensor", 3, ParameterError, r"World\.position_sensor = 3: expected a sensor model"),
    ("force_sensor", "ideal", ParameterError, r"World\.force_sensor = 'ideal'"),
    ("external_force", 5.0, ParameterError, r"World\.external_force is given but contact = None"),
    ("external_force", "push", ParameterError, r"external_force = 'push': expected a number"),
    ("dt", 0.0, SamplingError, r"World\.dt = 0\.0: expected a physics step > 0 \(s\)"),
    ("dt", math.nan, SamplingError, r"World\.dt = nan"),
    ("x0", (0.0, 0.0, math.nan, 0.0), ParameterError, r"World\.x0 = .*expected 4 finite initial states"),
    ("x0", (0.0, 0.0), ParameterError, r"World\.x0 = .*expected 4"),
])
def test_each_field_is_checked_and_named(preset, field, value, error, text):
    kw = {"plant": preset, field: value}
    with pytest.raises(error, match=text):
        World(**kw)


def test_replace_makes_a_checked_new_world(preset, screen):
    world = World(preset, contact=screen, surface=7.0)
    stiff = dataclasses.replace(world, contact=dataclasses.replace(screen, k=50.0))
    assert stiff.contact.k == 50.0 and world.contact.k == 5.0 and stiff.surface == world.surface
    with pytest.raises(ParameterError, match=r"World\.surface"):
        dataclasses.replace(world, contact=None)       # the surface would act on nothing
    with pytest.raises(dataclasses.FrozenInstanceError):
        world.dt = 0.001  # type: ignore[misc]
    assert dataclasses.replace(world, x0=[0.1, 0, 0, 0]).x0 == (0.1, 0.0, 0.0, 0.0)


def test_describe_and_repr_carry_the_units(preset, screen):
    world = World(preset, **_rich(preset, screen))
    text = world.describe()
    for piece in ("k=5 N/rad", "damping=0 N s/rad", "lever_arm=0.014 m; pushes back", "(rad)",
                  "coulomb=0.05 Nm", "static=0.1 Nm", "resolution=0.0001 rad", "noise_std=0.05 N",
                  "time_constant=0.01 s", "(N)", "0.001 s", "0.01 rad, 0 rad/s"):
        assert piece in text, piece
    assert text.splitlines()[0] == "World" and len(text.splitlines()) == 10
    assert repr(world).startswith("World(plant=TwoMassJoint") and "dt=0.001 s" in repr(world)
    free = World(preset)
    assert "None (free motion)" in repr(free) and "inf rad (no surface)" in repr(free)
    assert "None (at rest at 0)" in free.describe() and "PositionSensor (ideal)" in free.describe()


def test_world_keywords_are_refused_beside_a_world(preset, screen):
    world = World(preset, contact=screen, surface=7.0)
    with pytest.raises(ParameterError, match=r"simulate: surface is given with a World: expected "
                                             r"dataclasses\.replace\(world, surface=\.\.\.\)"):
        simulate(world, PI, duration=1.0, surface=6.0)
    with pytest.raises(ParameterError, match="SimulatedJoint: dt is given with a World"):
        SimulatedJoint(world, dt=0.001)
    with pytest.raises(ParameterError, match="simulate_batch: friction is given with a World"):
        simulate_batch(world, PI, params={"K": [1.0]}, duration=1.0, friction=JointFriction(0.1))


def test_prepare_takes_the_world_and_the_period_only(preset, screen):
    world = World(preset, contact=screen, surface=7.0, dt=0.001)
    run = prepare(world, 0.005, duration=1.0)
    assert run.grid.n_sub == 5 and run.grid.n_samples == 200 and not run.allow_true_state
    assert (run.grid.n_sub, run.grid.h) == substeps(0.005, 0.001)
    assert run.grid.n_samples == sample_count(1.0, 0.005)
    with pytest.raises(ParameterError, match="allow_true_state = False, but the controller reads"):
        prepare(world, 0.005, duration=1.0, uses_true_state=True, allow_true_state=False)
    with pytest.raises(SamplingError, match="not a whole multiple"):
        prepare(world, 0.0055, duration=1.0)
    with pytest.raises(ParameterError, match="world = TwoMassJoint: expected a World"):
        prepare(preset, 0.005, duration=1.0)


def test_the_simulated_joint_runs_a_world_as_the_keywords_did(preset, screen):
    kw = _rich(preset, screen)
    world = World(preset, **kw)
    joints = [SimulatedJoint(world), SimulatedJoint(preset, **kw)]
    reports = [run_loop(PI, j, duration=2.0, reference=10.0, clock="simulated") for j in joints]
    np.testing.assert_array_equal(joints[0].states, joints[1].states)
    np.testing.assert_array_equal(reports[0].force, reports[1].force)
    assert joints[0].world is world and joints[1].world == world and joints[1].model is preset
    assert len(joints[0].events) > 0


def test_batch_takes_a_world(preset, screen):
    world = World(preset, contact=screen, surface=7.0, friction=JointFriction(0.05, 0.1), dt=0.001)
    K = [1.0, 5.0, 9.0]
    new = simulate_batch(world, PI, params={"K": K}, duration=2.0, reference=10.0, record=True)
    old = simulate_batch(preset, PI, params={"K": K}, duration=2.0, reference=10.0, record=True,
                         contact=screen, surface=7.0, friction=world.friction, dt=0.001)
    np.testing.assert_array_equal(new.signals["x"], old.signals["x"])
    single = simulate(world, dataclasses.replace(PI, K=5.0), duration=2.0, reference=10.0)
    np.testing.assert_array_equal(new.signals["x"][1], single.x)


def test_batch_rows_from_worlds_and_controllers(preset, screen):
    worlds = [World(preset, contact=dataclasses.replace(screen, k=k), surface=xc)
              for k, xc in ((2.0, 6.0), (5.0, 7.0), (20.0, 8.0))]
    by_worlds = simulate_batch(worlds, PI, duration=2.0, reference=10.0, record=True)
    swept = simulate_batch(worlds[0], PI, params={"k": [2.0, 5.0, 20.0], "xc": [6.0, 7.0, 8.0]},
                           duration=2.0, reference=10.0, record=True)
    np.testing.assert_array_equal(by_worlds.signals["x"], swept.signals["x"])
    assert set(by_worlds.params) == {"k", "xc"}             # lever_arm and damping did not vary
    for i, w in enumerate(worlds):
        np.testing.assert_array_equal(by_worlds.signals["x"][i],
                                      simulate(w, PI, duration=2.0, reference=10.0).x)
    laws = [dataclasses.replace(PI, K=K) for K in (1.0, 5.0)]
    by_laws = simulate_batch(worlds[1], laws, duration=2.0, reference=10.0, record=True)
    np.testing.assert_array_equal(
        by_laws.signals["x"],
        simulate_batch(worlds[1], PI, params={"K": [1.0, 5.0]}, duration=2.0, reference=10.0,
                       record=True).signals["x"])
    same = simulate_batch(worlds[1], [PI, PI], duration=1.0, reference=10.0)   # nothing varies: 2 rows
    assert len(same) == 2 and same.params == {}


def test_batch_refuses_what_it_would_drop(preset, screen):
    noisy = World(preset, contact=screen, surface=7.0, force_sensor=ForceSensor(noise_std=0.1))
    with pytest.raises(ParameterError, match=r"World\.force_sensor = .*sensors are ideal in a sweep"):
        simulate_batch(noisy, PI, params={"K": [1.0]}, duration=1.0)
    base = World(preset, contact=screen, surface=7.0)
    with pytest.raises(ParameterError, match=r"world\[1\]\.dt differs from world\[0\]\.dt"):
        simulate_batch([base, dataclasses.replace(base, dt=0.001)], PI, duration=1.0)
    with pytest.raises(ParameterError, match=r"controller\[\*\]\.velocity differs"):
        simulate_batch(base, [PI, dataclasses.replace(PI, velocity="true")], duration=1.0,
                       allow_true_state=True)
    with pytest.raises(ParameterError, match=r"params\['K'\]: also varies"):
        simulate_batch(base, [PI, dataclasses.replace(PI, K=1.0)], params={"K": [1.0, 2.0]}, duration=1.0)
