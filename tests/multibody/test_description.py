"""Arms from description files: what Arm adds to an MJCF or URDF, and what it refuses."""

from __future__ import annotations

import numpy as np
import pytest

import forcekit
from forcekit import DescriptionError, ParameterError
from forcekit.multibody import Arm, Whiteboard

TWO_LINK = """
<mujoco model="two link">
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="2"/>
      <body name="l2" pos="0.5 0 0">
        <joint name="b" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="1"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

URDF = """<?xml version="1.0"?>
<robot name="urdf arm">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/><axis xyz="0 0 1"/>
    <limit effort="80" lower="-3" upper="3" velocity="2"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def two_link():
    return Arm.from_xml(TWO_LINK, torque_limit=(30.0, 20.0))


def test_motors_tool_site_and_sensor_are_added(two_link):
    arm = two_link
    assert arm.joints == ("a", "b")
    assert arm.actuator_names == ("motor_a", "motor_b")
    assert arm.torque_limits == (30.0, 20.0)
    assert arm.tool_site == "tool_site" and arm.sensor_site == "ft_sensor"
    assert set(arm.site_names) == {"tool_site", "ft_sensor"}
    m = arm.model
    assert m.nsensor == 2 and m.nu == 2
    assert np.allclose(m.actuator_ctrlrange, [[-30, 30], [-20, 20]])
    assert m.opt.timestep == 0.001 and np.allclose(m.opt.gravity, [0, 0, -9.81])
    # the tool site sits on the last body; the sensor at that body's origin
    assert m.site_bodyid[arm.site_id("tool_site")] == arm.body_id("l2")
    assert arm.body_names == ("world", "l1", "l2")
    assert arm.rigid() is arm and arm.n_joints == 2
    assert np.array_equal(arm.home, [0.0, 0.0])
    # the edited description is a plain value: it compiles again from its text
    again = Arm.from_xml(arm.xml, joints=arm.joints)
    assert again.actuator_names == arm.actuator_names and again.torque_limits == arm.torque_limits


def test_urdf_through_mujocos_importer_takes_the_effort_limit(tmp_path):
    path = tmp_path / "one.urdf"
    path.write_text(URDF)
    arm = Arm.from_file(path)
    assert arm.joints == ("j1",) and arm.torque_limits == (80.0,) and arm.name == "one"
    assert arm.model.nu == 1


def test_unknown_names_list_the_ones_present():
    with pytest.raises(ParameterError, match=r"joint 'c'.*'a', 'b'"):
        Arm.from_xml(TWO_LINK, joints=("a", "c"), torque_limit=1.0)
    with pytest.raises(ParameterError, match=r"site 'tip'.*none"):
        Arm.from_xml(TWO_LINK, tool_site="tip", torque_limit=1.0)
    arm = Arm.from_xml(TWO_LINK, torque_limit=1.0)
    with pytest.raises(ParameterError, match=r"body 'l3'.*'world', 'l1', 'l2'"):
        arm.body_id("l3")


def test_a_missing_torque_limit_is_asked_for():
    with pytest.raises(ParameterError, match="torque_limit"):
        Arm.from_xml(TWO_LINK)


def test_a_description_that_does_not_parse_names_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(TWO_LINK.replace('type="hinge" axis="0 1 0"/>\n      <geom type="capsule" '
                                    'fromto="0 0 0 0.5', 'type="hinge" axis="0 1 0">\n      <geom '
                                    'type="capsule" fromto="0 0 0 0.5', 1))
    with pytest.raises(DescriptionError) as info:
        Arm.from_file(bad, torque_limit=1.0)
    assert str(bad) in str(info.value) and info.value.line is not None
    assert f"line {info.value.line}" in str(info.value)
    assert isinstance(info.value, forcekit.ForcekitError) and forcekit.DescriptionError is DescriptionError
    wrong = tmp_path / "wrong.xml"
    wrong.write_text(TWO_LINK.replace('type="hinge"', 'type="bogus"', 1))
    with pytest.raises(DescriptionError, match=r"wrong\.xml, line 5: .*bogus") as info:
        Arm.from_file(wrong, torque_limit=1.0)
    assert info.value.line == 5 and info.value.path == str(wrong)


def test_a_board_out_of_reach_is_refused_naming_the_reach(two_link):
    with pytest.raises(ParameterError, match=r"reach of 0\.9\d* m"):
        two_link.with_board(Whiteboard(distance_m=0.3, centre_m=(2.0, 0.0)))
