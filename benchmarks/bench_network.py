"""Timing benchmarks of the robot link: the loop over loopback UDP (measurements, not tests).

1. **Schedule keeping over the link**, real time at 200 Hz and 1 kHz: ``forcekit
   robot-sim``'s core (:class:`~forcekit.runtime.RobotServer` hosting the Fig 5.4
   joint, realtime clock) in one fresh process, the controller in another:
   ``run_loop`` over :class:`~forcekit.runtime.UdpBackend` behind the supervisor,
   logging every cycle.  Printed: how late the cycles started (median, 99th
   percentile, maximum), periods missed, cycles without a fresh state.  Baseline,
   against the same robot process: what a capable user writes against the
   documented wire format, a plain sleep-to-deadline loop with a raw socket and
   ``struct`` (the same controller ``step``, saturation, no supervisor, no log).
2. **Round trip of one packet**: a COMMAND out and the STATE that answers it,
   locked clock, against a robot process whose backend does nothing (so only the
   link is timed): ``UdpBackend.write`` + ``read`` against a raw ``struct`` +
   socket exchange with the same server; and against a bare UDP echo (the floor).
3. **Controller step latency**: each ``step`` of the observer impedance law and
   of the PI impedance law of Fig 5.4 timed alone (median, 99th percentile),
   against the same law written directly as its state-space update in NumPy
   (``to_statespace()``: ``x+ = A x + B y``, ``u = C x + D y``).
4. **Log throughput**: rows per second the flight recorder takes (its writer
   thread, Arrow IPC stream, the file handed to the OS per batch) against
   writing the same rows as raw float64 records with ``file.write``.

Run:  PYTHONPATH=src python benchmarks/bench_network.py [--seconds 10] [--seconds-1k 3]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit.control import ImpedanceController, ObserverImpedanceController
from forcekit.models import irb2000_joint1
from forcekit.runtime import LOG_COLUMNS, FlightRecorder

from _harness import cpu_name, rss_mib  # noqa: E402

console = Console(width=130, highlight=False, markup=False)

_ROBOT = """
import json, os, sys
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import RobotBackend, RobotServer, SimulatedJoint
class Idle(RobotBackend):       # a robot that does nothing: only the link is timed
    def start(self, Ts, n): pass
    def read(self, m):
        m[1] = m[2] = 0.0
        return True
    def write(self, torque): pass
    def stop(self): pass
joint = (Idle() if {idle!r} else
         SimulatedJoint(irb2000_joint1(), contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0))
server = RobotServer(joint, clock={clock!r}, runs={runs!r})
print(json.dumps({{"port": server.address[1]}}), flush=True)
server.serve_forever()
print(json.dumps(server.report()), flush=True)
"""

_COMMON = """
import json, os, resource, socket, struct, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
from forcekit.control import ImpedanceController
Ts, seconds, port = {Ts!r}, {seconds!r}, {port!r}
ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=Ts)
def done(late, missed, cycles, stale):
    late = np.asarray(late)
    print(json.dumps({{"median": float(np.median(late)), "p99": float(np.percentile(late, 99)),
                      "max": float(late.max()), "missed": int(missed), "cycles": int(cycles),
                      "stale": int(stale),
                      "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""

_OURS = _COMMON + """
from forcekit.runtime import SafetyLimits, UdpBackend, run_loop
backend = UdpBackend(f"udp://127.0.0.1:{{port}}", clock="realtime", connect_timeout=30.0)
rep = run_loop(ctrl, backend, duration=seconds, reference=10.0, clock="realtime", log={log!r},
               limits=SafetyLimits(torque=0.6, force=50.0, missed_deadlines=10**9,
                                   stale_cycles=10**9))
assert rep.completed, rep.fault
done(rep.late[:rep.cycles], rep.timing()["missed"], rep.cycles, rep.counts.get("stale", 0))
"""

# the documented wire format, written by hand with struct (what a user would do)
_STRUCT = """
HEAD = "<IHBBHHIIHHd"
MAGIC = 0x4C524B46
def hello(Ts, n, locked):
    return struct.pack(HEAD + "dQ", MAGIC, 1, 1, 0, 1, 2 if locked else 0, 0, 0, 0, 0, 0.0, Ts, n)
def command(seq, ack, t, u):
    return struct.pack(HEAD + "d", MAGIC, 1, 3, 0, 1, 0, seq, ack, 0, 0, t, u)
def bye(seq):
    return struct.pack(HEAD, MAGIC, 1, 4, 0, 1, 0, seq, 0, 0, 0, 0.0)
def state(data):          # (sequence, position, force)
    f = struct.unpack(HEAD + "dd", data)
    return f[6], f[11], f[12]
"""

_BASELINE = _COMMON + _STRUCT + """
import gc
from forcekit.control._measurement import M_F, M_Q, M_R, M_SIZE, M_T
n = round(seconds / Ts)
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.connect(("127.0.0.1", port))
sock.settimeout(30.0)
sock.send(hello(Ts, n, False))
seq, q, f = state(sock.recv(2048))
sock.setblocking(False)
m = np.full(M_SIZE, np.nan)
scratch = ctrl.initial_state(0.0, 10.0)
w = m.copy(); w[M_T], w[M_Q], w[M_F], w[M_R] = 0.0, 0.0, 0.0, 10.0
for _ in range(3):
    ctrl.step(scratch, w.copy())
gc.collect(); gc.disable()
state0 = None
late = np.empty(n)
stale = 0
t0 = time.perf_counter() + Ts
for k in range(n):
    deadline = t0 + k * Ts
    pause = deadline - time.perf_counter()
    if pause > 0:
        time.sleep(pause)
    late[k] = time.perf_counter() - deadline
    fresh = False
    while True:                       # the newest state
        try:
            data = sock.recv(2048)
        except BlockingIOError:
            break
        s = state(data)
        if s[0] > seq:
            seq, q, f = s
            fresh = True
    stale += not fresh
    m[M_T], m[M_Q], m[M_F], m[M_R] = k * Ts, q, f, 10.0
    if state0 is None:
        state0 = ctrl.initial_state(q, 10.0)
    u = min(max(ctrl.step(state0, m), -0.6), 0.6)
    sock.send(command(k + 1, seq, k * Ts, u))
sock.send(bye(n + 1))
done(late, np.sum(late > Ts), n, stale)
"""

_ROUND_TRIP = """
import json, os, socket, struct, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
from forcekit.runtime import UdpBackend
from forcekit.control import SignalLayout
port, n, what = {port!r}, {n!r}, {what!r}
""" + _STRUCT + """
rtt = np.empty(n)
if what == "ours":
    backend = UdpBackend(f"udp://127.0.0.1:{{port}}", clock="locked", connect_timeout=30.0)
    backend.start(0.001, n + 10)
    m = np.full(SignalLayout(1).size, np.nan)
    backend.read(m)
    for k in range(n):
        t = time.perf_counter()
        backend.write(0.0)
        backend.read(m)
        rtt[k] = time.perf_counter() - t
    backend.stop()
else:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect(("127.0.0.1", port))
    sock.settimeout(30.0)
    if what == "struct":
        sock.send(hello(0.001, n + 10, True))
        seq = state(sock.recv(2048))[0]
        for k in range(n):
            t = time.perf_counter()
            sock.send(command(k + 1, seq, k * 0.001, 0.0))
            seq = state(sock.recv(2048))[0]
            rtt[k] = time.perf_counter() - t
        sock.send(bye(n + 1))
    else:                              # a bare echo: the floor of the machine's loopback
        data = bytes(48)
        for k in range(n):
            t = time.perf_counter()
            sock.send(data)
            sock.recv(2048)
            rtt[k] = time.perf_counter() - t
print(json.dumps({{"median": float(np.median(rtt)), "p99": float(np.percentile(rtt, 99)),
                  "max": float(rtt.max())}}))
"""

_ECHO = """
import json, socket
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
print(json.dumps({"port": sock.getsockname()[1]}), flush=True)
sock.settimeout(60.0)   # the client may take a while to import on a busy machine
try:
    while True:
        data, peer = sock.recvfrom(2048)
        sock.sendto(data, peer)
except socket.timeout:
    pass
"""


def _env() -> dict:
    src = str(Path(forcekit.__file__).resolve().parents[1])
    return dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p))


def _robot(snippet: str) -> tuple[subprocess.Popen, int]:
    """A server process; its port (its first line)."""
    proc = subprocess.Popen([sys.executable, "-c", snippet], env=_env(), stdout=subprocess.PIPE,
                            text=True)
    return proc, json.loads(proc.stdout.readline())["port"]


def _client(snippet: str) -> dict:
    out = subprocess.run([sys.executable, "-c", snippet], env=_env(), capture_output=True, text=True,
                         check=True, timeout=600).stdout
    return json.loads(out.strip().splitlines()[-1])


def _against(robot_snippet: str, client_snippet: str, **fields) -> dict:
    proc, port = _robot(robot_snippet)
    try:
        return _client(client_snippet.format(port=port, **fields))
    finally:
        proc.kill()
        proc.wait()


def header() -> None:
    console.print(f"forcekit {forcekit.__version__} network-link benchmark, "
                  f"{datetime.datetime.now().isoformat(timespec='seconds')}")
    console.print(f"{os.cpu_count()} cores, {cpu_name()}; Python {platform.python_version()}, "
                  f"numpy {np.__version__}; load average {os.getloadavg()[0]:.2f} "
                  "(the targets are for an idle machine)")


def schedule_table(seconds_by_rate) -> None:
    table = Table("rate", "controller", "median late us", "p99 late us", "max late us", "missed",
                  "no fresh state", "p99 / baseline's", "peak RSS MiB",
                  title="1. keeping the schedule over loopback UDP (robot and controller: two fresh processes)")
    robot = _ROBOT.format(idle=False, clock="realtime", runs=1)
    for rate, seconds in seconds_by_rate:
        Ts = 1.0 / rate
        with tempfile.TemporaryDirectory() as tmp:
            ours = _against(robot, _OURS, Ts=Ts, seconds=seconds, log=str(Path(tmp) / "run.fklog"))
        base = _against(robot, _BASELINE, Ts=Ts, seconds=seconds)
        for name, x in (("run_loop + UdpBackend + log", ours), ("sleep-to-deadline, struct", base)):
            cycles = x["cycles"] + (x["missed"] if x is ours else 0)
            ratio = f"{x['p99'] / base['p99']:.3g}x" if base["p99"] > 0 else "-"
            table.add_row(f"{rate} Hz, {seconds:g} s", name, f"{x['median'] * 1e6:.1f}",
                          f"{x['p99'] * 1e6:.1f}", f"{x['max'] * 1e6:.0f}",
                          f"{x['missed']} of {cycles} ({100 * x['missed'] / cycles:.2f} %)",
                          f"{x['stale']}", ratio, f"{x['rss']:.0f}")
    console.print(table)
    console.print("Targets at 1 kHz on an idle machine: p99 < 500 us, misses < 0.1 %. run_loop sleeps until "
                  "a measured margin (the median wake-up delay) before each deadline, then spins the rest, "
                  "so its cycles start within microseconds of their slots unless the process was preempted. 'no fresh state': "
                  "cycles whose read found no new STATE (robot and controller keep their own clocks, so "
                  "a phase drift shows here). missed: ours, the periods skipped after overruns; the "
                  "baseline's, the cycles that started more than a period late.")


def round_trip_table(n: int) -> None:
    table = Table("exchange", "median us", "p99 us", "max us", "median / struct's",
                  title=f"2. round trip of one packet, locked clock ({n} exchanges, robot process with an idle backend)")
    robot = _ROBOT.format(idle=True, clock="locked", runs=1)
    ours = _against(robot, _ROUND_TRIP, n=n, what="ours")
    base = _against(robot, _ROUND_TRIP, n=n, what="struct")
    echo = _against(_ECHO, _ROUND_TRIP, n=n, what="echo")
    for name, x in (("UdpBackend.write + read -> RobotServer", ours),
                    ("struct + socket -> RobotServer", base),
                    ("bare 48-byte UDP echo (the floor)", echo)):
        table.add_row(name, f"{x['median'] * 1e6:.1f}", f"{x['p99'] * 1e6:.1f}", f"{x['max'] * 1e6:.0f}",
                      f"{x['median'] / base['median']:.2f}x")
    console.print(table)


def _step_times(step, n: int) -> np.ndarray:
    out = np.empty(n)
    clock = time.perf_counter_ns
    for k in range(n):
        t = clock()
        step()
        out[k] = clock() - t
    return out * 1e-9


def step_table(n: int) -> None:
    from forcekit.control import SignalLayout

    plant = irb2000_joint1()
    from forcekit.control import butterworth_observer, lqr_design

    observer_law = ObserverImpedanceController(lqr_design(plant, K=40.0, D=1.0, R=1000.0),
                                               butterworth_observer(plant, 110.0), torque_limit=0.6)
    laws = {"observer impedance (6.8), K=40": observer_law,
            "PI impedance (Fig 5.4)": ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0,
                                                          torque_limit=0.6, Ts=0.005)}
    table = Table("law", "step", "median us", "p99 us", "median / NumPy's",
                  title=f"3. controller step latency ({n} steps each, timed one by one)")
    for name, law in laws.items():
        m = np.full(SignalLayout(1).size, np.nan)
        m[0], m[1], m[2], m[3] = 0.0, 1.0, 0.0, 10.0
        state = law.initial_state(1.0, 10.0)
        for _ in range(100):
            law.step(state, m)
        ours = _step_times(lambda: law.step(state, m), n)
        ss = law.to_statespace()
        A, B, C, D = (np.ascontiguousarray(getattr(ss, x), dtype=float) for x in "ABCD")
        x = np.zeros(A.shape[0])
        y = np.ones(B.shape[1])

        def numpy_step():
            nonlocal x
            u = C @ x + D @ y
            x = A @ x + B @ y
            return u

        for _ in range(100):
            numpy_step()
        base = _step_times(numpy_step, n)
        for what, t in (("controller.step(state, m)", ours), ("NumPy x+ = Ax + By, u = Cx + Dy", base)):
            table.add_row(name, what, f"{np.median(t) * 1e6:.2f}", f"{np.percentile(t, 99) * 1e6:.2f}",
                          f"{np.median(t) / np.median(base):.2f}x")
    console.print(table)
    console.print("Target: median < 20 us for the observer impedance law. The NumPy line is the law's "
                  "linear part alone (no saturation, no measurement handling).")


def log_table(rows: int) -> None:
    # a row as the loop builds it: a tuple of Python numbers
    values = (1, 0.005, 1.25, 0.5, 10.0, 0.3, 0.3, 1e-5, 0, 0, 0)
    table = Table("writer", "rows/s", "us per row", "rate / raw file's",
                  title=f"4. log throughput ({rows} rows of {len(LOG_COLUMNS)} columns)")
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        with FlightRecorder(Path(tmp) / "a.fklog", LOG_COLUMNS) as rec:
            for _ in range(rows):
                rec.append(values)
        ours = time.perf_counter() - t
        t = time.perf_counter()
        buf = np.empty((4096, len(values)))
        with open(Path(tmp) / "b.bin", "wb") as f:
            i = 0
            for _ in range(rows):
                buf[i] = values
                i += 1
                if i == buf.shape[0]:
                    f.write(buf.tobytes())
                    f.flush()
                    i = 0
            f.write(buf[:i].tobytes())
        base = time.perf_counter() - t
    for name, x in (("FlightRecorder.append (Arrow IPC stream, writer thread)", ours),
                    ("raw float64 rows, file.write per 4096", base)):
        table.add_row(name, f"{rows / x:,.0f}", f"{x / rows * 1e6:.2f}", f"{base / x:.2f}x")
    console.print(table)
    console.print(f"At 1 kHz a loop needs 1,000 rows/s. Process peak RSS so far {rss_mib():.0f} MiB.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="real-time run at 200 Hz (s)")
    ap.add_argument("--seconds-1k", type=float, default=5.0, help="real-time run at 1 kHz (s)")
    ap.add_argument("--exchanges", type=int, default=5000, help="round trips timed")
    args = ap.parse_args()
    header()
    schedule_table(((200, args.seconds), (1000, args.seconds_1k)))
    round_trip_table(args.exchanges)
    step_table(20000)
    log_table(200_000)


if __name__ == "__main__":
    main()
