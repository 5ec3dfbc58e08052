"""``forcekit certify`` (pwq, popov, separation) and ``forcekit map``: JSON contracts, exit statuses.

A few cases run as separate processes (started together); the rest in-process
through Typer's runner (the same app, stdout and stderr apart).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import forcekit
from forcekit.cli import app

SRC = str(Path(forcekit.__file__).resolve().parents[1])
THESIS_PI = ["--controller", "pi", "--Kc", "0.02", "--Ti", "2", "--stiffness", "5", "--damping", "1", "--wall-stiffness", "5",
             "--xc", "7", "--xr", "10"]
SUBPROCESS = {
    "pwq": ["certify", "pwq", *THESIS_PI, "--json"],
    "popov": ["certify", "popov", "--weight-K", "40", "--weight-D", "1", "--weight-R", "1000", "--json"],
    "bad-solver": ["certify", "popov", "--weight-K", "40", "--weight-D", "1", "--solver", "NO_SUCH", "--json"],
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (SRC, env.get("PYTHONPATH")) if p)
    env["COLUMNS"] = "160"
    return env


@pytest.fixture(scope="module")
def runs():
    procs = {name: subprocess.Popen([sys.executable, "-m", "forcekit.cli", *args], env=_env(),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for name, args in SUBPROCESS.items()}
    done = {}
    for name, p in procs.items():
        out, err = p.communicate(timeout=300)
        done[name] = subprocess.CompletedProcess(p.args, p.returncode, out, err)
    return done


def invoke(*args: str):
    r = CliRunner().invoke(app, list(args))
    return r


def ok_json(r) -> dict:
    code = getattr(r, "returncode", getattr(r, "exit_code", None))
    assert code == 0, r.stderr
    return json.loads(r.stdout)


# --- certify popov -------------------------------------------------------------------------

def test_popov_json_contract_and_thesis_numbers(runs):
    doc = ok_json(runs["popov"])
    assert {"kmax", "multiplier", "slope", "c", "circle_kmax"} <= doc.keys()
    # sec. 6.3: c = 0.005, slope c k = 0.025, kmax far above it (Fig 6.2)
    assert doc["c"] == pytest.approx(0.005, rel=0.01)
    assert doc["slope"] == pytest.approx(0.025, rel=0.01)
    assert doc["slope"] / doc["kmax"] <= 0.1
    assert doc["kmax_lmi"] == pytest.approx(doc["kmax"], rel=0.01)
    assert 0 < doc["circle_kmax"] < doc["kmax"] and doc["multiplier"] > 0
    assert doc["certified"] is True and doc["status"] == "optimal"


def test_popov_table_and_plot(tmp_path):
    r = invoke("certify", "popov", "--weight-K", "40", "--weight-D", "1", "--plot", str(tmp_path / "popov.png"))
    assert r.exit_code == 0, r.stderr
    assert "kmax" in r.stdout and "circle-criterion limit (Nm/rad)" in r.stdout
    assert (tmp_path / "popov.png").read_bytes()[:4] == b"\x89PNG"


def test_popov_not_certified_exits_1():
    r = invoke("certify", "popov", "--weight-K", "40", "--weight-D", "1", "--wall-stiffness", "1000", "--json")
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["certified"] is False and doc["slope"] > doc["kmax"]


def test_unknown_solver_exits_2_naming_the_installed(runs):
    r = runs["bad-solver"]
    assert r.returncode == 2 and r.stdout == ""
    assert "NO_SUCH" in r.stderr and "CLARABEL" in r.stderr and r.stderr.startswith("error:")


def test_solver_that_cannot_do_sdps_exits_2():
    r = invoke("certify", "popov", "--weight-K", "40", "--weight-D", "1", "--solver", "HIGHS")
    assert r.exit_code == 2 and "semidefinite" in r.stderr and "CLARABEL" in r.stderr


def test_popov_solver_failure_is_numerical_trouble(monkeypatch):
    import cvxpy

    def fail(self, *args, **kwargs):
        raise cvxpy.error.SolverError("simulated breakdown")

    monkeypatch.setattr(cvxpy.Problem, "solve", fail)
    r = invoke("certify", "popov", "--weight-K", "40", "--weight-D", "1", "--json")
    doc = json.loads(r.stdout)
    assert r.exit_code == 1
    assert doc["status"] == "numerical trouble" and doc["kmax_lmi"] is None and doc["certified"] is False


@pytest.mark.parametrize("args, text", [
    (["--weight-K", "0", "--weight-D", "1"], "--weight-K"),
    (["--weight-K", "40", "--weight-D", "1", "--weight-R", "-1"], "--weight-R = -1"),
    (["--weight-K", "40", "--weight-D", "1", "--wall-stiffness", "0"], "--wall-stiffness = 0"),
    (["--weight-K", "40", "--weight-D", "1", "--model", "/nonexistent/joint.toml"], "model"),
])
def test_popov_bad_input_exits_2(args, text):
    r = invoke("certify", "popov", *args, "--json")
    assert r.exit_code == 2 and r.stdout == "" and text in r.stderr


# --- certify separation ------------------------------------------------------------------------

def test_separation_json():
    r = invoke("certify", "separation", "--weight-K", "40", "--weight-D", "1", "--weight-R", "1000", "--json")
    doc = ok_json(r)
    assert doc["positive_definite"] is True and doc["verified"] is True
    assert doc["margin_P"] > doc["threshold"] and doc["margin_Q"] > doc["threshold"]
    assert set(doc["residuals"]) == {"lyapunov", "riccati", "extended"}
    assert doc["observer"] == {"method": "butterworth", "radius": 110.0}
    np.testing.assert_allclose([np.hypot(*p) for p in doc["observer_poles"]], 110.0, rtol=1e-9)


def test_separation_table_and_bad_observer():
    r = invoke("certify", "separation", "--weight-K", "40", "--weight-D", "1", "--observer", "kalman:1e-2,5e-11")
    assert r.exit_code == 0, r.stderr and "margin_P" in r.stdout
    r = invoke("certify", "separation", "--weight-K", "40", "--weight-D", "1", "--observer", "luenberger:3", "--json")
    assert r.exit_code == 2 and "luenberger" in r.stderr


# --- certify pwq ----------------------------------------------------------------------------------

def test_pwq_json_contract_and_thesis_matrices(runs):
    doc = ok_json(runs["pwq"])
    assert {"status", "method", "cells", "verified", "solve_seconds"} <= doc.keys()
    assert doc["method"] == "piecewise"
    assert isinstance(doc["solve_seconds"], float) and doc["solve_seconds"] > 0
    assert isinstance(doc["verified"], dict)
    rows = [cell["A"][1] for cell in doc["cells"]]
    # sec. 5.4: row 2 of A1 and A2 of the worked example
    for printed in ([-11546, -22, 11476, 2, 7], [-11546, -22, 11406, 2, 7]):
        assert any(np.allclose(r, printed, rtol=0, atol=1e-9) for r in rows)
    a = [cell["a"] for cell in doc["cells"]]
    assert any(np.allclose(v, [0, 105, 0, 0, 7.5], atol=1e-9) for v in a)
    assert any(np.allclose(v, 0.0, atol=1e-12) for v in a)


def test_pwq_quadratic_and_p_control():
    r = invoke("certify", "pwq", "--controller", "p", "--Kc", "0.02", "--stiffness", "5", "--damping", "1", "--wall-stiffness", "5",
               "--xc", "7", "--xr", "10", "--method", "quadratic", "--json")
    assert r.exit_code in (0, 1), r.stderr
    doc = json.loads(r.stdout)
    assert doc["method"] == "quadratic" and len(doc["cells"]) >= 2
    assert all(len(cell["A"]) == 4 for cell in doc["cells"])


def test_pwq_decay_rate_and_its_search():
    # The contact cell holds the equilibrium in its interior; its slowest eigenvalue
    # -0.530 bounds any certified rate by 2 x 0.530 = 1.06 1/s.
    doc = ok_json(invoke("certify", "pwq", *THESIS_PI, "--decay-rate", "0.5", "--json"))
    assert doc["status"] == "certified" and doc["decay_rate"] == 0.5
    assert doc["verified"]["decay_rate"] == 0.5
    r = invoke("certify", "pwq", *THESIS_PI, "--decay-rate", "1.1", "--json")
    assert r.exit_code == 1 and json.loads(r.stdout)["status"] == "not certified"
    doc = ok_json(invoke("certify", "pwq", *THESIS_PI, "--max-decay-rate", "--json"))
    search = doc["decay_rate_search"]
    assert 1.0 <= search["alpha"] < search["alpha_failed"] <= 1.061
    assert doc["decay_rate"] == search["alpha"] and doc["status"] == "certified"
    r = invoke("certify", "pwq", *THESIS_PI, "--max-decay-rate")
    assert r.exit_code == 0 and "largest certified decay rate" in r.stdout


@pytest.mark.parametrize("args, text", [
    (THESIS_PI[:4] + THESIS_PI[6:], "--Ti"),                                   # PI without Ti
    (["--controller", "pid", *THESIS_PI[2:]], "--controller"),
    (["--controller", "p", *THESIS_PI[2:]], "--Ti"),                            # P with a Ti
    ([*THESIS_PI, "--method", "global"], "--method"),
    ([*THESIS_PI, "--solver", "NO_SUCH"], "CLARABEL"),
    ([*THESIS_PI, "--system", "x.toml"], "--system"),
    (["--system", "/nonexistent/system.toml"], "system"),
    ([*THESIS_PI[:-2]], "--xr"),
    ([*THESIS_PI, "--decay-rate", "-1"], "decay_rate"),
    ([*THESIS_PI, "--decay-rate", "0.5", "--max-decay-rate"], "--max-decay-rate"),
])
def test_pwq_bad_input_exits_2(args, text):
    r = invoke("certify", "pwq", *args, "--json")
    assert r.exit_code == 2, r.stdout
    assert r.stdout == "" and text in r.stderr and r.stderr.startswith("error:")


# --- map ---------------------------------------------------------------------------------------------

def test_map_popov_writes_figure_table_and_resumes(tmp_path):
    args = ["map", "popov", "--weight-K", "5,40", "--wall-stiffness", "5,3000", "--duration", "2",
            "--out", str(tmp_path), "--executor", "serial", "--json"]
    r = invoke(*args)
    doc = ok_json(r)
    assert doc["points"] == 4 and doc["computed"] == 4 and doc["reused"] == 0
    assert (tmp_path / "map.png").read_bytes()[:4] == b"\x89PNG"
    lines = (tmp_path / "map.csv").read_text().splitlines()
    assert lines[0].startswith("K,k,certified") and len(lines) == 5
    assert len((tmp_path / "map.jsonl").read_text().splitlines()) == 5
    refused = invoke(*args)             # a finished map's files are replaced only when asked
    assert refused.exit_code == 2 and "--overwrite" in refused.stderr
    again = ok_json(invoke(*args, "--overwrite"))
    assert again["computed"] == 0 and again["reused"] == 4
    fresh = ok_json(invoke(*args, "--no-resume", "--overwrite"))
    assert fresh["computed"] == 4


@pytest.mark.parametrize("args, text", [
    (["popov", "--weight-K", "5"], "no axis"),
    (["popov", "--weight-K", "5,40", "--Kc", "0.02"], "--Kc"),
    (["popov", "--weight-K", "1:2"], "--weight-K"),
    (["nyquist", "--weight-K", "5,40"], "KIND"),
    (["popov", "--weight-K", "5,40", "--executor", "threads"], "--executor"),
    (["popov", "--weight-K", "5,40", "--solver", "NO_SUCH"], "CLARABEL"),
    (["popov", "--weight-K", "5,40", "--controller", "pi"], "--controller"),
    (["pwq", "--stiffness", "1,2", "--damping", "1,2", "--wall-stiffness", "1,2"], "at most two"),
])
def test_map_bad_input_exits_2(args, text, tmp_path):
    r = invoke("map", *args, "--out", str(tmp_path / "out"))
    assert r.exit_code == 2 and text in r.stderr, r.stderr


@pytest.mark.slow
def test_map_through_a_local_dask_cluster(tmp_path):
    r = invoke("map", "popov", "--weight-K", "5,40", "--wall-stiffness", "5,3000", "--duration", "2",
               "--out", str(tmp_path), "--executor", "dask", "--workers", "2", "--json")
    doc = ok_json(r)
    assert doc["computed"] == 4


SYSTEM_TOML = """
[system]
description = "two cells split by x1 = 1, the vector field continuous across it"
state_names = ["x1", "x2"]
hyperplanes = [[1.0, 0.0, -1.0]]

[[system.cells]]
label = "left"
signs = [-1]
A = [[-1.0, 1.0], [-1.0, -1.0]]

[[system.cells]]
label = "right"
signs = [1]
A = [[-2.0, 1.0], [-1.0, -1.0]]
a = [1.0, 0.0]
"""


def test_pwq_user_system_file(tmp_path):
    path = tmp_path / "system.toml"
    path.write_text(SYSTEM_TOML)
    for method in ("quadratic", "piecewise"):
        r = invoke("certify", "pwq", "--system", str(path), "--method", method, "--json")
        doc = ok_json(r)
        assert doc["status"] == "certified" and doc["method"] == method
        assert doc["verified"]["passed"] is True
        labels = [c["label"] for c in doc["cells"]]
        assert labels[:2] == ["left", "right"] or set(labels) >= {"left", "right"}
        right = [c for c in doc["cells"] if c["label"] == "right"][0]
        assert right["A"] == [[-2.0, 1.0], [-1.0, -1.0]] and right["a"] == [1.0, 0.0]


def test_pwq_user_system_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SYSTEM_TOML.replace("A = [[-2.0, 1.0], [-1.0, -1.0]]", "A = [[-2.0, 1.0]]"))
    r = invoke("certify", "pwq", "--system", str(bad), "--json")
    assert r.exit_code == 2 and "cells[1].A" in r.stderr
    r = invoke("certify", "pwq", "--system", str(tmp_path / "missing.toml"), "--json")
    assert r.exit_code == 2 and "missing.toml" in r.stderr


def test_map_pwq_table(tmp_path):
    r = invoke("map", "pwq", "--controller", "pi", "--Kc", "0.02", "--Ti", "2", "--stiffness", "2,5", "--damping", "1",
               "--wall-stiffness", "5", "--xc", "7", "--xr", "10", "--duration", "5", "--out", str(tmp_path),
               "--executor", "serial", "--json")
    doc = ok_json(r)
    assert doc["points"] == 2 and doc["counts"]["certified / settled"] + doc["counts"].get(
        "certified / not settled", 0) == 2
    header = (tmp_path / "map.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["K", "certified", "status"]


def test_pwq_solver_failure_is_numerical_trouble(monkeypatch):
    import cvxpy

    from forcekit.analysis import _lmi_problem

    def fail(self, *args, **kwargs):
        raise cvxpy.error.SolverError("simulated breakdown")

    monkeypatch.setattr(cvxpy.Problem, "solve", fail)
    monkeypatch.setattr(_lmi_problem, "DIRECT_SOLVERS", frozenset())   # Clarabel through CVXPY too
    r = invoke("certify", "pwq", *THESIS_PI, "--json")
    doc = json.loads(r.stdout)
    assert r.exit_code == 1 and doc["status"] == "numerical trouble"
    assert not doc.get("P")
    assert doc["reason"].startswith("the solvers failed") and "simulated breakdown" in doc["reason"]


# --- certify pwq: sliding, coverage, magnitudes, solver output, reasons ---------------------------

SLIDING_TOML = """
[system]
description = "both matrices Hurwitz; on x2 = 0, x1 > 0 both fields point at the line and the sliding motion x1' = x1 diverges"
hyperplanes = [[0.0, 1.0, 0.0]]

[[system.cells]]
signs = [1]
A = [[1.0, 3.0], [-1.0, -2.0]]

[[system.cells]]
signs = [-1]
A = [[1.0, -3.0], [1.0, -2.0]]
"""

SATURATION_TOML = """
[system]
description = "x' = A x + B sat(K x) with the cell K x <= -1 missing"

[[system.cells]]
label = "upper"
A = [[0.0, 1.0], [-1.0, -1.0]]
a = [0.0, 1.0]
G = [[-0.5, -0.5]]
g = [-1.0]

[[system.cells]]
label = "linear"
A = [[0.0, 1.0], [-1.5, -1.5]]
G = [[-0.5, -0.5], [0.5, 0.5]]
g = [1.0, 1.0]
"""


def test_pwq_divergent_sliding_is_not_certified_and_says_why(tmp_path):
    path = tmp_path / "sliding.toml"
    path.write_text(SLIDING_TOML)
    r = invoke("certify", "pwq", "--system", str(path), "--json")
    assert r.exit_code == 1, r.stdout
    doc = json.loads(r.stdout)
    assert doc["status"] == "not certified"
    assert "sliding is possible on" in doc["reason"] and "x2 = 0" in doc["reason"]
    assert doc["sliding"] and all("x2 = 0" in f for f in doc["sliding"])
    r = invoke("certify", "pwq", "--system", str(path))
    assert r.exit_code == 1
    text = " ".join(r.stdout.split())
    assert "not certified: the LMIs are infeasible after 2 refinements" in text
    assert "0/0 LMIs" not in text and "verification FAILED" not in text


def test_pwq_not_certified_without_solving_prints_the_reason():
    r = invoke("certify", "pwq", *THESIS_PI, "--decay-rate", "1.1")
    assert r.exit_code == 1
    text = " ".join(r.stdout.split())
    assert "not certified: cell 1 (contact) contains the origin" in text
    assert "0/0 LMIs" not in text
    doc = json.loads(invoke("certify", "pwq", *THESIS_PI, "--decay-rate", "1.1", "--json").stdout)
    assert doc["reason"].startswith("cell 1 (contact) contains the origin")


def test_pwq_partition_with_a_gap_exits_2_naming_a_point(tmp_path):
    path = tmp_path / "gap.toml"
    path.write_text(SATURATION_TOML)
    r = invoke("certify", "pwq", "--system", str(path), "--json")
    assert r.exit_code == 2 and r.stdout == ""
    assert "do not cover the state space" in r.stderr and "no cell holds x = [" in r.stderr
    x = np.array([float(v) for v in r.stderr.split("no cell holds x = [")[1].split("]")[0].split(",")])
    assert -0.5 * x.sum() < -1                      # the missing cell K x <= -1


def test_pwq_absurd_entry_exits_2_naming_it(tmp_path):
    path = tmp_path / "huge.toml"
    path.write_text(SLIDING_TOML.replace("[-1.0, -2.0]", "[-1.0, -1e300]"))
    r = invoke("certify", "pwq", "--system", str(path), "--json")
    assert r.exit_code == 2 and r.stdout == ""
    assert "system.cells[0].A[1][1] = -1e+300" in r.stderr


def test_solver_chatter_never_reaches_stdout():
    # SCS prints with printf on file descriptor 1; a verbose solve in a fresh process
    # must leave stdout to the program (here: one line after the solve).
    code = (
        "from forcekit.analysis import PiecewiseAffineSystem\n"
        "from forcekit.analysis._lmi_matrices import lmi_structure\n"
        "from forcekit.analysis._lmi_problem import build_problem, solve\n"
        "import numpy as np\n"
        "s = PiecewiseAffineSystem.from_hyperplanes([[1, 0, 0]], {(1,): -np.eye(2), (-1,): -2 * np.eye(2)})\n"
        "r = solve(build_problem(lmi_structure(s), 'piecewise', np.ones(3)), 'SCS', {'verbose': True})\n"
        "print('outcome', r.outcome)\n")
    p = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout == "outcome feasible\n"
    assert "SCS" in p.stderr
