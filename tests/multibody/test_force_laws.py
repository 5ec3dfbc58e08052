"""Direct, hybrid and parallel force control on the three-joint arm at the whiteboard."""

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.multibody import (
    Approach,
    Circle,
    DirectForce,
    HybridForcePosition,
    ParallelForcePosition,
    Sequence,
    Whiteboard,
    irb2000_arm,
    simulate_task,
)

F_REF = 5.0


def _circle_task(arm, *, radius, period, approach_s=0.2, start_s=0.3, standoff_m=0.01, ramp_s=None):
    """A start pose ``standoff_m`` before the circle's first point, the approach to it on the
    board, then the circle: (q0, trajectory)."""
    board = arm.board
    c, u, v, d = board.surface_point, board.axis_u, board.axis_v, board.push_direction
    first = c + radius * u
    kin = arm.kinematics()
    q0 = kin.solve_position(first - standoff_m * d, np.asarray(arm.home, dtype=float))
    circle = Circle(c, radius, u, v, period_s=period, start_s=start_s,
                    ramp_s=0.25 * period if ramp_s is None else ramp_s)
    return q0, Sequence((Approach(first - standoff_m * d, first, approach_s), circle), (approach_s,))


def _errors(arm, trajectory, res, after_s):
    d = arm.board.push_direction
    sel = res.t >= after_s
    ref = np.array([trajectory.position(t) for t in res.t[sel]])
    e = res.tool_position[sel] - ref
    tangential = e - np.outer(e @ d, d)
    force = res.normal_force[sel] - F_REF
    return (float(np.sqrt(np.mean(force ** 2))), float(np.sqrt(np.mean(np.sum(tangential ** 2, axis=1)))),
            float(res.normal_force[sel].mean()))


@pytest.fixture(scope="module")
def flat_arm():
    return irb2000_arm(board=Whiteboard(tilt_deg=0.0))


@pytest.mark.parametrize("law_class", [DirectForce, HybridForcePosition, ParallelForcePosition])
def test_each_law_holds_five_newtons_along_a_circle_segment(flat_arm, law_class):
    q0, trajectory = _circle_task(flat_arm, radius=0.05, period=4.0, ramp_s=0.5)
    law = law_class(flat_arm, trajectory=trajectory, force_reference_N=F_REF)
    assert np.allclose(law.push_direction, flat_arm.board.push_direction)   # from the arm's board
    res = simulate_task(flat_arm, law, duration=0.8, q0=q0)
    force_rms, tangential_rms, mean = _errors(flat_arm, trajectory, res, after_s=0.45)
    assert abs(mean - F_REF) < 0.1
    assert force_rms < 0.05 * F_REF
    assert tangential_rms < 2e-3
    # the pen moved along the circle: a few centimetres of the arc, not a point
    assert np.linalg.norm(res.tool_position[-1] - res.tool_position[int(0.45 / law.Ts)]) > 0.01


def test_force_laws_tune_the_force_reference_and_refuse_bad_input(flat_arm):
    law = HybridForcePosition(flat_arm)
    assert set(law.tunable()) == {"K", "D", "F_ref"}
    assert law.with_parameters(F_ref=8.0).force_reference_N == 8.0
    with pytest.raises(ParameterError, match="F_ref"):
        law.with_parameters(F_ref=1e6)
    with pytest.raises(ParameterError, match="push_direction"):
        HybridForcePosition(irb2000_arm(board=None))
    with pytest.raises(ParameterError, match="push_direction"):
        HybridForcePosition(flat_arm, push_direction=(0.0, 0.0, 0.0))
    with pytest.raises(ParameterError, match="positive stiffness"):
        DirectForce(flat_arm, K_N_per_m=(4000.0, 0.0, 4000.0))


def _hybrid_on_the_tilt(velocity, tilt_deg=5.0, period=8.0):
    arm = irb2000_arm(board=Whiteboard(tilt_deg=tilt_deg))
    q0, trajectory = _circle_task(arm, radius=0.05, period=period, approach_s=0.3, start_s=0.5)
    law = HybridForcePosition(arm, trajectory=trajectory, force_reference_N=F_REF, velocity=velocity)
    res = simulate_task(arm, law, duration=0.5 + 0.25 * period + period, q0=q0)
    return _errors(arm, trajectory, res, after_s=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("velocity", ["observer", "true"])
def test_hybrid_meets_the_issue_on_the_five_degree_tilt(velocity):
    # the issue's first done-when: 10 cm circle, 5 N, 5-degree tilt
    force_rms, tangential_rms, _ = _hybrid_on_the_tilt(velocity)
    assert force_rms < 0.05 * F_REF
    assert tangential_rms < 2e-3
