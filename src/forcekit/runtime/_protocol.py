"""The robot link's wire format: four packet kinds, little-endian, laid out by NumPy dtypes.

A controller and a robot process exchange UDP datagrams, one packet each.
Every packet starts with the same 32-byte header::

    offset  field      type   meaning
    0       magic      u4     0x4C524B46 ("FKRL" on the wire)
    4       version    u2     PROTOCOL_VERSION
    6       kind       u1     HELLO 1, STATE 2, COMMAND 3, BYE 4
    7       mode       u1     TORQUE 0, POSITION 1, VELOCITY 2 (what COMMAND values are)
    8       n_joints   u2     1 ... MAX_JOINTS
    10      flags      u2     bit 0: STATE carries a wrench; bit 1: HELLO asks for a locked clock
    12      sequence   u4     the sender's packet counter (a STATE's is its cycle)
    16      ack        u4     STATE: the COMMAND sequence last applied; COMMAND: the STATE answered
    20      status     u2     STATE: the robot's Status; BYE: the reason (0 end of run)
    22      reserved   u2     0
    24      time       f8     the sender's clock (s): robot time in STATE, loop time in COMMAND

(a field or flag a kind does not use is 0: every packet has one encoding)

followed by the kind's payload (float64, n = n_joints)::

    HELLO    Ts f8, n_cycles u8 (0: unbounded)                 controller -> robot: start a run
    STATE    position f8[n], force f8[n], wrench f8[6] if flagged   robot -> controller
    COMMAND  value f8[n] (Nm, rad or rad/s by mode)            controller -> robot
    BYE      nothing                                           controller -> robot: end, brake

The layout is written once, as structured dtypes (:func:`packet_dtype`);
:func:`encode` and :func:`decode` go through them, never through hand-placed
bytes.  :func:`decode` checks the size, magic, version, kind, mode, joint
count and flags, and that a HELLO's period and a COMMAND's values are finite,
raising :class:`MalformedPacket` with the reason otherwise: a receiver counts
and drops those, it never acts on them.  A STATE may carry NaN readings (a
sensor fault is the supervisor's to judge, not the link's); :func:`encode`
refuses to put a non-finite command or period on the wire at all.

Sequence rules (the receivers' side, :class:`~forcekit.runtime.RobotServer` and
:class:`~forcekit.runtime.UdpBackend`): the controller numbers its packets
HELLO 0, COMMAND 1, 2, ..., BYE last; the robot answers a HELLO with STATE 0
and, with a locked clock, each COMMAND ``s`` with the STATE of its next cycle
carrying ``ack = s``.  A packet whose sequence is not newer than the last one
accepted is old (or a duplicate) and dropped.

References
----------
Franka Robotics, libfranka: the Franka Control Interface (1 kHz UDP, stops after
lost packets); KUKA Fast Research Interface; ABB Externally Guided Motion (UDP,
sequence numbers and timestamps in every message); NumPy structured dtypes.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .._core.errors import ForcekitError, ParameterError

__all__ = ["PROTOCOL_VERSION", "MAGIC", "MAX_JOINTS", "HEADER_SIZE", "MAX_PACKET", "Kind", "Mode",
           "Status", "Hello", "State", "Order", "Bye", "MalformedPacket", "LinkError",
           "PeerUnreachable", "RobotLost", "RobotStopped", "packet_dtype", "encode", "decode"]

PROTOCOL_VERSION = 1
MAGIC = 0x4C524B46          # b"FKRL" read as a little-endian u4
#: Most joints one packet carries (a STATE of 64 joints with a wrench is 1 104 bytes: one datagram).
MAX_JOINTS = 64
FLAG_WRENCH = 1
FLAG_LOCKED = 2
_KNOWN_FLAGS = FLAG_WRENCH | FLAG_LOCKED
_U4 = 2**32


class Kind(enum.IntEnum):
    HELLO = 1
    STATE = 2
    COMMAND = 3
    BYE = 4


#: The flags each kind may carry.
_FLAGS_OF = {Kind.HELLO: FLAG_LOCKED, Kind.STATE: FLAG_WRENCH, Kind.COMMAND: 0, Kind.BYE: 0}


class Mode(enum.IntEnum):
    """What a COMMAND's values are: motor torques (Nm), or references of the robot's own
    position (rad) or velocity (rad/s) servo."""

    TORQUE = 0
    POSITION = 1
    VELOCITY = 2


class Status(enum.IntEnum):
    """A robot's state as its STATE packets report it (and a BYE's reason)."""

    OK = 0              # running, applying the commands
    WAITING = 1         # no run started yet (no HELLO)
    WATCHDOG = 2        # no valid command within its watchdog time: braking, then holding
    ENDED = 3           # the run ended (BYE or its last cycle): holding
    FAULT = 4           # the robot stopped itself (e.g. its simulation diverged)


_HEADER = [("magic", "<u4"), ("version", "<u2"), ("kind", "u1"), ("mode", "u1"),
           ("n_joints", "<u2"), ("flags", "<u2"), ("sequence", "<u4"), ("ack", "<u4"),
           ("status", "<u2"), ("reserved", "<u2"), ("time", "<f8")]
_HEADER_DTYPE = np.dtype(_HEADER)
HEADER_SIZE = _HEADER_DTYPE.itemsize   # 32
#: The largest packet (a STATE of MAX_JOINTS joints with a wrench): a receive buffer's size.
MAX_PACKET = HEADER_SIZE + 8 * (2 * MAX_JOINTS + 6)


@lru_cache(maxsize=None)
def packet_dtype(kind: Kind, n_joints: int = 1, wrench: bool = False) -> np.dtype:
    """The structured dtype of one packet (header and payload)."""
    kind = Kind(kind)
    n = int(n_joints)
    if kind is Kind.HELLO:
        payload = [("Ts", "<f8"), ("n_cycles", "<u8")]
    elif kind is Kind.STATE:
        payload = [("position", "<f8", (n,)), ("force", "<f8", (n,))]
        if wrench:
            payload.append(("wrench", "<f8", (6,)))
    elif kind is Kind.COMMAND:
        payload = [("value", "<f8", (n,))]
    else:
        payload = []
    return np.dtype(_HEADER + payload)


class MalformedPacket(ForcekitError, ValueError):
    """A datagram that is not a valid packet of this protocol (the receiver drops it)."""


class LinkError(ForcekitError, RuntimeError):
    """The robot link failed: the peer cannot be reached, went silent, or stopped itself."""


class PeerUnreachable(LinkError):
    """No robot answered the HELLO (nothing listens at the address, or it stays silent)."""


class RobotLost(LinkError):
    """The robot stopped answering in the middle of a run (its process died, the link broke)."""

    #: The loop's fault kind when a backend call raises it (:data:`~forcekit.runtime.FAULT_CODES`).
    fault_kind = "robot lost"


class RobotStopped(LinkError):
    """The robot reported that it stopped itself (its watchdog fired, or a fault).

    Attributes
    ----------
    status : Status
        What the robot's STATE said (``WATCHDOG`` or ``FAULT``).
    cycle : int
        The robot's cycle in that STATE.
    """

    fault_kind = "robot stopped"

    def __init__(self, message: str, status: "Status" = None, cycle: int = -1) -> None:
        super().__init__(message)
        self.status = status
        self.cycle = cycle


@dataclass(frozen=True)
class Hello:
    """Controller -> robot: start a run of ``n_cycles`` periods of ``Ts`` s (0: unbounded)."""

    Ts: float
    n_cycles: int
    n_joints: int = 1
    mode: Mode = Mode.TORQUE
    locked: bool = False
    sequence: int = 0
    time: float = 0.0


@dataclass(frozen=True, eq=False)
class State:
    """Robot -> controller: the measurement of cycle ``sequence`` at robot time ``time`` (s)."""

    sequence: int
    time: float
    position: np.ndarray
    force: np.ndarray
    ack: int = 0
    status: Status = Status.OK
    wrench: np.ndarray | None = None

    @property
    def n_joints(self) -> int:
        return int(np.size(self.position))


@dataclass(frozen=True, eq=False)
class Order:
    """Controller -> robot: the command of one cycle (values per joint, by ``mode``)."""

    sequence: int
    value: np.ndarray
    mode: Mode = Mode.TORQUE
    ack: int = 0
    time: float = 0.0

    @property
    def n_joints(self) -> int:
        return int(np.size(self.value))


@dataclass(frozen=True)
class Bye:
    """Controller -> robot: the run ends; brake and hold."""

    sequence: int = 0
    reason: int = 0
    n_joints: int = 1
    time: float = 0.0


def _u4(name: str, value) -> int:
    value = int(value)
    if not 0 <= value < _U4:
        raise ParameterError(f"{name} = {value}: expected 0 <= {name} < 2**32")
    return value


def _joints(n: int) -> int:
    if not 1 <= n <= MAX_JOINTS:
        raise ParameterError(f"n_joints = {n}: expected 1 ... {MAX_JOINTS}")
    return n


def _same_size(name: str, values, n: int) -> None:
    size = int(np.size(values))
    if size != n:
        raise ParameterError(f"{name} has {size} values: expected {n}")


def _header(rec, kind: Kind, *, mode=0, n_joints=1, flags=0, sequence=0, ack=0, status=0,
            time=0.0) -> None:
    rec["magic"], rec["version"], rec["kind"], rec["mode"] = MAGIC, PROTOCOL_VERSION, kind, mode
    rec["n_joints"], rec["flags"] = _joints(n_joints), flags
    rec["sequence"], rec["ack"] = _u4("sequence", sequence), _u4("ack", ack)
    rec["status"], rec["time"] = status, time


def encode(packet: Hello | State | Order | Bye) -> bytes:
    """The bytes of one packet."""
    if isinstance(packet, Hello):
        rec = np.zeros((), packet_dtype(Kind.HELLO))
        if not (math.isfinite(packet.Ts) and packet.Ts > 0):
            raise ParameterError(f"Hello.Ts = {packet.Ts!r}: expected a finite period > 0 s")
        _header(rec, Kind.HELLO, mode=Mode(packet.mode), n_joints=packet.n_joints,
                flags=FLAG_LOCKED if packet.locked else 0, sequence=packet.sequence,
                time=packet.time)
        n_cycles = int(packet.n_cycles)
        if not 0 <= n_cycles < 2**64:
            raise ParameterError(f"Hello.n_cycles = {n_cycles}: expected 0 <= n_cycles < 2**64")
        rec["Ts"], rec["n_cycles"] = packet.Ts, n_cycles
    elif isinstance(packet, State):
        n = packet.n_joints
        wrench = packet.wrench is not None
        rec = np.zeros((), packet_dtype(Kind.STATE, n, wrench))
        _same_size("State.force", packet.force, n)
        if wrench:
            _same_size("State.wrench", packet.wrench, 6)
        _header(rec, Kind.STATE, n_joints=n, flags=FLAG_WRENCH if wrench else 0,
                sequence=packet.sequence, ack=packet.ack, status=Status(packet.status),
                time=packet.time)
        rec["position"], rec["force"] = packet.position, packet.force
        if wrench:
            rec["wrench"] = packet.wrench
    elif isinstance(packet, Order):
        n = packet.n_joints
        rec = np.zeros((), packet_dtype(Kind.COMMAND, n))
        if not np.all(np.isfinite(packet.value)):
            raise ParameterError(f"Order.value = {np.asarray(packet.value).tolist()!r}: expected "
                                 "finite numbers (a non-finite command never goes on the wire)")
        _header(rec, Kind.COMMAND, mode=Mode(packet.mode), n_joints=n, sequence=packet.sequence,
                ack=packet.ack, time=packet.time)
        rec["value"] = packet.value
    elif isinstance(packet, Bye):
        rec = np.zeros((), packet_dtype(Kind.BYE))
        _header(rec, Kind.BYE, n_joints=packet.n_joints, sequence=packet.sequence,
                status=packet.reason, time=packet.time)
    else:
        raise ParameterError(f"packet = {packet!r}: expected a Hello, State, Order or Bye")
    return rec.tobytes()


def _bad(reason: str):
    raise MalformedPacket(reason)


def decode(data: bytes) -> Hello | State | Order | Bye:
    """The packet in ``data``; :class:`MalformedPacket` naming what is wrong otherwise."""
    size = len(data)
    if size < HEADER_SIZE:
        _bad(f"{size} bytes: shorter than the {HEADER_SIZE}-byte header")
    # one .item() per record: a tuple of Python numbers, far cheaper than field-by-field access
    magic, version, kind, mode, n, flags, seq, ack, status, reserved, t = np.frombuffer(
        data, _HEADER_DTYPE, count=1).item(0)
    if magic != MAGIC:
        _bad(f"magic 0x{magic:08x}: expected 0x{MAGIC:08x}")
    if version != PROTOCOL_VERSION:
        _bad(f"version {version}: expected {PROTOCOL_VERSION}")
    try:
        kind, mode = Kind(kind), Mode(mode)
    except ValueError:
        _bad(f"kind {kind} / mode {mode}: unknown")
    if not 1 <= n <= MAX_JOINTS:
        _bad(f"n_joints {n}: expected 1 ... {MAX_JOINTS}")
    if flags & ~_KNOWN_FLAGS:
        _bad(f"flags 0x{flags:04x}: unknown bits")
    if reserved:
        _bad(f"reserved field {reserved}: expected 0")
    # the fields a kind does not use are zero: one packet has exactly one encoding
    unused = {"flags": flags & ~_FLAGS_OF[kind], "mode": mode if kind in (Kind.STATE, Kind.BYE) else 0,
              "ack": ack if kind in (Kind.HELLO, Kind.BYE) else 0,
              "status": status if kind in (Kind.HELLO, Kind.COMMAND) else 0}
    for name, value in unused.items():
        if value:
            _bad(f"{kind.name} with {name} {value}: a field this kind does not use must be 0")
    dtype = packet_dtype(kind, n, bool(flags & FLAG_WRENCH))
    if size != dtype.itemsize:
        _bad(f"{size} bytes: a {kind.name} of {n} joint(s) is {dtype.itemsize}")
    payload = np.frombuffer(data, np.float64, offset=HEADER_SIZE)   # every payload is 8-byte words
    if kind is Kind.HELLO:
        Ts = float(payload[0])
        if not (math.isfinite(Ts) and 0 < Ts <= 1.0):
            _bad(f"HELLO period {Ts!r} s: expected 0 < Ts <= 1")
        n_cycles = int(np.frombuffer(data, "<u8", count=1, offset=HEADER_SIZE + 8)[0])
        return Hello(Ts=Ts, n_cycles=n_cycles, n_joints=n, mode=mode,
                     locked=bool(flags & FLAG_LOCKED), sequence=seq, time=t)
    if kind is Kind.STATE:
        try:
            status = Status(status)
        except ValueError:
            _bad(f"STATE status {status}: unknown")
        wrench = payload[2 * n:2 * n + 6].copy() if flags & FLAG_WRENCH else None
        return State(sequence=seq, time=t, position=payload[:n].copy(),
                     force=payload[n:2 * n].copy(), ack=ack, status=status, wrench=wrench)
    if kind is Kind.COMMAND:
        value = payload[:n].copy()
        if not np.all(np.isfinite(value)):
            _bad(f"COMMAND {seq} values {value.tolist()}: expected finite numbers")
        return Order(sequence=seq, value=value, mode=mode, ack=ack, time=t)
    return Bye(sequence=seq, reason=status, n_joints=n, time=t)
