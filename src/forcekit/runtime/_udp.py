"""The UDP robot backend: the controller's side of the link to a robot process.

:class:`UdpBackend` is a :class:`~forcekit.runtime.RobotBackend` that talks to a
:class:`~forcekit.runtime.RobotServer` (``forcekit robot-sim``, or a real
robot's bridge speaking the same protocol, :mod:`._protocol`)::

    start(Ts, n)   HELLO, then a bounded wait for STATE 0   (PeerUnreachable if none)
    read(m)        locked: the STATE answering the last COMMAND (bounded wait, RobotLost)
                   realtime: the newest STATE in the socket; False if none is fresh
    write(u)       COMMAND (never a non-finite value on the wire)
    stop()         BYE: the robot brakes and holds

A STATE saying that the robot stopped itself (its watchdog fired, a fault)
makes :meth:`UdpBackend.read` raise :class:`RobotStopped`, so the loop makes a
protective stop whose message names the robot's reason; a robot that goes
silent raises :class:`RobotLost` (at once on loopback, where the system reports
that nothing listens any more; after ``timeout`` otherwise, or earlier through
the supervisor's stale-measurement check with the realtime clock).

References
----------
Franka Robotics, libfranka: the Franka Control Interface; KUKA Fast Research
Interface; ABB Externally Guided Motion (the controller's side of each: send a
command per state received, stop on a lost link).
"""

from __future__ import annotations

import math
import socket
import time
from typing import Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ..control import SignalLayout, put_joint
from ._backend import RobotBackend
from ._protocol import (MAX_JOINTS, MAX_PACKET, Bye, Hello, MalformedPacket, Mode, Order,
                        PeerUnreachable, RobotLost, RobotStopped, State, Status, decode, encode)
from ._robot import WATCHDOG_PERIODS, parse_address

__all__ = ["UdpBackend", "parse_udp_url"]

_HELLO_RESEND = 0.1      # s between HELLOs while waiting for STATE 0
_MODES = {"torque": Mode.TORQUE, "position": Mode.POSITION, "velocity": Mode.VELOCITY}


def parse_udp_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` as (host, port); ParameterError naming the URL otherwise."""
    if not isinstance(url, str) or not url.startswith("udp://"):
        raise ParameterError(f"backend = {url!r}: expected udp://HOST:PORT, e.g. udp://127.0.0.1:47000")
    host, port = parse_address(url, what="backend")
    if port is None or port == 0:
        raise ParameterError(f"backend = {url!r}: expected udp://HOST:PORT with a port 1 ... 65535")
    return host, port


class UdpBackend(RobotBackend):
    """A robot across a UDP link (a :class:`~forcekit.runtime.RobotServer` or a bridge to one).

    Parameters
    ----------
    url : str
        ``udp://HOST:PORT`` of the robot.
    clock : {'locked', 'realtime'}
        ``locked``: the robot advances one period per command and ``read`` waits for
        its answer (run the loop with ``clock='locked'``: deterministic, as fast as
        the link goes); ``realtime``: the robot keeps its own period and ``read``
        takes the newest state (run the loop with ``clock='realtime'``).
    n_joints : int
        Joints of the robot (the size of every packet).
    wrench : bool
        Whether the robot's STATE carries a six-axis wrench (then :attr:`layout` has one).
    mode : {'torque', 'position', 'velocity'}
        What ``write`` sends: motor torques, or references of the robot's own servo.
    timeout : float, optional
        Seconds without an answer (locked) or a fresh state (realtime) after which
        the robot is taken as lost.  Default: ``WATCHDOG_PERIODS`` periods, at least
        1 s (locked) or 50 ms (realtime).
    connect_timeout : float
        Seconds ``start`` waits for the robot's first state.

    Attributes
    ----------
    counts : dict
        ``sent``, ``received`` packets; dropped ones: ``malformed``, ``old`` and
        ``duplicate`` states.
    robot_time : float
        The robot's time (s) in the last state read.
    """

    provides_true_state = False

    def __init__(self, url: str, *, clock: Literal["locked", "realtime"] = "locked",
                 n_joints: int = 1, wrench: bool = False, mode: str = "torque",
                 timeout: float | None = None, connect_timeout: float = 2.0) -> None:
        self.url = url
        self.host, self.port = parse_udp_url(url)
        if clock not in ("locked", "realtime"):
            raise ParameterError(f"clock = {clock!r}: expected 'locked' or 'realtime'")
        if isinstance(n_joints, bool) or not isinstance(n_joints, int) or not 1 <= n_joints <= MAX_JOINTS:
            raise ParameterError(f"n_joints = {n_joints!r}: expected an integer 1 ... {MAX_JOINTS}")
        if not isinstance(wrench, bool):
            raise ParameterError(f"wrench = {wrench!r}: expected True or False")
        if mode not in _MODES:
            raise ParameterError(f"mode = {mode!r}: expected 'torque', 'position' or 'velocity'")
        for name, value in (("timeout", timeout), ("connect_timeout", connect_timeout)):
            if value is not None:
                v.positive(name, value)          # a time (s)
        self.clock, self.n_joints, self.wrench, self.mode = clock, n_joints, wrench, _MODES[mode]
        # what write() sends: with references the loop's stop must not write a zero (a place to go)
        self.command_mode = mode
        self._timeout_given, self.connect_timeout = timeout, float(connect_timeout)
        self._layout = SignalLayout(n_joints, wrench=wrench)
        self.counts = dict.fromkeys(("sent", "received", "malformed", "old", "duplicate"), 0)
        self._sock: socket.socket | None = None
        self._seq = 0
        self._last: State | None = None
        self._pending: State | None = None
        self.robot_time = math.nan
        self.timeout = timeout

    @property
    def layout(self) -> SignalLayout:
        return self._layout

    # --- RobotBackend -----------------------------------------------------------
    def start(self, Ts: float, n_cycles: int) -> None:
        if not (isinstance(Ts, int | float) and math.isfinite(Ts) and 0 < Ts <= 1.0):
            raise ParameterError(f"Ts = {Ts!r}: expected a period 0 < Ts <= 1 s")
        floor = 1.0 if self.clock == "locked" else 0.05
        self.timeout = (float(self._timeout_given) if self._timeout_given is not None
                        else max(WATCHDOG_PERIODS * Ts, floor))
        self._close()
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise PeerUnreachable(f"{self.url}: no UDP socket ({exc})") from None
        self._sock = sock
        try:
            sock.connect((self.host, self.port))   # only the robot's datagrams come in
        except OSError as exc:
            self._close()
            raise PeerUnreachable(f"unreachable peer {self.url}: {exc.strerror or exc}") from None
        self._seq, self._last, self._pending = 0, None, None
        hello = encode(Hello(Ts=float(Ts), n_cycles=int(n_cycles), n_joints=self.n_joints,
                             mode=self.mode, locked=self.clock == "locked", sequence=0))
        give_up = time.perf_counter() + self.connect_timeout
        try:
            while True:
                self._send(hello)
                state = self._receive(min(_HELLO_RESEND, give_up - time.perf_counter()), ack=0)
                if state is not None:
                    break
                if time.perf_counter() >= give_up:
                    raise PeerUnreachable(
                        f"unreachable peer {self.url}: no answer to HELLO within "
                        f"{self.connect_timeout:g} s (is forcekit robot-sim running there, "
                        "with this clock?)")
        except ConnectionError:
            self._close()
            raise PeerUnreachable(f"unreachable peer {self.url}: nothing listens there "
                                  "(connection refused)") from None
        except BaseException:
            self._close()
            raise
        if state.status is not Status.OK:
            self._close()
            raise PeerUnreachable(f"the robot at {self.url} refused the run: it answered "
                                  f"{state.status.name} (see its log: a clock, joint count, mode "
                                  "or length it does not serve, or another run on)")
        self._pending = state

    def read(self, m: np.ndarray) -> bool:
        sock = self._started()
        state = self._pending
        self._pending = None
        try:
            if state is None:
                state = self._read_locked(sock) if self.clock == "locked" else self._drain()
        except ConnectionError:
            raise RobotLost(f"lost the robot at {self.url}: nothing listens there any more "
                            "(connection refused: its process stopped)") from None
        if state is None:
            return False
        last = self._last
        self._last, self.robot_time = state, state.time
        if last is not None and state.sequence == last.sequence:
            return False                 # it answered without advancing (its run ended)
        n = self.n_joints
        for j in range(n):
            put_joint(m, n, j, state.position[j], state.force[j], math.nan)
        if self.wrench:
            m[self._layout.wrench_slice] = (state.wrench if state.wrench is not None
                                            else np.full(6, np.nan))
        self._fresh_at = time.perf_counter()
        return True

    def write(self, torque) -> None:
        sock = self._started()
        value = np.atleast_1d(np.asarray(torque, dtype=float))
        if value.size != self.n_joints:
            raise ParameterError(f"torque has {value.size} values: expected {self.n_joints}")
        self._seq += 1
        data = encode(Order(sequence=self._seq, value=value, mode=self.mode,
                            ack=0 if self._last is None else self._last.sequence,
                            time=time.perf_counter() - self._t0))
        try:
            self._send(data, sock)
        except ConnectionError:
            raise RobotLost(f"lost the robot at {self.url}: nothing listens there any more "
                            "(connection refused: its process stopped)") from None

    def stop(self) -> None:
        """Send BYE (the robot brakes and holds) and close the socket."""
        if self._sock is None:
            return
        try:
            self._seq += 1
            self._send(encode(Bye(sequence=self._seq, n_joints=self.n_joints)))
        except OSError:
            pass                     # a robot that is gone has stopped already
        finally:
            self._close()

    def warm_up(self) -> None:
        """Encode and decode once (NumPy's structured-dtype paths loaded), sending nothing."""
        decode(encode(Order(sequence=1, value=np.zeros(self.n_joints))))

    # --- the link ------------------------------------------------------------------
    def _started(self) -> socket.socket:
        if self._sock is None:
            raise ParameterError(f"UdpBackend({self.url!r}): start(Ts, n_cycles) must come before "
                                 "read/write (and a stopped backend is started again)")
        return self._sock

    def _send(self, data: bytes, sock: socket.socket | None = None) -> None:
        (sock or self._sock).send(data)
        self.counts["sent"] += 1

    def _close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
        self._t0 = time.perf_counter()
        self._fresh_at = self._t0

    def _packet(self, data: bytes) -> State | None:
        """A STATE of this run, or None (dropped and counted); RobotStopped if it says so."""
        self.counts["received"] += 1
        try:
            packet = decode(data)
        except MalformedPacket:
            self.counts["malformed"] += 1
            return None
        if (not isinstance(packet, State) or packet.n_joints != self.n_joints
                or (packet.wrench is not None) != self.wrench):
            self.counts["malformed"] += 1
            return None
        if packet.status in (Status.WATCHDOG, Status.FAULT) and self._last is not None:
            what = ("its watchdog fired: no valid command reached it within its watchdog time; "
                    "it braked (zero torque) and holds" if packet.status is Status.WATCHDOG
                    else "it reported a fault (see its log)")
            raise RobotStopped(f"the robot at {self.url} stopped itself at its cycle "
                               f"{packet.sequence}: {what}", packet.status, packet.sequence)
        return packet

    def _receive(self, wait: float, ack: int) -> State | None:
        """The first STATE answering ``ack`` within ``wait`` s (older ones dropped), or None."""
        sock = self._sock
        deadline = time.perf_counter() + max(wait, 0.0)
        while True:
            left = deadline - time.perf_counter()
            if left <= 0:
                return None
            sock.settimeout(left)
            try:
                data = sock.recv(MAX_PACKET + 1)
            except TimeoutError:
                return None
            state = self._packet(data)
            if state is None:
                continue
            if state.ack == ack:
                return state
            self.counts["old" if state.ack < ack else "malformed"] += 1

    def _read_locked(self, sock) -> State:
        state = self._receive(self.timeout, ack=self._seq)
        if state is None:
            raise RobotLost(f"lost the robot at {self.url}: no answer to command {self._seq} within "
                            f"{self.timeout * 1e3:.4g} ms (locked clock)")
        return state

    def _drain(self) -> State | None:
        """The newest fresh STATE waiting in the socket (older and duplicate ones counted)."""
        sock = self._sock
        sock.settimeout(0.0)
        newest = None
        last = -1 if self._last is None else self._last.sequence
        while True:
            try:
                data = sock.recv(MAX_PACKET + 1)
            except BlockingIOError:
                break
            state = self._packet(data)
            if state is None:
                continue
            top = last if newest is None else newest.sequence
            if state.sequence > top:
                if newest is not None:
                    self.counts["old"] += 1
                newest = state
            else:
                self.counts["duplicate" if state.sequence == top else "old"] += 1
        if newest is None and time.perf_counter() - self._fresh_at > self.timeout:
            raise RobotLost(f"lost the robot at {self.url}: no fresh state for "
                            f"{(time.perf_counter() - self._fresh_at) * 1e3:.4g} ms (timeout "
                            f"{self.timeout * 1e3:.4g} ms)")
        return newest
