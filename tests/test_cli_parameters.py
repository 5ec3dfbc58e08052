"""``forcekit run --set`` and ``--schedule``: run-time parameters from the command line, bad input."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from forcekit.cli import app
from forcekit.runtime import read_log


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def _started(path):
    return [e for e in read_log(path).events if e["event"] == "parameter started"]


def test_set_and_schedule_change_the_run_and_land_in_the_log(tmp_path):
    plan = tmp_path / "plan.csv"
    plan.write_text("time_s,name,value,ramp_s\n1.5,reference,9.5,0.2\n")
    path = tmp_path / "run.fklog"
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "2", "--set", "K=10@1.0s~0.25s",
               "--set", "D=2@0.5s", "--schedule", str(plan), "--log", str(path), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["meta"]["parameters"]["schedule"] == ["D=2@0.5s", "K=10@1s~0.25s", "reference=9.5@1.5s~0.2s"]
    started = _started(path)
    assert [(e["name"], e["t"], e["new"]) for e in started] == [
        ("D", 0.5, 2.0), ("K", 1.0, 10.0), ("reference", 1.5, 9.5)]
    assert started[1]["cycles"] == 50 and started[1]["old"] == 5.0
    reference = read_log(path).columns["reference"]
    assert reference[0] == 10.0 and reference[-1] == 9.5           # the level from 1.5 s + 0.2 s on


def test_a_change_to_the_same_value_leaves_the_run_bit_for_bit():
    a = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "1", "--json")
    b = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "1", "--set", "K=5@0.5s", "--json")
    assert a.exit_code == b.exit_code == 0
    assert json.loads(a.stdout)["final"] == json.loads(b.stdout)["final"]   # K = 5 is no change


@pytest.mark.parametrize("args, words", [
    (["--set", "Q=60@1s"], ["no run-time parameter 'Q'", "K (N/rad), D (N s/rad), Kc (Nm/N), Ti (s)",
                            "reference (rad)"]),
    (["--set", "K=-60@1s"], ["K = -60.0", "outside its safe range 0 < K < inf N/rad"]),
    (["--set", "Ti=0@1s"], ["Ti = 0.0", "0.005 <= Ti <= inf s"]),
    (["--set", "K=60@5s"], ["time 5 s is outside the run", "<= 1.995 s"]),
    (["--set", "K=60@-1s"], ["time -1 s is outside the run"]),
    (["--set", "K60@1s"], ["--set 'K60@1s'", "expected NAME=VALUE@TIME[~RAMP]", "K=60@2.0s"]),
    (["--set", "reference=150@1s", "--position-limits", "-20:20"], ["-20 < reference < 20 rad"]),
])
def test_bad_changes_exit_2_naming_the_problem_and_nothing_runs(tmp_path, args, words):
    path = tmp_path / "never.fklog"
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "2", "--log", str(path), *args)
    assert r.exit_code == 2, r.stdout
    for word in words:
        assert word in r.stderr
    assert not path.exists()                                   # the loop never started


@pytest.mark.parametrize("body, words", [
    ("time_s,name,value\n1,K,10\n1.5,K\n", ["line 3", "expected 3 fields"]),
    ("t,name,value\n", ["line 1", "expected the header time_s,name,value"]),
    ("time_s,name,value\n# comment\n1,Q,10\n", ["line 3", "no run-time parameter 'Q'"]),
    ("time_s,name,value\n1,K,ten\n", ["line 2", "value = 'ten'"]),
])
def test_a_schedule_file_that_does_not_parse_exits_2_naming_the_line(tmp_path, body, words):
    plan = tmp_path / "plan.csv"
    plan.write_text(body)
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "2", "--schedule", str(plan))
    assert r.exit_code == 2
    for word in words:
        assert word in r.stderr


def test_a_missing_schedule_file_exits_2(tmp_path):
    r = invoke("run", "fig5.4", "--clock", "simulated", "--schedule", str(tmp_path / "none.csv"))
    assert r.exit_code == 2 and "none.csv" in r.stderr and "cannot be read" in r.stderr
