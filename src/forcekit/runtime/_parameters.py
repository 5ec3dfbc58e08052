"""Run-time parameters: gains and references changed while the loop runs (the thesis' L1-L5).

Two sources of changes, both given to :func:`~forcekit.runtime.run_loop` as
``parameters=`` (one of them, or a list of both):

* a :class:`Schedule`, a time-ordered list of changes known before the run
  (``forcekit run ... --set K=60@2.0s --schedule FILE``);
* a :class:`ParameterChannel`, for changes from any other thread while the
  loop runs: ``channel.set("K", 60.0, ramp_s=0.5)``.

The names are the law's :meth:`~forcekit.control.Controller.tunable` ones
(K, D, Kc, Ti of impedance control, ...) and ``reference``, the reference
level (rad, or N for the force laws): once changed, the reference is that
constant level instead of the run's reference signal.

**At a cycle boundary, never mid-step.**  The loop takes the changes that are
due (a schedule's at the first cycle whose loop time has reached theirs, a
channel's at the first cycle that starts after ``set`` returned) just before
it steps the controller, so a step always runs with one set of parameters.

**Bumpless.**  The controller's state is kept, and a change ramps linearly
over ``ramp_s`` (default :data:`DEFAULT_RAMP_PERIODS` periods; 0 is a step at
the boundary): over the ramp's ``m = max(1, round(ramp_s / Ts))`` cycles the
kernel's packed parameters move from the old law's to the new law's in ``m``
equal steps, so the torque changes by about ``1/m`` of the change's effect
per cycle.  The ramp is linear in the packed parameters: in K, D and Kc; in
1/Ti (so a change from P to PI control, Ti = inf to a finite Ti, fades the
integral in; back to Ti = inf freezes the integral term where it is); for the observer laws in L, c, lr and N, each end a full LQR
design, the laws in between blends of the two (near either design, not
themselves LQR designs).  A change that arrives during a ramp starts from
where the ramp is, and the ramp takes at least the cycles the earlier one had
left (never faster than asked).  A reference ramps the same way.  A law
without packed kernel parameters but with ``with_parameters`` (the task-space
laws of :mod:`forcekit.multibody`, whose gains live in Python) ramps by
blending its torques instead: on each of the ramp's ``m`` cycles the old law
is stepped on a copy of the state (the copy is then dropped) and the new law
on the state itself, and the loop commands ``(1 - f) u_old + f u_new`` with
``f = 1/m, 2/m, ..., 1``; for a law whose torque is affine in the changed gain
(a stiffness, a damping, a force reference) that is the torque of the law
with the linearly ramped gain.  It costs a second step per cycle while a ramp
lasts.  A law with neither (a user's object with only ``step``) changes at the
boundary without a ramp.

**Several joints.**  The gains of a law of several joints change as those of
one: the names are its :meth:`tunable` ones.  The references of a run of
several joints are not run-time parameters (``reference`` is offered for one
joint only): a task-space law's references are its own (e.g. its force
reference ``F_ref``, a tunable parameter).

**Validated before anything moves.**  A schedule is checked when the loop
starts, before the backend is started: an unknown name (the message lists the
law's parameters), a value outside its safe range (the message names it), a
time outside the run; the laws a schedule needs are built then too (an
observer law's LQR redesign takes milliseconds: never inside a cycle).  A
channel's ``set`` checks name and range in the caller's thread and raises
there; the law it needs is built there too (a later ``set`` of an observer
law's K or D whose law was not built ahead, because changes interleaved, is
built in the loop: a late cycle).

**Every change is in the flight log's events**: ``parameter requested``,
``parameter started``, ``parameter finished`` and ``parameter refused``, each
with ``cycle``, ``t``, ``name`` and ``new``; ``started`` and ``finished``
with ``old`` (the value before the change) too, ``requested`` with
``ramp_s``, ``source`` and ``due``, ``started`` with the ramp's ``ramp_s``
and ``cycles``, ``refused`` with the ``reason``.

The grammar of ``--set`` and the schedule file: :mod:`._schedule`.

References
----------
Henriksson 2000, sec. 3.2 (outputs L1-L5 of the Simulink template: parameters
changed while the controller runs); K. J. Astrom and T. Hagglund, *Advanced
PID Control*, ISA, 2006 (bumpless parameter changes of a running controller).
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections.abc import Mapping

import numpy as np

from .._core.errors import ParameterError
from ..control import Tunable
from ._schedule import REFERENCE, Change, Schedule, check_value, parse_change

__all__ = ["ParameterChannel", "Schedule", "Change", "DEFAULT_RAMP_PERIODS", "run_time_parameters",
           "parse_change"]

#: Periods a change ramps over when no ramp is given.
DEFAULT_RAMP_PERIODS = 5


def run_time_parameters(controller, limits=None, reference: float = math.nan,
                        n_joints: int = 1) -> dict[str, Tunable]:
    """What may change while ``controller`` runs: its :meth:`tunable` ones and, with one
    joint (``n_joints``), ``reference``.

    The reference's safe range is the supervisor's: inside the position window
    (rad) or below the force limit (N, either sign) of ``limits``
    (:class:`~forcekit.runtime.SafetyLimits`); a finite number without limits.
    """
    tunables = dict(getattr(controller, "tunable", dict)())
    if n_joints != 1:                   # the references of several joints are the law's own
        return tunables
    unit = getattr(controller, "reference_unit", "rad")
    if unit == "N":
        bound = math.inf if limits is None else float(limits.force)
        lo, hi, why = -bound, bound, "the force reference level; inside the supervisor's force limit"
    else:
        lo, hi = (-math.inf, math.inf) if limits is None else limits.position
        why = "the position reference level; inside the supervisor's position window"
    tunables[REFERENCE] = Tunable(REFERENCE, unit, reference, lo, hi, why, low_open=True, high_open=True)
    return tunables


# --- the loop's side ------------------------------------------------------------------------

class ParameterChannel:
    """Changes from any thread to a running loop, applied at its next cycle boundary.

    >>> channel = ParameterChannel()
    >>> # thread A: run_loop(law, joint, duration=10, parameters=channel)
    >>> # thread B: channel.set("K", 60.0, ramp_s=0.5)          # doctest: +SKIP

    :meth:`set` is thread-safe (a lock guards the queue of changes).  While a
    run uses the channel, ``set`` checks the name and the value against the
    law's safe ranges and raises :class:`~forcekit.ParameterError` at once (the
    refusal is logged too); before a run, changes wait and are checked when
    the run starts them.  One run at a time uses a channel.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: list = []
        self._tuner: _Tuner | None = None

    def set(self, name: str, value: float, ramp_s: float | None = None) -> None:
        """Ask for ``name = value``, ramped over ``ramp_s`` seconds (None: the default ramp)."""
        try:
            change = Change(name, value, 0.0, ramp_s, f"channel {name}={value!r}")
        except ParameterError as exc:
            with self._lock:
                self._pending.append(("refused", name, value, str(exc), time.time()))
            raise
        with self._lock:
            tuner = self._tuner
            queued = [c for c in self._pending if isinstance(c, Change) and c.name != REFERENCE]
        if tuner is not None:
            try:
                check_value(change, tuner.tunables, tuner.owner)
                if name != REFERENCE:      # build the law here (outside the lock), not in the loop
                    values = dict(tuner.values)
                    values.update((c.name, c.value) for c in queued)
                    values[name] = change.value
                    tuner.law_for(values)
            except ParameterError as exc:
                with self._lock:
                    self._pending.append(("refused", name, value, str(exc), time.time()))
                raise
        with self._lock:
            self._pending.append(change)

    def tunable(self) -> dict[str, Tunable]:
        """The parameters of the law of the run using the channel (empty with no run)."""
        tuner = self._tuner
        return {} if tuner is None else dict(tuner.tunables)

    @property
    def running(self) -> bool:
        """True while a run uses the channel."""
        return self._tuner is not None

    def _bind(self, tuner: _Tuner | None) -> None:
        with self._lock:
            self._tuner = tuner

    def _take(self) -> list:
        with self._lock:
            taken, self._pending = self._pending, []
        return taken


class _Blend:
    """The law stepped with packed parameters between two of its values (a ramp's cycle)."""

    __slots__ = ("law", "p")

    def __init__(self, law, p: np.ndarray) -> None:
        # a read-only view of the ramp's buffer: the compiled kernel's signature for a law's
        # own (read-only) packed parameters, so no second compilation
        view = p.view()
        view.setflags(write=False)
        self.law, self.p = law, view

    @property
    def Ts(self) -> float:
        return self.law.Ts

    def initial_state(self, position0, reference0):
        return self.law.initial_state(position0, reference0)

    def step(self, state, m):
        return self.law.step_packed(self.p, state, m)


class _TorqueBlend:
    """A ramp's cycle for a law without packed parameters: ``(1 - f) u_old + f u_new``.

    The old law steps a copy of the state (dropped: the state evolves under the new law);
    ``f`` is the ramp's buffer (one value), advanced by the tuner.
    """

    __slots__ = ("old", "new", "f")

    def __init__(self, old, new, f: np.ndarray) -> None:
        self.old, self.new, self.f = old, new, f

    @property
    def Ts(self) -> float:
        return self.new.Ts

    def initial_state(self, position0, reference0):
        return self.new.initial_state(position0, reference0)

    def frozen(self) -> _TorqueBlend:
        """This blend held where it is (the start of a ramp that interrupts it)."""
        return _TorqueBlend(self.old, self.new, self.f.copy())

    def step(self, state, m):
        scratch = state.copy() if isinstance(state, np.ndarray) else copy.deepcopy(state)
        u_old = _torque(self.old.step(scratch, m))
        u_new = _torque(self.new.step(state, m))
        f = float(self.f[0])
        return (1.0 - f) * u_old + f * u_new


def _torque(u):
    """A law's output as torques (a float, or an array of one per joint)."""
    u = getattr(u, "torque", u)             # a Command
    return u if isinstance(u, float) else np.asarray(u, dtype=float)


class _Ramp:
    """A linear move from ``start`` to ``start + delta`` over ``cycles`` cycles from ``first``."""

    __slots__ = ("first", "cycles", "start", "delta", "changes", "now")

    def __init__(self, first: int, cycles: int, start, end, changes: list) -> None:
        self.first, self.cycles, self.changes = first, cycles, changes
        start = np.array(start, dtype=float, ndmin=1)
        end = np.array(end, dtype=float, ndmin=1)
        with np.errstate(invalid="ignore"):
            # entries that do not change stay exactly (also an inf: inf - inf is no step)
            self.start, self.delta = start, np.where(start == end, 0.0, end - start)
        self.now = start.copy()

    def left(self, k: int) -> int:
        return self.cycles - (k - self.first)

    def advance(self, k: int) -> bool:
        """The value for cycle ``k`` in :attr:`now`; True on the ramp's last cycle."""
        f = min(1.0, (k - self.first + 1) / self.cycles)
        np.multiply(self.delta, f, out=self.now)
        self.now += self.start
        return f >= 1.0


class _Tuner:
    """The loop's side: takes the due changes at each cycle boundary and ramps them."""

    def __init__(self, controller, changes: Schedule, channel: ParameterChannel | None, *,
                 duration: float, Ts: float, limits, reference_signal, n_joints: int = 1) -> None:
        self.base = controller
        self.owner = type(controller).__name__
        self.Ts = Ts
        self.tunables = run_time_parameters(controller, limits, float(reference_signal.value(0.0)),
                                            n_joints)
        changes.check(self.tunables, duration, self.owner, Ts)
        own = {n: t.value for n, t in self.tunables.items() if n != REFERENCE}
        self.base_values = dict(own)
        self.values = dict(own)              # the law's parameters now (targets of any ramp)
        self.reference = math.nan            # the reference level once set (nan: the signal's)
        self._laws: dict = {(): controller}
        self._laws_lock = threading.Lock()
        # every law the schedule leads to, built now (an LQR redesign is no thing for a cycle)
        values = dict(own)
        for c in changes.changes:
            if c.name != REFERENCE:
                values[c.name] = c.value
                try:
                    self.law_for(values)
                except ParameterError as exc:
                    raise ParameterError(f"{c.where()}: {exc}") from None
        self.pending = list(changes.changes)
        self.channel = channel
        self.law = controller                # the target law
        self.active = controller             # what the loop steps this cycle
        self.law_ramp: _Ramp | None = None
        self.ref_ramp: _Ramp | None = None
        self.r_last = math.nan
        self.can_blend = hasattr(controller, "step_packed") and hasattr(controller, "parameters")
        # no packed parameters, but a law per value: the ramp blends the two laws' torques
        self.can_fade = not self.can_blend and hasattr(controller, "with_parameters")
        if channel is not None and channel.running:
            raise ParameterError("parameters: the ParameterChannel is in use by another run; "
                                 "expected one run per channel at a time")
        self._bound = False                  # the channel is bound at the first cycle

    def describe(self) -> dict:
        return {"schedule": [c.text for c in self.pending], "channel": self.channel is not None,
                "tunable": {n: t.unit for n, t in self.tunables.items()}}

    def law_for(self, values: Mapping[str, float]):
        """The law with these parameter values (built once, then kept)."""
        diff = tuple(sorted((n, v) for n, v in values.items() if v != self.base_values[n]))
        law = self._laws.get(diff)
        if law is None:
            law = self.base.with_parameters(**dict(diff))
            with self._laws_lock:
                self._laws[diff] = law
        return law

    def close(self) -> None:
        if self.channel is not None and self.channel._tuner is self:
            self.channel._bind(None)

    # --- per cycle -------------------------------------------------------------------------
    def boundary(self, k: int, t: float, r: float, recorder):
        """(the law to step at cycle ``k``, its reference): starts what is due, advances ramps."""
        due = None
        pending = self.pending
        if pending and pending[0].time <= t + 1e-9 * self.Ts:
            due = []
            while pending and pending[0].time <= t + 1e-9 * self.Ts:
                due.append((pending.pop(0), "schedule"))
        channel = self.channel
        if channel is not None and not self._bound:
            channel._bind(self)
            self._bound = True
        if channel is not None and channel._pending:
            due = (due or []) + [(x, "channel") for x in channel._take()]
        if due:
            self._start(due, k, t, r, recorder)
        if self.law_ramp is not None:
            ramp = self.law_ramp
            if ramp.advance(k):
                self.law_ramp, self.active = None, self.law
                self._finished(ramp, k, t, recorder)
        if self.ref_ramp is not None:
            ramp = self.ref_ramp
            done = ramp.advance(k)
            r = float(ramp.now[0])
            if done:
                self.ref_ramp = None
                self._finished(ramp, k, t, recorder)
        elif not math.isnan(self.reference):
            r = self.reference
        self.r_last = r
        return self.active, r

    def _event(self, recorder, kind: str, **fields) -> None:
        if recorder is not None:
            recorder.event(f"parameter {kind}", wait=False, **fields)

    def _cycles(self, ramp_s: float | None) -> int:
        if ramp_s is None:
            return DEFAULT_RAMP_PERIODS
        return max(1, round(ramp_s / self.Ts))

    def _start(self, due, k: int, t: float, r: float, recorder) -> None:
        law_changes, ref_changes = [], []
        for item, source in due:
            if isinstance(item, tuple):           # refused by the channel, in the caller's thread
                _, name, value, reason, wall = item
                self._event(recorder, "refused", cycle=k, t=t, name=name, new=_jsonable(value),
                            source=source, reason=reason, requested_wall_time=wall)
                continue
            c = item
            self._event(recorder, "requested", cycle=k, t=t, name=c.name, new=_jsonable(c.value),
                        ramp_s=c.ramp_s, source=source, due=c.time)
            try:
                check_value(c, self.tunables, self.owner)
                if c.name != REFERENCE:
                    values = dict(self.values, **{c.name: c.value})
                    self.law_for(values)          # built ahead, or now (a late cycle)
            except ParameterError as exc:
                self._event(recorder, "refused", cycle=k, t=t, name=c.name, new=_jsonable(c.value),
                            source=source, reason=str(exc))
                continue
            if c.name == REFERENCE:
                ref_changes.append(c)
            else:
                law_changes.append((c, self.values[c.name]))
                self.values[c.name] = c.value
        if law_changes:
            self._start_law(law_changes, k, t, recorder)
        if ref_changes:
            self._start_reference(ref_changes, k, t, r, recorder)

    def _start_law(self, changes, k: int, t: float, recorder) -> None:
        if self.can_fade:
            self._start_fade(changes, k, t, recorder)
            return
        target = self.law_for(self.values)
        cycles = max(self._cycles(c.ramp_s) for c, _ in changes) if self.can_blend else 1
        old_ramp = self.law_ramp
        carried = []
        if old_ramp is not None:
            cycles = max(cycles, old_ramp.left(k))
            carried = old_ramp.changes
            start = old_ramp.now.copy()               # where the ramp got to (the last cycle's)
        else:
            start = self.law.parameters() if self.can_blend else None
        for c, old in changes:
            self._event(recorder, "started", cycle=k, t=t, name=c.name, old=_jsonable(old),
                        new=_jsonable(c.value),
                        ramp_s=cycles * self.Ts if self.can_blend else 0.0, cycles=cycles)
        self.law = target
        entries = carried + [(c.name, old, c.value) for c, old in changes]
        if cycles <= 1 or not self.can_blend:
            self.law_ramp, self.active = None, target
            self._finished(_Ramp(k, 1, 0.0, 0.0, entries), k, t, recorder)
            return
        ramp = _Ramp(k, cycles, start, target.parameters(), entries)
        self.law_ramp = ramp
        self.active = _Blend(target, ramp.now)

    def _start_fade(self, changes, k: int, t: float, recorder) -> None:
        """A ramp of a law without packed parameters: its torques blended from the law now."""
        target = self.law_for(self.values)
        cycles = max(self._cycles(c.ramp_s) for c, _ in changes)
        old_ramp, carried = self.law_ramp, []
        old = self.active
        if old_ramp is not None:
            cycles = max(cycles, old_ramp.left(k))
            carried = old_ramp.changes
            old = old.frozen()                       # the blend where the last cycle left it
        for c, before in changes:
            self._event(recorder, "started", cycle=k, t=t, name=c.name, old=_jsonable(before),
                        new=_jsonable(c.value), ramp_s=cycles * self.Ts, cycles=cycles)
        self.law = target
        entries = carried + [(c.name, before, c.value) for c, before in changes]
        if cycles <= 1:
            self.law_ramp, self.active = None, target
            self._finished(_Ramp(k, 1, 0.0, 0.0, entries), k, t, recorder)
            return
        ramp = _Ramp(k, cycles, 0.0, 1.0, entries)
        self.law_ramp = ramp
        self.active = _TorqueBlend(old, target, ramp.now)

    def _start_reference(self, changes, k: int, t: float, r: float, recorder) -> None:
        c = changes[-1]                            # the last one asked wins
        old_ramp = self.ref_ramp
        start = self.r_last if (old_ramp is not None or not math.isnan(self.reference)) else r
        if math.isnan(start):
            start = r
        cycles = max(self._cycles(x.ramp_s) for x in changes)
        carried = []
        if old_ramp is not None:
            cycles = max(cycles, old_ramp.left(k))
            carried = old_ramp.changes
        old = self.reference if not math.isnan(self.reference) else start
        for x in changes:
            self._event(recorder, "started", cycle=k, t=t, name=REFERENCE, old=_jsonable(old),
                        new=_jsonable(x.value),
                        ramp_s=cycles * self.Ts, cycles=cycles)
        self.reference = c.value
        self.ref_ramp = _Ramp(k, cycles, start, c.value, carried + [(REFERENCE, old, c.value)])

    def _finished(self, ramp: _Ramp, k: int, t: float, recorder) -> None:
        for name, old, new in ramp.changes:
            self._event(recorder, "finished", cycle=k, t=t, name=name, old=_jsonable(old),
                        new=_jsonable(new))


def _jsonable(value):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value) if math.isfinite(float(value)) else str(value)
    return repr(value)


def prepare(parameters, controller, *, duration: float, Ts: float, limits, references,
            n_joints: int) -> _Tuner | None:
    """The loop's tuner for ``parameters`` (None, a Schedule, a ParameterChannel, or a list of them)."""
    if parameters is None:
        return None
    items = list(parameters) if isinstance(parameters, (list, tuple)) else [parameters]
    schedule, channel = Schedule(), None
    for item in items:
        if isinstance(item, Schedule):
            schedule = schedule + item
        elif isinstance(item, Change):
            schedule = schedule + Schedule((item,))
        elif isinstance(item, ParameterChannel) and channel is None:
            channel = item
        else:
            raise ParameterError(f"parameters = {item!r}: expected a Schedule, a ParameterChannel "
                                 "(at most one), or a list of them")
    return _Tuner(controller, schedule, channel, duration=duration, Ts=Ts, limits=limits,
                  reference_signal=references[0], n_joints=n_joints)

