"""``forcekit run`` of an arm study: the run spec's own MuJoCo backend, the task-space force limit."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import pytest
from typer.testing import CliRunner

import forcekit.studies
from forcekit.cli import app
from forcekit.multibody import PlanarArm, SimulatedArm, TaskSpaceImpedance
from forcekit.runtime import read_log


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


class _PlanarArmAtScreen(SimulatedArm):
    """The planar arm and its screen, with the arm backend's records (duck typing)."""

    @property
    def tool_position(self) -> np.ndarray:
        tip = self.tip
        return np.column_stack([tip[:, 0], np.zeros(len(tip)), tip[:, 1]])

    @property
    def normal_force(self) -> np.ndarray:
        return self.force


@dataclass(frozen=True, eq=False)
class _Run:
    label: str
    controller: object
    duration: float
    reference: tuple
    made: list

    def backend(self):
        backend = _PlanarArmAtScreen(self.controller.arm)
        self.made.append(backend)
        return backend


class _ArmStudy:
    """Study-shaped like the circle studies: ``commands`` with "run" and runs with ``backend()``."""

    name = "arm-at-screen"
    title = "the planar arm pressing its screen"
    source = "test"
    commands = ("run",)

    def __init__(self) -> None:
        arm = PlanarArm()
        K = 200.0                   # against k = 2000 N/m, 5 cm behind the screen: 9.09 N
        law = TaskSpaceImpedance(arm, K=K, D=2 * math.sqrt(K))
        self.made: list = []
        self.runs = (_Run("K = 200 N/m", law, 3.0, (arm.screen_position + 0.05, 0.0), self.made),)

    def run(self, progress=None):
        raise NotImplementedError


@pytest.fixture()
def arm_study(monkeypatch):
    study = _ArmStudy()
    real = forcekit.studies.load_scenario
    monkeypatch.setattr(forcekit.studies, "load_scenario",
                        lambda name: study if name == study.name else real(name))
    return study


def test_run_uses_the_specs_backend_and_reports_the_tool(arm_study, tmp_path):
    r = invoke("run", "arm-at-screen", "--clock", "simulated", "--duration", "2", "--json",
               "--log", str(tmp_path / "run.fklog"))
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "completed" and doc["cycles"] == 400
    assert len(arm_study.made) == 1 and arm_study.made[0].stopped
    # the arm's torque limit and the wrench limit (--force-limit's default) are the supervisor's
    assert doc["meta"]["limits"]["torque"] == arm_study.runs[0].controller.arm.torque_limit
    assert doc["meta"]["limits"]["wrench_force"] == 100.0
    final = doc["final"]
    assert len(final["position"]) == 2 and len(final["tool_position_m"]) == 3
    assert final["tool_position_m"][0] == pytest.approx(arm_study.made[0].tip[-1, 0])
    assert 5.0 < final["normal_force_N"] < 12.0                # pressing the screen
    assert final["wrench_force_N"] == pytest.approx(np.linalg.norm(final["wrench"][:3]))
    table = invoke("run", "arm-at-screen", "--clock", "simulated", "--duration", "0.5")
    assert table.exit_code == 0, table.stderr
    assert "final tool position" in table.stdout and "final sensor |F|" in table.stdout


def test_force_limit_against_the_screen_is_a_protective_stop_within_one_cycle(arm_study, tmp_path):
    path = tmp_path / "stop.fklog"
    r = invoke("run", "arm-at-screen", "--clock", "simulated", "--duration", "2",
               "--force-limit", "3", "--log", str(path), "--json")
    assert r.exit_code == 1, r.stderr
    doc = json.loads(r.stdout)
    fault = doc["fault"]
    assert doc["status"] == "protective stop" and fault["kind"] == "force limit"
    assert fault["limit"] == 3.0 and fault["value"] > 3.0
    log = read_log(path)
    F = np.linalg.norm(np.column_stack([log.columns[f"wrench.F{c}"] for c in "xyz"]), axis=1)
    over = np.flatnonzero(F > 3.0)
    # the first over-limit measurement is the fault's cycle, and the last row of the log
    assert over.size == 1 and over[0] == fault["cycle"] == log.rows - 1 > 10
    assert fault["value"] == pytest.approx(F[over[0]])
    torque = np.column_stack([log.columns[f"torque[{j}]"] for j in range(2)])
    assert np.all(np.any(torque[:-1] != 0.0, axis=1))          # the law's torque until then
    np.testing.assert_array_equal(torque[-1], 0.0)             # zero from that cycle on
    arm = arm_study.made[0]
    assert arm.stopped and len(arm.torque) == fault["cycle"] + 1
    np.testing.assert_array_equal(arm.torque[-1], 0.0)         # the robot got the zero, then stop
