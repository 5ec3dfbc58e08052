"""Every result exports to CSV, Parquet and pandas with the same columns (issue 9, item 5)."""

from __future__ import annotations

import builtins
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from forcekit.control import ImpedanceController
from forcekit.simulation import simulate, simulate_batch

pd = pytest.importorskip("pandas")
LAW = ImpedanceController(K=5, D=1, Kc=0.02, Ti=2.0)


@pytest.fixture(scope="module")
def result(preset, screen):
    return simulate(preset, LAW, duration=1.0, reference=10.0, contact=screen, surface=0.05,
                    meta={"label": "K=5, D=1"})


def test_to_pandas_holds_the_columns_and_the_metadata(result):
    frame = result.to_pandas()
    assert list(frame.columns) == list(result.columns())
    assert len(frame) == result.t.size
    np.testing.assert_array_equal(frame["phi2_rad"].to_numpy(), result.arm_position)
    np.testing.assert_array_equal(frame["u_Nm"].to_numpy()[:-1], result.u[:-1])
    assert frame.attrs["Ts"] == result.Ts and frame.attrs["meta"] == {"label": "K=5, D=1"}
    assert len(frame.attrs["events"]) == result.events.shape[0] > 0
    frame.loc[0, "force_N"] = 1e9                 # a copy: the result stays as it was
    assert result.force[0] != 1e9


def test_csv_and_parquet_read_back_as_the_same_frame(result, tmp_path):
    frame = result.to_pandas()
    csv = pd.read_csv(result.to_csv(tmp_path / "run.csv"))
    par = pd.read_parquet(result.to_parquet(tmp_path / "run.parquet"))
    pd.testing.assert_frame_equal(csv, frame, check_exact=True, check_dtype=False)  # CSV: 10 reads as int
    pd.testing.assert_frame_equal(par, frame, check_exact=True)


def test_batch_result_exports(preset, screen, tmp_path):
    sweep = simulate_batch(preset, LAW, params={"K": [1.0, 5.0], "D": [1.0, 1.0]}, duration=1.0,
                           reference=10.0, contact=screen, surface=0.05)
    frame = sweep.to_pandas()
    assert list(frame.columns) == list(sweep.columns()) and len(frame) == 2
    np.testing.assert_array_equal(frame["final_force_N"].to_numpy(), sweep.final_force)
    pd.testing.assert_frame_equal(pd.read_csv(sweep.to_csv(tmp_path / "s.csv")), frame, check_exact=True,
                                  check_dtype=False)
    table = pq.read_table(sweep.to_parquet(tmp_path / "s.parquet"))
    assert json.loads(table.schema.metadata[b"forcekit"])["status_names"]["0"] == "ok"
    pd.testing.assert_frame_equal(table.to_pandas(), frame, check_exact=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.csv", "s.parquet"]


def test_missing_pandas_is_a_clear_import_error(result, monkeypatch):
    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"forcekit\[pandas\]"):
        result.to_pandas()
