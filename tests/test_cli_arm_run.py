"""``forcekit run`` of an arm study: the run spec's own MuJoCo backend, the task-space force limit."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from forcekit.cli import app
from forcekit.runtime import read_log

STUDY = "circle-hybrid-5deg"


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def test_the_circle_study_runs_under_the_runtime_with_the_simulated_clock(tmp_path):
    r = invoke("run", STUDY, "--clock", "simulated", "--duration", "2", "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    from forcekit.studies import load_scenario

    law = load_scenario(STUDY).runs[0].controller
    assert doc["status"] == "completed" and doc["Ts"] == law.Ts
    assert doc["cycles"] == round(2.0 / law.Ts)
    # the supervisor has the arm's torque limits and --force-limit's default on the wrench
    arm = law.arm
    assert doc["meta"]["limits"]["torque"] == list(arm.torque_limits)
    assert doc["meta"]["limits"]["wrench_force"] == 100.0
    final = doc["final"]
    assert len(final["position"]) == 3 and len(final["tool_position_m"]) == 3
    assert final["normal_force_N"] == pytest.approx(5.0, abs=0.5)      # drawing at 5 N
    assert final["wrench_force_N"] == pytest.approx(np.linalg.norm(final["wrench"][:3]))


def test_a_force_limit_against_the_board_stops_within_one_cycle(tmp_path):
    # the raw sensor reads the tool's weight (2.9 N) off the board; the contact's first cycles
    # (the 5 N reference) exceed 3 N: that cycle commands zero torque and stops the arm
    path = tmp_path / "stop.fklog"
    r = invoke("run", STUDY, "--clock", "simulated", "--duration", "2", "--force-limit", "3",
               "--log", str(path), "--json")
    assert r.exit_code == 1, r.stderr
    doc = json.loads(r.stdout)
    fault = doc["fault"]
    assert doc["status"] == "protective stop" and fault["kind"] == "force limit"
    assert fault["limit"] == 3.0 and fault["value"] > 3.0
    log = read_log(path)
    F = np.linalg.norm(np.column_stack([log.columns[f"wrench.F{c}"] for c in "xyz"]), axis=1)
    over = np.flatnonzero(F > 3.0)
    # the first over-limit measurement is the fault's cycle and the log's last row
    assert over.size == 1 and over[0] == fault["cycle"] == log.rows - 1 > 10
    assert fault["value"] == pytest.approx(F[over[0]])
    torque = np.column_stack([log.columns[f"torque[{j}]"] for j in range(3)])
    assert np.all(np.any(torque[:-1] != 0.0, axis=1))          # the law's torque until then
    np.testing.assert_array_equal(torque[-1], 0.0)             # zero from that cycle on
    assert log.columns["fault"][-1] == 1 and not np.any(log.columns["fault"][:-1])
    table = invoke("log", str(path))
    assert table.exit_code == 0 and "wrench_force" in table.stdout
