"""Speed benchmark of the safe-gain map: 400 (K, D) points certified robustly on processes.

The case: PI impedance control (5.9) with the thesis' Kc = 0.02, Ti = 2 (sec. 5.4,
xc = 7, xr = 10), a 20 x 20 grid of the desired stiffness K in [0.5, 100] N/rad
and damping D in [0.1, 20] N s/rad (geometric), each point certified robustly for
every wall k in [1, 10] N/rad (``forcekit.analysis.certify_robust``, no cell
refinement, as the ``safe-gains`` study) and simulated against the walls kmin,
sqrt(kmin kmax) and kmax (``forcekit map safe-gains``).
Nothing here asserts: it is a measurement (target: the 400 points in < 60 s on 2
processes).

1. **The map** on 2 local processes (``run_map(executor=pool)``), including the
   workers' start-up (imports, first solve) and, with a pool warmed up first,
   without it.  Baselines in this process, warmed up the same way (imports and
   one point of each kind before the clock starts): the same robust certificates
   in a plain serial loop (``certify_robust(loop, ...)`` for each point, no map,
   no store), and the same whole points (certificate and runs) in a serial loop.
   By default the baselines run every ``--stride``-th point of the grid and are
   scaled to 400 (``--stride 1``: every point).
2. **Resume**: a run on its own processes (as the command line's) into a new
   store, interrupted after half the points (as by Ctrl-C), then the same map
   again on the warmed pool: what the second run computed and reused, its
   time, and whether its records equal the uninterrupted run's.
3. Memory: the peak RSS of the workers and of this process; the tracemalloc
   peak of one point.

Run:  PYTHONPATH=src python benchmarks/bench_safe_gains.py [--side 20] [--stride 8]
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import math
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # 5 x 5 matrices: a second BLAS thread only contends

import platform
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit import analysis
from forcekit.models import irb2000_joint1
from forcekit.studies import run_map, safe_gain_spec
from forcekit.studies._map_points import evaluate_points
from forcekit.studies._maps import _mp_context

from _harness import cpu_name, python_peak, ratio_text, rss_mib  # noqa: E402

console = Console(width=120, highlight=False, markup=False)
MODEL = irb2000_joint1()
K_RANGE = (1.0, 10.0)
LAW = dict(Kc=0.02, Ti=2.0, xc=7.0, xr=10.0)


class Interrupt(Exception):
    """Stands in for Ctrl-C."""


def header():
    import clarabel
    import cvxpy

    load = os.getloadavg()
    console.print(f"forcekit safe-gain map benchmark, {datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}")
    console.print(f"machine: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), {cpu_name()}; "
                  f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
                  f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    console.print(f"Python {platform.python_version()}, forcekit {forcekit.__version__}, numpy {np.__version__}, "
                  f"cvxpy {cvxpy.__version__}, clarabel {clarabel.__version__}\n")


def spec_of(side: int):
    return safe_gain_spec("pi", K_RANGE, np.geomspace(0.5, 100.0, side), np.geomspace(0.1, 20.0, side),
                          model=MODEL, refine=0, **LAW)


def certificate_only(point, fixed):
    """One robust certificate as a user would write it: the loop, then certify_robust."""
    loop = analysis.impedance_contact_loop(MODEL, controller="pi", Kc=LAW["Kc"], K=point["K"], D=point["D"],
                                           xc=LAW["xc"], xr=LAW["xr"], Ti=LAW["Ti"])
    return analysis.certify_robust(loop, K_RANGE, (0.0, 0.0), method=fixed["method"], solver=fixed["solver"],
                                   refine=fixed["refine"], verify_samples=fixed["verify_samples"],
                                   seed=fixed["seed"])


def serial_loops(spec, stride: int):
    """(seconds for the certificates, seconds for the whole points), both scaled to the grid."""
    points = spec.points()[::stride]
    fixed = dict(spec.fixed)
    certificate_only(points[0], fixed)                                  # warm-up: imports, first solve
    evaluate_points(spec.kind, fixed, points[:1], MODEL)                # and the simulator's kernels
    with _through_cvxpy():
        certificate_only(points[0], fixed)                              # the previous path warmed too
    t_cert = t_cvxpy = math.inf
    for _ in range(2):                          # interleaved with the previous solve path, best of 2
        t0 = time.perf_counter()
        statuses = [str(certificate_only(p, fixed).status) for p in points]
        t_cert = min(t_cert, time.perf_counter() - t0)
        with _through_cvxpy():
            t0 = time.perf_counter()
            previous = [str(certificate_only(p, fixed).status) for p in points]
            t_cvxpy = min(t_cvxpy, time.perf_counter() - t0)
    t0 = time.perf_counter()
    records = evaluate_points(spec.kind, fixed, points, MODEL)
    t_points = time.perf_counter() - t0
    scale = spec.size / len(points)
    same = statuses == [r["status"] for r in records] == previous
    return t_cert * scale, t_points * scale, len(points), same, t_cvxpy * scale


@contextlib.contextmanager
def _through_cvxpy():
    """The previous solve path: the LMIs handed to Clarabel through CVXPY (canonicalised each call)."""
    from forcekit.analysis import _lmi_problem

    saved = _lmi_problem.DIRECT_SOLVERS
    _lmi_problem.DIRECT_SOLVERS = frozenset()
    try:
        yield
    finally:
        _lmi_problem.DIRECT_SOLVERS = saved


def warm_pool(spec, workers: int) -> ProcessPoolExecutor:
    """A pool whose workers have each evaluated a point (imports, first solve, kernels loaded)."""
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context())
    point = spec.points()[:1]
    for fut in [pool.submit(evaluate_points, spec.kind, dict(spec.fixed), point, MODEL)
                for _ in range(2 * workers)]:
        fut.result()
    return pool


def worker_peak(pool) -> float:
    return max(pool.submit(resource.getrusage, resource.RUSAGE_SELF).result().ru_maxrss
               for _ in range(8)) / 1024


def bench_map(spec, workers: int, stride: int):
    rows = []
    t_cert, t_points, n_base, same, t_cvxpy = serial_loops(spec, stride)
    scaled = "" if n_base == spec.size else f" ({n_base} points, scaled to {spec.size})"
    rows.append((f"plain serial loop of certify_robust{scaled}", t_cert, "-", rss_mib(), "-"))
    rows.append(("the same, LMIs through CVXPY (previous solve path), interleaved", t_cvxpy,
                 f"{ratio_text(t_cvxpy, t_cert)} now", rss_mib(), "-"))
    rows.append((f"plain serial loop of whole points (certificate + runs){scaled}", t_points,
                 f"same statuses as the certificates alone (both paths): {same}", rss_mib(), "-"))
    with tempfile.TemporaryDirectory() as tmp:
        # cold: the pool run_map would make (a fresh forkserver's workers), timed with its start-up
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context())
        t0 = time.perf_counter()
        cold = run_map(spec, executor=pool, workers=workers, store=os.path.join(tmp, "cold.jsonl"))
        t_cold = time.perf_counter() - t0
        peak = worker_peak(pool)
        pool.shutdown()
        certified = sum(1 for r in cold.records if r["certified"] is True)
        rows.append((f"run_map, {workers} processes, incl. start-up", t_cold,
                     f"{certified} certified; {cold.counts}", peak, ratio_text(t_points, t_cold)))
        pool = warm_pool(spec, workers)
        t0 = time.perf_counter()
        warm = run_map(spec, executor=pool, workers=workers, store=os.path.join(tmp, "warm.jsonl"))
        t_warm = time.perf_counter() - t0
        rows.append((f"run_map, {workers} processes, warmed up", t_warm,
                     f"records equal the cold run's: {_same(cold, warm)}", worker_peak(pool),
                     ratio_text(t_points, t_warm)))
        resume_rows = bench_resume(spec, pool, workers, tmp, cold)
        pool.shutdown()
    table = Table(title=f"1. {spec.size} points certified robustly (k in [{K_RANGE[0]:g}, {K_RANGE[1]:g}]), "
                        f"{workers} processes (target < 60 s)")
    for col, just in (("what", "left"), ("s", "right"), ("outcome", "left"), ("peak RSS MiB", "right"),
                      ("vs serial points", "right")):
        table.add_column(col, justify=just)
    for what, t, res, peak_mib, ratio in rows:
        table.add_row(what, f"{t:.1f}", res, f"{peak_mib:.0f}", ratio)
    console.print(table)
    console.print(f"per point: certificate {1e3 * t_cert / spec.size:.0f} ms, whole point "
                  f"{1e3 * t_points / spec.size:.0f} ms (serial); the processes' ratio against the serial "
                  f"certificates alone: {ratio_text(t_cert, t_warm)} (warmed up)")
    table = Table(title="2. Resume after an interruption")
    for col, just in (("run", "left"), ("s", "right"), ("computed", "right"), ("reused", "right"),
                      ("note", "left")):
        table.add_column(col, justify=just)
    for row in resume_rows:
        table.add_row(*row)
    console.print(table)
    point = spec.points()[:1]
    console.print(f"3. memory: tracemalloc peak of one point "
                  f"{python_peak(lambda: evaluate_points(spec.kind, dict(spec.fixed), point, MODEL)):.1f} MiB; "
                  f"this process' peak RSS {rss_mib():.0f} MiB; load average now "
                  f"{os.getloadavg()[0]:.2f}")


def _same(a, b) -> bool:
    return all(x["status"] == y["status"] and x["certified"] == y["certified"] and x["simulated"] == y["simulated"]
               for x, y in zip(a.records, b.records))


def bench_resume(spec, pool, workers: int, tmp: str, reference):
    store = os.path.join(tmp, "resume.jsonl")
    half = spec.size // 2

    def stop_at_half(done: int) -> None:
        if done >= half:
            raise Interrupt

    t0 = time.perf_counter()
    try:     # its own processes, as the command line's: stopped, their queued points cancelled
        run_map(spec, executor="process", workers=workers, store=store, progress=stop_at_half)
    except Interrupt:
        pass
    t_first = time.perf_counter() - t0
    with open(store) as f:
        stored = sum(1 for _ in f) - 1
    t0 = time.perf_counter()
    resumed = run_map(spec, executor=pool, workers=workers, store=store)
    t_second = time.perf_counter() - t0
    return [("interrupted after half the points", f"{t_first:.1f}", str(stored), "0", "as by Ctrl-C"),
            ("the same map again (resume)", f"{t_second:.1f}", str(resumed.computed), str(resumed.reused),
             f"records equal the uninterrupted run's: {_same(reference, resumed)}; "
             f"{resumed.computed + resumed.reused} of {spec.size}")]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=int, default=20, help="points per axis (400 = 20 x 20)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes")
    parser.add_argument("--stride", type=int, default=8,
                        help="the serial baselines run every STRIDE-th point, scaled (1: all)")
    args = parser.parse_args()
    header()
    bench_map(spec_of(args.side), args.workers, max(1, args.stride))


if __name__ == "__main__":
    main()
