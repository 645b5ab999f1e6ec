"""The suction valve over CAN: the DBC, the host's Valve against the simulated ValveNode on a
virtual bus (seal, no seal, the three faults, host heartbeat loss), the bus specs, the
socketcand server's protocol, and a Valve in this process reaching a valve in another one over
python-can's socketcand client."""

from __future__ import annotations

import itertools
import math
import select
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

import can
import pytest

from staxbt.robots.fetch.peer.socketcand import SocketcandServer
from staxbt.robots.fetch.peer.valve_node import (
    LEAK_KPA,
    MAX_KPA,
    NO_SEAL_FRACTION,
    TAU_ON_S,
    ValveNode,
    serve_valve,
)
from staxbt.robots.fetch.valve import (
    DBC_PATH,
    Valve,
    ValveError,
    load_dbc,
    open_bus,
    parse_can,
)

HOLD, PART = 40.0, 25.0
_channels = itertools.count()


def _channel() -> str:
    return f"test-valve-{next(_channels)}"


def _frame(name: str, **values: int | float) -> can.Message:
    message = load_dbc().get_message_by_name(name)
    return can.Message(arbitration_id=message.frame_id, data=message.encode(values),
                       is_extended_id=False)


def _statuses(bus: can.BusABC) -> list[dict]:
    """Every VALVE_STATUS waiting on ``bus``, decoded."""
    status = load_dbc().get_message_by_name("VALVE_STATUS")
    out = []
    while (msg := bus.recv(timeout=0)) is not None:
        if msg.arbitration_id == status.frame_id:
            out.append(status.decode(msg.data, decode_choices=False))
    return out


def _until(predicate: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


# -- the DBC ---------------------------------------------------------------------------------

def test_dbc_ids_and_round_trip_of_every_message() -> None:
    db = load_dbc()
    ids = {m.name: m.frame_id for m in db.messages}
    assert ids == {"VALVE_COMMAND": 0x220, "VALVE_STATUS": 0x1A0, "HOST_HEARTBEAT": 0x701,
                   "VALVE_HEARTBEAT": 0x720}
    samples = {
        "VALVE_COMMAND": {"vacuum": 1, "sequence": 200},
        "VALVE_STATUS": {"vacuum": 1, "hold_reached": 1, "part_present": 1,
                         "evacuation_timeout": 0, "host_lost": 1, "pressure": 52.3,
                         "sequence": 7},
        "HOST_HEARTBEAT": {"counter": 255},
        "VALVE_HEARTBEAT": {"counter": 9, "state": 2},
    }
    for message in db.messages:
        assert not message.is_extended_frame and message.length <= 8
        assert all(s.byte_order == "little_endian" and s.comment for s in message.signals)
        values = samples[message.name]
        decoded = db.decode_message(message.frame_id, message.encode(values),
                                    decode_choices=False)
        assert decoded == pytest.approx(values)
    # Known bytes: flags in byte 0 (bit 0 vacuum, 1 hold, 2 part, 3 timeout, 4 host lost),
    # pressure in 0.1 kPa little endian, the sequence last.
    status = db.get_message_by_name("VALVE_STATUS")
    assert status.encode(samples["VALVE_STATUS"]) == bytes([0x17, 0x0B, 0x02, 0x07])
    assert db.get_message_by_name("VALVE_COMMAND").encode(samples["VALVE_COMMAND"]) == \
        bytes([0x01, 200])
    assert db.get_message_by_name("VALVE_COMMAND").encode({"vacuum": "on", "sequence": 1}) == \
        bytes([0x01, 0x01])
    assert status.cycle_time == 20
    assert db.get_message_by_name("HOST_HEARTBEAT").cycle_time == 100


# -- the node's model, on a clock of the test's own -------------------------------------------

class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _stepped_node(sealed: bool, **kwargs) -> tuple[ValveNode, can.BusABC, _Clock]:
    channel = _channel()
    clock = _Clock()
    node = ValveNode(can.Bus(interface="virtual", channel=channel), sealed=lambda: sealed,
                     hold_kpa=HOLD, part_kpa=PART, evacuation_s=0.5, clock=clock, **kwargs)
    return node, can.Bus(interface="virtual", channel=channel), clock


def _run_to(node: ValveNode, clock: _Clock, ticks: range) -> None:
    for k in ticks:
        clock.t = k * 0.01
        node.step()


def test_node_model_known_answers_on_a_stepped_clock() -> None:
    node, host, clock = _stepped_node(sealed=True)
    try:
        host.send(_frame("VALVE_COMMAND", vacuum=1, sequence=5))
        _run_to(node, clock, range(0, 16))  # to t = 0.15 s, one time constant
        assert TAU_ON_S == 0.15
        assert node.pressure_kpa == pytest.approx(MAX_KPA * (1 - math.exp(-1)), abs=1e-9)
        statuses = _statuses(host)
        # The echo at t = 0, the periodic one at t = 0, then every 20 ms to 0.14: 1 + 1 + 7.
        assert len(statuses) == 9
        echo = statuses[0]
        assert echo["vacuum"] == 1 and echo["sequence"] == 5 and echo["pressure"] == 0
        last = statuses[-1]
        assert last["pressure"] == pytest.approx(
            round(MAX_KPA * (1 - math.exp(-0.14 / TAU_ON_S)), 1), abs=1e-9)
        assert last["hold_reached"] == 1 and last["part_present"] == 1 and node.held
        assert node.command_log == [(0.0, True)]
    finally:
        node.stop()
        host.shutdown()


def test_node_unsealed_reports_evacuation_timeout_after_t1() -> None:
    node, host, clock = _stepped_node(sealed=False)
    try:
        host.send(_frame("VALVE_COMMAND", vacuum=1, sequence=1))
        _run_to(node, clock, range(0, 49))
        assert not _statuses(host)[-1]["evacuation_timeout"]
        _run_to(node, clock, range(49, 61))  # past 0.5 s
        last = _statuses(host)[-1]
        assert last["evacuation_timeout"] == 1 and last["hold_reached"] == 0
        assert last["pressure"] == pytest.approx(LEAK_KPA, abs=0.1)
        assert not node.held
    finally:
        node.stop()
        host.shutdown()


def test_node_keeps_vacuum_and_flags_host_lost_when_the_heartbeat_stops() -> None:
    node, host, clock = _stepped_node(sealed=True, host_timeout_s=0.5)
    try:
        host.send(_frame("HOST_HEARTBEAT", counter=0))
        host.send(_frame("VALVE_COMMAND", vacuum=1, sequence=1))
        _run_to(node, clock, range(0, 51))  # to t = 0.50: exactly the timeout, not past it
        assert not node.host_lost
        _run_to(node, clock, range(51, 60))
        assert node.host_lost and node.vacuum and node.held
        assert _statuses(host)[-1]["host_lost"] == 1
        host.send(_frame("HOST_HEARTBEAT", counter=1))  # the host is back
        _run_to(node, clock, range(60, 62))
        assert not node.host_lost
    finally:
        node.stop()
        host.shutdown()


# -- Valve against ValveNode on a virtual bus ---------------------------------------------------

Rig = Callable[..., tuple[Valve, ValveNode]]


@pytest.fixture
def rig() -> Iterator[Rig]:
    made: list[tuple[Valve, ValveNode]] = []

    def make(sealed: bool = True, faults: frozenset[str] = frozenset(),
             evacuation_s: float = 0.5, channel: str | None = None) -> tuple[Valve, ValveNode]:
        channel = channel or _channel()
        node = ValveNode(can.Bus(interface="virtual", channel=channel), sealed=lambda: sealed,
                         hold_kpa=HOLD, part_kpa=PART, evacuation_s=evacuation_s,
                         faults=faults)
        node.start()
        valve = Valve(can.Bus(interface="virtual", channel=channel), hold_kpa=HOLD,
                      part_kpa=PART, evacuation_s=evacuation_s, heartbeat_timeout_s=0.5)
        made.append((valve, node))
        return valve, node

    yield make
    for valve, node in made:
        valve.close()
        node.stop()


def test_seal_within_the_evacuation_time(rig: Rig) -> None:
    valve, node = rig(sealed=True)
    result = valve.vacuum_on()
    assert result.ok, result.reason
    # 80 kPa·(1 − e^(−t/0.15 s)) reaches 40 kPa at 0.104 s; plus at most a tick and a status.
    assert 0.07 <= result.waited_s <= 0.3
    assert HOLD <= result.pressure_kpa < 50
    assert result.reason.startswith("sealed: ")
    assert valve.commanded and node.vacuum
    assert _until(lambda: valve.holding and node.held, 0.5)
    assert valve.silent() is None and valve.status_age_s() < 0.1
    assert valve.valve_state == 2 or _until(lambda: valve.valve_state == 2, 0.3)


def test_no_seal_when_nothing_is_on_the_cup_leaves_the_vacuum_on(rig: Rig) -> None:
    valve, node = rig(sealed=False)
    result = valve.vacuum_on()
    assert not result.ok
    assert 0.5 <= result.waited_s < 0.7
    assert result.pressure_kpa == pytest.approx(LEAK_KPA, abs=0.5)
    assert result.reason.startswith(f"no seal: {result.pressure_kpa:.1f} kPa did not reach the "
                                    "hold threshold 40 kPa within 0.5 s")
    assert valve.commanded and node.vacuum  # the caller decides, not the Valve
    assert not valve.holding
    assert [on for _, on in node.command_log] == [True]


def test_no_seal_fault_never_reaches_hold_even_sealed(rig: Rig) -> None:
    valve, node = rig(sealed=True, faults=frozenset({"no-seal"}))
    result = valve.vacuum_on()
    assert not result.ok and "did not reach the hold threshold" in result.reason
    # The pump pulls towards the fault's fraction of a sealed part's level and never past it
    # (how near it got in the evacuation time depends on how busy the machine is).
    assert 0.0 < result.pressure_kpa <= NO_SEAL_FRACTION * PART + 0.5 < HOLD
    assert node.vacuum
    assert _until(lambda: valve.status is not None and valve.status.evacuation_timeout, 0.3)


def test_vacuum_lost_calls_on_loss_once_while_watched(rig: Rig) -> None:
    valve, node = rig(sealed=True, faults=frozenset({"vacuum-lost"}))
    losses: list[tuple[float, float]] = []
    assert valve.vacuum_on().ok
    start = time.monotonic()
    valve.watch(lambda p: losses.append((p, time.monotonic() - start)))
    # Held from about 0.05 s after the command; the leak starts 0.5 s later and takes
    # 0.1·ln(72/17) ≈ 0.14 s to fall below 25 kPa.
    assert _until(lambda: bool(losses), 1.5)
    time.sleep(0.3)
    assert len(losses) == 1
    pressure, at = losses[0]
    assert pressure < PART
    assert 0.3 < at < 1.2
    assert node.vacuum and not node.held  # the valve still sucks; the object is slipping


def test_release_does_not_count_as_a_loss(rig: Rig) -> None:
    valve, node = rig(sealed=True)
    losses: list[float] = []
    assert valve.vacuum_on().ok
    valve.watch(losses.append)
    time.sleep(0.05)
    valve.vacuum_off()
    assert _until(lambda: valve.pressure_kpa < 1.0, 0.5)
    time.sleep(0.05)
    assert losses == []
    assert not valve.commanded and not node.vacuum
    assert [on for _, on in node.command_log] == [True, False]


def test_can_silent_is_reported_within_the_heartbeat_timeout(rig: Rig) -> None:
    valve, node = rig(sealed=True, faults=frozenset({"can-silent"}), evacuation_s=2.0)
    assert _until(lambda: valve.status is not None, 0.5) and valve.silent() is None
    t0 = time.monotonic()
    result = valve.vacuum_on()
    assert not result.ok
    assert "valve silent" in result.reason and "timeout 0.5 s" in result.reason
    assert time.monotonic() - t0 < 0.6  # the last status came just before the command
    reason = valve.silent()
    assert reason is not None and reason.startswith("valve silent: no status or heartbeat")
    assert valve.status_age_s() > 0.5
    assert node.vacuum  # the valve itself got the command and sucks
    with pytest.raises(ValveError, match="did not acknowledge vacuum off"):
        valve.vacuum_off()


def test_closing_the_valve_never_switches_off_and_the_node_holds(rig: Rig) -> None:
    channel = _channel()
    valve, node = rig(sealed=True, channel=channel)
    listener = can.Bus(interface="virtual", channel=channel)  # a third node on the bus
    try:
        assert valve.vacuum_on().ok
        valve.close()
        valve.close()  # idempotent
        on_wire: list[dict] = []
        assert _until(lambda: on_wire.extend(_statuses(listener)) or
                      (bool(on_wire) and on_wire[-1]["host_lost"] == 1), 0.8)
        assert node.host_lost and node.vacuum and node.held
        assert [on for _, on in node.command_log] == [True]
        assert on_wire[-1]["vacuum"] == 1
        assert on_wire[-1]["pressure"] > HOLD
        with pytest.raises(ValveError, match="closed"):
            valve.vacuum_off()
    finally:
        listener.shutdown()


def test_close_after_no_seal_sends_no_off_either(rig: Rig) -> None:
    valve, node = rig(sealed=False)
    assert not valve.vacuum_on().ok
    with valve:
        pass
    time.sleep(0.1)
    assert [on for _, on in node.command_log] == [True] and node.vacuum


def test_the_valve_refuses_bad_parameters() -> None:
    bus = can.Bus(interface="virtual", channel=_channel())
    try:
        good = {"hold_kpa": HOLD, "part_kpa": PART, "evacuation_s": 2.0,
                "heartbeat_timeout_s": 0.5}
        for field, bad, match in (("hold_kpa", -1.0, "hold_kpa"), ("part_kpa", 50.0, "part_kpa"),
                                  ("hold_kpa", 120.0, "hold_kpa"),
                                  ("evacuation_s", math.nan, "evacuation_s"),
                                  ("heartbeat_timeout_s", "0.5", "heartbeat_timeout_s")):
            with pytest.raises(ValueError, match=match):
                Valve(bus, **{**good, field: bad})
        with pytest.raises(ValueError, match="faults: unknown no-vacuum"):
            ValveNode(bus, sealed=lambda: True, hold_kpa=HOLD, part_kpa=PART, evacuation_s=1.0,
                      faults=frozenset({"no-vacuum"}))
        with pytest.raises(ValueError, match="hold_kpa 90 must be below 80"):
            ValveNode(bus, sealed=lambda: True, hold_kpa=90.0, part_kpa=PART, evacuation_s=1.0)
    finally:
        bus.shutdown()


# -- bus specs ----------------------------------------------------------------------------------

def test_parse_can_good_specs() -> None:
    assert parse_can("socketcan:can0") == ("socketcan", "can0")
    assert parse_can("virtual:valve") == ("virtual", "valve")
    assert parse_can("socketcand:127.0.0.1:29536:can0") == ("socketcand", "127.0.0.1:29536:can0")
    assert parse_can("socketcand:fetch.local:1:vcan0") == ("socketcand", "fetch.local:1:vcan0")
    # Only the first colon separates: udp_multicast channels are IPv6 addresses.
    assert parse_can("udp_multicast:ff15:7079::1") == ("udp_multicast", "ff15:7079::1")


@pytest.mark.parametrize(("spec", "match"), [
    ("can0", "expected INTERFACE:CHANNEL"),
    ("", "expected INTERFACE:CHANNEL"),
    ("socketcna:can0", "unknown interface 'socketcna'"),
    ("socketcan:", "channel after socketcan: is empty"),
    ("socketcand:127.0.0.1:can0", "socketcand:HOST:PORT:CHANNEL.*got 2 fields"),
    ("socketcand:127.0.0.1:99999:can0", "port '99999' is not 1-65535"),
    ("socketcand:127.0.0.1:x1:can0", "port 'x1'"),
    ("socketcand::29536:can0", "host '' is not"),
    ("socketcand:127.0.0.1:29536:", "channel '' is empty"),
])
def test_parse_can_bad_specs(spec: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_can(spec)


def test_open_bus_names_the_bus_when_nothing_listens() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: connections are refused
        t0 = time.monotonic()
        with pytest.raises(ValveError, match=f"socketcand:127.0.0.1:{port}:can0.*refused"):
            open_bus("socketcand", f"127.0.0.1:{port}:can0", None)
        assert time.monotonic() - t0 < 1.0  # not python-can's 10 s retry loop
    with pytest.raises(ValueError, match="bitrate"):
        open_bus("virtual", "x", -5)


def test_dbc_path_is_the_asset() -> None:
    assert DBC_PATH.name == "valve.dbc" and DBC_PATH.parent.name == "fetch"
    with pytest.raises(ValveError, match="cannot load the valve's DBC"):
        load_dbc(DBC_PATH.with_name("missing.dbc"))


# -- the socketcand server's protocol -------------------------------------------------------------

def _read_element(sock: socket.socket, timeout: float = 1.0) -> str:
    text = ""
    end = time.monotonic() + timeout
    while ">" not in text and time.monotonic() < end:
        if select.select([sock], [], [], 0.05)[0]:
            text += sock.recv(1).decode("ascii")
    return text


def test_socketcand_server_handshake_and_frames() -> None:
    channel = _channel()
    server = SocketcandServer(channel)
    port = server.start()
    node_side = can.Bus(interface="virtual", channel=channel)
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1.0) as sock:
            assert _read_element(sock) == "< hi >"
            sock.sendall(b"< open can9 >")
            assert _read_element(sock).startswith("< error unknown bus can9")
            sock.sendall(f"< open {channel} >".encode())
            assert _read_element(sock) == "< ok >"
            sock.sendall(b"< rawmode >")
            assert _read_element(sock) == "< ok >"
            sock.sendall(b"< send 220 2 1 a >< send 1FFFFFFF 0 >< send 220 3 1 >")
            got = [node_side.recv(1.0), node_side.recv(1.0)]
            assert node_side.recv(0.1) is None  # the malformed third is dropped
            assert (got[0].arbitration_id, bytes(got[0].data), got[0].is_extended_id) == \
                (0x220, b"\x01\x0a", False)
            assert (got[1].arbitration_id, len(got[1].data), got[1].is_extended_id) == \
                (0x1FFFFFFF, 0, True)
            node_side.send(can.Message(arbitration_id=0x1A0, data=b"\x17\x0b", timestamp=0,
                                       is_extended_id=False))
            words = _read_element(sock).split(" ")
            assert words[:3] == ["<", "frame", "1A0"] and words[4:] == ["170B", ">"]
            assert abs(float(words[3]) - time.time()) < 5  # SECS.USECS, the bus's time
            assert server.clients == 1
        assert _until(lambda: server.clients == 0, 1.0)
    finally:
        node_side.shutdown()
        server.stop()
        server.stop()


# -- across processes, over python-can's socketcand client --------------------------------------

def test_valve_in_this_process_drives_a_valve_in_another_over_socketcand() -> None:
    proc = subprocess.Popen([sys.executable, "-m", "staxbt.robots.fetch.peer.valve_node",
                             "--port", "0", "--evacuation-s", "1.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert select.select([proc.stdout], [], [], 10.0)[0], "the valve peer did not start"
        spec = proc.stdout.readline().strip()
        assert spec.startswith("socketcand:127.0.0.1:") and spec.endswith(":valve")
        with Valve(open_bus(*parse_can(spec), None), hold_kpa=HOLD, part_kpa=PART,
                   evacuation_s=1.0, heartbeat_timeout_s=0.5) as valve:
            assert _until(lambda: valve.status is not None, 1.0)
            result = valve.vacuum_on()
            assert result.ok, result.reason
            assert 0.07 <= result.waited_s <= 0.3
            assert _until(lambda: valve.holding, 0.5)
            valve.vacuum_off()
            assert _until(lambda: valve.pressure_kpa < 1.0, 0.5)
            assert valve.silent() is None and valve.status.sequence == 2
            proc.kill()  # the peer dies: the Valve says so, and does not spin on the dead socket
            assert _until(lambda: valve.silent() is not None, 1.0)
            time.sleep(0.2)
            cpu = time.process_time()
            time.sleep(0.3)
            assert time.process_time() - cpu < 0.1
            with pytest.raises(ValveError, match="cannot send VALVE_COMMAND"):
                valve.vacuum_on()
    finally:
        proc.kill()
        proc.wait(timeout=5)


def test_serve_valve_in_process_two_clients_see_the_same_valve() -> None:
    channel = _channel()
    node, server = serve_valve(0, frozenset(), True, channel=channel)
    spec = f"socketcand:127.0.0.1:{server.port}:{channel}"
    try:
        with Valve(open_bus(*parse_can(spec)), hold_kpa=HOLD, part_kpa=PART, evacuation_s=1.0,
                   heartbeat_timeout_s=0.5) as a, \
                Valve(open_bus(*parse_can(spec)), hold_kpa=HOLD, part_kpa=PART,
                      evacuation_s=1.0, heartbeat_timeout_s=0.5) as b:
            assert a.vacuum_on().ok
            assert _until(lambda: b.holding, 0.5)  # b hears the statuses a caused
            assert node.held and server.clients == 2
        assert [on for _, on in node.command_log] == [True]
    finally:
        server.stop()
        node.stop()


def test_socketcand_threads_end_on_stop() -> None:
    before = threading.active_count()
    node, server = serve_valve(0, channel=_channel())
    valve = Valve(open_bus("socketcand", f"127.0.0.1:{server.port}:{server.channel}"),
                  hold_kpa=HOLD, part_kpa=PART, evacuation_s=1.0, heartbeat_timeout_s=0.5)
    assert _until(lambda: valve.status is not None, 1.0)
    valve.close()
    server.stop()
    node.stop()
    assert _until(lambda: threading.active_count() <= before, 2.0)
