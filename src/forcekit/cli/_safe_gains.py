"""``forcekit map safe-gains``: the (K, D) region certified robustly against a range of walls."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.markup import escape
from rich.table import Table

from .._core.errors import ParameterError
from ._base import OverwriteOption, _console, _errors_exit_2, _plain, flags_named

__all__ = ["safe_gains_command", "safe_gains_click_command", "with_safe_gains"]

_AXIS_HELP = "a list a,b,c, START:STOP:NUM or START:STOP:NUM:log"
#: the library's parameter names -> the flags (errors name what the user typed)
_FLAGS = {"K": "--stiffness-grid", "D": "--damping-grid", "Kc": "--Kc", "Ti": "--Ti", "R": "--weight-R",
          "q3": "--weight-q3", "q4": "--weight-q4", "observer": "--observer", "xc": "--xc", "xr": "--xr",
          "duration": "--duration", "k_range": "--k-range", "damping_range": "--damping-range",
          "refine": "--refine", "verify_samples": "--verify-samples", "seed": "--seed",
          "method": "--method"}
#: law -> the flags of its parameters (the flag -> the MapSpec parameter)
_LAW_FLAGS = {"p": {"--Kc": "Kc"}, "pi": {"--Kc": "Kc", "--Ti": "Ti"},
              "observer": {"--weight-R": "R", "--weight-q3": "q3", "--weight-q4": "q4", "--observer": "observer"}}
_NAMES = ("safe-gains.png", "safe-gains.csv", "safe-gains.json")

safe_gains_app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)


@safe_gains_app.command("safe-gains")
def safe_gains_command(
    controller: Annotated[str, typer.Option(
        "--controller", metavar="{p,pi,observer}",
        help="P (5.3)/(5.8) or PI (5.4)/(5.9) impedance control, or observer-based impedance "
             "control (6.8) with LQR feedback and a Butterworth observer designed at each (K, D).")],
    k_range: Annotated[tuple[float, float], typer.Option(
        "--k-range", metavar="KMIN KMAX", help="The environment's contact stiffness range (N/rad).")],
    stiffness: Annotated[str, typer.Option(
        "--stiffness-grid", metavar="AXIS",
        help=f"Desired stiffness K (N/rad; observer: the LQR weight K); {_AXIS_HELP}.")],
    damping: Annotated[str, typer.Option(
        "--damping-grid", metavar="AXIS",
        help=f"Desired damping D (N s/rad; observer: the LQR weight D); {_AXIS_HELP}.")],
    damping_range: Annotated[tuple[float, float], typer.Option(
        "--damping-range", metavar="CMIN CMAX",
        help="The environment's contact damping range (N s/rad).")] = (0.0, 0.0),
    Kc: Annotated[Optional[float], typer.Option("--Kc", help="p, pi: regulator gain (Nm/N); 0.02.")] = None,
    Ti: Annotated[Optional[float], typer.Option("--Ti", help="pi: integral time (s); 2.")] = None,
    R: Annotated[Optional[float], typer.Option("--weight-R", help="observer: LQR weight on the torque; 1000.")
                 ] = None,
    q3: Annotated[Optional[float], typer.Option("--weight-q3", help="observer: LQR weight on the arm "
                                                                    "position; 0.01.")] = None,
    q4: Annotated[Optional[float], typer.Option("--weight-q4", help="observer: LQR weight on the arm "
                                                                    "velocity; 0.01.")] = None,
    observer: Annotated[Optional[float], typer.Option(
        "--observer", metavar="RADIUS", help="observer: radius of the Butterworth poles (rad/s); 110.")] = None,
    xc: Annotated[float, typer.Option("--xc", help="Surface (rad).")] = 7.0,
    xr: Annotated[float, typer.Option("--xr", help="Reference (rad).")] = 10.0,
    method: Annotated[str, typer.Option("--method", metavar="{piecewise,quadratic}",
                                        help="The Lyapunov function sought.")] = "piecewise",
    solver: Annotated[str, typer.Option("--solver", metavar="NAME", help="CVXPY solver of the LMIs.")
                      ] = "CLARABEL",
    refine: Annotated[int, typer.Option("--refine", help="Cell refinements tried when the LMIs fail.")] = 2,
    verify_samples: Annotated[int, typer.Option(
        "--verify-samples", help="Walls sampled inside the box by the independent verification.")] = 2000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the verification's sample.")] = 0,
    duration: Annotated[float, typer.Option("--duration", help="Simulated time of each run (s).")] = 20.0,
    executor: Annotated[str, typer.Option(
        "--executor", metavar="{process,dask,serial}",
        help="Local processes, a Dask cluster (--scheduler, or a local one), or this process.")] = "process",
    workers: Annotated[int, typer.Option("--workers", help="Processes (local or local Dask cluster).")] = 2,
    scheduler: Annotated[Optional[str], typer.Option(
        "--scheduler", metavar="ADDRESS", help="A running Dask scheduler, e.g. tcp://host:8786.")] = None,
    store: Annotated[Optional[Path], typer.Option(
        "--store", metavar="FILE", help="JSON-lines store of finished points, resumed when it exists "
                                        "(default OUT/safe-gains.jsonl with --out); its folder must exist.")
    ] = None,
    resume: Annotated[bool, typer.Option("--resume/--no-resume",
                                         help="Reuse the points already in the store.")] = True,
    out: Annotated[Optional[Path], typer.Option(
        "--out", metavar="DIR", help="Folder (created) for safe-gains.png, .csv and .json.")] = None,
    progress: Annotated[Optional[bool], typer.Option(
        "--progress/--no-progress", help="Progress bar (default: when stderr is a terminal).")] = None,
    model: Annotated[Optional[Path], typer.Option(
        "--model", metavar="FILE", help="A TOML model file; default the thesis' eq. (4.7).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    overwrite: OverwriteOption = False,
) -> None:
    """The (K, D) region certified robustly over the walls' box, beside the simulated outcome."""
    from .._core.io import atomic_write_bytes, atomic_write_text, join_under, output_folder, require_parent
    from ..analysis import check_solver
    from ..studies import (check_store, parse_axis, run_map, safe_gain_counts, safe_gain_figure,
                           safe_gain_spec)
    from ._certify import _model

    with _errors_exit_2(), flags_named(_FLAGS):
        if controller not in _LAW_FLAGS:
            raise ParameterError(f"--controller = {controller!r}: expected p, pi or observer")
        if executor not in ("process", "dask", "serial"):
            raise ParameterError(f"--executor = {executor!r}: expected process, dask or serial")
        if workers < 1:
            raise ParameterError(f"--workers = {workers}: expected an integer >= 1")
        for flag, value in (("--refine", refine), ("--verify-samples", verify_samples), ("--seed", seed)):
            if value < 0:
                raise ParameterError(f"{flag} = {value}: expected an integer >= 0")
        solver = check_solver(solver)
        given = {"--Kc": Kc, "--Ti": Ti, "--weight-R": R, "--weight-q3": q3, "--weight-q4": q4,
                 "--observer": observer}
        fixed = {}
        for flag, value in given.items():
            if value is None:
                continue
            if flag not in _LAW_FLAGS[controller]:
                raise ParameterError(f"{flag} = {value:g}: not a parameter of --controller {controller} "
                                     f"(those are {', '.join(_LAW_FLAGS[controller]) or 'none'})")
            fixed[_LAW_FLAGS[controller][flag]] = value
        spec = safe_gain_spec(controller, k_range, parse_axis("stiffness-grid", stiffness),
                              parse_axis("damping-grid", damping), damping_range=damping_range,
                              model=_model(model), xc=xc, xr=xr, method=method, solver=solver, refine=refine,
                              verify_samples=verify_samples, seed=seed, duration=duration, **fixed)
        if store is not None:
            require_parent(store, option="--store")      # an existing store is resumed
        with output_folder(out, overwrite=overwrite, names=_NAMES) if out is not None else _nothing():
            if store is None and out is not None:
                store = join_under(out, "safe-gains.jsonl")
            if store is not None:
                check_store(store, option="--store")
            show = sys.stderr.isatty() if progress is None else progress
            smap = run_map(spec, store=store, resume=resume, executor=executor, workers=workers,
                           scheduler=scheduler, progress=show)
            counts = safe_gain_counts(smap)
            summary = {"kind": "safe-gains", "controller": controller, "k_range": list(k_range),
                       "damping_range": list(damping_range), "points": spec.size, "computed": smap.computed,
                       "reused": smap.reused, "seconds": smap.seconds, "counts": counts,
                       "certified": sum(1 for r in smap.records if r.get("certified") is True),
                       "store": None if smap.store is None else str(smap.store)}
            if out is not None:
                from ..report import draw_figure, figure_png

                figure, table, doc = (join_under(out, name) for name in _NAMES)
                atomic_write_bytes(figure, figure_png(draw_figure(safe_gain_figure(smap))))
                smap.to_csv(table)
                summary.update(figure=str(figure), table=str(table))
                atomic_write_text(doc, json.dumps(_plain({**spec.to_dict(), **summary}), indent=2) + "\n")
    if as_json:
        typer.echo(json.dumps(_plain(summary), allow_nan=False))
        return
    view = Table("outcome (certificate / simulation)", "points", title=escape(
        f"forcekit map safe-gains --controller {controller}, k in [{k_range[0]:g}, {k_range[1]:g}]: "
        f"{spec.size} points, {smap.computed} computed, {smap.reused} reused, {smap.seconds:.1f} s"))
    for name, count in counts.items():
        view.add_row(escape(name), str(count))
    console = _console()
    console.print(view)
    if out is not None:
        console.print(escape(f"figure: {summary['figure']}; table: {summary['table']}"))


def _nothing():
    import contextlib

    return contextlib.nullcontext()


def safe_gains_click_command():
    """The click command of ``forcekit map safe-gains`` (dispatched to by ``forcekit map``)."""
    return typer.main.get_command(safe_gains_app)


def with_safe_gains(command_class: type) -> type:
    """``command_class`` (of ``forcekit map KIND``) that hands ``forcekit map safe-gains ...`` on.

    ``forcekit map`` stays one command with the map kind as its argument; only
    a first argument ``safe-gains`` is parsed, with its own flags, by
    :func:`safe_gains_command`.
    """
    def make_context(self, info_name, args, parent=None, **extra):
        if args and args[0] == "safe-gains":
            return safe_gains_click_command().make_context(f"{info_name} safe-gains", list(args[1:]),
                                                           parent=parent, **extra)
        return command_class.make_context(self, info_name, args, parent=parent, **extra)

    return type(command_class.__name__, (command_class,), {"make_context": make_context})
