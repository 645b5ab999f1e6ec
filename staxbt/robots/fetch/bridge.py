"""The connection to the Fetch's rosbridge: roslibpy 2.1 on its asyncio transport.

One :class:`Bridge` is one websocket to ``rosbridge_websocket`` (ROS1). It adds what the robot
adapter needs on top of ``roslibpy.Ros``:

* a clear :class:`BridgeError` for an unreachable or lost bridge, naming the URL and the cause;
* loss detection within ``lost_after`` seconds (a websocket ping heartbeat, so a silent peer
  is caught as well as a closed one), and no automatic reconnect: the caller decides;
* subscriptions that can be closed one at a time (:meth:`Bridge.subscribe`), the last message
  of a topic (:meth:`Bridge.latest`), one matched set of messages from several topics
  (:meth:`Bridge.snapshot`, e.g. a colour and a depth frame with the same stamp), publishers and
  service calls that fail fast when the bridge goes away;
* a clean shutdown: after the last :meth:`Bridge.close` the roslibpy loop thread is gone.

Callbacks given to :meth:`Bridge.subscribe` run on roslibpy's loop thread and must be quick;
messages are the decoded JSON dicts (``uint8[]`` fields are base64 strings, see
:func:`~staxbt.robots.fetch.peer.rosbridge.decode_uint8`) and are shared between the
subscriptions of one topic, so treat them as read-only.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

import roslibpy

from staxbt.robots.fetch.peer.rosbridge import to_json_value, to_seconds

LOG = logging.getLogger(__name__)

__all__ = [
    "Bridge",
    "BridgeError",
    "BridgeTimeoutError",
    "Counter",
    "Latest",
    "ServiceCallError",
    "Subscription",
    "parse_bridge_url",
    "same_stamp",
]

_POLL = 0.02  # seconds between checks of the bridge while a caller waits


class BridgeError(RuntimeError):
    """The bridge is unreachable or was lost; the message names the URL and what happened."""


class BridgeTimeoutError(BridgeError, TimeoutError):
    """Something expected over the bridge (a message, a service response) did not come in time."""


class ServiceCallError(RuntimeError):
    """A service answered with ``result: false``; the message carries the service's error."""


def parse_bridge_url(url: str) -> tuple[str, int]:
    """``"ws://HOST:PORT"`` → ``(HOST, PORT)``; the port defaults to rosbridge's 9090."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except (ValueError, TypeError, AttributeError) as exc:
        raise ValueError(f"bad rosbridge URL {url!r}: {exc}") from None
    if parts.scheme != "ws":
        raise ValueError(f"bad rosbridge URL {url!r}: expected ws://HOST:PORT")
    if not parts.hostname:
        raise ValueError(f"bad rosbridge URL {url!r}: no host")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ValueError(f"bad rosbridge URL {url!r}: rosbridge takes no path or query")
    return parts.hostname, 9090 if port is None else port


def same_stamp(msgs: dict[str, dict]) -> bool:
    """A ``snapshot`` matcher: every message has the same ``header.stamp``."""
    stamps = {to_seconds(m["header"]["stamp"]) for m in msgs.values()}
    return len(stamps) == 1


# roslibpy's asyncio transport runs one loop thread per process, shared by every Ros. Bridges
# count themselves in and out so that the last close stops (and joins) that thread.
_LOOP_LOCK = threading.Lock()
_LOOP_USERS = 0


class _Ros(roslibpy.Ros):
    """``roslibpy.Ros`` whose constructor does not connect yet.

    ``Ros.__init__`` connects at once; listeners registered after it returns could miss an early
    ``ready`` or ``close``. Deferring lets the bridge hook in first.
    """

    _defer_connect = True

    def connect(self) -> None:
        if not self._defer_connect:
            super().connect()


class Subscription:
    """One subscribe id on the bridge; :meth:`close` ends just this one."""

    def __init__(self, bridge: Bridge, topic: str, sub_id: str,
                 callback: Callable[[dict], None]) -> None:
        self.topic = topic
        self.id = sub_id
        self._bridge = bridge
        self._callback = callback
        self._open = True

    def close(self) -> None:
        """Unsubscribe (idempotent)."""
        if not self._open:
            return
        self._open = False
        self._bridge._unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Latest:
    """The last message of a topic, when it came, and the rate it comes at."""

    _WINDOW = 50  # arrivals the rate is estimated over

    def __init__(self, bridge: Bridge, topic: str, msg_type: str, throttle_ms: int) -> None:
        self.topic = topic
        self._bridge = bridge
        self._cond = threading.Condition()
        self._msg: dict | None = None
        self._count = 0
        self._arrivals: deque[float] = deque(maxlen=self._WINDOW)
        self._sub = bridge.subscribe(topic, msg_type, self._on_message, throttle_ms=throttle_ms)

    def _on_message(self, msg: dict) -> None:
        with self._cond:
            self._msg = msg
            self._count += 1
            self._arrivals.append(time.monotonic())
            self._cond.notify_all()

    def get(self, timeout: float, *, newer: bool = False) -> dict | None:
        """The last message, waiting up to ``timeout`` s for one (for one received after this
        call if ``newer``); None if none came. BridgeError if the bridge is lost."""
        start = time.monotonic()
        deadline = start + timeout
        with self._cond:
            while True:
                if self._msg is not None and (not newer or self._arrivals[-1] > start):
                    return self._msg
                self._bridge.check()
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(min(_POLL, left))

    @property
    def received(self) -> float | None:
        """``time.monotonic()`` when the last message came (None before the first)."""
        with self._cond:
            return self._arrivals[-1] if self._arrivals else None

    @property
    def count(self) -> int:
        """Messages received so far."""
        return self._count

    def age(self) -> float:
        """Seconds since the last message (infinite before the first)."""
        received = self.received
        return float("inf") if received is None else time.monotonic() - received

    def rate(self) -> float:
        """Messages per second over the last 50 arrivals (0 until there are two)."""
        with self._cond:
            if len(self._arrivals) < 2:
                return 0.0
            span = self._arrivals[-1] - self._arrivals[0]
            return (len(self._arrivals) - 1) / span if span > 0 else float("inf")

    def close(self) -> None:
        """Unsubscribe (idempotent)."""
        self._sub.close()

    def __enter__(self) -> Latest:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Counter:
    """Counts the messages of a topic until :meth:`stop` (e.g. to measure a rate)."""

    def __init__(self, bridge: Bridge, topic: str, msg_type: str) -> None:
        self.topic = topic
        self.count = 0
        self.started = time.monotonic()
        self._sub = bridge.subscribe(topic, msg_type, self._on_message)

    def _on_message(self, msg: dict) -> None:
        self.count += 1  # only the loop thread writes

    def stop(self) -> int:
        """Unsubscribe; returns the number of messages received."""
        self._sub.close()
        return self.count


class Bridge:
    """One rosbridge websocket, through roslibpy (asyncio transport); single use.

    ``lost_after`` (seconds) bounds how long a dead or silent connection goes unnoticed.
    """

    def __init__(self, url: str, *, connect_timeout: float = 5.0, lost_after: float = 1.0) -> None:
        self.url = url
        self.host, self.port = parse_bridge_url(url)
        if connect_timeout <= 0 or lost_after <= 0:
            raise ValueError("connect_timeout and lost_after must be positive")
        self.connect_timeout = connect_timeout
        self.lost_after = lost_after
        self._ros: _Ros | None = None
        self._proto: Any = None  # roslibpy's protocol object while connected
        self._ready = threading.Event()
        self._down = threading.Event()
        self._closing = False
        self._closed = False
        self._counted = False  # holds a share of roslibpy's loop thread
        self._lost: str | None = None
        self._attempt_failure: str | None = None
        self._last_heard = 0.0
        self._beat: asyncio.TimerHandle | None = None
        self._ids = itertools.count(1)

    # -- lifecycle -----------------------------------------------------------------------------

    def connect(self) -> None:
        """Open the websocket; BridgeError if not connected within ``connect_timeout``."""
        global _LOOP_USERS
        if self._closed:
            raise BridgeError(f"bridge {self.url} was closed; make a new Bridge")
        if self._ros is not None:
            if self._ready.is_set() and self._lost is None:
                return
            why = self._lost or f"bridge {self.url} failed to connect"
            raise BridgeError(f"{why}; a Bridge does not reconnect, make a new one")
        with _LOOP_LOCK:
            _LOOP_USERS += 1
            self._counted = True
            try:
                ros = _Ros(self.host, self.port, transport="asyncio")
            except Exception:
                _LOOP_USERS -= 1
                self._counted = False
                raise
        self._ros = ros
        ros.on("ready", self._on_ready)
        ros.on("close", self._on_close)
        ros._defer_connect = False
        ros.connect()
        if not self._ready.wait(self.connect_timeout):
            reason = self._attempt_failure or _probe(self.host, self.port)
            self._abandon()
            raise BridgeError(
                f"no rosbridge at {self.url} within {self.connect_timeout:g} s: {reason}"
            )
        LOG.info("connected to rosbridge at %s", self.url)

    def close(self) -> None:
        """Close the websocket (idempotent); the last Bridge to close stops roslibpy's loop."""
        if self._closed:
            return
        self._closed = self._closing = True
        ros, proto = self._ros, self._proto
        if ros is not None:
            loop = ros.factory.manager.loop
            if self._beat is not None and loop is not None and not loop.is_closed():
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(self._beat.cancel)
            if proto is not None and not self._down.is_set():
                # Sends the close frame; the bridge answers and the socket closes. roslibpy
                # waits for a ready connection first, 10 s by default, then raises: a close
                # (a Ctrl-C's included) must neither wait that long nor fail.
                with contextlib.suppress(roslibpy.core.RosTimeoutError):
                    ros.close(timeout=1.0)
                if not self._down.wait(1.0) and loop is not None and not loop.is_closed():
                    with contextlib.suppress(RuntimeError):
                        loop.call_soon_threadsafe(proto.dropConnection, True)
                    self._down.wait(0.5)
        if self._lost is None:
            self._lost = f"bridge {self.url} closed by this client"
        self._abandon()

    def _abandon(self) -> None:
        """Stop roslibpy's reconnects and give back this Bridge's share of the loop thread."""
        global _LOOP_USERS
        self._closing = True
        if self._ros is not None:
            # roslibpy 2.1 reconnects forever with backoff; its factory checks this flag.
            self._ros.factory._stop = True
        if not self._counted:
            return
        self._counted = False
        with _LOOP_LOCK:
            _LOOP_USERS -= 1
            if _LOOP_USERS == 0 and self._ros is not None:
                _stop_roslibpy_loop(self._ros.factory.manager)

    def __enter__(self) -> Bridge:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- roslibpy callbacks (loop thread) ------------------------------------------------------

    def _on_ready(self, proto: Any) -> None:
        if self._closing:  # a late reconnect of an abandoned Bridge
            proto.send_close()
            return
        self._proto = proto
        # roslibpy registers no handler for "status" and logs every status message as an
        # exception; give it one that logs the bridge's message instead.
        proto._message_handlers["status"] = self._on_status
        # Liveness: a pong or any message. Counting messages keeps a pong that queues behind
        # big camera frames on a slow link from reading as a dead bridge.
        proto.onPong = self._on_pong
        on_message = proto.onMessage

        def heard(payload: bytes, is_binary: bool) -> None:
            self._last_heard = time.monotonic()
            on_message(payload, is_binary)

        proto.onMessage = heard
        self._last_heard = time.monotonic()
        loop = asyncio.get_running_loop()
        self._beat = loop.call_later(self.lost_after / 4, self._heartbeat)
        self._ready.set()

    def _on_close(self, proto: Any) -> None:
        if proto is not self._proto:
            self._attempt_failure = _describe_close(proto)
            return
        self._ros.factory._stop = True  # no automatic reconnect: the caller decides
        if self._beat is not None:
            self._beat.cancel()
        if self._lost is None:
            if self._closing:
                self._lost = f"bridge {self.url} closed by this client"
            else:
                self._lost = f"bridge {self.url} lost: {_describe_close(proto)}"
                LOG.warning("%s", self._lost)
        self._proto = None
        self._down.set()

    def _on_pong(self, payload: bytes) -> None:
        self._last_heard = time.monotonic()

    def _on_status(self, msg: dict) -> None:
        LOG.warning("rosbridge %s says (%s): %s", self.url, msg.get("level"), msg.get("msg"))

    def _heartbeat(self) -> None:
        # Our own ping: autobahn's autoPing runs on txaio's batched timer, which rounds every
        # delay down to a whole second, so a sub-second ping timeout can fire at once.
        proto = self._proto
        if proto is None or self._lost is not None:
            return
        silent = time.monotonic() - self._last_heard
        if silent > 0.75 * self.lost_after:
            self._lost = (
                f"bridge {self.url} lost: no answer to websocket pings (nor any message) "
                f"for {silent:.2f} s"
            )
            LOG.warning("%s", self._lost)
            proto.wasClean, proto.wasNotCleanReason = False, "no answer to pings"
            proto.dropConnection(abort=True)
            return
        proto.sendPing()
        self._beat = asyncio.get_running_loop().call_later(self.lost_after / 4, self._heartbeat)

    # -- state ---------------------------------------------------------------------------------

    @property
    def ros(self) -> roslibpy.Ros:
        """The underlying ``roslibpy.Ros`` (BridgeError before ``connect``)."""
        if self._ros is None or not self._ready.is_set():
            raise BridgeError(f"bridge {self.url} is not connected")
        return self._ros

    def lost(self) -> str | None:
        """Why the websocket is gone (None while it is up)."""
        return self._lost

    def check(self) -> None:
        """Raise BridgeError if the bridge is lost, closed or never connected."""
        if self._lost is not None:
            raise BridgeError(self._lost)
        if not self._ready.is_set():
            raise BridgeError(f"bridge {self.url} is not connected")

    # -- topics --------------------------------------------------------------------------------

    def publisher(self, topic: str, msg_type: str) -> Callable[[dict], None]:
        """Advertise ``topic``; returns ``publish(msg)``, which raises BridgeError once lost."""
        self.check()
        handle = roslibpy.Topic(self.ros, topic, msg_type, reconnect_on_close=False)
        handle.advertise()

        def publish(msg: dict) -> None:
            self.check()
            # numpy values and bytes become JSON (uint8[] as base64); NaN stays NaN, which
            # rosbridge's parser reads and its float fields accept (null they reject).
            handle.publish(roslibpy.Message(to_json_value(msg, null_nonfinite=False)))

        return publish

    def subscribe(
        self,
        topic: str,
        msg_type: str,
        callback: Callable[[dict], None],
        *,
        throttle_ms: int = 0,
        queue_length: int = 0,
    ) -> Subscription:
        """Subscribe with an id of its own; ``callback(msg)`` runs on the loop thread."""
        self.check()
        ros = self.ros
        # roslibpy's emitter keys listeners by function: a wrapper of our own per subscription
        # keeps two subscriptions of one callback apart.
        def listener(msg: dict) -> None:
            callback(msg)

        sub = Subscription(self, topic, f"subscribe:{topic}:{next(self._ids)}", listener)
        # Not roslibpy.Topic: its unsubscribe() removes every listener of the topic name,
        # including those of other subscriptions in this process.
        ros.on(topic, listener)
        ros.send_on_ready(roslibpy.Message({
            "op": "subscribe", "id": sub.id, "topic": topic, "type": msg_type,
            "compression": "none", "throttle_rate": int(throttle_ms),
            "queue_length": int(queue_length),
        }))
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        if self._ros is None:
            return
        self._ros.off(sub.topic, sub._callback)
        if self._lost is None and self._proto is not None:
            self._ros.send_on_ready(
                roslibpy.Message({"op": "unsubscribe", "id": sub.id, "topic": sub.topic})
            )

    def latest(self, topic: str, msg_type: str, *, throttle_ms: int = 0) -> Latest:
        """Keep the last message of ``topic`` (``.get(timeout)``, ``.age()``, ``.rate()``)."""
        return Latest(self, topic, msg_type, throttle_ms)

    def counter(self, topic: str, msg_type: str) -> Counter:
        """Count the messages of ``topic`` until ``.stop()``."""
        return Counter(self, topic, msg_type)

    def snapshot(
        self,
        topics: dict[str, str],
        *,
        timeout: float,
        match: Callable[[dict[str, dict]], bool] | None = None,
    ) -> dict[str, dict]:
        """One message of each topic (``{topic: type}``) that together satisfy ``match`` (e.g.
        :func:`same_stamp`; default: the first of each), then unsubscribe.

        BridgeTimeoutError (a BridgeError) names the topics that never came within ``timeout`` s.
        """
        if not topics:
            raise ValueError("snapshot of no topics")
        names = list(topics)
        cond = threading.Condition()
        arrivals: deque[tuple[str, dict]] = deque()
        # The newest few of each topic, newest first, to match a late partner against.
        seen: dict[str, deque[dict]] = {t: deque(maxlen=8) for t in names}
        counts = dict.fromkeys(names, 0)

        def on_message(topic: str, msg: dict) -> None:
            with cond:
                arrivals.append((topic, msg))
                cond.notify()

        subs = []
        try:
            for topic, msg_type in topics.items():
                subs.append(self.subscribe(
                    topic, msg_type, lambda m, t=topic: on_message(t, m), queue_length=1
                ))
            deadline = time.monotonic() + timeout
            with cond:
                while True:
                    while arrivals:
                        topic, msg = arrivals.popleft()
                        counts[topic] += 1
                        seen[topic].appendleft(msg)
                        found = _match(names, seen, topic, msg, match)
                        if found is not None:
                            return found
                    self.check()
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    cond.wait(min(_POLL, left))
        finally:
            for sub in subs:
                sub.close()
        missing = [t for t in names if not counts[t]]
        if missing:
            raise BridgeTimeoutError(
                f"snapshot from {self.url}: no message on {', '.join(missing)} "
                f"within {timeout:g} s"
            )
        got = ", ".join(f"{t} x{counts[t]}" for t in names)
        raise BridgeTimeoutError(
            f"snapshot from {self.url}: no matching set within {timeout:g} s (received {got})"
        )

    # -- services ------------------------------------------------------------------------------

    def call(self, service: str, srv_type: str, request: dict, timeout: float) -> dict:
        """Call a service and wait up to ``timeout`` s for its response values.

        ServiceCallError if it fails, BridgeTimeoutError if it does not answer, BridgeError if lost.
        """
        self.check()
        done = threading.Event()
        box: dict[str, Any] = {}

        def ok(values: Any) -> None:
            box["values"] = dict(values)
            done.set()

        def failed(values: Any) -> None:
            box["error"] = values
            done.set()

        handle = roslibpy.Service(self.ros, service, srv_type, reconnect_on_close=False)
        handle.call(roslibpy.ServiceRequest(to_json_value(request, null_nonfinite=False)),
                    callback=ok, errback=failed)
        deadline = time.monotonic() + timeout
        while not done.wait(min(_POLL, max(0.0, deadline - time.monotonic()))):
            self.check()
            if time.monotonic() >= deadline:
                raise BridgeTimeoutError(
                    f"service {service} on {self.url} did not answer within {timeout:g} s"
                )
        if "error" in box:
            raise ServiceCallError(f"service {service} on {self.url} failed: {box['error']}")
        return box["values"]


def _match(
    names: list[str],
    seen: dict[str, deque[dict]],
    topic: str,
    msg: dict,
    match: Callable[[dict[str, dict]], bool] | None,
) -> dict[str, dict] | None:
    """A set with the just-arrived ``msg`` of ``topic`` and earlier messages of the others."""
    if any(not seen[t] for t in names):
        return None
    if match is None:
        return {t: seen[t][0] for t in names}
    choices = [[msg] if t == topic else list(seen[t]) for t in names]
    for combo in itertools.product(*choices):
        candidate = dict(zip(names, combo, strict=True))
        if match(candidate):
            return candidate
    return None


def _describe_close(proto: Any) -> str:
    code = getattr(proto, "remoteCloseCode", None)
    if code is not None:
        reason = getattr(proto, "remoteCloseReason", None)
        return f"closed by the bridge (code {code}{': ' + reason if reason else ''})"
    reason = getattr(proto, "wasNotCleanReason", None)
    return f"connection dropped ({reason or 'TCP connection lost'})"


def _probe(host: str, port: int) -> str:
    """Why a websocket did not open, as far as a plain TCP connect can tell."""
    try:
        with socket.create_connection((host, port), timeout=1.0):
            return "TCP connects but no websocket handshake completed (is it rosbridge?)"
    except ConnectionRefusedError:
        return f"connection refused (nothing listens on port {port})"
    except socket.gaierror as exc:
        return f"cannot resolve host {host!r} ({exc})"
    except OSError as exc:
        return f"TCP connect failed ({exc})"


def _stop_roslibpy_loop(manager: Any) -> None:
    """Join roslibpy's loop thread (and its executor's threads) so nothing lingers."""
    loop = manager.loop
    if loop is not None and loop.is_running():
        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(loop.shutdown_default_executor(), loop).result(2.0)
    manager.terminate()
