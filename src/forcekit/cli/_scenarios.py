"""Scenario commands: list, simulate and reproduce the case studies."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.table import Table

from ._base import OverwriteOption, _console, _errors_exit_2, _fmt, _progress_bar, app, slug


# --- commands -----------------------------------------------------------------

@app.command("scenarios")
def scenarios_command(
    as_json: Annotated[bool, typer.Option("--json", help="Print a JSON list.")] = False,
) -> None:
    """List the registered scenarios."""
    from .. import report  # noqa: F401  (registers the Python-defined scenarios, by name only)
    from ..simulation._registry import scenario_catalogue

    with _errors_exit_2():
        found = scenario_catalogue()   # names, titles, sources: no scenario is built (fast start)
    if as_json:
        typer.echo(json.dumps([{"name": s.name, "title": s.title, "source": s.source} for s in found]))
        return
    table = Table("name", "title", "source", title="forcekit scenarios")
    for s in found:
        table.add_row(escape(s.name), escape(s.title), escape(s.source))
    _console().print(table)


@app.command("simulate")
def simulate_command(
    scenario: Annotated[str, typer.Argument(metavar="NAME_OR_FILE",
                                            help="A registered scenario name or a .toml file.")],
    out: Annotated[Optional[Path], typer.Option(
        "--out", metavar="DIR", help="Folder (created) for each run's CSV and Parquet signals, the "
                                     "figures and NAME.json.")] = None,
    duration: Annotated[Optional[float], typer.Option(
        "--duration", metavar="S", help="Simulated time of every run (s), instead of the scenario's; "
                                        "its checks, made for its own duration, are then skipped.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    overwrite: OverwriteOption = False,
) -> None:
    """Run a scenario and show each run's final state and predicted equilibrium."""
    from .. import report  # noqa: F401  (registers the Python-defined scenarios, by name only)
    from ..simulation import load_scenario

    with _errors_exit_2():
        sc = load_scenario(scenario)      # a bad file is refused before the heavy imports
        if duration is not None:
            sc = _with_duration(sc, duration)
        from ..report import figure_png, jsonable, run_record

        bar, advance = _progress_bar(int(getattr(sc, "run_count", 1)), sys.stderr.isatty())
        with bar:
            outcome = sc.run(progress=advance)
        document = jsonable({"scenario": outcome.name, "runs": [run_record(r) for r in outcome.runs]})
        text = json.dumps(document, allow_nan=False)
        if out is not None:
            _write_outputs(out, outcome, json.dumps(document, indent=2, allow_nan=False), figure_png,
                           overwrite=overwrite)
    if as_json:
        typer.echo(text)
        return
    _print_outcome(outcome)


def _with_duration(sc: Any, duration: float) -> Any:
    """``sc`` with every run lasting ``duration`` seconds, and without its checks."""
    import dataclasses

    from .. import _validate
    from ..simulation import Scenario

    duration = _validate.positive("--duration", duration)
    if not isinstance(sc, Scenario):
        raise _validate.ParameterError(f"--duration = {duration:g}: scenario {sc.name!r} is a study "
                                       "with durations of its own; --duration applies to scenario files")
    if sc.checks:
        typer.echo(f"note: --duration {duration:g} s: the {len(sc.checks)} checks of {sc.name!r} "
                   f"(made for its {sc.duration:g} s) are not evaluated", err=True)
    runs = tuple(dataclasses.replace(r, duration=duration) for r in sc.runs)
    plot_until = None if sc.plot_until is None else min(sc.plot_until, duration)
    return dataclasses.replace(sc, duration=duration, runs=runs, checks=(), plot_until=plot_until)


def _write_outputs(out: Path, outcome: Any, text: str, figure_png, *, overwrite: bool = False) -> None:
    """Render everything first, then write: CSV and Parquet per run, PNG, JSON.

    Every name is joined under ``out`` (a name that leaves it is refused) and
    checked before the first write; existing files need ``overwrite``.
    """
    from .._io import atomic_write_bytes, atomic_write_text, join_under, output_folder

    pngs = [(f"{stem}.png", figure_png(draw())) for stem, draw in outcome.figures]
    stems: list[str] = []
    for run in outcome.runs:
        stem = f"{outcome.name}_{slug(run.label)}"
        n = 2
        while stem in stems:
            stem, n = f"{outcome.name}_{slug(run.label)}-{n}", n + 1
        stems.append(stem)
    names = [f"{stem}.{ext}" for stem in stems for ext in ("csv", "parquet")]
    names += [name for name, _ in pngs] + [f"{outcome.name}.json"]
    with output_folder(out, overwrite=overwrite, names=names):
        for stem, run in zip(stems, outcome.runs):
            run.result.to_csv(join_under(out, f"{stem}.csv"))
            run.result.to_parquet(join_under(out, f"{stem}.parquet"))
        for name, data in pngs:
            atomic_write_bytes(join_under(out, name), data)
        atomic_write_text(join_under(out, f"{outcome.name}.json"), text + "\n")


def _print_outcome(outcome: Any) -> None:
    console = _console()
    table = Table("run", "x1 (rad)", "x3 (rad)", "force (N)", "x_inf (rad)", "F_inf (N)",
                  title=escape(f"{outcome.name}: {outcome.title}"))
    for r in outcome.runs:
        final, pred = r.result.final(), r.predicted or {}
        table.add_row(escape(r.label), _fmt(final["x1"]), _fmt(final["x3"]), _fmt(final["force"]),
                      _fmt(pred.get("x_inf")), _fmt(pred.get("F_inf")))
    console.print(table)
    if outcome.checks:
        console.print(_checks_table(outcome.checks, with_scenario=False))


def _checks_table(checks, with_scenario: bool = True) -> Table:
    columns = ("check", "reproduced", "thesis", "tolerance", "result", "source")
    table = Table(*(("scenario",) if with_scenario else ()), *columns)
    for c in checks:
        tol = ", ".join(f"rtol {v * 100:g} %" if k == "rtol" else f"{k} {v:g}"
                        for k, v in c.tolerance.items())
        if c.after is not None:
            tol += f", t >= {c.after:g} s"
        cells = (escape(c.id), _fmt(c.value), _fmt(c.thesis), tol,
                 "[green]pass[/]" if c.passed else "[bold red]FAIL[/]", escape(c.source))
        table.add_row(*((escape(c.scenario),) if with_scenario else ()), *cells)
    return table


@app.command("reproduce")
def reproduce_command(
    out: Annotated[Path, typer.Option("--out", metavar="DIR",
                                      help="Folder (created) of the report.")] = Path("reproduce"),
    only: Annotated[Optional[list[str]], typer.Option(
        "--scenario", metavar="NAME_OR_FILE",
        help="Reproduce only this scenario (repeatable); default all registered ones.")] = None,
    progress: Annotated[Optional[bool], typer.Option(
        "--progress/--no-progress", help="Progress bar (default: when stderr is a terminal).")] = None,
    overwrite: OverwriteOption = False,
) -> None:
    """Run every scenario, write DIR/index.html, results.json and figures; exit 1 if a check fails."""
    from .._io import output_folder
    from ..report import reproduce

    with _errors_exit_2(), output_folder(out, overwrite=overwrite, names=("results.json", "index.html")):
        summary = reproduce(out, scenarios=only or None,
                            progress=True if progress is None else ("always" if progress else False))
    console = _console()
    console.print(_checks_table(summary.checks))
    n_pass = sum(c.passed for c in summary.checks)
    verdict = "[green]all checks pass[/]" if summary.passed else "[bold red]some checks fail[/]"
    console.print(f"{verdict}: {n_pass}/{len(summary.checks)}; report: "
                  f"{escape(str(summary.out_dir / 'index.html'))}")
    raise typer.Exit(code=0 if summary.passed else 1)
