"""A lossy UDP relay between a controller and a robot: a bad network, on purpose and seeded.

``LossyRelay(robot_address, drop=0.05, ...)`` listens on 127.0.0.1 (port 0: the
OS chooses; :attr:`LossyRelay.address`), forwards every datagram from the
controller to the robot and every datagram from the robot back to the
controller (the latest address other than the robot's that sent to it), and
impairs them on the way, in a thread of its own::

    drop       the datagram is lost
    delay      it leaves delay_s later (the order of delayed datagrams is kept)
    reorder    it is held and leaves just after the next one of its direction
               (or after hold_s, if no other comes)
    duplicate  it leaves twice
    corrupt    it leaves malformed: one header byte inverted (magic, version,
               kind, mode, joint count or flags) or its tail cut, so a receiver's
               checks must catch it (a wrong reading inside a valid packet is a
               sensor fault: see SensorFaults)
    junk       a malformed copy of it (spoilt as by corrupt) leaves just before
               it, and it goes on intact: garbage on the line that a receiver
               must drop without losing the real packet

Random impairments have a probability each (``drop``, ``reorder``,
``duplicate``, ``corrupt``, ``junk``; ``delay_s`` delays every datagram) and act on the
``direction`` given ('both', 'to_robot', 'to_controller').  The decisions are
seeded and drawn per datagram of each direction, a fixed number of draws each,
so the n-th datagram of a direction meets the same fate in every run with the
same ``seed``, whatever the timing.

Scheduled impairments (:class:`Impairment`) act on the datagrams inside a
window of the packet's own time stamp (``clock='time'``: a STATE's robot time,
a COMMAND's sender's clock, which for a UdpBackend starts before the loop's
warm-up: to act on both directions at a loop cycle use ``clock='cycle'``), of its cycle (``clock='cycle'``: a STATE's sequence, the
STATE a COMMAND answers), or of the wall time since the relay's first datagram
(``clock='wall'``).  "Drop every packet from t = 1 s for 50 ms" is
``Impairment('drop', 1.0, 0.05)``; "delay packets by two periods from cycle
200" is ``Impairment('delay', 200, value=2 * Ts, clock='cycle')``.

:attr:`LossyRelay.counts` says what it did, per direction.  A context manager;
:meth:`LossyRelay.close` stops and joins its thread and closes its socket.

References
----------
Linux ``tc-netem(8)``: loss, delay, duplication, corruption and reordering of
packets; Franka Robotics, libfranka: the real-time loop stops after lost packets.
"""

from __future__ import annotations

import heapq
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from .._core.errors import ParameterError
from ._protocol import HEADER_SIZE, MAGIC, Kind, packet_dtype

__all__ = ["LossyRelay", "Impairment", "IMPAIRMENTS", "DIRECTIONS"]

#: What a relay can do to a datagram.
IMPAIRMENTS = ("drop", "delay", "reorder", "duplicate", "corrupt", "junk")
DIRECTIONS = ("both", "to_robot", "to_controller")
_CLOCKS = ("time", "cycle", "wall")
_COUNTS = ("received", "forwarded", "dropped", "delayed", "reordered", "duplicated", "corrupted",
           "junk", "send_errors")
_HEADER = packet_dtype(Kind.BYE)        # a BYE is the bare header
_CORRUPTIBLE = 12                       # header bytes 0-11: inverting any makes it malformed
_POLL = 0.005                           # longest wait of the thread between checks (s)
_MAX_DATAGRAM = 65535
_HISTORY = 100_000                      # decisions kept per direction (the latest)
_COUNTED = {"drop": "dropped", "delay": "delayed", "reorder": "reordered", "duplicate": "duplicated",
            "corrupt": "corrupted", "junk": "junk"}


@dataclass(frozen=True)
class Impairment:
    """A scheduled impairment: ``action`` on the datagrams inside a window.

    Parameters
    ----------
    action : {'drop', 'delay', 'reorder', 'duplicate', 'corrupt', 'junk'}
    start : float
        Start of the window, on ``clock``.
    duration : float
        Its length on ``clock`` (default: to the end).
    value : float
        For 'delay': the extra delay (s).
    clock : {'time', 'cycle', 'wall'}
        The packet's time stamp (s: a STATE's robot time, a COMMAND's sender's
        clock), its cycle, or seconds since the relay's first datagram.  HELLO and BYE packets have no cycle and are matched by 'wall' only.
    direction : {'both', 'to_robot', 'to_controller'}
    """

    action: str
    start: float
    duration: float = math.inf
    value: float = 0.0
    clock: str = "time"
    direction: str = "both"

    def __post_init__(self) -> None:
        if self.action not in IMPAIRMENTS:
            raise ParameterError(f"Impairment.action = {self.action!r}: expected one of "
                                 f"{', '.join(IMPAIRMENTS)}")
        if self.clock not in _CLOCKS:
            raise ParameterError(f"Impairment.clock = {self.clock!r}: expected one of "
                                 f"{', '.join(_CLOCKS)}")
        if self.direction not in DIRECTIONS:
            raise ParameterError(f"Impairment.direction = {self.direction!r}: expected one of "
                                 f"{', '.join(DIRECTIONS)}")
        for name, allow_inf in (("start", False), ("duration", True), ("value", False)):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, int | float | np.number) or math.isnan(x) \
                    or x < 0 or (math.isinf(x) and not allow_inf):
                raise ParameterError(f"Impairment.{name} = {x!r}: expected a finite number >= 0")
            object.__setattr__(self, name, float(x))
        if self.action == "delay" and self.value <= 0:
            raise ParameterError(f"Impairment('delay', ...).value = {self.value!r}: expected the "
                                 "delay in s, > 0")

    def covers(self, direction: str, stamp: float | None, cycle: int | None, wall: float) -> bool:
        if self.direction != "both" and self.direction != direction:
            return False
        x = {"time": stamp, "cycle": cycle, "wall": wall}[self.clock]
        return x is not None and self.start <= x < self.start + self.duration


def _probability(name: str, x) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float | np.number) or not 0 <= x <= 1:
        raise ParameterError(f"LossyRelay {name} = {x!r}: expected a probability in [0, 1]")
    return float(x)


def _address(address) -> tuple[str, int]:
    if (not isinstance(address, tuple | list) or len(address) != 2 or not isinstance(address[0], str)
            or isinstance(address[1], bool) or not isinstance(address[1], int)
            or not 0 < address[1] < 65536):
        raise ParameterError(f"robot_address = {address!r}: expected (host, port), e.g. "
                             "('127.0.0.1', 5005)")
    try:                                 # the address datagrams come from: numeric
        host = socket.gethostbyname(address[0])
    except OSError as exc:
        raise ParameterError(f"robot_address = {address!r}: host {address[0]!r} not found "
                             f"({exc})") from None
    return host, int(address[1])


def _stamp(data: bytes) -> tuple[float | None, int | None]:
    """(time stamp, cycle) of a STATE or COMMAND datagram; (None, None) for anything else."""
    if len(data) < HEADER_SIZE:
        return None, None
    head = np.frombuffer(data, _HEADER, count=1)[0]
    if int(head["magic"]) != MAGIC:
        return None, None
    kind = int(head["kind"])
    if kind == Kind.STATE:
        return float(head["time"]), int(head["sequence"])
    if kind == Kind.COMMAND:
        return float(head["time"]), int(head["ack"])
    return None, None


def _spoil(data: bytes, how: float, where: float) -> bytes:
    """``data`` made malformed: a header byte inverted, or the tail cut (by two draws in [0, 1))."""
    if len(data) >= _CORRUPTIBLE and how < 0.5:
        spoilt = bytearray(data)
        spoilt[int(where * _CORRUPTIBLE)] ^= 0xFF
        return bytes(spoilt)
    return data[: int(where * len(data))]


class LossyRelay:
    """A UDP relay on 127.0.0.1 that impairs what it forwards (see the module docstring).

    Parameters
    ----------
    robot_address : (str, int)
        Where the robot listens.
    drop, reorder, duplicate, corrupt, junk : float
        Probabilities of each random impairment, per datagram (0 ... 1).
    delay_s : float
        Extra delay of every datagram (s).
    hold_s : float
        Longest a reordered datagram waits for the next one of its direction (s).
    seed : int
        Seed of the random impairments.
    direction : {'both', 'to_robot', 'to_controller'}
        Where the random impairments (and ``delay_s``) act.
    schedule : sequence of Impairment
        Scheduled impairments (each with its own direction).

    Attributes
    ----------
    address : (str, int)
        Where the controller sends (the relay's socket).
    decisions : dict
        Per direction, what happened to each datagram, in order (the latest
        100 000): a tuple of the actions taken, () if it went through unharmed.
    """

    def __init__(self, robot_address, *, drop: float = 0.0, delay_s: float = 0.0,
                 reorder: float = 0.0, duplicate: float = 0.0, corrupt: float = 0.0, junk: float = 0.0,
                 seed: int = 0, direction: str = "both", schedule=(), hold_s: float = 0.02) -> None:
        self.robot_address = _address(robot_address)
        self.drop, self.reorder = _probability("drop", drop), _probability("reorder", reorder)
        self.duplicate = _probability("duplicate", duplicate)
        self.corrupt = _probability("corrupt", corrupt)
        self.junk = _probability("junk", junk)
        for name, x in (("delay_s", delay_s), ("hold_s", hold_s)):
            if isinstance(x, bool) or not isinstance(x, int | float) or not (math.isfinite(x) and x >= 0):
                raise ParameterError(f"LossyRelay {name} = {x!r}: expected a finite number of s >= 0")
        self.delay_s, self.hold_s = float(delay_s), float(hold_s)
        if direction not in DIRECTIONS:
            raise ParameterError(f"LossyRelay direction = {direction!r}: expected one of "
                                 f"{', '.join(DIRECTIONS)}")
        self.direction = direction
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ParameterError(f"LossyRelay seed = {seed!r}: expected an integer >= 0")
        self.seed = int(seed)
        schedule = tuple(schedule)
        for item in schedule:
            if not isinstance(item, Impairment):
                raise ParameterError(f"LossyRelay schedule item {item!r}: expected an Impairment")
        self.schedule = schedule
        self._rng = {d: np.random.default_rng([self.seed, i]) for i, d in
                     enumerate(DIRECTIONS[1:])}
        self._counts = {d: dict.fromkeys(_COUNTS, 0) for d in DIRECTIONS[1:]}
        self.decisions = {d: deque(maxlen=_HISTORY) for d in DIRECTIONS[1:]}
        self.controller_address: tuple[str, int] | None = None
        self._lock = threading.Lock()
        self._pending: list = []           # heap of (due, order, data, direction)
        self._held: dict[str, tuple[float, bytes] | None] = dict.fromkeys(DIRECTIONS[1:])
        self._order = 0
        self._wall0: float | None = None
        self._done = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(("127.0.0.1", 0))
            self._sock.settimeout(_POLL)
        except OSError:
            self._sock.close()
            raise
        self.address = self._sock.getsockname()
        self._thread = threading.Thread(target=self._run, name="forcekit-lossy-relay", daemon=True)
        self._thread.start()

    # --- the public side ------------------------------------------------------------------

    @property
    def counts(self) -> dict[str, dict[str, int]]:
        """What the relay did, per direction ('to_robot', 'to_controller'): datagrams
        received, forwarded (duplicates and junk included), dropped, delayed, reordered,
        duplicated, corrupted, junk sent, and send errors."""
        with self._lock:
            return {d: dict(c) for d, c in self._counts.items()}

    def close(self) -> None:
        """Stop forwarding, join the thread, close the socket (datagrams still held are lost)."""
        self._done.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        self._sock.close()

    def __enter__(self) -> LossyRelay:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- the thread -------------------------------------------------------------------------

    def _run(self) -> None:
        sock = self._sock
        while not self._done.is_set():
            now = time.monotonic()
            self._release(now)
            sock.settimeout(max(1e-4, min(_POLL, self._next_due() - now)))
            try:
                data, source = sock.recvfrom(_MAX_DATAGRAM)
            except TimeoutError:
                continue
            except OSError:                # e.g. an ICMP "port unreachable" of an earlier send
                if self._done.is_set():
                    return
                continue
            self._route(data, source, time.monotonic())

    def _next_due(self) -> float:
        dues = [held[0] for held in self._held.values() if held is not None]
        if self._pending:
            dues.append(self._pending[0][0])
        return min(dues, default=math.inf)

    def _route(self, data: bytes, source, now: float) -> None:
        if self._wall0 is None:
            self._wall0 = now
        if tuple(source) == self.robot_address:
            direction = "to_controller"
            if self.controller_address is None:
                with self._lock:
                    self._counts[direction]["received"] += 1
                    self._counts[direction]["dropped"] += 1     # no controller to send it to yet
                return
        else:
            direction = "to_robot"
            self.controller_address = tuple(source)
        # a fixed number of draws per datagram: its fate depends on its index only
        draw = self._rng[direction].random(7)
        stamp, cycle = _stamp(data)
        active = [s for s in self.schedule if s.covers(direction, stamp, cycle, now - self._wall0)]
        actions, delay = self._decide(direction, draw, active)
        with self._lock:
            counts = self._counts[direction]
            counts["received"] += 1
            for action in actions:
                counts[_COUNTED[action]] += 1
        self.decisions[direction].append(actions)
        if "drop" in actions:
            return
        if "junk" in actions:
            self._emit(direction, _spoil(data, draw[5], draw[6]), now + delay)
        if "corrupt" in actions:
            data = _spoil(data, draw[5], draw[6])
        if "reorder" in actions and self._held[direction] is None:
            self._held[direction] = (now + self.hold_s + delay, data)
            if "duplicate" in actions:
                self._emit(direction, data, now + delay)
            return
        for _ in range(2 if "duplicate" in actions else 1):
            self._emit(direction, data, now + delay)

    def _decide(self, direction: str, draw, active) -> tuple[tuple[str, ...], float]:
        """The actions on one datagram, and its delay (s)."""
        random_here = self.direction in ("both", direction)
        scheduled = {s.action for s in active}
        actions = tuple(action for i, action in enumerate(("drop", "reorder", "duplicate", "corrupt", "junk"))
                        if action in scheduled or (random_here and draw[i] < getattr(self, action)))
        if "drop" in actions:
            return ("drop",), 0.0
        delay = (self.delay_s if random_here else 0.0) + sum(s.value for s in active
                                                             if s.action == "delay")
        return (actions + ("delay",) if delay > 0 else actions), delay

    def _emit(self, direction: str, data: bytes, due: float) -> None:
        self._order += 1
        heapq.heappush(self._pending, (due, self._order, data, direction))
        self._release(time.monotonic())

    def _release(self, now: float) -> None:
        """Send what is due; a held datagram follows the next one of its direction out."""
        sent = set()
        while self._pending and self._pending[0][0] <= now:
            _, _, data, direction = heapq.heappop(self._pending)
            self._send(direction, data)
            sent.add(direction)
        for direction, held in self._held.items():
            if held is not None and (direction in sent or held[0] <= now):
                self._held[direction] = None
                self._send(direction, held[1])

    def _send(self, direction: str, data: bytes) -> None:
        target = self.robot_address if direction == "to_robot" else self.controller_address
        with self._lock:                 # counted first: the receiver may look at once
            self._counts[direction]["forwarded"] += 1
        try:
            self._sock.sendto(data, target)
        except OSError:
            with self._lock:
                self._counts[direction]["forwarded"] -= 1
                self._counts[direction]["send_errors"] += 1
