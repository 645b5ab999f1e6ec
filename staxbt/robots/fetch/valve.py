"""The Fetch's suction valve over CAN: the host side.

The valve is a vacuum generator with a pressure switch on its own CAN bus. Its frames are
described once, in ``assets/fetch/valve.dbc`` (standard ids, little endian):

- ``VALVE_COMMAND`` 0x220, host → valve: ``vacuum`` 0 off / 1 on and a rolling ``sequence``;
- ``VALVE_STATUS`` 0x1A0, valve → host every 20 ms and right after each command: the vacuum
  echoed, ``pressure`` (kPa below ambient: 0 is ambient, higher is more vacuum), the flags
  ``hold_reached`` (past H1), ``part_present`` (past H2), ``evacuation_timeout`` (H1 not reached
  within the evacuation time), ``host_lost``, and the last command's sequence;
- ``HOST_HEARTBEAT`` 0x701 and ``VALVE_HEARTBEAT`` 0x720, every 100 ms each.

:class:`Valve` switches the vacuum and watches the pressure. A reader thread (a
:class:`can.Notifier`) decodes every status; a heartbeat thread proves the host alive. The
valve keeps its state when the host heartbeat stops, so closing a :class:`Valve` (or the host
process dying) never drops a held object: only an explicit :meth:`Valve.vacuum_off` releases.

Bus specs, as :func:`parse_can` reads them (``INTERFACE:CHANNEL``):

- ``socketcan:can0``, ``virtual:valve``, ``pcan:PCAN_USBBUS1`` … any python-can interface;
  everything after the first colon is the channel;
- ``socketcand:HOST:PORT:CHANNEL`` for a socketcand server (``HOST`` an IPv4 address or a host
  name, ``PORT`` 1–65535, ``CHANNEL`` the bus the server serves), e.g.
  ``socketcand:127.0.0.1:29536:can0``.

Units: kPa (vacuum below ambient) and seconds; times are ``time.monotonic()``.
"""

from __future__ import annotations

import functools
import logging
import math
import re
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import can
import cantools
from can.interfaces import VALID_INTERFACES
from cantools.database.can import Database

log = logging.getLogger(__name__)

DBC_PATH = Path(__file__).resolve().parents[3] / "assets" / "fetch" / "valve.dbc"
MAX_KPA = 100.0  # the DBC's pressure range

_CHANNEL = re.compile(r"[^\s<>]+")  # no spaces or '<' '>': they delimit socketcand's protocol
_HOST = re.compile(r"[A-Za-z0-9.-]+")  # python-can's socketcand client speaks IPv4 only


class ValveError(RuntimeError):
    """The valve cannot be reached or did not answer; the message says which bus and why."""


@functools.cache
def load_dbc(path: Path = DBC_PATH) -> Database:
    """The valve's CAN database, loaded once per path."""
    try:
        db = cantools.database.load_file(str(path))
    except (OSError, cantools.database.UnsupportedDatabaseFormatError) as exc:
        raise ValveError(f"cannot load the valve's DBC {path}: {exc}") from None
    assert isinstance(db, Database)
    names = {m.name for m in db.messages}
    missing = {"VALVE_COMMAND", "VALVE_STATUS", "HOST_HEARTBEAT", "VALVE_HEARTBEAT"} - names
    if missing:
        raise ValveError(f"the valve's DBC {path} lacks {', '.join(sorted(missing))}")
    return db


def parse_can(spec: str) -> tuple[str, str]:
    """``(interface, channel)`` from ``INTERFACE:CHANNEL`` (see the module docstring); for
    socketcand the channel is ``HOST:PORT:CHANNEL``. Raises ValueError naming what is wrong."""
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"CAN bus {spec!r}: expected INTERFACE:CHANNEL, e.g. socketcan:can0, "
                         "virtual:valve or socketcand:127.0.0.1:29536:can0")
    interface, channel = spec.split(":", 1)
    if interface not in VALID_INTERFACES:
        raise ValueError(f"CAN bus {spec!r}: unknown interface {interface!r}; python-can knows "
                         f"{', '.join(sorted(VALID_INTERFACES))}")
    if not channel:
        raise ValueError(f"CAN bus {spec!r}: the channel after {interface}: is empty")
    if interface == "socketcand":
        _socketcand_address(channel, spec)
    return interface, channel


def _socketcand_address(channel: str, spec: str) -> tuple[str, int, str]:
    """``(host, port, channel)`` from socketcand's ``HOST:PORT:CHANNEL``."""
    parts = channel.split(":")
    if len(parts) != 3:
        raise ValueError(f"CAN bus {spec!r}: socketcand needs socketcand:HOST:PORT:CHANNEL, "
                         f"e.g. socketcand:127.0.0.1:29536:can0 (got {len(parts)} fields after "
                         "socketcand:)")
    host, port_text, bus = parts
    if not _HOST.fullmatch(host):
        raise ValueError(f"CAN bus {spec!r}: socketcand host {host!r} is not an IPv4 address "
                         "or host name")
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(f"CAN bus {spec!r}: socketcand port {port_text!r} is not 1-65535")
    if not _CHANNEL.fullmatch(bus):
        raise ValueError(f"CAN bus {spec!r}: socketcand channel {bus!r} is empty or holds "
                         "spaces or '<' '>'")
    return host, int(port_text), bus


def open_bus(interface: str, channel: str, bitrate: int | None = None) -> can.BusABC:
    """A python-can bus. ``bitrate`` (bit/s) goes to interfaces that set it themselves; it is
    ignored for ``virtual``, ``socketcan`` (set with ``ip link``) and ``socketcand`` (set on the
    server). Raises ValveError naming the interface, channel and the OS error."""
    spec = f"{interface}:{channel}"
    parse_can(spec)
    if bitrate is not None and (not isinstance(bitrate, int) or bitrate <= 0):
        raise ValueError(f"CAN bus {spec!r}: bitrate {bitrate!r} is not a positive int (bit/s)")
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if interface == "socketcand":
        host, port, bus = _socketcand_address(channel, spec)
        _probe_tcp(host, port, spec)
        # tcp_tune sets TCP_NODELAY: without it Nagle holds a command sent right after a
        # heartbeat until that one is acknowledged (measured on loopback: echo 6.8 ms, not 0.4).
        kwargs.update(channel=bus, host=host, port=port, tcp_tune=True)
    elif bitrate is not None and interface not in ("virtual", "socketcan"):
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError) as exc:
        raise ValveError(f"cannot open CAN bus {spec!r} (interface {interface!r}, channel "
                         f"{channel!r}): {exc}") from None


def _probe_tcp(host: str, port: int, spec: str) -> None:
    """Fail fast when nothing listens: python-can's socketcand client retries ``connect`` in a
    tight loop for 10 s before it gives up."""
    try:
        with socket.create_connection((host, port), timeout=2.0):
            pass
    except OSError as exc:
        raise ValveError(f"cannot open CAN bus {spec!r}: no socketcand server at "
                         f"{host}:{port}: {exc}") from None


@dataclass(frozen=True)
class SealResult:
    """What :meth:`Valve.vacuum_on` found: whether the cup sealed (pressure reached the hold
    threshold), the last pressure (kPa), the seconds waited and a sentence saying why."""

    ok: bool
    pressure_kpa: float
    waited_s: float
    reason: str


@dataclass(frozen=True)
class ValveStatus:
    """One decoded VALVE_STATUS. ``pressure_kpa`` is kPa below ambient; ``received_s`` the host's
    ``time.monotonic()`` when it arrived."""

    vacuum: bool
    pressure_kpa: float
    hold_reached: bool
    part_present: bool
    evacuation_timeout: bool
    host_lost: bool
    sequence: int
    received_s: float


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def check_thresholds(hold_kpa: float, part_kpa: float, top_kpa: float = MAX_KPA) -> None:
    """Raise ValueError unless 0 < part_kpa <= hold_kpa < top_kpa (H2 at or below H1)."""
    _positive("hold_kpa", hold_kpa)
    _positive("part_kpa", part_kpa)
    if hold_kpa >= top_kpa:
        raise ValueError(f"hold_kpa {hold_kpa:g} must be below {top_kpa:g} kPa")
    if part_kpa > hold_kpa:
        raise ValueError(f"part_kpa {part_kpa:g} must not exceed hold_kpa {hold_kpa:g}: the "
                         "part-present point H2 lies at or below the hold point H1")


class Valve:
    """The suction valve on ``bus`` (which it owns and shuts down at :meth:`close`).

    ``hold_kpa``: the cup has sealed at this vacuum (H1); ``part_kpa``: an object is on the cup
    at this vacuum (H2, at most H1); ``evacuation_s``: how long :meth:`vacuum_on` waits for H1;
    ``heartbeat_timeout_s``: the valve counts as silent after this long without a frame.
    The host judges with these thresholds on the reported pressure; the valve's own flags (from
    its own settings) are in :attr:`status` for the record.
    """

    def __init__(self, bus: can.BusABC, *, hold_kpa: float, part_kpa: float, evacuation_s: float,
                 heartbeat_timeout_s: float, dbc_path: Path = DBC_PATH) -> None:
        check_thresholds(hold_kpa, part_kpa)
        self.hold_kpa = float(hold_kpa)
        self.part_kpa = float(part_kpa)
        self.evacuation_s = _positive("evacuation_s", evacuation_s)
        self.heartbeat_timeout_s = _positive("heartbeat_timeout_s", heartbeat_timeout_s)
        db = load_dbc(Path(dbc_path))
        self._command_msg = db.get_message_by_name("VALVE_COMMAND")
        self._status_msg = db.get_message_by_name("VALVE_STATUS")
        self._host_hb_msg = db.get_message_by_name("HOST_HEARTBEAT")
        self._valve_hb_msg = db.get_message_by_name("VALVE_HEARTBEAT")
        self._bus = bus
        self._name = str(getattr(bus, "channel_info", bus))
        self._cond = threading.Condition()
        self._send_lock = threading.Lock()  # the heartbeat and the commands share one socket
        self._status: ValveStatus | None = None
        self._heard_s = time.monotonic()  # the silence clock starts when the Valve does
        self._valve_state: int | None = None
        self._sequence = 0
        self._commanded = False
        self._on_loss: Callable[[float], None] | None = None
        self._armed = False
        self._reader_ident: int | None = None
        self._closed = False
        self._stop = threading.Event()
        # A short receive timeout so that close() does not wait a second for the reader.
        self._notifier = can.Notifier(bus, [self._on_frame], timeout=0.05)
        period = (self._host_hb_msg.cycle_time or 100) / 1000.0
        # Our own thread, not bus.send_periodic: socketcan would hand that to the kernel's
        # broadcast manager, which goes on beating after the host process hangs or dies, and the
        # heartbeat exists to prove that this process is alive.
        self._heartbeat = threading.Thread(target=self._beat, args=(period,), daemon=True,
                                           name=f"valve heartbeat {self._name}")
        self._heartbeat.start()

    # -- commands ---------------------------------------------------------------------------

    def vacuum_on(self) -> SealResult:
        """Switch the vacuum on and wait up to ``evacuation_s`` for the pressure to reach
        ``hold_kpa``. On no seal the vacuum stays ON: the caller decides what to do."""
        seq, t0 = self._command(True)
        deadline = t0 + self.evacuation_s
        with self._cond:
            while True:
                now = time.monotonic()
                st = self._status
                acked = st is not None and st.sequence == seq and st.vacuum
                if acked and st.pressure_kpa >= self.hold_kpa:
                    waited = st.received_s - t0
                    return SealResult(True, st.pressure_kpa, waited,
                                      f"sealed: {st.pressure_kpa:.1f} kPa reached the hold "
                                      f"threshold {self.hold_kpa:g} kPa in {waited:.2f} s")
                silence = self._silence(now)
                if silence is not None or now >= deadline:
                    pressure = st.pressure_kpa if st is not None else math.nan
                    return SealResult(False, pressure, now - t0,
                                      self._no_seal_reason(seq, acked, st, silence))
                self._cond.wait(min(deadline - now, 0.05))

    def vacuum_off(self) -> None:
        """Switch the vacuum off (release) and forget the loss watch. Raises ValveError when
        the valve does not acknowledge within ``heartbeat_timeout_s``."""
        with self._cond:
            self._on_loss = None
            self._armed = False
        seq, t0 = self._command(False)
        deadline = t0 + self.heartbeat_timeout_s
        with self._cond:
            while True:
                st = self._status
                if st is not None and st.sequence == seq and not st.vacuum:
                    return
                now = time.monotonic()
                if now >= deadline:
                    raise ValveError(f"valve on {self._name} did not acknowledge vacuum off "
                                     f"(sequence {seq}) within {self.heartbeat_timeout_s:g} s")
                self._cond.wait(deadline - now)

    def watch(self, on_loss: Callable[[float], None]) -> None:
        """While an object is held, call ``on_loss(pressure_kpa)`` once when the pressure falls
        below ``part_kpa`` (it is slipping). It runs on the reader thread: it must not block or
        call :meth:`vacuum_on` / :meth:`vacuum_off`."""
        if not callable(on_loss):
            raise ValueError(f"on_loss must be callable, got {on_loss!r}")
        with self._cond:
            self._on_loss = on_loss
            st = self._status
            self._armed = st is not None and st.vacuum and st.pressure_kpa >= self.part_kpa

    def unwatch(self) -> None:
        """Stop watching for a loss."""
        with self._cond:
            self._on_loss = None
            self._armed = False

    # -- state ------------------------------------------------------------------------------

    @property
    def status(self) -> ValveStatus | None:
        """The last VALVE_STATUS, or None before the first."""
        return self._status

    @property
    def pressure_kpa(self) -> float:
        """The last reported vacuum, kPa below ambient (NaN before the first status)."""
        st = self._status
        return st.pressure_kpa if st is not None else math.nan

    @property
    def holding(self) -> bool:
        """Whether the last status shows an object on the cup (pressure at or past
        ``part_kpa``). Check :meth:`silent` for whether that status is fresh."""
        st = self._status
        return st is not None and st.pressure_kpa >= self.part_kpa

    @property
    def commanded(self) -> bool:
        """What this Valve last commanded (False before its first command; the valve's own
        state is ``status.vacuum``)."""
        return self._commanded

    @property
    def valve_state(self) -> int | None:
        """The last VALVE_HEARTBEAT state (0 off, 1 evacuating, 2 hold, 3 no_hold), or None."""
        return self._valve_state

    def status_age_s(self) -> float:
        """Seconds since the last status or heartbeat (since construction before the first)."""
        return time.monotonic() - self._heard_s

    def silent(self) -> str | None:
        """Why the valve counts as silent (nothing heard for ``heartbeat_timeout_s``), or None."""
        return self._silence(time.monotonic())

    # -- lifecycle --------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the heartbeat and the reader and shut the bus down. Never switches the vacuum
        off: the valve keeps holding what it holds. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._heartbeat.join(timeout=1.0)
        self._notifier.stop(timeout=1.0)
        try:
            self._bus.shutdown()
        except (can.CanError, OSError) as exc:
            log.warning("shutting down CAN bus %s: %s", self._name, exc)

    def __enter__(self) -> Valve:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------

    def _command(self, vacuum: bool) -> tuple[int, float]:
        if self._closed:
            raise ValveError(f"valve on {self._name} is closed")
        if threading.get_ident() == self._reader_ident:
            # The answer would have to come through this very thread: it would wait forever.
            raise ValveError("vacuum_on/vacuum_off cannot be called from an on_loss callback")
        with self._cond:
            self._sequence = (self._sequence + 1) % 256
            seq = self._sequence
            self._commanded = vacuum
        data = self._command_msg.encode({"vacuum": int(vacuum), "sequence": seq})
        t0 = time.monotonic()
        self._send(can.Message(arbitration_id=self._command_msg.frame_id, data=data,
                               is_extended_id=False), "VALVE_COMMAND")
        return seq, t0

    def _send(self, msg: can.Message, what: str) -> None:
        try:
            with self._send_lock:
                self._bus.send(msg, timeout=0.1)
        except (can.CanError, OSError) as exc:
            raise ValveError(f"cannot send {what} on {self._name}: {exc}") from exc

    def _beat(self, period: float) -> None:
        counter = 0
        next_s = time.monotonic()
        warned = False
        while not self._stop.is_set():
            data = self._host_hb_msg.encode({"counter": counter})
            try:
                self._send(can.Message(arbitration_id=self._host_hb_msg.frame_id, data=data,
                                       is_extended_id=False), "HOST_HEARTBEAT")
                warned = False
            except ValveError as exc:
                if not warned:  # once per outage, not ten times a second
                    log.warning("%s", exc)
                    warned = True
                if isinstance(exc.__cause__, ConnectionError):
                    # The TCP peer (socketcand) is gone for good: python-can's client does not
                    # reconnect, and its reader sees end-of-file as "ready" forever and would
                    # spin a core. Stop reading; the Valve now reports silent().
                    self._notifier.stop(timeout=1.0)
                    return
            counter = (counter + 1) % 256
            next_s += period
            now = time.monotonic()
            if next_s < now:  # fell behind (a stall): beat now, do not burst to catch up
                next_s = now
            self._stop.wait(next_s - now)

    def _on_frame(self, msg: can.Message) -> None:
        """The reader thread's callback. Never raises: an exception would stop the Notifier."""
        try:
            self._reader_ident = threading.get_ident()
            if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
                return
            if msg.arbitration_id == self._status_msg.frame_id:
                self._on_status(self._status_msg.decode(bytes(msg.data), decode_choices=False))
            elif msg.arbitration_id == self._valve_hb_msg.frame_id:
                values = self._valve_hb_msg.decode(bytes(msg.data), decode_choices=False)
                with self._cond:
                    self._heard_s = time.monotonic()
                    self._valve_state = int(values["state"])
        except Exception:
            log.exception("valve frame %r on %s not understood", msg, self._name)

    def _on_status(self, values: dict[str, Any]) -> None:
        now = time.monotonic()
        st = ValveStatus(vacuum=bool(values["vacuum"]),
                         pressure_kpa=round(float(values["pressure"]), 1),
                         hold_reached=bool(values["hold_reached"]),
                         part_present=bool(values["part_present"]),
                         evacuation_timeout=bool(values["evacuation_timeout"]),
                         host_lost=bool(values["host_lost"]),
                         sequence=int(values["sequence"]), received_s=now)
        fire: Callable[[float], None] | None = None
        with self._cond:
            self._status = st
            self._heard_s = now
            if self._on_loss is not None and st.vacuum:
                if st.pressure_kpa >= self.part_kpa:
                    self._armed = True
                elif self._armed:
                    fire, self._on_loss, self._armed = self._on_loss, None, False
            self._cond.notify_all()
        if fire is not None:
            try:
                fire(st.pressure_kpa)
            except Exception:  # the caller's bug must not kill the reader
                log.exception("valve on_loss callback failed")

    def _silence(self, now: float) -> str | None:
        age = now - self._heard_s
        if age <= self.heartbeat_timeout_s:
            return None
        return (f"valve silent: no status or heartbeat on {self._name} for {age:.2f} s "
                f"(timeout {self.heartbeat_timeout_s:g} s)")

    def _no_seal_reason(self, seq: int, acked: bool, st: ValveStatus | None,
                        silence: str | None) -> str:
        if silence is not None:
            return f"no seal: {silence}"
        if not acked:
            return (f"no seal: the valve did not acknowledge vacuum on (sequence {seq}) within "
                    f"{self.evacuation_s:g} s")
        assert st is not None
        flag = "; the valve reports H1 not reached" if st.evacuation_timeout else ""
        return (f"no seal: {st.pressure_kpa:.1f} kPa did not reach the hold threshold "
                f"{self.hold_kpa:g} kPa within {self.evacuation_s:g} s{flag}")
