"""The excitation runner: an identification experiment played through the real loop and recorded.

:func:`run_excitation` is the thesis' excitation tool (Exc_handler, Henriksson
2000, ch. 3): it plays a step, ramp, sinusoid, chirp, PRBS, multisine or any
sampled signal as a motor torque, or as a position or velocity reference of the
robot's own servo (:class:`~forcekit.runtime.ServoJoint`), on any
:class:`~forcekit.runtime.RobotBackend`, and records the experiment straight
into the :class:`~forcekit.identification.IODataset` that ``forcekit identify``
reads::

    input   torque    (Nm)   the torque actually applied each period: after the
                             supervisor's saturation and slew limit (torque), or
                             the servo's output (position/velocity references)
    outputs position  (rad)  the measured motor position at each period's start
            force     (N)    the measured contact force
    time    t         (s)    k Ts, k = 0 .. N-1;  Ts the excitation's period

Sample k pairs the measurement taken at the start of period k with the torque
held over that period, the zero-order-hold convention of the estimators
(``y[k]`` depends on ``u[k-1], u[k-2], ...``).

The signal runs through :func:`~forcekit.runtime.run_loop` unchanged: an
open-loop law (:class:`ExcitationLaw`) outputs the excitation sample of the
period's slot (it is the loop's reference, so the flight log's ``reference``
column holds it), behind the supervisor: the torque limits clip the command,
the force, position and velocity limits and the watchdogs stop the robot (the
record then ends with the last applied period; :attr:`ExcitationRun.completed`
is False).  With references the supervisor's measurement checks stay on and its
torque limits become the servo's (the drive's own), since what the loop writes
is then a reference, not a torque.

References
----------
D. Henriksson, *Observer-based Impedance Control in Robotics*, MSc thesis,
Lund Institute of Technology, 2000, ch. 3 (the excitation tool and the
IRB2000's servos) and sec. 4.2 (the open-loop PRBS and step experiments).
L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999,
sec. 13.4 (closed-loop data).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from .._core.errors import ParameterError
from .._core.io import check_output_file
from ..identification import Excitation, IODataset
from ._backend import RobotBackend
from ._loop import Clock, LoopReport, run_loop
from ._safety import SafetyLimits
from ._servo import SERVO_MODES, ServoJoint

__all__ = ["run_excitation", "ExcitationRun", "ExcitationLaw", "EXCITATION_MODES",
           "DATA_SUFFIXES", "write_dataset"]

ExcitationMode = Literal["torque", "position", "velocity"]
EXCITATION_MODES = ("torque", *SERVO_MODES)
_UNITS = {"torque": "Nm", "position": "rad", "velocity": "rad/s"}
#: The file types ``forcekit identify`` reads back with their labels, units and Ts.
DATA_SUFFIXES = (".csv", ".parquet", ".pq", ".mat")


@dataclass(frozen=True)
class ExcitationLaw:
    """The open-loop 'law' of an experiment: the command of each period is its reference.

    The loop fills the measurement's reference slot from the excitation signal
    (:func:`run_excitation` passes it as ``run_loop(reference=...)``); the law
    returns it unchanged, so it meets the controller contract (``Ts``,
    ``initial_state``, ``step``) with no state of its own.

    Parameters
    ----------
    Ts : float
        Period (s).
    n_joints : int
        Number of joints (the excited one's reference carries the signal, the
        others' zero).
    reference_unit : str
        Unit of the signal ('Nm', 'rad' or 'rad/s'), for the flight log.
    """

    Ts: float
    n_joints: int = 1
    reference_unit: str = "Nm"
    uses_true_state: ClassVar[bool] = False

    def initial_state(self, position0: Any = 0.0, reference0: Any = 0.0) -> np.ndarray:
        return np.zeros(0)

    def step(self, state: np.ndarray, m: np.ndarray):
        n = self.n_joints
        if n == 1:
            return float(m[3])
        return np.array(m[1 + 2 * n: 1 + 3 * n], dtype=float)


@dataclass(frozen=True, eq=False)
class ExcitationRun:
    """What :func:`run_excitation` recorded.

    Attributes
    ----------
    data : IODataset
        Input ``torque`` (Nm, applied), outputs ``position`` (rad) and ``force`` (N).
    report : LoopReport
        The loop's report (status, fault, timing, per-cycle rows).
    mode : {'torque', 'position', 'velocity'}
    excitation : Excitation
        The signal as played (its samples are the loop's references).
    path : Path or None
        The data file written.
    """

    data: IODataset
    report: LoopReport
    mode: str
    excitation: Excitation
    path: Path | None = None

    @property
    def completed(self) -> bool:
        """True when every period of the excitation was played (no protective stop)."""
        return self.report.completed

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        u = self.data.u[:, 0]
        return {"mode": self.mode, "signal": self.excitation.kind, "Ts": self.data.Ts,
                "samples": self.data.N, "duration": self.data.duration,
                "torque_range": [float(u.min()), float(u.max())],
                "position_range": [float(self.data.y[:, 0].min()), float(self.data.y[:, 0].max())],
                "status": self.report.status,
                "fault": None if self.report.fault is None else self.report.fault.to_dict(),
                "data": None if self.path is None else str(self.path),
                "log": None if self.report.log is None else str(self.report.log)}


def _as_excitation(signal: Any, Ts: float | None, duration: float | None) -> Excitation:
    """An Excitation from an Excitation, a sampled array (with Ts) or a Signal (with Ts, duration)."""
    from ..simulation import sample_count

    if isinstance(signal, Excitation):
        if Ts is not None and not math.isclose(float(Ts), signal.Ts, rel_tol=1e-12):
            raise ParameterError(f"Ts = {Ts!r} s: the excitation is sampled at {signal.Ts:g} s: "
                                 "expected the excitation's own period (or None)")
        if duration is not None:
            raise ParameterError(f"duration = {duration!r}: an Excitation has its own duration "
                                 f"({signal.duration:g} s): expected None")
        return signal
    if Ts is None:
        raise ParameterError(f"excitation = {type(signal).__name__}: a signal or array needs its "
                             "sample time: expected Ts = ... (s)")
    if hasattr(signal, "value") and callable(signal.value):
        if duration is None:
            raise ParameterError(f"excitation = {type(signal).__name__}: a signal needs a duration: "
                                 "expected duration = ... (s)")
        n = sample_count(duration, Ts)
        u = np.asarray(signal.value(np.arange(n) * float(Ts)), dtype=float).reshape(-1)
        if u.size == 1:
            u = np.full(n, float(u[0]))
        return Excitation(u, Ts, kind="custom", hold="zoh")
    if duration is not None:
        raise ParameterError(f"duration = {duration!r}: an array of samples has its own duration: "
                             "expected None")
    try:
        arr = np.asarray(signal, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"excitation = {signal!r:.60}: expected an Excitation, a Signal or an "
                             "array of samples") from None
    if arr.ndim != 1:
        raise ParameterError(f"excitation: an array of shape {arr.shape}: expected one sample per "
                             "period (a 1-D array)")
    return Excitation(arr, Ts, kind="custom", hold="zoh")


def _check_references(exc: Excitation, mode: str, limits: SafetyLimits, joint: int,
                      n_joints: int) -> None:
    """Refuse, before anything moves, references the supervisor would stop the robot for."""
    lim = limits.joint(joint, n_joints)
    lo_u, hi_u = float(exc.u.min()), float(exc.u.max())
    if mode == "position":
        lo, hi = lim["position"]
        if lo_u < lo or hi_u > hi:
            raise ParameterError(f"the position reference spans [{lo_u:g}, {hi_u:g}] rad, outside "
                                 f"the position limits [{lo:g}, {hi:g}] rad: expected references "
                                 "inside the window")
    elif mode == "velocity":
        w = lim["velocity"]
        if max(abs(lo_u), abs(hi_u)) > w:
            raise ParameterError(f"the velocity reference reaches {max(abs(lo_u), abs(hi_u)):g} rad/s, "
                                 f"beyond the velocity limit {w:g} rad/s: expected a smaller amplitude")


def write_dataset(data: IODataset, path: str | Path) -> Path:
    """Write ``data`` atomically as the file type of its suffix (CSV, Parquet or .mat),
    labels, units and Ts included, so ``forcekit identify`` reads it back as it was."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return data.to_csv(path)
    if suffix in (".parquet", ".pq"):
        return data.to_parquet(path)
    if suffix == ".mat":
        return data.to_mat(path)
    raise ParameterError(f"{path}: file type {suffix or '(no suffix)'!r}: expected one of "
                         f"{', '.join(DATA_SUFFIXES)} (read back by forcekit identify)")


def run_excitation(backend: RobotBackend, excitation: Any, *, as_: ExcitationMode = "torque",
                   limits: SafetyLimits | None = None, clock: Clock = "realtime",
                   log: str | Path | None = None, out: str | Path | None = None,
                   overwrite: bool = False, Ts: float | None = None,
                   duration: float | None = None, joint: int = 0,
                   servo: Mapping[str, float] | None = None, meta: dict | None = None,
                   name: str = "") -> ExcitationRun:
    """Play ``excitation`` on ``backend`` through the runtime loop and record a data set.

    Parameters
    ----------
    backend : RobotBackend
        Any robot backend taking torque (e.g. :class:`SimulatedJoint`,
        :class:`JointGroup`, a network robot); for references a one-joint one,
        which is wrapped in the robot's servo (:class:`ServoJoint`), or a
        :class:`ServoJoint` already (its mode must be ``as_``).
    excitation : Excitation, Signal or array_like
        What to play: an :class:`~forcekit.identification.Excitation` (its own
        Ts and duration), samples (with ``Ts``), or a Signal (with ``Ts`` and
        ``duration``, sampled at the period starts).
    as_ : {'torque', 'position', 'velocity'}
        The signal is a motor torque (Nm), a position reference (rad) or a
        velocity reference (rad/s).
    limits : SafetyLimits, optional
        What the supervisor enforces (default: the watchdogs only).  With
        references the torque limits are the servo's.
    clock : {'realtime', 'simulated'}
        As :func:`run_loop`.
    log : path, optional
        A flight log of the experiment.
    out : path, optional
        The data file (``.csv``, ``.parquet`` or ``.mat``), written atomically;
        an existing file is refused unless ``overwrite``.
    Ts, duration : float, optional
        For a signal or an array (see ``excitation``).
    joint : int
        The joint excited on a backend of several joints (the others get zero).
    servo : mapping, optional
        Gains of the servo (``kp``, ``kv``, ``ki``, ``velocity_filter``) when
        ``backend`` takes torque and ``as_`` is a reference.
    meta : dict, optional
        Stored in the flight log.
    name : str
        The data set's name (default: what was played).

    Returns
    -------
    ExcitationRun

    Raises
    ------
    ParameterError
        A bad mode, backend, signal, joint, references outside the position or
        velocity limits, or an output path that may not be written: all before
        anything moves.
    """
    if as_ not in EXCITATION_MODES:
        raise ParameterError(f"as_ = {as_!r}: expected 'torque', 'position' or 'velocity'")
    if not isinstance(backend, RobotBackend):
        raise ParameterError(f"backend = {backend!r:.80}: expected a RobotBackend "
                             "(e.g. forcekit.runtime.SimulatedJoint)")
    limits = SafetyLimits() if limits is None else limits
    if not isinstance(limits, SafetyLimits):
        raise ParameterError(f"limits = {limits!r:.80}: expected SafetyLimits")
    exc = _as_excitation(excitation, Ts, duration)
    if out is not None:
        out = check_output_file(out, option="out", overwrite=overwrite)
        if out.suffix.lower() not in DATA_SUFFIXES:
            raise ParameterError(f"out = {str(out)!r}: file type {out.suffix or '(no suffix)'!r}: "
                                 f"expected one of {', '.join(DATA_SUFFIXES)}")
    nj = backend.n_joints
    if isinstance(joint, bool) or not isinstance(joint, int) or not 0 <= joint < nj:
        raise ParameterError(f"joint = {joint!r}: expected an integer 0 .. {nj - 1} (the backend "
                             f"has {nj} joint(s))")
    loop_limits = limits
    robot = backend
    mode_of_backend = getattr(backend, "command_mode", "torque")
    if as_ == "torque":
        if mode_of_backend != "torque":
            raise ParameterError(f"as_ = 'torque' on a backend taking {mode_of_backend} references: "
                                 "expected a torque backend")
        if servo:
            raise ParameterError("servo gains with as_ = 'torque': the servo only turns references "
                                 "into torque: expected no servo gains")
    else:
        _check_references(exc, as_, limits, joint, nj)
        if isinstance(backend, ServoJoint):
            if backend.mode != as_ or servo:
                raise ParameterError(f"backend: a ServoJoint in {backend.mode} mode"
                                     f"{' and servo gains' if servo else ''}: expected a "
                                     f"{as_} servo, its gains its own")
        elif mode_of_backend != "torque":
            if not hasattr(backend, "applied"):
                raise ParameterError(f"backend takes {mode_of_backend} references but does not "
                                     "report the torque its servo applies (an 'applied' record): "
                                     "expected a torque backend (the servo is then ServoJoint)")
            if mode_of_backend != as_:
                raise ParameterError(f"as_ = {as_!r} on a backend taking {mode_of_backend} "
                                     "references: expected the same mode")
        else:
            gains = dict(servo or {})
            unknown = sorted(set(gains) - {"kp", "kv", "ki", "velocity_filter"})
            if unknown:
                raise ParameterError(f"servo = {gains!r}: unknown gain(s) {', '.join(unknown)}: "
                                     "expected kp, kv, ki, velocity_filter")
            lim = limits.joint(joint, nj)
            robot = ServoJoint(backend, mode=as_, torque_limit=lim["torque"],
                               torque_rate=lim["torque_rate"], **gains)
        # what the loop writes is a reference: its torque checks are the servo's
        loop_limits = dataclasses.replace(limits, torque=math.inf, torque_rate=math.inf,
                                          stuck_torque=None)
    law = ExcitationLaw(exc.Ts, n_joints=nj, reference_unit=_UNITS[as_])
    played = exc.as_signal("zoh")
    reference = played if nj == 1 else [played if j == joint else 0.0 for j in range(nj)]
    run_meta = dict(meta or {})
    run_meta.update(excitation={"kind": exc.kind, "mode": as_, "joint": joint,
                                **{k: v for k, v in exc.settings.items()
                                   if isinstance(v, (int, float, str, bool)) or v is None}})
    report = run_loop(law, robot, duration=exc.duration, reference=reference, limits=loop_limits,
                      log=log, clock=clock, meta=run_meta)
    n = report.cycles - report.first_row       # the rows whose torque was applied
    if n < 2:
        why = f": {report.fault.message}" if report.fault is not None else ""
        raise ParameterError(f"the excitation stopped after {report.cycles} period(s){why}: "
                             "expected at least 2 recorded samples")
    col = (lambda a: a[:n]) if nj == 1 else (lambda a: a[:n, joint])
    if as_ == "torque":                         # after the supervisor's saturation and slew limit
        torque = col(report.torque)
    else:                                       # what the servo applied, not the reference
        torque = np.asarray(robot.applied, dtype=float)[report.first_row: report.first_row + n]
    label = name or (f"{exc.name or exc.kind} as {as_} "
                     f"({report.status}{'' if report.completed else ': ' + report.fault.kind})")
    data = IODataset.from_arrays(
        torque, np.column_stack([col(report.position), col(report.force)]), exc.Ts,
        t=col(report.t) if nj == 1 else report.t[:n],
        input_names=("torque",), output_names=("position", "force"),
        input_units=("Nm",), output_units=("rad", "N"), name=label)
    path = write_dataset(data, out) if out is not None else None
    return ExcitationRun(data, report, as_, exc, path)
