"""``forcekit design``: JSON contract, numbers, bad input.

One good and one bad case run as separate processes (``python -m forcekit.cli``),
started together in one fixture: the entry point's stdout is the one JSON object,
its exit status 2 and message on stderr.  Each process costs the interpreter's
start-up (about 2 s, most of it importing python-control), so the remaining
cases and every bad-input case run in-process through Typer's runner: the same
app, stdout and stderr apart.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest
from typer.testing import CliRunner

import forcekit
from forcekit.cli import app
from forcekit.control import butterworth_observer, kalman_observer, lqr_design
from forcekit.models import TwoMassJoint, irb2000_joint1, save_model

SRC = str(Path(forcekit.__file__).resolve().parents[1])
PHYS = dict(J1=1 / 700, J2=0.0019, k=16.4, d=0.003, D1=0.008, D2=0.014)
BASE = ["--weight-K", "40", "--weight-D", "1", "--weight-R", "1000"]

GOOD = {
    "impedance": ["design", "impedance", *BASE, "--json"],
    "impedance-table": ["design", "impedance", *BASE],
    "kalman": ["design", "impedance", *BASE, "--observer", "kalman:1e-2,5e-11", "--json"],
    "model-file": ["design", "impedance", *BASE, "--model", "{model}", "--json"],
    "compliance": ["design", "compliance", "--weight-K", "5", "--weight-D", "1", "--json"],
    "direct-force": ["design", "direct-force", *BASE, "--weight-q3", "0.02", "--Ts", "0.002", "--json"],
}
# case -> (extra arguments, text the error message must contain)
BAD = {
    "observer-not-a-number": (["--observer", "butterworth:abc"], "--observer"),
    "observer-unknown": (["--observer", "luenberger:3"], "luenberger"),
    "observer-kalman-one-number": (["--observer", "kalman:1e-2"], "kalman"),
    "radius-negative": (["--observer", "butterworth:-5"], "radius"),
    "radius-zero": (["--observer", "butterworth:0"], "radius"),
    "R-zero": (["--weight-R", "0"], "--weight-R = 0"),
    "R-negative": (["--weight-R", "-1"], "--weight-R = -1"),
    "K-negative": (["--weight-K", "-1"], "--weight-K = -1"),
    "Ts-zero": (["--Ts", "0"], "--Ts"),
    "model-missing": (["--model", "{missing}"], "no such model file"),
    "model-malformed": (["--model", "{malformed}"], "malformed TOML"),
    "model-bad-key": (["--model", "{badkey}"], "model.theta[3]"),
    # an overflow in the LQR's linear algebra ("SVD did not converge") before the limit
    "model-huge-stiffness": (["--model", "{huge}"], "model.physical.k = 1e+300"),
    "model-rigid-friction": (["--model", "{rigid}"], "--structure two-mass"),
}
SUBPROCESS_GOOD = ("impedance",)
SUBPROCESS_BAD = ("observer-not-a-number",)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (SRC, env.get("PYTHONPATH")) if p)
    env["COLUMNS"] = "160"
    return env


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("design")
    files = {
        "model": str(save_model(TwoMassJoint.from_physical(**PHYS, name="test joint"), tmp / "joint.toml")),
        "missing": str(tmp / "nonexistent.toml"),
        "malformed": str(tmp / "malformed.toml"),
        "badkey": str(tmp / "badkey.toml"),
        "huge": str(tmp / "huge.toml"),
        "rigid": str(tmp / "rigid.toml"),
    }
    Path(files["huge"]).write_text("[model.physical]\n" + "".join(
        f"{k} = {1e300 if k == 'k' else v!r}\n" for k, v in PHYS.items()))
    Path(files["rigid"]).write_text('[model]\nstructure = "rigid-friction"\n[model.params.M]\nvalue = 95.0\n')
    Path(files["malformed"]).write_text("[model\nform = theta")
    Path(files["badkey"]).write_text('[model]\nform = "theta"\ntheta = [-1.0, 0.0, 0.0, -2.0, 0.0, 0.0, 1.0]\n')
    return files


def bad_args(case: str, files: dict[str, str]) -> list[str]:
    return ["design", "impedance", *BASE, *(a.format(**files) for a in BAD[case][0]), "--json"]


@pytest.fixture(scope="module")
def runs(files):
    commands = {name: [a.format(**files) for a in GOOD[name]] for name in SUBPROCESS_GOOD}
    commands.update({f"bad:{case}": bad_args(case, files) for case in SUBPROCESS_BAD})
    procs = {name: subprocess.Popen([sys.executable, "-m", "forcekit.cli", *args], env=_env(),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, args in commands.items()}
    done = {}
    for name, p in procs.items():
        out, err = p.communicate(timeout=300)
        done[name] = subprocess.CompletedProcess(p.args, p.returncode, out, err)
    for name in GOOD.keys() - done.keys():
        r = CliRunner().invoke(app, [a.format(**files) for a in GOOD[name]])
        done[name] = subprocess.CompletedProcess(GOOD[name], r.exit_code, r.stdout, r.stderr)
    return done


def ok_json(runs, name) -> dict:
    r = runs[name]
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def assert_pole_pairs(pairs, n=4):
    assert len(pairs) == n
    for pair in pairs:
        assert len(pair) == 2 and all(isinstance(x, float) for x in pair)
        assert pair[0] < 0


def test_impedance_json_reproduces_the_thesis_numbers(runs):
    doc = ok_json(runs, "impedance")
    # Henriksson 2000, sec. 6.3: K = 40, D = 1, R = 1000 give c = (l1 + l3)/K = 0.005
    assert doc["c"] == pytest.approx(0.005, rel=0.01)
    assert doc["c"] == pytest.approx(doc["servo_stiffness"] / 40, rel=1e-12)
    assert (doc["K"], doc["D"], doc["R"], doc["q3"], doc["q4"], doc["Ts"]) == (40, 1, 1000, 0.01, 0.01, 0.005)
    assert doc["law"] == "impedance" and doc["model"] == irb2000_joint1().name
    assert len(doc["L"]) == 4 and len(doc["observer_gain"]) == 4
    assert_pole_pairs(doc["closed_loop_poles"])
    assert_pole_pairs(doc["observer_poles"])
    # Appendix B.4, polybutt(4, 110): four poles on the circle of radius 110 rad/s
    radii = [np.hypot(*p) for p in doc["observer_poles"]]
    np.testing.assert_allclose(radii, 110.0, rtol=1e-9)
    assert doc["observer"] == {"method": "butterworth", "radius": 110.0}


def test_gains_agree_with_python_control(runs, preset):
    doc = ok_json(runs, "impedance")
    # a second implementation: python-control's lqr and place on the model (4.7)
    K, _, E = control.lqr(preset.A, preset.B.reshape(4, 1), np.diag([40, 1, 0.01, 0.01]), 1000)
    np.testing.assert_allclose(doc["L"], np.asarray(K).ravel(), rtol=1e-6)
    got = np.array([complex(*p) for p in doc["closed_loop_poles"]])
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(E), rtol=1e-6)
    obs = butterworth_observer(preset, 110.0)
    np.testing.assert_allclose(doc["observer_gain"], obs.Ko, rtol=1e-9)


def test_kalman_observer(runs, preset):
    doc = ok_json(runs, "kalman")
    assert doc["observer"] == {"method": "kalman", "process_noise": 0.01, "measurement_noise": 5e-11}
    assert_pole_pairs(doc["observer_poles"])
    expected = kalman_observer(preset, 1e-2, 5e-11)
    np.testing.assert_allclose(doc["observer_gain"], expected.Ko, rtol=1e-9)
    # the state feedback does not depend on the observer
    assert doc["L"] == ok_json(runs, "impedance")["L"]


def test_model_file(runs):
    doc = ok_json(runs, "model-file")
    model = TwoMassJoint.from_physical(**PHYS)
    assert doc["model"] == "test joint"
    fb = lqr_design(model, 40, 1, 1000)
    np.testing.assert_allclose(doc["L"], fb.L, rtol=1e-9)
    assert doc["c"] == pytest.approx(fb.c, rel=1e-9)
    assert doc["L"] != ok_json(runs, "impedance")["L"]


def test_compliance_has_no_force_scaling(runs, preset):
    doc = ok_json(runs, "compliance")
    assert doc["law"] == "compliance" and doc["c"] == 0.0
    np.testing.assert_allclose(doc["L"], lqr_design(preset, 5, 1).L, rtol=1e-9)
    assert_pole_pairs(doc["closed_loop_poles"])


def test_direct_force_reference_gain(runs, preset):
    doc = ok_json(runs, "direct-force")
    assert doc["law"] == "direct-force" and doc["c"] == 0.0 and doc["Ts"] == 0.002
    fb = lqr_design(preset, 40, 1, 1000, q3=0.02)
    assert doc["lr"] == pytest.approx(fb.lr, rel=1e-9)
    # eq. (6.10): lr gives unit stationary gain from r to the arm position x3
    A_cl = np.asarray(preset.A) - np.outer(preset.B, doc["L"])
    gain = np.linalg.solve(-A_cl, np.asarray(preset.B) * doc["lr"])[2]
    assert gain == pytest.approx(1.0, rel=1e-9)


def test_without_json_prints_a_table(runs):
    r = runs["impedance-table"]
    assert r.returncode == 0, r.stderr
    for text in ("observer gain", "closed-loop poles", "c (Nm/N)", "0.005"):
        assert text in r.stdout
    with pytest.raises(json.JSONDecodeError):
        json.loads(r.stdout)


def assert_refused(code: int, stdout: str, stderr: str, case: str) -> None:
    assert code == 2, (stdout, stderr)
    assert stdout == ""
    assert stderr.startswith("error: ") and BAD[case][1] in stderr
    assert "Traceback" not in stderr


@pytest.mark.parametrize("case", SUBPROCESS_BAD)
def test_bad_input_exits_2_with_a_message_and_no_output(runs, case):
    r = runs[f"bad:{case}"]
    assert_refused(r.returncode, r.stdout, r.stderr, case)


@pytest.mark.parametrize("case", sorted(BAD))
def test_every_bad_input_is_refused_in_process(files, case):
    r = CliRunner().invoke(app, bad_args(case, files))
    assert_refused(r.exit_code, r.stdout, r.stderr, case)
