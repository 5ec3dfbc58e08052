"""A scenario file's world tables become one World per run, and the run simulates it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from forcekit import ScenarioError
from forcekit.models import ContactSpring, ForceSensor, JointFriction, PositionSensor, irb2000_joint1
from forcekit.signals import Constant, Sinusoid, Steps
from forcekit.simulation import World, simulate
from forcekit.studies import Scenario, load_scenario

FILE = """
[scenario]
name = "world-trip"
title = "Every world table"
duration = 2.0
x0 = [0.01, 0.0, 0.01, 0.0]
dt = 0.001

[model]
preset = "irb2000_joint1"

[contact]
k = 5.0
damping = 0.1

[surface]
position = {type = "sinusoid", mean = 7.0, amplitude = 0.2, period = 1.5}

[external_force]
value = {type = "steps", initial = 0.0, times = [1.0], values = [2.0]}

[reference]
value = 10.0

[friction]
coulomb = 0.05
static = 0.1

[sensors.position]
resolution = 0.0001

[sensors.force]
noise_std = 0.05
time_constant = 0.01
seed = 3

[controller]
type = "impedance"
K = 5.0
D = 1.0
Kc = 0.02
Ti = 2.0

[[runs]]
label = "base"

[[runs]]
label = "stiff, measuring only"
contact = {k = 50.0, measuring_only = true}
surface = 6.5
external_force = 0.0
"""


def test_a_file_round_trips_into_one_world_per_run(tmp_path):
    path = tmp_path / "world-trip.toml"
    path.write_text(FILE)
    sc = Scenario.from_file(path)
    base, stiff = sc.runs
    assert base.world == World(
        irb2000_joint1(), contact=ContactSpring(k=5.0, damping=0.1),
        surface=Sinusoid(mean=7.0, amplitude=0.2, period=1.5),
        friction=JointFriction(coulomb=0.05, static=0.1),
        position_sensor=PositionSensor(resolution=1e-4),
        force_sensor=ForceSensor(noise_std=0.05, time_constant=0.01, seed=3),
        external_force=Steps(0.0, (1.0,), (2.0,)), dt=0.001, x0=(0.01, 0.0, 0.01, 0.0))
    # a run's own tables replace (or merge over) the scenario's; the rest is shared
    assert stiff.world == dataclasses.replace(base.world, contact=ContactSpring.measuring_only(k=50.0, damping=0.1),
                                              surface=6.5, external_force=0.0)
    assert stiff.world.surface == Constant(6.5) and not stiff.world.contact.acts_on_arm
    assert base.world is base.world                         # built once
    # the older keywords say the same world
    assert World(sc.model, **sc.world(base)) == base.world


def test_a_scenario_run_simulates_its_world(tmp_path):
    path = tmp_path / "world-trip.toml"
    path.write_text(FILE)
    sc = Scenario.from_file(path)
    outcome = sc.run()
    for spec, run in zip(sc.runs, outcome.runs):
        direct = simulate(spec.world, spec.controller, duration=spec.duration, reference=spec.reference)
        np.testing.assert_array_equal(run.result.x, direct.x)
        np.testing.assert_array_equal(run.result.force_measured, direct.force_measured)


def test_a_built_in_scenario_runs_the_same_through_its_world():
    sc = load_scenario("fig5.4")
    spec = sc.runs[0]
    by_world = simulate(spec.world, spec.controller, duration=spec.duration, reference=spec.reference)
    by_keywords = simulate(sc.model, spec.controller, duration=spec.duration, reference=spec.reference,
                           **sc.world(spec))
    np.testing.assert_array_equal(by_world.x, by_keywords.x)


def test_a_surface_without_a_contact_fails_as_the_file_is_read(tmp_path):
    text = FILE.replace("[contact]\nk = 5.0\ndamping = 0.1\n", "").replace(
        "[external_force]\nvalue = {type = \"steps\", initial = 0.0, times = [1.0], values = [2.0]}\n", "")
    text = text.split("[[runs]]")[0] + "[[runs]]\nlabel = \"base\"\n"
    path = tmp_path / "no-contact.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=r"no-contact\.toml: runs\[0\]: World\.surface = .* is given "
                                            r"but contact = None"):
        Scenario.from_file(path)
