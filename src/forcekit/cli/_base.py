"""The Typer application and the helpers every command shares."""

from __future__ import annotations

import contextlib
import re
import sys
from collections.abc import Iterator
from typing import Annotated, Any

import typer
from rich.console import Console
from typer.core import TyperCommand

from .. import __version__
from .._core.errors import ForcekitError
from .._core.io import check_output_file, json_safe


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


# --- one vocabulary: renamed flags keep working one release, with a message on stderr -----

def _renamed(args: list[str], renamed: dict[str, str]) -> list[str]:
    out: list[str] = []
    for i, arg in enumerate(args):
        if arg == "--":                       # everything after it is positional
            return out + args[i:]
        name, eq, value = arg.partition("=")
        if name in renamed:
            typer.echo(f"warning: {name} is deprecated; use {renamed[name]} (the old spelling "
                       "goes in the next release)", err=True)
            arg = renamed[name] + eq + value
        out.append(arg)
    return out


class _RenamedFlagsCommand(TyperCommand):
    """A command that also accepts the old spellings in ``renamed`` (hidden from --help)."""

    renamed: dict[str, str] = {}

    def parse_args(self, ctx, args):
        return super().parse_args(ctx, _renamed(list(args), self.renamed))

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.renamed:
            note = "Deprecated spellings, accepted until the next release: " + ", ".join(
                f"{old} (now {new})" for old, new in self.renamed.items()) + "."
            self.epilog = f"{self.epilog}\n\n{note}" if self.epilog else note


def renamed_flags(renamed: dict[str, str]) -> type[TyperCommand]:
    """A command class (``@app.command(cls=...)``) that maps old flag spellings to new ones."""
    return type("RenamedFlagsCommand", (_RenamedFlagsCommand,), {"renamed": dict(renamed)})


@contextlib.contextmanager
def flags_named(fields: dict[str, str]) -> Iterator[None]:
    """Errors of the library name what the user typed: ``ImpedanceController.K = -1`` or
    ``K = -1`` becomes ``--stiffness = -1`` (``fields``: parameter or field -> flag)."""
    try:
        yield
    except ForcekitError as exc:
        text = str(exc)
        match = re.match(r"(?:[A-Za-z_][\w.]*\.)?([A-Za-z_]\w*) = ", text)
        if match is None or match.group(1) not in fields:
            raise
        raise type(exc)(f"{fields[match.group(1)]} = {text[match.end():]}") from None


# --- output options: one rule for every path a command writes (see forcekit._core.io) -------------

_OVERWRITE_HELP = ("Replace output files that already exist (in an --out folder only the ones "
                   "forcekit wrote there); without it an existing output is refused.")
#: eager, so that the file options' callbacks below see it whatever the order on the line
OverwriteOption = Annotated[bool, typer.Option("--overwrite", is_eager=True, help=_OVERWRITE_HELP)]


def output_file_option(ctx: typer.Context, param: typer.CallbackParam, value):
    """Callback of a FILE output option: its folder must exist; an existing file needs --overwrite."""
    if value is not None:
        with _errors_exit_2():
            check_output_file(value, option=max(param.opts, key=len),
                              overwrite=bool(ctx.params.get("overwrite")))
    return value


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
