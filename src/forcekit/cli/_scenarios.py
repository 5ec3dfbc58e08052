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
    """List the registered scenarios and the commands that accept each.

    Scenario files take simulate, run and reproduce; the Python-defined studies
    (identification, certificates, measured data, ...) are evaluated by
    ``forcekit reproduce --scenario NAME``.
    """
    from ..studies import scenario_catalogue

    with _errors_exit_2():
        found = scenario_catalogue()   # names, titles, sources: no scenario is built (fast start)
    if as_json:
        typer.echo(json.dumps([{"name": s.name, "title": s.title, "source": s.source,
                                "commands": list(s.commands)} for s in found]))
        return
    table = Table("name", "title", "commands", "source", title="forcekit scenarios")
    for s in found:
        table.add_row(escape(s.name), escape(s.title), escape(", ".join(s.commands)),
                      escape(s.source))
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
    """Run a scenario, show each run's final state, predicted equilibrium and the checks.

    Exit status 0 when no check fails, 1 when one does, 2 on bad input (also for
    a Python-defined study, which ``forcekit reproduce --scenario NAME`` serves).
    """
    from ..studies import load_scenario, require_command

    with _errors_exit_2():
        sc = load_scenario(scenario)      # a bad file is refused before the heavy imports
        require_command(sc, "simulate", scenario)
        if duration is not None:
            sc = _with_duration(sc, duration)
        from ..report import check_record, draw_figure, figure_png, jsonable, run_record

        bar, advance = _progress_bar(int(getattr(sc, "run_count", 1)), sys.stderr.isatty())
        with bar:
            outcome = sc.run(progress=advance)
        document = jsonable({"scenario": outcome.name, "passed": outcome.passed,
                             "runs": [run_record(r) for r in outcome.runs],
                             "checks": [check_record(c) for c in outcome.checks]})
        text = json.dumps(document, allow_nan=False)
        if out is not None:
            _write_outputs(out, outcome, json.dumps(document, indent=2, allow_nan=False),
                           lambda spec: figure_png(draw_figure(spec)), overwrite=overwrite)
    if as_json:
        typer.echo(text)
    else:
        _print_outcome(outcome)
    if not outcome.passed:
        raise typer.Exit(code=1)


def _with_duration(sc: Any, duration: float) -> Any:
    """``sc`` with every run lasting ``duration`` seconds, and without its checks."""
    import dataclasses

    from .._core import validate as _validate
    from ..studies import Scenario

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


def _write_outputs(out: Path, outcome: Any, text: str, render, *, overwrite: bool = False) -> None:
    """Render everything first, then write: CSV and Parquet per run, PNG (``render(spec)``), JSON.

    Every name is joined under ``out`` (a name that leaves it is refused) and
    checked before the first write; existing files need ``overwrite``.
    """
    from .._core.io import atomic_write_bytes, atomic_write_text, join_under, output_folder

    pngs = [(f"{spec.stem}.png", render(spec)) for spec in outcome.figures]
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
    joint_runs = [r for r in outcome.runs if callable(getattr(r.result, "final", None))]
    for r in joint_runs:
        final, pred = r.result.final(), r.predicted or {}
        table.add_row(escape(r.label), _fmt(final["x1"]), _fmt(final["x3"]), _fmt(final["force"]),
                      _fmt(pred.get("x_inf")), _fmt(pred.get("F_inf")))
    if joint_runs:
        console.print(table)
    for r in outcome.runs:
        # a study's runs (e.g. an arm's task run) report named metrics instead of a final joint state
        if getattr(r, "metrics", None):
            metrics = Table("metric", "value", title=escape(f"{outcome.name}: {r.label}"))
            for key, value in r.metrics.items():
                metrics.add_row(escape(str(key)), _fmt(value))
            console.print(metrics)
    if outcome.checks:
        from ..report import tally

        console.print(_checks_table(outcome.checks, with_scenario=False))
        counts = tally(outcome.checks)
        _print_verdict(console, counts)


def _checks_table(checks, with_scenario: bool = True) -> Table:
    """Each check in natural form ("step_overshoot 8.24 % <= 20 %"), its class and result.

    One scenario's table (``simulate``) states every assumption and reason; the
    report's (``reproduce``, ``with_scenario``) those of not-reproduced and skipped
    checks only, the rest being in index.html and results.json.
    """
    from ..report import natural_form, status_label

    styles = {"pass": "[green]pass[/]", "fail": "[bold red]FAIL[/]",
              "not reproduced": "[yellow]not reproduced[/]", "skipped": "[dim]skipped[/]"}
    columns = ("check", "reproduced value and what it is held to", "class", "result",
               "source, assumption or reason")
    table = Table(*(("scenario",) if with_scenario else ()), *columns)
    for c in checks:
        basis = [c.source] if c.source else []
        if c.assumption and not with_scenario:
            basis.append(f"assumption: {c.assumption}")
        if c.reason and (not with_scenario or c.status in ("not-reproduced", "skipped")):
            basis.append(f"{status_label(c.status)}: {c.reason}")
        cells = (escape(c.id), escape(natural_form(c)), escape(status_label(c.status)),
                 styles[c.outcome], escape("; ".join(basis)))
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
    """Run every scenario, write DIR/index.html, results.json and figures.

    Every check is counted by its class (reproduced, under a stated assumption,
    internal consistency, declared not reproduced) and outcome.  Exit status 0
    when no check fails and none is skipped, 1 when a check fails, 3 when none
    fails but some were skipped (their data are missing: set FORCEKIT_DATA), 2 on
    bad input.
    """
    from .._core.io import output_folder
    from ..report import reproduce

    with _errors_exit_2(), output_folder(out, overwrite=overwrite, names=("results.json", "index.html")):
        summary = reproduce(out, scenarios=only or None,
                            progress=True if progress is None else ("always" if progress else False))
    console = _console()
    console.print(_checks_table(summary.checks))
    counts = summary.counts
    _print_verdict(console, counts, f"; report: {summary.out_dir / 'index.html'}")
    for reason in dict.fromkeys(c.reason for c in summary.checks if c.status == "skipped"):
        console.print(f"[yellow]skipped[/]: {escape(reason)}")
    raise typer.Exit(code=summary.exit_status)


def _print_verdict(console, counts, tail: str = "") -> None:
    """The one-line verdict with the count of each class, coloured by the worst outcome."""
    from ..report import breakdown, verdict

    kind, headline = verdict(counts)
    style = {"ok": "green", "declared": "yellow", "skipped": "yellow", "fail": "bold red"}[kind]
    console.print(f"[{style}]{escape(headline)}[/] ({escape(breakdown(counts))}){escape(tail)}")
