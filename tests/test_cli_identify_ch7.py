"""``forcekit identify --structure resolver | friction-ramp``: chapter 7's estimators from a data file."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from forcekit.cli import app
from forcekit.identification import IODataset
from forcekit.studies._chapter7 import (FRICTION, RESOLVER_SENSOR, _dataset, constant_torque_run,
                                        torque_ramp_run)


def invoke(*args):
    return CliRunner().invoke(app, ["identify", *map(str, args)])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("ch7")
    return (_dataset(constant_torque_run()).to_csv(d / "resolver.csv"),
            _dataset(torque_ramp_run()).to_csv(d / "ramp.csv"))


def test_resolver_structure(files, tmp_path):
    r = invoke(files[0], "--structure", "resolver", "--json", "--out", tmp_path / "m")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    (k, a2, b2), = RESOLVER_SENSOR.ripple
    assert doc["params"]["a2"]["value"] == pytest.approx(a2, rel=0.02)
    assert doc["params"]["b2"]["value"] == pytest.approx(b2, rel=0.02)
    assert doc["params"]["a2"]["std"] > 0
    assert "a2" in (tmp_path / "m" / "model.toml").read_text()


def test_friction_ramp_structure(files):
    r = invoke(files[1], "--structure", "friction-ramp", "--json")
    assert r.exit_code == 0, r.stderr
    p = json.loads(r.stdout)["params"]
    assert p["breakaway"]["value"] == pytest.approx(FRICTION.static, rel=0.05)
    assert p["coulomb"]["value"] == pytest.approx(FRICTION.coulomb, rel=0.05)
    assert p["breakaway"]["std"] is None                     # no variance: JSON null, not NaN
    r = invoke(files[1], "--structure", "friction-ramp")
    assert r.exit_code == 0 and "break-away torque" in r.stdout


def test_bad_input_exits_2(files, tmp_path):
    r = invoke(files[0], "--structure", "resolver", "--orders", "2,2,0,1")
    assert r.exit_code == 2 and "only for arx and armax" in r.stderr
    still = IODataset.from_arrays(np.zeros(300), np.zeros(300), 0.005).to_csv(tmp_path / "still.csv")
    r = invoke(still, "--structure", "friction-ramp")
    assert r.exit_code == 2 and "never leaves" in r.stderr and r.stdout == ""
    r = invoke(still, "--structure", "resolver")
    assert r.exit_code == 2 and "periods" in r.stderr
