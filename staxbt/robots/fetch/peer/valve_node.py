"""A simulated suction valve ECU on CAN, for tests and for the Fetch peer.

:class:`ValveNode` speaks the frames of ``assets/fetch/valve.dbc`` on a python-can bus. A thread
at 100 Hz integrates a first-order model of the vacuum (kPa below ambient):

- on and sealed (``sealed()`` True): rises toward 80 kPa, time constant 0.15 s;
- on, not sealed: settles at a leak level well below the part-present threshold (8 kPa, or
  half of ``part_kpa`` if that is lower), same time constant;
- off: decays to ambient with time constant 0.03 s (about 0.1 s to nothing).

It sends VALVE_STATUS every 20 ms and right after each command, VALVE_HEARTBEAT every 100 ms,
and raises ``evacuation_timeout`` when the vacuum is on and the hold threshold was not reached
within ``evacuation_s``.

When the host heartbeat stops (nothing for ``host_timeout_s``, counted from the first one, as a
CANopen heartbeat consumer does) the node KEEPS its vacuum state and sets ``host_lost``. A
suction tool that drops its object on comm loss may drop it off the shelf or onto another
object; holding (the normally-closed valve's behaviour) is the safer failure, and the CANopen
error behaviour (0x1029) lets an integrator choose it.

Faults, by name:

- ``no-seal``: with the vacuum on the pressure never reaches the hold threshold, sealed or not
  (it settles at 60 % of ``part_kpa``: a torn cup);
- ``vacuum-lost``: the first time an object has been held for 0.5 s, the vacuum leaks away
  below the part-present threshold and stays low until the vacuum is switched off;
- ``can-silent``: from the first vacuum-on command on, the node sends nothing at all (it
  still receives and still runs the valve).

:func:`serve_valve` puts a node behind a socketcand server so that another process can reach
it; ``python -m staxbt.robots.fetch.peer.valve_node`` runs that and prints the bus spec.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import can

from staxbt.robots.fetch.peer.socketcand import SocketcandServer
from staxbt.robots.fetch.valve import DBC_PATH, check_thresholds, load_dbc

log = logging.getLogger(__name__)

FAULTS = frozenset({"no-seal", "vacuum-lost", "can-silent"})
TICK_S = 0.01  # 100 Hz
MAX_KPA = 80.0  # what the generator reaches on a sealed cup
LEAK_KPA = 8.0  # on, nothing on the cup
TAU_ON_S = 0.15
TAU_OFF_S = 0.03
TAU_LEAK_S = 0.1  # vacuum-lost: how fast the held vacuum leaks away
NO_SEAL_FRACTION = 0.6  # no-seal: the level, as a fraction of part_kpa
LOST_AFTER_S = 0.5  # vacuum-lost: held this long before the leak starts

STATE_OFF, STATE_EVACUATING, STATE_HOLD, STATE_NO_HOLD = 0, 1, 2, 3


class ValveNode:
    """The simulated valve on ``bus`` (which it owns: :meth:`stop` shuts it down).

    ``sealed()`` says whether the cup is on an object (called every tick, from the node's
    thread); ``hold_kpa`` (H1) and ``part_kpa`` (H2) are the valve's switch points, kPa;
    ``evacuation_s`` its evacuation limit t1; ``clock`` the time base of the model, seconds.
    """

    def __init__(self, bus: can.BusABC, *, sealed: Callable[[], bool], hold_kpa: float,
                 part_kpa: float, evacuation_s: float, host_timeout_s: float = 0.5,
                 faults: frozenset[str] = frozenset(),
                 clock: Callable[[], float] = time.monotonic,
                 dbc_path: Path = DBC_PATH) -> None:
        check_thresholds(hold_kpa, part_kpa, MAX_KPA)
        for name, value in (("evacuation_s", evacuation_s), ("host_timeout_s", host_timeout_s)):
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not callable(sealed):
            raise ValueError(f"sealed must be a callable returning bool, got {sealed!r}")
        unknown = set(faults) - FAULTS
        if unknown:
            raise ValueError(f"faults: unknown {', '.join(sorted(unknown))}; known: "
                             f"{', '.join(sorted(FAULTS))}")
        self.hold_kpa, self.part_kpa = float(hold_kpa), float(part_kpa)
        self.evacuation_s, self.host_timeout_s = float(evacuation_s), float(host_timeout_s)
        self.faults = frozenset(faults)
        self._leak_kpa = min(LEAK_KPA, self.part_kpa / 2)
        self._bus, self._sealed, self._clock = bus, sealed, clock
        db = load_dbc(Path(dbc_path))
        self._command_msg = db.get_message_by_name("VALVE_COMMAND")
        self._status_msg = db.get_message_by_name("VALVE_STATUS")
        self._host_hb_msg = db.get_message_by_name("HOST_HEARTBEAT")
        self._valve_hb_msg = db.get_message_by_name("VALVE_HEARTBEAT")
        self._status_period = (self._status_msg.cycle_time or 20) / 1000.0
        self._hb_period = (self._valve_hb_msg.cycle_time or 100) / 1000.0
        self._lock = threading.Lock()
        now = clock()
        self._t = now
        self._vacuum = False
        self._sequence = 0
        self._pressure = 0.0
        self._on_since = now
        self._reached = False  # H1 reached in this suction cycle
        self._evac_timeout = False
        self._is_sealed = False
        self._held_since: float | None = None
        self._leaking = False  # vacuum-lost, active
        self._lost_done = False  # vacuum-lost fires once
        self._mute = False  # can-silent, active
        self._host_heard: float | None = None
        self._host_lost = False
        self._next_status = now
        self._next_hb = now
        self._hb_counter = 0
        self._log: list[tuple[float, bool]] = []
        self._sealed_failed = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- the peer's and tests' view ---------------------------------------------------------

    @property
    def vacuum(self) -> bool:
        """The commanded vacuum."""
        return self._vacuum

    @property
    def pressure_kpa(self) -> float:
        """The modelled vacuum, kPa below ambient."""
        return self._pressure

    @property
    def held(self) -> bool:
        """Whether an object is on the cup: sealed and the pressure past ``part_kpa``."""
        return self._is_sealed and self._pressure >= self.part_kpa

    @property
    def host_lost(self) -> bool:
        """Whether the host heartbeat is missing (after having been heard)."""
        return self._host_lost

    @property
    def command_log(self) -> list[tuple[float, bool]]:
        """Every VALVE_COMMAND received: ``(clock time, vacuum)``, oldest first (a copy)."""
        with self._lock:
            return list(self._log)

    # -- lifecycle --------------------------------------------------------------------------

    def start(self) -> None:
        """Start the 100 Hz thread."""
        if self._thread is not None:
            raise RuntimeError("ValveNode already started")
        self._thread = threading.Thread(target=self._run, daemon=True, name="valve node")
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and shut the bus down. Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        self._bus.shutdown()

    def step(self) -> None:
        """Handle the frames waiting, advance the model to ``clock()`` and send what is due.
        The thread calls it every 10 ms; a test with its own clock may call it instead."""
        while (msg := self._bus.recv(timeout=0)) is not None:
            self._handle(msg)
        self._advance(self._clock())

    # -- internals --------------------------------------------------------------------------

    def _run(self) -> None:
        next_tick = time.monotonic()
        while not self._stop.is_set():
            try:
                self.step()
                next_tick += TICK_S
                # Wait for the next tick on the bus, not in a sleep: a command is answered as
                # soon as it arrives, not up to a tick later.
                while (remaining := next_tick - time.monotonic()) > 0:
                    msg = self._bus.recv(timeout=remaining)
                    if msg is not None:
                        self._handle(msg)
                next_tick = max(next_tick, time.monotonic() - TICK_S)
            except can.CanError as exc:
                if self._stop.is_set():
                    return
                log.warning("valve node: %s", exc)
                self._stop.wait(TICK_S)

    def _handle(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        now = self._clock()
        try:
            if msg.arbitration_id == self._command_msg.frame_id:
                values = self._command_msg.decode(bytes(msg.data), decode_choices=False)
                self._command(now, bool(values["vacuum"]), int(values["sequence"]))
            elif msg.arbitration_id == self._host_hb_msg.frame_id:
                self._host_heard = now
                self._host_lost = False
        except (ValueError, KeyError, IndexError) as exc:  # a frame of the wrong length
            log.warning("valve node: frame %r not understood: %s", msg, exc)

    def _command(self, now: float, vacuum: bool, sequence: int) -> None:
        # Bring the model up to the command's arrival first, so that the switch happens then
        # and not at the last tick.
        self._integrate(now)
        with self._lock:
            self._log.append((now, vacuum))
        self._sequence = sequence
        if vacuum and not self._vacuum:  # a new suction cycle
            self._on_since = now
            self._reached = False
            self._evac_timeout = False
        if not vacuum:
            self._leaking = False
            self._evac_timeout = False
            self._held_since = None
        self._vacuum = vacuum
        if vacuum and "can-silent" in self.faults:
            self._mute = True
        self._send_status()

    def _is_sealed_now(self) -> bool:
        try:
            return bool(self._sealed())
        except Exception:
            # A broken sealed() must not stop the valve; count it as no object, say so once.
            if not self._sealed_failed:
                log.exception("valve node: sealed() failed; treating the cup as not sealed")
                self._sealed_failed = True
            return False

    def _target(self, sealed: bool) -> tuple[float, float]:
        """The level the pressure heads for and the time constant, both now."""
        if not self._vacuum:
            return 0.0, TAU_OFF_S
        if self._leaking:
            return self._leak_kpa, TAU_LEAK_S
        if "no-seal" in self.faults:
            return NO_SEAL_FRACTION * self.part_kpa, TAU_ON_S
        return (MAX_KPA if sealed else self._leak_kpa), TAU_ON_S

    def _advance(self, now: float) -> None:
        self._integrate(now)
        if self._host_heard is not None and now - self._host_heard > self.host_timeout_s:
            self._host_lost = True
        # The epsilon keeps a fake clock's exact tick times from landing a float ulp early.
        if now >= self._next_status - 1e-9:
            self._send_status()
            self._next_status = _next(self._next_status, self._status_period, now)
        if now >= self._next_hb - 1e-9:
            self._send_heartbeat()
            self._next_hb = _next(self._next_hb, self._hb_period, now)

    def _integrate(self, now: float) -> None:
        """The pressure and the flags at ``now``."""
        dt = max(0.0, now - self._t)
        self._t = now
        sealed = self._is_sealed_now()
        target, tau = self._target(sealed)
        # The exact solution over dt, so the model does not depend on the tick length.
        self._pressure = target + (self._pressure - target) * math.exp(-dt / tau)
        self._is_sealed = sealed
        if self._vacuum:
            if self._pressure >= self.hold_kpa:
                self._reached = True
            self._evac_timeout = (not self._reached
                                  and now - self._on_since >= self.evacuation_s)
            self._check_vacuum_lost(now)

    def _check_vacuum_lost(self, now: float) -> None:
        if "vacuum-lost" not in self.faults or self._lost_done:
            return
        if not self.held:
            self._held_since = None
        elif self._held_since is None:
            self._held_since = now
        elif now - self._held_since >= LOST_AFTER_S:
            self._leaking = True
            self._lost_done = True

    def _state(self) -> int:
        if not self._vacuum:
            return STATE_OFF
        if self._pressure >= self.hold_kpa:
            return STATE_HOLD
        return STATE_NO_HOLD if self._evac_timeout else STATE_EVACUATING

    def _send_status(self) -> None:
        p = min(max(self._pressure, 0.0), 100.0)
        self._send(self._status_msg, {
            "vacuum": int(self._vacuum),
            "hold_reached": int(self._pressure >= self.hold_kpa),
            "part_present": int(self._pressure >= self.part_kpa),
            "evacuation_timeout": int(self._evac_timeout),
            "host_lost": int(self._host_lost),
            "pressure": round(p, 1),
            "sequence": self._sequence,
        })

    def _send_heartbeat(self) -> None:
        self._send(self._valve_hb_msg, {"counter": self._hb_counter, "state": self._state()})
        self._hb_counter = (self._hb_counter + 1) % 256

    def _send(self, message: Any, values: dict[str, int | float]) -> None:
        if self._mute:
            return
        msg = can.Message(arbitration_id=message.frame_id, data=message.encode(values),
                          is_extended_id=False)
        try:
            self._bus.send(msg, timeout=0.05)
        except can.CanError as exc:  # nobody listening, a full queue: the valve goes on
            log.debug("valve node: send %s: %s", message.name, exc)


def _next(due: float, period: float, now: float) -> float:
    """The next due time after ``due``; after a stall, one period from now (no burst)."""
    due += period
    return due if due > now - 1e-9 else now + period


def serve_valve(port: int = 0, faults: frozenset[str] = frozenset(),
                sealed: bool | Callable[[], bool] = True, *, host: str = "127.0.0.1",
                channel: str = "valve", hold_kpa: float = 40.0, part_kpa: float = 25.0,
                evacuation_s: float = 2.0,
                host_timeout_s: float = 0.5) -> tuple[ValveNode, SocketcandServer]:
    """A started :class:`ValveNode` on the virtual bus ``channel`` and a started socketcand
    server on ``host:port`` (0: any free port, see ``server.port``) serving that channel
    under the same name. Stop both: ``server.stop(); node.stop()``."""
    seal = sealed if callable(sealed) else (lambda: bool(sealed))
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        node = ValveNode(bus, sealed=seal, hold_kpa=hold_kpa, part_kpa=part_kpa,
                         evacuation_s=evacuation_s, host_timeout_s=host_timeout_s,
                         faults=frozenset(faults))
    except ValueError:
        bus.shutdown()
        raise
    try:
        server = SocketcandServer(channel, host=host, port=port)
        server.start()
    except (OSError, ValueError):
        node.stop()
        raise
    node.start()
    return node, server


def main(argv: Sequence[str] | None = None) -> int:
    """Serve a simulated valve over socketcand until SIGTERM or Ctrl-C; prints the bus spec
    (``socketcand:HOST:PORT:CHANNEL``) on the first line of stdout."""
    parser = argparse.ArgumentParser(prog="python -m staxbt.robots.fetch.peer.valve_node",
                                     description="A simulated suction valve over socketcand.")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=29536, help="0: any free port")
    parser.add_argument("--channel", default="valve")
    parser.add_argument("--faults", default="", help=f"comma list of {', '.join(sorted(FAULTS))}")
    parser.add_argument("--unsealed", action="store_true", help="the cup is on nothing")
    parser.add_argument("--hold-kpa", type=float, default=40.0)
    parser.add_argument("--part-kpa", type=float, default=25.0)
    parser.add_argument("--evacuation-s", type=float, default=2.0)
    args = parser.parse_args(argv)
    faults = frozenset(f for f in args.faults.split(",") if f)
    try:
        node, server = serve_valve(args.port, faults, not args.unsealed, host=args.host,
                                   channel=args.channel, hold_kpa=args.hold_kpa,
                                   part_kpa=args.part_kpa, evacuation_s=args.evacuation_s)
    except (ValueError, OSError) as exc:
        print(f"valve_node: {exc}", file=sys.stderr)
        return 2
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    print(f"socketcand:{args.host}:{server.port}:{args.channel}", flush=True)
    try:
        while not done.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        node.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
