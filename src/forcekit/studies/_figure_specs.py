"""What a study's figures show, as data: the report draws them.

A study computes; :mod:`forcekit.report` draws and writes.  A study's outcome
therefore carries :class:`FigureSpec` values, not figures: the file stem, the
kind of figure (which of the report's drawers, :data:`forcekit.report.FIGURE_KINDS`)
and the data it shows.  Nothing here imports matplotlib or the report, so a
scenario loads and runs without either (``forcekit.report.draw_figure(spec)``
draws one).

:data:`PANELS` is the vocabulary of the scenario files' ``[figure] panels``:
each panel's name, its axis label (with the unit) and the signal of a
:class:`~forcekit.simulation.SimulationResult` it shows.

References
----------
Henriksson 2000, Figs 5.4-5.6 (position, velocity and force against time),
Figs 6.3-6.9 (control signal, observer velocity, position reference).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .._core.errors import ParameterError

__all__ = ["FigureSpec", "PANELS", "DEFAULT_PANELS"]

# panel name -> (y label, signal of a SimulationResult)
PANELS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "position": ("Position (rad)", lambda r: r.x[:, 2]),        # arm position x3
    "motor_position": ("Motor position (rad)", lambda r: r.x[:, 0]),
    "velocity": ("Velocity (rad/sec)", lambda r: r.x[:, 1]),     # motor velocity x2
    "arm_velocity": ("Arm velocity (rad/sec)", lambda r: r.x[:, 3]),
    "force": ("Force (N)", lambda r: r.force),                   # true contact force
    "torque": ("Torque (Nm)", lambda r: r.u),
    "control": ("Control signal (Nm)", lambda r: r.u),           # the thesis' name for u
    # true motor velocity x2, with the observer's estimate (replayed) in gray
    "velocity_estimate": ("Velocity (rad/sec)", lambda r: r.x[:, 1]),
    # position reference: the inner loop's r of direct force control (replayed),
    # else the run's own reference
    "position_reference": ("Position ref (rad)", lambda r: r.reference),
}
DEFAULT_PANELS = ("position", "velocity", "force")


@dataclass(frozen=True, eq=False)
class FigureSpec:
    """One figure a study asks for: where it goes, what kind it is, what it shows.

    Parameters
    ----------
    stem : str
        The file stem of the figure (``"fig5.4"`` -> ``fig5.4.png``).
    kind : str
        Which of the report's drawers draws it (e.g. ``"runs"``: stacked panels
        over time, the thesis' Figs 5.4-6.9).
    data : mapping
        The drawer's keyword arguments: the computed values it shows and its
        labels (for ``"runs"``: ``runs``, ``panels``, ``title``, ``plot_until``).
    """

    stem: str
    kind: str
    data: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("stem", "kind"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ParameterError(f"FigureSpec({name}={value!r}): expected a non-empty string")
        object.__setattr__(self, "data", dict(self.data))
