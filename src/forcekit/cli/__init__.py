"""The ``forcekit`` command line: a thin layer over scenarios, designs and the report.

Exit status: 0 on success, 1 when ``reproduce`` finds a failing check, 2 on any
error (bad scenario, bad option, bad model file, unwritable output); errors go to
stderr as ``error: ...``, print nothing on stdout and leave ``--out`` untouched.
"""

from __future__ import annotations

from . import _scenarios, _design, _certify, _identify, _runtime  # noqa: F401,I001  (register the commands, in this order)
from ._base import app

__all__ = ["app", "main"]


def main() -> None:
    """Run the command line (the ``forcekit`` entry point, ``python -m forcekit``)."""
    app(prog_name="forcekit")
