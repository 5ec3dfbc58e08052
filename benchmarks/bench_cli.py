"""Start-up time of the ``forcekit`` command (measurements, not tests; nothing asserts).

Three commands a user types first, each in a fresh interpreter (the import cost
is the start-up cost): ``forcekit --help``, ``forcekit scenarios`` and
``forcekit simulate bad.toml`` (a malformed scenario file, refused with exit 2),
and ``forcekit simulate bad_value.toml`` (well-formed, a negative stiffness: the
schema refuses it, exit 2).
Printed: the median and the range of the wall times of several fresh processes,
beside two baselines measured the same way, minutes apart at most:
``python -c pass`` (the interpreter alone) and ``python -c "import numpy"``;
and which heavy libraries each command loaded (none is the aim: SciPy,
python-control, numba, CVXPY and Matplotlib load inside the functions that use
them).  Target: each command under 1 s on an idle 2-core machine.

Run:  PYTHONPATH=src python benchmarks/bench_cli.py [--runs 7]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from _harness import cpu_name  # noqa: E402

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src"
HEAVY = ("scipy", "control", "numba", "cvxpy", "matplotlib", "pandas", "pyarrow")
# runs the command line as the entry point does, then reports the heavy modules it loaded
PROBE = """
import json, sys
from forcekit.cli import app
try:
    app({args!r}, prog_name="forcekit")
except SystemExit:
    pass
print(json.dumps(sorted(m for m in {heavy!r} if m in sys.modules)), file=sys.stderr)
"""
console = Console(width=120, highlight=False, markup=False)


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(SRC), os.environ.get("PYTHONPATH"))
                                                        if p)}


def fresh_times(code: str, runs: int) -> tuple[list[float], str]:
    """Wall times (s) of ``runs`` fresh ``python -c code`` processes, and the last one's stderr."""
    times, err = [], ""
    for _ in range(runs):
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_env())
        times.append(time.perf_counter() - t0)
        err = done.stderr
    return times, err


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=7, help="fresh processes per command")
    args = ap.parse_args()
    import forcekit

    console.print(f"forcekit {forcekit.__version__} start-up benchmark, "
                  f"{datetime.datetime.now().isoformat(timespec='seconds')}")
    console.print(f"{os.cpu_count()} cores, {cpu_name()}; Python {platform.python_version()}; "
                  f"load average {os.getloadavg()[0]:.2f}; {args.runs} fresh processes each")
    with tempfile.TemporaryDirectory() as tmp:
        bad = Path(tmp) / "bad.toml"
        bad.write_text("[scenario\nname = ")
        from forcekit.studies import scenario_directory

        bad_value = Path(tmp) / "bad_value.toml"
        bad_value.write_text((scenario_directory() / "fig5.4.toml").read_text()
                             .replace("\nk = 5.0", "\nk = -5.0", 1))
        cases = [("python -c pass (baseline)", "pass", None),
                 ('python -c "import numpy" (baseline)', "import numpy", None),
                 ("forcekit --help", PROBE.format(args=["--help"], heavy=HEAVY), True),
                 ("forcekit scenarios", PROBE.format(args=["scenarios"], heavy=HEAVY), True),
                 ("forcekit simulate bad.toml (exit 2)",
                  PROBE.format(args=["simulate", str(bad)], heavy=HEAVY), True),
                 ("forcekit simulate bad_value.toml (exit 2)",
                  PROBE.format(args=["simulate", str(bad_value)], heavy=HEAVY), True)]
        table = Table("command", "median s", "min s", "max s", "x python", "x numpy", "< 1 s",
                      "heavy libraries loaded", title="start-up, fresh interpreter each run")
        base: dict[str, float] = {}
        for name, code, is_forcekit in cases:
            times, err = fresh_times(code, args.runs)
            med = statistics.median(times)
            base.setdefault("python" if code == "pass" else "numpy", med) if not is_forcekit else None
            loaded = "-"
            if is_forcekit:
                try:
                    loaded = ", ".join(json.loads(err.strip().splitlines()[-1])) or "none"
                except (ValueError, IndexError):
                    loaded = "?"
            table.add_row(name, f"{med:.3f}", f"{min(times):.3f}", f"{max(times):.3f}",
                          f"{med / base['python']:.1f}", f"{med / base['numpy']:.1f}" if "numpy" in base else "-",
                          ("yes" if med < 1.0 else "no") if is_forcekit else "-", loaded)
    console.print(table)
    console.print("The machine is shared: compare the ratios to the baselines, measured in the same "
                  "way minutes apart, rather than the absolute times. What remains above numpy is "
                  "Typer/Rich (and Typer's pydantic) and the scenario files' TOML.")


if __name__ == "__main__":
    main()
