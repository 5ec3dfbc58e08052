"""The stages keep their layers: ``lint-imports`` over the contracts in pyproject.toml.

The contracts (DESIGN.md): a stage imports only the stages below it, never another
stage's private module, and the stages import one another without cycles.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import forcekit

ROOT = Path(__file__).resolve().parents[1]
SRC = str(Path(forcekit.__file__).resolve().parents[1])
LINT = Path(sys.executable).with_name("lint-imports")

pytestmark = pytest.mark.skipif(not LINT.exists() or not (ROOT / "pyproject.toml").is_file(),
                                reason="import-linter (the test extra) and the source tree are needed")


@pytest.fixture(scope="module")
def lint() -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (SRC, os.environ.get("PYTHONPATH")) if p))
    return subprocess.run([str(LINT), "--no-cache", "--no-logo"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


def _private_imports(output: str) -> set[tuple[str, str]]:
    """(importer, imported) without the ``forcekit.`` prefix, of every broken private import."""
    section = output.split("No stage imports another stage's private modules\n", 2)[-1]
    section = section.split("No import cycles between stages", 1)[0]
    return set(re.findall(r"^- forcekit\.(\S+) -> forcekit\.(\S+)", section, re.M))


def test_lint_imports_passes(lint):
    assert lint.returncode == 0, lint.stdout + lint.stderr
    for contract in ("Stages import only the stages below them",
                     "No stage imports another stage's private modules",
                     "No import cycles between stages"):
        assert f"{contract} KEPT" in lint.stdout, lint.stdout


def test_the_contracts_catch_an_upward_and_a_private_import(tmp_path):
    """The same contracts over a copy of the source with two bad imports added: both are named."""
    shutil.copytree(Path(SRC) / "forcekit", tmp_path / "src" / "forcekit",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    (tmp_path / "src" / "forcekit" / "models" / "_upward.py").write_text(
        "from ..report import draw_figure  # noqa: F401\n"
        "from ..simulation._hybrid import advance_sample  # noqa: F401\n")
    env = dict(os.environ, PYTHONPATH=str(tmp_path / "src"))
    done = subprocess.run([str(LINT), "--no-cache", "--no-logo"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode != 0
    assert "Stages import only the stages below them BROKEN" in done.stdout, done.stdout
    assert "forcekit.models._upward -> forcekit.report" in done.stdout
    assert ("forcekit.models._upward", "forcekit.simulation._hybrid") in {
        ("forcekit." + a, "forcekit." + b) for a, b in _private_imports(done.stdout)}
