"""The excitation runner and the robot's servo: every signal through the loop, recorded for identify."""

from __future__ import annotations

import json
import math
import socket
import threading

import numpy as np
import pytest
from typer.testing import CliRunner

from forcekit import ParameterError
from forcekit.cli import app
from forcekit.cli._identify import load_identification_data
from forcekit.identification import (Excitation, IODataset, TwoMassPEM, chirp, multisine,
                                     open_loop_response, prbs, ramp, sinusoid, step)
from forcekit.models import ContactSpring, TwoMassJoint, irb2000_joint1, save_model
from forcekit.runtime import (SafetyLimits, ServoJoint, SimulatedJoint, run_excitation, run_loop)
from forcekit.runtime import ExcitationLaw
from forcekit.signals import Steps

TS = 0.005
PHYSICAL = ("J1", "J2", "k", "d", "D1", "D2")


@pytest.fixture(scope="module")
def joint() -> TwoMassJoint:
    """The consistent joint with the transfer function of (4.7)."""
    return TwoMassJoint.from_transfer_parameters(irb2000_joint1().transfer_parameters(), name="4.7")


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def _excite(joint, exc, **kw):
    kw.setdefault("clock", "simulated")
    return run_excitation(SimulatedJoint(joint), exc, **kw)


# --- every signal as torque ------------------------------------------------------------------

SIGNALS = {
    "prbs": lambda: prbs(1.0, TS, amplitude=0.5, dominating_frequency=20.0, seed=3),
    "step": lambda: step(1.0, TS, amplitude=0.2, start=0.1),
    "ramp": lambda: ramp(1.0, TS, slope=0.5, amplitude=0.3),
    "sinusoid": lambda: sinusoid(1.0, TS, amplitude=0.4, frequency=3.0),
    "chirp": lambda: chirp(1.0, TS, amplitude=0.4, f0=1.0, f1=30.0),
    "multisine": lambda: multisine(1.0, TS, amplitude=0.4, f_min=1.0, f_max=40.0),
}


@pytest.mark.parametrize("kind", SIGNALS)
def test_every_signal_as_torque_is_the_open_loop_experiment(joint, kind):
    # Through the loop, behind the supervisor, the record is the open-loop response: the
    # torque held over each period and the position measured at the period's start.
    exc = SIGNALS[kind]()
    run = _excite(joint, exc, limits=SafetyLimits(torque=0.6))
    assert run.completed and run.mode == "torque" and run.data.N == exc.N
    np.testing.assert_array_equal(run.data.u[:, 0], exc.u)
    expected = open_loop_response(joint, exc).y[:, 0]
    np.testing.assert_allclose(run.data.y[:, 0], expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(run.data.y[:, 1], 0.0)            # free: no contact force
    assert run.data.input_names == ("torque",) and run.data.output_names == ("position", "force")
    assert run.data.input_units == ("Nm",) and run.data.output_units == ("rad", "N")
    np.testing.assert_array_equal(run.report.reference[:exc.N], exc.u)   # the log's reference


def test_samples_and_signals_play_as_excitations(joint):
    u = np.linspace(0.0, 0.3, 100)
    run = _excite(joint, u, Ts=TS)
    np.testing.assert_array_equal(run.data.u[:, 0], u)
    run = _excite(joint, Steps(0.0, (0.1,), (0.2,)), Ts=TS, duration=0.5)
    assert run.data.N == 100 and run.data.u[19, 0] == 0.0 and run.data.u[20, 0] == 0.2


# --- references through the robot's servo ----------------------------------------------------

def test_position_references_through_the_servo_identify_the_plant(joint):
    # The servo closes the loop; the recorded input is the torque it applied, which is what
    # drives the plant, so the grey-box fit on (applied torque, position) recovers it.
    exc = multisine(6.0, TS, amplitude=1.0, f_min=0.2, f_max=30.0)
    run = _excite(joint, exc, as_="position", limits=SafetyLimits(torque=2.0))
    assert run.completed and run.mode == "position"
    u = run.data.u[:, 0]
    assert np.max(np.abs(u)) <= 2.0 and not np.allclose(u, exc.u)
    truth = joint.physical()
    # started 10 % off, as the thesis started pem from values read off other experiments
    start = TwoMassJoint.from_physical(*(1.1 * getattr(truth, name) for name in PHYSICAL))
    pem = TwoMassPEM(initial=start).fit(IODataset(u, run.data.y[:, 0], TS))
    for name in PHYSICAL:
        assert pem.params_[name] == pytest.approx(getattr(truth, name), rel=1e-4), name


def test_a_position_step_settles_on_the_reference(joint):
    run = _excite(joint, step(3.0, TS, amplitude=1.0), as_="position")
    assert run.data.y[-1, 0] == pytest.approx(1.0, abs=1e-3)


def test_velocity_references_through_the_servo(joint):
    exc = step(3.0, TS, amplitude=4.0)
    run = _excite(joint, exc, as_="velocity", limits=SafetyLimits(torque=1.0))
    w = np.diff(run.data.y[:, 0]) / TS
    assert w[-100:].mean() == pytest.approx(4.0, rel=1e-3)           # the integral removes the error
    u = run.data.u[:, 0]
    assert np.max(np.abs(u)) <= 1.0 and u[-1] > 0                    # holds the friction
    # the data pair the torque applied with the response, as in torque mode
    expected = open_loop_response(joint, Excitation(u, TS)).y[:, 0]
    np.testing.assert_allclose(run.data.y[:, 0], expected, rtol=1e-9, atol=1e-12)


def test_the_servo_is_the_drive_limits_and_a_stop_writes_no_reference(joint):
    inner = SimulatedJoint(joint)
    servo = ServoJoint(inner, mode="position", kp=10.0, kv=0.1, ki=0.5, torque_limit=0.3,
                       torque_rate=20.0)
    law = ExcitationLaw(TS, reference_unit="rad")
    rep = run_loop(law, servo, duration=1.0, reference=2.0, clock="simulated")
    assert rep.completed
    applied = servo.applied
    assert applied.size == rep.cycles == 200            # the stop wrote no zero reference
    assert np.max(np.abs(applied)) <= 0.3
    assert np.max(np.abs(np.diff(applied))) <= 20.0 * TS + 1e-12
    np.testing.assert_array_equal(servo.references, 2.0)
    # the stop let go: zero torque written to the joint (one period), then its stop()
    assert inner.stopped and inner.states.shape[0] == 201


def test_references_over_the_link_give_the_in_process_record(joint):
    # A robot across UDP (locked clock) takes torques; the servo runs on this side of the
    # link and the record is the in-process one to the last bit.
    from forcekit.runtime import RobotServer, UdpBackend

    exc = step(1.0, TS, amplitude=1.0)
    server = RobotServer(SimulatedJoint(joint), host="127.0.0.1", port=0, clock="locked", runs=1)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        remote = run_excitation(UdpBackend(server.url, clock="locked"), exc, as_="position",
                                clock="locked", limits=SafetyLimits(torque=1.0))
    finally:
        thread.join(5.0)
        server.close()
    local = _excite(joint, exc, as_="position", limits=SafetyLimits(torque=1.0))
    assert remote.completed and server.report()["status"] == "ended"
    np.testing.assert_array_equal(remote.data.u, local.data.u)
    np.testing.assert_array_equal(remote.data.y, local.data.y)


# --- the data file that `forcekit identify` reads -----------------------------------------------

@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".mat"])
def test_the_data_file_round_trips_through_identify_s_reader(joint, tmp_path, suffix):
    path = tmp_path / f"data{suffix}"
    run = _excite(joint, prbs(2.0, TS, amplitude=0.5, dominating_frequency=20.0), out=path)
    assert run.path == path and path.is_file()
    kw = {"input": "torque", "output": "position"}
    back = load_identification_data(path, **kw)
    np.testing.assert_array_equal(back.u, run.data.u)
    np.testing.assert_array_equal(back.y[:, 0], run.data.y[:, 0])
    assert back.Ts == pytest.approx(TS, rel=1e-12)
    if suffix != ".mat":                                 # the labels travel in the metadata
        assert back.input_units == ("Nm",) and back.output_units == ("rad",)
        both = load_identification_data(path)
        assert both.output_names == ("position", "force") and both.output_units == ("rad", "N")


def test_forcekit_identify_reads_the_record(joint, tmp_path):
    path = tmp_path / "data.csv"
    _excite(joint, prbs(10.0, TS, amplitude=0.6, dominating_frequency=20.0), out=path)
    r = invoke("identify", str(path), "--structure", "two-mass", "--output", "position", "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["input"] == "torque" and doc["output"] == "position"
    truth = joint.physical()
    for name in PHYSICAL:
        assert doc["params"][name]["value"] == pytest.approx(getattr(truth, name), rel=1e-4), name


# --- limits: the supervisor clips and stops ------------------------------------------------------

def test_the_torque_limits_clip_and_the_record_holds_the_applied_torque(joint):
    exc = prbs(1.0, TS, amplitude=0.6, dominating_frequency=20.0)
    run = _excite(joint, exc, limits=SafetyLimits(torque=0.4, torque_rate=40.0))
    u = run.data.u[:, 0]
    assert run.completed and np.max(np.abs(u)) == pytest.approx(0.4)
    assert np.max(np.abs(np.diff(u))) <= 40.0 * TS + 1e-12
    np.testing.assert_array_equal(run.report.command[:exc.N], exc.u)      # what was asked
    expected = open_loop_response(joint, Excitation(u, TS)).y[:, 0]
    np.testing.assert_allclose(run.data.y[:, 0], expected, rtol=1e-9, atol=1e-12)


def test_a_position_limit_stops_the_experiment_and_keeps_the_record(joint, tmp_path):
    path = tmp_path / "stopped.csv"
    run = _excite(joint, step(5.0, TS, amplitude=0.6), limits=SafetyLimits(position=(-1.0, 1.0)),
                  out=path)
    assert not run.completed and run.report.fault.kind == "position limit"
    assert run.data.N == run.report.cycles < 1000
    assert np.max(run.data.y[:, 0]) <= 1.0 and path.is_file()


def test_a_force_limit_stops_the_experiment(joint):
    push = Steps(0.0, (0.5,), (50.0,))
    backend = SimulatedJoint(joint, contact=ContactSpring(lever_arm=0.006), external_force=push)
    run = run_excitation(backend, step(2.0, TS, amplitude=0.1), limits=SafetyLimits(force=20.0),
                         clock="simulated")
    assert run.report.fault.kind == "force limit" and run.data.N == 100


def test_references_outside_the_limits_are_refused_before_anything_moves(joint):
    backend = SimulatedJoint(joint)
    with pytest.raises(ParameterError, match=r"position limits \[-0.5, 0.5\]"):
        run_excitation(backend, step(1.0, TS, amplitude=1.0), as_="position",
                       limits=SafetyLimits(position=(-0.5, 0.5)), clock="simulated")
    with pytest.raises(ParameterError, match="velocity limit 2"):
        run_excitation(backend, step(1.0, TS, amplitude=3.0), as_="velocity",
                       limits=SafetyLimits(velocity=2.0), clock="simulated")
    assert backend._run is None                          # never started


# --- bad input ------------------------------------------------------------------------------

def test_bad_input_is_refused_with_the_value_named(joint, tmp_path):
    backend = SimulatedJoint(joint)
    exc = step(0.1, TS, amplitude=0.1)
    with pytest.raises(ParameterError, match="as_ = 'force'"):
        run_excitation(backend, exc, as_="force")
    with pytest.raises(ParameterError, match="backend = "):
        run_excitation(object(), exc)
    with pytest.raises(ParameterError, match="expected Ts"):
        run_excitation(backend, [0.1, 0.2, 0.3])
    with pytest.raises(ParameterError, match="1-D array"):
        run_excitation(backend, np.zeros((3, 2)), Ts=TS)
    with pytest.raises(ParameterError, match="duration"):
        run_excitation(backend, Steps(0.0, (0.1,), (0.2,)), Ts=TS)
    with pytest.raises(ParameterError, match="joint = 1"):
        run_excitation(backend, exc, joint=1)
    with pytest.raises(ParameterError, match="servo gains with as_ = 'torque'"):
        run_excitation(backend, exc, servo={"kp": 1.0})
    with pytest.raises(ParameterError, match="unknown gain"):
        run_excitation(backend, exc, as_="position", servo={"kd": 1.0})
    with pytest.raises(ParameterError, match="velocity mode"):
        run_excitation(ServoJoint(backend, mode="velocity"), exc, as_="position")
    with pytest.raises(ParameterError, match="file type '.xlsx'"):
        run_excitation(backend, exc, out=tmp_path / "data.xlsx")
    taken = tmp_path / "taken.csv"
    taken.write_text("not ours")
    with pytest.raises(Exception, match="exists"):
        run_excitation(backend, exc, out=taken)
    assert taken.read_text() == "not ours" and backend._run is None
    with pytest.raises(ParameterError, match="ServoJoint.kp"):
        ServoJoint(backend, kp=-1.0)
    with pytest.raises(ParameterError, match="mode = 'torque'"):
        ServoJoint(backend, mode="torque")


# --- the command ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def model_file(joint, tmp_path_factory):
    path = tmp_path_factory.mktemp("excite") / "joint.toml"
    save_model(joint, path)
    return path


def test_forcekit_excite_writes_the_data_and_reports(model_file, tmp_path):
    out = tmp_path / "exp"
    r = invoke("excite", str(model_file), "--signal", "chirp", "--amplitude", "0.3", "--f0", "1",
               "--f1", "20", "--duration", "2", "--clock", "simulated", "--torque-limit", "0.6",
               "--out", str(out), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "completed" and doc["samples"] == 400 and doc["signal"] == "chirp"
    assert doc["data"] == str(out / "data.csv") and doc["torque_range"][1] == pytest.approx(0.3, rel=1e-3)
    data = load_identification_data(out / "data.csv", output="position")
    assert data.N == 400
    r = invoke("excite", str(model_file), "--signal", "prbs", "--amplitude", "0.3", "--duration", "1",
               "--clock", "simulated", "--out", str(out), "--format", "parquet")
    assert r.exit_code == 0, r.stderr
    assert load_identification_data(out / "data.parquet", output="force").N == 200


def test_forcekit_excite_position_reference_and_protective_stop(model_file, tmp_path):
    r = invoke("excite", str(model_file), "--signal", "sinusoid", "--amplitude", "0.5",
               "--frequency", "1", "--duration", "1", "--as", "position", "--kp", "8",
               "--clock", "simulated", "--torque-limit", "1", "--out", str(tmp_path / "p"),
               "--json")
    assert r.exit_code == 0, r.stderr
    assert json.loads(r.stdout)["mode"] == "position"
    r = invoke("excite", str(model_file), "--signal", "step", "--amplitude", "0.6", "--duration", "5",
               "--position-limits=-1:1", "--clock", "simulated", "--out", str(tmp_path / "s"),
               "--json")
    assert r.exit_code == 1, r.stderr
    doc = json.loads(r.stdout)
    assert doc["fault"]["kind"] == "position limit" and doc["samples"] < 1000
    assert load_identification_data(tmp_path / "s" / "data.csv", output="position").N == doc["samples"]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args, message", [
    (["--signal", "square", "--amplitude", "1"], "--signal = 'square'"),
    (["--signal", "prbs", "--amplitude", "1", "--slope", "2"], "--slope: not an option of --signal prbs"),
    (["--signal", "sinusoid", "--amplitude", "1"], "needs --frequency"),
    (["--signal", "prbs", "--amplitude", "-1"], "--amplitude = -1"),
    (["--signal", "prbs", "--amplitude", "0.1", "--as", "force"], "--as = 'force'"),
    (["--signal", "prbs", "--amplitude", "0.1", "--kp", "3"], "servo gains with --as torque"),
    (["--signal", "prbs", "--amplitude", "0.1", "--format", "xlsx"], "--format = 'xlsx'"),
    (["--signal", "prbs", "--amplitude", "0.1", "--backend", "tcp://x", "--clock", "realtime"],
     "expected udp://HOST:PORT"),
    (["--signal", "prbs", "--amplitude", "0.1", "--clock", "locked"], "--clock locked"),
    (["--signal", "prbs", "--amplitude", "1", "--torque-limit", "0.5", "--as", "position",
      "--position-limits=-0.5:0.5"], "outside the position limits"),
])
def test_forcekit_excite_bad_input_exits_2_and_writes_nothing(model_file, tmp_path, args, message):
    out = tmp_path / "exp"
    r = invoke("excite", str(model_file), "--duration", "0.5", "--clock", "simulated",
               "--out", str(out), *args)
    assert r.exit_code == 2, r.stdout
    assert message in r.stderr and not out.exists()


def test_forcekit_excite_an_unreachable_robot_exits_2(model_file, tmp_path):
    out = tmp_path / "exp"
    r = invoke("excite", str(model_file), "--signal", "prbs", "--amplitude", "0.1", "--duration",
               "0.5", "--clock", "locked", "--backend", f"udp://127.0.0.1:{_free_udp_port()}",
               "--out", str(out))
    assert r.exit_code == 2 and "unreachable peer" in r.stderr and not out.exists()


def test_existing_data_is_replaced_only_when_asked_and_only_forcekit_s(model_file, tmp_path):
    args = ("excite", str(model_file), "--signal", "step", "--amplitude", "0.1", "--duration",
            "0.1", "--clock", "simulated")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "data.csv").write_text("mine")
    for extra in ((), ("--overwrite",)):
        r = invoke(*args, "--out", str(mine), *extra)
        assert r.exit_code == 2 and "data.csv exists" in r.stderr
    assert (mine / "data.csv").read_text() == "mine"
    ours = tmp_path / "ours"
    assert invoke(*args, "--out", str(ours)).exit_code == 0
    assert invoke(*args, "--out", str(ours)).exit_code == 2
    assert invoke(*args, "--out", str(ours), "--overwrite").exit_code == 0
    assert load_identification_data(ours / "data.csv", output="position").N == 20
    assert math.isfinite(load_identification_data(ours / "data.csv", output="force").y[0, 0])
