"""Speed benchmarks of forcekit's stability certificates and stability maps.

Every timing is the best of several repeats with ``time.perf_counter``, printed
with a RATIO against a baseline run side by side in the same process, so the
numbers stay comparable on a shared, noisy machine.  Nothing here asserts.

1. One certificate for the thesis' case (sec. 5.4: PI impedance control (5.9),
   Kc = 0.02, Ti = 2, K = 5, D = 1, k = 5, xc = 7, xr = 10), after import and a
   warm-up call: ``certify(impedance_pwa(...))`` (piecewise and quadratic)
   against a bare CVXPY + Clarabel formulation of the same two LMIs of
   Johansson's Thm 4.1 (decrease and positivity), written out below.  For
   information: the Popov analysis of Fig 6.2 (sweep and LMI).
2. A 400-point map (20 x 20 grid of K x D, the same loop) on 2 worker
   processes: local processes (``executor="process"``) and a local Dask cluster
   (``distributed.LocalCluster(n_workers=2, threads_per_worker=1,
   processes=True)``), each with its start-up and without; the in-process
   (serial) time of a subset of 40 points spread over the grid (every 2nd K,
   every 5th D), after a warm-up point (kernel loading and imports paid before
   the clock starts), scaled to 400, as the one-core baseline.
3. Certificate time against the number of cells: the thesis' loop cut by
   parallel planes x3 = const into 2, 5, 9 and 17 cells, given as explicit
   cells two ways (each cell with its own facets only; each cell with every
   plane as a row, as ``split`` builds them), with the LP caches cleared
   before every call: median time, number of ``linprog`` calls, the solver's
   share, against the same certificate with every adjacency, side and
   coverage question answered by its LP, and against the same certificate
   with the LMIs handed to Clarabel through CVXPY (canonicalised on every
   call: the previous solve path), interleaved.

Sections 1 and 2 also run the previous solve path (through CVXPY) side by side.

Run:  PYTHONPATH=src python benchmarks/bench_certify.py [--points 400] [--skip-dask] [--skip-map]
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # 5x5 matrices: a second BLAS thread only contends

import platform
import resource
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

import cvxpy as cp
import numpy as np
import scipy
from rich.console import Console
from rich.table import Table

import forcekit
from forcekit.analysis import certify, impedance_popov, impedance_pwa
from forcekit.studies import MapSpec, run_map
from forcekit.studies._map_points import evaluate_points
from forcekit.studies._maps import _mp_context
from forcekit.models import irb2000_joint1

MODEL = irb2000_joint1()
CASE = dict(controller="pi", Kc=0.02, Ti=2.0, K=5.0, D=1.0, k=5.0, xc=7.0, xr=10.0)
from _harness import best_of, python_peak, ratio_text, rss_mib  # noqa: E402

console = Console(width=170, highlight=False, markup=False)


def header():
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        cpu = platform.processor() or platform.machine()
    import clarabel

    console.print(f"forcekit certificate benchmarks, {datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}")
    console.print(f"machine: {os.cpu_count()} cores ({len(os.sched_getaffinity(0))} usable), {cpu}; "
                  f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}")
    console.print(f"Python {platform.python_version()}, forcekit {forcekit.__version__}, numpy {np.__version__}, "
                  f"scipy {scipy.__version__}, cvxpy {cp.__version__}, clarabel {clarabel.__version__}\n")


# --- the baseline: the two LMIs of Thm 4.1 written out -----------------------------------

def baseline_matrices():
    """(A1, a1, A2, c) of (5.9) for CASE, from the model (4.7) as the thesis' pwl_analysis builds them."""
    A = np.asarray(MODEL.A, float)
    b = float(np.asarray(MODEL.B).ravel()[1])
    Kc, Ti, K, D, k, xc, xr = (CASE[n] for n in ("Kc", "Ti", "K", "D", "k", "xc", "xr"))
    x_inf = (K * xr + k * xc) / (K + k)
    A1 = np.zeros((5, 5))
    A1[:4, :4] = A
    A1[4, :2] = [-K, -D]
    A1[1, 0] -= b * Kc * K
    A1[1, 1] -= b * Kc * D
    A1[1, 4] = b * Kc / Ti
    a1 = np.array([0.0, b * Kc * K * (xr - x_inf), 0.0, 0.0, K * (xr - x_inf)])
    A2 = A1.copy()
    A2[1, 2] -= b * Kc * k
    A2[4, 2] = -k
    return A1, a1, A2, xc - x_inf


def baseline_certificate(eps=1e-6):
    """Piecewise quadratic V continuous across x3 = c: P2 = T_xx, P1 = F1^T T F1, F1 [x; 1] = [x; c - x3].

    Cell 2 (contact, holds the origin):  A2^T P2 + P2 A2 < 0,  P2 > 0.
    Cell 1 (free, affine):  A1b^T P1 + P1 A1b + E1^T U E1 < 0,  P1 - E1^T W E1 > 0  (on x),
    E1 [x; 1] = [c - x3; 1] >= 0 in the cell, U, W >= 0 elementwise (Johansson 1999, Thm 4.1).
    """
    A1, a1, A2, c = baseline_matrices()
    n = 5
    T = cp.Variable((n + 1, n + 1), symmetric=True)
    U = cp.Variable((2, 2), symmetric=True)
    W = cp.Variable((2, 2), symmetric=True)
    F1 = np.zeros((n + 1, n + 1))
    F1[:n, :n] = np.eye(n)
    F1[n, 2], F1[n, n] = -1.0, c
    A1b = np.zeros((n + 1, n + 1))
    A1b[:n, :n], A1b[:n, n] = A1, a1
    E1 = np.zeros((2, n + 1))
    E1[0, 2], E1[0, n], E1[1, n] = -1.0, c, 1.0
    Ix = np.zeros((n + 1, n + 1))
    Ix[:n, :n] = np.eye(n)
    P2, P1 = T[:n, :n], F1.T @ T @ F1
    cons = [A2.T @ P2 + P2 @ A2 << -eps * np.eye(n), P2 >> eps * np.eye(n),
            A1b.T @ P1 + P1 @ A1b + E1.T @ U @ E1 << -eps * Ix, P1 - E1.T @ W @ E1 >> eps * Ix,
            U >= 0, W >= 0]
    prob = cp.Problem(cp.Minimize(0), cons)
    prob.solve(solver="CLARABEL")
    return prob.status


def bench_certificate(repeats):
    system = impedance_pwa(MODEL, **CASE)
    certify(system, method="piecewise")                      # warm-up (imports, first solve)
    baseline_certificate()
    rows = []
    t_base, status = best_of(baseline_certificate, repeats)
    rows.append(("bare CVXPY + Clarabel, the two LMIs", t_base, status, python_peak(baseline_certificate), "-"))
    for method in ("piecewise", "quadratic"):
        fn = lambda m=method: certify(impedance_pwa(MODEL, **CASE), method=m)   # noqa: E731
        t, cert = best_of(fn, repeats)
        rows.append((f"forcekit certify(impedance_pwa(...)), {method}", t,
                     f"{cert.status}, verified {cert.verification.passed}", python_peak(fn),
                     ratio_text(t_base, t)))
    fn = lambda: certify(impedance_pwa(MODEL, **CASE), method="piecewise")   # noqa: E731
    with _ThroughCVXPY():
        t, cert = best_of(fn, repeats)
        rows.append(("forcekit certify, piecewise, LMIs through CVXPY (previous path)", t,
                     f"{cert.status}, verified {cert.verification.passed}", python_peak(fn),
                     ratio_text(t_base, t)))
    fn = lambda: impedance_popov(MODEL, 40.0, 1.0, 1000.0, k=5.0)   # noqa: E731
    t, res = best_of(fn, repeats)
    rows.append(("forcekit impedance_popov (Fig 6.2: sweep + LMI)", t,
                 f"kmax {res.kmax:.4g}, LMI differs {res.analysis.relative_difference:.1e}", python_peak(fn),
                 ratio_text(t_base, t)))
    fn = lambda: impedance_popov(MODEL, 40.0, 1.0, 1000.0, k=5.0, method="sweep")   # noqa: E731
    t, res = best_of(fn, repeats)
    rows.append(("forcekit impedance_popov, sweep only (as in maps)", t, f"kmax {res.kmax:.4g}",
                 python_peak(fn), ratio_text(t_base, t)))
    table = Table(title=f"1. One certificate, thesis case (best of {repeats}; target < 100 ms); "
                        f"load {load_text()}")
    for col, just in (("what", "left"), ("ms", "right"), ("result", "left"), ("py peak MiB", "right"),
                      ("vs bare LMIs", "right")):
        table.add_column(col, justify=just)
    for what, t, res, peak, ratio in rows:
        table.add_row(what, f"{1e3 * t:.1f}", str(res), f"{peak:.2f}", ratio)
    console.print(table)


# --- the map -----------------------------------------------------------------------------------

def map_spec(points):
    side = int(round(points ** 0.5))
    return MapSpec("pwq", {"K": np.linspace(1.0, 20.0, side), "D": np.linspace(0.2, 5.0, points // side)},
                   {k: v for k, v in CASE.items() if k not in ("K", "D")}, model=MODEL)


def bench_map(points, skip_dask):
    spec = map_spec(points)
    rows = []
    # warm-up: one point in this process (Numba kernels, the solver, the LP solver) before the clock
    warm = MapSpec("pwq", {"K": spec.axes["K"][:1], "D": spec.axes["D"][:1]}, spec.fixed, model=MODEL)
    run_map(warm, executor="serial")
    with _ThroughCVXPY():
        run_map(warm, executor="serial")
    sub = MapSpec("pwq", {"K": spec.axes["K"][::2], "D": spec.axes["D"][::5]}, spec.fixed, model=MODEL)
    times = {"now": [], "cvxpy": []}
    for _ in range(2):                                   # interleaved: the two paths see the same load
        for path in times:
            with (_ThroughCVXPY() if path == "cvxpy" else contextlib.nullcontext()):
                t0 = time.perf_counter()
                serial = run_map(sub, executor="serial")
                times[path].append((time.perf_counter() - t0) * spec.size / sub.size)
    t_serial, t_cvxpy = min(times["now"]), min(times["cvxpy"])
    rows.append((f"serial, 1 core, warmed up ({sub.size} points spread over the grid, scaled to {spec.size})",
                 t_serial, str(serial.counts), rss_mib(), "-"))
    rows.append(("the same, LMIs through CVXPY (previous solve path), interleaved", t_cvxpy, "-", "-",
                 ratio_text(t_serial, t_cvxpy)))
    with tempfile.TemporaryDirectory() as tmp:
        # the executor run_map would make, kept open to ask its workers for their peak memory
        pool = ProcessPoolExecutor(max_workers=2, mp_context=_mp_context())
        t0 = time.perf_counter()
        m = run_map(spec, executor=pool, workers=2, store=os.path.join(tmp, "p.jsonl"))
        t_proc = time.perf_counter() - t0
        rows.append(("local processes (2), incl. start-up", t_proc, str(m.counts), "-",
                     ratio_text(t_serial, t_proc)))
        pool.shutdown()
        # a second pool, warmed on other points (imports, kernels) so that none of the map's LPs
        # is in the workers' caches when the clock starts
        pool = ProcessPoolExecutor(max_workers=2, mp_context=_mp_context())
        other = MapSpec("pwq", {"K": [2.5, 7.5], "D": [0.6, 1.6]}, spec.fixed, model=MODEL)
        for fut in [pool.submit(evaluate_points, other.kind, dict(other.fixed), [pt], MODEL)
                    for pt in other.points()]:
            fut.result()
        t0 = time.perf_counter()
        m2 = run_map(spec, executor=pool, workers=2, store=os.path.join(tmp, "p2.jsonl"))
        t_warm = time.perf_counter() - t0
        worker_peak = max(pool.submit(resource.getrusage, resource.RUSAGE_SELF).result().ru_maxrss
                          for _ in range(8)) / 1024
        pool.shutdown()
        same_runs = all(a["certified"] == b["certified"] and a["simulated"] == b["simulated"]
                        and a["margin"] == b["margin"] and a["final_x3"] == b["final_x3"]
                        for a, b in zip(m.records, m2.records))
        rows.append(("local processes (2), a pool warmed up on other points", t_warm, str(m2.counts),
                     worker_peak, ratio_text(t_serial, t_warm)))
        rows.append(("  start-up and warm-up of a pool (difference)", t_proc - t_warm, "-", "-", "-"))
        rows.append(("  the two runs: same records", float("nan"), str(same_runs), "-", "-"))
        if not skip_dask:
            from distributed import Client, LocalCluster

            t0 = time.perf_counter()
            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                t_start = time.perf_counter() - t0
                t1 = time.perf_counter()
                md = run_map(spec, executor=client, store=os.path.join(tmp, "d.jsonl"))
                t_dask = time.perf_counter() - t1
                worker_rss = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
            rows.append(("local Dask cluster (2 workers), map only", t_dask, str(md.counts),
                         max(worker_rss.values()), ratio_text(t_serial, t_dask)))
            rows.append(("local Dask cluster, incl. cluster start-up", t_dask + t_start, "-", "-",
                         ratio_text(t_serial, t_dask + t_start)))
            same = all(a["certified"] == b["certified"] and a["simulated"] == b["simulated"]
                       for a, b in zip(m.records, md.records))
            rows.append(("Dask vs processes: same records", float("nan"), str(same), "-", "-"))
    table = Table(title=f"2. A {spec.size}-point map (K x D), 2 cores (target < 15 s); "
                        f"load {load_text()}")
    for col, just in (("engine", "left"), ("s", "right"), ("outcomes", "left"), ("worker peak RSS MiB", "right"),
                      ("vs serial", "right")):
        table.add_column(col, justify=just)
    for what, t, res, peak, ratio in rows:
        table.add_row(what, "-" if t != t else f"{t:.1f}", res,
                      peak if isinstance(peak, str) else f"{peak:.0f}", ratio)
    console.print(table)
    console.print(f"per point, serial: {1e3 * t_serial / spec.size:.0f} ms ({1e3 * t_cvxpy / spec.size:.0f} ms "
                  f"through CVXPY); process peak RSS so far {rss_mib():.0f} MiB (parent)")
    del serial


class _ThroughCVXPY:
    """The previous solve path: Clarabel through CVXPY (the problem canonicalised on every call)."""

    def __enter__(self):
        from forcekit.analysis import _lmi_problem
        self.mod, self.saved = _lmi_problem, _lmi_problem.DIRECT_SOLVERS
        _lmi_problem.DIRECT_SOLVERS = frozenset()
        return self

    def __exit__(self, *exc):
        self.mod.DIRECT_SOLVERS = self.saved


# --- certificate time against the number of cells ----------------------------------------

def load_text():
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def parallel_cells(cells: int, own_facets: bool):
    """The thesis' loop cut by cells - 1 parallel planes x3 = const, as explicit cells."""
    from forcekit.analysis import Cell, PiecewiseAffineSystem
    from forcekit.analysis import _polyhedra as poly

    base = impedance_pwa(MODEL, **CASE)
    system = PiecewiseAffineSystem(cells=base.cells, state_names=base.state_names)
    h = base.hyperplanes[0]
    for j in range(cells - 2):
        cut = h.copy()
        cut[-1] = h[-1] + (-1) ** j * (1 + j // 2) * 0.5
        system = system.split(cut)
    if not own_facets:
        return system
    out = []
    for c in system.cells:                 # drop the rows the others imply (not facets of the cell)
        keep = [k for k in range(c.G.shape[0])
                if poly.side_lp(np.delete(c.G, k, 0), np.delete(c.g, k), np.append(c.G[k], c.g[k])) == 0]
        out.append(Cell(A=c.A, a=c.a, G=c.G[keep], g=c.g[keep], label=c.label))
    return PiecewiseAffineSystem(cells=tuple(out), state_names=system.state_names)


class _LPCounter:
    """Counts the linprog calls of the polyhedra and sliding helpers (caches cleared first)."""

    def __init__(self):
        from forcekit.analysis import _polyhedra, _sliding
        self.mods, self.calls = (_polyhedra, _sliding), 0
        self.real = _polyhedra.linprog

    def __enter__(self):
        def counting(*a, **k):
            self.calls += 1
            return self.real(*a, **k)
        for m in self.mods:
            m.linprog = counting
        self.mods[0].interior_ball.cache_clear()
        self.mods[1]._sliding_lp.cache_clear()
        return self

    def __exit__(self, *exc):
        for m in self.mods:
            m.linprog = self.real


class _LPEverywhere:
    """The previous path: every facet, side and coverage question answered by its LP."""

    def __enter__(self):
        from forcekit.analysis import _lmi_matrices, _polyhedra, _sliding
        self.saved = [(_lmi_matrices, "shared_facets", _lmi_matrices.shared_facets),
                      (_polyhedra, "side", _polyhedra.side),
                      (_sliding, "_parallel_cover", _sliding._parallel_cover)]
        _lmi_matrices.shared_facets = _lmi_matrices.shared_facets_lp
        _polyhedra.side = _polyhedra.side_lp
        _sliding._parallel_cover = lambda system: False
        return self

    def __exit__(self, *exc):
        for mod, name, fn in self.saved:
            setattr(mod, name, fn)


def _one_certificate(cells, own, lp_everywhere, through_cvxpy=False):
    """(seconds, LP calls, solver seconds, status, margin) of certify on a fresh system."""
    from forcekit.analysis import PiecewiseAffineSystem

    built = parallel_cells(cells, own)
    system = PiecewiseAffineSystem(cells=built.cells, state_names=built.state_names)  # nothing kept
    with (_LPEverywhere() if lp_everywhere else contextlib.nullcontext()), \
            (_ThroughCVXPY() if through_cvxpy else contextlib.nullcontext()), _LPCounter() as lp:
        t0 = time.perf_counter()
        cert = certify(system)
        t = time.perf_counter() - t0
    solver = sum(a.get("seconds", 0.0) for a in cert.solver.get("attempts", []))
    return t, lp.calls, solver, cert.status, cert.margin


def bench_cells(repeats):
    sizes = (2, 5, 9, 17)
    for cells in sizes:                                     # warm-up of every path
        for own in (True, False):
            _one_certificate(cells, own, False)
    table = Table(title=f"3. Certificate vs number of cells (thesis loop, parallel cuts; median of "
                        f"{repeats}, interleaved; target 17 cells < 1.5 s)")
    for col, just in (("cells", "right"), ("rows per cell", "left"), ("ms", "right"), ("LPs", "right"),
                      ("solver ms", "right"), ("LP-everywhere ms", "right"), ("its LPs", "right"),
                      ("vs LP-everywhere", "right"), ("via CVXPY ms", "right"), ("vs CVXPY", "right"),
                      ("status, margin", "left"), ("load", "left")):
        table.add_column(col, justify=just)
    for own in (True, False):
        for cells in sizes:
            new, old, via = [], [], []
            for _ in range(repeats):
                new.append(_one_certificate(cells, own, False))
                old.append(_one_certificate(cells, own, True))
                via.append(_one_certificate(cells, own, False, through_cvxpy=True))
            tn = float(np.median([r[0] for r in new]))
            to = float(np.median([r[0] for r in old]))
            tv = float(np.median([r[0] for r in via]))
            same = all(r[3] == new[0][3] and abs(r[4] - new[0][4]) <= 1e-9 for r in new + old)
            same = same and all(r[3] == new[0][3] and r[4] == new[0][4] for r in via)   # same bits
            table.add_row(str(cells), "own facets" if own else "every plane", f"{1e3 * tn:.0f}",
                          str(new[0][1]), f"{1e3 * float(np.median([r[2] for r in new])):.0f}",
                          f"{1e3 * to:.0f}", str(old[0][1]), ratio_text(to, tn),
                          f"{1e3 * tv:.0f}", ratio_text(tv, tn),
                          f"{new[0][3]}, {new[0][4]:.4g}{'' if same else ' (DIFFERS)'}", load_text())
    console.print(table)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=400, help="grid points of the map")
    parser.add_argument("--repeats", type=int, default=10, help="repeats of the certificate timing")
    parser.add_argument("--skip-dask", action="store_true", help="only the local process pool")
    parser.add_argument("--skip-map", action="store_true", help="only the certificate tables")
    parser.add_argument("--only-map", action="store_true", help="only the map (section 2)")
    parser.add_argument("--cell-repeats", type=int, default=5, help="repeats per size of table 3")
    args = parser.parse_args()
    header()
    if not args.only_map:
        bench_certificate(args.repeats)
        bench_cells(args.cell_repeats)
    if not args.skip_map:
        bench_map(args.points, args.skip_dask)


if __name__ == "__main__":
    main()
