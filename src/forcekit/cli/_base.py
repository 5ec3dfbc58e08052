"""The Typer application and the helpers every command shares."""

from __future__ import annotations

import contextlib
import re
import sys
from collections.abc import Iterator
from typing import Annotated, Any

import typer
from rich.console import Console

from .. import __version__
from .._errors import ForcekitError
from .._io import json_safe


app = typer.Typer(
    name="forcekit",
    help="Force control of flexible robot joints: simulate the thesis' case studies and "
         "reproduce its numbers (Henriksson 2000).",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)


@contextlib.contextmanager
def _errors_exit_2() -> Iterator[None]:
    try:
        yield
    except (ForcekitError, OSError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(code=2) from None


def _version(value: bool) -> None:
    if value:
        typer.echo(f"forcekit {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Force control of flexible robot joints (Henriksson 2000, reproduced)."""


def _progress_bar(total: int, enabled: bool):
    """(context manager, advance callable) for a Rich bar on stderr, or do-nothing ones."""
    if not enabled:
        return contextlib.nullcontext(), None
    from rich.progress import Progress

    bar = Progress(console=Console(stderr=True), transient=True)
    task = bar.add_task("simulating", total=total)
    return bar, lambda n=1: bar.advance(task, n)


def slug(label: str) -> str:
    """A file-name-safe form of a run label: ``"K=1, D=0.5"`` -> ``"K-1-D-0.5"``."""
    return re.sub(r"[^A-Za-z0-9.]+", "-", label).strip("-.") or "run"


def _console() -> Console:
    """Rich console on stdout; wide enough for the tables when it is not a terminal."""
    return Console() if sys.stdout.isatty() else Console(width=140)


def _plain(obj: Any) -> Any:
    """JSON-safe copy for ``--json`` output: non-finite floats None, unknown objects str."""
    return json_safe(obj, str)


def _fmt(value: Any) -> str:
    return "-" if value is None else f"{value:.6g}"
