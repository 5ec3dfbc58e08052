"""Shared fixtures: the thesis' plant and contact, the studies' outcomes; Hypothesis profiles.

Property tests run derandomized by default, so a run is reproducible and a
failure is the same on every machine.  ``HYPOTHESIS_PROFILE=explore`` draws new
examples on every run (and more of them), to look for counterexamples.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import settings

settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False, max_examples=200)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))

from forcekit.models import ContactSpring, irb2000_joint1

#: the xdist group of the tests that share the studies' outcomes (one worker runs them all)
STUDIES_GROUP = "studies"


def _warm_jit():
    """tests/_warm_jit.py as a module (its compilation locks); it imports nothing heavy at the top."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_forcekit_warm_jit", Path(__file__).with_name("_warm_jit.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def pytest_configure(config):
    """Compile the simulator's loops once, while the xdist workers start.

    On a fresh clone Numba's cache is empty: every worker, and every ``forcekit``
    subprocess started before a worker has written the cache, would otherwise
    compile the same kernels (about a minute of CPU each).  Three processes compile
    the one-run loop, the blocked and the general batch loop side by side, under the
    compilation locks of ``tests/_warm_jit.py`` (which every worker takes too: who
    needs a kernel being compiled waits for it, then loads it from the cache).  The
    workers collect meanwhile, and run no test before the first two are done (each
    holds a lock on a file of its own while it lives), so no subprocess a test
    starts compiles them again; the processes a study starts (a map's process pool)
    find the general loop in the cache rather than each compiling it.
    """
    if hasattr(config, "workerinput"):
        if config.workerinput.get("forcekit_jit_locks"):
            _warm_jit().lock_compilations(config.workerinput["forcekit_jit_locks"])
        return
    if not getattr(config.option, "numprocesses", None):
        return
    import fcntl
    import tempfile

    locks = config._forcekit_jit_locks = tempfile.mkdtemp(prefix="forcekit-jit-locks-")
    config.add_cleanup(lambda: shutil.rmtree(locks, ignore_errors=True))
    from forcekit._core import jit   # drops cache files made stale by an edit of a kernel

    cache = Path(jit.__file__).resolve().parent.parent / "simulation" / "__pycache__"
    loops = {"single": "_kernel.run_core", "batch": "_blocks.run_blocks", "general": "_kernel.run_batch"}
    cold = [which for which, fn in loops.items() if not list(cache.glob(f"{fn}-*.nbi"))]
    src = str(Path(jit.__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p))
    script = str(Path(__file__).with_name("_warm_jit.py"))
    procs = []
    for which in cold:
        with open(Path(locks) / f"warm-{which}", "w") as running:
            if which != "general":      # the workers wait for this lock (its process holds it)
                fcntl.flock(running, fcntl.LOCK_EX)
            procs.append(subprocess.Popen([sys.executable, script, which, locks], env=env,
                                          pass_fds=(running.fileno(),)))

    def stop_warm_up():
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait()

    config.add_cleanup(stop_warm_up)


def _worker_locks(session) -> str | None:
    return getattr(session.config, "workerinput", {}).get("forcekit_jit_locks")


@pytest.hookimpl(hookwrapper=True)
def pytest_collection(session):
    """The workers collect one after the other: the first writes the bytecode of every module
    the tests import, the next reads it (collecting side by side, each would compile it)."""
    locks = _worker_locks(session)
    if not locks:
        yield
        return
    import fcntl

    with open(Path(locks) / "collecting", "w") as collecting:
        fcntl.flock(collecting, fcntl.LOCK_EX)
        yield


@pytest.hookimpl(tryfirst=True)
def pytest_runtestloop(session):
    """A worker runs its first test once the warm-up's one-run and blocked batch loop are compiled."""
    locks = _worker_locks(session)
    if not locks:
        return
    import fcntl

    for path in sorted(Path(locks).glob("warm-*")):
        with open(path) as running:
            fcntl.flock(running, fcntl.LOCK_SH)     # held by a warm-up process until it ends


@pytest.hookimpl(optionalhook=True)
def pytest_configure_node(node):
    """Give every xdist worker the directory of the compilation locks (``tests/_warm_jit.py``)."""
    node.workerinput["forcekit_jit_locks"] = getattr(node.config, "_forcekit_jit_locks", None)


def _module_fixture_group(item) -> str | None:
    """The test module's node id if ``item`` uses a fixture of module (or class) scope defined
    in that module, else None."""
    info = getattr(item, "_fixtureinfo", None)
    module = item.nodeid.split("::", 1)[0]
    for defs in (info.name2fixturedefs.values() if info is not None else ()):
        for fixturedef in defs:
            if fixturedef.scope in ("module", "class") and fixturedef.baseid.split("::", 1)[0] == module:
                return module
    return None


def pytest_collection_modifyitems(config, items):
    """Tests that read a study's outcome run on one worker (``--dist loadgroup``), so each
    study runs once per test session (:func:`study_outcome`).

    Likewise the tests of a module that share one of its module-scoped fixtures (a
    subprocess started once, a fit, a certificate) run on one worker: spread over two,
    each worker would build the fixture again.  The module's other tests stay free.
    """
    for item in items:
        if "study_outcome" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group(STUDIES_GROUP))
        elif (group := _module_fixture_group(item)) is not None:
            item.add_marker(pytest.mark.xdist_group(group))


_OUTCOMES: dict = {}


def _outcome(name: str):
    if name not in _OUTCOMES:
        from forcekit.studies import load_scenario

        _OUTCOMES[name] = load_scenario(name).run()
    return _OUTCOMES[name]


@pytest.fixture(scope="session")
def study_outcome():
    """``study_outcome(name)``: the outcome of ``load_scenario(name).run()``, run once per session.

    The outcomes are shared by every test that only inspects them and by the
    reproduction report (tests/report/test_reproduce.py), which would otherwise
    run each study again.  Tests must not modify an outcome.
    """
    return _outcome


class _SharedRun:
    """A loaded scenario whose ``run()`` is :func:`study_outcome`'s (for ``reproduce``)."""

    def __init__(self, scenario):
        self._scenario = scenario

    def __getattr__(self, attr):
        return getattr(self._scenario, attr)

    def run(self, progress=None):
        return _outcome(self._scenario.name)


@pytest.fixture(scope="session")
def shared_load_scenario(study_outcome):
    """``load_scenario`` for ``report.reproduce``: registered names run through :func:`study_outcome`."""
    from forcekit.studies import load_scenario

    def load(name_or_path):
        scenario = load_scenario(name_or_path)
        return _SharedRun(scenario) if isinstance(name_or_path, str) and scenario.name == name_or_path \
            else scenario

    return load


@pytest.fixture(scope="session")
def preset():
    """IRB2000 joint 1, thesis eq. (4.7)."""
    return irb2000_joint1()


@pytest.fixture(scope="session")
def screen():
    """The thesis' screen (k = 5 N/rad, eq. (5.1)), with a test lever of 0.014 Nm/N: larger
    than the scenarios' 0.006 so the coupling of the force into the arm shows clearly."""
    return ContactSpring(k=5.0, lever_arm=0.014)
