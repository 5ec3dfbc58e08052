"""Stability maps: certificates over parameter grids beside simulated outcomes.

A map evaluates one closed loop at every point of a grid of parameters.  At each
point it asks two questions:

* **certified?**  ``kind="pwq"``: the chapter-5 impedance loop (5.8)/(5.9) as a
  piecewise affine system (:func:`~forcekit.analysis.impedance_pwa`) and its
  piecewise-quadratic (or quadratic) Lyapunov certificate
  (:func:`~forcekit.analysis.certify`).  ``kind="popov"``: observer-based
  impedance control (6.8) and the Popov criterion, c k < kmax
  (:func:`~forcekit.analysis.impedance_popov`);
* **what does the sampled-data loop do?**  One run of
  :func:`~forcekit.simulation.simulate_batch` from rest at ``x0`` against the
  surface: ``settled``, ``not settled`` (still moving at the end), ``diverged`` or
  ``chattering``.

A certificate is a sufficient condition for the continuous-time model, so a
certified point whose simulation does not settle is a finding (the 5 ms sampling,
or the velocity filter the analysis model does not have), and an uncertified
point that settles is the certificate's conservatism.

Points run through an executor: local processes by default
(:class:`concurrent.futures.ProcessPoolExecutor`), Dask distributed for a
cluster (``executor="dask"`` with ``scheduler="tcp://host:8786"``, or a
``distributed.Client``), or in-process (``"serial"``).  Every finished point is
appended to a JSON-lines store keyed by its grid point as it arrives, so an
interrupted map resumes where it stopped.

Store format (one JSON object per line): first a header
``{"forcekit_map": 1, "kind", "fixed", "fingerprint"}``, then one record per
point ``{"key", "point", "certified", "status", ..., "simulated", ...}``.  The
fingerprint covers the kind, the fixed parameters and the model, not the axes:
a map with more points on the same axes reuses the finished ones.

The grid, the records and the figure are in :mod:`forcekit.studies._map_values`,
the evaluation of one point in :mod:`forcekit.studies._map_points`; this module
runs a map: the executors, the store and resuming (:func:`run_map`).

References
----------
Henriksson 2000, sec. 5.4 and Appendix A (piecewise-quadratic certificate of
(5.8)/(5.9)), sec. 6.3 and Fig 6.2 (Popov); M. Johansson, *Piecewise linear
control systems*, PhD thesis, Lund 1999, Thm 4.1.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import math
import multiprocessing
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._core.errors import ParameterError
from ._map_points import evaluate_point, evaluate_points
from ._map_values import MAP_KINDS, MapSpec, StabilityMap, _jsonable, parse_axis, plot_map, point_key

# The names this module held before it was split stay importable from here
# (all but run_map live in _map_values and _map_points).
__all__ = ["MapSpec", "StabilityMap", "run_map", "evaluate_point", "evaluate_points", "plot_map",
           "MAP_KINDS", "parse_axis", "point_key"]

STORE_VERSION = 1


# --- the store --------------------------------------------------------------------------

def check_store(path: str | os.PathLike, *, option: str = "store") -> None:
    """Refuse ``path`` when it exists and is not a map store (so it is never truncated).

    A new or empty file is fine; otherwise its first line must be a store header.

    Raises
    ------
    ParameterError
        ``path`` is a folder, unreadable, or a file whose first line is no store header.
    """
    path = Path(path)
    if path.is_dir():
        raise ParameterError(f"{option} {path}: is a folder; expected a map store file (.jsonl)")
    try:
        with open(path, "rb") as f:
            first = f.readline(1 << 16)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise ParameterError(f"{option} {path}: cannot read it: {exc.strerror or exc}") from None
    if not first:
        return
    try:
        header = json.loads(first)
    except ValueError:
        header = None
    if not isinstance(header, dict) or "forcekit_map" not in header:
        raise ParameterError(f"{option} {path}: not a forcekit map store (first line {first[:60]!r}); "
                             "it is left untouched: give a new file or an earlier map's store")


def _read_store(path: Path, spec: MapSpec) -> dict[str, dict]:
    """Records already in ``path`` (a truncated last line is dropped, and cut from the file)."""
    if not path.exists() or path.stat().st_size == 0:
        return {}
    done: dict[str, dict] = {}
    with open(path, "rb") as f:
        data = f.read()
    good_end, header = 0, None
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            break
        good_end += len(line)
        if header is None:
            header = obj
            if obj.get("forcekit_map") != STORE_VERSION:
                raise ParameterError(f"store {path}: not a forcekit map store (first line {line[:80]!r})")
            if obj.get("fingerprint") != spec.fingerprint() or obj.get("kind") != spec.kind:
                raise ParameterError(
                    f"store {path} was written for another map (kind {obj.get('kind')!r}, fixed "
                    f"{obj.get('fixed')!r}); expected kind {spec.kind!r} with fixed {_jsonable(spec.fixed)!r}: "
                    "use another --store or delete it")
            continue
        done[obj["key"]] = obj
    if good_end < len(data):
        with open(path, "r+b") as f:
            f.truncate(good_end)
    return done


class _Store:
    def __init__(self, path: Path | None, spec: MapSpec, fresh: bool) -> None:
        self.path = path
        self._f = None
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        new = fresh or not path.exists() or path.stat().st_size == 0
        self._f = open(path, "w" if new else "a", encoding="utf-8")
        if new:
            self.write({"forcekit_map": STORE_VERSION, "kind": spec.kind, "fixed": _jsonable(spec.fixed),
                        "fingerprint": spec.fingerprint()})

    def write(self, obj: dict) -> None:
        if self._f is not None:
            self._f.write(json.dumps(_jsonable(obj), allow_nan=False) + "\n")
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            with contextlib.suppress(OSError):
                os.fsync(self._f.fileno())
            self._f.close()
            self._f = None


# --- running a map ---------------------------------------------------------------------

def _mp_context():
    """Worker processes forked from a clean server that has forcekit loaded (POSIX), else spawned.

    The fork server is started without threads, so forking it is safe, and its
    workers start without importing numpy, SciPy, python-control and the
    compiled kernels again.  BLAS and numba use one thread per worker (the
    matrices are small; several threads per process on shared cores only contend).
    """
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["forcekit.studies._maps", "forcekit.simulation"])
        return ctx
    return multiprocessing.get_context("spawn")


_WORKER_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


@contextlib.contextmanager
def _worker_environment():
    """One BLAS/numba thread in the worker processes started meanwhile (unless set by the user)."""
    added = [name for name in _WORKER_THREADS if name not in os.environ]
    for name in added:
        os.environ[name] = "1"
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def _open_executor(executor, workers: int | None, scheduler: str | None):
    """(concurrent.futures.Executor, closer) for the requested engine."""
    if executor == "process":
        ex = cf.ProcessPoolExecutor(max_workers=workers or min(2, os.cpu_count() or 1),
                                    mp_context=_mp_context())
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)
    if executor == "dask":
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ParameterError("executor = 'dask': the 'distributed' package is not installed "
                                 "(install forcekit[all])") from None
        if scheduler:
            client = Client(scheduler)
            return client.get_executor(pure=False), client.close
        cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)

        def close():
            client.close()
            cluster.close()
        return client.get_executor(pure=False), close
    if isinstance(executor, cf.Executor):
        return executor, lambda: None
    if hasattr(executor, "get_executor"):          # a distributed.Client
        return executor.get_executor(pure=False), lambda: None
    raise ParameterError(f"executor = {executor!r}: expected 'process', 'dask', 'serial', a "
                         "concurrent.futures.Executor or a distributed.Client")


def run_map(spec: MapSpec, *, store: str | os.PathLike | None = None, resume: bool = True,
            executor: Any = "process", workers: int | None = None, scheduler: str | None = None,
            chunk_size: int | None = None, progress: bool | Callable[[int], Any] = False) -> StabilityMap:
    """Evaluate every point of ``spec`` (skipping those already in ``store``).

    Parameters
    ----------
    spec : MapSpec
    store : path, optional
        JSON-lines file the records are appended to as they finish; read back
        first when ``resume`` (its header must match ``spec``).
    resume : bool
        False starts the store afresh.
    executor : {'process', 'dask', 'serial'}, concurrent.futures.Executor or distributed.Client
        Where points run: local processes (default), a Dask cluster (``scheduler``
        address, or a local cluster of ``workers`` processes), in this process,
        or an executor you manage.
    workers : int, optional
        Processes for 'process' and the local Dask cluster (default 2).
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``).
    chunk_size : int, optional
        Points per task (default: about four tasks per worker, at most 16 points).
    progress : bool or callable
        True: a Rich progress bar on stderr; a callable gets the number of points
        finished at each completion.

    Returns
    -------
    StabilityMap
    """
    if not isinstance(spec, MapSpec):
        raise ParameterError(f"spec = {spec!r}: expected a MapSpec")
    t0 = time.perf_counter()
    path = Path(store) if store is not None else None
    if path is not None:
        check_store(path)
    done = _read_store(path, spec) if (path is not None and resume) else {}
    points = spec.points()
    keys = [point_key(p) for p in points]
    todo = [p for p, k in zip(points, keys) if k not in done]
    reused = len(points) - len(todo)
    results: dict[str, dict] = {k: done[k] for k in keys if k in done}
    st = _Store(path, spec, fresh=not resume)
    bar, advance = _progress(progress, len(points), reused)
    computed = 0
    try:
        with bar:
            if todo and executor == "serial":
                for p in todo:
                    for rec in evaluate_points(spec.kind, spec.fixed, [p], spec.model):
                        results[rec["key"]] = rec
                        st.write(rec)
                        computed += 1
                        advance(1)
            elif todo:
                ex, close = _open_executor(executor, workers, scheduler)
                try:
                    n_workers = workers or 2
                    size = chunk_size or max(1, min(16, math.ceil(len(todo) / (4 * n_workers))))
                    chunks = [todo[i:i + size] for i in range(0, len(todo), size)]
                    with _worker_environment():
                        futures = [ex.submit(evaluate_points, spec.kind, dict(spec.fixed), c, spec.model)
                                   for c in chunks]
                    try:
                        for fut in cf.as_completed(futures):
                            for rec in fut.result():
                                results[rec["key"]] = rec
                                st.write(rec)
                                computed += 1
                            advance(len(fut.result()))
                    except BaseException:
                        for fut in futures:
                            fut.cancel()
                        raise
                finally:
                    close()
    finally:
        st.close()
    records = tuple(results[k] for k in keys)
    return StabilityMap(spec=spec, records=records, computed=computed, reused=reused,
                        seconds=time.perf_counter() - t0, store=path)


def _progress(progress, total: int, already: int):
    if callable(progress) and not isinstance(progress, bool):
        count = [already]

        def advance(n: int) -> None:
            count[0] += n
            progress(count[0])
        return contextlib.nullcontext(), advance
    if not progress:
        return contextlib.nullcontext(), lambda n: None
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn("map"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                   console=Console(stderr=True), transient=True)
    task = bar.add_task("map", total=total, completed=already)
    return bar, lambda n: bar.advance(task, n)
