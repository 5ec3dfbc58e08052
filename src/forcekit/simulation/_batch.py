"""Many parameter sets at once: the compiled loop, parallel over rows.

A sweep varies controller fields (``K``, ``D``, ``Kc``, ...), contact fields
(``k``, ``damping``, ``lever_arm``) and the surface position ``xc``; each row is
simulated exactly as :func:`~forcekit.simulation.simulate` would, and a row that
diverges is reported in ``status`` instead of stopping the sweep.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._core.errors import ParameterError
from .._core.tables import to_pandas, write_csv, write_parquet
from ..control import Controller, kernel_entry
from ..control.kernels import IMPEDANCE_KIND, impedance_columns, kernel_arguments
from ..models import ContactSpring
from ..signals import Constant
from . import _kernel
from ._plan import augmented, discretise, friction_modes, mode_matrices
from ._simulator import _NOT_GIVEN, prepare, world_of
from ._world import World, ideal_sensor

__all__ = ["simulate_batch", "BatchResult", "STATUS_NAMES"]

STATUS_NAMES = {_kernel.OK: "ok", _kernel.DIVERGED: "diverged", _kernel.CHATTER: "chattering"}
_CONTACT_FIELDS = ("k", "damping", "lever_arm")
_ROWS = "<rows>"       # a column that only gives N, when a sequence of equal values does


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Outcome of a sweep: one row per parameter set.

    Attributes
    ----------
    params : dict of ndarray
        The swept values, one array of length N per name.
    final_state : ndarray (N, 4)
        State at the end (or at divergence: the last finite state is not kept; NaN).
    final_force, max_force : ndarray (N,)
        True contact force at the end and its maximum over the samples (N).
    switches : ndarray (N,)
        Located contact switches (when the contact acts on the plant).
    status : ndarray (N,) of int
        0 ok, 1 diverged, 2 contact chattering (see ``STATUS_NAMES``).
    t_end : ndarray (N,)
        End time reached (s): the duration, or when the row failed.
    signals : dict of ndarray
        Recorded trajectories (N, samples+1, ...) when asked with ``record=True``.
    t : ndarray
        Sample times (s).
    """

    params: dict[str, np.ndarray]
    final_state: np.ndarray
    final_force: np.ndarray
    max_force: np.ndarray
    switches: np.ndarray
    status: np.ndarray
    t_end: np.ndarray
    t: np.ndarray
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("final_state", "final_force", "max_force", "switches", "status", "t_end", "t"):
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        return self.status.shape[0]

    @property
    def ok(self) -> np.ndarray:
        """Rows that ran to the end."""
        return self.status == _kernel.OK

    def columns(self) -> dict[str, np.ndarray]:
        """Parameters and summaries as named columns (units in the names)."""
        cols = {name: np.asarray(a) for name, a in self.params.items()}
        for i, s in enumerate(("phi1_rad", "w1_rad_per_s", "phi2_rad", "w2_rad_per_s")):
            cols[f"final_{s}"] = self.final_state[:, i]
        cols.update(final_force_N=self.final_force, max_force_N=self.max_force,
                    switches=self.switches, status=self.status, t_end_s=self.t_end)
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` (one row per parameter set) to a CSV file, atomically."""
        return write_csv(path, self.columns())

    def to_parquet(self, path: str | Path) -> Path:
        """Write :meth:`columns` to a Parquet file, atomically, the status names in the metadata."""
        return write_parquet(path, self.columns(), {"status_names": STATUS_NAMES})

    def to_pandas(self):
        """:meth:`columns` as a :class:`pandas.DataFrame`, one row per parameter set.

        Needs pandas (``pip install 'forcekit[pandas]'``).
        """
        return to_pandas(self.columns(), {"status_names": dict(STATUS_NAMES)})


def _controller_rows(base: Controller, overrides: dict[str, np.ndarray], N: int) -> tuple[np.ndarray, np.ndarray]:
    fields = {f.name for f in dataclasses.fields(base)}
    for name, arr in overrides.items():
        # the constraints are intervals: checking the extremes checks every row
        for extreme in (arr.min(), arr.max()):
            dataclasses.replace(base, **{name: float(extreme)})
        if name not in fields:  # pragma: no cover - filtered by the caller
            raise ParameterError(f"{name}: not a field of {type(base).__name__}")
    p0 = base.parameters()
    cp = np.empty((N, p0.size))
    if not overrides:
        cp[:] = p0
        return cp, None
    direct = _direct_columns(base, overrides, N)
    if direct is not None:
        return direct, None
    row = copy.copy(base)
    for i in range(N):
        cp[i] = _row_parameters(row, overrides, i)
    return cp, row


def _row_parameters(row: Controller, overrides: dict[str, np.ndarray], i: int) -> np.ndarray:
    """The packed parameters of row i (``row``, a scratch copy of the law, takes its values)."""
    for name, arr in overrides.items():
        object.__setattr__(row, name, float(arr[i]))
    return row.parameters()


def _direct_columns(base: Controller, overrides: dict[str, np.ndarray], N: int) -> np.ndarray | None:
    """Every row's packed parameters at once where each swept field is one parameter as it is.

    For a built-in law whose ``parameters()`` stores each swept field (``K``, ``D``, ``Kc``)
    unchanged in one slot of its own and depends on it nowhere else: found by setting each
    field to its smallest and largest swept values, then checked row by row on the first, the
    last, the extreme and a few spread rows.  None otherwise (the caller packs every row).
    """
    entry = kernel_entry(base)
    if entry is None or not entry.builtin:
        return None
    scratch = copy.copy(base)
    p0 = _row_parameters(scratch, overrides, 0)
    slots = {}
    for name, arr in overrides.items():
        for extreme in (int(arr.argmin()), int(arr.argmax())):
            _row_parameters(scratch, overrides, 0)
            object.__setattr__(scratch, name, float(arr[extreme]))
            probe = scratch.parameters()
            changed = np.flatnonzero(probe != p0)
            if changed.size == 0:
                continue
            slot = int(changed[0])
            if (changed.size > 1 or probe[slot] != arr[extreme] or p0[slot] != arr[0]
                    or slots.get(name, slot) != slot):
                return None
            slots[name] = slot
    if len(set(slots.values())) != len(slots):
        return None
    cp = np.empty((N, p0.size))
    cp[:] = p0
    for name, slot in slots.items():
        cp[:, slot] = overrides[name]
    picks = {0, N - 1, *np.linspace(0, N - 1, 9).astype(int).tolist()}
    for arr in overrides.values():
        picks |= {int(arr.argmin()), int(arr.argmax())}
    for i in sorted(picks):
        if not np.array_equal(_row_parameters(scratch, overrides, i), cp[i], equal_nan=True):
            return None
    return cp


def simulate_batch(world, controller, *, params: dict[str, Any] | None = None, duration: float,
                   reference: float = 0.0, contact: ContactSpring | None = _NOT_GIVEN,
                   surface: float = _NOT_GIVEN, x0=_NOT_GIVEN, dt: float | None = _NOT_GIVEN,
                   torque_limit: float = math.inf, divergence_limit: float = 1e6,
                   allow_true_state: bool | None = None, record: bool = False,
                   friction=_NOT_GIVEN) -> BatchResult:
    """Simulate one closed loop for many parameter sets (rows), in parallel.

    Parameters
    ----------
    world : World, sequence of World, or a plant
        The base world (:class:`World`); or one World per row, which may differ
        in their contact (``k``, ``damping``, ``lever_arm``) and constant
        surface position only (they become those swept columns); or a plant
        with the keywords ``contact``, ``surface``, ``x0``, ``dt``, ``friction``
        (the older form, as for :func:`~forcekit.simulation.simulate`).
        Sensors are ideal in a sweep: a World with other sensors is refused.
    controller : Controller or sequence of Controller
        A built-in controller; or one per row, of one type, differing in
        numeric fields only (they become swept columns).
    duration, reference, torque_limit, divergence_limit, allow_true_state
        As for :func:`~forcekit.simulation.simulate`.
    params : dict of array_like, optional
        Values per row, broadcast with each other and with the sequences above
        to a common length N. Keys: fields of the controller (e.g. ``K``, ``D``,
        ``Kc``, ``Ti``), of the contact (``k``, ``damping``, ``lever_arm``;
        ``load_gain`` is its deprecated name), or ``xc`` (a constant surface
        position, rad).  Needed unless a sequence gives the rows.
    record : bool
        Keep the trajectories (N x samples x 4 states, plus force and command);
        memory grows with N times the number of samples.

    Notes
    -----
    The common sweep (the impedance law without prefilter or true velocity, no friction,
    constant surface, external force and reference, ``record=False``) runs on a blocked
    engine that vectorises the loop over rows; every other sweep on the general loop, one
    row at a time.  Both give the same numbers bit for bit.

    Returns
    -------
    BatchResult
    """
    base_world, world_columns = _world_rows(
        world, dict(contact=contact, surface=surface, x0=x0, dt=dt, friction=friction))
    controller, controller_columns = _controller_columns(controller)
    if not getattr(controller, "has_kernel", False):
        raise ParameterError(f"controller = {type(controller).__name__}: expected a law with a registered "
                             "kernel (forcekit.control.register_kernel)")
    listed = {**world_columns, **controller_columns}
    if params is None and listed:
        params = {}
    if not isinstance(params, dict) or not (params or listed):
        raise ParameterError(f"params = {params!r}: expected a non-empty dict of name -> values")
    both = set(params) & set(listed)
    if both:
        raise ParameterError(f"params[{sorted(both)[0]!r}]: also varies across the worlds or "
                             "controllers given: expected it in one place")
    rows = {**params, **listed}
    try:
        arrays = dict(zip(rows, np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in rows.values()))))
    except ValueError as exc:
        raise ParameterError(f"params: the value arrays do not broadcast together ({exc})") from None
    arrays = {name: np.ascontiguousarray(a.reshape(-1)) for name, a in arrays.items()}
    if "load_gain" in arrays and "load_gain" not in {f.name for f in dataclasses.fields(controller)}:
        if "lever_arm" in arrays:
            raise ParameterError("params: both 'lever_arm' and 'load_gain' are swept: expected only "
                                 "'lever_arm' (load_gain is its deprecated name)")
        warnings.warn("params['load_gain'] is deprecated: sweep 'lever_arm' (m)", DeprecationWarning,
                      stacklevel=2)
        arrays = {("lever_arm" if n == "load_gain" else n): a for n, a in arrays.items()}
    N = next(iter(arrays.values())).size
    arrays.pop(_ROWS, None)        # it only carried the number of rows
    ctrl_fields = {f.name for f in dataclasses.fields(controller)}
    for name, a in arrays.items():
        if name not in ctrl_fields and name not in _CONTACT_FIELDS and name != "xc":
            raise ParameterError(
                f"params[{name!r}]: expected a field of {type(controller).__name__} "
                f"({', '.join(sorted(ctrl_fields))}), a contact field (k, damping, lever_arm) or 'xc'")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"params[{name!r}]: expected finite values, found NaN or inf")
    if (any(n in arrays for n in _CONTACT_FIELDS) or "xc" in arrays) and base_world.contact is None:
        raise ParameterError("params: contact fields or xc are swept, but contact = None")
    for name in ("position_sensor", "force_sensor"):
        sensor = getattr(base_world, name)
        if not ideal_sensor(sensor):
            raise ParameterError(f"World.{name} = {sensor!r}: sensors are ideal in a sweep; expected "
                                 f"the ideal {type(sensor).__name__}() (simulate runs sensor models)")
    model = base_world.joint           # a python-control system, read as (4.5)
    run = prepare(base_world if "xc" not in arrays else dataclasses.replace(base_world, surface=0.0),
                  controller.Ts, duration=duration,
                  uses_true_state=bool(getattr(controller, "uses_true_state", False)),
                  reference=reference, torque_limit=torque_limit, divergence_limit=divergence_limit,
                  allow_true_state=allow_true_state)
    friction = base_world.friction
    g, n = run.grid, run.x0.size
    ctrl_over = {k: a for k, a in arrays.items() if k in ctrl_fields}
    cp, _ = _controller_rows(controller, ctrl_over, N)
    cs = np.tile(controller.initial_state(float(run.x0[0]), float(run.ref[0])), (N, 1))
    # contact per row; the exact step matrices per distinct contact
    c = run.contact
    cpar = np.empty((N, 3))
    for j, name in enumerate(_CONTACT_FIELDS):
        cpar[:, j] = arrays.get(name, getattr(c, name))
    for extreme in (cpar.min(axis=0), cpar.max(axis=0)):
        ContactSpring(*extreme)  # validates every row (interval constraints)
    if np.all(cpar == cpar[0]):      # one contact (the common sweep): no sort of the rows
        uniq, inverse = cpar[:1].copy(), np.zeros(N, np.int64)
    else:
        uniq, inverse = np.unique(cpar, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
    A, B, Bl = np.asarray(model.A), np.asarray(model.B), np.asarray(model.B_load)
    mats = [mode_matrices(A, B, Bl, *row) for row in uniq]
    fpar, hold_row, Maug_s = np.zeros(3), np.zeros(n), None
    if friction is not None:
        modes = [friction_modes(Am, E, friction.viscous) for Am, E in mats]
        mats = [(Am, E) for (Am, _, _), (_, E) in zip(modes, mats)]
        Maug_s = np.stack([Ms for _, Ms, _ in modes])
        fpar, hold_row = np.array([1.0, friction.coulomb, friction.static]), run.hold_row
    Maug_u = np.stack([augmented(Am, E) for Am, E in mats])
    Phi_u, Gam_u = discretise(Maug_u, g.h, n)
    if Maug_s is None:                                   # unused without friction
        Phi_s, Gam_s, Maug_s = Phi_u, Gam_u, Maug_u
    else:
        Phi_s, Gam_s = discretise(Maug_s, g.h, n)
    if "xc" in arrays:
        xc_a = arrays["xc"].reshape(N, 1).copy()
        xcd_a = np.zeros((N, 1))
    else:
        # copies (writable) even for N = 1: a read-only array would compile a second signature
        xc_a = np.array(np.broadcast_to(run.xc, (N, run.xc.size)))
        xcd_a = np.array(np.broadcast_to(run.xcd, (N, run.xcd.size)))
    S = g.n_samples
    if record:
        rx, ru, rf = np.empty((N, S + 1, n)), np.empty((N, S)), np.empty((N, S + 1))
        rqm, rfm = np.empty((N, S + 1)), np.empty((N, S + 1))
    else:
        rx, ru, rf, rqm, rfm = np.empty((0, 1, n)), np.empty((0, 1)), *(np.empty((0, 1)) for _ in range(3))
    x = np.tile(run.x0, (N, 1))
    status, n_ev = np.empty(N, np.int64), np.empty(N, np.int64)
    t_end, fmax, f_end = np.empty(N), np.empty(N), np.empty(N)
    kind, user_step = kernel_arguments(controller)
    blocks = _block_columns(kind, record, friction, n, Gam_u, xc_a, xcd_a, run, cp, cs)
    if blocks is not None:     # the common sweep: the blocked engine, the same numbers
        from . import _blocks

        _blocks.run_blocks(Phi_u, Gam_u, Maug_u, inverse.astype(np.int64), x, g.h, g.n_sub, S, cpar,
                           xc_a, xcd_a, run.fext, float(run.ref[0]), run.torque_limit,
                           run.divergence_limit, *blocks, status, n_ev, t_end, fmax, f_end)
    else:
        _kernel.run_batch(Phi_u, Gam_u, Maug_u, inverse.astype(np.int64), x, g.h, g.n_sub, S, cpar, xc_a, xcd_a, run.fext,
                          kind, cp, cs, np.empty((0, 3)), 0.0, np.zeros(1), 0.0, 0.0,
                          np.zeros(1), run.ref, run.allow_true_state, run.torque_limit,
                          run.divergence_limit, rx, ru, rf, rqm, rfm, status, n_ev, t_end, fmax, f_end,
                          fpar, hold_row, Phi_s, Gam_s, Maug_s, user_step)
    failed = status != _kernel.OK
    x[failed] = np.nan
    f_end[failed] = np.nan
    signals = {}
    if record:
        signals = {"x": rx, "u": ru, "force": rf}
    return BatchResult(params=arrays, final_state=x, final_force=f_end, max_force=fmax,
                       switches=n_ev, status=status, t_end=t_end, t=g.t_samples, signals=signals)


def _block_columns(kind, record, friction, n, Gam, xc_a, xcd_a, run, cp, cs):
    """The law's columns for the blocked engine (:mod:`._blocks`), or None where it does not apply.

    It runs the PI impedance law without prefilter or true velocity on the two-mass joint,
    without friction or recording, with constant surface, external force and reference;
    every other sweep takes the general loop (:func:`._kernel.run_batch`).
    """
    if (kind != IMPEDANCE_KIND or record or friction is not None or n != 4 or Gam.shape[-1] != 3
            or xc_a.shape[1] != 1 or xcd_a.shape[1] != 1 or run.fext.size != 1 or run.ref.size != 1):
        return None
    return impedance_columns(cp, cs)


def _world_rows(world, keywords: dict[str, Any]) -> tuple[World, dict[str, list[float]]]:
    """The base World of a sweep and, for a sequence of Worlds, the columns they vary."""
    if not isinstance(world, (list, tuple)):
        return world_of(world, keywords, "simulate_batch"), {}
    if not world or not all(isinstance(w, World) for w in world):
        raise ParameterError("world: expected a World, a non-empty sequence of Worlds, or a plant")
    if any(value is not _NOT_GIVEN for value in keywords.values()):
        name = next(n for n, value in keywords.items() if value is not _NOT_GIVEN)
        raise ParameterError(f"simulate_batch: {name} is given with Worlds: expected it in each World")
    base = world[0]
    fixed = [f.name for f in dataclasses.fields(World) if f.name not in ("contact", "surface")]
    for i, w in enumerate(world[1:], start=1):
        for name in fixed:
            if not _same(getattr(w, name), getattr(base, name)):
                raise ParameterError(
                    f"world[{i}].{name} differs from world[0].{name}: a sweep's worlds may differ in "
                    "their contact and constant surface only")
        if (w.contact is None) != (base.contact is None):
            raise ParameterError(f"world[{i}].contact: expected every world with a contact, or none")
    columns: dict[str, list[float]] = {}
    if base.contact is not None:
        for name in _CONTACT_FIELDS:
            values = [getattr(w.contact, name) for w in world]
            if len(world) == 1 or len(set(values)) > 1:
                columns[name] = values
    surfaces = [w.surface for w in world]
    if any(not _same(s, surfaces[0]) for s in surfaces):
        if not all(isinstance(s, Constant) for s in surfaces):
            raise ParameterError("world[*].surface: worlds of a sweep differ in the surface; expected "
                                 "constant surface positions (swept as xc)")
        columns["xc"] = [s.level for s in surfaces]
    return base, columns or {_ROWS: [0.0] * len(world)}


def _controller_columns(controller) -> tuple[Any, dict[str, list[float]]]:
    """The base controller of a sweep and, for a sequence, the numeric fields it varies."""
    if not isinstance(controller, (list, tuple)):
        return controller, {}
    if not controller or not all(isinstance(c, Controller) for c in controller):
        raise ParameterError("controller: expected a built-in controller or a non-empty sequence of them")
    base = controller[0]
    if any(type(c) is not type(base) for c in controller):
        raise ParameterError(f"controller: expected controllers of one type ({type(base).__name__})")
    columns: dict[str, list[float]] = {}
    for f in dataclasses.fields(base):
        values = [getattr(c, f.name) for c in controller]
        if all(_same(x, values[0]) for x in values):
            continue
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in values):
            raise ParameterError(f"controller[*].{f.name} differs between the controllers: a sweep varies "
                                 "numeric fields only")
        columns[f.name] = [float(x) for x in values]
    return base, columns or {_ROWS: [0.0] * len(controller)}


def _same(a, b) -> bool:
    """Equal values (arrays compared element-wise; anything else by ==, then identity)."""
    if a is b:
        return True
    try:
        return bool(np.all(a == b)) if isinstance(a, np.ndarray) or isinstance(b, np.ndarray) else a == b
    except (TypeError, ValueError):
        return False
