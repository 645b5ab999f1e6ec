"""A rosbridge v2 server with no ROS behind it: the wire the simulated Fetch sits behind.

A real Fetch runs ``rosbridge_websocket.launch`` (rosbridge_server + rosapi, ROS1). This module
speaks the same JSON protocol over a websocket so that the client side (roslibpy, through
:mod:`staxbt.robots.fetch.bridge`) can be tested against the protocol on the wire:

* topic ops ``advertise``, ``unadvertise``, ``publish``, ``subscribe`` (with ``throttle_rate``
  and ``queue_length``), ``unsubscribe``;
* service ops ``call_service`` / ``service_response``, and ``advertise_service`` /
  ``unadvertise_service`` for services that a client provides;
* ``set_level`` and ``status`` messages for errors (unknown ops, unsupported compression or
  fragmentation, type conflicts);
* the rosapi introspection services that roslibpy's ``Ros.get_topics()``, ``get_topic_type()``,
  ``get_services()``, ``get_service_type()`` and ``get_time()`` call.

Messages are plain dicts; the server never needs message definitions. Encoding follows
rosbridge's ROS1 ``message_conversion``: ``uint8[]`` as base64, ``time`` as ``{secs, nsecs}``,
NaN and infinity as ``null`` (see :func:`dumps`).

The robot simulation runs in its own threads and uses the thread-safe :class:`RosbridgeServer`
API (``advertise``/``publish``/``on_publish``/``advertise_service``); its callbacks run on worker
threads, never on the event loop, so a slow handler does not stall the websocket.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import itertools
import json
import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

LOG = logging.getLogger(__name__)

__all__ = [
    "RosbridgeServer",
    "decode_uint8",
    "dumps",
    "encode_uint8",
    "resolve_name",
    "ros_time",
    "to_json_value",
    "to_seconds",
]

# ---------------------------------------------------------------------------------------------
# Encoding (rosbridge ROS1 message_conversion rules)
# ---------------------------------------------------------------------------------------------


def ros_time(t: float) -> dict[str, int]:
    """ROS1 ``time`` for ``t`` seconds (since the epoch): ``{"secs": int, "nsecs": int}``."""
    secs = math.floor(t)
    # Split before scaling: t * 1e9 would lose the nanoseconds of an epoch time in float64.
    nsecs = round((t - secs) * 1e9)
    if nsecs >= 1_000_000_000:
        secs, nsecs = secs + 1, nsecs - 1_000_000_000
    return {"secs": int(secs), "nsecs": int(nsecs)}


def to_seconds(stamp: dict[str, Any]) -> float:
    """Seconds in a ROS ``time``/``duration`` dict (``{secs, nsecs}``; ROS2 ``{sec, nanosec}``)."""
    if "secs" in stamp or "nsecs" in stamp:
        return float(stamp.get("secs", 0)) + float(stamp.get("nsecs", 0)) * 1e-9
    if "sec" in stamp or "nanosec" in stamp:
        return float(stamp.get("sec", 0)) + float(stamp.get("nanosec", 0)) * 1e-9
    raise ValueError(f"not a ROS time: {stamp!r} (expected keys secs/nsecs)")


def encode_uint8(data: bytes | bytearray | memoryview) -> str:
    """A ``uint8[]`` field as rosbridge sends it: standard base64, ASCII."""
    return base64.b64encode(data).decode("ascii")


def decode_uint8(data: str | list[int] | bytes) -> bytes:
    """The bytes of a ``uint8[]`` field: rosbridge sends base64, but clients may send a list."""
    if isinstance(data, str):
        return base64.b64decode(data, validate=True)
    return bytes(data)


def to_json_value(obj: Any, *, null_nonfinite: bool = True) -> Any:
    """``obj`` as plain JSON values under rosbridge's rules.

    Non-finite floats become ``None`` (rosbridge writes ``null``: JSON has no NaN) unless
    ``null_nonfinite`` is false (what a client sends: rosbridge's ROS1 conversion rejects
    ``null`` in a float field but its JSON parser reads ``NaN``); bytes-like values and numpy
    ``uint8`` arrays become base64 strings (``uint8[]``); other numpy arrays and scalars become
    lists and Python numbers; tuples become lists.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) or not null_nonfinite else None
    if obj is None or isinstance(obj, str | bool | int):
        return obj
    if isinstance(obj, dict):
        return {str(k): to_json_value(v, null_nonfinite=null_nonfinite) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_json_value(v, null_nonfinite=null_nonfinite) for v in obj]
    if isinstance(obj, bytes | bytearray | memoryview):
        return encode_uint8(obj)
    dtype = getattr(obj, "dtype", None)
    if dtype is not None and hasattr(obj, "tobytes"):  # numpy array or scalar, without importing it
        if getattr(obj, "ndim", 0) > 0 and str(dtype) == "uint8":
            return encode_uint8(obj.tobytes())
        return to_json_value(obj.tolist(), null_nonfinite=null_nonfinite)
    raise TypeError(f"cannot encode {type(obj).__name__} as a ROS message field: {obj!r:.80}")


def dumps(obj: Any) -> str:
    """Compact JSON for a rosbridge message, with NaN/inf written as ``null``."""
    try:
        # Fast path: most messages are plain and finite, and the C encoder is much quicker
        # than walking the message first.
        return json.dumps(obj, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    except (ValueError, TypeError):
        return json.dumps(to_json_value(obj), allow_nan=False, separators=(",", ":"),
                          ensure_ascii=False)


def resolve_name(name: str) -> str:
    """A graph name as rosbridge (in the root namespace) resolves it: ``foo`` → ``/foo``."""
    if not isinstance(name, str) or not name.strip("/"):
        raise ValueError(f"invalid ROS name {name!r}")
    return name if name.startswith("/") else "/" + name


# ---------------------------------------------------------------------------------------------
# Worker threads for robot callbacks
# ---------------------------------------------------------------------------------------------


class _Workers:
    """A small pool of daemon threads that runs robot callbacks off the event loop."""

    def __init__(self, n: int, name: str) -> None:
        self._jobs: queue.SimpleQueue[Callable[[], None] | None] = queue.SimpleQueue()
        self._threads = [
            threading.Thread(target=self._work, name=f"{name}-{i}", daemon=True) for i in range(n)
        ]
        for t in self._threads:
            t.start()

    def submit(self, job: Callable[[], None]) -> None:
        self._jobs.put(job)

    def _work(self) -> None:
        while (job := self._jobs.get()) is not None:
            try:
                job()
            except Exception:
                LOG.exception("rosbridge peer: robot callback failed")

    def close(self, timeout: float = 2.0) -> None:
        for _ in self._threads:
            self._jobs.put(None)
        deadline = time.monotonic() + timeout
        for t in self._threads:
            if t is threading.current_thread():  # stop() called from a robot callback
                continue
            t.join(max(0.0, deadline - time.monotonic()))
            if t.is_alive():
                LOG.warning("rosbridge peer: worker %s still busy in a robot callback", t.name)


class _Strand:
    """Runs jobs one at a time, in order, on a shared pool (messages of one topic stay ordered
    while topics run in parallel)."""

    def __init__(self, pool: Callable[[], _Workers | None]) -> None:
        self._pool = pool
        self._jobs: deque[Callable[[], None]] = deque()
        self._lock = threading.Lock()
        self._running = False

    def submit(self, job: Callable[[], None]) -> None:
        pool = self._pool()
        if pool is None:
            return
        with self._lock:
            self._jobs.append(job)
            if self._running:
                return
            self._running = True
        pool.submit(self._drain)

    def _drain(self) -> None:
        while True:
            with self._lock:
                if not self._jobs:
                    self._running = False
                    return
                job = self._jobs.popleft()
            try:
                job()
            except Exception:
                LOG.exception("rosbridge peer: robot callback failed")


# ---------------------------------------------------------------------------------------------
# Per-connection state
# ---------------------------------------------------------------------------------------------

# Status levels in rosbridge's order: a client at level L receives messages at L and above.
_LEVELS = {"info": 0, "warning": 1, "error": 2, "none": 3}
# Pending messages kept per subscription when the client asked for no queue (queue_length 0):
# a stalled client then loses the oldest frames instead of growing the peer's memory.
_DEFAULT_BACKLOG = 16


@dataclass(eq=False)
class _Client:
    ws: ServerConnection
    name: str
    level: int = _LEVELS["error"]
    frozen: bool = False
    # Keyed by the name as the client wrote it: rosbridge keeps "a" and "/a" apart, and each
    # subscription's messages must carry the spelling its subscriber listens for.
    subs: dict[str, _Subscription] = field(default_factory=dict)
    pubs: dict[str, str] = field(default_factory=dict)  # resolved topic → type
    services: dict[str, str] = field(default_factory=dict)  # resolved service → type
    tasks: set[asyncio.Task[None]] = field(default_factory=set)

    def spawn(self, coro: Any) -> None:
        task = asyncio.get_running_loop().create_task(coro)
        self.tasks.add(task)
        task.add_done_callback(self.tasks.discard)


class _Subscription:
    """One client's subscription to one topic, merging its subscribe ids as rosbridge does:
    the lowest throttle_rate and the highest queue_length win."""

    def __init__(self, client: _Client, topic: str, spelling: str, msg_type: str) -> None:
        self.client = client
        self.topic = topic  # resolved
        self.spelling = spelling  # the name as the client wrote it, echoed in "publish"
        self.msg_type = msg_type
        self.ids: dict[Any, tuple[int, int]] = {}
        self.throttle = 0.0
        self.queue_length = 0
        self.queue: deque[bytes] = deque(maxlen=_DEFAULT_BACKLOG)
        self.wake = asyncio.Event()
        self.last_accept = -math.inf
        self.last_sent = -math.inf
        self.task = asyncio.get_running_loop().create_task(self._run())

    def configure(self) -> None:
        self.throttle = min(t for t, _ in self.ids.values()) / 1000.0
        self.queue_length = max(q for _, q in self.ids.values())
        if self.queue_length > 0:
            maxlen = self.queue_length
        else:
            maxlen = 1 if self.throttle > 0 else _DEFAULT_BACKLOG
        if self.queue.maxlen != maxlen:
            self.queue = deque(self.queue, maxlen=maxlen)

    def offer(self, frame: bytes) -> None:
        if self.throttle > 0 and self.queue_length == 0:
            # rosbridge's throttle without a queue: drop what arrives within the window.
            now = time.monotonic()
            if now - self.last_accept < self.throttle:
                return
            self.last_accept = now
        self.queue.append(frame)  # a full queue drops its oldest frame
        self.wake.set()

    async def _run(self) -> None:
        ws = self.client.ws
        try:
            while True:
                await self.wake.wait()
                self.wake.clear()
                while self.queue:
                    if self.throttle > 0:
                        delay = self.last_sent + self.throttle - time.monotonic()
                        if delay > 0:
                            await asyncio.sleep(delay)
                            if not self.queue:
                                break
                    frame = self.queue.popleft()
                    if self.client.frozen:
                        continue
                    await ws.send(frame, text=True)
                    self.last_sent = time.monotonic()
        except ConnectionClosed:
            pass

    def cancel(self) -> None:
        self.task.cancel()


@dataclass
class _Advert:
    msg_type: str
    latch: bool = False
    last: bytes | None = None  # the latched message, as JSON


@dataclass(eq=False)
class _Listener:
    msg_type: str
    callback: Callable[[dict], None]
    strand: _Strand


class _ProtocolError(Exception):
    """An op the server refuses; sent back as a ``status`` message at level error."""


# ---------------------------------------------------------------------------------------------
# The server
# ---------------------------------------------------------------------------------------------

_ROSAPI_TYPES = {
    "/rosapi/topics": "rosapi/Topics",
    "/rosapi/topic_type": "rosapi/TopicType",
    "/rosapi/topics_for_type": "rosapi/TopicsForType",
    "/rosapi/services": "rosapi/Services",
    "/rosapi/service_type": "rosapi/ServiceType",
    "/rosapi/services_for_type": "rosapi/ServicesForType",
    "/rosapi/nodes": "rosapi/Nodes",
    "/rosapi/get_time": "rosapi/GetTime",
}


class RosbridgeServer:
    """A rosbridge v2 websocket server with a thread-safe API for the simulated robot.

    ``start()`` runs the server on its own asyncio loop in a daemon thread; every public method
    may be called from any thread. Robot registrations (topics, listeners, services) survive
    ``stop()``/``start()``; client state does not.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 9090,
        *,
        clock: Callable[[], float] = time.time,
        workers: int = 8,
    ) -> None:
        """``clock`` gives ROS time in seconds (``/rosapi/get_time``, and the stamps of the peer's
        action servers); ``workers`` is the number of threads that run robot callbacks and
        service handlers."""
        self._host = host
        self._requested_port = port
        self.clock = clock
        self._n_workers = workers
        self._lock = threading.RLock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._server: Server | None = None
        self._pool: _Workers | None = None
        self._bound_port = 0
        self._ids = itertools.count(1)
        # Robot side (survive restarts).
        self._adverts: dict[str, _Advert] = {}
        self._listeners: dict[str, list[_Listener]] = {}
        self._strands: dict[str, _Strand] = {}
        self._services: dict[str, tuple[str, Callable[[dict], dict]]] = {}
        # Client side (loop thread writes, under the lock, so robot threads may read).
        self._clients: set[_Client] = set()
        self._subs: dict[str, set[_Subscription]] = {}  # resolved topic → subscriptions
        self._latched: dict[str, bytes] = {}  # client-published latched messages
        self._client_services: dict[str, _Client] = {}
        # Calls forwarded to a client-provided service: call id → (caller, its id, its
        # spelling of the name, provider).
        self._forwarded: dict[str, tuple[_Client, Any, str, _Client]] = {}

    # -- lifecycle -----------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The bound port while running (the real one when constructed with port 0)."""
        return self._bound_port or self._requested_port

    @property
    def url(self) -> str:
        """``ws://host:port`` of the running server."""
        return f"ws://{self._host}:{self.port}"

    def start(self) -> int:
        """Start serving (idempotent); returns the bound port."""
        with self._lock:
            if self._thread is not None:
                return self._bound_port
            loop = asyncio.new_event_loop()
            ready = threading.Event()
            failure: list[BaseException] = []
            self._pool = _Workers(self._n_workers, "rosbridge-peer-worker")
            thread = threading.Thread(
                target=self._run_loop, args=(loop, ready, failure), name="rosbridge-peer",
                daemon=True,
            )
            thread.start()
            if not ready.wait(10.0):
                failure.append(TimeoutError("server did not come up within 10 s"))
            if failure:
                if not loop.is_closed():
                    with contextlib.suppress(RuntimeError):
                        loop.call_soon_threadsafe(loop.stop)
                thread.join(5.0)
                self._pool.close()
                self._pool = None
                raise OSError(
                    f"cannot serve rosbridge on {self._host}:{self._requested_port}: {failure[0]}"
                ) from failure[0]
            self._loop, self._thread = loop, thread
            LOG.info("rosbridge peer listening on %s", self.url)
            return self._bound_port

    def _run_loop(
        self, loop: asyncio.AbstractEventLoop, ready: threading.Event, failure: list
    ) -> None:
        asyncio.set_event_loop(loop)
        try:
            try:
                self._server = loop.run_until_complete(self._open())
                self._bound_port = self._server.sockets[0].getsockname()[1]
            except Exception as exc:  # bind errors, reported by start()
                failure.append(exc)
                return
            finally:
                ready.set()
            loop.run_forever()
        finally:
            # Whatever is left (service-response senders, sender tasks) goes with the loop.
            pending = [t for t in asyncio.all_tasks(loop) if not t.done()]
            for task in pending:
                task.cancel()
            if pending:
                loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.run_until_complete(loop.shutdown_default_executor())
            loop.close()

    async def _open(self) -> Server:
        return await serve(
            self._handle,
            self._host,
            self._requested_port,
            # rosbridge's tornado server negotiates no permessage-deflate; compressing
            # megabyte camera frames would cost more than loopback or LAN transfer.
            compression=None,
            max_size=None,  # rosbridge accepts large client publishes (images)
            close_timeout=2.0,
        )

    def stop(self) -> None:
        """Close every connection and the loop thread (idempotent)."""
        with self._lock:
            loop, thread, pool = self._loop, self._thread, self._pool
            self._loop = self._thread = self._pool = None
        if loop is None or thread is None:
            return
        try:
            asyncio.run_coroutine_threadsafe(self._close_server(), loop).result(timeout=5.0)
        except Exception as exc:
            LOG.warning("rosbridge peer: unclean shutdown: %s", exc)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5.0)
        if pool is not None:
            pool.close()
        with self._lock:
            self._server = None
            self._bound_port = 0
            self._clients.clear()
            self._subs.clear()
            self._latched.clear()
            self._client_services.clear()
            self._forwarded.clear()
        LOG.info("rosbridge peer on %s:%s stopped", self._host, self._requested_port)

    async def _close_server(self) -> None:
        if self._server is not None:
            for client in list(self._clients):
                if client.frozen:  # cannot read the close frame back: skip the handshake
                    client.ws.transport.abort()
            self._server.close(close_connections=True)
            await self._server.wait_closed()

    def __enter__(self) -> RosbridgeServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- faults the peer injects ---------------------------------------------------------------

    def drop_connections(self) -> None:
        """Abort every client's TCP connection without a close handshake (a network fault)."""

        def drop() -> None:
            for client in list(self._clients):
                client.ws.transport.abort()

        self._on_loop(drop)

    def freeze_connections(self) -> None:
        """Stop reading from and writing to every client (a hung bridge): pings go unanswered."""

        def freeze() -> None:
            for client in list(self._clients):
                client.frozen = True
                client.ws.transport.pause_reading()

        self._on_loop(freeze)

    def _on_loop(self, fn: Callable[[], None]) -> None:
        loop = self._loop
        if loop is None:
            return
        done = threading.Event()

        def run() -> None:
            try:
                fn()
            finally:
                done.set()

        loop.call_soon_threadsafe(run)
        done.wait(5.0)

    # -- robot API (thread-safe) ---------------------------------------------------------------

    def advertise(self, topic: str, msg_type: str, *, latch: bool = False) -> None:
        """Declare a server-side publisher (listed by ``/rosapi/topics``); ``latch`` keeps the
        last message for late subscribers, as a latched ROS publisher does."""
        topic = resolve_name(topic)
        with self._lock:
            known = self._topic_type(topic)
            if known and known != msg_type:
                raise ValueError(f"advertise {topic} as {msg_type}: it already has type {known}")
            self._adverts[topic] = _Advert(msg_type, latch)

    def unadvertise(self, topic: str) -> None:
        """Withdraw a server-side publisher."""
        with self._lock:
            self._adverts.pop(resolve_name(topic), None)

    def publish(self, topic: str, msg: dict) -> None:
        """Send ``msg`` to every client subscribed to ``topic`` (cheap when nobody listens)."""
        topic = resolve_name(topic)
        with self._lock:
            advert = self._adverts.get(topic)
            if advert is None:
                raise ValueError(f"publish on {topic}: call advertise({topic!r}, type) first")
            listening = bool(self._subs.get(topic))
            loop = self._loop
            if not listening and not advert.latch:
                return
        body = dumps(msg).encode()
        if advert.latch:
            advert.last = body
        if listening and loop is not None:
            # RuntimeError: the loop closed under us, the server is stopping.
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self._deliver, topic, body)

    def subscribers(self, topic: str) -> int:
        """How many clients are subscribed to ``topic`` (render camera frames only if > 0)."""
        with self._lock:
            return len({sub.client for sub in self._subs.get(resolve_name(topic), ())})

    def on_publish(self, topic: str, msg_type: str, callback: Callable[[dict], None]) -> None:
        """Call ``callback(msg)`` (on a worker thread, in order per topic) for every message a
        client publishes on ``topic``; the server then lists the topic as subscribed."""
        topic = resolve_name(topic)
        with self._lock:
            known = self._topic_type(topic)
            if known and known != msg_type:
                raise ValueError(f"listen on {topic} as {msg_type}: it already has type {known}")
            strand = self._strands.setdefault(topic, _Strand(lambda: self._pool))
            self._listeners.setdefault(topic, []).append(_Listener(msg_type, callback, strand))

    def remove_on_publish(self, topic: str, callback: Callable[[dict], None]) -> None:
        """Stop calling ``callback`` for ``topic``."""
        topic = resolve_name(topic)
        with self._lock:
            kept = [x for x in self._listeners.get(topic, []) if x.callback is not callback]
            if kept:
                self._listeners[topic] = kept
            else:
                self._listeners.pop(topic, None)

    def advertise_service(
        self, name: str, srv_type: str, handler: Callable[[dict], dict]
    ) -> None:
        """Serve ``name``: ``handler(request) -> response`` runs on a worker thread; an exception
        becomes a failed ``service_response`` carrying its message."""
        with self._lock:
            self._services[resolve_name(name)] = (srv_type, handler)

    def unadvertise_service(self, name: str) -> None:
        """Withdraw a robot service."""
        with self._lock:
            self._services.pop(resolve_name(name), None)

    # -- graph introspection (rosapi) ----------------------------------------------------------

    def _topic_types(self) -> dict[str, str]:
        with self._lock:
            types: dict[str, str] = {}
            for topic, advert in self._adverts.items():
                types.setdefault(topic, advert.msg_type)
            for topic, listeners in self._listeners.items():
                types.setdefault(topic, listeners[0].msg_type)
            for client in self._clients:
                for topic, msg_type in client.pubs.items():
                    types.setdefault(topic, msg_type)
                for sub in client.subs.values():
                    types.setdefault(sub.topic, sub.msg_type)
            return types

    def _topic_type(self, topic: str) -> str:
        return self._topic_types().get(topic, "")

    def _service_types(self) -> dict[str, str]:
        with self._lock:
            types = dict(_ROSAPI_TYPES)
            types.update({name: srv_type for name, (srv_type, _) in self._services.items()})
            for name, client in self._client_services.items():
                types.setdefault(name, client.services.get(name, ""))
            return types

    def _rosapi(self, name: str, args: dict) -> dict:
        if name == "/rosapi/topics":
            types = self._topic_types()
            topics = sorted(types)
            return {"topics": topics, "types": [types[t] for t in topics]}
        if name == "/rosapi/topic_type":
            return {"type": self._topic_type(resolve_name(_field(args, "topic", str)))}
        if name == "/rosapi/topics_for_type":
            wanted = _field(args, "type", str)
            return {"topics": sorted(t for t, ty in self._topic_types().items() if ty == wanted)}
        if name == "/rosapi/services":
            return {"services": sorted(self._service_types())}
        if name == "/rosapi/service_type":
            service = resolve_name(_field(args, "service", str))
            return {"type": self._service_types().get(service, "")}
        if name == "/rosapi/services_for_type":
            wanted = _field(args, "type", str)
            types = self._service_types()
            return {"services": sorted(s for s, ty in types.items() if ty == wanted)}
        if name == "/rosapi/nodes":
            return {"nodes": ["/rosapi", "/rosbridge_websocket"]}
        if name == "/rosapi/get_time":
            return {"time": ros_time(self.clock())}
        raise _ProtocolError(f"Service {name} does not exist")

    # -- connection handling (loop thread) -----------------------------------------------------

    async def _handle(self, ws: ServerConnection) -> None:
        client = _Client(ws, f"client {next(self._ids)} ({_peer(ws)})")
        with self._lock:
            self._clients.add(client)
        LOG.debug("rosbridge peer: %s connected", client.name)
        try:
            async for raw in ws:
                await self._receive(client, raw)
        except ConnectionClosed:
            pass
        finally:
            self._forget(client)
            LOG.debug("rosbridge peer: %s gone", client.name)

    async def _receive(self, client: _Client, raw: str | bytes) -> None:
        if isinstance(raw, bytes):
            await self._status(client, "error", "binary frames (CBOR/BSON) are not supported")
            return
        try:
            msg = json.loads(raw)
        except ValueError as exc:
            await self._status(client, "error", f"message is not JSON ({exc}): {raw[:80]!r}")
            return
        if not isinstance(msg, dict) or not isinstance(msg.get("op"), str):
            await self._status(
                client, "error",
                f"Received a message without an op. All messages require 'op' field with value "
                f"one of: {sorted(self._ops)}. Original message was: {raw[:200]}",
            )
            return
        op, mid = msg["op"], msg.get("id")
        handler = self._ops.get(op)
        if handler is None:
            await self._status(
                client, "error",
                f"Unknown operation: {op}. Allowed operations: {sorted(self._ops)}", mid,
            )
            return
        try:
            await handler(self, client, msg)
        except (_ProtocolError, ValueError) as exc:  # ValueError: an invalid name
            await self._status(client, "error", f"{op}: {exc}", mid)
        except Exception as exc:  # a bad message must not take the connection down
            LOG.exception("rosbridge peer: %s from %s failed", op, client.name)
            await self._status(client, "error", f"{op}: {type(exc).__name__}: {exc}", mid)

    def _forget(self, client: _Client) -> None:
        with self._lock:
            self._clients.discard(client)
            for sub in list(client.subs.values()):
                self._drop_subscription(sub)
            for name in list(client.services):
                if self._client_services.get(name) is client:
                    del self._client_services[name]
            mine = [k for k, call in self._forwarded.items() if client in (call[0], call[3])]
            calls = [self._forwarded.pop(k) for k in mine]
            for task in list(client.tasks):
                task.cancel()
        for caller, cid, spelling, provider in calls:
            if provider is client and caller is not client:
                caller.spawn(self._respond(caller, spelling, cid,
                                           "the client providing the service disconnected", False))

    async def _send(self, client: _Client, msg: dict) -> None:
        if client.frozen:
            return
        with contextlib.suppress(ConnectionClosed):
            await client.ws.send(dumps(msg))

    async def _status(self, client: _Client, level: str, text: str, mid: Any = None) -> None:
        if level == "error":
            LOG.warning("rosbridge peer: to %s: %s", client.name, text)
        if _LEVELS[level] < client.level:
            return
        msg: dict[str, Any] = {"op": "status", "level": level, "msg": text}
        if mid is not None:
            msg["id"] = mid
        await self._send(client, msg)

    async def _respond(
        self, client: _Client, service: str, cid: Any, values: Any, ok: bool
    ) -> None:
        msg: dict[str, Any] = {"op": "service_response", "service": service, "values": values,
                               "result": ok}
        if cid is not None:
            msg["id"] = cid
        if not ok:
            await self._status(client, "error", f"call_service {service}: {values}", cid)
        await self._send(client, msg)

    def _deliver(self, topic: str, body: bytes) -> None:
        frames: dict[str, bytes] = {}
        for sub in list(self._subs.get(topic, ())):
            frame = frames.get(sub.spelling)
            if frame is None:
                # Each spelling of the name gets its own envelope around the one encoded body.
                frame = frames[sub.spelling] = (
                    b'{"op":"publish","topic":' + json.dumps(sub.spelling).encode()
                    + b',"msg":' + body + b"}"
                )
            sub.offer(frame)

    # -- ops -----------------------------------------------------------------------------------

    async def _op_set_level(self, client: _Client, msg: dict) -> None:
        level = _field(msg, "level", str)
        if level not in _LEVELS:
            raise _ProtocolError(f"level {level!r} is not one of {sorted(_LEVELS)}")
        client.level = _LEVELS[level]

    async def _op_advertise(self, client: _Client, msg: dict) -> None:
        spelling = _field(msg, "topic", str)
        topic, msg_type = resolve_name(spelling), _field(msg, "type", str)
        with self._lock:
            known = self._topic_type(topic)
            if known and known != msg_type:
                raise _ProtocolError(
                    f"Topic {topic} already registered with type {known}, cannot advertise "
                    f"it as {msg_type}"
                )
            client.pubs[topic] = msg_type

    async def _op_unadvertise(self, client: _Client, msg: dict) -> None:
        topic = resolve_name(_field(msg, "topic", str))
        with self._lock:
            known = client.pubs.pop(topic, None)
        if known is None:
            await self._status(client, "warning", f"unadvertise {topic}: not advertised",
                               msg.get("id"))

    async def _op_publish(self, client: _Client, msg: dict) -> None:
        spelling = _field(msg, "topic", str)
        topic, payload = resolve_name(spelling), _field(msg, "msg", dict)
        with self._lock:
            listeners = list(self._listeners.get(topic, ()))
            listening = bool(self._subs.get(topic))
        # ROS accepts publishes to a topic nobody advertised; so does this server.
        for listener in listeners:
            listener.strand.submit(lambda cb=listener.callback: cb(payload))
        if listening or msg.get("latch"):
            body = dumps(payload).encode()
            if msg.get("latch"):
                self._latched[topic] = body
            if listening:
                self._deliver(topic, body)

    async def _op_subscribe(self, client: _Client, msg: dict) -> None:
        spelling = _field(msg, "topic", str)
        topic, mid = resolve_name(spelling), msg.get("id")
        compression = msg.get("compression") or "none"
        if compression != "none":
            raise _ProtocolError(
                f"{topic}: compression {compression!r} is not supported by this bridge "
                f"(only 'none'); not subscribed"
            )
        if msg.get("fragment_size") is not None:
            raise _ProtocolError(f"{topic}: fragment_size is not supported; not subscribed")
        throttle = _non_negative_int(msg, "throttle_rate")
        queue_length = _non_negative_int(msg, "queue_length")
        wanted = msg.get("type") or ""
        with self._lock:
            known = self._topic_type(topic)
            if wanted and known and wanted != known:
                raise _ProtocolError(
                    f"Tried to subscribe to {topic} using type {wanted} but the topic has "
                    f"type {known}"
                )
            if not wanted and not known:
                raise _ProtocolError(
                    f"Cannot infer topic type for topic {topic} as it is not yet advertised"
                )
            sub = client.subs.get(spelling)
            if sub is None:
                sub = _Subscription(client, topic, spelling, wanted or known)
                client.subs[spelling] = sub
                self._subs.setdefault(topic, set()).add(sub)
            sub.ids[mid] = (throttle, queue_length)
            sub.configure()
            advert = self._adverts.get(topic)
            latched = advert.last if advert is not None and advert.latch else None
            latched = latched or self._latched.get(topic)
        if latched is not None:
            self._deliver_one(sub, latched)

    def _deliver_one(self, sub: _Subscription, body: bytes) -> None:
        sub.offer(b'{"op":"publish","topic":' + json.dumps(sub.spelling).encode()
                  + b',"msg":' + body + b"}")

    async def _op_unsubscribe(self, client: _Client, msg: dict) -> None:
        spelling, mid = _field(msg, "topic", str), msg.get("id")
        with self._lock:
            sub = client.subs.get(spelling)
            if sub is not None:
                if "id" in msg and mid in sub.ids:
                    del sub.ids[mid]
                elif "id" not in msg:
                    sub.ids.clear()  # no id: every subscription to the topic goes
                if sub.ids:
                    sub.configure()
                else:
                    self._drop_subscription(sub)
        if sub is None:
            await self._status(client, "warning", f"unsubscribe {spelling}: not subscribed", mid)

    def _drop_subscription(self, sub: _Subscription) -> None:
        # Under the lock, on the loop thread.
        sub.cancel()
        sub.client.subs.pop(sub.spelling, None)
        subs = self._subs.get(sub.topic)
        if subs is not None:
            subs.discard(sub)
            if not subs:
                del self._subs[sub.topic]

    async def _op_call_service(self, client: _Client, msg: dict) -> None:
        spelling, cid = _field(msg, "service", str), msg.get("id")
        name = resolve_name(spelling)
        args = msg.get("args")
        if args is None or args == []:
            args = {}
        if not isinstance(args, dict):
            raise _ProtocolError(f"{name}: args must be a JSON object of request fields")
        if name in _ROSAPI_TYPES:
            try:
                values = self._rosapi(name, args)
            except (_ProtocolError, ValueError) as exc:
                await self._respond(client, spelling, cid, str(exc), False)
                return
            await self._respond(client, spelling, cid, values, True)
            return
        with self._lock:
            robot = self._services.get(name)
            provider = self._client_services.get(name)
            pool, loop = self._pool, self._loop
        if robot is not None and pool is not None and loop is not None:
            pool.submit(lambda: self._serve_call(loop, client, spelling, cid, robot[1], args))
        elif provider is not None:
            fwd = f"service_request:{name}:{next(self._ids)}"
            self._forwarded[fwd] = (client, cid, spelling, provider)
            await self._send(provider, {"op": "call_service", "id": fwd, "service": name,
                                        "args": args})
        else:
            await self._respond(client, spelling, cid, f"Service {name} does not exist", False)

    def _serve_call(
        self,
        loop: asyncio.AbstractEventLoop,
        client: _Client,
        service: str,
        cid: Any,
        handler: Callable[[dict], dict],
        args: dict,
    ) -> None:
        # Runs on a worker thread.
        try:
            values = handler(args)
            if values is None:
                values = {}
            if not isinstance(values, dict):
                raise TypeError(f"handler returned {type(values).__name__}, not a dict")
            values, ok = to_json_value(values), True
        except Exception as exc:
            LOG.warning("rosbridge peer: service %s failed: %s", service, exc)
            values, ok = f"{type(exc).__name__}: {exc}", False

        def reply() -> None:
            client.spawn(self._respond(client, service, cid, values, ok))

        with contextlib.suppress(RuntimeError):  # the server stopped while the handler ran
            loop.call_soon_threadsafe(reply)

    async def _op_service_response(self, client: _Client, msg: dict) -> None:
        call = self._forwarded.pop(msg.get("id"), None)
        if call is None:
            raise _ProtocolError(f"no pending service call with id {msg.get('id')!r}")
        caller, cid, spelling, _ = call
        await self._respond(caller, spelling, cid, msg.get("values", {}), bool(msg.get("result")))

    async def _op_advertise_service(self, client: _Client, msg: dict) -> None:
        name, srv_type = resolve_name(_field(msg, "service", str)), _field(msg, "type", str)
        with self._lock:
            if name in self._services or name in _ROSAPI_TYPES:
                raise _ProtocolError(f"service {name} is already provided by the robot")
            client.services[name] = srv_type
            self._client_services[name] = client

    async def _op_unadvertise_service(self, client: _Client, msg: dict) -> None:
        name = resolve_name(_field(msg, "service", str))
        with self._lock:
            client.services.pop(name, None)
            if self._client_services.get(name) is client:
                del self._client_services[name]

    _ops: ClassVar[dict[str, Callable[..., Any]]] = {
        "advertise": _op_advertise,
        "unadvertise": _op_unadvertise,
        "publish": _op_publish,
        "subscribe": _op_subscribe,
        "unsubscribe": _op_unsubscribe,
        "call_service": _op_call_service,
        "service_response": _op_service_response,
        "advertise_service": _op_advertise_service,
        "unadvertise_service": _op_unadvertise_service,
        "set_level": _op_set_level,
    }


def _field(msg: dict, key: str, kind: type) -> Any:
    if key not in msg:
        raise _ProtocolError(f"missing field {key!r}")
    value = msg[key]
    if not isinstance(value, kind):
        raise _ProtocolError(f"field {key!r} must be {kind.__name__}, got {value!r:.60}")
    return value


def _non_negative_int(msg: dict, key: str) -> int:
    value = msg.get(key) or 0
    if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
        raise _ProtocolError(f"field {key!r} must be a non-negative integer, got {value!r}")
    return int(value)


def _peer(ws: ServerConnection) -> str:
    try:
        host, port = ws.remote_address[:2]
        return f"{host}:{port}"
    except (TypeError, ValueError):
        return "?"
