"""Start-up: listing the scenarios, --help and refusing a bad file import none of the heavy
libraries (they load inside the functions that use them).  Not timed: which modules are
loaded is what decides the time (benchmarks/bench_cli.py measures it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import forcekit
import forcekit.studies

SRC = str(Path(forcekit.__file__).resolve().parents[1])
HEAVY = ("scipy", "control", "numba", "cvxpy", "matplotlib", "pandas", "pyarrow", "mujoco")
PROBE = """
import json, sys
from forcekit.cli import app
try:
    app({args!r}, prog_name="forcekit")
except SystemExit as exc:
    code = exc.code
print(json.dumps({{"code": code, "heavy": sorted(m for m in {heavy!r} if m in sys.modules)}}), file=sys.stderr)
"""


def _probe(*args: str) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH")) if p))
    done = subprocess.run([sys.executable, "-c", PROBE.format(args=list(args), heavy=HEAVY)],
                          capture_output=True, text=True, env=env, timeout=120)
    return json.loads(done.stderr.strip().splitlines()[-1])


@pytest.mark.parametrize("args", [["--help"], ["scenarios"], ["scenarios", "--json"],
                                  ["simulate", "{bad}"], ["simulate", "{missing}"],
                                  ["simulate", "{bad_value}"]])
def test_no_heavy_import(args, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\nname = ")
    # well-formed TOML with a value out of its domain: refused by the schema, before the
    # compiled kernels, SciPy or the solvers load
    scenario = (Path(forcekit.studies.scenario_directory()) / "fig5.4.toml").read_text()
    assert "\nk = 5.0" in scenario
    bad_value = tmp_path / "bad_value.toml"
    bad_value.write_text(scenario.replace("\nk = 5.0", "\nk = -5.0", 1))
    args = [a.format(bad=bad, missing=tmp_path / "missing.toml", bad_value=bad_value) for a in args]
    result = _probe(*args)
    assert result["code"] in (0, 2, None)
    assert result["heavy"] == [], result


def test_the_listed_studies_are_the_registered_ones():
    """studies.STUDIES (name, title, source, listed without loading) match the studies."""
    import importlib

    from forcekit import studies
    from forcekit.studies import load_scenario
    from forcekit.studies._registry import scenario_catalogue

    listed = {e.name: e for e in scenario_catalogue()}
    for name, (module, factory, title, source) in studies.STUDIES.items():
        study = getattr(importlib.import_module(module, "forcekit.studies"), factory)()
        assert (study.name, study.title, study.source) == (name, title, source)
        assert (listed[name].title, listed[name].source, listed[name].kind) == (title, source, "study")
        # the commands listed without loading are the study's own
        assert listed[name].commands == tuple(getattr(study, "commands", ("reproduce",))), name
        assert load_scenario(name).name == name
    assert listed["fig5.4"].kind == "file" and listed["fig5.4"].load().name == "fig5.4"


SIMULATE_PROBE = """
import json, sys
from forcekit.control import ImpedanceController
from forcekit.models import ContactSpring, irb2000_joint1
from forcekit.simulation import simulate
simulate(irb2000_joint1(), ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0, torque_limit=0.6),
         duration=0.1, reference=10.0, contact=ContactSpring(k=5.0), surface=7.0)
print(json.dumps(sorted(m for m in ("control", "scipy.signal", "scipy.stats", "matplotlib", "cvxpy")
                        if m in sys.modules)))
"""


def test_a_simulation_loads_neither_python_control_nor_the_plotting_libraries():
    # python-control (with matplotlib and scipy.signal) costs ~2 s to import: a process that
    # only simulates, such as `forcekit simulate` or `forcekit run`, must not pay for it
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH")) if p))
    done = subprocess.run([sys.executable, "-c", SIMULATE_PROBE], capture_output=True, text=True,
                          env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []
