"""Run-time parameter changes as text: the ``--set`` grammar and the schedule file.

Grammar of one change (``--set`` and :meth:`Schedule.parse`)::

    NAME=VALUE@TIME[s][~RAMP[s]]        e.g.  K=60@2.0s   K=60@2s~0.5s   reference=9@3s~1s

Schedule file (CSV, :meth:`Schedule.read`): a header ``time_s,name,value`` or
``time_s,name,value,ramp_s``, then one change per line; blank lines and lines
starting with ``#`` are skipped; an empty ramp_s is the default ramp::

    # forcekit parameter schedule
    time_s,name,value,ramp_s
    2.0,K,60,0.5
    4.0,reference,9.5,

References
----------
Henriksson 2000, sec. 3.2 (outputs L1-L5: parameters changed at run time).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from ..control import Tunable

__all__ = ["Change", "Schedule", "parse_change", "check_value", "REFERENCE"]

#: The name of the reference level among the run-time parameters.
REFERENCE = "reference"
_GRAMMAR = "NAME=VALUE@TIME[~RAMP], times in s, e.g. K=60@2.0s or K=60@2s~0.5s"
_HEADER = ("time_s", "name", "value")


@dataclass(frozen=True)
class Change:
    """One change of a run-time parameter.

    Attributes
    ----------
    name : str
        A tunable parameter of the law, or ``"reference"``.
    value : float
        The new value (in the parameter's unit).
    time : float
        Loop time (s) at which it is due (0 for a channel's, which is due at once).
    ramp_s : float or None
        Ramp time (s); None for :data:`DEFAULT_RAMP_PERIODS` periods.
    source : str
        Where it came from, for messages (``"--set 'K=60@2s'"``, ``"plan.csv line 3"``).
    """

    name: str
    value: float
    time: float = 0.0
    ramp_s: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        where = self.source or "change"
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError(f"{where}: name = {self.name!r}: expected a parameter name")
        object.__setattr__(self, "value", _number(where, "value", self.value, allow_inf=True))
        object.__setattr__(self, "time", _number(where, "time", self.time))
        if self.ramp_s is not None:
            ramp = _number(where, "ramp", self.ramp_s)
            if ramp < 0:
                raise ParameterError(f"{where}: ramp = {ramp!r} s: expected a ramp time >= 0 s")
            object.__setattr__(self, "ramp_s", ramp)

    @property
    def text(self) -> str:
        """The change in the ``--set`` grammar."""
        ramp = "" if self.ramp_s is None else f"~{self.ramp_s:g}s"
        return f"{self.name}={self.value:g}@{self.time:g}s{ramp}"

    def where(self) -> str:
        return self.source or repr(self.text)


def _number(where: str, what: str, value: Any, allow_inf: bool = False) -> float:
    if isinstance(value, str):
        text = value.strip()
        try:
            value = float(text)
        except ValueError:
            raise ParameterError(f"{where}: {what} = {value!r}: expected a number") from None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{where}: {what} = {value!r}: expected a number")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ParameterError(f"{where}: {what} = {value!r}: expected a finite number")
    return value


def _seconds(text: str) -> str:
    text = text.strip()
    return text[:-1] if text.endswith("s") and not text.endswith("inf") else text


def parse_change(text: str, source: str | None = None) -> Change:
    """One change from the ``--set`` grammar ``NAME=VALUE@TIME[s][~RAMP[s]]``.

    Raises
    ------
    ParameterError
        Text that does not follow the grammar (the message shows it and an example).
    """
    where = source or f"--set {text!r}"
    if not isinstance(text, str):
        raise ParameterError(f"{where}: expected text {_GRAMMAR}")
    name, eq, rest = text.partition("=")
    value, at, when = rest.partition("@")
    when, tilde, ramp = when.partition("~")
    name = name.strip()
    if not (eq and at and name.isidentifier() and value.strip() and when.strip()) \
            or (tilde and not ramp.strip()):
        raise ParameterError(f"{where}: expected {_GRAMMAR}")
    return Change(name, value.strip(), _seconds(when), _seconds(ramp) if tilde else None, where)


@dataclass(frozen=True)
class Schedule:
    """A time-ordered list of :class:`Change` (ties keep their given order).

    >>> Schedule.parse(["K=60@2.0s", "K=5@4s~1s"])      # doctest: +SKIP
    """

    changes: tuple[Change, ...] = ()

    def __post_init__(self) -> None:
        changes = tuple(self.changes)
        for c in changes:
            if not isinstance(c, Change):
                raise ParameterError(f"Schedule.changes: {c!r}: expected a Change")
        object.__setattr__(self, "changes", tuple(sorted(changes, key=lambda c: c.time)))

    @classmethod
    def parse(cls, texts: str | Sequence[str]) -> Schedule:
        """Changes in the ``--set`` grammar (one text or a list)."""
        texts = [texts] if isinstance(texts, str) else list(texts)
        return cls(tuple(parse_change(t) for t in texts))

    @classmethod
    def read(cls, path: str | Path) -> Schedule:
        """A schedule file (CSV; see the module docstring).

        Raises
        ------
        ParameterError
            A file that does not exist or does not parse (the message names the line).
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParameterError(f"schedule {str(path)!r}: cannot be read ({exc}); expected a CSV "
                                 f"file with the header {','.join(_HEADER)}[,ramp_s]") from None
        return cls.from_csv(text, str(path))

    @classmethod
    def from_csv(cls, text: str, name: str = "schedule") -> Schedule:
        """A schedule from CSV text (see :meth:`read`)."""
        header, changes = None, []
        for number, row in _csv_rows(text, name):
            where = f"schedule {name!r} line {number}"
            if header is None:
                header = tuple(cell.strip() for cell in row)
                if header not in (_HEADER, _HEADER + ("ramp_s",)):
                    raise ParameterError(f"{where}: {','.join(row)!r}: expected the header "
                                         f"{','.join(_HEADER)} or {','.join(_HEADER)},ramp_s")
                continue
            if len(row) != len(header):
                raise ParameterError(f"{where}: {','.join(row)!r}: expected {len(header)} fields "
                                     f"({','.join(header)})")
            fields = dict(zip(header, (cell.strip() for cell in row)))
            ramp = fields.get("ramp_s") or None
            changes.append(Change(fields["name"], fields["value"], fields["time_s"], ramp, where))
        if header is None:
            raise ParameterError(f"schedule {name!r}: empty; expected the header "
                                 f"{','.join(_HEADER)}[,ramp_s] and one change per line")
        return cls(tuple(changes))

    def __add__(self, other: Schedule) -> Schedule:
        if not isinstance(other, Schedule):
            return NotImplemented
        return Schedule(self.changes + other.changes)

    def __len__(self) -> int:
        return len(self.changes)

    def check(self, tunables: Mapping[str, Tunable], duration: float, owner: str = "the law",
              Ts: float | None = None) -> None:
        """Every change a known parameter, in its safe range, due within the run.

        ``duration`` (s) is the run's; with ``Ts`` the last time is that of the
        last cycle that steps the controller.
        """
        last = duration if Ts is None else max(0.0, (round(duration / Ts) - 1) * Ts)
        for c in self.changes:
            check_value(c, tunables, owner)
            if not 0.0 <= c.time <= last + 1e-9 * max(1.0, last):
                raise ParameterError(f"{c.where()}: time {c.time:g} s is outside the run: expected "
                                     f"0 <= time <= {last:g} s (the last cycle of the "
                                     f"{duration:g} s run)")


def _csv_rows(text: str, name: str):
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        try:
            row = next(csv.reader(io.StringIO(line), strict=True))
        except csv.Error as exc:
            raise ParameterError(f"schedule {name!r} line {number}: {line!r}: {exc}; expected "
                                 f"comma-separated fields {','.join(_HEADER)}[,ramp_s]") from None
        yield number, row


def check_value(change: Change, tunables: Mapping[str, Tunable], owner: str) -> float:
    t = tunables.get(change.name)
    if t is None:
        names = ", ".join(f"{x.name} ({x.unit})" if x.unit else x.name for x in tunables.values())
        hint = ("; the references of a run of several joints are not run-time parameters (a "
                "task-space law's are its own, e.g. its force reference F_ref)"
                if change.name == REFERENCE else "")
        raise ParameterError(f"{change.where()}: {owner} has no run-time parameter {change.name!r}: "
                             f"expected one of {names}{hint}")
    try:
        return t.check(change.value, owner)
    except ParameterError as exc:
        raise ParameterError(f"{change.where()}: {exc}") from None
