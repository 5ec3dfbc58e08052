"""Stability maps: grids, executors (processes, Dask), the resumable store, table and figure."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.analysis import impedance_popov
from forcekit.studies import MapSpec, evaluate_point, run_map
from forcekit.studies._map_values import parse_axis, point_key

# a small Popov map (observer-based impedance control (6.8)): K x environment stiffness
POPOV_AXES = {"K": [5.0, 40.0], "k": [5.0, 300.0, 3000.0]}


class Interrupt(Exception):
    """Stands in for Ctrl-C in the resume test."""


@pytest.fixture(scope="module")
def popov_spec(preset):
    return MapSpec("popov", POPOV_AXES, {"duration": 3.0}, model=preset)


@pytest.fixture(scope="module")
def serial_map(popov_spec):
    return run_map(popov_spec, executor="serial")


# --- grids -----------------------------------------------------------------------------

def test_parse_axis():
    assert parse_axis("K", "5") == (5.0,)
    assert parse_axis("K", "1, 2,5") == (1.0, 2.0, 5.0)
    assert parse_axis("K", "1:3:3") == (1.0, 2.0, 3.0)
    np.testing.assert_allclose(parse_axis("k", "1:100:3:log"), [1.0, 10.0, 100.0])
    for bad in ("", "a", "1:2", "1:2:0", "0:10:3:log", "1:2:3:lin", "nan"):
        with pytest.raises(ParameterError, match="--K"):
            parse_axis("K", bad)


def test_spec_points_keys_and_validation(popov_spec):
    pts = popov_spec.points()
    assert popov_spec.shape == (2, 3) and popov_spec.size == len(pts) == 6
    assert pts[0] == {"K": 5.0, "k": 5.0} and pts[1] == {"K": 40.0, "k": 5.0}   # first axis fastest
    assert len({point_key(p) for p in pts}) == 6
    assert point_key({"K": 0.1, "D": 1.0}) == "K=0.1;D=1.0"
    with pytest.raises(ParameterError, match="kind"):
        MapSpec("nyquist", {"K": [1.0]})
    with pytest.raises(ParameterError, match="axis 'Kc'"):
        MapSpec("popov", {"Kc": [1.0, 2.0]})
    with pytest.raises(ParameterError, match="both an axis and fixed"):
        MapSpec("popov", {"K": [1.0, 2.0]}, {"K": 3.0})
    with pytest.raises(ParameterError, match="fixed parameter"):
        MapSpec("popov", {"K": [1.0, 2.0]}, {"nosuch": 3.0})
    with pytest.raises(ParameterError, match="Ti"):
        MapSpec("pwq", {"Ti": [1.0, 2.0]}, {"controller": "p"})
    with pytest.raises(ParameterError, match="method"):
        MapSpec("pwq", {"K": [1.0, 2.0]}, {"method": "lmi"})
    with pytest.raises(ParameterError, match="finite"):
        MapSpec("popov", {"K": [1.0, math.nan]})
    # the fingerprint ignores the axes (a denser map reuses the store), not the fixed values
    a = MapSpec("popov", {"K": [1.0, 2.0]})
    assert a.fingerprint() == MapSpec("popov", {"K": [1.0, 2.0, 3.0]}).fingerprint()
    assert a.fingerprint() != MapSpec("popov", {"K": [1.0, 2.0]}, {"R": 100.0}).fingerprint()


# --- the records -------------------------------------------------------------------------

def test_popov_map_records_match_the_direct_analysis(serial_map, preset):
    assert serial_map.computed == 6 and serial_map.reused == 0
    for rec in serial_map.records:
        K, k = rec["point"]["K"], rec["point"]["k"]
        direct = impedance_popov(preset, K, 1.0, 1000.0, k=k, method="sweep")
        assert rec["kmax"] == pytest.approx(direct.kmax, rel=1e-12)
        assert rec["slope"] == pytest.approx(direct.slope, rel=1e-12)
        assert rec["certified"] is (direct.slope < direct.kmax)
        assert rec["simulated"] in ("settled", "not settled", "diverged", "chattering")
    by_point = {(r["point"]["K"], r["point"]["k"]): r for r in serial_map.records}
    # the thesis' screen is certified and settles; a very stiff one is neither
    assert by_point[(40.0, 5.0)]["certified"] and by_point[(40.0, 5.0)]["simulated"] == "settled"
    assert by_point[(5.0, 3000.0)]["certified"] is False
    assert by_point[(5.0, 3000.0)]["simulated"] != "settled"
    # a certificate is sufficient: every certified point settles in the simulation
    assert serial_map.counts["certified but not settled"] == 0


def test_field_table_csv_and_figure(serial_map, tmp_path):
    cert = serial_map.field("certified")
    assert cert.shape == (2, 3)
    assert cert[1, 0] is True                                    # K = 40, k = 5
    rows = serial_map.table()
    assert list(rows[0])[:2] == ["K", "k"] and "kmax" in rows[0] and "simulated" in rows[0]
    text = serial_map.to_csv(tmp_path / "map.csv")
    parsed = list(csv.DictReader(io.StringIO((tmp_path / "map.csv").read_text())))
    assert text == (tmp_path / "map.csv").read_text() and len(parsed) == 6
    assert parsed[1]["certified"] == "True" and float(parsed[1]["K"]) == 40.0
    serial_map.to_parquet(tmp_path / "map.parquet")
    import pyarrow.parquet as pq

    assert pq.read_table(tmp_path / "map.parquet").num_rows == 6
    from forcekit.report import plot_map

    fig = plot_map(serial_map)
    assert len(fig.axes) == 4                       # two panels and their colour bars
    assert fig.axes[0].get_xlabel() == "K" and fig.axes[0].get_ylabel() == "k"
    assert fig.axes[0].get_yscale() == "linear"


def test_evaluate_point_reports_bad_parameters_as_errors(preset):
    from forcekit.studies._map_values import MAP_KINDS

    rec = evaluate_point("popov", MAP_KINDS["popov"][0], {"K": 0.0, "D": 0.0, "q3": 0.0}, preset)
    assert rec["status"] == "error" and rec["certified"] is None and "message" in rec


# --- executors -----------------------------------------------------------------------------

def _same(a, b):
    for ra, rb in zip(a.records, b.records):
        assert ra["key"] == rb["key"]
        for name in ("certified", "kmax", "slope", "simulated", "final_x3"):
            assert ra[name] == rb[name], name


def test_process_executor_matches_serial(popov_spec, serial_map):
    m = run_map(popov_spec, executor="process", workers=2, chunk_size=2)
    assert m.computed == 6
    _same(m, serial_map)


def test_dask_local_cluster_matches_serial(popov_spec, serial_map):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        m = run_map(popov_spec, executor=client, chunk_size=1)
    assert m.computed == 6
    _same(m, serial_map)


def test_unknown_executor(popov_spec):
    with pytest.raises(ParameterError, match="executor"):
        run_map(popov_spec, executor="threads")


# --- the store: interrupt and resume ----------------------------------------------------------

def test_interrupted_map_resumes_without_recomputing(popov_spec, serial_map, tmp_path):
    store = tmp_path / "map.jsonl"
    seen = []

    def stop_after_two(done):
        seen.append(done)
        if done >= 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_map(popov_spec, executor="serial", store=store, progress=stop_after_two)
    lines = store.read_text().splitlines()
    header, first = json.loads(lines[0]), [json.loads(x) for x in lines[1:]]
    assert header["forcekit_map"] == 1 and header["kind"] == "popov"
    finished = {r["key"]: r for r in first}
    assert len(finished) == 2

    resumed = run_map(popov_spec, executor="serial", store=store)
    assert resumed.reused == 2 and resumed.computed == 6 - 2
    # the finished points were read back, not recomputed (their timings are the stored ones)
    for rec in resumed.records:
        if rec["key"] in finished:
            assert rec == finished[rec["key"]]
    keys = [json.loads(x)["key"] for x in store.read_text().splitlines()[1:]]
    assert len(keys) == len(set(keys)) == 6
    _same(resumed, serial_map)
    # a third run has nothing left to do
    again = run_map(popov_spec, executor="serial", store=store)
    assert again.computed == 0 and again.reused == 6


def test_interrupted_process_map_resumes(popov_spec, tmp_path):
    store = tmp_path / "map.jsonl"

    def stop(done):
        if done >= 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_map(popov_spec, executor="process", workers=2, chunk_size=1, store=store, progress=stop)
    n_done = len(store.read_text().splitlines()) - 1
    assert 2 <= n_done < 6
    resumed = run_map(popov_spec, executor="serial", store=store)
    assert resumed.reused == n_done and resumed.computed == 6 - n_done


def test_truncated_last_line_is_dropped(popov_spec, serial_map, tmp_path):
    store = tmp_path / "map.jsonl"
    run_map(MapSpec("popov", {"K": [5.0, 40.0], "k": [5.0]}, {"duration": 3.0}, model=popov_spec.model),
            executor="serial", store=store)
    with open(store, "a") as f:
        f.write('{"key": "K=5.0;k=300.0", "point": {"K"')      # killed mid-write
    m = run_map(popov_spec, executor="serial", store=store)
    assert m.reused == 2 and m.computed == 4                     # the denser map reuses the two
    for line in store.read_text().splitlines():
        json.loads(line)


def test_store_of_another_map_is_refused(popov_spec, tmp_path):
    store = tmp_path / "map.jsonl"
    run_map(MapSpec("popov", {"K": [5.0]}, {"duration": 1.0, "R": 500.0}), executor="serial", store=store)
    with pytest.raises(ParameterError, match="another map"):
        run_map(popov_spec, executor="serial", store=store)
    # resume=False starts afresh
    m = run_map(MapSpec("popov", {"K": [5.0]}, {"duration": 1.0}), executor="serial", store=store,
                resume=False)
    assert m.computed == 1 and m.reused == 0


# --- a chapter-5 map: piecewise-quadratic certificates of (5.9) -------------------------------

def test_pwq_map_matches_the_direct_certificate(preset):
    from forcekit.analysis import certify, impedance_pwa

    spec = MapSpec("pwq", {"Kc": [0.02, 0.1], "k": [5.0, 2000.0]}, {"duration": 10.0}, model=preset)
    m = run_map(spec, executor="serial")
    assert m.computed == 4
    for rec in m.records:
        p = spec.parameters(rec["point"])
        cert = certify(impedance_pwa(preset, controller="pi", Kc=p["Kc"], K=p["K"], D=p["D"], k=p["k"],
                                     xc=p["xc"], xr=p["xr"], Ti=p["Ti"]), method="piecewise")
        assert rec["status"] == cert.status
        assert rec["certified"] is cert.certified
        assert rec["x_inf"] == pytest.approx((p["K"] * p["xr"] + p["k"] * p["xc"]) / (p["K"] + p["k"]))
    by_point = {(r["point"]["Kc"], r["point"]["k"]): r for r in m.records}
    # the thesis' worked example (sec. 5.4): certified, and the simulated loop settles at x_inf
    thesis = by_point[(0.02, 5.0)]
    assert thesis["certified"] is True and thesis["simulated"] == "settled"
    assert thesis["final_x3"] == pytest.approx(8.5, abs=0.05)
    # a very stiff surface: no certificate, and the sampled loop keeps bouncing
    assert by_point[(0.1, 2000.0)]["certified"] is False
    assert by_point[(0.1, 2000.0)]["simulated"] != "settled"
    assert m.counts["certified but not settled"] == 0
    from forcekit.report import plot_map

    fig = plot_map(m)
    assert [ax.get_xlabel() for ax in fig.axes[:2]] == ["Kc", "Kc"]   # the panels, then colour bars


def test_the_old_plot_spellings_warn_and_draw_through_the_report(serial_map):
    from forcekit import studies
    from forcekit.report import plot_map

    expected = [ax.get_xlabel() for ax in plot_map(serial_map).axes]
    with pytest.warns(DeprecationWarning, match=r"forcekit.report.plot_map"):
        fig = serial_map.plot()
    with pytest.warns(DeprecationWarning, match=r"forcekit.report.plot_map"):
        again = studies.plot_map(serial_map, title="a map")
    assert [ax.get_xlabel() for ax in fig.axes] == expected == [ax.get_xlabel() for ax in again.axes]
    assert again._suptitle.get_text() == "a map"


def test_a_pwq_chunk_simulated_in_one_batch_gives_the_records_of_single_points(preset, monkeypatch):
    """One batch for the gains, a second group for another k, a bad point: records as one by one."""
    from forcekit.simulation import _batch
    from forcekit.studies._map_points import evaluate_points
    from forcekit.studies._map_values import MAP_KINDS

    fixed = {**MAP_KINDS["pwq"][0], "duration": 2.0}
    points = [{"K": 5.0, "D": 1.0, "k": 5.0}, {"K": 12.0, "D": 0.3, "k": 5.0},
              {"K": 20.0, "D": 4.0, "k": 5.0}, {"K": 5.0, "D": 1.0, "k": 50.0},
              {"K": -1.0, "D": 1.0, "k": 5.0}]
    calls = []
    real = _batch.simulate_batch
    monkeypatch.setattr(_batch, "simulate_batch", lambda *a, **k: calls.append(1) or real(*a, **k))
    import forcekit.simulation as simulation
    monkeypatch.setattr(simulation, "simulate_batch", _batch.simulate_batch, raising=False)
    chunk = evaluate_points("pwq", fixed, points, preset)
    assert len(calls) == 2                           # the k = 5 gains in one batch, k = 50 alone
    single = [evaluate_points("pwq", fixed, [pt], preset)[0] for pt in points]
    timing = {"seconds", "solve_seconds"}
    for a, b in zip(chunk, single):
        assert list(a) == list(b)                    # same fields, in the same order
        assert {k: v for k, v in a.items() if k not in timing} == {k: v for k, v in b.items() if k not in timing}
    assert chunk[-1]["simulated"] == "error" and "sim_message" in chunk[-1]
    assert chunk[0]["simulated"] == "settled" and chunk[3]["final_x3"] is not None
