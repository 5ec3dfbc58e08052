"""``forcekit excite``: an identification experiment on a robot, recorded for ``forcekit identify``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError

from ._base import OverwriteOption, _console, _errors_exit_2, _fmt, _plain, app, flags_named
from ._runtime import DEFAULT_FORCE_LIMIT, _limit, _limits_range, _new_log_option, _warn_off

#: The signal options of each generator of forcekit.identification: flag -> keyword.
_SIGNAL_KEYWORDS: dict[str, dict[str, str]] = {
    "prbs": {"--amplitude": "amplitude", "--frequency": "dominating_frequency",
             "--clock-period": "clock_period", "--offset": "offset", "--method": "method",
             "--seed": "seed"},
    "step": {"--amplitude": "amplitude", "--start": "start", "--offset": "offset"},
    "ramp": {"--slope": "slope", "--start": "start", "--offset": "offset",
             "--amplitude": "amplitude"},
    "sinusoid": {"--amplitude": "amplitude", "--frequency": "frequency", "--phase": "phase",
                 "--offset": "offset"},
    "chirp": {"--amplitude": "amplitude", "--f0": "f0", "--f1": "f1", "--method": "method",
              "--phase": "phase", "--offset": "offset"},
    "multisine": {"--amplitude": "amplitude", "--f-min": "f_min", "--f-max": "f_max",
                  "--period": "period", "--phases": "phases", "--seed": "seed",
                  "--offset": "offset"},
}
#: What each signal cannot do without.
_REQUIRED = {"prbs": ("--amplitude",), "step": ("--amplitude",), "ramp": ("--slope",),
             "sinusoid": ("--amplitude", "--frequency"), "chirp": ("--amplitude", "--f0", "--f1"),
             "multisine": ("--amplitude", "--f-min", "--f-max")}
_UNIT = {"torque": "Nm", "position": "rad", "velocity": "rad/s"}
_FORMATS = ("csv", "parquet", "mat")
# the generators' and the limits' parameter names -> the flags (errors name what was typed)
_EXCITE_FLAGS = {"amplitude": "--amplitude", "dominating_frequency": "--frequency",
                 "frequency": "--frequency", "clock_period": "--clock-period", "offset": "--offset",
                 "seed": "--seed", "start": "--start", "slope": "--slope", "phase": "--phase",
                 "f0": "--f0", "f1": "--f1", "f_min": "--f-min", "f_max": "--f-max",
                 "period": "--period", "phases": "--phases", "duration": "--duration", "Ts": "--Ts",
                 "torque": "--torque-limit", "torque_rate": "--torque-rate",
                 "force": "--force-limit", "position": "--position-limits",
                 "velocity": "--velocity-limit", "kp": "--kp", "kv": "--kv", "ki": "--ki",
                 "velocity_filter": "--velocity-filter", "stale_cycles": "--stale-cycles",
                 "missed_deadlines": "--missed-deadlines", "clock": "--clock", "limit": "--torque-limit",
                 "backend": "--backend"}


def build_excitation(signal: str, duration: float, Ts: float, given: dict[str, Any]):
    """The Excitation of ``--signal`` from the flags given (flag -> value, None when absent).

    Raises
    ------
    ParameterError
        An unknown signal, a flag that is not one of the signal's, a missing one,
        or values the generator refuses (named by their flags).
    """
    from .. import identification as ident

    if signal not in _SIGNAL_KEYWORDS:
        raise ParameterError(f"--signal = {signal!r}: expected one of {', '.join(_SIGNAL_KEYWORDS)}")
    own = _SIGNAL_KEYWORDS[signal]
    present = {flag: value for flag, value in given.items() if value is not None}
    foreign = [flag for flag in present if flag not in own]
    if foreign:
        raise ParameterError(f"{', '.join(foreign)}: not an option of --signal {signal}: expected "
                             f"{', '.join(own)}")
    missing = [flag for flag in _REQUIRED[signal] if flag not in present]
    if missing:
        raise ParameterError(f"--signal {signal} needs {', '.join(missing)}")
    kwargs = {own[flag]: value for flag, value in present.items()}
    with flags_named(_EXCITE_FLAGS):
        return getattr(ident, signal)(duration, Ts, **kwargs)


def excitation_backend(target: str, run: str | None, url: str | None = None,
                       clock: str = "simulated"):
    """(the robot, its default torque limit (Nm), a label) for ``SCENARIO_OR_MODEL``.

    Without ``url`` the robot is in process: for a registered scenario or a
    scenario file the simulated joint of its run ``run`` (default the first),
    the world ``forcekit run`` would meet; for a model file (``forcekit identify
    --out``, ``forcekit.models.save_model``) that joint alone, free.  With
    ``url`` (``udp://HOST:PORT``) it is the robot there (``forcekit robot-sim``
    serving that world), as ``forcekit run --backend`` builds it; the target
    then gives the default torque limit and the label.
    """
    from .._core.io import read_toml
    from ..runtime import SimulatedJoint
    from ..studies import load_scenario
    from ._robot import run_backend

    path = Path(target)
    if path.suffix.lower() == ".toml" and path.is_file():
        data = read_toml(path, "scenario or model")
        if "scenario" not in data:            # a model file: the joint alone
            from ..models import load_model

            if run is not None:
                raise ParameterError(f"--run = {run!r}: {target} is a model file, which has no runs")
            model = load_model(path)
            where = f"model {path.name}" + (f" at {url}" if url is not None else "")
            if url is None and clock != "locked":
                return SimulatedJoint(model), math.inf, where
            return run_backend(url, clock, None, None), math.inf, where
    sc = load_scenario(target)
    runs = {r.label: r for r in getattr(sc, "runs", ())}
    if not runs:
        raise ParameterError(f"scenario {target!r} has no simulated world to excite (a Python-defined "
                             "study): expected a scenario file or a model file")
    if run is not None and run not in runs:
        raise ParameterError(f"--run = {run!r}: expected one of {', '.join(map(repr, runs))}")
    spec = runs[run] if run is not None else next(iter(runs.values()))
    torque_limit = float(getattr(spec.controller, "torque_limit", math.inf))
    where = f"{sc.name} / {spec.label}" + (f" at {url}" if url is not None else "")
    return run_backend(url, clock, sc, spec), torque_limit, where


@app.command("excite")
def excite_command(
    target: Annotated[str, typer.Argument(
        metavar="SCENARIO_OR_MODEL",
        help="A registered scenario, a scenario file (the world of its run) or a model file "
             "(the joint alone).")],
    signal: Annotated[str, typer.Option(
        "--signal", metavar="{prbs,step,ramp,sinusoid,chirp,multisine}",
        help="The excitation (forcekit.identification's generators).")],
    duration: Annotated[float, typer.Option("--duration", help="Length (s), a whole number of periods.")],
    out: Annotated[Path, typer.Option(
        "--out", metavar="DIR",
        help="Folder (created) for DIR/data.csv (or .parquet, .mat: --format), the data set "
             "forcekit identify reads: input torque (Nm, applied), outputs position (rad) and "
             "force (N), time, Ts.")],
    as_: Annotated[str, typer.Option(
        "--as", metavar="{torque,position,velocity}",
        help="The signal is a motor torque, or a position/velocity reference of the robot's own "
             "servo (the recorded input is then the torque the servo applied).")] = "torque",
    amplitude: Annotated[Optional[float], typer.Option(
        "--amplitude", help="Amplitude (Nm, rad or rad/s by --as); ramp: where it saturates.")] = None,
    frequency: Annotated[Optional[float], typer.Option(
        "--frequency", help="prbs: dominating frequency (Hz; thesis: 20); sinusoid: frequency (Hz).")] = None,
    clock_period: Annotated[Optional[float], typer.Option(
        "--clock-period", help="prbs: the bit length (s), instead of --frequency.")] = None,
    offset: Annotated[Optional[float], typer.Option("--offset", help="Mean level.")] = None,
    method: Annotated[Optional[str], typer.Option(
        "--method", help="prbs: mls or random; chirp: linear or logarithmic.")] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", help="prbs, multisine: random seed.")] = None,
    start: Annotated[Optional[float], typer.Option("--start", help="step, ramp: start time (s).")] = None,
    slope: Annotated[Optional[float], typer.Option("--slope", help="ramp: slope (per s).")] = None,
    phase: Annotated[Optional[float], typer.Option("--phase", help="sinusoid, chirp: phase (rad).")] = None,
    f0: Annotated[Optional[float], typer.Option("--f0", help="chirp: start frequency (Hz).")] = None,
    f1: Annotated[Optional[float], typer.Option("--f1", help="chirp: end frequency (Hz).")] = None,
    f_min: Annotated[Optional[float], typer.Option("--f-min", help="multisine: lowest frequency (Hz).")] = None,
    f_max: Annotated[Optional[float], typer.Option("--f-max", help="multisine: highest frequency (Hz).")] = None,
    period: Annotated[Optional[float], typer.Option("--period", help="multisine: period (s).")] = None,
    phases: Annotated[Optional[str], typer.Option(
        "--phases", help="multisine: schroeder, random or zero.")] = None,
    Ts: Annotated[float, typer.Option("--Ts", help="Period (s) of the loop and the data.")] = 0.005,
    run: Annotated[Optional[str], typer.Option("--run", help="The scenario run whose world is used.")] = None,
    clock: Annotated[str, typer.Option(
        "--clock", metavar="{realtime,simulated,locked}",
        help="realtime: keep the wall-clock schedule; simulated: step the in-process joint as fast "
             "as possible; locked: a --backend robot advancing one period per command.")] = "realtime",
    backend: Annotated[Optional[str], typer.Option(
        "--backend", metavar="udp://HOST:PORT",
        help="The robot over UDP (forcekit robot-sim serving SCENARIO_OR_MODEL's world) instead "
             "of the in-process joint; references then use the servo on this side of the link.")] = None,
    log: Annotated[Optional[Path], typer.Option(
        "--log", callback=_new_log_option, help="Also write a flight log (a new file).")] = None,
    torque: Annotated[Optional[str], typer.Option(
        "--torque-limit", metavar="NM|none",
        help="Torque saturation (Nm): the supervisor's, or the servo's with references; default the "
             "scenario controller's torque limit (a model file: none).")] = None,
    torque_rate: Annotated[float, typer.Option("--torque-rate", help="Torque slew limit (Nm/s).")] = math.inf,
    force: Annotated[Optional[str], typer.Option(
        "--force-limit", metavar="N|none",
        help=f"Protective stop above this measured force (N); default {DEFAULT_FORCE_LIMIT:g} N.")] = None,
    position: Annotated[Optional[str], typer.Option(
        "--position-limits", metavar="LOW:HIGH", help="Allowed motor position window (rad).")] = None,
    velocity: Annotated[float, typer.Option(
        "--velocity-limit", help="Protective stop above this motor speed (rad/s).")] = math.inf,
    kp: Annotated[Optional[float], typer.Option(
        "--kp", help="Servo position gain (1/s); default 10.")] = None,
    kv: Annotated[Optional[float], typer.Option(
        "--kv", help="Servo velocity gain (Nm s/rad); default 0.1.")] = None,
    ki: Annotated[Optional[float], typer.Option(
        "--ki", help="Servo velocity integral gain (Nm/rad); default 0.5.")] = None,
    data_format: Annotated[str, typer.Option(
        "--format", metavar="{csv,parquet,mat}", help="The data file's type.")] = "csv",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    overwrite: OverwriteOption = False,
) -> None:
    """Play an excitation on the robot through the runtime loop and record it for identify.

    The signal runs behind the safety supervisor (torque clipped to the limits; a
    force, position or velocity limit stops the robot).  Exit status 0 when it ran
    to the end, 1 after a protective stop (the data up to the stop are written),
    2 on bad input (nothing moved).
    """
    from .._core.io import join_under, output_folder
    from ..runtime import SafetyLimits, run_excitation, write_dataset

    with _errors_exit_2(), flags_named(_EXCITE_FLAGS):
        if data_format not in _FORMATS:
            raise ParameterError(f"--format = {data_format!r}: expected csv, parquet or mat")
        name = f"data.{data_format}"
        with output_folder(out, overwrite=overwrite, names=(name,)):
            pass                         # refused now, before anything moves, if it may not be written
        data_file = join_under(out, name)
        if as_ not in _UNIT:
            raise ParameterError(f"--as = {as_!r}: expected torque, position or velocity")
        if clock not in ("realtime", "simulated", "locked"):
            raise ParameterError(f"--clock = {clock!r}: expected realtime, simulated or locked")
        excitation = build_excitation(signal, duration, Ts, {
            "--amplitude": amplitude, "--frequency": frequency, "--clock-period": clock_period,
            "--offset": offset, "--method": method, "--seed": seed, "--start": start,
            "--slope": slope, "--phase": phase, "--f0": f0, "--f1": f1, "--f-min": f_min,
            "--f-max": f_max, "--period": period, "--phases": phases})
        gains = {name: value for name, value in (("kp", kp), ("kv", kv), ("ki", ki)) if value is not None}
        if gains and as_ == "torque":
            raise ParameterError(f"{', '.join('--' + g for g in gains)}: servo gains with --as torque: "
                                 "expected --as position or velocity")
        force_limit = _limit("--force-limit", force, DEFAULT_FORCE_LIMIT)
        torque_given = _limit("--torque-limit", torque, math.nan)
        robot, default_torque, where = excitation_backend(target, run, backend, clock)
        limits = SafetyLimits(torque=default_torque if math.isnan(torque_given) else torque_given,
                              torque_rate=torque_rate, force=force_limit,
                              position=_limits_range(position), velocity=velocity)
        if not math.isfinite(limits.torque):
            _warn_off("--torque-limit", "the torque is not saturated"
                      + (" by the supervisor" if as_ == "torque" else " by the servo"))
        result = run_excitation(robot, excitation, as_=as_, limits=limits, clock=clock, log=log,
                                servo=gains or None, meta={"target": where})
        with output_folder(out, overwrite=overwrite):
            write_dataset(result.data, data_file)
    doc = dict(result.to_dict(), data=str(data_file))
    doc["target"] = where
    if as_json:
        typer.echo(json.dumps(_plain(doc), allow_nan=False))
    else:
        _print_excitation(doc)
    raise typer.Exit(code=0 if result.completed else 1)


def _print_excitation(doc: dict) -> None:
    lo_u, hi_u = doc["torque_range"]
    lo_q, hi_q = doc["position_range"]
    table = Table("quantity", "value", title=escape(
        f"forcekit excite {doc['target']}: {doc['signal']} as {doc['mode']}, {doc['status']}"))
    rows = [("samples", f"{doc['samples']} at Ts = {doc['Ts']:g} s ({_fmt(doc['duration'])} s)"),
            ("applied torque", f"{_fmt(lo_u)} .. {_fmt(hi_u)} Nm"),
            ("measured position", f"{_fmt(lo_q)} .. {_fmt(hi_q)} rad"),
            ("data", doc["data"])]
    if doc["fault"]:
        rows.append(("fault", f"{doc['fault']['kind']} at t = {_fmt(doc['fault']['t'])} s: "
                              f"{doc['fault']['message']}"))
    if doc["log"]:
        rows.append(("log", doc["log"]))
    for name, value in rows:
        table.add_row(escape(name), escape(str(value)))
    _console().print(table)
