"""Runtime commands: run a scenario's controller in the fixed-rate loop; read a flight log."""

from __future__ import annotations

import errno
import json
import math
import sys
from pathlib import Path
from typing import Annotated, Optional

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError
from ._base import (OverwriteOption, _console, _errors_exit_2, _fmt, _plain, _progress_bar, app,
                    flags_named, output_file_option)

# SafetyLimits' fields and run_loop's parameters -> the flags (errors name what the user typed)
_RUN_FLAGS = {"torque": "--torque-limit", "torque_rate": "--torque-rate", "force": "--force-limit",
              "position": "--position-limits", "velocity": "--velocity-limit",
              "stale_cycles": "--stale-cycles", "missed_deadlines": "--missed-deadlines",
              "duration": "--duration", "clock": "--clock", "backend": "--backend"}


def _limits_range(text: str | None) -> tuple[float, float]:
    if text is None:
        return (-math.inf, math.inf)
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise ParameterError(f"--position-limits = {text!r}: expected LOW:HIGH in rad, e.g. -1:12") from None
    return lo, hi


def _new_log_option(ctx: typer.Context, param: typer.CallbackParam, value: Path | None):
    """--log: a new file in an existing folder; with --overwrite an earlier flight log is replaced
    (only a flight log: any other file is refused)."""
    value = output_file_option(ctx, param, value)
    if value is not None and ctx.params.get("overwrite") and value.exists():
        from ..runtime import read_log

        try:
            read_log(value)
        except Exception:        # whatever is wrong with it, it is not ours to delete
            typer.echo(f"error: --log {value}: exists and is not a forcekit flight log; it is not "
                       "replaced", err=True)
            raise typer.Exit(code=2) from None
        value.unlink()           # the recorder opens a log exclusively: never over a file
    return value


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


#: Default --force-limit (N): twice the largest force a thesis scenario applies (the 50 N
#: push of Figs 6.4-6.7; the contact runs of ch. 5 and 6 stay below 12 N), so the built-in
#: runs complete while a contact that goes wrong stops the arm.
DEFAULT_FORCE_LIMIT = 100.0
_OFF = ("inf", "none", "off")
#: Exit status of `forcekit run` when the flight log could not be written (disk full, I/O error).
EXIT_IO_FAULT = 3
_IO_ERRNOS = (errno.ENOSPC, errno.EIO, errno.EDQUOT, errno.EROFS)


def _limit(flag: str, text: str | None, default: float) -> float:
    """A limit typed by the user: a number, or inf/none/off to switch it off."""
    if text is None:
        return default
    if text.strip().lower() in _OFF:
        return math.inf
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"{flag} = {text!r}: expected a number, or none to switch the "
                             "limit off") from None


def _warn_off(flag: str, what: str) -> None:
    typer.echo(f"warning: {flag} is off: {what}", err=True)


@app.command("run")
def run_command(
    scenario: Annotated[str, typer.Argument(metavar="NAME_OR_FILE",
                                            help="A registered scenario name or a .toml file.")],
    run: Annotated[Optional[str], typer.Option("--run", help="The run's label (default: the first).")] = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Seconds (default: the run's).")] = None,
    clock: Annotated[str, typer.Option(
        "--clock", metavar="{realtime,simulated,locked}",
        help="Keep the wall-clock schedule, or step as fast as possible (simulated: the "
             "in-process joint; locked: a --backend robot advancing one period per command).")] = "realtime",
    backend: Annotated[Optional[str], typer.Option(
        "--backend", metavar="udp://HOST:PORT",
        help="Drive the robot at this address (forcekit robot-sim) instead of the in-process "
             "joint.")] = None,
    log: Annotated[Optional[Path], typer.Option(
        "--log", callback=_new_log_option,
        help="Write a flight log (a new file; its folder must exist).")] = None,
    torque: Annotated[Optional[str], typer.Option(
        "--torque-limit", metavar="NM|none",
        help="Torque saturation (Nm); default: the scenario controller's torque limit.")] = None,
    torque_rate: Annotated[float, typer.Option("--torque-rate", help="Torque slew limit (Nm/s).")] = math.inf,
    force: Annotated[Optional[str], typer.Option(
        "--force-limit", metavar="N|none",
        help=f"Protective stop above this measured force (N); default {DEFAULT_FORCE_LIMIT:g} N, "
             "twice the thesis' largest (the 50 N push of Figs 6.4-6.7).")] = None,
    position: Annotated[Optional[str], typer.Option(
        "--position-limits", metavar="LOW:HIGH", help="Allowed motor position window (rad).")] = None,
    velocity: Annotated[float, typer.Option(
        "--velocity-limit", help="Protective stop above this motor speed (rad/s).")] = math.inf,
    stale: Annotated[int, typer.Option("--stale-cycles", help="Tolerated cycles without a measurement.")] = 3,
    missed: Annotated[int, typer.Option("--missed-deadlines", help="Tolerated consecutive periods missed by overruns.")] = 5,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    overwrite: OverwriteOption = False,
    set_: Annotated[Optional[list[str]], typer.Option(
        "--set", metavar="NAME=VALUE@TIME[~RAMP]",
        help="Change a run-time parameter (the law's gains, e.g. K, or the reference level) at a "
             "loop time, ramped (default a few periods): K=60@2.0s, K=60@2s~0.5s. Repeatable.")] = None,
    schedule_file: Annotated[Optional[Path], typer.Option(
        "--schedule", metavar="FILE",
        help="A CSV schedule of run-time parameter changes: header time_s,name,value[,ramp_s], "
             "one change per line.")] = None,
) -> None:
    """Run a scenario's controller in the fixed-rate loop against the simulated joint (or --backend).

    The same controller object the simulator steps, behind the safety supervisor;
    exit status 0 when the run completes, 1 after a protective stop, 2 on bad input,
    3 when the flight log could not be written (disk full, I/O error: the robot is
    stopped and the fault recorded).  A limit switched off (none) is warned about.
    """
    from ..runtime import SafetyLimits, Schedule, run_loop
    from ._robot import run_backend
    from ..studies import load_scenario, require_command
    from ..simulation import sample_count

    with _errors_exit_2(), flags_named(_RUN_FLAGS):
        force_limit = _limit("--force-limit", force, DEFAULT_FORCE_LIMIT)
        torque_given = _limit("--torque-limit", torque, math.nan)
        sc = load_scenario(scenario)
        require_command(sc, "run", scenario)  # a Python-defined study: name the command that serves it
        runs = {r.label: r for r in getattr(sc, "runs", ())}
        if not runs:
            raise ParameterError(f"scenario {scenario!r} has no simulation runs to execute")
        if run is not None and run not in runs:
            raise ParameterError(f"--run = {run!r}: expected one of {', '.join(map(repr, runs))}")
        spec = runs[run] if run is not None else next(iter(runs.values()))
        joint = run_backend(backend, clock, sc, spec)
        torque_limit = (_law_torque_limit(spec.controller)
                        if math.isnan(torque_given) else torque_given)
        # a backend with a six-axis sensor: --force-limit is the task-space limit on |F| too
        has_wrench = bool(getattr(joint.layout, "wrench", False))
        limits = SafetyLimits(torque=torque_limit, torque_rate=torque_rate, force=force_limit,
                              position=_limits_range(position), velocity=velocity,
                              stale_cycles=stale, missed_deadlines=missed,
                              wrench_force=force_limit if has_wrench else math.inf)
        if not all(math.isfinite(x) for x in np.atleast_1d(limits.torque)):
            _warn_off("--torque-limit", "the torque command is not saturated by the supervisor "
                      "(and the stuck-encoder check, set from it, is off)")
        if not math.isfinite(limits.force):
            _warn_off("--force-limit", "no protective stop on the measured contact force")
        T = spec.duration if duration is None else duration
        # run-time parameters: --set and --schedule, checked (by run_loop) before anything moves
        parameters = Schedule.parse(set_ or [])
        if schedule_file is not None:
            parameters = parameters + Schedule.read(schedule_file)
        parameters = parameters if len(parameters) else None
        bar, advance = _progress_bar(sample_count(T, spec.controller.Ts), sys.stderr.isatty())
        try:
            with bar:
                report = run_loop(spec.controller, joint, duration=T, reference=spec.reference,
                                  limits=limits, log=log, clock=clock, progress=advance,
                                  meta={"scenario": sc.name, "run": spec.label,
                                        **({"backend": backend} if backend else {})},
                                  parameters=parameters)
        except OSError as exc:
            if exc.errno not in _IO_ERRNOS:
                raise
            typer.echo(f"error: the flight log could not be written: {exc}", err=True)
            raise typer.Exit(code=EXIT_IO_FAULT) from None
    doc = report.to_dict()
    doc["final"] = _final(report, joint)
    if as_json:
        typer.echo(json.dumps(_plain(doc), allow_nan=False))
    else:
        _print_run(doc)
    if report.fault is not None and report.fault.kind == "log error":
        raise typer.Exit(code=EXIT_IO_FAULT)
    raise typer.Exit(code=0 if report.completed else 1)


def _law_torque_limit(controller) -> float | tuple[float, ...]:
    """The supervisor's default torque saturation: the law's ``torque_limit``, else its arm's
    per-joint ``torque_limits`` (N m), else none (inf)."""
    limit = getattr(controller, "torque_limit", None)
    if limit is None:
        arm = getattr(controller, "arm", None)
        limit = getattr(arm, "torque_limits", getattr(arm, "torque_limit", None))
    if limit is None:
        return math.inf
    values = np.atleast_1d(np.asarray(limit, dtype=float))
    return float(values[0]) if values.size == 1 else tuple(float(x) for x in values)


def _final(report, joint) -> dict:
    """The run's last measurement: the joints' positions and forces; with a wrench its raw
    reading and force magnitude; with an arm backend (duck typing: ``tool_position``,
    ``normal_force``) where the tool ended and the contact force it pressed with."""
    final = {"position": report.position[-1], "force": report.force[-1]}
    if report.wrench.size:
        w = report.wrench[-1]
        final.update(wrench=w, wrench_force_N=float(np.linalg.norm(w[:3])))
    for name, key in (("tool_position", "tool_position_m"), ("normal_force", "normal_force_N")):
        try:
            value = getattr(joint, name, None)
        except Exception:               # noqa: BLE001 - a backend that recorded nothing
            value = None
        if value is not None and len(value):
            final[key] = value[-1]
    return final


def _numbers(value, digits: str = ".6g") -> str:
    """One number, or several as ``[a, b, c]``."""
    values = np.atleast_1d(np.asarray(value, dtype=float))
    if values.size == 1:
        return _fmt(float(values[0]))
    return "[" + ", ".join(f"{x:{digits}}" for x in values) + "]"


def _final_rows(final: dict) -> list[tuple[str, str]]:
    rows = [("final position", f"{_numbers(final['position'])} rad")]
    if "tool_position_m" in final:
        rows.append(("final tool position", f"{_numbers(final['tool_position_m'])} m (base frame)"))
    if "normal_force_N" in final:
        rows.append(("final contact force", f"{_numbers(final['normal_force_N'])} N (normal, "
                                             "tool on the surface)"))
    if "wrench_force_N" in final:
        rows.append(("final sensor |F|", f"{_numbers(final['wrench_force_N'])} N (raw wrench: "
                                         f"{_numbers(final['wrench'], '.4g')})"))
    else:
        rows.append(("final force", f"{_numbers(final['force'])} N"))
    return rows


def _print_run(doc: dict) -> None:
    console = _console()
    meta = doc.get("meta", {})
    table = Table("quantity", "value", title=escape(
        f"forcekit run {meta.get('scenario', '')} / {meta.get('run', '')}: {doc['status']}"))
    timing = doc["timing"]
    rows = [("cycles", f"{doc['cycles']} at {1 / doc['Ts']:g} Hz ({doc['clock']} clock)"),
            ("wall time", f"{_fmt(doc['wall_seconds'])} s"),
            ("late start", f"median {timing['median'] * 1e6:.3g} us, p99 {timing['p99'] * 1e6:.3g} us, "
                           f"max {timing['max'] * 1e6:.3g} us; {timing['missed']} periods missed "
                           f"(skipped, never caught up)"),
            *_final_rows(doc["final"])]
    counts = doc.get("counts") or {}
    if counts:
        rows.append(("dropouts", f"{counts.get('dropouts', 0)} ({counts.get('stale', 0)} stale, "
                                 f"{counts.get('non_finite', 0)} non-finite readings)"))
    if doc["fault"]:
        rows.append(("fault", f"{doc['fault']['kind']} at t = {_fmt(doc['fault']['t'])} s: "
                              f"{doc['fault']['message']}"))
    if doc["log"]:
        rows.append(("log", doc["log"]))
    for name, value in rows:
        table.add_row(escape(name), escape(str(value)))
    console.print(table)


@app.command("log")
def log_command(
    path: Annotated[Path, typer.Argument(metavar="LOG", help="A flight log written by forcekit run.")],
    csv: Annotated[Optional[Path], typer.Option(
        "--csv", callback=output_file_option, help="Export the rows as CSV (its folder must exist).")] = None,
    parquet: Annotated[Optional[Path], typer.Option(
        "--parquet", callback=output_file_option,
        help="Export the rows as Parquet (its folder must exist).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    overwrite: OverwriteOption = False,
) -> None:
    """Summarise a flight log (also one cut short by a crash) and export its rows."""
    from ..runtime import read_log

    with _errors_exit_2():
        log = read_log(path)
        if csv is not None:
            log.to_csv(csv)
        if parquet is not None:
            log.to_parquet(parquet)
    doc = dict(log.summary(), path=str(path), meta=log.meta)
    if as_json:
        typer.echo(json.dumps(_plain(doc), allow_nan=False))
        return
    table = Table("quantity", "value", title=escape(f"flight log {path}"))
    state = "complete" if doc["complete"] else ("cut mid-write (crash)" if doc["truncated"]
                                                else "not closed (crash)")
    for name, value in (("rows", doc["rows"]), ("state", state),
                        ("duration", f"{_fmt(doc.get('duration_s'))} s"),
                        ("events", ", ".join(doc.get("events") or []) or "-"),
                        ("fault", _fault_text(doc.get("fault")))):
        table.add_row(escape(name), escape(str(value)))
    _console().print(table)


def _fault_text(event: dict | None) -> str:
    """The fault event's message (the loop records ``{"event": "fault", "fault": {...}}``)."""
    if not event:
        return "-"
    fault = event.get("fault") if isinstance(event.get("fault"), dict) else event
    return str(fault.get("message") or fault.get("kind") or "-")
