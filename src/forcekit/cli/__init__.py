"""The ``forcekit`` command line: a thin layer over scenarios, designs and the report.

Exit status: 0 on success, 1 when ``reproduce`` finds a failing check, 2 on any
error (bad scenario, bad option, bad model file, unwritable output); errors go to
stderr as ``error: ...``, print nothing on stdout and leave ``--out`` untouched.
"""

from __future__ import annotations

import sys
import warnings

from . import _scenarios, _design, _certify, _identify, _runtime, _robot, _excite  # noqa: F401,I001  (register the commands, in this order)
from . import _arm  # noqa: F401,E402  (forcekit arm: arms from description files)
from ._base import app

__all__ = ["app", "main"]


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as the command line's other messages: ``warning: ...`` on stderr."""
    print(f"warning: {message}", file=sys.stderr if file is None else file)


def main() -> None:
    """Run the command line (the ``forcekit`` entry point, ``python -m forcekit``)."""
    # Python hides DeprecationWarning outside __main__: show forcekit's own (an old
    # spelling in a scenario or model file) so that a user learns of them in time
    warnings.filterwarnings("default", category=DeprecationWarning, module=r"forcekit(\.|$)")
    warnings.showwarning = _show_warning
    app(prog_name="forcekit")
