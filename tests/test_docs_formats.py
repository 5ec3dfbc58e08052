"""docs/formats.md: every complete example on the page loads with the real loaders.

Each fenced block is tagged with what it is (```toml model, ```toml scenario, ...);
the test loads it as that kind of file, so the page cannot drift from the code.
"""

from __future__ import annotations

import re
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from forcekit import ModelConversionWarning, ScenarioError
from forcekit.analysis import load_pwa_system
from forcekit.identification import IODataset, load_polynomial_model
from forcekit.models import TwoMassJoint, irb2000_joint1, load_model
from forcekit.studies import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "formats.md"
BLOCK = re.compile(r"^```(\w+) ([\w-]+)\n(.*?)^```$", re.S | re.M)


def blocks(kind: str) -> list[str]:
    found = [body for _, tag, body in BLOCK.findall(PAGE.read_text()) if tag == kind]
    assert found, f"no ```... {kind} block in {PAGE}"
    return found


def test_every_tagged_block_is_tested():
    tags = {tag for _, tag, _ in BLOCK.findall(PAGE.read_text())}
    assert tags == {"model", "model-polynomial", "model-rigid", "scenario", "system", "dataset"}


def test_the_readme_links_the_page():
    assert "docs/formats.md" in (ROOT / "README.md").read_text()


def test_model_examples_load(tmp_path):
    models = []
    for i, text in enumerate(blocks("model")):
        path = tmp_path / f"model{i}.toml"
        path.write_text(text)
        models.append(load_model(path))
    theta, physical, preset = models
    assert theta.theta == irb2000_joint1().theta
    assert physical == TwoMassJoint.from_physical(J1=0.0014285714285714286, J2=0.0019, k=16.4,
                                                   d=0.003, D1=0.008, D2=0.014, name="joint 1, physical")
    assert preset.theta == irb2000_joint1().theta and preset.name == "joint 1"
    # the informational tables of the first example are the preset's own
    table = tomllib.loads(blocks("model")[0])["model"]
    tp = irb2000_joint1().transfer_parameters()
    assert table["transfer"]["wz"] == pytest.approx(tp.wz, rel=1e-12)


def test_polynomial_example_loads_both_ways(tmp_path):
    path = tmp_path / "arx.toml"
    path.write_text(blocks("model-polynomial")[0])
    arx = load_polynomial_model(path)
    assert arx.orders == (4, 4, 0, 1) and arx.Ts_ == 0.005
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        joint = load_model(path)
    [w] = [w for w in caught if issubclass(w.category, ModelConversionWarning)]
    assert w.message.fit.residual < 1e-4            # the page's example is a sampled joint
    np.testing.assert_allclose(joint.physical().k, 16.4, rtol=1e-4)


def test_rigid_example_is_refused_with_the_reason(tmp_path):
    path = tmp_path / "rigid.toml"
    path.write_text(blocks("model-rigid")[0])
    assert tomllib.loads(path.read_text())["model"]["params"]["M"]["value"] == 95.1
    with pytest.raises(ScenarioError, match="no spring"):
        load_model(path)


def test_scenario_example_loads(tmp_path):
    path = tmp_path / "case.toml"
    path.write_text(blocks("scenario")[0])
    scenario = load_scenario(path)
    assert scenario.name == "my-screen-test" and len(scenario.runs) == 2
    assert scenario.runs[1].contact.k == 10.0 and scenario.runs[0].contact.k == 5.0


def test_system_examples_load_and_agree(tmp_path):
    systems = []
    for i, text in enumerate(blocks("system")):
        path = tmp_path / f"system{i}.toml"
        path.write_text(text)
        systems.append(load_pwa_system(path))
    signs, explicit = systems
    assert len(signs.cells) == len(explicit.cells) == 2
    for a, b in zip(signs.cells, explicit.cells):
        np.testing.assert_array_equal(a.A, b.A)
        np.testing.assert_array_equal(a.a, b.a)
        np.testing.assert_array_equal(a.G, b.G)
        np.testing.assert_array_equal(a.g, b.g)


def test_dataset_example_loads_without_naming_the_channels(tmp_path):
    path = tmp_path / "prbs.csv"
    path.write_text(blocks("dataset")[0])
    data = IODataset.from_csv(path)
    assert data.input_names == ("tau",) and data.output_names == ("phi1",)
    assert data.Ts == pytest.approx(0.005) and data.N == 6
