"""``forcekit identify``: JSON contract, model files, the thesis' preprocessing, bad input.

Everything runs in-process through Typer's runner (stdout and stderr apart) except one
case run as ``python -m forcekit.cli`` to cover the real entry point.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from scipy import signal
from typer.testing import CliRunner

import forcekit
from forcekit import ModelConversionWarning
from forcekit.cli import app
from forcekit.identification import ARMAX, IODataset, load_polynomial_model
from forcekit.models import irb2000_joint1, load_model

SRC = str(Path(forcekit.__file__).resolve().parents[1])
A_TRUE = np.array([1.0, -1.5, 0.7])
B_TRUE = np.array([0.0, 1.0, 0.5])


def data_dir() -> Path:
    env = os.environ.get("FORCEKIT_DATA")
    if env:
        return Path(env)
    return Path(forcekit.__file__).resolve().parents[2] / ".." / "shared" / "data"


def invoke(*args: str):
    return CliRunner().invoke(app, ["identify", *map(str, args)])


def ok_json(*args: str) -> dict:
    r = invoke(*args, "--json")
    assert r.exit_code == 0, r.stderr
    return json.loads(r.stdout)


def bad(*args: str, needle: str) -> str:
    r = invoke(*args)
    assert r.exit_code == 2, (r.stdout, r.stderr)
    assert r.stdout == ""
    assert needle in r.stderr, r.stderr
    assert r.stderr.startswith("error: ")
    return r.stderr


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("identify")
    rng = np.random.default_rng(11)
    N = 3000
    u = rng.standard_normal(N)
    y = signal.lfilter(B_TRUE, A_TRUE, u) + 0.05 * rng.standard_normal(N)
    t = np.arange(N) * 0.01
    f: dict[str, Path] = {}
    f["csv"] = tmp / "arx.csv"
    rows = (f"{a:.6f},{b:.17g},{c:.17g}" for a, b, c in zip(t, u, y))
    f["csv"].write_text("t,torque,angle\n" + "\n".join(rows))
    # an EMPS-like .mat: the input is a voltage, the force is gain * voltage
    f["mat"] = tmp / "drive.mat"
    scipy.io.savemat(f["mat"], {"t": t.reshape(-1, 1), "vir": (u / 4.0).reshape(-1, 1),
                                "qm": y.reshape(-1, 1), "gtau": np.array([[4.0]])})
    f["dat"] = tmp / "table.dat"
    np.savetxt(f["dat"], np.column_stack([y, u]))             # output first: columns swapped
    # the preset (4.7) under PRBS at 5 ms, as the thesis' experiment (Fig 4.3)
    model = irb2000_joint1()
    sysd = signal.cont2discrete((model.A, model.B.reshape(4, 1), model.C.reshape(1, 4),
                                 np.zeros((1, 1))), 0.005, method="zoh")
    up = np.repeat(0.6 * (2.0 * signal.max_len_seq(10)[0] - 1.0), 5)[:5000]
    _, yp, _ = signal.dlsim((*sysd[:4], 0.005), up)
    yp = yp[:, 0] + 1e-3 * np.random.default_rng(47).standard_normal(5000)
    f["prbs"] = tmp / "prbs.csv"
    IODataset(up, yp, 0.005, input_names=("tau",), output_names=("phi1",)).to_csv(f["prbs"])
    # bad files
    nan = y.copy()
    nan[1234] = np.nan
    f["nan"] = tmp / "nan.csv"
    f["nan"].write_text("torque,angle\n" + "\n".join(f"{b:.17g},{c:.17g}" for b, c in zip(u, nan)))
    f["const"] = tmp / "const.csv"
    f["const"].write_text("torque,angle\n" + "\n".join(f"1.0,{c:.17g}" for c in y))
    f["fake_mat"] = tmp / "fake.mat"
    f["fake_mat"].write_text("this is not a MATLAB file\n")
    f["fake_parquet"] = tmp / "fake.parquet"
    f["fake_parquet"].write_bytes(b"PAR1 but not really")
    f["binary_csv"] = tmp / "binary.csv"
    f["binary_csv"].write_bytes(bytes(range(256)))
    f["words_dat"] = tmp / "words.dat"
    f["words_dat"].write_text("torque angle\n1 2\n")
    f["unknown"] = tmp / "data.xlsx"
    f["unknown"].write_text("x")
    return f


# --- good runs -------------------------------------------------------------------------

def test_arx_json_recovers_the_coefficients_and_writes_the_model(files, tmp_path):
    out = tmp_path / "m" / "model.toml"      # --out DIR writes DIR/model.toml
    doc = ok_json(files["csv"], "--structure", "arx", "--orders", "2,2,1", "--input", "torque",
                  "--output", "angle", "--estimation", "0:2000", "--validation", "2000:3000",
                  "--out", out.parent)
    assert doc["structure"] == "arx" and doc["Ts"] == pytest.approx(0.01)   # Ts from the column t
    assert doc["orders"] == {"na": 2, "nb": 2, "nc": 0, "nk": 1}
    assert list(doc["params"]) == ["a1", "a2", "b1", "b2"]
    truth = {"a1": -1.5, "a2": 0.7, "b1": 1.0, "b2": 0.5}
    for name, p in doc["params"].items():
        assert isinstance(p["std"], float) and p["std"] > 0
        # equation-error noise is coloured here, so allow a bias beyond the std
        assert p["value"] == pytest.approx(truth[name], abs=0.05)
    assert doc["fit_on"] == "validation" and doc["samples"] == {"estimation": [0, 2000],
                                                                "validation": [2000, 3000]}
    assert doc["fit_percent"]["prediction"] > 90 and doc["fit_percent"]["simulation"] > 90
    assert doc["A"][0] == 1.0 and doc["B"][0] == 0.0 and doc["C"] == [1.0]
    model = load_polynomial_model(out)
    np.testing.assert_allclose(model.params_, [doc["params"][k]["value"] for k in truth])
    table = tomllib.loads(out.read_text())["model"]
    assert table["structure"] == "arx" and table["Ts"] == pytest.approx(0.01)


def test_mat_file_with_a_named_input_scale(files):
    """EMPS style: --input vir --input-scale gtau; the force is 4 vir, so B is as in the CSV."""
    doc = ok_json(files["mat"], "--structure", "arx", "--orders", "2,2,1", "--input", "vir",
                  "--input-scale", "gtau", "--output", "qm")
    ref = ok_json(files["csv"], "--structure", "arx", "--orders", "2,2,1", "--input", "torque",
                  "--output", "angle")
    for name in ("a1", "a2", "b1", "b2"):
        assert doc["params"][name]["value"] == pytest.approx(ref["params"][name]["value"], rel=1e-9)
    assert doc["input"] == "vir" and doc["output"] == "qm" and doc["fit_on"] == "estimation"
    numeric = ok_json(files["mat"], "--structure", "arx", "--orders", "2,2,1", "--input", "vir",
                      "--input-scale", "4", "--output", "qm")
    assert numeric["params"]["b1"]["value"] == pytest.approx(doc["params"]["b1"]["value"], rel=1e-12)


def test_text_table_columns_and_sample_time(files):
    doc = ok_json(files["dat"], "--structure", "arx", "--orders", "2,2,1", "--input", "1",
                  "--output", "0", "--Ts", "0.01")
    assert doc["params"]["a1"]["value"] == pytest.approx(-1.5, abs=0.05)
    bad(files["dat"], "--structure", "arx", needle="Ts")                  # no Ts, no time column


def test_thesis_preprocessing_matches_the_python_api(files, tmp_path):
    """Appendix B.1: 10 ms (decimate 2), dtrend twice, z(300:1400) / z(1401:2500), [4 2 2 1]."""
    out = tmp_path / "armax" / "model.toml"
    doc = ok_json(files["prbs"], "--structure", "armax", "--orders", "4,2,2,1", "--decimate", "2",
                  "--detrend", "linear", "--estimation", "299:1400", "--validation", "1400:2500",
                  "--out", out.parent)
    data = IODataset.from_csv(files["prbs"]).decimate(2).detrend("constant").detrend("linear")
    m = ARMAX(4, 2, 2, 1).fit(data.window(299, 1400))
    val = data.window(1400, 2500)
    assert doc["Ts"] == pytest.approx(0.01) and doc["input"] == "tau" and doc["output"] == "phi1"
    np.testing.assert_allclose([p["value"] for p in doc["params"].values()], m.params_, rtol=1e-9)
    assert doc["fit_percent"]["prediction"] == pytest.approx(m.fit_percent(val, "prediction"))
    assert doc["fit_percent"]["simulation"] == pytest.approx(m.fit_percent(val, "simulation"))
    assert doc["fit_percent"]["prediction"] >= 90
    assert doc["converged"] and doc["n_iter"] == m.n_iter_
    back = load_polynomial_model(out)
    assert isinstance(back, ARMAX) and back.orders == (4, 2, 2, 1) and back.Ts_ == pytest.approx(0.01)


def test_table_output(files):
    r = invoke(files["csv"], "--structure", "armax", "--orders", "2,2,1,1", "--input", "torque",
               "--output", "angle", "--validation", "2000:3000")
    assert r.exit_code == 0, r.stderr
    assert "c1" in r.stdout and "fit on validation data" in r.stdout


@pytest.mark.skipif(importlib.util.find_spec("forcekit.identification._greybox") is None,
                    reason="the grey-box estimator is not installed")
def test_two_mass_writes_a_joint_model_file(files, tmp_path):
    out = tmp_path / "joint" / "model.toml"
    doc = ok_json(files["prbs"], "--structure", "two-mass", "--estimation", "0:2500",
                  "--validation", "2500:5000", "--out", out.parent)
    assert doc["structure"] == "two-mass" and doc["Ts"] == pytest.approx(0.005)
    assert set(doc["params"]) >= {"J1", "J2", "k"}
    assert doc["params"]["J1"]["value"] == pytest.approx(1 / 700, rel=0.02)
    assert doc["fit_percent"]["simulation"] > 95
    joint = load_model(out)
    np.testing.assert_allclose(joint.theta, doc["theta"], rtol=1e-12)
    bad(files["prbs"], "--structure", "two-mass", "--orders", "4,2,2,1", needle="--orders")


def test_rigid_friction_is_wired_or_reported_unavailable(tmp_path):
    path = data_dir() / "emps" / "DATA_EMPS.mat"
    if not path.is_file():
        pytest.skip(f"measured data file {path} is not present")
    args = (path, "--structure", "rigid-friction", "--input", "vir", "--input-scale", "gtau",
            "--output", "qm")
    if importlib.util.find_spec("forcekit.identification._idim") is None:
        bad(*args, needle="structure 'rigid-friction' is not available")
        return
    out = tmp_path / "rigid" / "model.toml"
    doc = ok_json(*args, "--validation", "12000:24841", "--out", out.parent)
    table = tomllib.loads(out.read_text())["model"]
    assert table["structure"] == "rigid-friction"
    assert table["params"]["M"]["value"] == doc["params"]["M"]["value"]
    assert doc["structure"] == "rigid-friction" and doc["fit_on"] == "validation"
    # IDIM-LS on EMPS (Janot, Gautier & Brunot 2019): M ~ 95 kg, Fv ~ 203 N s/m, Fc ~ 20 N
    assert doc["params"]["M"]["value"] == pytest.approx(95, rel=0.05)
    assert doc["params"]["Fv"]["value"] == pytest.approx(203, rel=0.1)
    assert doc["params"]["Fc"]["value"] == pytest.approx(20, rel=0.15)
    assert doc["fit_percent"]["force"] > 85
    assert doc["fit_percent"]["prediction"] is None and doc["fit_percent"]["simulation"] is None


def test_robot_arm_as_a_separate_process():
    path = data_dir() / "daisy" / "robot_arm.dat"
    if not path.is_file():
        pytest.skip(f"measured data file {path} is not present")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (SRC, env.get("PYTHONPATH")) if p)
    r = subprocess.run([sys.executable, "-m", "forcekit.cli", "identify", str(path), "--structure",
                        "armax", "--orders", "8,8,2,1", "--Ts", "1", "--estimation", "0:512",
                        "--validation", "512:1024", "--json"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["fit_percent"]["simulation"] > 90 and doc["fit_percent"]["prediction"] > 99
    assert len(doc["params"]) == 18


# --- bad input: message on stderr, exit 2, nothing on stdout, --out untouched -----------------

def test_nan_sample_names_its_index(files, tmp_path):
    out = tmp_path / "never" / "model.toml"
    msg = bad(files["nan"], "--structure", "arx", "--input", "torque", "--output", "angle",
              "--Ts", "0.01", "--out", out.parent, needle="1234")
    assert "non-finite" in msg or "nan" in msg
    assert not out.parent.exists()        # not even the folder


def test_too_few_samples_for_the_orders(files):
    bad(files["csv"], "--structure", "armax", "--orders", "4,4,4,1", "--input", "torque",
        "--output", "angle", "--estimation", "0:10", needle="too few for orders [4, 4, 4, 1]")


def test_rank_deficient_regressor_gives_the_condition_number(files):
    bad(files["const"], "--structure", "arx", "--orders", "2,2,1", "--input", "torque",
        "--output", "angle", "--Ts", "0.01", needle="condition number")


@pytest.mark.parametrize("name, needle", [
    ("fake_mat", "not a MATLAB .mat file"),
    ("fake_parquet", "not a readable Parquet file"),
    ("binary_csv", "binary file"),
    ("words_dat", "is not a row of numbers"),
    ("unknown", "unknown data file type"),
])
def test_files_that_are_not_what_they_claim(files, name, needle):
    names = ("--input", "0", "--output", "1") if name == "words_dat" else \
        ("--input", "torque", "--output", "angle")
    bad(files[name], "--structure", "arx", *names, "--Ts", "0.01", needle=needle)


def test_bad_options(files, tmp_path):
    csv = files["csv"]
    io = ("--input", "torque", "--output", "angle")
    bad(tmp_path / "missing.csv", "--structure", "arx", *io, needle="no such data file")
    bad(csv, "--structure", "oe", *io, needle="--structure = 'oe'")
    bad(csv, "--structure", "arx", "--orders", "4,x,1", *io, needle="--orders = '4,x,1'")
    bad(csv, "--structure", "arx", "--orders", "4,4,2,1", *io, needle="no C polynomial")
    bad(csv, "--structure", "armax", "--orders", "4,4,1", *io, needle="na,nb,nc,nk")
    bad(csv, "--structure", "armax", "--orders", "4,-1,1,1", *io, needle="ARMAX.nb")
    bad(csv, "--structure", "arx", *io, "--estimation", "100", needle="START:STOP")
    bad(csv, "--structure", "arx", *io, "--validation", "2000:9000", needle="STOP <= N = 3000")
    bad(csv, "--structure", "arx", *io, "--detrend", "quadratic", needle="--detrend")
    bad(csv, "--structure", "arx", *io, "--decimate", "0", needle="--decimate")
    bad(csv, "--structure", "arx", *io, "--Ts", "-1", needle="--Ts")
    bad(csv, "--structure", "arx", *io, "--input-scale", "gain", needle="needs a .mat file")
    bad(csv, "--structure", "arx", "--input", "force", "--output", "angle", needle="'force'")
    bad(files["mat"], "--structure", "arx", "--input", "vir", needle="--input and --output")
    bad(files["mat"], "--structure", "arx", "--input", "vir", "--output", "qm",
        "--input-scale", "gtx", needle="no variable 'gtx'")
    bad(files["dat"], "--structure", "arx", "--input", "torque", "--Ts", "1",
        needle="0-based column index")


# --- every file `identify --out` writes flows into `design --model` and `simulate` ---------

FLOW_STRUCTURES = ("arx", "armax", "two-mass", "rigid-friction")
WAY_FORWARD = "forcekit identify DATA --structure two-mass"


@pytest.fixture(scope="module")
def identified(tmp_path_factory) -> dict[str, Path]:
    """One model file per structure, from synthetic data (fast: no measured files)."""
    from forcekit.identification import (RigidJointModel, open_loop_response,
                                         simulate_rigid_closed_loop, thesis_prbs)

    tmp = tmp_path_factory.mktemp("flow")
    joint = open_loop_response(irb2000_joint1(), thesis_prbs(seed=1), noise_std=5e-4)
    joint.to_csv(tmp / "joint.csv")
    # a rigid joint with friction under position control (as the EMPS drive), 1 kHz
    Ts, N = 1e-3, 12000
    t = np.arange(N) * Ts
    v = 0.12 * np.sign(np.sin(2 * np.pi * t / 3)) * (np.abs(np.sin(2 * np.pi * t / 3)) > 0.2)
    q = np.cumsum(np.convolve(v, np.ones(150) / 150, mode="same")) * Ts
    sim = simulate_rigid_closed_loop(RigidJointModel.symmetric(M=90.0, Fv=180.0, Fc=18.0),
                                     q, Ts, kp=160.18, kv=243.45, gtau=35.15)
    IODataset(sim.force, sim.q, Ts, input_names=("force",), output_names=("qm",)).to_csv(tmp / "rigid.csv")
    files = {}
    for structure in FLOW_STRUCTURES:
        data = tmp / ("rigid.csv" if structure == "rigid-friction" else "joint.csv")
        out = tmp / f"{structure}.toml"
        r = invoke(data, "--structure", structure, "--out", out, "--json")
        assert r.exit_code == 0, r.stderr
        scenario = tmp / f"use-{structure}.toml"
        scenario.write_text(f'[scenario]\nname = "use-{structure}"\ntitle = "a user\'s joint"\n'
                            f'source = "identified"\nduration = 1.0\n[model]\nfile = "{out.name}"\n'
                            '[reference]\nvalue = 1.0\n[controller]\ntype = "impedance"\nK = 5.0\n'
                            'D = 1.0\nKc = 0.02\nTi = 2.0\nTs = 0.005\ntorque_limit = 0.6\n')
        files[structure] = out
        files[f"scenario:{structure}"] = scenario
    return files


def accepted_or_refused(r) -> str:
    """'accepted', or 'refused' with exit 2 and the way forward; anything else fails."""
    if r.exit_code == 0:
        return "accepted"
    assert r.exit_code == 2, (r.exit_code, r.stdout, r.stderr, r.exception)
    assert r.stderr.startswith("error: ") and WAY_FORWARD in r.stderr, r.stderr
    return "refused"


@pytest.mark.parametrize("structure", FLOW_STRUCTURES)
def test_identified_model_flows_into_design_and_simulate(identified, structure):
    model = identified[structure]
    design = CliRunner().invoke(app, ["design", "impedance", "--weight-K", "40", "--weight-D", "1", "--model",
                                      str(model), "--json"])
    verdict = accepted_or_refused(design)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = CliRunner().invoke(app, ["simulate", str(identified[f"scenario:{structure}"]), "--json"])
    # the same file gets the same answer from every command that takes a model
    assert accepted_or_refused(run) == verdict
    converted = [w for w in caught if issubclass(w.category, ModelConversionWarning)]
    if structure in ("arx", "armax") and verdict == "accepted":   # said, not silent
        assert converted and "residual" in str(converted[0].message)
    else:
        assert not converted
    if verdict == "accepted":
        doc = json.loads(design.stdout)
        runs = json.loads(run.stdout)["runs"]
        assert runs and np.isfinite(runs[0]["final"]["x1"])
        if structure in ("arx", "armax"):      # no silent approximation: the residual is shown
            fit = doc["model_fit"]
            assert 0 <= fit["residual"] <= 0.10 and fit["Ts"] == pytest.approx(0.005)
            assert "two-mass fit" in doc["model"]
        else:
            assert doc["model_fit"] is None
    if structure == "rigid-friction":
        assert verdict == "refused" and "no spring" in design.stderr
    if structure == "two-mass":
        assert verdict == "accepted"


def test_arx_of_the_joint_is_accepted_with_its_fit(identified):
    # ARX [4 4 0 1] at the 5 ms of the data holds the three zeros of the sampled joint
    # (4.5): a two-mass joint reproduces it; [4 2 2 1] (one zero) cannot hold the antiresonance
    r = CliRunner().invoke(app, ["design", "impedance", "--weight-K", "40", "--weight-D", "1", "--model",
                                 str(identified["arx"])])
    assert r.exit_code == 0, r.stderr
    assert "model fit" in r.stdout and "% RMS" in r.stdout
    r = CliRunner().invoke(app, ["design", "impedance", "--weight-K", "40", "--weight-D", "1", "--model",
                                 str(identified["armax"])])
    assert r.exit_code == 2 and "residual" in r.stderr and WAY_FORWARD in r.stderr


def test_identify_says_what_a_two_mass_consumer_will_make_of_a_polynomial_file(identified, tmp_path):
    data = identified["arx"].parent / "joint.csv"
    r = invoke(data, "--structure", "arx", "--out", tmp_path / "arx.toml")
    assert r.exit_code == 0, r.stderr
    assert "as a two-mass joint" in r.stdout and "fitted by (4.4)-(4.6)" in r.stdout
    r = invoke(data, "--structure", "armax", "--out", tmp_path / "armax.toml")
    assert r.exit_code == 0, r.stderr
    assert "refused" in r.stdout and "--structure two-mass" in r.stdout
