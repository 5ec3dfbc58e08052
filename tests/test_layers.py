"""The stages keep their layers: ``lint-imports`` over the contracts in pyproject.toml.

The contracts (DESIGN.md): a stage imports only the stages below it, never another
stage's private module, and the stages import one another without cycles.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import forcekit

ROOT = Path(__file__).resolve().parents[1]
SRC = str(Path(forcekit.__file__).resolve().parents[1])
LINT = Path(sys.executable).with_name("lint-imports")
UPPER = ("studies", "report", "cli", "analysis")
# Read by slot number until the controllers expose named views of their state
# (the controller contract, issue 10 item 2): the only private imports left above.
AWAITING_STATE_VIEWS = {("report._figures", "control._layout"), ("studies._metrics", "control._layout")}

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


@pytest.mark.xfail(strict=False, reason="the lower stages (simulation, runtime, multibody, "
                   "identification, models) still import private modules; remove once they do not")
def test_lint_imports_passes(lint):
    assert lint.returncode == 0, lint.stdout + lint.stderr


def test_the_layers_are_kept(lint):
    assert "Stages import only the stages below them KEPT" in lint.stdout, lint.stdout


def test_the_upper_stages_import_no_private_module(lint):
    assert "Analyzed" in lint.stdout, lint.stdout + lint.stderr
    broken = {(a, b) for a, b in _private_imports(lint.stdout) if a.split(".")[0] in UPPER}
    assert broken <= AWAITING_STATE_VIEWS, sorted(broken - AWAITING_STATE_VIEWS)
