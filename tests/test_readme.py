"""The README's examples run as written.

The README is read at test time; every fenced block is taken in order:

* ```python blocks run in one fresh Python process, in a temporary folder, in
  the README's order and sharing one namespace (later blocks use the ``joint``,
  ``screen`` and ``law`` of the tour).  A block that raises fails the test,
  with the README line in the traceback.
* ```sh blocks: every line that starts with ``forcekit`` runs in one fresh
  process, in another temporary folder, through the ``forcekit`` entry point
  (``forcekit.cli.main``), in order; each must exit 0, and one with ``--json``
  must print one JSON object.  Lines that are not ``forcekit`` commands
  (``make reproduce``) are not run.
* ```toml blocks are the files the examples read: each is written to the file
  its first line names (``# FILE.toml``), else to ``TABLE.toml`` after its
  first table (``[system]`` -> ``system.toml``), in both folders.
* A file the README names as the reader's own (``my_case.toml``) is stood in
  for by a shipped example (:data:`READERS_FILES`).

Kept out of the fast suite (marked slow, run by ``make test-slow``), because they
run in real time: a Python block that calls ``run_loop`` without
``clock="simulated"``, and ``forcekit run`` without ``--clock simulated``; a
command that reads what such a command writes (``forcekit log run.fklog``)
goes with it.  ``forcekit reproduce`` and ``forcekit map`` take minutes and have
their own tests (tests/report/test_reproduce.py, tests/studies/test_maps.py):
for them, and for the slow commands in the fast test, only the command line is
checked (the subcommand exists and takes the flags as written: the line with
``--help`` appended exits 0).

Blocks that read ``../shared/data`` run against ``FORCEKIT_DATA`` or the
project's ``../shared/data`` (linked beside the temporary folder, so the
README's relative paths hold); without the data they are left out and the
test reports a skip after the rest has run.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

import forcekit

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: files the README names as the reader's own, stood in for by shipped examples
READERS_FILES = {"my_case.toml": ROOT / "scenarios" / "fig5.4.toml"}
#: subcommands too long for any test run here (checked by their own tests)
LONG_COMMANDS = {"reproduce", "map"}
#: a fresh process should not take longer than this (s); the fast blocks take ~20 s
TIMEOUT = 600


@dataclass(frozen=True)
class Block:
    """One fenced block of the README: its language, first line number and text."""

    lang: str
    line: int
    text: str


def readme_blocks(text: str) -> list[Block]:
    """Every fenced block (```lang ... ```), in order, with the line its code starts on."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = re.match(r"^```(\S*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        start, body = i + 2, []
        i += 1
        while i < len(lines) and not lines[i].startswith("```"):
            body.append(lines[i])
            i += 1
        blocks.append(Block(m.group(1).lower(), start, "\n".join(body) + "\n"))
        i += 1
    return blocks


def _data_directory() -> Path:
    env = os.environ.get("FORCEKIT_DATA")
    return Path(env) if env else ROOT.parent / "shared" / "data"


def _needs_data(text: str) -> bool:
    return "shared/data" in text or "FORCEKIT_DATA" in text


def _is_realtime_python(block: Block) -> bool:
    return "run_loop(" in block.text and not re.search(r"clock\s*=\s*['\"]simulated['\"]", block.text)


def _toml_files(blocks: list[Block]) -> dict[str, str]:
    files: dict[str, str] = {}
    for b in blocks:
        if b.lang != "toml":
            continue
        first = b.text.lstrip().splitlines()[0] if b.text.strip() else ""
        named = re.match(r"#\s*([\w.-]+\.toml)\s*$", first)
        table = re.search(r"^\s*\[\[?([A-Za-z_][\w-]*)", b.text, re.M)
        name = named.group(1) if named else (f"{table.group(1)}.toml" if table else None)
        if name:
            files[name] = b.text
    return files


def _folder(base: Path, name: str, files: dict[str, str]) -> Path:
    """``base/name`` as the working folder, ``base/shared/data`` linked to the data."""
    work = base / name
    work.mkdir()
    for fname, text in files.items():
        (work / fname).write_text(text)
    for fname, source in READERS_FILES.items():
        if not (work / fname).exists() and source.exists():
            (work / fname).write_text(source.read_text())
    data = _data_directory()
    shared = base / "shared"
    if data.is_dir() and not shared.exists():
        shared.mkdir()
        (shared / "data").symlink_to(data.resolve(), target_is_directory=True)
    return work


def _env() -> dict[str, str]:
    env = dict(os.environ)
    src = str(Path(forcekit.__file__).resolve().parents[1])     # the forcekit under test
    env["PYTHONPATH"] = os.pathsep.join([src, *filter(None, [env.get("PYTHONPATH")])])
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.fixture(scope="module")
def readme() -> list[Block]:
    assert README.exists(), README
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    assert any(b.lang == "python" for b in blocks) and any(b.lang == "sh" for b in blocks)
    return blocks


# --- Python blocks ---------------------------------------------------------------------

_PYTHON_RUNNER = textwrap.dedent('''
    import json, sys, traceback
    blocks = json.load(open(sys.argv[1]))
    namespace = {"__name__": "__main__"}
    for line, text in blocks:
        print(f"--- README.md:{line}", flush=True)
        # padded so that tracebacks give README.md line numbers
        code = compile("\\n" * (line - 1) + text, "README.md", "exec")
        try:
            exec(code, namespace)
        except BaseException:
            traceback.print_exc()
            print(f"FAILED: the block at README.md:{line}", file=sys.stderr, flush=True)
            sys.exit(1)
''')


def _run_python_blocks(readme: list[Block], tmp_path: Path, *, realtime: bool) -> list[str]:
    have_data = _data_directory().is_dir()
    chosen, left_out = [], []
    for b in readme:
        if b.lang != "python":
            continue
        if _needs_data(b.text) and not have_data:
            left_out.append(f"README.md:{b.line} (needs ../shared/data)")
        elif _is_realtime_python(b) and not realtime:
            left_out.append(f"README.md:{b.line} (real time: slow test)")
        else:
            chosen.append((b.line, b.text))
    assert chosen
    work = _folder(tmp_path, "python", _toml_files(readme))
    (tmp_path / "blocks.json").write_text(json.dumps(chosen))
    (tmp_path / "runner.py").write_text(_PYTHON_RUNNER)
    proc = subprocess.run([sys.executable, str(tmp_path / "runner.py"), str(tmp_path / "blocks.json")],
                          cwd=work, env=_env(), capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    return left_out


def test_python_blocks_run(readme, tmp_path):
    left_out = _run_python_blocks(readme, tmp_path, realtime=False)
    missing_data = [b for b in left_out if "shared/data" in b]
    if missing_data:
        pytest.skip(f"the other blocks ran; left out: {', '.join(missing_data)}")


@pytest.mark.slow
def test_python_blocks_run_with_the_real_time_loop(readme, tmp_path):
    left_out = _run_python_blocks(readme, tmp_path, realtime=True)
    if left_out:
        pytest.skip(f"the other blocks ran; left out: {', '.join(left_out)}")


# --- command lines ---------------------------------------------------------------------

@dataclass(frozen=True)
class Command:
    """One ``forcekit`` line of an sh block, and whether it runs or is only parsed."""

    line: int
    args: tuple[str, ...]
    parse_only: bool
    slow: bool


def _outputs(args: tuple[str, ...]) -> set[str]:
    """The paths a command writes (values of --out, --log, --csv, --plot, --store)."""
    out = set()
    for flag, value in zip(args, args[1:]):
        if flag in ("--out", "--log", "--csv", "--plot", "--store"):
            out.add(value.rstrip("/"))
    return out


def readme_commands(readme: list[Block]) -> list[Command]:
    """The ``forcekit`` lines of the sh blocks, each classified (see the module notes)."""
    commands: list[Command] = []
    slow_outputs: set[str] = set()
    for b in readme:
        if b.lang not in ("sh", "bash", "console", "shell"):
            continue
        for k, raw in enumerate(b.text.splitlines()):
            line = raw.strip().removeprefix("$ ")
            if not line.startswith("forcekit "):
                continue
            args = tuple(shlex.split(line, comments=True)[1:])
            sub = args[0] if args else ""
            realtime = sub == "run" and not re.search(r"--clock[ =]simulated", line)
            reads_slow = any(a.rstrip("/") in slow_outputs for a in args)
            slow = realtime or reads_slow
            if slow:
                slow_outputs |= _outputs(args)
            commands.append(Command(b.line + k, args, sub in LONG_COMMANDS, slow))
    return commands


_CLI_RUNNER = textwrap.dedent('''
    import contextlib, io, json, sys, traceback
    from forcekit.cli import main
    commands, results_path, results = sys.argv[1], sys.argv[2], []
    for line, args in json.load(open(commands)):
        out, err = io.StringIO(), io.StringIO()
        sys.argv = ["forcekit", *args]
        code = 0
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main()
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            except BaseException:
                traceback.print_exc()
                code = "raised"
        results.append({"line": line, "args": args, "status": code,
                        "stdout": out.getvalue(), "stderr": err.getvalue()})
    json.dump(results, open(results_path, "w"))
''')


def _run_commands(readme: list[Block], tmp_path: Path, *, slow: bool) -> list[dict]:
    have_data = _data_directory().is_dir()
    todo = []
    for c in readme_commands(readme):
        if _needs_data(" ".join(c.args)) and not have_data:
            continue
        if c.parse_only or (c.slow and not slow):
            todo.append((c.line, [*c.args, "--help"], True))
        else:
            todo.append((c.line, list(c.args), False))
    assert todo
    work = _folder(tmp_path, "sh", _toml_files(readme))
    (tmp_path / "commands.json").write_text(json.dumps([(line, args) for line, args, _ in todo]))
    (tmp_path / "cli_runner.py").write_text(_CLI_RUNNER)
    proc = subprocess.run([sys.executable, str(tmp_path / "cli_runner.py"), str(tmp_path / "commands.json"),
                           str(tmp_path / "results.json")],
                          cwd=work, env=_env(), capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr[-6000:]
    results = json.loads((tmp_path / "results.json").read_text())
    failures = []
    for r, (_, _, parse_only) in zip(results, todo):
        shown = "forcekit " + " ".join(r["args"])
        if r["status"] != 0:
            failures.append(f"README.md:{r['line']}: `{shown}` exited {r['status']}:\n"
                            f"{r['stderr'][-2000:]}\n{r['stdout'][-2000:]}")
        elif "--json" in r["args"] and not parse_only:
            try:
                json.loads(r["stdout"])
            except ValueError as e:
                failures.append(f"README.md:{r['line']}: `{shown}` printed no single JSON object "
                                f"({e}): {r['stdout'][:300]!r}")
    assert not failures, "\n".join(failures)
    return results


def test_command_lines_are_classified(readme):
    commands = readme_commands(readme)
    assert commands, "no forcekit lines in the README's sh blocks"
    run = [c for c in commands if not c.parse_only and not c.slow]
    # the cheap ones run for real: at least the first two of the README
    assert any(c.args[:1] == ("scenarios",) for c in run)
    assert any(c.args[:2] == ("simulate", "fig5.4") for c in run)


def test_command_lines_run(readme, tmp_path):
    _run_commands(readme, tmp_path, slow=False)


@pytest.mark.slow
def test_real_time_command_lines_run(readme, tmp_path):
    _run_commands(readme, tmp_path, slow=True)


# --- the extraction itself ---------------------------------------------------------------

def test_block_extraction_and_classification():
    text = textwrap.dedent('''\
        intro
        ```python
        x = 1
        ```
        ```sh
        forcekit scenarios            # a comment
        make test
        forcekit run fig5.4 --log run.fklog
        forcekit log run.fklog --csv run.csv
        forcekit run fig6.3 --clock simulated --json
        forcekit reproduce --out reproduce/
        ```
        ```toml
        [system]
        a = 1
        ```
        ```toml
        # other.toml
        [model]
        ```
        ''')
    blocks = readme_blocks(text)
    assert [(b.lang, b.line) for b in blocks] == [("python", 3), ("sh", 6), ("toml", 14), ("toml", 18)]
    assert blocks[0].text == "x = 1\n"
    assert set(_toml_files(blocks)) == {"system.toml", "other.toml"}
    commands = readme_commands(blocks)
    assert [(c.line, c.args[0], c.parse_only, c.slow) for c in commands] == [
        (6, "scenarios", False, False), (8, "run", False, True), (9, "log", False, True),
        (10, "run", False, False), (11, "reproduce", True, False)]
    assert commands[0].args == ("scenarios",)
    assert _is_realtime_python(Block("python", 1, "run_loop(law, robot, duration=20)"))
    assert not _is_realtime_python(Block("python", 1, 'run_loop(law, robot, clock="simulated")'))
