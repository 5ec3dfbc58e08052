"""The lossy UDP relay, with plain sockets on loopback: what it forwards, drops, delays,
reorders, duplicates and spoils, seeded and counted."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from forcekit import ParameterError
from forcekit.runtime import Impairment, LossyRelay
from forcekit.runtime._protocol import MalformedPacket, Order, State, decode, encode

Ts = 0.005
TIMEOUT = 2.0


@pytest.fixture
def ends():
    """A 'robot' and a 'controller' socket on 127.0.0.1, closed after the test."""
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    controller = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for s in (robot, controller):
            s.bind(("127.0.0.1", 0))
            s.settimeout(TIMEOUT)
        yield robot, controller
    finally:
        robot.close()
        controller.close()


def _state(k):
    return encode(State(sequence=k, time=k * Ts, position=np.array([0.1 * k]), force=np.array([0.0])))


def _order(k):
    return encode(Order(sequence=k + 1, value=np.array([0.01 * k]), ack=k, time=k * Ts))


def _receive(sock, n=None, quiet=0.15):
    """Datagrams until n arrived or none came for ``quiet`` s (at most TIMEOUT in all)."""
    out, end = [], time.monotonic() + TIMEOUT
    sock.settimeout(quiet)
    try:
        while time.monotonic() < end and (n is None or len(out) < n):
            try:
                out.append(sock.recvfrom(65535)[0])
            except TimeoutError:
                if n is None:
                    break
    finally:
        sock.settimeout(TIMEOUT)
    return out


def _to_robot(relay, controller, packets, gap=0.0):
    for p in packets:
        controller.sendto(p, relay.address)
        if gap:
            time.sleep(gap)


def _open_path(relay, robot, controller):
    """The controller speaks first (the relay learns where to send the robot's answers)."""
    controller.sendto(_order(0), relay.address)
    assert robot.recvfrom(65535)[0] == _order(0)


def test_an_unimpaired_relay_forwards_both_ways_in_order(ends):
    robot, controller = ends
    with LossyRelay(robot.getsockname()) as relay:
        _to_robot(relay, controller, [_order(k) for k in range(20)])
        assert _receive(robot, 20) == [_order(k) for k in range(20)]
        for k in range(20):
            robot.sendto(_state(k), relay.address)
        assert _receive(controller, 20) == [_state(k) for k in range(20)]
        counts = relay.counts
    assert counts["to_robot"]["received"] == counts["to_robot"]["forwarded"] == 20
    assert counts["to_controller"]["received"] == counts["to_controller"]["forwarded"] == 20
    assert all(counts[d][c] == 0 for d in counts for c in ("dropped", "corrupted", "duplicated"))


def test_random_drops_are_seeded_per_datagram(ends):
    robot, controller = ends
    packets = [_order(k) for k in range(200)]
    with LossyRelay(robot.getsockname(), drop=0.3, seed=7) as relay:
        _to_robot(relay, controller, packets, gap=1e-4)
        got = _receive(robot)
        fate = list(relay.decisions["to_robot"])
        counts = relay.counts["to_robot"]
    kept = [p for p, actions in zip(packets, fate, strict=True) if "drop" not in actions]
    assert got == kept and counts["dropped"] == 200 - len(kept)
    assert 30 < counts["dropped"] < 90                      # about 30 % of 200
    # the same seed: the same datagrams lost; another seed: others
    with LossyRelay(robot.getsockname(), drop=0.3, seed=7) as again:
        _to_robot(again, controller, packets, gap=1e-4)
        _receive(robot)
        assert list(again.decisions["to_robot"]) == fate
    with LossyRelay(robot.getsockname(), drop=0.3, seed=8) as other:
        _to_robot(other, controller, packets, gap=1e-4)
        _receive(robot)
        assert list(other.decisions["to_robot"]) != fate


def test_a_scheduled_burst_drops_the_states_of_its_window(ends):
    # "drop every packet from t = 1 s for 50 ms": by the packets' own time stamps
    robot, controller = ends
    with LossyRelay(robot.getsockname(), schedule=[Impairment("drop", 1.0, 0.05)]) as relay:
        _open_path(relay, robot, controller)
        for k in range(190, 220):
            robot.sendto(_state(k), relay.address)
        got = [decode(d).sequence for d in _receive(controller)]
        assert relay.counts["to_controller"]["dropped"] == 10
    assert got == [k for k in range(190, 220) if not 200 <= k < 210]


def test_delays_fixed_and_scheduled_by_cycle(ends):
    robot, controller = ends
    delay = 0.05
    with LossyRelay(robot.getsockname(), delay_s=delay) as relay:
        t = time.monotonic()
        controller.sendto(_order(0), relay.address)
        robot.recvfrom(65535)
        assert time.monotonic() - t >= delay
        assert relay.counts["to_robot"]["delayed"] == 1
    # "delay packets by 2 periods from cycle 5" (a COMMAND's cycle is the STATE it answers)
    with LossyRelay(robot.getsockname(),
                    schedule=[Impairment("delay", 5, value=20 * Ts, clock="cycle")]) as relay:
        arrivals = {}
        for k in range(10):
            controller.sendto(_order(k), relay.address)
        t0 = time.monotonic()
        for _ in range(10):
            data = robot.recvfrom(65535)[0]
            arrivals[decode(data).ack] = time.monotonic() - t0
        assert sorted(arrivals) == list(range(10))
        assert min(arrivals[k] for k in range(5, 10)) >= 20 * Ts - 0.01
        assert max(arrivals[k] for k in range(5)) < 20 * Ts
        assert list(arrivals) == list(range(10))           # the delayed ones keep their order
        assert relay.counts["to_robot"]["delayed"] == 5


def test_reordering_swaps_neighbours_and_a_lone_one_waits_its_hold(ends):
    robot, controller = ends
    # every datagram is held and leaves just after the next: 1 0 3 2 5 4 ...
    with LossyRelay(robot.getsockname(), reorder=1.0, hold_s=1.0) as relay:
        _to_robot(relay, controller, [_order(k) for k in range(10)], gap=2e-3)
        got = [decode(d).ack for d in _receive(robot, 10)]
        assert relay.counts["to_robot"]["reordered"] == 10
    assert got == [1, 0, 3, 2, 5, 4, 7, 6, 9, 8]
    with LossyRelay(robot.getsockname(), reorder=1.0, hold_s=0.05) as relay:
        t = time.monotonic()
        controller.sendto(_order(0), relay.address)
        assert robot.recvfrom(65535)[0] == _order(0)       # no other came: after its hold
        assert time.monotonic() - t >= 0.05


def test_duplicates(ends):
    robot, controller = ends
    with LossyRelay(robot.getsockname(), duplicate=1.0) as relay:
        _to_robot(relay, controller, [_order(k) for k in range(5)])
        got = _receive(robot, 10)
        counts = relay.counts["to_robot"]
    assert got == [_order(k) for k in range(5) for _ in (0, 1)]
    assert counts["duplicated"] == 5 and counts["forwarded"] == 10


def test_corrupted_datagrams_are_malformed_for_the_receiver(ends):
    robot, controller = ends
    with LossyRelay(robot.getsockname(), corrupt=1.0, seed=3) as relay:
        _to_robot(relay, controller, [_order(k) for k in range(50)])
        got = _receive(robot, 50)
        assert relay.counts["to_robot"]["corrupted"] == 50
    assert len(got) == 50
    for data in got:
        with pytest.raises(MalformedPacket):
            decode(data)


def test_random_impairments_act_on_their_direction_only(ends):
    robot, controller = ends
    with LossyRelay(robot.getsockname(), drop=1.0, direction="to_controller") as relay:
        _open_path(relay, robot, controller)                # commands pass
        for k in range(5):
            robot.sendto(_state(k), relay.address)
        assert _receive(controller) == []                   # states are lost
        assert relay.counts["to_controller"]["dropped"] == 5
        assert relay.counts["to_robot"]["dropped"] == 0
    # a schedule has its own direction
    with LossyRelay(robot.getsockname(),
                    schedule=[Impairment("drop", 0, direction="to_robot", clock="wall")]) as relay:
        _to_robot(relay, controller, [_order(k) for k in range(3)])
        assert _receive(robot) == []


def test_the_robots_datagrams_before_any_controller_are_dropped_and_counted(ends):
    robot, _ = ends
    with LossyRelay(robot.getsockname()) as relay:
        robot.sendto(_state(0), relay.address)
        deadline = time.monotonic() + TIMEOUT
        while relay.counts["to_controller"]["received"] == 0 and time.monotonic() < deadline:
            time.sleep(1e-3)
        assert relay.counts["to_controller"]["dropped"] == 1


def test_close_joins_the_thread_and_frees_the_port(ends):
    robot, _ = ends
    relay = LossyRelay(robot.getsockname())
    assert relay.address[0] == "127.0.0.1" and relay.address[1] > 0
    relay.close()
    assert not relay._thread.is_alive()
    relay.close()                                           # twice is harmless
    again = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        again.bind(relay.address)                           # the port is free again
    finally:
        again.close()


@pytest.mark.parametrize("kw, named", [
    (dict(drop=1.5), "drop = 1.5"),
    (dict(duplicate=-0.1), "duplicate = -0.1"),
    (dict(delay_s=float("nan")), "delay_s = nan"),
    (dict(direction="sideways"), "'sideways'"),
    (dict(seed=-1), "seed = -1"),
    (dict(schedule=["drop@1"]), "'drop@1'"),
])
def test_bad_options_are_refused(kw, named):
    with pytest.raises(ParameterError) as info:
        LossyRelay(("127.0.0.1", 9), **kw)
    assert named in str(info.value)


def test_bad_addresses_and_impairments_are_refused():
    with pytest.raises(ParameterError, match="robot_address"):
        LossyRelay("127.0.0.1:9")
    with pytest.raises(ParameterError, match="action"):
        Impairment("melt", 1.0)
    with pytest.raises(ParameterError, match="clock"):
        Impairment("drop", 1.0, clock="sundial")
    with pytest.raises(ParameterError, match="delay"):
        Impairment("delay", 1.0)                            # a delay needs its value
    with pytest.raises(ParameterError, match="start"):
        Impairment("drop", -1.0)


def test_junk_goes_ahead_of_the_intact_datagram(ends):
    robot, controller = ends
    with LossyRelay(robot.getsockname(), junk=1.0, seed=5) as relay:
        _to_robot(relay, controller, [_order(k) for k in range(20)])
        got = _receive(robot, 40)
        assert relay.counts["to_robot"]["junk"] == 20
        assert relay.counts["to_robot"]["forwarded"] == 40
    assert got[1::2] == [_order(k) for k in range(20)]       # every real one, intact, in order
    for data in got[0::2]:
        with pytest.raises(MalformedPacket):
            decode(data)
