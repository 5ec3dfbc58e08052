"""Named, read-only views of a law's state: what a slot means, in which unit.

A law declares its fields once (:class:`StateField`); consumers read
``law.state_view(state).integrator`` instead of a slot number.  The view takes
one state (shape ``(state_size,)``: fields are floats or small arrays) or a
history of states (``(N, state_size)``, e.g. from
:func:`~forcekit.simulation.replay`: fields are arrays over the samples).

References
----------
python-control's named signals (``state_labels``), which this follows for
controller states.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.errors import ParameterError

__all__ = ["StateField", "StateView"]


@dataclass(frozen=True)
class StateField:
    """One named field of a law's state.

    Attributes
    ----------
    name : str
        The attribute name on the view (``velocity_estimate``).
    unit : str
        Its unit (``rad/s``; ``1`` for a flag or a dimensionless number).
    doc : str
        What it is, in one sentence.
    slot : int or slice, optional
        Where it sits in the state vector (a slice gives an array field).
    compute : callable, optional
        ``compute(law, states) -> values`` for a field derived from several
        slots (``states`` has the state on its last axis); used instead of ``slot``.
    """

    name: str
    unit: str
    doc: str
    slot: int | slice | None = None
    compute: Callable[[Any, np.ndarray], Any] | None = None

    def read(self, law: Any, states: np.ndarray) -> Any:
        """The field's value(s) in ``states``: a float, or a copy (writing it leaves the state alone)."""
        if self.compute is not None:
            out = self.compute(law, states)
        else:
            out = states[..., self.slot]
        if np.ndim(out) == 0:
            return float(out)
        return np.array(out, dtype=float)


class StateView:
    """The named fields of one law's state (or state history), read only.

    ``view.names`` lists the fields, ``view.fields`` their :class:`StateField`
    (unit, description); ``view.<name>`` reads one; ``view.as_dict()`` all.
    """

    __slots__ = ("_law", "_states", "_fields")

    def __init__(self, law: Any, states: Any, fields: tuple[StateField, ...]) -> None:
        states = np.asarray(states, dtype=float)
        size = getattr(law, "state_size", None)
        if states.ndim not in (1, 2) or (size is not None and states.shape[-1] != size):
            raise ParameterError(f"state of shape {states.shape}: expected ({size},) or (N, {size}) "
                                 f"for {type(law).__name__}")
        object.__setattr__(self, "_law", law)
        object.__setattr__(self, "_states", states)
        object.__setattr__(self, "_fields", {f.name: f for f in fields})

    @property
    def names(self) -> tuple[str, ...]:
        """The field names, in the law's order."""
        return tuple(self._fields)

    @property
    def fields(self) -> tuple[StateField, ...]:
        """The fields with their units and descriptions."""
        return tuple(self._fields.values())

    def __getattr__(self, name: str) -> Any:
        fields = object.__getattribute__(self, "_fields")
        if name not in fields:
            law = object.__getattribute__(self, "_law")
            raise AttributeError(f"{type(law).__name__} has no state field {name!r}: "
                                 f"expected one of {', '.join(fields) or '(none)'}")
        return fields[name].read(self._law, self._states)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"a state view is read only (setting {name!r})")

    def __contains__(self, name: str) -> bool:
        return name in self._fields

    def __dir__(self) -> list[str]:
        return [*self._fields, "names", "fields", "as_dict"]

    def as_dict(self) -> dict[str, Any]:
        """Every field by name."""
        return {name: getattr(self, name) for name in self._fields}

    def __repr__(self) -> str:
        if self._states.ndim == 1:
            inner = ", ".join(f"{k}={v!r}" for k, v in self.as_dict().items())
        else:
            inner = f"{self._states.shape[0]} samples: {', '.join(self._fields)}"
        return f"<StateView of {type(self._law).__name__}: {inner}>"
