"""The robot link's wire format: round trips, every rejection, and fuzzing of both ends."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from forcekit._core.errors import ParameterError
from forcekit.runtime import (PROTOCOL_VERSION, Bye, Hello, MalformedPacket, Mode, Order,
                              RobotServer, SimulatedJoint, State, Status, UdpBackend, decode,
                              encode)
from forcekit.runtime._protocol import HEADER_SIZE, MAX_JOINTS, Kind, packet_dtype

WAIT = 2.0   # s: the longest any test here waits for a datagram


# --- round trips -----------------------------------------------------------------------------

@pytest.mark.parametrize("mode", list(Mode))
@pytest.mark.parametrize("locked", [False, True])
def test_hello_round_trip(mode, locked):
    hello = Hello(Ts=0.001, n_cycles=2**40, n_joints=7, mode=mode, locked=locked, sequence=3,
                  time=1.5)
    assert decode(encode(hello)) == hello


@pytest.mark.parametrize("n", [1, 2, 7, MAX_JOINTS])
@pytest.mark.parametrize("wrench", [False, True])
def test_state_round_trip(n, wrench):
    rng = np.random.default_rng(n)
    q, f = rng.normal(size=n), rng.normal(size=n)
    q[0] = np.nan                       # a sensor fault travels as it is: the supervisor judges it
    w = rng.normal(size=6) if wrench else None
    state = State(sequence=2**32 - 1, time=12.345, position=q, force=f, ack=17,
                  status=Status.WATCHDOG, wrench=w)
    data = encode(state)
    assert len(data) == packet_dtype(Kind.STATE, n, wrench).itemsize
    back = decode(data)
    assert isinstance(back, State) and back.n_joints == n
    assert (back.sequence, back.time, back.ack, back.status) == (2**32 - 1, 12.345, 17, Status.WATCHDOG)
    np.testing.assert_array_equal(back.position, q)
    np.testing.assert_array_equal(back.force, f)
    if wrench:
        np.testing.assert_array_equal(back.wrench, w)
    else:
        assert back.wrench is None


@pytest.mark.parametrize("n", [1, 3, MAX_JOINTS])
@pytest.mark.parametrize("mode", list(Mode))
def test_command_round_trip(n, mode):
    value = np.linspace(-1.0, 1.0, n) * 1e-300 + np.arange(n)   # every bit of the float kept
    back = decode(encode(Order(sequence=9, value=value, mode=mode, ack=8, time=0.04)))
    assert isinstance(back, Order)
    assert (back.sequence, back.mode, back.ack, back.time, back.n_joints) == (9, mode, 8, 0.04, n)
    assert np.array_equal(back.value, value)


def test_bye_round_trip():
    assert decode(encode(Bye(sequence=4001, reason=2, n_joints=3, time=2.0))) == Bye(4001, 2, 3, 2.0)


def test_the_header_is_32_little_endian_bytes():
    data = encode(Bye(sequence=1))
    assert len(data) == HEADER_SIZE == 32
    assert data[:4] == b"FKRL" and int.from_bytes(data[4:6], "little") == PROTOCOL_VERSION


# --- every rejection -----------------------------------------------------------------------------

def _command(**fields) -> bytearray:
    rec = np.frombuffer(bytearray(encode(Order(sequence=5, value=np.array([0.1, 0.2])))),
                        packet_dtype(Kind.COMMAND, 2))[0:1].copy()
    for name, value in fields.items():
        rec[name] = value
    return bytearray(rec.tobytes())


def _hello_with_period(Ts) -> bytes:
    rec = np.frombuffer(bytearray(encode(Hello(0.005, 10))), packet_dtype(Kind.HELLO)).copy()
    rec["Ts"] = Ts
    return rec.tobytes()


def _state_with_status(status) -> bytes:
    rec = np.frombuffer(bytearray(encode(State(1, 0.0, np.zeros(1), np.zeros(1)))),
                        packet_dtype(Kind.STATE, 1)).copy()
    rec["status"] = status
    return rec.tobytes()


@pytest.mark.parametrize("data, reason", [
    (b"", "shorter than the 32-byte header"),
    (bytes(31), "shorter than the 32-byte header"),
    (bytes(_command(magic=0x12345678)), "magic 0x12345678"),
    (bytes(_command(version=PROTOCOL_VERSION + 1)), f"version {PROTOCOL_VERSION + 1}"),
    (bytes(_command(kind=9)), "kind 9"),
    (bytes(_command(mode=7)), "mode 7"),
    (bytes(_command(n_joints=0)), "n_joints 0"),
    (bytes(_command(n_joints=MAX_JOINTS + 1)), f"n_joints {MAX_JOINTS + 1}"),
    (bytes(_command(flags=0x8)), "flags 0x0008"),
    (bytes(_command(reserved=1)), "reserved field 1"),
    (bytes(_command(flags=1)), "COMMAND with flags 1"),
    (bytes(_command(status=2)), "COMMAND with status 2"),
    (bytes(_command(n_joints=3)), "a COMMAND of 3 joint(s) is 56"),
    (bytes(_command())[:-1], "47 bytes: a COMMAND of 2 joint(s) is 48"),
    (bytes(_command()) + b"\0", "49 bytes"),
    (bytes(_command(value=[0.0, np.nan])), "expected finite numbers"),
    (bytes(_command(value=[np.inf, 0.0])), "expected finite numbers"),
    (_hello_with_period(np.nan), "HELLO period nan"),
    (_hello_with_period(0.0), "HELLO period 0.0"),
    (_hello_with_period(2.0), "HELLO period 2.0"),
    (_state_with_status(99), "STATE status 99"),
])
def test_every_rejection_names_its_reason(data, reason):
    with pytest.raises(MalformedPacket) as info:
        decode(data)
    assert reason in str(info.value)


@pytest.mark.parametrize("packet, text", [
    (Order(1, np.array([np.nan])), "Order.value"),
    (Order(1, np.array([0.0, np.inf])), "Order.value"),
    (Hello(Ts=0.0, n_cycles=1), "Hello.Ts"),
    (Hello(Ts=float("nan"), n_cycles=1), "Hello.Ts"),
    (Hello(Ts=0.005, n_cycles=-1), "Hello.n_cycles"),
    (Order(2**32, np.zeros(1)), "sequence = 4294967296"),
    (Order(1, np.zeros(MAX_JOINTS + 1)), "n_joints = 65"),
    (State(1, 0.0, np.zeros(2), np.zeros(3)), "State.force has 3 values"),
    (State(1, 0.0, np.zeros(1), np.zeros(1), wrench=np.zeros(5)), "State.wrench has 5 values"),
    ("not a packet", "expected a Hello, State, Order or Bye"),
])
def test_encode_refuses_what_must_not_go_on_the_wire(packet, text):
    with pytest.raises(ParameterError) as info:
        encode(packet)
    assert text in str(info.value)


# --- fuzzing decode ---------------------------------------------------------------------------

_VALID = [encode(Hello(0.005, 100)), encode(State(3, 0.015, np.ones(2), np.ones(2), wrench=np.ones(6))),
          encode(Order(4, np.array([0.25]))), encode(Bye(7))]


@st.composite
def mutated(draw):
    """A valid packet with a few bytes overwritten, cut short or extended."""
    data = bytearray(draw(st.sampled_from(_VALID)))
    for _ in range(draw(st.integers(1, 4))):
        data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
    cut = draw(st.integers(-3, 3))
    return bytes(data[:len(data) + cut] if cut < 0 else data + bytes(cut))


datagrams = st.one_of(st.binary(max_size=1200), mutated())


@settings(max_examples=400, deadline=None)
@given(datagrams)
def test_decode_raises_only_malformed_packet(data):
    try:
        packet = decode(data)
    except MalformedPacket:
        return
    assert isinstance(packet, Hello | State | Order | Bye)
    if isinstance(packet, Order):
        assert np.all(np.isfinite(packet.value))
    assert encode(packet) == data           # what decodes is exactly what encodes to it


# --- fuzzing the robot: nothing crashes, nothing moves -------------------------------------------

def _joint():
    from forcekit.studies import load_scenario

    sc = load_scenario("fig5.4")
    spec = sc.runs[0]
    return SimulatedJoint(sc.model, **sc.world(spec))


def _dropped(robot) -> int:
    c = robot.counts
    return c["malformed"] + c["foreign"] + c["unexpected"] + c["old"] + c["duplicate"]


def _wait_for(predicate, what: str, timeout: float = WAIT) -> None:
    end = time.perf_counter() + timeout
    while not predicate():
        if time.perf_counter() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.0005)


@pytest.fixture(scope="module")
def robot_in_a_run():
    """A locked robot (thread) in the middle of a run, its controller a plain socket."""
    robot = RobotServer(_joint(), clock="locked", watchdog=120.0)
    controller = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        robot.start()
        controller.bind(("127.0.0.1", 0))
        controller.settimeout(WAIT)
        controller.connect(robot.address)
        controller.send(encode(Hello(0.005, 1000, locked=True)))
        assert decode(controller.recv(2048)).sequence == 0
        for seq in (1, 2, 3):
            controller.send(encode(Order(seq, np.array([0.05]), ack=seq - 1)))
            assert decode(controller.recv(2048)).ack == seq
        yield robot, controller, stranger
    finally:
        controller.close()
        stranger.close()
        robot.close()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.filter_too_much])
@given(data=datagrams, foreign=st.booleans())
def test_a_robot_under_fuzz_neither_crashes_nor_moves(robot_in_a_run, data, foreign):
    robot, controller, stranger = robot_in_a_run
    try:                       # a packet that is valid and news (a newer COMMAND, a BYE) may move it
        packet = decode(data)
        assume(foreign or not isinstance(packet, Order | Bye) or packet.sequence <= 3)
    except MalformedPacket:
        pass
    states = robot.backend.states
    before, cycle = _dropped(robot), robot.cycle
    (stranger.sendto(data, robot.address) if foreign else controller.send(data))
    _wait_for(lambda: _dropped(robot) > before, "the robot to count the datagram")
    assert robot.cycle == cycle == 3 and robot.status is Status.OK
    assert np.array_equal(robot.backend.states, states, equal_nan=True)
    assert robot._thread.is_alive()
    if foreign:
        assert robot.counts["foreign"] >= 1


def test_the_robot_still_serves_after_the_fuzz(robot_in_a_run):
    robot, controller, _ = robot_in_a_run
    while True:                # answers to fuzzed HELLOs (STATE 0 again) may still be queued
        controller.settimeout(0.05)
        try:
            controller.recv(2048)
        except TimeoutError:
            break
    controller.settimeout(WAIT)
    controller.send(encode(Order(4, np.array([0.05]), ack=3)))
    state = decode(controller.recv(2048))
    assert (state.sequence, state.ack, state.status) == (4, 4, Status.OK)
    assert robot.cycle == 4


# --- fuzzing the controller's backend -----------------------------------------------------------

@pytest.fixture(scope="module")
def backend_with_a_fake_robot():
    """A realtime UdpBackend started against a plain socket playing the robot."""
    fake = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    backend = None
    try:
        fake.bind(("127.0.0.1", 0))
        fake.settimeout(WAIT)
        backend = UdpBackend(f"udp://127.0.0.1:{fake.getsockname()[1]}", clock="realtime",
                             timeout=3600.0)
        import threading

        def answer():
            hello, address = fake.recvfrom(2048)
            fake.sendto(encode(State(0, 0.0, np.array([0.5]), np.array([1.5]), ack=0)), address)
            answer.address = address

        thread = threading.Thread(target=answer, daemon=True)
        thread.start()
        backend.start(0.005, 1000)
        thread.join(WAIT)
        m = np.full(backend.layout.size, np.nan)
        assert backend.read(m) and m[1] == 0.5
        yield backend, fake, answer.address
    finally:
        if backend is not None:
            backend.stop()
        fake.close()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.filter_too_much])
@given(data=datagrams)
def test_a_backend_under_fuzz_neither_crashes_nor_reads_junk(backend_with_a_fake_robot, data):
    backend, fake, address = backend_with_a_fake_robot
    try:                       # a valid newer STATE is news, a braking one a stop: not junk
        packet = decode(data)
        assume(not isinstance(packet, State) or (packet.sequence == 0 and packet.status is Status.OK
                                                 and packet.n_joints == 1 and packet.wrench is None))
    except MalformedPacket:
        pass
    before = backend.counts["received"]
    fake.sendto(data, address)
    m = np.full(backend.layout.size, 7.0)
    end = time.perf_counter() + WAIT
    while backend.counts["received"] == before:
        assert backend.read(m) is False          # junk is never a fresh measurement
        assert time.perf_counter() < end, "the datagram never reached the backend"
    assert np.all(m == 7.0)                      # and nothing was written into the measurement
