"""Before/after benchmark of the simulation and control spine: two source trees, one run.

Compares forcekit as it was at a commit (``--before``, default 7e06901, the last commit
before the spine was restructured) with the working tree this script lives in
(``--after``), on the same machine in the same minutes.  A commit is checked out in a
detached ``git worktree`` under the system temporary folder, named by its full hash
(removed at the end, or kept with ``--keep`` and reused by the next run: its compiled
kernels stay in its numba cache).

Method.  For each figure, a fresh interpreter per tree is started with
``PYTHONPATH=<tree>/src`` (so each imports only its own forcekit, checked); both build
the case and warm up (imports, kernels, first calls) before anything is timed.  Then the
parent asks them in turn for one measurement at a time, alternating which tree goes
first (before/after, after/before, ...): the two trees are never timed at once, and a
change of machine load between rounds hits both alike.  The ``--rounds`` are shared by
``--processes`` such pairs of fresh workers, one pair after the other (a process's own
luck, e.g. its memory layout, then does not weigh on every round).  The table gives per
tree the median over the rounds with its min-max, the speed before/after of the medians
(> 1: faster now) with the interquartile range of the per-round ratios (the noise), and
the ratio of the best rounds.  Memory: each worker's peak RSS (``ru_maxrss``) at its end,
and the tracemalloc peak of one extra, untimed call (medians over the processes).
Before the figures, one untimed pass per tree fills its numba cache, so that a fresh
worktree's compilation reaches neither the timings nor the RSS.

Figures (the same code on both sides; the adapters below absorb API changes):

* ``single``    ``simulate`` of the Fig 5.4 impedance loop over 20 s (4000 controller
                steps, contact located inside the sample): a round is the best of 5 calls;
* ``batch``     ``simulate_batch`` over 2000 (K, D) rows x 5 s: one call;
* ``step imp``, ``step obs``: one ``session.step(measurement)`` of the PI impedance law
                (5.4) and of the observer impedance law (6.8), along a recorded approach
                to the surface: a round is the median of 5 blocks of 1000 steps, each
                block on a fresh session;
* ``runtime``   ``run_loop`` over a new ``SimulatedJoint`` at 1 kHz for 2 s with the
                simulated clock (2000 cycles, no flight log): time per cycle of the whole
                call, and of the loop alone (``LoopReport.wall_seconds``).  For
                information, a 1 s real-time run at 1 kHz per tree for each of the
                ``--realtime-rounds`` (missed periods, 99th percentile of the lateness).

``--check`` exits 1 if any speed or peak-RSS ratio is below 0.9x.

Run:  python benchmarks/bench_spine.py [--before REV|DIR] [--after REV|DIR] [--rounds 16]
                                       [--check] [--markdown] [--write-readme] [--keep]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_BEFORE = "7e06901"
THRESHOLD = 0.9
HERE = Path(__file__).resolve().parent
README = HERE / "README.md"
README_BEGIN = "<!-- bench_spine:begin -->"
README_END = "<!-- bench_spine:end -->"
PROTOCOL = "@bench_spine "     # prefix of the worker's answers on stdout (anything else is ignored)

# The case: Fig 5.4 of the thesis (IRB2000 joint 1, eq. 4.7; PI impedance control (5.4),
# K = 5, D = 1, Kc = 0.02, Ti = 2, |u| <= 0.6 Nm; contact spring (5.1) k = 5 N/rad, lever
# arm 0.006 m; surface 7 rad, reference 10 rad, Ts = 5 ms).  Sizes of the figures:
SINGLE_SECONDS, SINGLE_CALLS = 20.0, 5
BATCH_ROWS, BATCH_SECONDS = (50, 40), 5.0
STEP_BLOCK, STEP_BLOCKS = 1000, 5
LOOP_TS, LOOP_SECONDS, REALTIME_SECONDS = 0.001, 2.0, 1.0


# =============================================================================
# Adapters: the API spellings of both trees, in one place.
#
# Each adapter tries the current spelling first and falls back to the one of
# 7e06901; whatever it used is reported (the "api" line of the output), so a
# fallback that hides a broken new path shows.  Adjust here when the API moves.
# =============================================================================

def fk_control():
    """The package of the laws: ``forcekit.control`` (``forcekit.design`` before)."""
    try:
        import forcekit.control as control
        return control, "forcekit.control"
    except ImportError:
        import forcekit.design as control
        return control, "forcekit.design"


def fk_plant():
    from forcekit.models import irb2000_joint1
    return irb2000_joint1()


def fk_contact():
    from forcekit.models import ContactSpring
    try:
        return ContactSpring(k=5.0, lever_arm=0.006)
    except TypeError:
        return ContactSpring(k=5.0, load_gain=0.006)


def fk_impedance(Ts: float = 0.005):
    control, _ = fk_control()
    return control.ImpedanceController(K=5.0, D=1.0, Kc=0.02, Ti=2.0, torque_limit=0.6, Ts=Ts)


def fk_observer_impedance(plant):
    """Observer impedance law (6.8): LQR K = 40, D = 1, R = 1000; Butterworth observer, 110 rad/s."""
    control, _ = fk_control()
    design = control.lqr_design(plant, K=40.0, D=1.0, R=1000.0)
    observer = control.butterworth_observer(plant, 110.0)
    return control.ObserverImpedanceController(design, observer, torque_limit=0.6)


def _world(plant, contact, surface):
    """A ``World`` value if this tree has one (the restructured spine), else None."""
    for where in ("forcekit.simulation", "forcekit"):
        try:
            World = getattr(__import__(where, fromlist=["World"]), "World")
        except (ImportError, AttributeError):
            continue
        for kwargs in ({"plant": plant}, {"model": plant}):
            try:
                return World(**kwargs, contact=contact, surface=surface)
            except TypeError:
                continue
    return None


def _first_that_runs(candidates):
    """(call, name) of the first candidate call that runs; the calls are tried once each."""
    errors = []
    for name, call in candidates:
        try:
            call()
            return call, name
        except (TypeError, ValueError, AttributeError) as exc:   # a spelling this tree does not have
            errors.append(f"{name}: {exc}")
    raise RuntimeError("no spelling of the call ran: " + "; ".join(errors))


def fk_simulate_call(plant, ctrl, *, duration, reference, surface):
    """A zero-argument call of ``simulate`` on the case (the World built inside the call)."""
    from forcekit.simulation import simulate
    contact = fk_contact()

    def with_world():
        world = _world(plant, contact, surface)
        if world is None:
            raise TypeError("no World in this tree")
        return simulate(world, ctrl, duration=duration, reference=reference)

    def with_keywords():
        return simulate(plant, ctrl, duration=duration, reference=reference, contact=contact, surface=surface)

    return _first_that_runs([("simulate(world, ...)", with_world),
                             ("simulate(model, ..., contact=, surface=)", with_keywords)])


def fk_batch_call(plant, ctrl, *, params, duration, reference, surface):
    """A zero-argument call of ``simulate_batch`` on the case."""
    from forcekit.simulation import simulate_batch
    contact = fk_contact()

    def with_world():
        world = _world(plant, contact, surface)
        if world is None:
            raise TypeError("no World in this tree")
        return simulate_batch(world, ctrl, params=params, duration=duration, reference=reference)

    def with_keywords():
        return simulate_batch(plant, ctrl, params=params, duration=duration, reference=reference,
                              contact=contact, surface=surface)

    return _first_that_runs([("simulate_batch(world, ...)", with_world),
                             ("simulate_batch(model, ..., contact=, surface=)", with_keywords)])


def fk_measurement(t, q, F, r):
    """One sample of what a one-joint controller receives, as the tree's ``Measurement``."""
    control, _ = fk_control()
    M = control.Measurement
    for kwargs in ({"t": t, "position": q, "force": F, "reference": r},
                   {"t": t, "position": [q], "force": [F], "reference": [r]}):
        try:
            return M(**kwargs)
        except (TypeError, ValueError):
            continue
    raise RuntimeError("Measurement: no known spelling of a one-joint sample")


def fk_stepper(ctrl, q0, r0):
    """``session.step`` of a fresh session (the controller contract's fixed-rate stepper)."""
    return ctrl.session(q0, r0).step, "session(q0, r0).step(Measurement)"


def fk_loop_call(plant, ctrl, *, duration, reference, clock, log=None):
    """A zero-argument call of ``run_loop`` over a new ``SimulatedJoint`` of the case."""
    from forcekit.runtime import SafetyLimits, SimulatedJoint, run_loop
    contact = fk_contact()
    limits = SafetyLimits(torque=0.6, force=50.0, missed_deadlines=10**9)   # measure, never stop

    def with_world():
        world = _world(plant, contact, 7.0)
        if world is None:
            raise TypeError("no World in this tree")
        return run_loop(ctrl, SimulatedJoint(world), duration=duration, reference=reference,
                        limits=limits, clock=clock, log=log)

    def with_keywords():
        return run_loop(ctrl, SimulatedJoint(plant, contact=contact, surface=7.0), duration=duration,
                        reference=reference, limits=limits, clock=clock, log=log)

    return _first_that_runs([("SimulatedJoint(world)", with_world),
                             ("SimulatedJoint(model, contact=, surface=)", with_keywords)])


def fk_loop_timing(report):
    """(loop wall seconds or None, cycles, missed periods, p99 lateness s) of a LoopReport."""
    timing = report.timing()
    return getattr(report, "wall_seconds", None), int(report.cycles), int(timing["missed"]), float(timing["p99"])


# =============================================================================
# Workers: one per figure and tree, in a fresh interpreter with PYTHONPATH=<tree>/src.
# Each builds its case and warms up in __init__; run() is one round's measurement.
# =============================================================================

def _best(call, repeats):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - t0)
    return best


def _py_peak(call):
    """Peak of Python-side allocations (MiB, tracemalloc) during one untimed call."""
    import tracemalloc
    tracemalloc.start()
    call()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


class SingleRun:
    figures = ("single",)

    def __init__(self):
        self.call, api = fk_simulate_call(fk_plant(), fk_impedance(), duration=SINGLE_SECONDS,
                                          reference=10.0, surface=7.0)
        self.api = {"simulate": api}
        for _ in range(3):
            self.call()

    def run(self):
        return {"single": _best(self.call, SINGLE_CALLS)}

    def peaks(self):
        return {"single": _py_peak(self.call)}


class BatchRun:
    figures = ("batch",)

    def __init__(self):
        import numpy as np
        nk, nd = BATCH_ROWS
        K, D = (a.ravel() for a in np.meshgrid(np.linspace(0.5, 10.0, nk), np.linspace(0.2, 3.0, nd),
                                               indexing="ij"))
        self.call, api = fk_batch_call(fk_plant(), fk_impedance(), params={"K": K, "D": D},
                                       duration=BATCH_SECONDS, reference=10.0, surface=7.0)
        self.api = {"simulate_batch": api}
        self.call()

    def run(self):
        return {"batch": _best(self.call, 1)}

    def peaks(self):
        return {"batch": _py_peak(self.call)}


def _approach(n, Ts=0.005):
    """n measurements along an approach to the surface: 0 -> 10 rad, in contact beyond 7 rad."""
    import math
    out = []
    for k in range(n):
        t = k * Ts
        q = 10.0 * (1.0 - math.exp(-t / 1.5))
        out.append(fk_measurement(t, q, 5.0 * max(q - 7.0, 0.0) + 0.01 * math.sin(40 * t), 10.0))
    return out


class StepLatency:
    figures = ("step imp", "step obs")

    def __init__(self):
        plant = fk_plant()
        self.laws = {"step imp": fk_impedance(), "step obs": fk_observer_impedance(plant)}
        self.samples = _approach(STEP_BLOCK)
        self.api = {"step": fk_stepper(self.laws["step imp"], 0.0, 10.0)[1]}
        for _ in range(2):
            self.run()

    def _block(self, ctrl):
        step = fk_stepper(ctrl, 0.0, 10.0)[0]    # a fresh session, made outside the timing
        t0 = time.perf_counter()
        for m in self.samples:
            step(m)
        return (time.perf_counter() - t0) / len(self.samples)

    def run(self):
        return {name: statistics.median(self._block(ctrl) for _ in range(STEP_BLOCKS))
                for name, ctrl in self.laws.items()}

    def peaks(self):
        return {name: _py_peak(lambda: self._block(ctrl)) for name, ctrl in self.laws.items()}


class RuntimeLoop:
    figures = ("runtime", "runtime loop")

    def __init__(self):
        self.plant, self.ctrl = fk_plant(), fk_impedance(Ts=LOOP_TS)
        self.n = round(LOOP_SECONDS / LOOP_TS)
        fk_loop_call(self.plant, self.ctrl, duration=0.2, reference=10.0, clock="simulated")[0]()
        self.call, api = fk_loop_call(self.plant, self.ctrl, duration=LOOP_SECONDS, reference=10.0,
                                      clock="simulated")
        self.api = {"run_loop": api}
        self.call()

    def run(self):
        t0 = time.perf_counter()
        report = self.call()
        whole = time.perf_counter() - t0
        wall, cycles, _, _ = fk_loop_timing(report)
        if cycles != self.n:
            raise RuntimeError(f"run_loop ran {cycles} cycles, expected {self.n}")
        return {"runtime": whole / self.n, "runtime loop": (whole if wall is None else wall) / self.n}

    def realtime(self):
        report = fk_loop_call(self.plant, self.ctrl, duration=REALTIME_SECONDS, reference=10.0,
                              clock="realtime")[0]()
        _, cycles, missed, p99 = fk_loop_timing(report)
        return {"cycles": cycles, "missed": missed, "p99_us": p99 * 1e6}

    def peaks(self):
        p = _py_peak(self.call)
        return {"runtime": p, "runtime loop": p}


WORKERS = {"single": SingleRun, "batch": BatchRun, "step": StepLatency, "runtime": RuntimeLoop}
UNITS = {"single": ("ms/run", 1e3), "batch": ("s/batch", 1.0), "step imp": ("µs/step", 1e6),
         "step obs": ("µs/step", 1e6), "runtime": ("µs/cycle", 1e6), "runtime loop": ("µs/cycle", 1e6)}
LABELS = {"single": f"single run: simulate, Fig 5.4, {SINGLE_SECONDS:g} s",
          "batch": f"batch: simulate_batch, {BATCH_ROWS[0] * BATCH_ROWS[1]:,} rows x {BATCH_SECONDS:g} s",
          "step imp": "step latency: impedance law (5.4)",
          "step obs": "step latency: observer impedance law (6.8)",
          "runtime": f"runtime: run_loop, SimulatedJoint, 1 kHz, {LOOP_SECONDS:g} s, whole call",
          "runtime loop": "runtime: the same, the loop alone"}


def _say(obj) -> None:
    print(PROTOCOL + json.dumps(obj), flush=True)


def serve(names: list[str], fill_only: bool) -> None:
    """A worker process: build and warm up ``names``, then answer the parent's commands.

    Commands (one a line on stdin): ``run``, ``realtime``, ``end`` (the memory figures,
    then exit).  ``fill_only`` (the untimed pass that fills the numba cache): build the
    figures and exit.
    """
    import resource
    import warnings
    for category in (DeprecationWarning, PendingDeprecationWarning, FutureWarning):
        warnings.simplefilter("ignore", category)
    import forcekit
    benches = {name: WORKERS[name]() for name in names}
    api = {"control": fk_control()[1]}
    for bench in benches.values():
        api.update(bench.api)
    _say({"ready": True, "api": api, "forcekit": str(Path(forcekit.__file__).resolve())})
    if fill_only:
        return
    bench = benches[names[0]]
    for line in sys.stdin:
        cmd = line.split()
        if cmd == ["run"]:
            _say(bench.run())
        elif cmd == ["realtime"]:
            _say(bench.realtime())
        elif cmd == ["end"]:
            _say({"py_peak": bench.peaks(), "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
            return
        else:
            raise SystemExit(f"unknown command {line!r}")


# =============================================================================
# The parent: trees, workers, interleaved rounds, the table.
# =============================================================================

def git(*args, cwd) -> str:
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout.strip()


def repo_root() -> Path:
    try:
        return Path(git("rev-parse", "--show-toplevel", cwd=HERE))
    except (subprocess.CalledProcessError, FileNotFoundError):
        return HERE.parent


class Tree:
    """A source tree of forcekit: a folder, or a commit checked out in a detached worktree."""

    def __init__(self, spec: str | None, repo: Path, cache: Path):
        self.repo, self.created = repo, False
        if spec is None:                       # the working tree this script lives in
            self.path = repo
            dirty = git("status", "--porcelain", "--untracked-files=no", cwd=repo)
            self.label = f"working tree at {git('rev-parse', '--short', 'HEAD', cwd=repo)}" + (
                " with changes" if dirty else "")
        elif Path(spec).is_dir():
            self.path = Path(spec).resolve()
            self.label = str(self.path)
        else:
            full = git("rev-parse", "--verify", f"{spec}^{{commit}}", cwd=repo)
            self.path = cache / f"forcekit-bench-{full}"
            self.label = full[:7]
            self._checkout(full)
        if not (self.path / "src" / "forcekit" / "__init__.py").is_file():
            raise SystemExit(f"{self.path}: expected a forcekit source tree (src/forcekit)")

    def _checkout(self, full: str) -> None:
        if self.path.is_dir():
            try:
                if git("rev-parse", "HEAD", cwd=self.path) == full:
                    self.created = True        # kept by an earlier --keep: reused, removed like a new one
                    return
            except subprocess.CalledProcessError:
                pass
            raise SystemExit(f"{self.path} exists and is not a checkout of {full}: remove it")
        # --force: the folder may still be registered from a run whose temporary folder was cleared
        git("worktree", "add", "--force", "--detach", str(self.path), full, cwd=self.repo)
        self.created = True

    def remove(self) -> None:
        if self.created:
            subprocess.run(["git", "worktree", "remove", "--force", str(self.path)], cwd=self.repo,
                           capture_output=True, check=False)
            if self.path.exists():             # its metadata already gone: only the folder is left
                shutil.rmtree(self.path, ignore_errors=True)


class Worker:
    """A worker process on one tree, spoken to through its stdin and stdout."""

    def __init__(self, tree: Tree, names: list[str], fill_only: bool = False):
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
        env.update(PYTHONPATH=str(tree.path / "src"), PYTHONWARNINGS="ignore::DeprecationWarning")
        env.setdefault("OPENBLAS_NUM_THREADS", "1")   # 4x4-7x7 matrices: a second BLAS thread only contends
        self.tree, self.names = tree, names
        self.stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--serve", *names]
                                     + (["--fill-only"] if fill_only else []),
                                     env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.stderr, text=True, cwd=tempfile.gettempdir())

    def answer(self) -> dict:
        for line in self.proc.stdout:
            if line.startswith(PROTOCOL):
                return json.loads(line[len(PROTOCOL):])
        self.proc.wait()
        self.stderr.seek(0)
        tail = "\n".join(self.stderr.read().strip().splitlines()[-15:])
        raise RuntimeError(f"worker {' '.join(self.names)} on {self.tree.label} stopped "
                           f"(exit {self.proc.returncode}):\n{tail}")

    def ready(self) -> dict:
        out = self.answer()
        expected = (self.tree.path / "src").resolve()
        if not Path(out["forcekit"]).is_relative_to(expected):
            raise RuntimeError(f"worker on {self.tree.label} imported {out['forcekit']}, "
                               f"expected a module under {expected}")
        return out

    def ask(self, command: str) -> dict:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return self.answer()

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()           # a worker reading its commands sees the end
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
        self.stderr.close()


def fill_caches(trees: dict, names: list[str]) -> dict:
    """The untimed pass: every figure built once per tree (both trees at once); the APIs used."""
    workers = {side: Worker(tree, names, fill_only=True) for side, tree in trees.items()}
    try:
        return {side: w.ready()["api"] for side, w in workers.items()}
    finally:
        for w in workers.values():
            w.close()


def _order(r: int) -> tuple[str, str]:
    return ("before", "after") if r % 2 == 0 else ("after", "before")   # neither tree always first


def measure(trees: dict, name: str, rounds: int, processes: int, realtime_rounds: int) -> dict:
    """Rounds of one figure, over ``processes`` pairs of fresh workers, one pair at a time:
    both workers of a pair warm up at once, then they are timed in turn."""
    out = {side: {"rounds": [], "realtime": [], "rss": [], "py_peak": []} for side in trees}
    r = 0
    for p in range(processes):
        workers = {side: Worker(tree, [name]) for side, tree in trees.items()}
        try:
            for w in workers.values():
                w.ready()
            for _ in range(rounds // processes + (p < rounds % processes)):
                for side in _order(r):
                    out[side]["rounds"].append(workers[side].ask("run"))
                r += 1
            if name == "runtime" and p == processes - 1:
                for k in range(realtime_rounds):
                    for side in _order(k):
                        out[side]["realtime"].append(workers[side].ask("realtime"))
            for side, w in workers.items():
                end = w.ask("end")
                out[side]["rss"].append(end["rss"])
                out[side]["py_peak"].append(end["py_peak"])
        finally:
            for w in workers.values():
                w.close()
    return out


def _quartiles(xs):
    if len(xs) < 2:
        return xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], q[2]


def summarize(results: dict) -> list[dict]:
    """Per figure: medians and ranges over the rounds, the speed ratio, memory."""
    rows = []
    for name, res in results.items():
        for fig in WORKERS[name].figures:
            b = [x[fig] for x in res["before"]["rounds"]]
            a = [x[fig] for x in res["after"]["rounds"]]
            mb, ma = statistics.median(b), statistics.median(a)
            rss_b, rss_a = statistics.median(res["before"]["rss"]), statistics.median(res["after"]["rss"])
            rows.append({
                "figure": fig, "before": mb, "after": ma, "before_range": (min(b), max(b)),
                "after_range": (min(a), max(a)), "speed": mb / ma,
                "paired_iqr": _quartiles([x / y for x, y in zip(b, a)]),
                "rss_before": rss_b, "rss_after": rss_a, "rss_ratio": rss_b / rss_a,
                "py_before": statistics.median(x[fig] for x in res["before"]["py_peak"]),
                "py_after": statistics.median(x[fig] for x in res["after"]["py_peak"]),
            })
    return rows


def _fmt(x: float) -> str:
    return f"{x:.3g}" if x < 100 else f"{x:.0f}"


def table_lines(rows, markdown: bool) -> list[str]:
    head = ["figure", "unit", "before median [min-max]", "after median [min-max]",
            "speed before/after [IQR]", "speed of the bests", "peak RSS MiB before / after",
            "py peak MiB before / after"]
    body = []
    for r in rows:
        unit, scale = UNITS[r["figure"]]
        (b0, b1), (a0, a1), (lo, hi) = r["before_range"], r["after_range"], r["paired_iqr"]
        body.append([
            LABELS[r["figure"]], unit,
            f"{_fmt(r['before'] * scale)} [{_fmt(b0 * scale)}-{_fmt(b1 * scale)}]",
            f"{_fmt(r['after'] * scale)} [{_fmt(a0 * scale)}-{_fmt(a1 * scale)}]",
            f"{r['speed']:.2f}x [{lo:.2f}-{hi:.2f}]", f"{b0 / a0:.2f}x",
            f"{r['rss_before']:.0f} / {r['rss_after']:.0f} ({r['rss_ratio']:.2f}x)",
            f"{r['py_before']:.2f} / {r['py_after']:.2f}",
        ])
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
        return lines + ["| " + " | ".join(body_row) + " |" for body_row in body]
    widths = [max(len(x) for x in col) for col in zip(head, *body)]

    def fmt(row):
        return "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths)))

    return [fmt(head), "  ".join("-" * w for w in widths)] + [fmt(row) for row in body]


def realtime_lines(results: dict) -> list[str]:
    res = results.get("runtime")
    if not res or not res["before"]["realtime"]:
        return []
    lines = []
    for side in ("before", "after"):
        rt = res[side]["realtime"]
        lines.append(f"real time, 1 kHz, {REALTIME_SECONDS:g} s, {side}: cycles run {[x['cycles'] for x in rt]}, "
                     f"periods missed {[x['missed'] for x in rt]}, p99 lateness µs "
                     f"{[round(x['p99_us']) for x in rt]} (for information, not checked)")
    return lines


def failures(rows) -> list[str]:
    bad = [f"{r['figure']}: speed {r['speed']:.2f}x" for r in rows if r["speed"] < THRESHOLD]
    bad += [f"{r['figure']}: peak RSS {r['rss_ratio']:.2f}x" for r in rows if r["rss_ratio"] < THRESHOLD]
    return bad


def write_readme(block: str) -> None:
    text = README.read_text()
    i, j = text.find(README_BEGIN), text.find(README_END)
    if i < 0 or j < i:
        raise SystemExit(f"{README}: no {README_BEGIN} ... {README_END} block to replace")
    README.write_text(text[:i] + block + text[j + len(README_END):])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", default=DEFAULT_BEFORE,
                    help="commit, or source folder, before (default %(default)s)")
    ap.add_argument("--after", default=None, help="commit, or source folder, after (default: this working tree)")
    ap.add_argument("--rounds", type=int, default=16, help="interleaved rounds per figure (default %(default)s)")
    ap.add_argument("--processes", type=int, default=2,
                    help="pairs of fresh worker processes per figure, sharing the rounds (default %(default)s)")
    ap.add_argument("--realtime-rounds", type=int, default=2,
                    help="real-time 1 kHz runs per tree, for information (default %(default)s; 0: none)")
    ap.add_argument("--only", nargs="+", choices=list(WORKERS), help="measure only these figures")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()),
                    help="folder for the worktree of a commit (default: the system temporary folder)")
    ap.add_argument("--keep", action="store_true", help="keep the worktree (and its compiled kernels) for the next run")
    ap.add_argument("--check", action="store_true", help=f"exit 1 if a figure is below {THRESHOLD}x")
    ap.add_argument("--markdown", action="store_true", help="also print the README's markdown block")
    ap.add_argument("--write-readme", action="store_true", help="replace that block in benchmarks/README.md")
    ap.add_argument("--json", type=Path, help="write every round's raw numbers to this file")
    ap.add_argument("--serve", nargs="+", choices=list(WORKERS), help=argparse.SUPPRESS)
    ap.add_argument("--fill-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serve:
        serve(args.serve, args.fill_only)
        return 0
    if not 1 <= args.processes <= args.rounds:
        ap.error("--rounds, --processes: expected 1 <= processes <= rounds")

    start = time.perf_counter()
    repo, trees, results = repo_root(), {}, {}
    names = args.only or list(WORKERS)
    try:
        trees["before"] = Tree(args.before, repo, args.cache)
        trees["after"] = Tree(args.after, repo, args.cache)
        header = [f"forcekit spine, before = {trees['before'].label}, after = {trees['after'].label}, "
                  f"{datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}; {args.rounds} interleaved rounds "
                  f"over {args.processes} pairs of processes per figure",
                  f"{os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}, "
                  f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '1')}, "
                  f"load average {os.getloadavg()[0]:.2f} at the start"]
        print("\n".join(header), flush=True)
        api = fill_caches(trees, names)
        print(f"untimed pass (imports, numba caches): {time.perf_counter() - start:.0f} s", flush=True)
        for side in trees:
            print(f"api {side}: " + "; ".join(f"{k} = {v}" for k, v in sorted(api[side].items())), flush=True)
        for name in names:
            results[name] = measure(trees, name, args.rounds, args.processes, args.realtime_rounds)
            print(f"{name}: done ({time.perf_counter() - start:.0f} s)", flush=True)
    finally:
        if not args.keep:
            for tree in trees.values():
                tree.remove()

    rows = summarize(results)
    header[1] += f", {os.getloadavg()[0]:.2f} at the end"
    print()
    print("\n".join(table_lines(rows, markdown=False)))
    print("\n".join(realtime_lines(results)))
    print("speed: before's median time over after's (> 1: faster now); IQR: interquartile range of the "
          f"per-round ratios. RSS ratio before/after (> 1: less now). Total {time.perf_counter() - start:.0f} s.")
    block = "\n".join([README_BEGIN, *[line + "  " for line in header], "",
                       *table_lines(rows, markdown=True), README_END])
    if args.markdown:
        print("\n" + block)
    if args.write_readme:
        write_readme(block)
    if args.json:
        args.json.write_text(json.dumps({"header": header, "api": api, "results": results}, indent=1))
    bad = failures(rows)
    if bad:
        print(f"below {THRESHOLD}x: " + "; ".join(bad))
    return 1 if (args.check and bad) else 0


if __name__ == "__main__":
    sys.exit(main())
