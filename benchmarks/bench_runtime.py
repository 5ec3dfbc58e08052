"""Timing benchmarks of forcekit's fixed-rate loop (measurements, not tests; nothing asserts).

1. **Schedule keeping in a fresh process**, real time at 200 Hz and 1 kHz: the
   PI impedance loop of Fig 5.4 (the thesis' controller object) against the
   in-process simulated joint (contact with the screen at 7 rad), behind the
   supervisor, logging every cycle.  Each run is a new interpreter, so every
   first-call cost (imports aside) lands where a user's first run meets it.
   Printed: how late the cycles started (median, 99th percentile, maximum),
   periods missed, the peak RSS of the process.  Baseline, in its own fresh
   process: the same cycle body (read, ``step``, saturation, write), warmed up
   the same way, in a plain sleep-to-deadline loop (``time.sleep`` until
   ``t0 + k Ts``; a late cycle runs at once, as such loops do), without
   supervisor or log.  ``missed`` is, for ours, the periods skipped after
   overruns; for the baseline, the cycles that started more than a period late.
2. **Cycle cost**, simulated clock (no waiting): wall time per cycle of
   ``run_loop`` (read, supervisor, ``step``, write, log row) over the simulated
   joint, against the Python simulator's per-sample cost on the same run
   (``simulate(engine="python")``, the same plant propagation without the loop),
   and the budget a period leaves.
3. Memory: tracemalloc peak of one simulated-clock run; process peak RSS.

Run:  PYTHONPATH=src python benchmarks/bench_runtime.py [--seconds 10] [--seconds-1k 3]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # 4x4 matrices: a second BLAS thread only contends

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
from forcekit.control import ImpedanceController
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop
from forcekit.simulation import simulate

from _harness import best_of, cpu_name, python_peak, rss_mib  # noqa: E402

console = Console(width=120, highlight=False, markup=False)
MODEL = irb2000_joint1()
WORLD = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0)
LIMITS = SafetyLimits(torque=0.6, force=50.0, missed_deadlines=10**9)   # measure, never stop

_COMMON = """
import json, os, resource, sys, time
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np
from forcekit.control import ImpedanceController
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop
Ts, seconds = {Ts!r}, {seconds!r}
ctrl = ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=Ts)
joint = SimulatedJoint(irb2000_joint1(), contact=ContactSpring(k=5.0, load_gain=0.006), surface=7.0)
def done(late, missed, cycles):
    late = np.asarray(late)
    print(json.dumps({{"median": float(np.median(late)), "p99": float(np.percentile(late, 99)),
                      "max": float(late.max()), "missed": int(missed), "cycles": int(cycles),
                      "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}}))
"""

_OURS = _COMMON + """
rep = run_loop(ctrl, joint, duration=seconds, reference=10.0, clock="realtime", log={log!r},
               limits=SafetyLimits(torque=0.6, force=50.0, missed_deadlines=10**9))
done(rep.late[:rep.cycles], rep.timing()["missed"], rep.cycles)
"""

_BASELINE = _COMMON + """
import gc
from forcekit.control._measurement import M_Q, M_R, M_SIZE, M_T
n = round(seconds / Ts)
joint.start(Ts, n)
m = np.full(M_SIZE, np.nan)
scratch = ctrl.initial_state(0.0, 10.0)          # warmed up like run_loop: kernels, contact path
w = m.copy(); w[M_T], w[M_Q], w[3], w[M_R] = 0.0, 0.0, 0.0, 10.0
for _ in range(3):
    ctrl.step(scratch, w.copy())
joint.warm_up()
gc.collect(); gc.disable()
state = None
late = np.empty(n)
t0 = time.perf_counter() + Ts
for k in range(n):
    deadline = t0 + k * Ts
    pause = deadline - time.perf_counter()
    if pause > 0:
        time.sleep(pause)
    late[k] = time.perf_counter() - deadline
    joint.read(m)
    m[M_T], m[M_R] = k * Ts, 10.0
    if state is None:
        state = ctrl.initial_state(m[M_Q], 10.0)
    joint.write(min(max(ctrl.step(state, m), -0.6), 0.6))
done(late, np.sum(late > Ts), n)
"""


def controller(Ts):
    return ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=Ts)


def header():
    console.print(f"forcekit {forcekit.__version__} runtime benchmark, "
                  f"{datetime.datetime.now().isoformat(timespec='seconds')}")
    console.print(f"{os.cpu_count()} cores, {cpu_name()}; Python {platform.python_version()}, "
                  f"numpy {np.__version__}; load average {os.getloadavg()[0]:.2f}")


def fresh(snippet: str) -> dict:
    """Run a snippet in a new interpreter (this checkout's src first); its JSON line."""
    src = str(Path(forcekit.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p))
    out = subprocess.run([sys.executable, "-c", snippet], env=env, capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def schedule_table(seconds_by_rate):
    table = Table("rate", "loop", "median late us", "p99 late us", "max late us",
                  "missed", "p99 / baseline's", "peak RSS MiB",
                  title="1. keeping the schedule (real time, each run a fresh process)")
    for rate, seconds in seconds_by_rate:
        Ts = 1.0 / rate
        with tempfile.TemporaryDirectory() as tmp:
            ours = fresh(_OURS.format(Ts=Ts, seconds=seconds, log=str(Path(tmp) / "run.fklog")))
        base = fresh(_BASELINE.format(Ts=Ts, seconds=seconds))
        for name, x in (("run_loop + log", ours), ("sleep-to-deadline", base)):
            ratio = f"{x['p99'] / base['p99']:.2f}x" if base["p99"] > 0 else "-"
            table.add_row(f"{rate} Hz, {seconds:g} s", name, f"{x['median'] * 1e6:.0f}", f"{x['p99'] * 1e6:.0f}",
                          f"{x['max'] * 1e6:.0f}", f"{x['missed']} of {x['cycles'] + (x['missed'] if x is ours else 0)}",
                          ratio, f"{x['rss']:.0f}")
    console.print(table)
    console.print("late = start of a cycle minus its slot t0 + k Ts. run_loop pays its first-call costs "
                  "before the clock, sleeps then spins the last 0.2 ms, holds the cyclic collector off, "
                  "and after an overrun skips the periods that wholly elapsed (missed = periods skipped). The "
                  "baseline sleeps to each deadline and runs a late cycle at once (missed = cycles "
                  "more than a period late).")


def cost_table():
    ctrl = controller(0.005)
    seconds = 20.0
    n = round(seconds / ctrl.Ts)
    t_loop, rep = best_of(lambda: run_loop(ctrl, SimulatedJoint(MODEL, **WORLD), duration=seconds,
                                           reference=10.0, limits=LIMITS, clock="simulated"), 3)
    t_sim, _ = best_of(lambda: simulate(MODEL, ctrl, duration=seconds, reference=10.0,
                                        engine="python", **WORLD), 3)
    t_comp, _ = best_of(lambda: simulate(MODEL, ctrl, duration=seconds, reference=10.0, **WORLD), 20)
    with tempfile.TemporaryDirectory() as tmp:
        t_log, _ = best_of(lambda: run_loop(ctrl, SimulatedJoint(MODEL, **WORLD), duration=seconds,
                                            reference=10.0, limits=LIMITS, clock="simulated",
                                            log=Path(tmp) / f"r{time.perf_counter_ns()}.fklog"), 3)
    table = Table("what", "us per cycle", "time / run_loop's", "share of a 1 ms period",
                  title=f"2. cost of one cycle, simulated clock ({n} cycles of the Fig 5.4 loop)")
    for name, t in (("run_loop over SimulatedJoint", t_loop),
                    ("run_loop over SimulatedJoint + flight log", t_log),
                    ("simulate(engine='python'): same propagation, no loop", t_sim),
                    ("simulate(): compiled engine", t_comp)):
        table.add_row(name, f"{t / n * 1e6:.1f}", f"{t / t_loop:.2f}x", f"{t / n / 1e-3 * 100:.1f} %")
    console.print(table)
    console.print("Most of a simulated cycle is the simulated joint's exact propagation (NumPy on "
                  "4x4 matrices, the compiled exponential at contact switches); a real robot backend "
                  "replaces it with its driver's read and write.")
    peak = python_peak(lambda: run_loop(ctrl, SimulatedJoint(MODEL, **WORLD), duration=seconds,
                                        reference=10.0, limits=LIMITS, clock="simulated"))
    console.print(f"3. memory: tracemalloc peak of one {n}-cycle run {peak:.2f} MiB; "
                  f"process peak RSS so far {rss_mib():.0f} MiB")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="real-time run length at 200 Hz (s)")
    ap.add_argument("--seconds-1k", type=float, default=3.0, help="real-time run length at 1 kHz (s)")
    args = ap.parse_args()
    header()
    schedule_table(((200, args.seconds), (1000, args.seconds_1k)))
    # warm up this process for the cost table: compiled kernels, imports, first allocations
    run_loop(controller(0.005), SimulatedJoint(MODEL, **WORLD), duration=0.5, reference=10.0,
             clock="simulated")
    cost_table()


if __name__ == "__main__":
    main()
