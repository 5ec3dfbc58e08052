"""The command line: output contracts and exit statuses.

Most cases run in-process through Typer's runner (the same app; stdout and
stderr apart), since each fresh interpreter costs seconds of start-up; the
cases about the process itself (the entry point, the warnings it shows on
stderr) run as separate processes (:func:`forcekit_process`).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import forcekit

SRC = str(Path(forcekit.__file__).resolve().parents[1])

SHORT = """
[scenario]
name = "short"
title = "A short run"
source = "test"
duration = 0.5

[model]
preset = "irb2000_joint1"

[contact]
k = 5.0

[surface]
position = 0.01

[reference]
value = 0.1

[controller]
type = "impedance"
K = 5.0
D = 1.0

[[runs]]
label = "K=5, D=1"

[[runs]]
label = "K=1, D=1"
controller = { K = 1.0 }

[[checks]]
id = "{check_id}"
run = "K=5, D=1"
quantity = "final.x3"
thesis = {thesis}
atol = 1.0
source = "test"
"""


def forcekit_process(*args: str, env_extra: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m forcekit.cli ARGS`` in a fresh process (the entry point, as a user runs it)."""
    env = {**os.environ, **(env_extra or {})}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (SRC, env.get("PYTHONPATH")) if p)
    return subprocess.run([sys.executable, "-m", "forcekit.cli", *args], capture_output=True,
                          text=True, env=env, timeout=300)


def forcekit_cli(*args: str, env_extra: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``forcekit ARGS`` in-process through Typer's runner: exit status, stdout and stderr apart."""
    from typer.testing import CliRunner

    from forcekit.cli import app

    r = CliRunner().invoke(app, list(args), env=env_extra, prog_name="forcekit")
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception           # a crash is a traceback here, not an exit status
    return subprocess.CompletedProcess(["forcekit", *args], r.exit_code, r.stdout, r.stderr)


def short_scenario(tmp_path: Path, thesis: float = 0.1, check_id: str = "x3") -> Path:
    path = tmp_path / f"short_{check_id}.toml"
    path.write_text(SHORT.replace("{thesis}", repr(thesis)).replace("{check_id}", check_id))
    return path


def test_version():
    done = forcekit_process("--version")
    assert done.returncode == 0 and forcekit.__version__ in done.stdout


def test_scenarios_json():
    done = forcekit_cli("scenarios", "--json")
    assert done.returncode == 0, done.stderr
    listed = {s["name"]: s for s in json.loads(done.stdout)}
    assert "Fig 5.4" in listed["fig5.4"]["source"] and listed["fig5.4"]["title"]


def test_simulate_fig54_json_contract():
    done = forcekit_process("simulate", "fig5.4", "--json")
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)  # exactly one JSON object on stdout
    assert doc["scenario"] == "fig5.4"
    assert [r["label"] for r in doc["runs"]] == ["K=5, D=1", "K=1, D=1", "K=1, D=0.5"]
    first = doc["runs"][0]
    assert (first["params"]["K"], first["params"]["D"], first["params"]["Kc"]) == (5.0, 1.0, 0.02)
    assert set(first["final"]) == {"x1", "x2", "x3", "x4", "force"}
    # Henriksson 2000, eqs. (5.5)-(5.6): x_inf = 8.5 rad, F_inf = 7.5 N for K = 5
    assert first["predicted"] == {"x_inf": 8.5, "F_inf": 7.5}
    assert abs(first["final"]["x3"] - 8.5) <= 0.005 * 8.5
    assert abs(first["final"]["force"] - 7.5) <= 0.01 * 7.5


def test_simulate_unknown_name_exits_2():
    done = forcekit_cli("simulate", "nosuch")
    assert done.returncode == 2
    assert done.stdout == ""
    assert "error:" in done.stderr and "nosuch" in done.stderr and "fig5.4" in done.stderr


def test_simulate_malformed_toml_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nname = \n")
    done = forcekit_cli("simulate", str(bad), "--json")
    assert done.returncode == 2 and done.stdout == ""
    assert "malformed TOML" in done.stderr and "line 2" in done.stderr


def test_bad_scenario_writes_nothing_to_out(tmp_path):
    bad = short_scenario(tmp_path)
    bad.write_text(bad.read_text().replace("k = 5.0", "k = -5.0"))
    out = tmp_path / "out"
    done = forcekit_cli("simulate", str(bad), "--out", str(out))
    assert done.returncode == 2 and "contact.k" in done.stderr
    assert not out.exists() or not list(out.iterdir())


def test_simulate_out_writes_signals_figure_and_json(tmp_path):
    out = tmp_path / "out"
    done = forcekit_cli("simulate", str(short_scenario(tmp_path)), "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    names = {p.name for p in out.iterdir()}
    written = {"short.json", "short.png", "short_K-5-D-1.csv", "short_K-5-D-1.parquet",
               "short_K-1-D-1.csv", "short_K-1-D-1.parquet"}
    assert names == written | {".forcekit-outputs"}      # the record of what forcekit wrote
    assert set(json.loads((out / ".forcekit-outputs").read_text())["files"]) == written
    assert json.loads((out / "short.json").read_text()) == json.loads(done.stdout)
    header = (out / "short_K-5-D-1.csv").read_text().splitlines()[0]
    assert header.startswith("t_s,phi1_rad")


def test_reproduce_exit_status_follows_the_checks(tmp_path):
    passing, failing = short_scenario(tmp_path, 0.1, "ok"), short_scenario(tmp_path, 50.0, "bad")
    done = forcekit_cli("reproduce", "--out", str(tmp_path / "ok"), "--scenario", str(passing))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "ok" / "results.json").exists()
    done = forcekit_cli("reproduce", "--out", str(tmp_path / "bad"), "--scenario", str(failing))
    assert done.returncode == 1, done.stderr
    assert json.loads((tmp_path / "bad" / "results.json").read_text())["passed"] is False


@pytest.mark.parametrize("args", [["simulate"], ["reproduce", "--nosuch-option"]])
def test_usage_errors_exit_2(args):
    assert forcekit_cli(*args).returncode == 2


# --- every bad input of the foundation's contract: clear message, exit 2, nothing written

BASE = SHORT.replace("{thesis}", "0.1").replace("{check_id}", "x3")


def scenario(tmp_path: Path, old: str, new: str) -> Path:
    assert old in BASE
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(old, new, 1))
    return path


@pytest.mark.parametrize("old, new, words", [
    ("k = 5.0", "k = -5.0", ["contact", "-5.0", "> 0"]),
    ("k = 5.0", "k = nan", ["contact", "nan"]),
    ("K = 5.0\nD = 1.0", "K = 5.0\nD = 1.0\nTs = 0.0", ["Ts", "0.0", "> 0"]),
    ("duration = 0.5", "duration = 0.5\ndt = 0.003", ["not a whole multiple", "0.003"]),
    ("K = 5.0\nD = 1.0", "K = 5.0\nD = 1.0\nKc = 100.0", ["diverged", "unstable"]),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, old, new, words):
    out = tmp_path / "out"
    proc = forcekit_cli("simulate", str(scenario(tmp_path, old, new)), "--out", str(out), "--json")
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    for w in words:
        assert w in proc.stderr, (w, proc.stderr)
    assert not out.exists() or not any(out.iterdir())


# --- issue 9: checks that fail, scenarios each command serves, skipped data, safe names

def test_simulate_exits_1_on_a_failing_check_and_its_json_carries_the_checks(tmp_path):
    done = forcekit_cli("simulate", str(short_scenario(tmp_path, 50.0, "far")), "--json")
    assert done.returncode == 1, done.stderr
    doc = json.loads(done.stdout)
    (check,) = doc["checks"]
    assert doc["passed"] is False and check["pass"] is False and check["outcome"] == "fail"
    assert (check["name"], check["quantity"], check["unit"], check["status"]) == (
        "far", "final.x3", "rad", "reproduced")
    assert check["comparison"] == "~" and check["bound"] == 50.0 and check["tolerance"] == {"atol": 1.0}
    assert isinstance(check["value"], float) and "final.x3" in check["text"]
    done = forcekit_cli("simulate", str(short_scenario(tmp_path, 50.0, "far")))
    assert done.returncode == 1 and "FAIL" in done.stdout and "Some checks fail" in done.stdout
    done = forcekit_cli("simulate", str(short_scenario(tmp_path, 0.1, "near")), "--json")
    assert done.returncode == 0 and json.loads(done.stdout)["checks"][0]["pass"] is True


@pytest.mark.parametrize("name", ["ch4", "multibody-2d", "popov-fig6.2"])
def test_simulate_refuses_a_study_and_names_the_command_that_serves_it(name):
    done = forcekit_cli("simulate", name, "--json")
    assert done.returncode == 2 and done.stdout == ""
    assert f"forcekit reproduce --scenario {name}" in done.stderr


def test_run_refuses_a_study_and_names_the_command_that_serves_it():
    done = forcekit_cli("run", "popov-fig6.2", "--clock", "simulated", "--json")
    assert done.returncode == 2 and done.stdout == ""
    assert "forcekit reproduce --scenario popov-fig6.2" in done.stderr


def test_scenarios_shows_the_commands_that_accept_each():
    done = forcekit_cli("scenarios", "--json")
    listed = {s["name"]: s["commands"] for s in json.loads(done.stdout)}
    assert listed["fig5.4"] == ["simulate", "run", "reproduce"] and listed["ch4"] == ["reproduce"]
    assert all("reproduce" in c for c in listed.values())
    table = forcekit_cli("scenarios").stdout
    assert "commands" in table and "simulate, run, reproduce" in table


def test_a_users_scenario_without_a_citation_simulates(tmp_path):
    path = short_scenario(tmp_path)
    path.write_text(path.read_text().replace('source = "test"\n', "", 1))
    done = forcekit_cli("simulate", str(path), "--json")
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("name", ["../escaped", "/tmp/forcekit-absolute"])
def test_a_scenario_name_cannot_write_outside_out(tmp_path, name):
    path = short_scenario(tmp_path)
    path.write_text(path.read_text().replace('name = "short"', f'name = "{name}"'))
    out = tmp_path / "D" / "sub"
    for args in (["simulate", str(path), "--out", str(out)],
                 ["reproduce", "--scenario", str(path), "--out", str(out)]):
        done = forcekit_cli(*args)
        assert done.returncode == 2, done.stderr
        assert "scenario.name" in done.stderr and "letters, digits" in done.stderr
        assert not (tmp_path / "D").exists() and not Path("/tmp/forcekit-absolute.json").exists()


def test_reproduce_shows_checks_in_natural_form(tmp_path):
    path = short_scenario(tmp_path)
    path.write_text(path.read_text().replace("thesis = 0.1\natol = 1.0", "bound = 1.0"))
    done = forcekit_cli("reproduce", "--scenario", str(path), "--out", str(tmp_path / "r"))
    assert done.returncode == 0, done.stderr
    assert re.search(r"final\.x3 [0-9.e-]+ rad <= 1 rad", done.stdout), done.stdout
    assert "All checks pass: 1 of 1" in done.stdout and "1 reproduced" in done.stdout


def test_reproduce_without_data_counts_skipped_checks_and_exits_3(tmp_path):
    empty = tmp_path / "no-data"
    empty.mkdir()
    done = forcekit_cli("reproduce", "--scenario", "measured-data", "--out", str(tmp_path / "r"),
                        env_extra={"FORCEKIT_DATA": str(empty)})
    assert done.returncode == 3, done.stderr
    assert "all checks pass" not in done.stdout.lower()
    assert "4 skipped" in done.stdout and "FORCEKIT_DATA" in done.stdout and str(empty) in done.stdout
    doc = json.loads((tmp_path / "r" / "results.json").read_text())
    assert doc["counts"]["skipped"] == 4 and doc["exit_status"] == 3
    assert {c["outcome"] for c in doc["checks"]} == {"skipped"}
    html = (tmp_path / "r" / "index.html").read_text()
    assert "were skipped" in html and "FORCEKIT_DATA" in html and "All checks pass" not in html


def test_an_old_spelling_in_a_file_is_warned_about_on_stderr(tmp_path):
    # Python hides DeprecationWarning outside __main__; the command line shows forcekit's own
    path = tmp_path / "old.toml"
    path.write_text(SHORT.replace("{thesis}", "0.1").replace("{check_id}", "x3")
                    .replace("k = 5.0\n", "k = 5.0\nload_gain = 0.006\n", 1))
    r = forcekit_process("simulate", str(path), "--json")
    assert r.returncode == 0, r.stderr
    assert "warning: " in r.stderr and "contact.load_gain is deprecated" in r.stderr
    assert "DeprecationWarning" not in r.stderr          # one line in the CLI's own style
    json.loads(r.stdout)                                  # stdout stays one JSON object


# --- certify pwq --k-range: robust certificates -------------------------------------------

_PI_5_9 = ["certify", "pwq", "--controller", "pi", "--Kc", "0.02", "--Ti", "2", "--stiffness", "5",
           "--damping", "1", "--xc", "7", "--xr", "10"]


def test_certify_pwq_k_range_json_reports_the_box():
    import json as _json

    from typer.testing import CliRunner as _Runner

    from forcekit.cli import app as _app

    r = _Runner().invoke(_app, _PI_5_9 + ["--k-range", "1", "40", "--json"])
    assert r.exit_code == 0, r.output
    doc = _json.loads(r.stdout)
    assert doc["status"] == "certified" and doc["k_range"] == [1.0, 40.0]
    assert doc["verified"]["passed"] and len(doc["verified"]["corners"]) == 2
    for key in ("method", "cells", "P", "reason", "solve_seconds", "vertices", "damping_range"):
        assert key in doc


def test_certify_pwq_k_range_1_500_old_spellings_and_no_single_function():
    import json as _json

    from typer.testing import CliRunner as _Runner

    from forcekit.cli import app as _app

    args = ["certify", "pwq", "--controller", "pi", "--Kc", "0.02", "--Ti", "2", "--K", "5", "--D", "1",
            "--xc", "7", "--xr", "10", "--k-range", "1", "500", "--json"]
    r = _Runner().invoke(_app, args)
    assert r.exit_code == 1, r.output
    doc = _json.loads(r.stdout)
    assert doc["status"] == "not certified" and doc["k_range"] == [1.0, 500.0]
    assert doc["witness"]["rate"] > 0 and "verified" in doc


@pytest.mark.parametrize("extra, text", [
    (["--k-range", "1", "40", "--wall-stiffness", "5"], "--wall-stiffness"),
    (["--k-range", "1", "40", "--k", "5"], "--wall-stiffness"),
    (["--k-range", "40", "1"], "--k-range"),
    (["--k-range", "1", "40", "--damping-range", "-1", "0"], "--damping-range"),
    (["--damping-range", "0", "1", "--wall-stiffness", "5"], "--k-range"),
    (["--k-range", "1", "40", "--max-pieces", "0"], "--max-pieces"),
])
def test_certify_pwq_k_range_bad_input_exits_2(extra, text):
    from typer.testing import CliRunner as _Runner

    from forcekit.cli import app as _app

    r = _Runner().invoke(_app, _PI_5_9 + extra)
    assert r.exit_code == 2, r.output
    assert text in r.output
