"""The robot process's core: a robot backend served over UDP, with its own watchdog.

A :class:`RobotServer` hosts any :class:`~forcekit.runtime.RobotBackend` (the
simulated joint of a scenario's world, or a real robot's driver) behind one UDP
socket speaking the protocol of :mod:`._protocol`.  It is what ``forcekit
robot-sim`` runs in its own process, and what a test runs in a thread::

    with RobotServer(SimulatedJoint(world), clock="locked") as robot:   # serves in a thread
        backend = UdpBackend(robot.url, clock="locked")
        run_loop(controller, backend, duration=2.0, clock="locked")

**What it accepts.**  It binds to 127.0.0.1 unless told otherwise and takes
packets only from its peer: the one given (``peer="HOST[:PORT]"``), or else the
first address that sends a valid HELLO.  Every datagram goes through
:func:`~._protocol.decode` (size, magic, version, kind, joint count, finite
values); a malformed one, one from another address, one that does not fit the
run (a COMMAND before any HELLO, of another joint count or mode), an old or a
duplicate sequence is counted (:attr:`RobotServer.counts`) and dropped: it
never moves the robot.

**Two clocks.**  ``locked``: the robot advances exactly one period per valid
COMMAND and answers with the STATE of its next cycle (``ack`` = the command's
sequence), so a run is deterministic whatever the wall clock does.
``realtime``: from the first command on, it steps every ``Ts`` on a
sleep-to-deadline schedule, applying the newest command (holding the last one
when none came) and sending a STATE each period.  Before the first command
the robot holds at cycle 0 (brakes on, nothing steps), for at most
``start_timeout`` seconds.

**Its own watchdog.**  No valid command for ``watchdog`` seconds and it brakes
and says why: status ``WATCHDOG`` in every STATE from then on, an event in
:attr:`RobotServer.events` (and the log).  With the realtime clock it commands
zero torque every period until the run's end, then holds; with the locked clock
it stops advancing (the simulated robot does not move between packets) and
answers every later COMMAND with its WATCHDOG STATE, so the controller learns
why.  A BYE or the run's last cycle ends the run (status ``ENDED``, holding).

References
----------
Franka Robotics, libfranka: the Franka Control Interface (1 kHz UDP; the robot
stops itself after lost packets); KUKA Fast Research Interface (the robot side
watches the remote controller's cycle); ABB Externally Guided Motion (UDP,
sequence numbers and timestamps; a timeout stops the motion).
"""

from __future__ import annotations

import errno
import logging
import math
import socket
import threading
import time
from typing import Literal

import numpy as np

from .._core import validate as v
from .._core.errors import ParameterError
from ._backend import RobotBackend
from ._protocol import (MAX_PACKET, Bye, Hello, LinkError, MalformedPacket, Mode, Order, State,
                        Status, decode, encode)

__all__ = ["RobotServer", "RobotClock", "parse_address", "WATCHDOG_PERIODS", "WATCHDOG_FLOOR"]

RobotClock = Literal["locked", "realtime"]
#: The default watchdog time is this many periods ...
WATCHDOG_PERIODS = 10
#: ... and at least this long (s) with the realtime clock (a scheduling hiccup is not a lost controller)
WATCHDOG_FLOOR = 0.02
#: With the locked clock the robot does not move between packets: the default is at least this (s)
LOCKED_WATCHDOG_FLOOR = 0.5
_POLL = 0.05            # the longest the server sleeps in one wait (it checks close() that often)
_log = logging.getLogger("forcekit.runtime.robot")


def parse_address(text: str, *, what: str = "address", default_port: int | None = None
                  ) -> tuple[str, int | None]:
    """``"HOST[:PORT]"`` (or ``udp://HOST:PORT``) as (host, port); ParameterError naming it."""
    if not isinstance(text, str) or not text:
        raise ParameterError(f"{what} = {text!r}: expected HOST[:PORT], e.g. 127.0.0.1:47000")
    body = text[len("udp://"):] if text.startswith("udp://") else text
    host, sep, port_text = body.rpartition(":")
    if not sep:
        host, port_text = body, ""
    port = default_port
    if port_text:
        if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
            raise ParameterError(f"{what} = {text!r}: the port {port_text!r} is not a number "
                                 "0 ... 65535")
        port = int(port_text)
    if not host or "/" in host or " " in host:
        raise ParameterError(f"{what} = {text!r}: expected HOST[:PORT], e.g. 127.0.0.1:47000")
    return host, port


class RobotServer:
    """A robot backend behind a UDP socket: the robot side of the link.

    Parameters
    ----------
    backend : RobotBackend
        The robot: e.g. ``SimulatedJoint(world)`` of a scenario.  One that serves
        position or velocity references has ``modes`` (the :class:`Mode` values it
        accepts) and ``set_mode(mode)``; any other takes torques only.
    host : str
        The address to bind (default loopback: nothing outside this machine reaches it).
    port : int
        The UDP port; 0 lets the system choose (:attr:`address` tells which).
    peer : str, optional
        ``"HOST[:PORT]"``: the only controller accepted.  Default: the first address
        that sends a valid HELLO, the only one accepted until its run is over.
    clock : {'locked', 'realtime'}
        One period per command packet, or one per ``Ts`` of wall time.
    watchdog : float, optional
        Seconds without a valid command after which the robot brakes.  Default
        :data:`WATCHDOG_PERIODS` periods, at least :data:`WATCHDOG_FLOOR` s
        (realtime) or ``LOCKED_WATCHDOG_FLOOR`` s (locked).
    start_timeout : float
        Seconds the robot waits, holding, for the first command after a HELLO
        (the controller's warm-up runs then) before its watchdog fires.
    runs : int, optional
        Return from :meth:`serve_forever` after this many runs have ended
        (default: serve until :meth:`close`).

    Attributes
    ----------
    status : Status
        WAITING, OK, WATCHDOG, ENDED or FAULT.
    cycle : int
        The robot's cycle in the current run.
    counts : dict
        Packets handled: ``states`` sent, ``commands`` applied, and those dropped:
        ``malformed``, ``foreign`` (another address), ``unexpected`` (not fitting
        the run), ``old`` and ``duplicate`` sequences; ``missed`` realtime periods.
    events : list of dict
        What happened (``hello``, ``watchdog``, ``ended``, ``fault``), with wall times.
    reason : str
        Why the robot stopped ('' while it has not).
    """

    def __init__(self, backend: RobotBackend, *, host: str = "127.0.0.1", port: int = 0,
                 peer: str | None = None, clock: RobotClock = "locked",
                 watchdog: float | None = None, start_timeout: float = 30.0,
                 runs: int | None = None) -> None:
        if not isinstance(backend, RobotBackend):
            raise ParameterError(f"backend = {backend!r}: expected a RobotBackend "
                                 "(e.g. forcekit.runtime.SimulatedJoint)")
        if clock not in ("locked", "realtime"):
            raise ParameterError(f"clock = {clock!r}: expected 'locked' or 'realtime'")
        if watchdog is not None:
            v.positive("watchdog", watchdog)     # a time (s)
        v.positive("start_timeout", start_timeout)
        if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int) or runs < 1):
            raise ParameterError(f"runs = {runs!r}: expected a whole number >= 1 or None")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ParameterError(f"port = {port!r}: expected 0 ... 65535 (0: the system chooses)")
        self.backend, self.clock = backend, clock
        self._watchdog_given, self.start_timeout, self.runs = watchdog, float(start_timeout), runs
        self._peer_fixed = None if peer is None else parse_address(peer, what="peer")
        self.peer: tuple[str, int] | None = None
        self.counts = dict.fromkeys(("states", "commands", "malformed", "foreign", "unexpected",
                                     "old", "duplicate", "missed"), 0)
        self.events: list[dict] = []
        self.status, self.cycle, self.reason = Status.WAITING, 0, ""
        self.runs_done = 0
        self._layout = backend.layout
        self._m = np.full(self._layout.size, np.nan)
        self._hello: Hello | None = None
        # the run's state (set by each HELLO): no run yet
        self._over, self._stopped, self._stopped_at, self._next_step = True, True, 0.0, None
        self._commands, self._order_seq, self._last_command, self._last_heard = 0, 0, 0.0, 0.0
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self._sock = sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise LinkError(f"udp://{host}:{port}: the port is in use (another process is "
                                "bound to it): expected a free port, or 0 to let the system "
                                "choose") from None
            raise LinkError(f"udp://{host}:{port}: cannot bind ({exc.strerror or exc})") from None
        self.address: tuple[str, int] = sock.getsockname()[:2]

    # --- public surface -----------------------------------------------------
    @property
    def url(self) -> str:
        """``udp://HOST:PORT`` of the bound socket (what a UdpBackend is given)."""
        return f"udp://{self.address[0]}:{self.address[1]}"

    @property
    def watchdog(self) -> float | None:
        """The watchdog time in force (s); None before the first HELLO when not given."""
        if self._watchdog_given is not None:
            return float(self._watchdog_given)
        if self._hello is None:
            return None
        floor = WATCHDOG_FLOOR if self.clock == "realtime" else LOCKED_WATCHDOG_FLOOR
        return max(WATCHDOG_PERIODS * self._hello.Ts, floor)

    def start(self) -> RobotServer:
        """Serve in a daemon thread (returns at once; :meth:`close` stops it)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self.serve_forever, name="forcekit-robot",
                                            daemon=True)
            self._thread.start()
        return self

    def serve_forever(self) -> None:
        """Serve until :meth:`close` (or until ``runs`` runs have ended)."""
        try:
            while not self._closed.is_set():
                if self.runs is not None and self.runs_done >= self.runs:
                    return
                self._serve_once(time.perf_counter())
        except OSError:
            if not self._closed.is_set():       # the socket closed under us by close(): done
                self._crashed()
                raise
        except KeyboardInterrupt:
            raise                               # Ctrl-C: the run ends below, braking
        except BaseException:
            self._crashed()
            raise
        finally:
            with self._lock:
                self._finish_run()

    def _crashed(self) -> None:
        """The serving loop itself failed: the robot stops, and says so."""
        import traceback

        with self._lock:
            if not self._over:
                self._fault("the robot's server failed: " + traceback.format_exc(limit=3))

    def close(self) -> None:
        """Stop serving, brake the robot if a run is on, and close the socket."""
        self._closed.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        with self._lock:
            self._finish_run()
        self._sock.close()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the serving thread ends (``runs`` done or closed); False on timeout."""
        if self._thread is None:
            return True
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def __enter__(self) -> RobotServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def report(self) -> dict:
        """JSON-friendly state: status, cycle, why it stopped, counters, address, peer, clock."""
        return {"status": self.status.name.lower(), "cycle": self.cycle, "reason": self.reason,
                "counts": dict(self.counts), "address": self.url, "clock": self.clock,
                "peer": None if self.peer is None else f"{self.peer[0]}:{self.peer[1]}",
                "watchdog": self.watchdog, "runs": self.runs_done,
                "events": [dict(e) for e in self.events]}

    # --- the serving loop -----------------------------------------------------
    def _serve_once(self, now: float) -> None:
        """Wait for one datagram or the next deadline, handle it, then the clock and watchdog."""
        self._sock.settimeout(max(0.0, min(self._next_wake(now) - now, _POLL)))
        try:
            data, address = self._sock.recvfrom(MAX_PACKET + 1)
        except (TimeoutError, BlockingIOError):    # a deadline is due (timeout 0: non-blocking)
            data = None
        except ConnectionError:        # an ICMP error of an earlier send (the peer is gone)
            data = None
        with self._lock:
            if data is not None:
                self._handle(data, address[:2], time.perf_counter())
            self._tick(time.perf_counter())

    def _next_wake(self, now: float) -> float:
        if self._over:
            return now + _POLL
        wake = now + _POLL
        if self.status is Status.OK:
            wake = min(wake, self._last_command + self._limit())
        if self._next_step is not None:
            wake = min(wake, self._next_step)
        return wake

    def _limit(self) -> float:
        return self.start_timeout if self._commands == 0 else self.watchdog

    def _handle(self, data: bytes, address: tuple[str, int], now: float) -> None:
        if not self._from_peer(address):
            self.counts["foreign"] += 1
            return
        try:
            packet = decode(data)
        except MalformedPacket:
            self.counts["malformed"] += 1
            return
        if isinstance(packet, Hello):
            self._on_hello(packet, address, now)
            return
        if self._hello is None or address != self.peer:
            self.counts["unexpected"] += 1       # no run from this address: nothing to act on
            return
        self._last_heard = now
        if isinstance(packet, Order):
            self._on_command(packet, now)
        elif isinstance(packet, Bye):
            self._on_bye(packet)
        else:                                    # a STATE: robots do not take those
            self.counts["unexpected"] += 1

    def _from_peer(self, address) -> bool:
        if self.peer is not None:
            return address == self.peer
        if self._peer_fixed is not None:
            host, port = self._peer_fixed
            return address[0] == host and (port is None or address[1] == port)
        return True                    # no peer yet: the first valid HELLO names it

    def _on_hello(self, hello: Hello, address, now: float) -> None:
        if not self._over:
            if (address == self.peer and hello.sequence == self._hello.sequence
                    and self._commands == 0 and self.status is Status.OK):
                self.counts["duplicate"] += 1   # its STATE 0 was lost: say it again
                self._send(self._state_bytes)
            else:
                self.counts["unexpected"] += 1  # a run is on: one at a time
            return
        n = self.backend.n_joints
        refusal = None
        if hello.n_joints != n:
            refusal = f"a HELLO for {hello.n_joints} joint(s): this robot has {n}"
        elif hello.mode is not Mode.TORQUE and hello.mode not in getattr(self.backend, "modes", ()):
            refusal = f"a HELLO asking for {hello.mode.name} commands: this robot takes torques only"
        elif hello.locked != (self.clock == "locked"):
            refusal = (f"a HELLO for a {'locked' if hello.locked else 'realtime'} clock: this "
                       f"robot runs a {self.clock} clock")
        if refusal is not None:
            self.counts["unexpected"] += 1
            self._event("refused", refusal, level=logging.WARNING)
            # one answer, so the controller need not wait to learn it: FAULT, no readings
            nan = np.full(hello.n_joints, np.nan)
            try:
                self._sock.sendto(encode(State(sequence=0, time=0.0, position=nan, force=nan,
                                               ack=hello.sequence, status=Status.FAULT)), address)
            except OSError:
                pass
            return
        self.peer = address
        self._hello, self.cycle, self.reason, self.status = hello, 0, "", Status.OK
        self._order_seq, self._commands = hello.sequence, 0
        self._torque = np.zeros(n) if n > 1 else 0.0
        self._last_command = self._last_heard = now
        self._next_step, self._over, self._stopped = None, False, False
        self._position = self._force = np.full(n, np.nan)
        self._measured: int | None = None       # the cycle of the last fresh measurement
        self._wrench = np.full(6, np.nan) if self._layout.wrench else None
        try:
            if hello.mode is not Mode.TORQUE:
                self.backend.set_mode(hello.mode)
            self.backend.start(hello.Ts, hello.n_cycles)
            self.backend.warm_up()          # first-call costs now, not in the first period
        except Exception as exc:                     # noqa: BLE001 - reported, the robot holds
            self._fault(f"the robot could not start a run of {hello.n_cycles} cycles at "
                        f"Ts = {hello.Ts:g} s: {type(exc).__name__}: {exc}")
            self._send_state(ack=hello.sequence)
            return
        self._event("hello", f"run of {hello.n_cycles} cycles at Ts = {hello.Ts:g} s from "
                             f"{address[0]}:{address[1]} ({self.clock} clock, watchdog "
                             f"{self.watchdog * 1e3:.4g} ms)")
        self._measure_and_send(ack=hello.sequence)

    def _on_command(self, order: Order, now: float) -> None:
        hello = self._hello
        if order.sequence <= self._order_seq:
            self.counts["duplicate" if order.sequence == self._order_seq else "old"] += 1
            return
        if order.n_joints != hello.n_joints or order.mode is not hello.mode:
            self.counts["unexpected"] += 1
            return
        self._order_seq = order.sequence
        if self.status is not Status.OK:
            # braked or ended: nothing moves; the answer says why (a locked controller waits for it)
            self.counts["unexpected"] += 1
            if self._next_step is None:
                self._send_state(ack=order.sequence)
            return
        self._commands += 1
        self.counts["commands"] += 1
        self._last_command = now
        self._torque = float(order.value[0]) if hello.n_joints == 1 else order.value
        if self.clock == "locked":
            self._advance(ack=order.sequence)
        elif self._next_step is None:
            # the first command starts the robot's schedule, half a period out of phase with
            # the controller's: a command has half a period to arrive, and so has a state
            self._next_step = now + 0.5 * hello.Ts

    def _on_bye(self, bye: Bye) -> None:
        if bye.sequence <= self._order_seq:
            self.counts["old"] += 1
            return
        self._order_seq = bye.sequence
        if self.status is Status.OK:
            self.status = Status.ENDED
            self._event("ended", f"BYE from the controller at cycle {self.cycle}")
        self._finish_run()

    def _tick(self, now: float) -> None:
        """The watchdog, the realtime schedule's step that is due, the end of a run."""
        if self._over:
            return
        if self.status is Status.OK and now - self._last_command > self._limit():
            self._brake(now)
        step = self._next_step
        if step is not None and now >= step:
            Ts = self._hello.Ts
            behind = math.floor((now - step) / Ts)
            if behind > 0:                        # overrun: skip wholly elapsed periods, never burst
                self.counts["missed"] += behind
                step += behind * Ts
            self._next_step = step + Ts
            self._advance(ack=self._order_seq)
        if self.status is not Status.OK and self._next_step is None:
            self._stop_backend()
            # without a BYE, the run is over once the controller has been quiet a while
            if now - max(self._last_heard, self._stopped_at) > max(self.watchdog, 0.2):
                self._finish_run()

    def _advance(self, ack: int) -> None:
        """Apply the held torque (zero once braked) for one period; send the next STATE."""
        hello = self._hello
        if hello.n_cycles and self.cycle >= hello.n_cycles:
            self._next_step = None
            return
        n = hello.n_joints
        torque = self._torque if self.status is Status.OK else (0.0 if n == 1 else np.zeros(n))
        try:
            self.backend.write(torque)
        except Exception as exc:                  # noqa: BLE001 - the robot stops itself, says why
            self._fault(f"{type(exc).__name__} stepping cycle {self.cycle}: {exc}")
            self._send_state(ack=ack)
            return
        self.cycle += 1
        if hello.n_cycles and self.cycle >= hello.n_cycles:
            if self.status is Status.OK:
                self.status = Status.ENDED
                self._event("ended", f"the run's last cycle ({hello.n_cycles}) reached")
            self._next_step = None
        self._measure_and_send(ack=ack)

    def _measure_and_send(self, ack: int) -> None:
        m, lay = self._m, self._layout
        m[:] = np.nan
        fresh = True
        try:
            fresh = self.backend.read(m) is not False
        except Exception as exc:                  # noqa: BLE001
            self._fault(f"{type(exc).__name__} reading cycle {self.cycle}: {exc}")
        if not fresh and self._measured is not None:
            # no fresh measurement (a sensor dropout): the last one again, as of its own cycle,
            # which the controller's backend takes as stale (not advanced)
            self._send_state(ack=ack, cycle=self._measured)
            return
        self._measured = self.cycle
        self._position = m[lay.position].copy()
        self._force = m[lay.force].copy()
        self._wrench = m[lay.wrench_slice].copy() if lay.wrench else None
        self._send_state(ack=ack)

    def _send_state(self, ack: int, cycle: int | None = None) -> None:
        cycle = self.cycle if cycle is None else cycle
        self._state_bytes = encode(State(sequence=cycle, time=cycle * self._hello.Ts,
                                         position=self._position, force=self._force, ack=ack,
                                         status=self.status, wrench=self._wrench))
        self._send(self._state_bytes)

    def _send(self, data: bytes) -> None:
        try:
            self._sock.sendto(data, self.peer)
            self.counts["states"] += 1
        except OSError:                 # the peer is gone (ICMP) or the socket closed: nothing to tell
            pass

    # --- stopping -------------------------------------------------------------
    def _brake(self, now: float) -> None:
        what = "first command" if self._commands == 0 else "valid command"
        self.status = Status.WATCHDOG
        self._event("watchdog", f"no {what} for {(now - self._last_command) * 1e3:.4g} ms "
                                f"(watchdog {self._limit() * 1e3:.4g} ms) at cycle {self.cycle}: "
                                + ("zero torque every period, then holding"
                                   if self._next_step is not None else "stopped, holding"),
                    level=logging.WARNING)
        if self._next_step is None:     # locked (or realtime not yet stepping): say so at once
            self._send_state(ack=self._order_seq)

    def _fault(self, message: str) -> None:
        self.status = Status.FAULT
        self._next_step = None
        self._event("fault", message, level=logging.ERROR)

    def _event(self, kind: str, message: str, level: int = logging.INFO) -> None:
        if kind in ("watchdog", "fault"):
            self.reason = message
        self.events.append({"event": kind, "message": message, "cycle": self.cycle,
                            "wall": time.time()})
        _log.log(level, "%s: %s", kind, message)

    def _stop_backend(self) -> None:
        """``backend.stop()`` once per run (zero torque and brakes)."""
        if self._stopped:
            return
        self._stopped, self._stopped_at = True, time.perf_counter()
        try:
            self.backend.stop()
        except Exception as exc:                  # noqa: BLE001
            self._event("stop error", f"{type(exc).__name__}: {exc}", level=logging.ERROR)

    def _finish_run(self) -> None:
        """The run is over: the backend stopped once, the run counted, a new HELLO welcome."""
        if self._over:
            return
        if self.status is Status.OK:
            self.status = Status.ENDED
            self._event("ended", "the server closed during the run")
        self._next_step = None
        self._stop_backend()
        self._over = True
        self.runs_done += 1
        if self._peer_fixed is None:
            self.peer = None            # a learned peer serves its run; the next HELLO names the next
