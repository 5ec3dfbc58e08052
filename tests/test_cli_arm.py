"""``forcekit arm FILE``: the joints, bodies, sites, actuators, limits and reach of a description."""

from __future__ import annotations

import json
import subprocess

import pytest

TWO_LINK = """<mujoco model="two link">
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1">
      <joint name="a" type="hinge" axis="0 1 0" range="-2 2"/>
      <geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="2"/>
      <body name="l2" pos="0.5 0 0">
        <joint name="b" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.02" mass="1"/>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="a" ctrlrange="-40 40" ctrllimited="true"/></actuator>
</mujoco>
"""


def forcekit_cli(*args: str) -> subprocess.CompletedProcess:
    from typer.testing import CliRunner

    from forcekit.cli import app

    r = CliRunner().invoke(app, list(args), prog_name="forcekit")
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception
    return subprocess.CompletedProcess(["forcekit", *args], r.exit_code, r.stdout, r.stderr)


@pytest.fixture()
def two_link(tmp_path):
    path = tmp_path / "two.xml"
    path.write_text(TWO_LINK)
    return path


def test_json_lists_what_forcekit_drives(two_link):
    done = forcekit_cli("arm", str(two_link), "--torque-limit", "25", "--json")
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert doc["actuated_joints"] == ["a", "b"]
    assert [j["name"] for j in doc["joints"]] == ["a", "b"]
    assert doc["joints"][0]["range"] == [-2.0, 2.0] and doc["joints"][1]["range"] is None
    assert doc["bodies"] == ["world", "l1", "l2"] and doc["sites"] == ["tool_site", "ft_sensor"]
    assert doc["actuators"] == ["motor_a", "motor_b"] and doc["torque_limits_Nm"] == [25.0, 25.0]
    assert doc["reach_m"] > 0.9


def test_the_description_limits_are_used_and_a_missing_one_is_asked_for(two_link):
    done = forcekit_cli("arm", str(two_link), "--json")
    assert done.returncode == 2 and "joint 'b'" in done.stderr and "torque_limit" in done.stderr
    assert done.stdout == ""


def test_table_output_of_the_shipped_arm():
    done = forcekit_cli("arm", "irb2000")
    assert done.returncode == 0, done.stderr
    for text in ("joint1", "joint3", "tool_site", "ft_sensor", "motor_joint1", "reach", "400"):
        assert text in done.stdout


def test_a_file_that_does_not_parse_exits_2_naming_the_line(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(TWO_LINK.replace('<joint name="b" type="hinge"', '<joint name="b" type="twist"'))
    done = forcekit_cli("arm", str(bad))
    assert done.returncode == 2 and done.stdout == ""
    assert f"error: {bad}, line 8:" in done.stderr and "twist" in done.stderr
    broken = tmp_path / "broken.urdf"
    broken.write_text('<robot name="r">\n<link name="a">\n</robot>\n')
    done = forcekit_cli("arm", str(broken), "--json")
    assert done.returncode == 2 and "broken.urdf, line" in done.stderr
    missing = forcekit_cli("arm", str(tmp_path / "none.xml"))
    assert missing.returncode == 2 and "no such description file" in missing.stderr


def test_an_unknown_site_lists_those_present(two_link):
    done = forcekit_cli("arm", str(two_link), "--torque-limit", "5", "--tool-site", "pen")
    assert done.returncode == 2 and "site 'pen'" in done.stderr and "none" in done.stderr
