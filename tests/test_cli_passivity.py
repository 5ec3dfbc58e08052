"""``forcekit certify passivity``: JSON contract, exit statuses 0 (passive), 1 (not), 2 (bad input)."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from forcekit.cli import app

P = ["--Kc", "0.02", "--stiffness", "5", "--damping", "1"]


def invoke(*args):
    return CliRunner().invoke(app, ["certify", "passivity", *[str(a) for a in args]])


def test_the_thesis_pi_loop_is_not_passive_and_its_witness_is_confirmed():
    r = invoke("--controller", "pi", *P, "--Ti", 2, "--json")
    assert r.exit_code == 1, r.output
    doc = json.loads(r.stdout)
    assert doc["status"] == "not passive" and doc["agree"] is True and doc["passive"] is False
    assert doc["margin"] < 0 and 120 < doc["frequency"] < 160
    assert doc["lmi_margin"] <= doc["margin"]
    assert doc["witness"]["confirmed"] is True and doc["witness"]["growth_rate"] > 0
    assert doc["controller"] == "pi" and doc["lever_arm"] == 0.0


def test_the_p_loop_with_a_lever_arm_is_passive_exit_0():
    r = invoke("--controller", "p", *P, "--lever-arm", 0.1, "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["status"] == "passive" and doc["verification"]["passed"] is True
    assert doc["witness"] is None and doc["certificate"] is not None


def test_the_observer_law_table():
    r = invoke("--controller", "observer", "--weight-K", 40, "--weight-D", 1)
    assert r.exit_code == 1, r.output
    assert "not passive" in r.stdout and "witness:" in r.stdout and "confirmed" in r.stdout


@pytest.mark.parametrize("args, message", [
    (["--controller", "q"], "--controller = 'q'"),
    ([], "--controller = None"),
    (["--controller", "p", "--Kc", "0.02"], "missing --stiffness, --damping"),
    (["--controller", "pi", *P], "missing --Ti"),
    (["--controller", "p", *P, "--Ti", "2"], "--Ti = 2.0"),
    (["--controller", "p", "--Kc", "-1", "--stiffness", "5", "--damping", "1"], "--Kc = -1.0"),
    (["--controller", "p", *P, "--lever-arm", "-1"], "--lever-arm = -1.0"),
    (["--controller", "p", *P, "--weight-K", "40"], "--weight-K"),
    (["--controller", "observer", "--weight-K", "40", "--weight-D", "1", "--stiffness", "5"], "--stiffness"),
    (["--controller", "observer", "--weight-K", "40"], "missing --weight-D"),
    (["--controller", "observer", "--weight-K", "40", "--weight-D", "1", "--observer", "nope"], "--observer"),
    (["--controller", "p", *P, "--solver", "NO_SUCH"], "NO_SUCH"),
])
def test_bad_input_exits_2_naming_the_value(args, message):
    r = invoke(*args)
    assert r.exit_code == 2, r.output
    assert message in r.stderr and r.stdout == ""
