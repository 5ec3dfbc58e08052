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
    (["run", "fig5.4", "--torque-limit", "-1"], "--torque-limit = -1"),
    (["run", "fig5.4", "--stale-cycles", "0"], "--stale-cycles = 0"),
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


# --- safe defaults, units, exit statuses (issue 9) --------------------------------------------

def test_run_defaults_to_the_scenario_torque_limit_and_a_stated_force_limit():
    from forcekit.cli._runtime import DEFAULT_FORCE_LIMIT

    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "1", "--json")
    assert r.exit_code == 0, r.stderr
    limits = json.loads(r.stdout)["meta"]["limits"]
    assert limits["torque"] == 0.6 and limits["force"] == DEFAULT_FORCE_LIMIT == 100.0
    assert "warning" not in r.stderr


@pytest.mark.parametrize("flag", ["--force-limit", "--torque-limit"])
@pytest.mark.parametrize("off", ["inf", "none"])
def test_a_limit_switched_off_is_warned_about(flag, off):
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "0.5", flag, off, "--json")
    assert r.exit_code == 0, r.stderr
    assert f"warning: {flag} is off" in r.stderr
    key = "force" if flag == "--force-limit" else "torque"
    assert json.loads(r.stdout)["meta"]["limits"][key] is None


def test_every_runnable_scenario_completes_with_the_defaults():
    from forcekit.studies import load_scenario

    for name in ("fig5.4", "fig5.6", "fig6.3", "fig6.4", "fig6.6", "fig6.7", "fig6.9"):
        spec = load_scenario(name).runs[0]
        r = invoke("run", name, "--clock", "simulated", "--duration", str(min(spec.duration, 12.0)),
                   "--json")
        assert r.exit_code == 0, (name, r.stdout, r.stderr)


def test_log_csv_has_units_and_no_nan_torque(tmp_path):
    for extra in ([], ["--force-limit", "5"]):                  # completed, protective stop
        path = tmp_path / f"run{len(extra)}.fklog"
        invoke("run", "fig5.4", "--clock", "simulated", "--duration", "3", "--log", str(path), *extra)
        csv = tmp_path / f"run{len(extra)}.csv"
        assert invoke("log", str(path), "--csv", str(csv)).exit_code == 0
        header = csv.read_text().splitlines()[0].split(",")
        assert header[:8] == ["cycle", "time_s", "position_rad", "force_N", "reference_rad",
                              "command_Nm", "torque_Nm", "late_s"]
        data = np.genfromtxt(csv, delimiter=",", names=True)
        assert np.all(np.isfinite(data["torque_Nm"])) and np.all(np.isfinite(data["command_Nm"]))
        assert data["torque_Nm"][-1] == 0.0


def test_a_duration_the_simulated_joint_cannot_hold_exits_2():
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "1e12", "--json")
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr.startswith("error:") and "at most" in r.stderr and "duration" in r.stderr


def test_a_full_disk_exits_3_with_a_fault_event(tmp_path, monkeypatch):
    import errno

    from forcekit.runtime import FlightRecorder, read_log

    def full_disk(self, buf, n):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(FlightRecorder, "_write_batch", full_disk)
    path = tmp_path / "run.fklog"
    r = invoke("run", "fig5.4", "--clock", "simulated", "--duration", "5", "--log", str(path),
               "--json")
    assert r.exit_code == 3, (r.stdout, r.stderr)
    doc = json.loads(r.stdout)
    assert doc["fault"]["kind"] == "log error" and "No space left" in doc["fault"]["message"]
    events = read_log(path).events
    assert any(e["event"] == "fault" and e["fault"]["kind"] == "log error" for e in events)


_README_LOOP = """
from forcekit.models import irb2000_joint1, ContactSpring
from forcekit.control import ImpedanceController
from forcekit.runtime import SafetyLimits, SimulatedJoint, read_log, run_loop
joint = irb2000_joint1()
screen = ContactSpring(k=5.0, lever_arm=0.006)
law = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6)
robot = SimulatedJoint(joint, contact=screen, surface=7.0)
limits = SafetyLimits(torque=0.6, force=20.0, position=(-1.0, 12.0), velocity=30.0)
report = run_loop(law, robot, duration={duration}, reference=10.0, limits=limits, log="run.fklog")
print(report.status, report.fault, report.timing())
assert report.status == "completed", report.fault
"""


def _fresh(args, cwd):
    import os
    import subprocess
    import sys
    from pathlib import Path

    import forcekit

    src = str(Path(forcekit.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p))
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


def test_the_readme_realtime_example_completes_in_a_fresh_process(tmp_path):
    # The first step() used to run inside the timed loop (0.2-2 s late) and the loop then
    # fired the missed cycles back to back: "missed deadlines", exit 1, in a fresh process.
    # 2 s of the README's 20 s: the first-call costs all come at the start.
    cli = _fresh(["-m", "forcekit.cli", "run", "fig5.4", "--force-limit", "20", "--log",
                  "run.fklog", "--duration", "2"], tmp_path)
    assert cli.returncode == 0, cli.stdout + cli.stderr
    assert "completed" in cli.stdout
    loop = _fresh(["-c", _README_LOOP.format(duration=2.0)], tmp_path / "..")
    assert loop.returncode == 0, loop.stdout + loop.stderr


@pytest.mark.slow
def test_the_readme_realtime_example_as_written(tmp_path):
    cli = _fresh(["-m", "forcekit.cli", "run", "fig5.4", "--force-limit", "20", "--log",
                  "run.fklog"], tmp_path)
    assert cli.returncode == 0, cli.stdout + cli.stderr
