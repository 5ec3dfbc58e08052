"""From excitation to a running controller: excite -> identify -> design -> certify -> run.

A joint whose parameters differ from (4.7) by known amounts (the true robot) is
excited with the thesis' PRBS (sec. 4.2) through the runtime loop, identified by
the grey-box fit of sec. 4.4 (physical parameters within 2 %), designed for
K = 40 (observer-based impedance control, eq. (6.8)), certified (separation
(6.4)-(6.7) and Popov), and run on the true joint under the 50 N push of
Figs 6.4-6.5 (applied as in scenarios/fig6.4.toml: an external force on the
end effector through the 6 mm lever arm).  The run's stiffness F / deflection
must match the design's within 5 %: the design's is the static gain of the
designed closed loop on the identified model (``observer_loop_equilibrium``,
as fig6.4's consistency check), and with the push only measured (a
measuring-only contact, the analysis model of (5.8)-(5.9)) the law's own K:
deflection = 50 N / K.

The fast variant runs the robot in process; the slow one runs it as a separate
process (``forcekit robot-sim``) over UDP with the locked clock.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import forcekit
from forcekit.cli import app
from forcekit.models import TwoMassJoint, irb2000_joint1, load_model, save_model

PHYSICAL = ("J1", "J2", "k", "d", "D1", "D2")
#: the true joint: (4.7)'s physical joint with these known errors
TRUTH_FACTORS = {"J1": 0.95, "J2": 1.10, "k": 0.92, "d": 1.15, "D1": 1.05, "D2": 0.90}
PUSH, K, LEVER_ARM = 50.0, 40.0, 0.006

#: the true robot, as the excitation meets it (no push); noisy position measurements
ROBOT = """\
[scenario]
name = "chain-robot"
title = "The true joint: (4.7) with known parameter errors, free"
duration = 10.0

[model]
file = "chain-joint.toml"

[contact]
lever_arm = 0.006

[sensors.position]
noise_std = 0.001        # rad
seed = 7

[controller]             # not used by excite or robot-sim; the torque limit is excite's default
type = "observer-impedance"
K = 40.0
D = 1.0
torque_limit = 0.6
"""

#: the law designed on the identified model, run on the true joint under the 50 N push
RUN = """\
[scenario]
name = "chain-run"
title = "Impedance control designed on the identified joint, run on the true one"
duration = 12.0

[model]                  # what the law is designed on
file = "chain-ident/model.toml"

[plant]                  # what it runs on
file = "chain-joint.toml"

[contact]
lever_arm = 0.006

[sensors.position]
noise_std = 0.001
seed = 7

[external_force]         # N: 50 N from 1 s, released at 11 s (Figs 6.4-6.5)
value = { type = "steps", initial = 0.0, times = [1.0, 11.0], values = [50.0, 0.0] }

[controller]
type = "observer-impedance"
K = 40.0
D = 1.0
R = 1000.0
observer = "butterworth:110"
Ts = 0.005
torque_limit = 0.6

[[runs]]
label = "push"

[[runs]]
label = "measured push"
contact = { measuring_only = true }
"""

EXCITE = ["--signal", "prbs", "--amplitude", "0.6", "--frequency", "20", "--duration", "10",
          "--seed", "1"]
DESIGN = ["--weight-K", "40", "--weight-D", "1", "--model", "chain-ident/model.toml"]


def truth_joint() -> TwoMassJoint:
    nominal = TwoMassJoint.from_transfer_parameters(irb2000_joint1().transfer_parameters()).physical()
    return TwoMassJoint.from_physical(*(TRUTH_FACTORS[n] * getattr(nominal, n) for n in PHYSICAL),
                                      name="the chain's true joint")


def write_files(folder: Path) -> None:
    save_model(truth_joint(), folder / "chain-joint.toml")
    (folder / "chain-robot.toml").write_text(ROBOT)
    (folder / "chain-run.toml").write_text(RUN)


class Chain:
    """The commands, run in ``folder`` in process; each result's exit status and JSON kept."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.docs: dict[str, dict] = {}

    def __call__(self, key: str, *args: str, code: int = 0) -> dict:
        cwd = os.getcwd()
        os.chdir(self.folder)          # the scenario files name their model files relatively
        try:
            r = CliRunner().invoke(app, [*args, "--json"])
        finally:
            os.chdir(cwd)
        assert r.exit_code == code, f"{key}: {r.stderr}"
        self.docs[key] = doc = json.loads(r.stdout)
        return doc


def run_chain(chain: Chain, clock: list[str]) -> Chain:
    """excite -> identify -> design -> certify (x2) -> run (both runs of chain-run.toml)."""
    chain("excite", "excite", "chain-robot.toml", *EXCITE, *clock, "--out", "excitation")
    chain("identify", "identify", "excitation/data.csv", "--structure", "two-mass",
          "--output", "position", "--out", "chain-ident")
    chain("design", "design", "impedance", *DESIGN)
    chain("separation", "certify", "separation", *DESIGN)
    chain("popov", "certify", "popov", *DESIGN)
    for label, log in (("push", "push.fklog"), ("measured push", "measured.fklog")):
        chain(label, "run", "chain-run.toml", "--run", label, *clock, "--log", log)
    return chain


def deflection(log_path: Path) -> float:
    """The motor's deflection under the push: rest before it (0.5-1 s) to the end of it (10.5-11 s)."""
    from forcekit.runtime import read_log

    log = read_log(log_path)
    assert log.complete
    t, q = log.columns["t"], log.columns["position"]
    before, pushed = (t >= 0.5) & (t < 1.0), (t >= 10.5) & (t < 11.0)
    return float(q[pushed].mean() - q[before].mean())


def design_deflection(folder: Path) -> float:
    """The designed loop's static deflection under the push, on the identified model."""
    from forcekit.analysis import observer_loop_equilibrium
    from forcekit.studies import load_scenario

    law = load_scenario(folder / "chain-run.toml").runs[0].controller   # designed on [model]
    model = load_model(folder / "chain-ident" / "model.toml")
    rest = [observer_loop_equilibrium(model, law, reference=0.0, lever_arm=LEVER_ARM,
                                      external_force=f).x[0] for f in (0.0, PUSH)]
    return float(rest[1] - rest[0])


def check_chain(chain: Chain) -> None:
    folder, docs = chain.folder, chain.docs
    assert docs["excite"]["status"] == "completed" and docs["excite"]["samples"] == 2000
    truth = truth_joint().physical()
    for name in PHYSICAL:                    # identified within 2 % of the true joint
        value = docs["identify"]["params"][name]["value"]
        assert value == pytest.approx(getattr(truth, name), rel=0.02), name
    law = docs["design"]
    assert law["K"] == K and law["c"] == pytest.approx(0.005, rel=0.05)
    assert docs["separation"]["verified"] and docs["popov"]["certified"]
    from forcekit.studies import load_scenario

    runs = load_scenario(folder / "chain-run.toml").runs
    for spec in runs:                        # what runs is what `design` designed
        np.testing.assert_allclose(spec.controller.feedback.L, law["L"], rtol=1e-12)
    for label in ("push", "measured push"):
        assert docs[label]["status"] == "completed" and docs[label]["fault"] is None
    stiffness = PUSH / abs(deflection(folder / "push.fklog"))
    designed = PUSH / abs(design_deflection(folder))
    assert stiffness == pytest.approx(designed, rel=0.05)
    measured = PUSH / abs(deflection(folder / "measured.fklog"))
    assert measured == pytest.approx(K, rel=0.05)        # deflection = 50 N / K


# --- in process ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def in_process(tmp_path_factory) -> Chain:
    folder = tmp_path_factory.mktemp("chain")
    write_files(folder)
    return run_chain(Chain(folder), ["--clock", "simulated"])


def test_the_chain_in_process(in_process):
    check_chain(in_process)


def test_the_identified_joint_is_not_the_nominal_one(in_process):
    # the errors are far above the 2 % the identification is held to: it found them
    nominal = TwoMassJoint.from_transfer_parameters(irb2000_joint1().transfer_parameters()).physical()
    params = in_process.docs["identify"]["params"]
    for name in PHYSICAL:
        assert abs(params[name]["value"] / getattr(nominal, name) - 1) > 0.04, name


# --- over the robot process ----------------------------------------------------------------

class RobotProcess:
    """``forcekit robot-sim SCENARIO --clock locked --port 0`` in ``folder``; its URL from its first line."""

    def __init__(self, folder: Path, scenario: str, *extra: str, timeout: float = 120.0) -> None:
        env = dict(os.environ)
        src = str(Path(forcekit.__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "forcekit.cli", "robot-sim", scenario, *extra, "--port", "0",
             "--clock", "locked", "--json"],
            cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line: list[str] = []
        reader = threading.Thread(target=lambda: line.append(self.proc.stderr.readline()), daemon=True)
        reader.start()
        reader.join(timeout)
        if not line or "udp://" not in line[0]:
            self.close()
            raise AssertionError(f"robot-sim did not start: {line}")
        self.url = line[0].split("listening on ", 1)[1].strip()

    def wait(self, timeout: float = 60.0) -> dict:
        out, _ = self.proc.communicate(timeout=timeout)
        return json.loads(out)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate()


@pytest.mark.slow
def test_the_chain_over_the_robot_process(in_process, tmp_path):
    write_files(tmp_path)
    chain = Chain(tmp_path)
    robot = RobotProcess(tmp_path, "chain-robot.toml")
    try:
        chain("excite", "excite", "chain-robot.toml", *EXCITE, "--backend", robot.url,
              "--clock", "locked", "--out", "excitation")
        assert robot.wait()["status"] == "ended"
    finally:
        robot.close()
    # the robot process and the in-process joint: the same record, to the last bit
    same = (tmp_path / "excitation" / "data.csv").read_text().splitlines()[1:]
    assert same == (in_process.folder / "excitation" / "data.csv").read_text().splitlines()[1:]
    for key, args in (("identify", ["identify", "excitation/data.csv", "--structure", "two-mass",
                                    "--output", "position", "--out", "chain-ident"]),
                      ("design", ["design", "impedance", *DESIGN]),
                      ("separation", ["certify", "separation", *DESIGN]),
                      ("popov", ["certify", "popov", *DESIGN])):
        chain(key, *args)
    for label, log in (("push", "push.fklog"), ("measured push", "measured.fklog")):
        robot = RobotProcess(tmp_path, "chain-run.toml", "--run", label)   # hosts its [plant]
        try:
            chain(label, "run", "chain-run.toml", "--run", label, "--backend", robot.url,
                  "--clock", "locked", "--log", log)
            assert robot.wait()["status"] == "ended"
        finally:
            robot.close()
    check_chain(chain)
