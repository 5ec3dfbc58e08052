"""``forcekit run`` and ``forcekit log``: JSON contracts, exit statuses, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from forcekit.cli import app


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def test_run_a_scenario_in_the_loop():
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "2", "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "completed" and doc["cycles"] == 400 and doc["Ts"] == 0.005
    assert doc["meta"]["scenario"] == "fig5.4" and doc["meta"]["run"] == "K=5, D=1"
    assert doc["fault"] is None and doc["clock"] == "simulated"
    assert 7.0 < doc["final"]["position"] < 9.0          # pressing into the screen at 7 rad


def test_protective_stop_exits_1_and_names_the_fault(tmp_path):
    path = tmp_path / "stop.fklog"
    r = invoke("run", "fig5.4", "--clock", "simulated", "--force-limit", "5", "--log", str(path),
               "--json")
    assert r.exit_code == 1, r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "protective stop" and doc["fault"]["kind"] == "force limit"
    assert doc["fault"]["limit"] == 5.0 and doc["log"] == str(path)
    r = invoke("log", str(path), "--json")
    assert r.exit_code == 0, r.stderr
    log = json.loads(r.stdout)
    assert log["complete"] and log["rows"] == doc["cycles"] + 1
    assert log["events"][0] == "start" and "fault" in log["events"]
    assert log["meta"]["limits"]["force"] == 5.0
    table = invoke("log", str(path))
    assert table.exit_code == 0 and "exceeds the limit" in table.stdout


def test_log_exports_csv_and_parquet(tmp_path):
    path = tmp_path / "run.fklog"
    assert invoke("run", "fig5.4", "--clock", "simulated", "--duration", "1", "--log",
                  str(path)).exit_code == 0
    csv, pq = tmp_path / "run.csv", tmp_path / "run.parquet"
    r = invoke("log", str(path), "--csv", str(csv), "--parquet", str(pq))
    assert r.exit_code == 0, r.stderr
    data = np.genfromtxt(csv, delimiter=",", names=True)
    assert data.size == 201 and np.all(np.diff(data["time_s"]) > 0)
    import pyarrow.parquet as pqm
    assert pqm.read_table(pq).num_rows == 201


def test_realtime_run_table():
    r = invoke("run", "fig5.4", "--duration", "0.2", "--missed-deadlines", "1000000")
    assert r.exit_code == 0, r.stderr
    assert "completed" in r.stdout and "late start" in r.stdout


@pytest.mark.parametrize("args, text", [
    (["run", "fig5.4", "--clock", "fast"], "--clock"),
    (["run", "fig5.4", "--position-limits", "3"], "--position-limits"),
    (["run", "fig5.4", "--run", "nope"], "--run"),
    (["run", "no-such-scenario"], "no-such-scenario"),
    (["run", "fig5.4", "--torque-limit", "-1"], "SafetyLimits.torque"),
    (["run", "fig5.4", "--stale-cycles", "0"], "stale_cycles"),
    (["run", "fig5.4", "--duration", "0"], "duration"),
    (["log", "/nonexistent/run.fklog"], "run.fklog"),
])
def test_bad_input_exits_2(args, text):
    r = invoke(*args, "--json")
    assert r.exit_code == 2, r.stdout
    assert r.stdout == "" and text in r.stderr and r.stderr.startswith("error:")


def test_an_existing_log_is_never_overwritten(tmp_path):
    path = tmp_path / "old.fklog"
    path.write_bytes(b"precious")
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "1", "--log", str(path))
    assert r.exit_code == 2 and "exists" in r.stderr
    assert path.read_bytes() == b"precious"
