"""A minimal socketcand server: a python-can ``virtual`` bus reachable over TCP.

socketcand (linux-can/socketcand) serves CAN buses over a text protocol of ``< … >`` elements.
This server speaks the part of it that python-can's ``socketcand`` client uses, so that a
process can reach a simulated valve living on a virtual bus in another process:

- on connect the server says ``< hi >``;
- the client sends ``< open CHANNEL >``, the server answers ``< ok >`` (``< error … >`` for a
  channel it does not serve);
- the client sends ``< rawmode >``, the server answers ``< ok >``;
- then frames flow both ways: the client sends ``< send ID LEN B0 B1 … >`` (hex; a 3-digit id is
  standard, 8 digits extended), the server sends ``< frame ID SECS.USECS DATA >`` (``DATA`` the
  bytes as one hex string) for every frame on the bus; ``< echo >`` is answered with
  ``< echo >``.

Each client gets its own virtual bus on the channel, so clients see each other's frames and the
node's, never their own, as on a CAN bus. No UDP beacon is sent: python-can's client needs
one only for auto-detection, and host and port are given explicitly here.
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import threading
import time

import can

log = logging.getLogger(__name__)

# python-can's client reads each handshake answer with one recv() and compares it exactly, so a
# frame sent right after "< ok >" may arrive glued to it and fail the handshake. Frames are held
# back until the client has sent something (it is past its handshake then) or for this long.
GATE_S = 0.25
_MAX_ELEMENT = 256  # longer without a '>' is garbage, not a frame


class SocketcandServer:
    """Serves the virtual bus ``virtual_channel`` (under that name) on ``host:port``; port 0
    takes any free port. :meth:`start` returns the port, :meth:`stop` closes everything."""

    def __init__(self, virtual_channel: str, host: str = "127.0.0.1", port: int = 0) -> None:
        if not isinstance(virtual_channel, str) or not virtual_channel \
                or any(c.isspace() or c in "<>" for c in virtual_channel):
            raise ValueError(f"virtual_channel {virtual_channel!r} must be a non-empty name "
                             "without spaces or '<' '>'")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port must be 0-65535, got {port!r}")
        self.channel = virtual_channel
        self.host = host
        self.port = port
        self._listener: socket.socket | None = None
        self._accept_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._clients: list[_Client] = []
        self._lock = threading.Lock()

    def start(self) -> int:
        """Bind, listen and accept in a thread; the bound port."""
        if self._listener is not None:
            raise RuntimeError("SocketcandServer already started")
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, self.port))
            sock.listen()
        except OSError:
            sock.close()
            raise
        self._listener = sock
        self.port = sock.getsockname()[1]
        self._accept_thread = threading.Thread(target=self._accept, daemon=True,
                                               name=f"socketcand :{self.port}")
        self._accept_thread.start()
        return self.port

    def stop(self) -> None:
        """Stop accepting, disconnect every client and release their buses. Idempotent."""
        self._stop.set()
        if self._accept_thread is not None:
            self._accept_thread.join(timeout=1.0)
        if self._listener is not None:
            self._listener.close()
        with self._lock:
            clients, self._clients = self._clients, []
        for client in clients:
            client.close()
            client.join()

    @property
    def clients(self) -> int:
        """How many clients are connected."""
        with self._lock:
            return sum(1 for c in self._clients if not c.closed)

    def _accept(self) -> None:
        assert self._listener is not None
        while not self._stop.is_set():
            # select with a timeout, not a blocking accept(): closing a socket from another
            # thread does not reliably wake a blocked accept().
            ready, _, _ = select.select([self._listener], [], [], 0.1)
            if not ready:
                continue
            try:
                conn, peer = self._listener.accept()
            except OSError:
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client = _Client(conn, f"{peer[0]}:{peer[1]}", self.channel)
            with self._lock:
                self._clients = [c for c in self._clients if not c.closed]
                self._clients.append(client)
            client.start()


class _Client:
    """One connection: a reader thread (handshake, then TCP → bus) and, in raw mode, a
    forwarder thread (bus → TCP)."""

    def __init__(self, conn: socket.socket, peer: str, channel: str) -> None:
        self._conn = conn
        self._peer = peer
        self._channel = channel
        self._bus: can.BusABC | None = None
        self._send_lock = threading.Lock()
        self._close_lock = threading.Lock()
        self._gate = threading.Event()
        self._raw = False
        self.closed = False
        self._reader = threading.Thread(target=self._read, daemon=True,
                                        name=f"socketcand client {peer}")
        self._forwarder: threading.Thread | None = None

    def start(self) -> None:
        self._reader.start()

    def join(self) -> None:
        self._reader.join(timeout=1.0)
        if self._forwarder is not None:
            self._forwarder.join(timeout=1.0)

    def close(self) -> None:
        with self._close_lock:
            if self.closed:
                return
            self.closed = True
        self._gate.set()
        with contextlib.suppress(OSError):  # already gone
            self._conn.shutdown(socket.SHUT_RDWR)  # wakes the reader's recv()
        self._conn.close()

    def _write(self, text: str) -> None:
        with self._send_lock:
            self._conn.sendall(text.encode("ascii"))

    def _read(self) -> None:
        buffer = ""
        try:
            self._write("< hi >")
            while not self.closed:
                chunk = self._conn.recv(4096)
                if not chunk:
                    break
                buffer += chunk.decode("ascii", errors="replace")
                buffer = self._elements(buffer)
        except OSError as exc:
            if not self.closed:
                log.debug("socketcand client %s: %s", self._peer, exc)
        finally:
            self.close()
            if self._forwarder is not None and self._forwarder is not threading.current_thread():
                self._forwarder.join(timeout=1.0)
            if self._bus is not None:
                self._bus.shutdown()

    def _elements(self, buffer: str) -> str:
        """Handle every complete ``< … >`` in ``buffer``; what is left over."""
        while True:
            start = buffer.find("<")
            if start < 0:
                return ""
            end = buffer.find(">", start)
            if end < 0:
                return buffer[start:] if len(buffer) - start <= _MAX_ELEMENT else ""
            self._element(buffer[start + 1:end].split())
            buffer = buffer[end + 1:]

    def _element(self, words: list[str]) -> None:
        if not words:
            return
        command = words[0]
        if command == "send" and self._bus is not None:
            self._send_frame(words)
        elif command == "echo":
            self._write("< echo >")
        elif command == "open" and self._bus is None:
            if len(words) == 2 and words[1] == self._channel:
                self._bus = can.Bus(interface="virtual", channel=self._channel)
                self._write("< ok >")
            else:
                self._write(f"< error unknown bus {' '.join(words[1:])}; this server serves "
                            f"{self._channel} >")
        elif command == "rawmode" and self._bus is not None and not self._raw:
            self._raw = True
            self._write("< ok >")
            self._forwarder = threading.Thread(target=self._forward, daemon=True,
                                               name=f"socketcand forward {self._peer}")
            self._forwarder.start()
        elif self._raw:
            # An "< error >" in raw mode would be read as an error frame and python-can's
            # client cannot parse one without an id: it would raise in its reader. Log only.
            log.warning("socketcand client %s: ignored < %s >", self._peer, " ".join(words))
        else:
            self._write(f"< error unsupported < {' '.join(words)} > before rawmode >")

    def _send_frame(self, words: list[str]) -> None:
        """``< send ID LEN B0 … >`` onto the bus; a malformed one is logged and dropped."""
        try:
            ident, length = words[1], int(words[2], 16)
            data = bytes(int(b, 16) for b in words[3:])
            can_id = int(ident, 16)
            extended = len(ident) > 3
            if length != len(data) or length > 8 or can_id > (0x1FFFFFFF if extended else 0x7FF):
                raise ValueError(f"length {length} with {len(data)} bytes, id {ident}")
        except (IndexError, ValueError) as exc:
            log.warning("socketcand client %s: bad < %s >: %s", self._peer, " ".join(words), exc)
            return
        self._gate.set()  # the client is past its handshake
        assert self._bus is not None
        try:
            self._bus.send(can.Message(arbitration_id=can_id, data=data,
                                       is_extended_id=extended))
        except can.CanError as exc:
            log.warning("socketcand client %s: send on %s: %s", self._peer, self._channel, exc)

    def _forward(self) -> None:
        self._gate.wait(GATE_S)
        bus = self._bus
        assert bus is not None
        while not self.closed:
            try:
                msg = bus.recv(timeout=0.05)
            except can.CanError:
                return
            if msg is None or msg.is_error_frame or msg.is_remote_frame:
                continue  # socketcand's raw frames carry neither
            ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id \
                else f"{msg.arbitration_id:03X}"
            stamp = msg.timestamp or time.time()
            # An empty DATA still needs its field: the client splits on spaces.
            text = f"< frame {ident} {stamp:.6f} {bytes(msg.data).hex().upper()} >"
            try:
                self._write(text)
            except OSError:
                self.close()
                return
