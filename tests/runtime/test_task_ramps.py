"""Run-time gain changes of a law of several joints: a bumpless stiffness ramp against a board."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.control import Tunable
from forcekit.multibody import PlanarArm, SimulatedArm, TaskSpaceImpedance
from forcekit.runtime import ParameterChannel, Schedule, run_loop

K0, K1, T_CHANGE, RAMP = 200.0, 400.0, 1.0, 0.3
DEPTH = 0.05                         # the reference behind the screen (m)


@dataclass(frozen=True, eq=False)
class _TunableImpedance:
    """The planar arm's task-space impedance with its stiffness K (N/m) a run-time parameter
    (no packed parameters: the tuner blends the torques of the old and the new law)."""

    arm: PlanarArm
    K: float = K0
    Ts: float = 0.005
    n_joints = 2
    reference_unit = "m"
    uses_true_state = False

    @functools.cached_property
    def law(self) -> TaskSpaceImpedance:
        return TaskSpaceImpedance(self.arm, K=self.K, D=2 * math.sqrt(K0), Ts=self.Ts)

    def tunable(self) -> dict[str, Tunable]:
        return {"K": Tunable("K", "N/m", self.K, 0.0, math.inf, "task-space stiffness",
                             low_open=True)}

    def with_parameters(self, **values):
        for name, value in values.items():
            self.tunable()[name].check(value, "_TunableImpedance")
        return dataclasses.replace(self, **values)

    def initial_state(self, position0, reference0=None):
        return self.law.initial_state(position0, reference0)

    def step(self, state, m):
        return self.law.step(state, m)


def _run(parameters, log=None):
    arm = PlanarArm()
    backend = SimulatedArm(arm)
    rep = run_loop(_TunableImpedance(arm), backend, duration=1.8, clock="simulated", log=log,
                   reference=(arm.screen_position + DEPTH, 0.0), parameters=parameters)
    assert rep.completed, rep.fault
    return rep, backend


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    log = tmp_path_factory.mktemp("ramp") / "ramp.fklog"
    ramped = _run(Schedule.parse([f"K={K1:g}@{T_CHANGE:g}s~{RAMP:g}s"]), log)
    stepped = _run(Schedule.parse([f"K={K1:g}@{T_CHANGE:g}s~0s"]))
    return ramped, stepped, log


def test_a_stiffness_ramp_moves_the_force_smoothly_to_the_new_equilibrium(runs):
    (rep, arm), (step_rep, _), _ = runs
    k = PlanarArm().screen_stiffness
    first = round(T_CHANGE / rep.Ts)
    m = round(RAMP / rep.Ts)
    # before: (5.6) with K0; after the ramp and settling: with K1
    assert arm.force[first - 1] == pytest.approx(k * K0 * DEPTH / (K0 + k), rel=2e-3)
    assert arm.force[-1] == pytest.approx(k * K1 * DEPTH / (K1 + k), rel=2e-3)
    # the step change jumps the torque at its cycle; the ramp takes the jump in m pieces
    jump = np.abs(step_rep.torque[first] - step_rep.torque[first - 1]).max()
    steps = np.abs(np.diff(rep.torque[first - 1: first + m + 1], axis=0)).max()
    assert jump > 1.0                                       # a real step (N m) to smooth
    assert steps <= 1.25 * jump / m                          # (it is jump / m to 1e-5)
    # the force follows the ramp: it rises without a step
    df = np.diff(arm.force[first - 1: first + m + 1])
    assert np.abs(df).max() <= 1.5 * (arm.force[first + m] - arm.force[first - 1]) / m


def test_the_ramp_is_in_the_flight_log(runs):
    (rep, _), _, log = runs
    events = [json.loads(line) for line in open(str(log) + ".events.jsonl")]
    kinds = {e["event"]: e for e in events if e["event"].startswith("parameter")}
    first = round(T_CHANGE / rep.Ts)
    m = round(RAMP / rep.Ts)
    assert set(kinds) == {"parameter requested", "parameter started", "parameter finished"}
    started, finished = kinds["parameter started"], kinds["parameter finished"]
    assert started["name"] == "K" and started["old"] == K0 and started["new"] == K1
    assert started["cycle"] == first and started["cycles"] == m
    assert finished["cycle"] == first + m - 1 and finished["new"] == K1


def test_several_joints_refuse_a_reference_change_and_name_the_laws_parameters():
    arm = PlanarArm()
    with pytest.raises(ParameterError, match=r"no run-time parameter 'reference'.*K \(N/m\)"):
        run_loop(_TunableImpedance(arm), SimulatedArm(arm), duration=0.1, clock="simulated",
                 reference=(0.65, 0.0), parameters=Schedule.parse(["reference=0.7@0.05s"]))


def test_a_channel_changes_a_law_of_several_joints_at_once():
    channel = ParameterChannel()
    channel.set("K", K1, ramp_s=0.0)          # before the run: applied at its first cycle
    rep, arm = _run(channel)
    k = PlanarArm().screen_stiffness
    assert arm.force[-1] == pytest.approx(k * K1 * DEPTH / (K1 + k), rel=2e-3)


def test_a_change_during_a_ramp_starts_from_where_the_ramp_is():
    rep, arm = _run(Schedule.parse([f"K={K1:g}@{T_CHANGE:g}s~{RAMP:g}s", "K=300@1.15s~0.1s"]))
    k = PlanarArm().screen_stiffness
    assert arm.force[-1] == pytest.approx(k * 300.0 * DEPTH / (300.0 + k), rel=2e-3)
    first, second = round(T_CHANGE / rep.Ts), round(1.15 / rep.Ts)
    # no step where the second change starts: the blend is held where it was and faded from
    steps = np.abs(np.diff(rep.torque[first: first + 120], axis=0)).max(axis=1)
    assert steps[second - first - 1] <= 1.25 * steps[second - first - 3]
    assert steps.max() < 0.1                                  # N m per cycle: never a jump


# --- the Cartesian impedance of the three-joint arm against its whiteboard ---------------------
ARM_K_N_PER_M, ARM_FIRST, ARM_CYCLES = (3000.0, 500.0, 3000.0), 250, 100


@pytest.fixture(scope="module")
def arm_runs(tmp_path_factory):
    """The pen held 5 N deep into the board (eq. (5.6) along its normal), the stiffness scale K
    ramped 1 -> 2 at 0.5 s over 0.2 s (100 cycles), and the same change as a step."""
    from forcekit.multibody import CartesianImpedance, Hold, MujocoArm, Whiteboard, irb2000_arm
    from forcekit.runtime import SafetyLimits

    board = Whiteboard()
    arm = irb2000_arm(board=board)
    d, k = np.asarray(board.push_direction), board.stiffness_N_per_m
    Kn = ARM_K_N_PER_M[1]                                   # the board's normal is y
    depth = 5.0 * (Kn + k) / (Kn * k)
    surface = np.asarray(board.surface_point)
    law = CartesianImpedance(arm, trajectory=Hold(surface + depth * d), K_N_per_m=ARM_K_N_PER_M,
                             D_Ns_per_m=(120.0, 30.0, 120.0), force_gain=1.0)
    # force feedback (5.3) divides the joints' Coulomb friction's share of the force by 1 + Kc:
    # without it the pen sticks ~9 % short of (5.6), within the friction band
    q0 = arm.kinematics().solve_position(surface, arm.home)         # the pen on the board
    log = tmp_path_factory.mktemp("arm") / "arm.fklog"
    out = []
    for ramp, path in (("0.2s", log), ("0s", None)):
        backend = MujocoArm(arm, q0=q0)
        rep = run_loop(law, backend, duration=1.2, clock="simulated", log=path,
                       limits=SafetyLimits(wrench_force=50.0),
                       parameters=Schedule.parse([f"K=2@0.5s~{ramp}"]))
        assert rep.completed, rep.fault
        out.append((rep, backend))
    return out, log, Kn * k * depth / (Kn + k), 2 * Kn * k * depth / (2 * Kn + k)


def test_a_stiffness_ramp_of_the_arm_against_the_board_is_bumpless(arm_runs):
    ((rep, arm), (step_rep, step_arm)), _, F_before, F_after = arm_runs
    first, m = ARM_FIRST, ARM_CYCLES
    assert arm.normal_force[first - 1] == pytest.approx(F_before, rel=0.03)
    assert arm.normal_force[-1] == pytest.approx(F_after, rel=0.01)       # (5.6) with 2 K
    # the torque: the step jumps once; the ramp takes the same jump in m equal pieces
    jump = np.abs(step_rep.torque[first] - step_rep.torque[first - 1]).max()
    steps = np.abs(np.diff(rep.torque[first - 1: first + m + 1], axis=0)).max()
    assert jump > 1.0
    assert steps <= 1.25 * jump / m
    # the force rises at about the ramp's mean rate, never by a step (the step change's does)
    rate = (arm.normal_force[first + m] - arm.normal_force[first - 1]) / m
    assert np.abs(np.diff(arm.normal_force[first - 1: first + m + 1])).max() <= 2.0 * rate
    assert np.abs(np.diff(step_arm.normal_force[first - 1: first + m + 1])).max() > 2.0 * rate


def test_the_arms_stiffness_ramp_is_in_the_flight_log(arm_runs):
    _, log, _, _ = arm_runs
    events = [json.loads(line) for line in open(str(log) + ".events.jsonl")]
    kinds = {e["event"]: e for e in events if e["event"].startswith("parameter")}
    assert set(kinds) == {"parameter requested", "parameter started", "parameter finished"}
    started = kinds["parameter started"]
    assert (started["name"], started["old"], started["new"]) == ("K", 1.0, 2.0)
    assert started["cycle"] == ARM_FIRST and started["cycles"] == ARM_CYCLES
    assert kinds["parameter finished"]["cycle"] == ARM_FIRST + ARM_CYCLES - 1
