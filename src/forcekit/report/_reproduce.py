"""Run every registered scenario and write the reproduction report.

``DIR/<figure>.png`` per figure, ``DIR/results.json`` (machine-readable) and
``DIR/index.html`` (opens offline).  Everything is simulated and rendered
before the first file is written, and each file is written atomically, so an
error never leaves a half-written report.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .. import __version__
from .._errors import ScenarioError
from .._io import atomic_write_bytes, atomic_write_text
from ..simulation import CheckResult, ScenarioOutcome, list_scenarios, load_scenario
from ._figures import figure_png
from ._html import render_index

__all__ = ["ReproduceSummary", "reproduce", "jsonable", "check_record", "run_record"]


@dataclass(frozen=True, eq=False)
class ReproduceSummary:
    """What :func:`reproduce` did.

    Attributes
    ----------
    passed : bool
        True iff every check of every scenario passed.
    checks : tuple of CheckResult
    scenarios : tuple of ScenarioOutcome
    out_dir : Path
    files : tuple of Path
        Every file written.
    """

    passed: bool
    checks: tuple[CheckResult, ...]
    scenarios: tuple[ScenarioOutcome, ...]
    out_dir: Path
    files: tuple[Path, ...] = ()


def jsonable(obj: Any) -> Any:
    """Plain JSON values: tuples become lists, non-finite floats the strings 'inf', 'nan'."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, (bool, str, int)) or obj is None:
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    try:
        f = float(obj)
    except (TypeError, ValueError):
        return str(obj)
    return f if math.isfinite(f) else str(f)


def check_record(c: CheckResult) -> dict[str, Any]:
    """A check as stored in ``results.json``."""
    return jsonable({"id": c.id, "scenario": c.scenario, "run": c.run, "quantity": c.quantity,
                     "value": c.value, "thesis": c.thesis, "tolerance": c.tolerance,
                     "after": c.after, "passed": c.passed, "source": c.source})


def run_record(run: Any) -> dict[str, Any]:
    """A run as stored in ``results.json`` and printed by ``forcekit simulate --json``."""
    return jsonable({"label": run.label, "params": run.params, "final": run.result.final(),
                     "predicted": run.predicted})


def _show_progress(progress: bool | str) -> bool:
    if progress == "always":
        return True
    return bool(progress) and sys.stderr.isatty()


def _run_all(selected: list, progress: bool | str) -> tuple[ScenarioOutcome, ...]:
    if not _show_progress(progress):
        return tuple(s.run() for s in selected)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    total = sum(int(getattr(s, "run_count", 1)) for s in selected)
    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    outcomes = []
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task("simulating", total=total)
        for s in selected:
            bar.update(task, description=f"simulating {s.name}")
            outcomes.append(s.run(progress=lambda n=1: bar.advance(task, n)))
    return tuple(outcomes)


def reproduce(out_dir: str | Path = "reproduce", scenarios: Iterable[Any] | None = None,
              progress: bool | Literal["always"] = True) -> ReproduceSummary:
    """Run the scenarios, then write their figures, ``results.json`` and ``index.html``.

    Parameters
    ----------
    out_dir : str or Path
        Directory of the report (created if needed).
    scenarios : iterable, optional
        Names, paths or scenario objects; default every registered scenario.
    progress : bool or 'always'
        True: a Rich progress bar over the runs on stderr when it is a terminal;
        'always': also when it is not; False: none.

    Returns
    -------
    ReproduceSummary
    """
    out_dir = Path(out_dir)
    names = list_scenarios() if scenarios is None else list(scenarios)
    selected = [load_scenario(s) if isinstance(s, (str, Path)) else s for s in names]
    outcomes = _run_all(selected, progress)

    pngs: dict[str, bytes] = {}
    figures: dict[str, list[str]] = {}
    for outcome in outcomes:
        for stem, draw in outcome.figures:
            file_name = f"{stem}.png"
            if file_name in pngs:
                raise ScenarioError(f"scenario {outcome.name!r}: figure {file_name} is "
                                    "already drawn by another scenario: expected unique figure names")
            pngs[file_name] = figure_png(draw())
            figures.setdefault(outcome.name, []).append(file_name)
    checks = tuple(c for o in outcomes for c in o.checks)
    passed = all(c.passed for c in checks)
    document = {
        "forcekit_version": __version__,
        "generated": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "passed": passed,
        "checks": [check_record(c) for c in checks],
        "scenarios": [{"name": o.name, "title": o.title, "source": o.source,
                       "notes": getattr(o, "notes", ""),
                       "runs": [run_record(r) for r in o.runs]} for o in outcomes],
    }
    results_text = json.dumps(document, indent=2, allow_nan=False) + "\n"
    index_text = render_index(document, figures)

    written = [atomic_write_bytes(out_dir / name, data) for name, data in pngs.items()]
    written.append(atomic_write_text(out_dir / "results.json", results_text))
    written.append(atomic_write_text(out_dir / "index.html", index_text))
    return ReproduceSummary(passed, checks, outcomes, out_dir, tuple(written))
