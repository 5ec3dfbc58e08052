"""``forcekit robot-sim`` and ``forcekit run --backend``: a run across two processes equal bit for
bit to the in-process one, and bad input (exit 2, nothing moved)."""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from typer.testing import CliRunner

import forcekit
from forcekit.cli import app


def _env() -> dict:
    src = str(Path(forcekit.__file__).resolve().parents[1])
    return dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p))


def _forcekit(*args, cwd, timeout=120):
    return subprocess.run([sys.executable, "-m", "forcekit.cli", *args], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=timeout)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(*args, cwd, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "forcekit.cli", *args], cwd=cwd, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_a_run_over_the_robot_process_logs_what_the_in_process_run_logs(tmp_path):
    port = _free_port()        # the command of the issue names its port
    procs = []
    try:
        # the robot process and the in-process run B side by side (they share nothing)
        robot = _start("robot-sim", "fig5.4", "--port", str(port), "--clock", "locked", "--json",
                       cwd=tmp_path)
        b = _start("run", "fig5.4", "--clock", "simulated", "--log", "B.fklog", cwd=tmp_path)
        procs += [robot, b]
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in robot.stderr], daemon=True).start()
        assert lines.get(timeout=60).strip() == f"listening on udp://127.0.0.1:{port}"
        a = _forcekit("run", "fig5.4", "--backend", f"udp://127.0.0.1:{port}", "--clock", "locked",
                      "--log", "A.fklog", cwd=tmp_path)
        assert a.returncode == 0, a.stdout + a.stderr
        out = robot.stdout.read()                     # it serves one run, then exits
        assert robot.wait(30) == 0
        b_out, b_err = b.communicate(timeout=120)
        assert b.returncode == 0, b_out + b_err
        exports = [_start("log", log, "--csv", csv, cwd=tmp_path)
                   for log, csv in (("A.fklog", "a.csv"), ("B.fklog", "b.csv"))]
        procs += exports
        for proc in exports:
            _, err = proc.communicate(timeout=120)
            assert proc.returncode == 0, err
    finally:
        for proc in procs:
            proc.kill()
            proc.wait(10)
    report = json.loads(out)
    assert report["status"] == "ended" and report["counts"]["commands"] == 4000
    a_csv, b_csv = (tmp_path / "a.csv").read_bytes(), (tmp_path / "b.csv").read_bytes()
    assert a_csv.count(b"\n") == 4002                # header and 4001 rows: the whole run
    assert a_csv == b_csv


def test_ctrl_c_stops_the_robot_process_cleanly(tmp_path):
    robot = _start("robot-sim", "fig5.4", "--json", cwd=tmp_path)
    try:
        assert robot.stderr.readline().startswith("listening on udp://127.0.0.1:")
        robot.send_signal(signal.SIGINT)
        out, err = robot.communicate(timeout=30)
    finally:
        robot.kill()
        robot.wait(10)
    assert robot.returncode == 0, err            # no run was on: nothing to brake
    report = json.loads(out)
    assert report["interrupted"] and report["status"] == "waiting" and report["runs"] == 0


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def test_a_port_in_use_exits_2():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        r = invoke("robot-sim", "fig5.4", "--port", str(port), "--json")
    assert r.exit_code == 2, r.stdout
    assert r.stdout == "" and r.stderr.startswith("error:")
    assert f"udp://127.0.0.1:{port}: the port is in use" in r.stderr


def test_an_unreachable_peer_exits_2_at_once(tmp_path):
    port = _free_port()        # nobody serves it: the system refuses at once
    r = invoke("run", "fig5.4", "--backend", f"udp://127.0.0.1:{port}", "--clock", "locked",
               "--json")
    assert r.exit_code == 2, r.stdout
    assert r.stdout == "" and "unreachable peer" in r.stderr and str(port) in r.stderr


def test_a_silent_peer_exits_2_after_a_bounded_wait():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:   # bound, never answers
        silent.bind(("127.0.0.1", 0))
        r = invoke("run", "fig5.4", "--backend", f"udp://127.0.0.1:{silent.getsockname()[1]}",
                   "--clock", "realtime", "--json")
        hello = silent.recv(2048)
    assert r.exit_code == 2, r.stdout
    assert "unreachable peer" in r.stderr and "no answer to HELLO within 2 s" in r.stderr
    assert hello[:4] == b"FKRL"


@pytest.mark.parametrize("args, text", [
    (["run", "fig5.4", "--backend", "tcp://127.0.0.1:5000"], "--backend = 'tcp://127.0.0.1:5000'"),
    (["run", "fig5.4", "--backend", "udp://127.0.0.1"], "with a port 1 ... 65535"),
    (["run", "fig5.4", "--backend", "udp://127.0.0.1:99999"], "the port '99999'"),
    (["run", "fig5.4", "--backend", "udp://:5000"], "expected HOST[:PORT]"),
    (["run", "fig5.4", "--clock", "locked"], "--clock locked: expected --backend"),
    (["run", "fig5.4", "--backend", "udp://127.0.0.1:5000", "--clock", "simulated"],
     "--clock simulated steps the in-process joint"),
    (["run", "fig5.4", "--clock", "fast"], "--clock = 'fast'"),
    (["robot-sim", "fig5.4", "--clock", "simulated"], "--clock = 'simulated'"),
    (["robot-sim", "fig5.4", "--watchdog", "0"], "--watchdog = 0"),
    (["robot-sim", "fig5.4", "--peer", "a b:1"], "--peer = 'a b:1'"),
    (["robot-sim", "fig5.4", "--port", "70000"], "--port = 70000"),
    (["robot-sim", "no-such-scenario"], "no-such-scenario"),
])
def test_bad_network_input_exits_2(args, text):
    r = invoke(*args, "--json")
    assert r.exit_code == 2, r.stdout
    assert r.stdout == "" and r.stderr.startswith("error:") and text in r.stderr, r.stderr
