"""One vocabulary for the command line: a flag means one quantity in every command, old
spellings still work (with a message), ``--out`` is a folder everywhere, existing output is
replaced only when asked, errors name the flag, tables name their units."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

import forcekit
from forcekit.cli import app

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

[[checks]]
id = "x3"
run = "short"
quantity = "final.x3"
thesis = 0.1
atol = 1.0
source = "test"
"""
# the spellings that meant different quantities in different commands
AMBIGUOUS = {"--K", "--D", "--R", "--k", "--q3", "--q4"}


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def _commands(group, path=()):
    if hasattr(group, "commands"):
        for name, sub in group.commands.items():
            yield from _commands(sub, (*path, name))
    else:
        yield " ".join(path), group


COMMANDS = dict(_commands(typer.main.get_command(app)))


def _visible_flags(command) -> dict:
    return {opt: p for p in command.params if p.param_type_name == "option" and not p.hidden
            for opt in p.opts}


def test_no_visible_flag_is_ambiguous_or_differs_from_another_only_by_case():
    for name, command in COMMANDS.items():
        flags = _visible_flags(command)
        assert not AMBIGUOUS & set(flags), (name, sorted(AMBIGUOUS & set(flags)))
        lowered = [f.lower() for f in flags]
        assert len(lowered) == len(set(lowered)), (name, sorted(flags))


def test_one_flag_one_quantity_across_commands():
    # flag -> words its help must carry wherever it appears
    meaning = {"--stiffness": ("stiffness", "N/rad"), "--damping": ("damping", "N s/rad"),
               "--wall-stiffness": ("wall", "N/rad"), "--weight-K": ("weight", "motor position"),
               "--weight-D": ("weight", "motor velocity"), "--weight-R": ("weight", "torque")}
    seen = {flag: [] for flag in meaning}
    for name, command in COMMANDS.items():
        for flag, param in _visible_flags(command).items():
            if flag in meaning:
                seen[flag].append(name)
                assert all(w in (param.help or "") for w in meaning[flag]), (name, flag, param.help)
    assert set(seen["--stiffness"]) == {"certify pwq", "certify passivity", "map"}
    assert {"design impedance", "certify popov", "certify separation", "map"} <= set(seen["--weight-K"])
    assert {"certify pwq", "certify popov", "map"} <= set(seen["--wall-stiffness"])


def test_out_is_a_folder_in_every_command():
    with_out = {name: _visible_flags(c)["--out"] for name, c in COMMANDS.items()
                if "--out" in _visible_flags(c)}
    assert set(with_out) == {"simulate", "reproduce", "map", "identify", "excite"}
    for name, param in with_out.items():
        assert param.metavar == "DIR" and "Folder" in param.help, name


def test_every_command_that_writes_takes_overwrite():
    for name in ("simulate", "reproduce", "map", "identify", "excite", "run", "log", "certify popov"):
        assert "--overwrite" in _visible_flags(COMMANDS[name]), name


def test_old_spellings_still_work_with_a_deprecation_message():
    new = invoke("design", "impedance", "--weight-K", 40, "--weight-D", 1, "--weight-R", 1000, "--json")
    old = invoke("design", "impedance", "--K", 40, "--D", 1, "--R=1000", "--json")
    assert new.exit_code == old.exit_code == 0, old.stderr
    assert json.loads(old.stdout) == json.loads(new.stdout) and new.stderr == ""
    for old_flag, new_flag in (("--K", "--weight-K"), ("--D", "--weight-D"), ("--R", "--weight-R")):
        assert f"{old_flag} is deprecated; use {new_flag}" in old.stderr


@pytest.mark.parametrize("args, message", [
    # --K was the desired stiffness in certify pwq and map pwq, a weight in map popov
    (["certify", "pwq", "--controller", "p", "--Kc", "0.02", "--K", "-1", "--D", "1", "--k", "5",
      "--xc", "7", "--xr", "10"], "--stiffness = -1"),
    (["certify", "pwq", "--controller", "p", "--Kc", "0.02", "--stiffness", "1", "--damping", "1",
      "--k", "-5", "--xc", "7", "--xr", "10"], "--wall-stiffness = -5"),
    (["map", "pwq", "--K", "1:2", "--out", "{tmp}"], "--stiffness = '1:2'"),
    (["map", "popov", "--K", "1:2", "--out", "{tmp}"], "--weight-K = '1:2'"),
    (["certify", "popov", "--K", "0", "--D", "1"], "--weight-K = 0"),
])
def test_errors_name_the_flag_even_for_an_old_spelling(args, message, tmp_path):
    r = invoke(*(a.replace("{tmp}", str(tmp_path / "out")) for a in args))
    assert r.exit_code == 2 and r.stdout == ""
    assert "deprecated" in r.stderr and f"error: {message}" in r.stderr, r.stderr
    assert "ImpedanceController" not in r.stderr and not (tmp_path / "out").exists()


def test_simulate_duration_overrides_the_scenarios(tmp_path):
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    r = invoke("simulate", scenario, "--duration", "0.2", "--out", tmp_path / "out", "--json")
    assert r.exit_code == 0, r.stderr
    times = np.loadtxt(tmp_path / "out" / "short_short.csv", delimiter=",", skiprows=1, usecols=0)
    assert times[-1] == pytest.approx(0.2) and "checks" in r.stderr
    bad = invoke("simulate", scenario, "--duration", "-1")
    assert bad.exit_code == 2 and "--duration = -1" in bad.stderr


def test_simulate_refuses_to_overwrite_unless_asked_and_never_a_foreign_file(tmp_path):
    scenario, out = tmp_path / "short.toml", tmp_path / "out"
    scenario.write_text(SHORT)
    assert invoke("simulate", scenario, "--out", out).exit_code == 0
    first = (out / "short.json").read_bytes()
    again = invoke("simulate", scenario, "--out", out)
    assert again.exit_code == 2 and "short" in again.stderr and "--overwrite" in again.stderr
    assert invoke("simulate", scenario, "--out", out, "--overwrite").exit_code == 0
    # a file forcekit did not write, under a name it would write: never replaced
    foreign = tmp_path / "other"
    foreign.mkdir()
    (foreign / "short.json").write_text("my notes")
    r = invoke("simulate", scenario, "--out", foreign, "--overwrite")
    assert r.exit_code == 2 and "did not write" in r.stderr
    assert (foreign / "short.json").read_text() == "my notes"
    assert sorted(p.name for p in foreign.iterdir()) == ["short.json"]
    assert json.loads(first)["scenario"] == "short"


def test_identify_out_is_a_folder_and_the_old_file_form_still_works(tmp_path):
    rng = np.random.default_rng(1)
    u = rng.standard_normal(400)
    y = np.zeros_like(u)
    for t in range(2, u.size):
        y[t] = 1.2 * y[t - 1] - 0.5 * y[t - 2] + 0.3 * u[t - 1]
    data = tmp_path / "io.csv"
    np.savetxt(data, np.column_stack([np.arange(u.size) * 0.01, u, y]), delimiter=",",
               header="t,u,y", comments="")
    args = ["identify", data, "--structure", "arx", "--orders", "2,1,1", "--input", "u", "--output", "y"]
    r = invoke(*args, "--out", tmp_path / "fit")
    assert r.exit_code == 0, r.stderr
    assert (tmp_path / "fit" / "model.toml").is_file()
    assert "(y/u)" in r.stdout and "A(q) coefficient" in r.stdout      # labels with units
    assert invoke(*args, "--out", tmp_path / "fit").exit_code == 2      # exists: not without --overwrite
    old = invoke(*args, "--out", tmp_path / "model.toml")
    assert old.exit_code == 0 and "deprecated" in old.stderr and (tmp_path / "model.toml").is_file()


def test_popov_table_names_units():
    r = invoke("certify", "popov", "--weight-K", 40, "--weight-D", 1)
    assert r.exit_code == 0, r.stderr
    assert "Popov limit kmax on c k (Nm/rad)" in r.stdout and "force scaling c" in r.stdout
    assert "(Nm/N)" in r.stdout and "hurwitz_kmax" not in r.stdout


# --- output paths: one rule ---------------------------------------------------------------

def test_a_missing_folder_of_an_output_file_is_refused_not_created(tmp_path):
    missing = tmp_path / "nonexistent_dir"
    r = invoke("certify", "popov", "--weight-K", 40, "--weight-D", 1, "--plot", missing / "p.png")
    assert r.exit_code == 2 and "--plot" in r.stderr and "does not exist" in r.stderr
    r = invoke("log", tmp_path / "run.fklog", "--csv", missing / "x.csv")
    assert r.exit_code == 2 and "--csv" in r.stderr
    assert not missing.exists()


def test_map_refuses_a_store_that_is_not_one_and_leaves_it_alone(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\nline two\n")
    r = invoke("map", "pwq", "--stiffness", "1,2", "--duration", "0.1", "--executor", "serial",
               "--out", tmp_path / "out", "--store", notes)
    assert r.exit_code == 2 and "not a forcekit map store" in r.stderr
    assert notes.read_text() == "my notes\nline two\n" and not (tmp_path / "out").exists()


def test_python_m_forcekit():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH")) if p))
    done = subprocess.run([sys.executable, "-m", "forcekit", "--version"], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == f"forcekit {forcekit.__version__}"


@pytest.mark.parametrize("name", ["../escaped", "/tmp/forcekit-absolute-name"])
def test_simulate_never_writes_outside_out(tmp_path, name):
    scenario = tmp_path / "case.toml"
    scenario.write_text(SHORT.replace('name = "short"', f'name = "{name}"').replace('run = "short"',
                                                                                   f'run = "{name}"'))
    out = tmp_path / "D" / "sub"
    r = invoke("simulate", scenario, "--out", out)
    assert r.exit_code == 2, (r.stdout, r.stderr)
    written = [p for p in tmp_path.rglob("*") if p.is_file() and p != scenario]
    assert written == [] and not Path("/tmp/forcekit-absolute-name.json").exists()
