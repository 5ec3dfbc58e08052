"""Run every registered scenario and write the reproduction report.

``DIR/<figure>.png`` per figure, ``DIR/results.json`` (machine-readable) and
``DIR/index.html`` (opens offline).  Everything is simulated and rendered
before the first file is written, and each file is written atomically, so an
error never leaves a half-written report.

Every check carries its status (reproduced, under a stated assumption, an
internal consistency, declared not reproduced, skipped) and the report counts
each; see :mod:`forcekit.report._check_text` for the words and the exit status.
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
from .._core.errors import ScenarioError
from .._core.io import atomic_write_bytes, atomic_write_text
from ..studies import CheckResult, ScenarioOutcome, list_scenarios, load_scenario, validate_name
from ._check_text import comparison, exit_status, natural_form, tally
from ._draw import draw_figure
from ._figures import figure_png
from ._html import render_index

__all__ = ["ReproduceSummary", "reproduce", "jsonable", "check_record", "run_record"]


@dataclass(frozen=True, eq=False)
class ReproduceSummary:
    """What :func:`reproduce` did.

    Attributes
    ----------
    passed : bool
        True iff no check of any scenario failed (declared not-reproduced and
        skipped checks are counted apart, see ``counts``).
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

    @property
    def counts(self) -> dict[str, int]:
        """Checks by status (reproduced, assumption, consistency, not-reproduced), failed,
        skipped and total."""
        return tally(self.checks)

    @property
    def exit_status(self) -> int:
        """0: no failure and nothing skipped; 1: a check fails; 3: none fails, some skipped."""
        return exit_status(self.counts)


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
    """A check as stored in ``results.json`` and printed by ``forcekit simulate --json``.

    ``name`` (= ``id``), ``quantity``, ``value``, ``unit``, ``comparison`` (``"<="``,
    ``">="``, ``"in"`` or ``"~"`` for a thesis value with its tolerance) and
    ``bound``; ``pass`` (= ``passed``) is true only for an evaluated check within
    its tolerance that is not declared not reproduced; ``within_tolerance`` is the
    bare comparison; ``status`` with its ``assumption`` or ``reason``;
    ``outcome`` (pass, fail, not reproduced, skipped); ``text``, the natural form.
    """
    op, bound = comparison(c.tolerance, c.thesis)
    ok = c.outcome == "pass"
    record = {"id": c.id, "name": c.id, "scenario": c.scenario, "run": c.run, "quantity": c.quantity,
              "value": c.value, "unit": c.unit, "thesis": c.thesis, "tolerance": c.tolerance,
              "comparison": op, "bound": bound, "after": c.after, "pass": ok, "passed": ok,
              "within_tolerance": c.passed, "status": c.status, "outcome": c.outcome,
              "source": c.source, "text": natural_form(c)}
    if c.status == "assumption":
        record["assumption"] = c.assumption
    if c.reason:
        record["reason"] = c.reason
    return jsonable(record)


def run_record(run: Any) -> dict[str, Any]:
    """A run as stored in ``results.json`` and printed by ``forcekit simulate --json``.

    ``label``, ``params``, ``final`` (the last sample, from ``result.final()``;
    None for a result without one, e.g. a multibody task result, whose study
    reports ``metrics`` instead), ``predicted`` and, only when the run has any,
    ``metrics`` (so the records of runs without metrics stay as they were).
    """
    final = getattr(run.result, "final", None)
    record = {"label": run.label, "params": run.params,
              "final": final() if callable(final) else None, "predicted": run.predicted}
    metrics = getattr(run, "metrics", None)
    if metrics:
        record["metrics"] = dict(metrics)
    return jsonable(record)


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
        for spec in outcome.figures:
            validate_name(f"scenario {outcome.name!r}", "figure", spec.stem)
            file_name = f"{spec.stem}.png"
            if file_name in pngs:
                raise ScenarioError(f"scenario {outcome.name!r}: figure {file_name} is "
                                    "already drawn by another scenario: expected unique figure names")
            pngs[file_name] = figure_png(draw_figure(spec))
            figures.setdefault(outcome.name, []).append(file_name)
    checks = tuple(c for o in outcomes for c in o.checks)
    counts = tally(checks)
    passed = counts["failed"] == 0
    document = {
        "forcekit_version": __version__,
        "generated": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "passed": passed,
        "counts": counts,
        "exit_status": exit_status(counts),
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
