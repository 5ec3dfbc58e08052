"""Results are immutable and round-trip through CSV and Parquet."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from forcekit.control import ImpedanceController
from forcekit.simulation import simulate


@pytest.fixture(scope="module")
def result(preset, screen):
    return simulate(preset, ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0), duration=1.0,
                    reference=10.0, contact=screen, surface=7.0, meta={"label": "K=5, D=1"})


def test_immutable(result):
    with pytest.raises(ValueError):
        result.x[0, 0] = 1.0
    with pytest.raises(AttributeError):
        result.Ts = 1.0


def test_csv_round_trip(result, tmp_path):
    path = result.to_csv(tmp_path / "run.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_array_equal(data["phi2_rad"], result.arm_position)
    np.testing.assert_array_equal(data["force_N"], result.force)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_parquet_round_trip(result, tmp_path):
    path = result.to_parquet(tmp_path / "run.parquet")
    table = pq.read_table(path)
    np.testing.assert_array_equal(table.column("w1_rad_per_s").to_numpy(), result.motor_velocity)
    assert b"K=5, D=1" in table.schema.metadata[b"forcekit"]


def test_failed_write_leaves_nothing(result, tmp_path, monkeypatch):
    import forcekit.simulation._result as mod

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(mod.np, "savetxt", boom)
    with pytest.raises(OSError):
        result.to_csv(tmp_path / "run.csv")
    assert list(tmp_path.iterdir()) == []
