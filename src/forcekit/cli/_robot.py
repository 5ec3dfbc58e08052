"""The robot process: ``forcekit robot-sim`` serves a scenario's simulated joint over UDP.

And the ``--backend udp://HOST:PORT`` part of ``forcekit run``: the backend a
run's flags name (:func:`run_backend`).
"""

from __future__ import annotations

import json
import logging
import math
import sys
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError
from ._base import _console, _errors_exit_2, _plain, app, flags_named

_ROBOT_FLAGS = {"watchdog": "--watchdog", "peer": "--peer", "port": "--port", "clock": "--clock",
                "start_timeout": "--start-timeout"}
_CLOCKS = ("realtime", "simulated", "locked")


def run_backend(url: str | None, clock: str, scenario, spec):
    """The backend of ``forcekit run``: the run's own backend when its spec has one (the
    arm studies' ``backend()``: a fresh MuJoCo arm at its board), else the scenario's
    simulated joint in process; or the robot at ``--backend udp://HOST:PORT`` (with the
    loop's ``--clock``)."""
    from ..runtime import SimulatedJoint, UdpBackend

    if clock not in _CLOCKS:
        raise ParameterError(f"--clock = {clock!r}: expected realtime, simulated or locked")
    if url is None:
        if clock == "locked":
            raise ParameterError("--clock locked: expected --backend udp://HOST:PORT (a robot "
                                 "process locked to the loop's packets, e.g. forcekit robot-sim "
                                 "--clock locked); the in-process joint runs with --clock simulated")
        make = getattr(spec, "backend", None)
        if callable(make):              # duck typing: the run spec builds its own robot
            return make()
        return SimulatedJoint(scenario.model, **scenario.world(spec))
    if clock == "simulated":
        raise ParameterError("--clock simulated steps the in-process joint: with --backend "
                             f"{url} expected --clock locked or realtime")
    return UdpBackend(url, clock=clock)


class _StderrEvents(logging.Handler):
    """The robot's events as lines on stderr (``robot: watchdog: no valid command ...``)."""

    def emit(self, record: logging.LogRecord) -> None:
        print(f"robot: {record.getMessage()}", file=sys.stderr, flush=True)


@app.command("robot-sim")
def robot_sim_command(
    scenario: Annotated[str, typer.Argument(metavar="NAME_OR_FILE",
                                            help="A registered scenario name or a .toml file.")],
    run: Annotated[Optional[str], typer.Option("--run", help="The run's label (default: the first).")] = None,
    host: Annotated[str, typer.Option(
        "--host", help="The address to bind (default loopback: nothing outside this machine "
                       "reaches the robot).")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="The UDP port (0: the system chooses; "
                                                     "the first line printed tells).")] = 0,
    peer: Annotated[Optional[str], typer.Option(
        "--peer", metavar="HOST[:PORT]",
        help="The only controller accepted (default: the first that sends a valid HELLO).")] = None,
    clock: Annotated[str, typer.Option(
        "--clock", metavar="{realtime,locked}",
        help="Step every period of wall time, or one period per command packet.")] = "realtime",
    watchdog: Annotated[Optional[float], typer.Option(
        "--watchdog", metavar="S",
        help="Brake after this many seconds without a valid command (default: 10 periods, "
             "at least 20 ms realtime, 0.5 s locked).")] = None,
    fault: Annotated[Optional[list[str]], typer.Option(
        "--fault", metavar="SPEC",
        help="A sensor fault to inject, repeatable: KIND@TIME[:VALUE][/DURATION][#JOINT] with "
             "KIND dropout, nan, spike, stuck or overload, e.g. nan@2.0, spike@1.5:0.5 (rad), "
             "overload@1:120 (N), dropout@1s/50ms.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout at the end.")] = False,
) -> None:
    """Serve a scenario's simulated joint over UDP: a robot process for ``forcekit run --backend``.

    Prints ``listening on udp://HOST:PORT`` first (on stderr, and on stdout
    without --json), serves one run, then prints its report.  The robot has
    its own watchdog: no valid command for --watchdog seconds and it brakes
    (zero torque, then holds) and says why.  Exit status 0 when the run ended
    (its last cycle or the controller's BYE), 1 when the robot stopped itself
    (watchdog, fault) or was interrupted mid-run, 2 on bad input (a port in use, ...).
    """
    from ..runtime import RobotServer, SensorFaults, SimulatedJoint, Status, parse_faults
    from ..studies import load_scenario, require_command

    with _errors_exit_2(), flags_named(_ROBOT_FLAGS):
        if clock not in ("realtime", "locked"):
            raise ParameterError(f"--clock = {clock!r}: expected realtime or locked")
        faults = parse_faults(fault or ())       # bad spellings refused before anything binds
        sc = load_scenario(scenario)
        require_command(sc, "run", scenario)   # what `run` drives, the robot serves
        runs = {r.label: r for r in getattr(sc, "runs", ())}
        if not runs:
            raise ParameterError(f"scenario {scenario!r} has no simulation runs to serve")
        if run is not None and run not in runs:
            raise ParameterError(f"--run = {run!r}: expected one of {', '.join(map(repr, runs))}")
        spec = runs[run] if run is not None else next(iter(runs.values()))
        joint = SimulatedJoint(sc.model, **sc.world(spec))
        # its compiled code loaded now, so that a HELLO is answered at once
        joint.start(float(spec.controller.Ts), 1)
        joint.warm_up()
        server = RobotServer(SensorFaults(joint, faults) if faults else joint, host=host, port=port,
                             peer=peer, clock=clock, watchdog=watchdog, runs=1)
    handler = _StderrEvents()
    logger = logging.getLogger("forcekit.runtime.robot")
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    interrupted = False
    try:
        line = f"listening on {server.url}"
        typer.echo(line, err=True)
        if not as_json:
            typer.echo(line)
        sys.stdout.flush()
        server.serve_forever()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        server.close()                   # brakes a run still on, closes the socket
        logger.removeHandler(handler)
    doc = dict(server.report(), scenario=sc.name, run=spec.label, interrupted=interrupted,
               faults=[f.to_dict() for f in faults])
    if as_json:
        typer.echo(json.dumps(_plain(doc), allow_nan=False))
    else:
        _print_robot(doc)
    idle = server.status is Status.WAITING
    ended = server.status is Status.ENDED and not interrupted
    raise typer.Exit(code=0 if ended or idle else 1)


def _print_robot(doc: dict) -> None:
    table = Table("quantity", "value", title=escape(
        f"forcekit robot-sim {doc['scenario']} / {doc['run']}: {doc['status']}"))
    counts = doc["counts"]
    dropped = ", ".join(f"{counts[k]} {k}" for k in ("malformed", "foreign", "unexpected", "old",
                                                     "duplicate"))
    watchdog = doc["watchdog"]
    rows = [("address", doc["address"]), ("peer", doc["peer"] or "-"),
            ("clock", doc["clock"]), ("cycles", doc["cycle"]),
            ("watchdog", "-" if watchdog is None or not math.isfinite(watchdog)
             else f"{watchdog * 1e3:.4g} ms"),
            ("packets", f"{counts['commands']} commands applied, {counts['states']} states sent"),
            ("dropped", dropped), ("stopped because", doc["reason"] or "-")]
    for name, value in rows:
        table.add_row(escape(name), escape(str(value)))
    _console().print(table)
