"""The shipped IRB2000-like arm: geometry, home pose, board, flexible joints."""

from __future__ import annotations

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import Whiteboard, irb2000_arm


@pytest.fixture(scope="module")
def arm():
    return irb2000_arm()


def test_home_puts_the_pen_before_the_board_centre(arm):
    kin = arm.kinematics().update(arm.home)
    board = arm.board
    assert np.allclose(kin.position, board.surface_point - 0.02 * board.push_direction, atol=1e-8)
    assert arm.joints == ("joint1", "joint2", "joint3") and arm.motor_joints is None
    assert arm.tool_site == "tool_site" and arm.sensor_site == "ft_sensor"
    assert "whiteboard" in arm.body_names and "whiteboard" not in arm.rigid().body_names


def test_rigid_copy_of_the_flexible_arm_has_the_same_kinematics(arm):
    flex = irb2000_arm(flexible=True)
    assert flex.motor_joints == ("joint1_motor", "joint2_motor", "joint3_motor")
    assert flex.rigid().joints == flex.joints and flex.rigid().motor_joints is None
    assert np.allclose(flex.home, arm.home)
    a = arm.kinematics().update(arm.home)
    b = flex.kinematics().update(flex.home)
    assert np.allclose(a.position, b.position) and np.allclose(a.mass_matrix, b.mass_matrix)


def test_an_unreachable_board_is_refused_with_the_reach():
    with pytest.raises(ParameterError, match=r"reach is 1\.56 m"):
        irb2000_arm(board=Whiteboard(centre_m=(1.7, 0.75)))
