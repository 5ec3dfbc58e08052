"""Timing benchmarks of forcekit's fixed-rate loop (measurements, not tests; nothing asserts).

1. **Schedule keeping**, real time at 200 Hz and 1 kHz: the PI impedance loop
   of Fig 5.4 (the thesis' controller object) against the in-process simulated
   joint, behind the supervisor, logging every cycle, for a few seconds each.
   Printed: how late each cycle started (median, 99th percentile, maximum),
   cycles more than a period late, and the drift of the last cycle's start
   from its slot.  Baseline, side by side: the same cycle body in a naive loop
   that sleeps ``Ts`` after each cycle (``time.sleep(Ts)``): its period error
   accumulates.
2. **Cycle cost**, simulated clock (no waiting): wall time per cycle of
   ``run_loop`` (read, supervisor, ``step``, write, log row) over the simulated
   joint, against the Python simulator's per-sample cost on the same run
   (``simulate(engine="python")``, the same plant propagation without the loop),
   and the budget a period leaves.
3. Memory: tracemalloc peak of one simulated-clock run; process peak RSS.

Run:  PYTHONPATH=src python benchmarks/bench_runtime.py [--seconds 3]
"""

from __future__ import annotations

import argparse
import datetime
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # 4x4 matrices: a second BLAS thread only contends

import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit.design import ImpedanceController
from forcekit.design._measurement import M_Q, M_R, M_SIZE, M_T
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop
from forcekit.simulation import simulate

from _harness import best_of, cpu_name, python_peak, rss_mib  # noqa: E402

console = Console(width=120, highlight=False, markup=False)
MODEL = irb2000_joint1()
WORLD = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0)
LIMITS = SafetyLimits(torque=0.6, force=50.0, missed_deadlines=10**9)   # measure, never stop


def controller(Ts):
    return ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=Ts)


def header():
    console.print(f"forcekit {forcekit.__version__} runtime benchmark, "
                  f"{datetime.datetime.now().isoformat(timespec='seconds')}")
    console.print(f"{os.cpu_count()} cores, {cpu_name()}; Python {platform.python_version()}, "
                  f"numpy {np.__version__}; load average {os.getloadavg()[0]:.2f}")


def naive_loop(ctrl, seconds):
    """The same cycle body, paced by ``time.sleep(Ts)`` after each cycle."""
    joint = SimulatedJoint(MODEL, **WORLD)
    n = round(seconds / ctrl.Ts)
    joint.start(ctrl.Ts, n)
    m = np.full(M_SIZE, np.nan)
    state = None
    starts = np.empty(n)
    t0 = time.perf_counter()
    for k in range(n):
        starts[k] = time.perf_counter() - t0
        joint.read(m)
        m[M_T], m[M_R] = k * ctrl.Ts, 10.0
        if state is None:
            state = ctrl.initial_state(m[M_Q], 10.0)
        u = min(max(ctrl.step(state, m), -0.6), 0.6)
        joint.write(u)
        time.sleep(ctrl.Ts)
    return starts - np.arange(n) * ctrl.Ts          # how late each start is against its slot


def schedule_table(seconds):
    table = Table("rate", "loop", "median late us", "p99 late us", "max late us",
                  "> 1 period late", "last start drift ms", title="1. keeping the schedule (real time)")
    for rate in (200, 1000):
        ctrl = controller(1.0 / rate)
        with tempfile.TemporaryDirectory() as tmp:
            rep = run_loop(ctrl, SimulatedJoint(MODEL, **WORLD), duration=seconds, reference=10.0,
                           limits=LIMITS, log=Path(tmp) / "run.fklog", clock="realtime")
        late = rep.late[: rep.cycles]
        base = naive_loop(ctrl, seconds)
        for name, x in (("forcekit run_loop (+ log)", late), ("naive sleep(Ts) loop", base)):
            table.add_row(f"{rate} Hz", name, f"{np.median(x) * 1e6:.0f}",
                          f"{np.percentile(x, 99) * 1e6:.0f}", f"{x.max() * 1e6:.0f}",
                          f"{int(np.sum(x > ctrl.Ts))} of {x.size}", f"{x[-1] * 1e3:.2f}")
    console.print(table)
    console.print("late = start of a cycle minus its slot t0 + k Ts. The naive loop's lateness grows "
                  "with every cycle (sleep(Ts) plus the cycle's own time), so its drift is the sum of "
                  "all cycles' costs and oversleeps.")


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
                  "4x4 matrices, SciPy's expm at contact switches); a real robot backend replaces it "
                  "with its driver's read and write.")
    peak = python_peak(lambda: run_loop(ctrl, SimulatedJoint(MODEL, **WORLD), duration=seconds,
                                        reference=10.0, limits=LIMITS, clock="simulated"))
    console.print(f"3. memory: tracemalloc peak of one {n}-cycle run {peak:.2f} MiB; "
                  f"process peak RSS so far {rss_mib():.0f} MiB")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="real-time run length per rate (s)")
    args = ap.parse_args()
    header()
    # warm up: compiled kernels, imports, first allocations
    run_loop(controller(0.005), SimulatedJoint(MODEL, **WORLD), duration=0.5, reference=10.0,
             clock="simulated")
    schedule_table(args.seconds)
    cost_table()


if __name__ == "__main__":
    main()
