"""The scenario registry: names, files, Python-defined studies; cheap to import.

Kept apart from :mod:`forcekit.studies._scenario` (the schema, which needs
the controllers, the simulator and so the compiled kernels) so that listing the
scenarios, and refusing an unreadable or malformed scenario file, cost no more
than reading TOML: ``forcekit scenarios`` and ``forcekit simulate bad.toml``
start in well under a second.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._core.errors import ScenarioError
from .._core.io import read_toml

__all__ = ["list_scenarios", "register_scenario", "load_scenario", "scenario_directory",
           "scenario_catalogue", "CatalogueEntry", "scenario_commands", "require_command",
           "validate_name"]

_REGISTERED: dict[str, Callable[[], Any]] = {}
_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]*")
NAME_RULE = "letters, digits and . _ + - only, starting with a letter or digit (it names output files)"


def validate_name(origin: str, path: str, value: str) -> str:
    """``value`` if it is a safe output-file name (see :data:`NAME_RULE`), else ScenarioError."""
    if not isinstance(value, str) or not _NAME_PATTERN.fullmatch(value) or len(value) > 120:
        raise ScenarioError(f"{origin}: {path} = {value!r}: expected a name of {NAME_RULE}")
    return value


def scenario_directory() -> Path:
    """Where the scenario files live: packaged ``forcekit/scenarios``, else the repo's."""
    here = Path(__file__).resolve()
    packaged = here.parents[1] / "scenarios"
    return packaged if packaged.is_dir() else here.parents[3] / "scenarios"


def _scenario_files() -> dict[str, Path]:
    directory = scenario_directory()
    if not directory.is_dir():
        return {}
    return {p.stem: p for p in sorted(directory.glob("*.toml"))}


def _natural(name: str) -> list:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def list_scenarios() -> tuple[str, ...]:
    """Names of every registered scenario (scenario files and Python-defined ones)."""
    return tuple(sorted({*_scenario_files(), *_REGISTERED}, key=_natural))


def register_scenario(name: str, factory: Callable[[], Any], *, replace: bool = False) -> None:
    """Register a Python-defined scenario under ``name``.

    Parameters
    ----------
    name : str
        The name ``forcekit reproduce`` and :func:`load_scenario` know it by.
    factory : callable
        Returns an object with ``name``, ``title``, ``source`` and
        ``run(progress=None) -> ScenarioOutcome``; called when the scenario is loaded.
        A factory with ``title`` and ``source`` attributes of its own is listed by
        :func:`scenario_catalogue` without being called.
    replace : bool
        Allow replacing an earlier registration under the same name.
    """
    if not isinstance(name, str) or not name or not callable(factory):
        raise ScenarioError(f"register_scenario({name!r}, {factory!r}): expected a name and a callable")
    validate_name("register_scenario", "name", name)
    if name in _scenario_files():
        raise ScenarioError(f"scenario name {name!r}: already taken by {_scenario_files()[name]}")
    if name in _REGISTERED and not replace:
        raise ScenarioError(f"scenario name {name!r}: already registered (pass replace=True)")
    _REGISTERED[name] = factory


def _from_file(path: str | Path) -> Any:
    path = Path(path)
    data = read_toml(path, "scenario")       # unreadable or malformed: refused before the schema loads
    from ._scenario import Scenario

    return Scenario.from_mapping(data, origin=str(path), default_name=path.stem, path=path)


def load_scenario(name_or_path: str | os.PathLike) -> Any:
    """A registered scenario by name (``"fig5.4"``) or a scenario file by path."""
    text = os.fspath(name_or_path)
    if (isinstance(name_or_path, os.PathLike) or text.endswith(".toml")
            or "/" in text or os.sep in text):
        return _from_file(text)
    if text in _REGISTERED:
        scenario = _REGISTERED[text]()
        if not all(hasattr(scenario, a) for a in ("name", "title", "source", "run")):
            raise ScenarioError(f"scenario {text!r}: its factory returned {scenario!r}: expected an "
                                "object with name, title, source and run()")
        return scenario
    files = _scenario_files()
    if text in files:
        return _from_file(files[text])
    known = ", ".join(list_scenarios()) or "(none)"
    raise ScenarioError(f"unknown scenario {text!r}: expected one of {known}, or a path to a .toml file")


@dataclass(frozen=True)
class CatalogueEntry:
    """What ``forcekit scenarios`` lists: a scenario's name, title and source, and its kind.

    ``kind`` is ``"file"`` (a scenario file: runs of the simulator) or ``"study"``
    (a Python-defined study); :meth:`load` builds the scenario itself.
    """

    name: str
    title: str
    source: str
    kind: str
    path: Path | None = None
    commands: tuple[str, ...] = ("reproduce",)

    def load(self) -> Any:
        """The scenario (:func:`load_scenario`)."""
        return load_scenario(self.path if self.path is not None else self.name)


def scenario_catalogue() -> tuple[CatalogueEntry, ...]:
    """Every registered scenario's entry, without building the scenarios.

    A scenario file's ``[scenario]`` table is read (TOML only); a study factory
    that carries ``title`` and ``source`` (as :mod:`forcekit.report` registers
    them) is not called, others are.
    """
    files = _scenario_files()
    entries = []
    for name in list_scenarios():
        if name in files:
            head = read_toml(files[name], "scenario").get("scenario")
            head = head if isinstance(head, dict) else {}
            entries.append(CatalogueEntry(str(head.get("name", name)), str(head.get("title", "")),
                                          str(head.get("source", "")), "file", files[name],
                                          FILE_COMMANDS))
            continue
        factory = _REGISTERED[name]
        if isinstance(getattr(factory, "title", None), str) and isinstance(getattr(factory, "source", None), str):
            entries.append(CatalogueEntry(name, factory.title, factory.source, "study",
                                          commands=scenario_commands(factory)))
        else:
            sc = load_scenario(name)
            entries.append(CatalogueEntry(sc.name, sc.title, sc.source, "study",
                                          commands=scenario_commands(sc)))
    return tuple(entries)


#: The commands that take a scenario file.
FILE_COMMANDS = ("simulate", "run", "reproduce")


def scenario_commands(scenario: Any) -> tuple[str, ...]:
    """The commands that accept ``scenario``: a scenario file takes simulate, run and
    reproduce; a Python-defined study only reproduce unless it lists its ``commands``."""
    return tuple(getattr(scenario, "commands", ("reproduce",)))


def require_command(scenario: Any, command: str, given: str | None = None) -> None:
    """Refuse a scenario ``command`` cannot serve, naming the command that can.

    Raises
    ------
    ScenarioError
        Naming the scenario, what it is and the command line that serves it.
    """
    accepted = scenario_commands(scenario)
    if command in accepted:
        return
    name = getattr(scenario, "name", given)
    serving = [c for c in ("reproduce", "simulate", "run") if c in accepted]
    how = {"reproduce": f"forcekit reproduce --scenario {name} --out DIR",
           "simulate": f"forcekit simulate {name}", "run": f"forcekit run {name}"}
    raise ScenarioError(
        f"scenario {given or name!r} is a Python-defined study with no simulation runs for "
        f"`forcekit {command}`: use " + (" or ".join(f"`{how[c]}`" for c in serving) or "none")
        + " (`forcekit scenarios` lists which commands accept each scenario)")
