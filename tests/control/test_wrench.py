"""Wrench sensing: frame changes, tool gravity, bias and tare, the low-pass (hand-computed cases)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import WrenchProcessing, rotate_wrench, shift_wrench, tool_gravity_wrench

RZ90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])     # base <- sensor
RX180 = np.diag([1.0, -1.0, -1.0])                                          # sensor z points down


def test_rotate_wrench_turns_force_and_moment_alike():
    w = rotate_wrench([1.0, 0.0, 0.0, 0.0, 2.0, 3.0], RZ90)
    np.testing.assert_allclose(w, [0.0, 1.0, 0.0, -2.0, 0.0, 3.0], atol=1e-15)


def test_shift_wrench_moves_the_moment_reference():
    # -10 N along z acting at A; about B = A + (1, 0, 0) its moment is (A - B) x f = (0, -10, 0)
    w = shift_wrench([0.0, 0.0, -10.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(w, [0.0, 0.0, -10.0, 0.0, -10.0, 0.0], atol=1e-15)
    # and back again
    np.testing.assert_allclose(shift_wrench(w, [-1.0, 0.0, 0.0]), [0, 0, -10.0, 0, 0, 0], atol=1e-15)


def test_the_tool_gravity_wrench_by_hand():
    # 0.5 kg, 0.1 m along the sensor's x: f = (0, 0, -4.905), c x f = (0, 0.4905, 0)
    np.testing.assert_allclose(tool_gravity_wrench(0.5, (0.1, 0, 0), np.eye(3)),
                               [0, 0, -4.905, 0, 0.4905, 0], atol=1e-15)
    # the sensor upside down: gravity points along its +z, the moment turns with it
    np.testing.assert_allclose(tool_gravity_wrench(0.5, (0.1, 0, 0), RX180),
                               [0, 0, 4.905, 0, -0.4905, 0], atol=1e-15)


@pytest.mark.parametrize("R", [np.eye(3), RX180, RZ90])
def test_a_tool_at_rest_in_free_space_reads_zero(R):
    proc = WrenchProcessing(tool_mass_kg=0.5, tool_cog_m=(0.1, 0.0, 0.0), bias=(1, 2, 3, 0.1, 0.2, 0.3),
                            tool_offset_m=(0.0, 0.0, -0.12))
    raw = np.array([1, 2, 3, 0.1, 0.2, 0.3]) - tool_gravity_wrench(0.5, (0.1, 0, 0), R)
    np.testing.assert_allclose(proc.process(proc.initial_state(), raw, R), np.zeros(6), atol=1e-14)


def test_a_lateral_push_at_the_tip_is_the_exerted_wrench_at_the_tip_in_the_base_frame():
    # the tip 0.1 m below the sensor exerts 3 N along the sensor's x: about the sensor origin
    # the moment is r x f = (0, 0, -0.1) x (3, 0, 0) = (0, -0.3, 0); about the tip, none
    proc = WrenchProcessing(tool_offset_m=(0.0, 0.0, -0.1))
    raw = [3.0, 0.0, 0.0, 0.0, -0.3, 0.0]
    np.testing.assert_allclose(proc.process(proc.initial_state(), raw, np.eye(3)),
                               [3, 0, 0, 0, 0, 0], atol=1e-15)
    # the sensor turned 90 degrees about z: its x is the base's y
    np.testing.assert_allclose(proc.process(proc.initial_state(), raw, RZ90), [0, 3, 0, 0, 0, 0],
                               atol=1e-15)


def test_tare_takes_the_offset_at_the_first_call_and_keeps_gravity_compensation():
    proc = WrenchProcessing(tool_mass_kg=0.5, tool_cog_m=(0.1, 0.0, 0.0), tare=True)
    offset = np.array([0.7, -0.2, 1.1, 0.01, -0.03, 0.02])
    state = proc.initial_state()
    first = offset - tool_gravity_wrench(0.5, (0.1, 0, 0), np.eye(3))
    np.testing.assert_allclose(proc.process(state, first, np.eye(3)), np.zeros(6), atol=1e-14)
    np.testing.assert_allclose(state[1:7], offset, atol=1e-15)
    # another pose at rest: still zero; a 2 N push down (base -z at the sensor origin) shows
    again = offset - tool_gravity_wrench(0.5, (0.1, 0, 0), RX180)
    np.testing.assert_allclose(proc.process(state, again, RX180), np.zeros(6), atol=1e-14)
    push = again + np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0])     # sensor +z is base -z
    np.testing.assert_allclose(proc.process(state, push, RX180), [0, 0, -2.0, 0, 0, 0], atol=1e-14)


def test_the_low_pass_is_first_order_and_starts_at_the_first_reading():
    Ts = 0.002
    proc = WrenchProcessing(lowpass_hz=math.log(2.0) / (2 * math.pi * Ts), Ts=Ts)   # gain 1/2
    assert proc.smoothing == pytest.approx(0.5, rel=1e-14)
    state = proc.initial_state()
    step = np.array([1.0, 0, 0, 0, 0, 2.0])
    assert np.all(proc.process(state, np.zeros(6), np.eye(3)) == 0.0)
    out = [proc.process(state, step, np.eye(3)) for _ in range(3)]
    np.testing.assert_allclose([o[0] for o in out], [0.5, 0.75, 0.875], rtol=1e-14)
    np.testing.assert_allclose([o[5] for o in out], [1.0, 1.5, 1.75], rtol=1e-14)
    # a constant reading from the start passes unchanged (no start-up transient)
    fresh = proc.initial_state()
    np.testing.assert_allclose(proc.process(fresh, step, np.eye(3)), step, rtol=1e-15)


def test_a_tool_on_a_mujoco_body_reads_its_exerted_wrench():
    """MuJoCo's force/torque sensors: compensated reading = the wrench exerted on the environment."""
    mujoco = pytest.importorskip("mujoco")
    xml = """<mujoco><worldbody><body name="wrist" pos="0 0 1" euler="30 40 10">
      <geom type="box" size=".1 .1 .1" mass="2"/>
      <body name="tool" pos="0 0 -0.2" euler="10 -20 70"><site name="ft"/>
        <geom type="sphere" size=".02" pos="0.03 -0.02 -0.05" mass="0.3"/>
        <site name="tip" pos="0 0.01 -0.12"/></body></body></worldbody>
      <sensor><force site="ft"/><torque site="ft"/></sensor></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tool = model.body("tool").id
    tip = data.site_xpos[model.site("tip").id].copy()
    # the environment pushes back on the tip: -f_exerted, -tau_exerted
    f_ex, tau_ex = np.array([1.0, -2.0, 3.0]), np.array([0.1, 0.2, -0.3])
    data.xfrc_applied[tool, :3] = -f_ex                   # xfrc_applied acts at the body's centre of mass
    data.xfrc_applied[tool, 3:] = -tau_ex + np.cross(tip - data.xipos[tool], -f_ex)
    mujoco.mj_forward(model, data)
    R = data.site_xmat[model.site("ft").id].reshape(3, 3)
    proc = WrenchProcessing(tool_mass_kg=0.3, tool_cog_m=(0.03, -0.02, -0.05),
                            tool_offset_m=(0.0, 0.01, -0.12))
    np.testing.assert_allclose(proc.process(proc.initial_state(), data.sensordata[:6], R),
                               np.r_[f_ex, tau_ex], atol=1e-9)


def test_bad_settings_and_inputs_are_refused_by_name():
    with pytest.raises(ParameterError, match="tool_mass_kg"):
        WrenchProcessing(tool_mass_kg=-1.0)
    with pytest.raises(ParameterError, match=r"tool_cog_m.*3 real numbers"):
        WrenchProcessing(tool_cog_m=(0.0, 0.0))
    with pytest.raises(ParameterError, match="Nyquist frequency 250 Hz"):
        WrenchProcessing(lowpass_hz=300.0)
    with pytest.raises(ParameterError, match="replaces the bias"):
        WrenchProcessing(bias=(1, 0, 0, 0, 0, 0), tare=True)
    proc = WrenchProcessing()
    with pytest.raises(ParameterError, match=r"raw_wrench_sensor.*6 real numbers"):
        proc.process(proc.initial_state(), [1.0, 2.0], np.eye(3))
    with pytest.raises(ParameterError, match="3 x 3 rotation"):
        proc.process(proc.initial_state(), np.zeros(6), np.eye(2))
    assert len(proc.state_names) == proc.state_size == proc.initial_state().size
