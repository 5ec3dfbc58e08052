"""Safe-gain maps: robust certificates of (K, D) over a box of walls, beside the simulated law."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from forcekit import ParameterError
from forcekit import analysis
from forcekit.analysis import impedance_contact_loop
from forcekit.cli import app
from forcekit.studies import (MapSpec, SAFE_GAIN_OUTCOMES, run_map, safe_gain_counts, safe_gain_figure,
                              safe_gain_spec)

K_RANGE = (1.0, 10.0)      # certified at the worked example (not so [1, 500])
# (5.9)'s worked example is the middle point (K = 5, D = 1); a stiff, barely damped and a
# soft, heavily damped law around it
STIFFNESS, DAMPING = (1.0, 5.0, 50.0), (0.2, 1.0, 5.0)
LAW = dict(Kc=0.02, Ti=2.0, xc=7.0, xr=10.0)


class Interrupt(Exception):
    """Stands in for Ctrl-C in the resume test."""


@pytest.fixture(scope="module")
def pi_spec(preset):
    return safe_gain_spec("pi", K_RANGE, STIFFNESS, DAMPING, model=preset, duration=10.0, refine=0, **LAW)


@pytest.fixture(scope="module")
def pi_map(pi_spec):
    return run_map(pi_spec, executor="serial")


def _loop(preset, K, D):
    return impedance_contact_loop(preset, controller="pi", Kc=LAW["Kc"], K=K, D=D, xc=LAW["xc"], xr=LAW["xr"],
                                  Ti=LAW["Ti"])


# --- the spec ------------------------------------------------------------------------------

def test_spec_axes_defaults_and_validation(pi_spec, preset):
    assert pi_spec.shape == (3, 3) and list(pi_spec.axes) == ["K", "D"]
    assert pi_spec.fixed["kmin"] == 1.0 and pi_spec.fixed["kmax"] == 10.0
    assert "R" not in pi_spec.fixed and "observer" not in pi_spec.fixed   # another law's parameters
    assert safe_gain_spec("p", K_RANGE, [1.0], [1.0]).fixed.get("Ti") is None
    # 2 and 2.0 refinements are one map: the store's fingerprint does not tell them apart
    assert (safe_gain_spec("pi", K_RANGE, [1.0], [1.0], refine=2.0).fingerprint()
            == safe_gain_spec("pi", K_RANGE, [1.0], [1.0]).fingerprint())
    assert (safe_gain_spec("pi", K_RANGE, [1.0], [1.0]).fingerprint()
            != safe_gain_spec("pi", (1.0, 400.0), [1.0], [1.0]).fingerprint())
    for kwargs, match in (({"controller": "pd"}, "controller"), ({"k_range": (5.0, 1.0)}, "k_range"),
                          ({"k_range": (0.0, 1.0)}, "k_range"), ({"damping_range": (-1.0, 1.0)}, "damping_range"),
                          ({"stiffness": [0.0, 1.0]}, "K"), ({"damping": [-0.5]}, "D"),
                          ({"refine": 1.5}, "refine"), ({"Ti": 0.0}, "Ti"), ({"method": "sos"}, "method")):
        args = {"controller": "pi", "k_range": K_RANGE, "stiffness": [1.0], "damping": [1.0], **kwargs}
        with pytest.raises(ParameterError, match=match):
            safe_gain_spec(**args)
    with pytest.raises(ParameterError, match="axis 'k'"):
        MapSpec("safe-gains", {"k": [1.0, 2.0]})


# --- the records -----------------------------------------------------------------------------

def test_statuses_match_the_direct_certificates(pi_map, preset):
    assert pi_map.computed == 9 and pi_map.reused == 0
    for rec in pi_map.records:
        K, D = rec["point"]["K"], rec["point"]["D"]
        loop = _loop(preset, K, D)
        direct = analysis.certify_robust(loop, K_RANGE, (0.0, 0.0), refine=0)
        assert rec["status"] == str(direct.status)
        assert rec["certified"] is (bool(direct.certified) and str(direct.status) == "certified")
        assert rec["simulated"] in SAFE_GAIN_OUTCOMES
        assert rec["certificate_seconds"] > 0
        # the runs: the walls kmin, sqrt(kmin kmax) and kmax; the point's outcome is the worst
        assert [r["k"] for r in rec["runs"]] == pytest.approx([1.0, math.sqrt(10.0), 10.0])
        assert rec["simulated"] == max((r["simulated"] for r in rec["runs"]), key=SAFE_GAIN_OUTCOMES.index)
        # a wall of the box for which the loop in contact is not Hurwitz is never certified
        if any(np.linalg.eigvals(loop.contact_matrix(k)).real.max() >= 0 for k in K_RANGE):
            assert rec["certified"] is not True
    by_point = {(r["point"]["K"], r["point"]["D"]): r for r in pi_map.records}
    # the worked example of sec. 5.4 (certified at k = 5 in the thesis) holds for the whole range
    assert by_point[(5.0, 1.0)]["certified"] is True
    for run in by_point[(5.0, 1.0)]["runs"]:          # and its runs settle at x_inf of (5.6)
        assert run["simulated"] == "converged"
        assert run["final_x3"] == pytest.approx((5.0 * 10.0 + run["k"] * 7.0) / (5.0 + run["k"]), abs=0.02)
    counts = safe_gain_counts(pi_map)
    assert counts["certified but diverged"] == 0
    assert sum(v for k, v in counts.items() if k != "certified but diverged") == 9


def test_table_and_csv(pi_map, tmp_path):
    rows = pi_map.table()
    assert list(rows[0])[:2] == ["K", "D"] and {"certified", "status", "simulated", "reason"} <= set(rows[0])
    pi_map.to_csv(tmp_path / "map.csv")
    assert len((tmp_path / "map.csv").read_text().splitlines()) == 10


def test_figure_data(pi_map):
    fig = safe_gain_figure(pi_map, design_point=(5.0, 1.0))
    assert fig.kind == "safe-gains"
    data = fig.data
    assert data["stiffness"] == list(STIFFNESS) and data["damping"] == list(DAMPING)
    # rows are D, columns K, each cell that point's certificate and outcome
    for rec in pi_map.records:
        i, j = STIFFNESS.index(rec["point"]["K"]), DAMPING.index(rec["point"]["D"])
        label = {True: "certified", False: "not certified"}.get(rec["certified"], "trouble")
        assert data["certificate"][j][i] == label
        assert data["simulated"][j][i] == rec["simulated"]
    assert data["design_point"] == [5.0, 1.0] and "k in [1, 10]" in data["title"]
    from forcekit.report import draw_figure

    drawn = draw_figure(fig)
    ax = drawn.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"      # geometric axes
    assert ax.get_xlabel().startswith("desired stiffness K")
    hatched = [p for p in ax.patches if p.get_hatch()]
    assert len(hatched) == sum(1 for r in pi_map.records if r["certified"] is True)


def test_observer_law_point(preset):
    spec = safe_gain_spec("observer", (1.0, 500.0), [40.0], [1.0], model=preset, duration=5.0, refine=0)
    rec = run_map(spec, executor="serial").records[0]
    from forcekit.analysis import observer_contact_loop
    from forcekit.control import butterworth_observer, lqr_design

    fb = lqr_design(preset, 40.0, 1.0, 1000.0)
    loop = observer_contact_loop(preset, fb, butterworth_observer(preset, 110.0), xc=7.0, xr=10.0)
    direct = analysis.certify_robust(loop, (1.0, 500.0), refine=0)
    assert rec["status"] == str(direct.status)
    assert rec["simulated"] in SAFE_GAIN_OUTCOMES and len(rec["runs"]) == 3


# --- resume -------------------------------------------------------------------------------------

def test_interrupted_map_resumes_the_rest_only(pi_spec, pi_map, tmp_path):
    store = tmp_path / "safe.jsonl"

    def stop_after_four(done):
        if done >= 4:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_map(pi_spec, executor="serial", store=store, progress=stop_after_four)
    lines = store.read_text().splitlines()
    assert json.loads(lines[0])["kind"] == "safe-gains" and len(lines) == 1 + 4
    finished = {json.loads(x)["key"]: json.loads(x) for x in lines[1:]}
    resumed = run_map(pi_spec, executor="serial", store=store)
    assert resumed.reused == 4 and resumed.computed == 5
    for rec, fresh in zip(resumed.records, pi_map.records):
        if rec["key"] in finished:
            assert rec == finished[rec["key"]]           # read back, not recomputed
        for name in ("status", "certified", "simulated"):
            assert rec[name] == fresh[name]
    # a store of another box of walls is refused, not mixed in
    other = safe_gain_spec("pi", (1.0, 100.0), STIFFNESS, DAMPING, model=pi_spec.model, duration=10.0,
                           refine=0, **LAW)
    with pytest.raises(ParameterError, match="another map"):
        run_map(other, executor="serial", store=store)


# --- the command line ---------------------------------------------------------------------------

def invoke(*args: str):
    return CliRunner().invoke(app, ["map", "safe-gains", *args])


_GOOD_FLAGS = {"--controller": ["p"], "--k-range": ["1", "10"], "--stiffness-grid": ["1,5"],
               "--damping-grid": ["1"], "--duration": ["5"], "--executor": ["serial"], "--refine": ["0"]}
_GOOD = tuple(x for flag, values in _GOOD_FLAGS.items() for x in (flag, *values))


def _with(flag: str, *values: str) -> list[str]:
    """The good command line with ``flag`` given ``values`` (replaced, or added)."""
    flags = {**_GOOD_FLAGS, flag: list(values)}
    return [x for f, vs in flags.items() for x in (f, *vs)]


def test_cli_runs_resumes_and_writes(tmp_path):
    store = tmp_path / "sg.jsonl"
    r = invoke(*_GOOD, "--store", str(store), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["points"] == 2 and doc["computed"] == 2 and doc["reused"] == 0
    assert sum(v for k, v in doc["counts"].items() if k != "certified but diverged") == 2
    again = json.loads(invoke(*_GOOD, "--store", str(store), "--json").stdout)
    assert again["computed"] == 0 and again["reused"] == 2 and again["counts"] == doc["counts"]
    out = tmp_path / "out"
    r = invoke(*_GOOD, "--out", str(out))
    assert r.exit_code == 0, r.stderr
    assert (out / "safe-gains.png").read_bytes()[:4] == b"\x89PNG"
    assert len((out / "safe-gains.csv").read_text().splitlines()) == 3
    assert (out / "safe-gains.jsonl").exists()


@pytest.mark.parametrize("args, text", [
    (("--controller", "pd"), "--controller"),
    (("--k-range", "50", "1"), "--k-range"),
    (("--k-range", "0", "1"), "--k-range"),
    (("--damping-range", "2", "1"), "--damping-range"),
    (("--stiffness-grid", "a"), "--stiffness-grid"),
    (("--stiffness-grid", "0,5"), "--stiffness-grid"),
    (("--damping-grid", "1:2"), "--damping-grid"),
    (("--Ti", "2"), "--Ti"),                         # P control has no integral time
    (("--observer", "110"), "--observer"),           # nor an observer
    (("--workers", "0"), "--workers"),
    (("--executor", "threads"), "--executor"),
    (("--refine", "-1"), "--refine"),
    (("--solver", "NOSUCH"), "NOSUCH"),
])
def test_cli_bad_input_exits_2(args, text):
    r = invoke(*_with(*args))
    assert r.exit_code == 2
    assert text in r.stderr and r.stdout == ""


def test_cli_refuses_a_file_that_is_no_store(tmp_path):
    notes = tmp_path / "notes.txt"
    notes.write_text("my notes\n")
    r = invoke(*_GOOD, "--store", str(notes))
    assert r.exit_code == 2 and "not a forcekit map store" in r.stderr
    assert notes.read_text() == "my notes\n"
    r = invoke(*_GOOD[:2])                            # no --k-range
    assert r.exit_code == 2 and "--k-range" in r.stderr


def test_map_kind_command_is_unchanged(tmp_path):
    """``forcekit map KIND`` still takes its kind and flags (only ``safe-gains`` is handed on)."""
    r = CliRunner().invoke(app, ["map", "nyquist", "--stiffness", "1,2", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "KIND = 'nyquist'" in r.stderr
    r = CliRunner().invoke(app, ["map", "--help"])
    assert r.exit_code == 0 and "safe-gains" in r.stdout
