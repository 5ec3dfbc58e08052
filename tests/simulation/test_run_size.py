"""A run too long to record is refused up front, with the limit named (issue 9, item 10)."""

from __future__ import annotations

import time

import pytest

from forcekit import ParameterError
from forcekit.control import ImpedanceController
from forcekit._core import budget as _budget
from forcekit.simulation import simulate



def test_huge_duration_is_a_parameter_error_naming_the_limit(preset):
    t0 = time.perf_counter()
    with pytest.raises(ParameterError) as info:
        simulate(preset, ImpedanceController(K=5, D=1), duration=1e9)
    msg = str(info.value)
    for words in ("duration = 1e+09 s", "200,000,000,001 samples", "100,000,000 samples",
                  "TB", "duration <= 500000 s"):
        assert words in msg, (words, msg)
    assert time.perf_counter() - t0 < 1.0            # refused before anything is allocated


def test_available_memory_bounds_a_run_below_the_cap(preset, monkeypatch):
    monkeypatch.setattr(_budget, "_CHEAP_BYTES", 0)
    monkeypatch.setattr(_budget, "available_memory", lambda: 1_000_000)
    from forcekit.simulation import _simulator as sim

    limit = int(1e6 / (sim._BYTES_PER_SAMPLE + sim._BYTES_PER_STEP))   # one internal step per sample
    with pytest.raises(ParameterError, match=rf"1 MB of memory available \(limit {limit:,} samples\)"):
        simulate(preset, ImpedanceController(K=5, D=1), duration=60.0)
    # within the memory it runs
    simulate(preset, ImpedanceController(K=5, D=1), duration=0.5)


def test_ordinary_runs_do_not_consult_the_memory(preset, monkeypatch):
    def boom():
        raise AssertionError("available_memory read for a small run")

    monkeypatch.setattr(_budget, "available_memory", boom)
    simulate(preset, ImpedanceController(K=5, D=1), duration=1.0)


def test_arm_run_too_long_is_refused():
    from forcekit.multibody import PlanarArm, TaskSpaceImpedance, simulate_arm

    arm = PlanarArm()
    with pytest.raises(ParameterError, match=r"duration = 1e\+09 s"):
        simulate_arm(arm, TaskSpaceImpedance(arm, K=200.0, D=20.0), duration=1e9,
                     reference=(0.65, 0.0))


SCENARIO = """
[scenario]
name = "long"
title = "A run far too long to record"
source = "test"
duration = 1e9

[model]
preset = "irb2000_joint1"

[reference]
value = 0.1

[controller]
type = "impedance"
K = 5.0
D = 1.0

[[runs]]
label = "only"
"""


def test_scenario_with_huge_duration_exits_2(tmp_path):
    path = tmp_path / "long.toml"
    path.write_text(SCENARIO)
    # in-process through Typer's runner (the same app as the entry point): a crash, such as a
    # MemoryError, would be the runner's exception rather than the exit status 2
    from typer.testing import CliRunner

    from forcekit.cli import app

    proc = CliRunner().invoke(app, ["simulate", str(path)])
    assert isinstance(proc.exception, SystemExit), proc.exception
    assert proc.exit_code == 2, proc.stderr
    assert "duration = 1e+09 s" in proc.stderr and "100,000,000 samples" in proc.stderr
    assert "Traceback" not in proc.stderr and "MemoryError" not in proc.stderr
