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
from ..control import Controller
from ..control.kernels import kernel_arguments
from ..models._contact import ContactSpring
from ..models._lti_plant import as_plant
from . import _kernel
from ._plan import augmented, discretise, friction_modes, mode_matrices
from ._simulator import prepare

__all__ = ["simulate_batch", "BatchResult", "STATUS_NAMES"]

STATUS_NAMES = {_kernel.OK: "ok", _kernel.DIVERGED: "diverged", _kernel.CHATTER: "chattering"}
_CONTACT_FIELDS = ("k", "damping", "lever_arm")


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
    row = copy.copy(base)
    for i in range(N):
        for name, arr in overrides.items():
            object.__setattr__(row, name, float(arr[i]))
        cp[i] = row.parameters()
    return cp, row


def simulate_batch(model, controller: Controller, *, params: dict[str, Any], duration: float,
                   reference: float = 0.0, contact: ContactSpring | None = None,
                   surface: float = math.inf, x0=None, dt: float | None = None,
                   torque_limit: float = math.inf, divergence_limit: float = 1e6,
                   allow_true_state: bool | None = None, record: bool = False,
                   friction=None) -> BatchResult:
    """Simulate one closed loop for many parameter sets (rows), in parallel.

    Parameters
    ----------
    model, controller, duration, reference, contact, surface, x0, dt, torque_limit,
    divergence_limit, allow_true_state
        As for :func:`~forcekit.simulation.simulate`; the base configuration.
        Sensors are ideal in a sweep.
    params : dict of array_like
        Values per row, broadcast to a common length N. Keys: fields of the
        controller (e.g. ``K``, ``D``, ``Kc``, ``Ti``), of the contact (``k``,
        ``damping``, ``lever_arm``; ``load_gain`` is its deprecated
        name), or ``xc`` (a constant surface position, rad).
    record : bool
        Keep the trajectories (N x samples x 4 states, plus force and command);
        memory grows with N times the number of samples.
    friction : JointFriction, optional
        Stick-slip friction on the motor, the same for every row (not swept).

    Returns
    -------
    BatchResult
    """
    if not getattr(controller, "has_kernel", False):
        raise ParameterError(f"controller = {type(controller).__name__}: expected a law with a registered "
                             "kernel (forcekit.control.register_kernel)")
    if not isinstance(params, dict) or not params:
        raise ParameterError(f"params = {params!r}: expected a non-empty dict of name -> values")
    try:
        arrays = dict(zip(params, np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in params.values()))))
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
    ctrl_fields = {f.name for f in dataclasses.fields(controller)}
    for name, a in arrays.items():
        if name not in ctrl_fields and name not in _CONTACT_FIELDS and name != "xc":
            raise ParameterError(
                f"params[{name!r}]: expected a field of {type(controller).__name__} "
                f"({', '.join(sorted(ctrl_fields))}), a contact field (k, damping, lever_arm) or 'xc'")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"params[{name!r}]: expected finite values, found NaN or inf")
    if (any(n in arrays for n in _CONTACT_FIELDS) or "xc" in arrays) and contact is None:
        raise ParameterError("params: contact fields or xc are swept, but contact = None")
    model, _ = as_plant(model)           # a python-control system, read as (4.5)
    run = prepare(model, controller, duration=duration, reference=reference, contact=contact,
                  surface=surface if "xc" not in arrays else 0.0, x0=x0, dt=dt,
                  torque_limit=torque_limit, divergence_limit=divergence_limit,
                  allow_true_state=allow_true_state, friction=friction)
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
        xc_a = np.ascontiguousarray(np.broadcast_to(run.xc, (N, run.xc.size)))
        xcd_a = np.ascontiguousarray(np.broadcast_to(run.xcd, (N, run.xcd.size)))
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
