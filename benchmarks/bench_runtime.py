"""Timing benchmarks of forcekit's fixed-rate loop (measurements, not tests; nothing asserts).

1. **Schedule keeping**, real time (default 1 kHz), in this one process: ``run_loop``
   (the PI impedance loop of Fig 5.4 against the in-process simulated joint,
   contact with the screen at 7 rad, behind the supervisor, logging every
   cycle) and the baseline run in alternating blocks (default 10 blocks of 1000
   cycles each, 10,000 cycles per variant; which goes first alternates), after
   one untimed block of each.  Baseline: the same cycle body (read, ``step``,
   saturation, write), warmed up the same way, in a plain sleep-to-deadline
   loop (``time.sleep`` until ``t0 + k Ts``; a late cycle runs at once, as such
   loops do), without supervisor or log.  Printed per variant: the cycles that
   started later than their deadline plus the threshold (default 0.5 ms), the
   median, 99th percentile and maximum lateness, and the process CPU time per
   wall second (``time.process_time``), with the load average.
2. **Cycle cost**, simulated clock (no waiting): wall time per cycle of
   ``run_loop`` (read, supervisor, ``step``, write, log row) over the simulated
   joint, against the Python simulator's per-sample cost on the same run
   (``simulate(engine="python")``, the same plant propagation without the loop),
   and the budget a period leaves.
3. Memory: tracemalloc peak of one simulated-clock run; process peak RSS.

Run:  PYTHONPATH=src python benchmarks/bench_runtime.py [--rate 1000] [--cycles 10000] [--block 2000]
      [--threshold-us 500] [--schedule-only] [--json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # 4x4 matrices: a second BLAS thread only contends

import copy
import gc
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit.control import ImpedanceController
from forcekit.control._measurement import M_F, M_Q, M_R, M_SIZE, M_T
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop
from forcekit.simulation import simulate

from _harness import best_of, cpu_name, python_peak, rss_mib  # noqa: E402

console = Console(width=120, highlight=False, markup=False)
MODEL = irb2000_joint1()
WORLD = dict(contact=ContactSpring(k=5.0, lever_arm=0.006), surface=7.0)
LIMITS = SafetyLimits(torque=0.6, force=50.0, missed_deadlines=10**9)   # measure, never stop
REFERENCE, TORQUE = 10.0, 0.6
_SETTLE = 100        # cycles of each block before CPU and wall time are taken


def baseline_block(ctrl, joint, n: int, Ts: float) -> tuple[np.ndarray, float, float]:
    """A plain sleep-to-deadline loop over the same cycle body: (lateness per cycle, CPU s, wall s).

    Warmed up as ``run_loop`` warms up (controller steps on a throw-away state,
    ``joint.warm_up()``, the collector run once and held off); then each cycle
    sleeps until ``t0 + k Ts`` (a late cycle runs at once), reads, steps,
    saturates and writes.  No supervisor, no log.  CPU and wall time are taken
    over cycles ``_SETTLE`` .. n, as for ``run_loop``.
    """
    joint.start(Ts, n)
    m = np.full(M_SIZE, np.nan)
    w = m.copy()
    w[M_T], w[M_Q], w[M_F], w[M_R] = 0.0, 0.0, 0.0, REFERENCE
    scratch = copy.deepcopy(ctrl.initial_state(0.0, REFERENCE))
    for _ in range(3):
        ctrl.step(scratch, w.copy())
    joint.warm_up()
    gc_was_on = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        state = None
        late = np.empty(n)
        lo = -TORQUE
        t0 = time.perf_counter() + Ts
        cpu0 = wall0 = 0.0
        for k in range(n):
            if k == _SETTLE:
                cpu0, wall0 = time.process_time(), time.perf_counter()
            deadline = t0 + k * Ts
            pause = deadline - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            late[k] = time.perf_counter() - deadline
            joint.read(m)
            m[M_T], m[M_R] = k * Ts, REFERENCE
            if state is None:
                state = ctrl.initial_state(m[M_Q], REFERENCE)
            joint.write(min(max(ctrl.step(state, m), lo), TORQUE))
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    finally:
        if gc_was_on:
            gc.enable()
    return late, cpu, wall


def ours_block(ctrl, joint, n: int, Ts: float, log: Path) -> tuple[np.ndarray, float, float]:
    """``run_loop`` with its supervisor and flight log: (lateness per cycle, CPU s, wall s).

    CPU (the whole process: the log's writer thread included) and wall time
    are taken between the progress calls at about cycle ``_SETTLE`` and the
    last one, so that neither variant's warm-up nor the log's closing sync
    counts.
    """
    marks = []

    def progress(done):
        marks.append((time.process_time(), time.perf_counter()))

    rep = run_loop(ctrl, joint, duration=n * Ts, reference=REFERENCE, clock="realtime", log=log,
                   limits=LIMITS, progress=progress)
    # marks: the warm-up's, then one per 0.1 s of loop time (100 cycles at 1 kHz): marks[1] is
    # after cycle _SETTLE, the last after the last cycle (n a multiple of 100), before the close
    (cpu0, wall0), (cpu1, wall1) = marks[1], marks[-1]
    # every row, the final measurement's too: periods skipped just before it count as slots
    return per_slot(rep.late, rep.missed, Ts)[:n], cpu1 - cpu0, wall1 - wall0


def per_slot(late: np.ndarray, missed: np.ndarray, Ts: float) -> np.ndarray:
    """The lateness of every period slot: a slot that ``run_loop`` skipped after an overrun is
    served by the next cycle that ran, so its lateness is that cycle's start minus its own
    deadline (``late + i Ts`` for the i-th slot skipped before it): the same count of slots as
    the baseline's, which runs every late cycle, and the same measure."""
    if not missed.any():
        return late
    parts = []
    for x, m in zip(late.tolist(), missed.tolist()):
        parts.extend(x + i * Ts for i in range(m, 0, -1))
        parts.append(x)
    return np.array(parts)


def controller(Ts):
    return ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=Ts)


def header():
    console.print(f"forcekit {forcekit.__version__} runtime benchmark, "
                  f"{datetime.datetime.now().isoformat(timespec='seconds')}")
    console.print(f"{os.cpu_count()} cores, {cpu_name()}; Python {platform.python_version()}, "
                  f"numpy {np.__version__}; load average {os.getloadavg()[0]:.2f}")


def _stats(late: np.ndarray, cpu: float, wall: float, threshold: float) -> dict:
    return {"late": int(np.sum(late > threshold)), "cycles": int(late.size),
            "p50": float(np.median(late)), "p99": float(np.percentile(late, 99)),
            "max": float(late.max()), "cpu": cpu / wall}


def schedule_table(rate: float, cycles: int, block: int, threshold: float) -> dict:
    """Ours and the baseline interleaved in this process: alternating blocks of ``block``
    cycles (ours first in even rounds, the baseline first in odd ones), ``cycles`` each."""
    Ts = 1.0 / rate
    if cycles % block or block % 100:
        raise SystemExit(f"--cycles {cycles} / --block {block}: expected a block a multiple of 100 "
                         "that divides the cycles")
    ctrl = controller(Ts)
    runs = {"ours": [], "base": []}
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        # one untimed block of each first: this process's first-call costs land nowhere
        ours_block(ctrl, SimulatedJoint(MODEL, **WORLD), 200, Ts, Path(tmp) / "warm.fklog")
        baseline_block(ctrl, SimulatedJoint(MODEL, **WORLD), 200, Ts)
        for i in range(cycles // block):
            order = ("ours", "base") if i % 2 == 0 else ("base", "ours")
            for name in order:
                joint = SimulatedJoint(MODEL, **WORLD)
                runs[name].append(ours_block(ctrl, joint, block, Ts, Path(tmp) / f"r{i}.fklog")
                                  if name == "ours" else baseline_block(ctrl, joint, block, Ts))
            loads.append(os.getloadavg()[0])
    out = {}
    for name, parts in runs.items():
        late = np.concatenate([p[0] for p in parts])
        out[name] = _stats(late, sum(p[1] for p in parts), sum(p[2] for p in parts), threshold)
        out[name]["late_per_block"] = [int(np.sum(p[0] > threshold)) for p in parts]
    load = f"load average {min(loads):.2f}-{max(loads):.2f} (median {np.median(loads):.2f})"
    table = Table("loop", "late cycles", "p50 late us", "p99 late us", "max late us", "CPU",
                  "late / baseline's", "CPU / baseline's",
                  title=f"1. keeping the schedule at {rate:g} Hz: {cycles} cycles each, interleaved "
                        f"blocks of {block}, late = start > deadline + {threshold * 1e6:.0f} us; {load}")
    base = out["base"]
    for name, label in (("ours", "run_loop + supervisor + log"), ("base", "sleep-to-deadline")):
        x = out[name]
        table.add_row(label, f"{x['late']} of {x['cycles']}", f"{x['p50'] * 1e6:.0f}",
                      f"{x['p99'] * 1e6:.0f}", f"{x['max'] * 1e6:.0f}", f"{x['cpu'] * 100:.1f} %",
                      f"{x['late'] / base['late']:.2f}x" if base["late"] else "-",
                      f"{x['cpu'] / base['cpu']:.2f}x")
    console.print(table)
    for name, label in (("ours", "run_loop"), ("base", "baseline")):
        console.print(f"late cycles per block, {label}: {out[name]['late_per_block']}")
    console.print("late = start of a cycle minus its deadline t0 + k Ts. The baseline is the same cycle "
                  "body (SimulatedJoint read, the controller's step, saturation, write), warmed up the same "
                  "way, in a plain sleep-to-deadline loop without supervisor or log. CPU = process CPU time "
                  "(the log's writer thread included) / wall time over the blocks' cycles after the "
                  f"first {_SETTLE}.")
    return dict(out, load=load)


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
    ap.add_argument("--rate", type=float, default=1000.0, help="loop rate (Hz)")
    ap.add_argument("--cycles", type=int, default=10_000, help="real-time cycles per variant")
    ap.add_argument("--block", type=int, default=1000, help="cycles per interleaved block")
    ap.add_argument("--threshold-us", type=float, default=500.0,
                    help="a cycle is late when it starts more than this after its deadline (us)")
    ap.add_argument("--json", action="store_true", help="also print the schedule figures as JSON")
    ap.add_argument("--schedule-only", action="store_true", help="skip the cost table")
    args = ap.parse_args()
    header()
    out = schedule_table(args.rate, args.cycles, args.block, args.threshold_us * 1e-6)
    if args.json:
        print(json.dumps(out))
    if args.schedule_only:
        return
    # warm up this process for the cost table: compiled kernels, imports, first allocations
    run_loop(controller(0.005), SimulatedJoint(MODEL, **WORLD), duration=0.5, reference=10.0,
             clock="simulated")
    cost_table()


if __name__ == "__main__":
    main()
