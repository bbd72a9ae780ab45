"""Asyncio byte links for pymavlink/MAVProxy-style connection URLs (no blocking I/O, no threads).

    udpin:HOST:PORT      listen on UDP, answer the bound peer only (PX4 SITL: udpin:127.0.0.1:14540)
    udp:HOST:PORT        alias of udpin
    udpout:HOST:PORT     send to HOST:PORT from an ephemeral (or given) local port
    tcp:HOST:PORT        connect to a TCP server (ArduPilot SITL: tcp:127.0.0.1:5760)
    tcpin:HOST:PORT      serve TCP; talk to every connected client
    serial:DEVICE:BAUD   a serial port in raw mode (serial:/dev/ttyACM0:921600); BAUD optional

A link delivers received bytes to `on_data(data, source)` from the event loop (source names the
peer, so a server can keep one parser per client; on UDP each call is one whole datagram) and
reports loss through `on_lost(reason)`.

Two ways to be woken: by default a link watches its socket and calls `on_data` as bytes arrive
(one wake-up of the process per datagram or chunk). A polled link (`open_link(polled=True)`;
UDP and serial) is never watched: its owner calls `link.poll()`, which reads everything
already queued, without blocking and bounded, and calls `on_data` for each datagram or chunk in
arrival order. The daemon polls at each tick: one wake-up per tick instead of one per datagram.
On Linux a polled UDP link also gives the kernel's receive time of the datagram being delivered
(`link.rx_unix_s`, UNIX s; None elsewhere and on the other kinds).

Peer binding (udpin): nothing is sent until the owner calls `link.bind_peer(source)` with the
source of a frame it trusts (the daemon: the autopilot's HEARTBEAT). From then on replies go to
that address only, and datagrams from any other address are counted (`stats.rx_foreign`) and
ignored, until the peer has been silent for `peer_timeout_s`; only then may another source be
bound. An optional allow-list (addresses or networks) refuses other senders on udpin and tcpin
before anything is parsed (`stats.rx_refused`). A udpout link hears only the address it sends
to.
"""

from __future__ import annotations

import asyncio
import contextlib
import ipaddress
import os
import socket
import struct
import sys
import termios
import tty
from collections.abc import Callable
from dataclasses import dataclass, field

OnData = Callable[[bytes, object], None]
OnLost = Callable[[str], None]

_KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial")
_MAX_BUFFERED_BYTES = 1 << 20  # per stream link, beyond which send() drops (counted)
_MAX_DATAGRAM_BYTES = 65536  # a UDP datagram never exceeds this
_MAX_DATAGRAMS_PER_WAKE = 64  # UDP: read at most this many per reader callback
# A polled link reads at most this many datagrams (or serial chunks) per poll: a flood cannot
# hold up its owner's tick for long; the rest waits in the kernel's buffer (counted in
# rx_backlog) and what does not fit there is dropped by the kernel (counted in rx_overflow).
MAX_DATAGRAMS_PER_POLL = 256
# A polled UDP socket's receive buffer, set whatever the system default (Linux doubles the
# request): ~300 small datagrams, about what one poll reads, so a flood never leaves much more
# than one poll of backlog (what is read stays fresh), while a poll held up for a second loses
# none of the ~155 datagrams/s the built-in PX4-flavored vehicle sends.
_POLLED_RCVBUF_BYTES = 1 << 17
_LINUX = sys.platform.startswith("linux")
# Linux socket options not in Python's socket module: kernel receive timestamps (struct
# timespec in a control message) and the socket's memory counters (the 9th is its drops).
_SO_TIMESTAMPNS = 35
_SO_MEMINFO = 55
_SK_MEMINFO = struct.Struct("9I")
_TIMESPEC = struct.Struct("qq")
_CMSG_SPACE = socket.CMSG_SPACE(_TIMESPEC.size) if hasattr(socket, "CMSG_SPACE") else 0
# A bound udpin peer silent this long may be replaced (the daemon's default link timeout).
PEER_TIMEOUT_S = 3.0


class LinkUrlError(ValueError):
    """A connection URL that cannot be used; the message says what was expected."""


@dataclass(frozen=True)
class Endpoint:
    kind: str  # one of _KINDS
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    @property
    def datagrams(self) -> bool:
        """UDP: each receive is one whole datagram (parse it on its own)."""
        return self.kind in ("udpin", "udpout")

    @property
    def pollable(self) -> bool:
        """open_link(polled=True) gives a link read by poll() (UDP, serial; not TCP)."""
        return self.kind in ("udpin", "udpout", "serial")

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial:{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_url(url: str) -> Endpoint:
    """Parse `udpin:0.0.0.0:14540`, `tcp:127.0.0.1:5760`, `serial:/dev/ttyACM0:921600`, ...

    `udpin://0.0.0.0:14540` (MAVSDK style) is accepted too.
    """
    text = url.strip().replace("://", ":")
    kind, _, rest = text.partition(":")
    kind = {"udp": "udpin"}.get(kind, kind)
    if kind not in _KINDS or not rest:
        raise LinkUrlError(
            f"connection URL {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
            "tcpin:HOST:PORT or serial:DEVICE[:BAUD]"
        )
    if kind == "serial":
        device, sep, baud = rest.rpartition(":")
        if not sep:
            device, baud = rest, "57600"
        elif not baud.isdigit() or int(baud) <= 0:
            raise LinkUrlError(
                f"connection URL {url!r}: expected serial:DEVICE[:BAUD] with BAUD a positive "
                f"whole number, got {baud!r}"
            )
        if not device.startswith("/"):
            raise LinkUrlError(f"connection URL {url!r}: serial device must be an absolute path")
        return Endpoint(kind, device=device, baud=int(baud))
    host, _, port = rest.rpartition(":")
    # Port 0 (an ephemeral port) only makes sense where we listen.
    lowest = 0 if kind in ("udpin", "tcpin") else 1
    if not host or not port.isdigit() or not lowest <= int(port) < 65536:
        raise LinkUrlError(f"connection URL {url!r}: expected {kind}:HOST:PORT with PORT 1-65535")
    if host.startswith("[") != host.endswith("]"):
        raise LinkUrlError(f"connection URL {url!r}: unbalanced brackets in host {host!r}")
    host = host.strip("[]")  # [::1] is the IPv6 loopback
    if not host or any(c.isspace() or c in "[]/" for c in host):
        raise LinkUrlError(f"connection URL {url!r}: {host!r} is not a host name or address")
    return Endpoint(kind, host=host, port=int(port))


class AllowList:
    """Addresses and networks (`127.0.0.1`, `10.0.0.0/24`, `::1`) a listening link accepts."""

    def __init__(self, entries: object) -> None:
        if isinstance(entries, str) or not hasattr(entries, "__iter__"):
            raise LinkUrlError(f"allow-list: expected a list of addresses, got {entries!r}")
        nets = []
        for e in entries:  # type: ignore[attr-defined]
            try:
                nets.append(ipaddress.ip_network(str(e).strip(), strict=False))
            except ValueError:
                raise LinkUrlError(
                    f"allow-list: {e!r} is not an IP address or network (e.g. 10.0.0.0/24)"
                ) from None
        self.networks = tuple(nets)

    def __contains__(self, host: object) -> bool:
        try:
            addr = ipaddress.ip_address(str(host).split("%", 1)[0])
        except ValueError:
            return False
        if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
            addr = addr.ipv4_mapped
        return any(addr in n for n in self.networks)


@dataclass
class LinkStats:
    rx_bytes: int = 0
    tx_bytes: int = 0
    tx_dropped: int = 0  # nothing to send to yet (udpin before a peer is bound), or write failed
    rx_foreign: int = 0  # datagrams from an address other than the peer: ignored
    rx_refused: int = 0  # datagrams or TCP clients from outside the allow-list: ignored
    rx_backlog: int = 0  # polls that stopped at their bound (more may be queued)
    rx_overflow: int = 0  # datagrams the kernel dropped: the socket buffer was full (Linux)


@dataclass(eq=False)
class Link:
    """An open link. `send()` never blocks; `close()` is idempotent."""

    endpoint: Endpoint
    stats: LinkStats = field(default_factory=LinkStats)
    _send: Callable[[bytes], bool] | None = None
    _close: Callable[[], None] | None = None
    closed: bool = False
    local_port: int = 0
    _bind: Callable[[object], bool] | None = None
    _peer: Callable[[], object] | None = None
    _poll: Callable[[int, float | None], int] | None = None
    rx_unix_s: float | None = None  # polled UDP: the kernel's receive time of the datagram

    @property
    def datagrams(self) -> bool:
        return self.endpoint.datagrams

    @property
    def polled(self) -> bool:
        """Its owner reads it with poll(); nothing arrives otherwise."""
        return self._poll is not None

    def poll(self, limit: int = MAX_DATAGRAMS_PER_POLL, budget_s: float | None = None) -> int:
        """A polled link: deliver what is queued to on_data, in arrival order, without
        blocking; stop after `limit` datagrams (serial: reads) or once `budget_s` [s] of wall
        time is spent (the rest stays queued, counted in stats.rx_backlog). Returns how many
        were read (delivered, or refused by the allow-list or peer binding)."""
        if self.closed or self._poll is None:
            return 0
        return self._poll(limit, budget_s)

    @property
    def peer(self) -> object:
        """Where replies go: the bound (udpin) or fixed (udpout) address; None otherwise."""
        return self._peer() if self._peer is not None else None

    def bind_peer(self, source: object) -> bool:
        """udpin: answer `source` only (see the module docstring). True when `source` is the
        peer now; False when another peer is bound and alive. Other kinds: always True."""
        return self._bind(source) if self._bind is not None else True

    def send(self, data: bytes) -> None:
        if self.closed or self._send is None or not self._send(data):
            self.stats.tx_dropped += 1
            return
        self.stats.tx_bytes += len(data)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            if self._close is not None:
                self._close()


class _Udp:
    """A UDP socket watched by the event loop's reader callback, which drains it: every
    datagram already queued is handled in one wake-up (asyncio's datagram transport reads one
    per loop pass, each pass a trip through the selector). A send goes straight to the
    non-blocking socket: a full socket buffer drops the datagram (counted) instead of queueing
    it, since a stale setpoint is worse than a lost one, as on the TCP links."""

    def __init__(
        self,
        link: Link,
        on_data: OnData,
        fixed_peer: tuple | None,
        allow: AllowList | None,
        peer_timeout_s: float,
    ) -> None:
        self.link, self.on_data = link, on_data
        self.peer = fixed_peer
        self.fixed = fixed_peer is not None
        self.allow = allow
        self.peer_timeout_s = peer_timeout_s
        self.peer_heard_s = float("-inf")
        self.sock: socket.socket | None = None
        self._loop = asyncio.get_running_loop()
        self._clock = self._loop.time

    def attach(self, sock: socket.socket, polled: bool = False) -> None:
        sock.setblocking(False)
        self.sock = sock
        self.stamps = False
        if not polled:
            self._loop.add_reader(sock.fileno(), self._readable)
            return
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _POLLED_RCVBUF_BYTES)
        if _LINUX and _CMSG_SPACE:
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self.stamps = True
        self._drops0 = self._kernel_drops()
        self._drops_next_s = float("-inf")

    def _kernel_drops(self) -> int:
        """Datagrams the kernel dropped on this socket so far (Linux SO_MEMINFO), else 0."""
        if not _LINUX or self.sock is None:
            return 0
        try:
            raw = self.sock.getsockopt(socket.SOL_SOCKET, _SO_MEMINFO, _SK_MEMINFO.size)
        except OSError:
            return 0
        return _SK_MEMINFO.unpack(raw)[8]

    def poll(self, limit: int, budget_s: float | None) -> int:
        """Read what is queued, at most `limit` datagrams or `budget_s` [s]; the count read."""
        link = self.link
        n = 0
        stamps = self.stamps
        clock = self._clock
        until = clock() + budget_s if budget_s is not None else float("inf")
        while n < limit and (n == 0 or clock() < until):
            sock = self.sock
            if sock is None or link.closed:
                return n
            try:
                if stamps:
                    data, anc, _flags, addr = sock.recvmsg(_MAX_DATAGRAM_BYTES, _CMSG_SPACE)
                    link.rx_unix_s = None
                    for level, kind, raw in anc:
                        if level == socket.SOL_SOCKET and kind == _SO_TIMESTAMPNS:
                            sec, nsec = _TIMESPEC.unpack(raw)
                            link.rx_unix_s = sec + nsec * 1e-9
                else:
                    data, addr = sock.recvfrom(_MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # reported once (counted): read on after it, within the bound
                self.error_received(exc)
                n += 1
                continue
            n += 1
            self.datagram_received(data, addr)
        else:
            link.stats.rx_backlog += 1  # the bound, not the end of the queue, stopped it
        now = clock()
        if now >= self._drops_next_s or n >= limit:  # a syscall: once a second, or when flooded
            self._drops_next_s = now + 1.0
            link.stats.rx_overflow = self._kernel_drops() - self._drops0
        return n

    def _readable(self) -> None:
        sock = self.sock
        # Bounded: a flood cannot keep the loop (and the tick) from running; the rest is read
        # on the next pass (the socket stays readable).
        for _ in range(_MAX_DATAGRAMS_PER_WAKE):
            if sock is None or self.link.closed:
                return
            try:
                data, addr = sock.recvfrom(_MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self.error_received(exc)
                return
            self.datagram_received(data, addr)
            sock = self.sock

    def _peer_alive(self) -> bool:
        return self._clock() - self.peer_heard_s < self.peer_timeout_s

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        stats = self.link.stats
        if self.allow is not None and addr[0] not in self.allow:
            stats.rx_refused += 1
            return
        if self.fixed:
            if addr[:2] != self.peer[:2]:  # type: ignore[index]
                stats.rx_foreign += 1
                return
        elif addr == self.peer:
            self.peer_heard_s = self._clock()
        elif self.peer is not None and self._peer_alive():
            stats.rx_foreign += 1
            return
        stats.rx_bytes += len(data)
        self.on_data(data, addr)

    def bind(self, source: object) -> bool:
        if self.fixed:
            return True
        if source != self.peer and self.peer is not None and self._peer_alive():
            return False
        self.peer = source  # type: ignore[assignment]
        self.peer_heard_s = self._clock()
        return True

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable while the peer is not up yet: not a lost link for UDP.
        self.link.stats.tx_dropped += 1

    def send(self, data: bytes) -> bool:
        if self.sock is None or self.peer is None or self.link.closed:
            return False
        try:
            self.sock.sendto(data, self.peer)
        except (BlockingIOError, InterruptedError):
            return False  # the socket buffer is full: dropped, never queued
        except OSError as exc:
            self.error_received(exc)
        return True

    def close(self) -> None:
        sock, self.sock = self.sock, None
        if sock is not None:
            with contextlib.suppress(Exception):
                self._loop.remove_reader(sock.fileno())
            sock.close()


async def _udp_socket(host: str, port: int) -> socket.socket:
    """A UDP socket bound to (host, port), as create_datagram_endpoint(local_addr=) binds."""
    loop = asyncio.get_running_loop()
    infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
    error: OSError | None = None
    for family, kind, proto, _, addr in infos:
        sock = socket.socket(family, kind, proto)
        try:
            sock.bind(addr)
            return sock
        except OSError as exc:
            sock.close()
            error = exc
    raise error or OSError(f"cannot bind UDP {host}:{port}")


async def _open_udp(
    ep: Endpoint,
    on_data: OnData,
    local_port: int | None,
    allow: AllowList | None,
    peer_timeout_s: float,
    polled: bool = False,
) -> Link:
    loop = asyncio.get_running_loop()
    link = Link(ep)
    if ep.kind == "udpin":
        proto = _Udp(link, on_data, None, allow, peer_timeout_s)
        sock = await _udp_socket(ep.host, ep.port)
    else:
        # Resolved once, so replies can be matched against the address we send to.
        infos = await loop.getaddrinfo(
            ep.host, ep.port, family=socket.AF_INET, type=socket.SOCK_DGRAM
        )
        proto = _Udp(link, on_data, infos[0][4][:2], None, peer_timeout_s)
        local = "0.0.0.0" if ep.host not in ("127.0.0.1", "localhost") else "127.0.0.1"
        sock = await _udp_socket(local, local_port or 0)
    proto.attach(sock, polled)
    if polled:
        link._poll = proto.poll
    link._send = proto.send
    link._close = proto.close
    link._bind = proto.bind
    link._peer = lambda: proto.peer
    link.local_port = sock.getsockname()[1]
    return link


async def _pump(
    reader: asyncio.StreamReader,
    link: Link,
    on_data: OnData,
    source: object,
    on_eof: Callable[[str], None],
) -> None:
    try:
        while True:
            data = await reader.read(65536)
            if not data:
                on_eof("peer closed the connection")
                return
            link.stats.rx_bytes += len(data)
            on_data(data, source)
    except (ConnectionError, OSError) as exc:
        on_eof(f"connection error: {exc}")
    except Exception as exc:  # a dead reader task must not look like a live link
        on_eof(f"receive handler failed: {exc!r}")


def _writer_send(writer: asyncio.StreamWriter) -> Callable[[bytes], bool]:
    def send(data: bytes) -> bool:
        if writer.is_closing():
            return False
        # A peer that stops reading must not make us buffer forever: drop beyond 1 MiB.
        if writer.transport.get_write_buffer_size() > _MAX_BUFFERED_BYTES:
            return False
        writer.write(data)
        return True

    return send


async def _open_tcp(ep: Endpoint, on_data: OnData, on_lost: OnLost) -> Link:
    reader, writer = await asyncio.open_connection(ep.host, ep.port)
    link = Link(ep)

    def eof(reason: str) -> None:
        if not link.closed:
            link.close()
            on_lost(reason)

    task = asyncio.get_running_loop().create_task(_pump(reader, link, on_data, ep, eof))
    link._send = _writer_send(writer)

    def close() -> None:
        task.cancel()
        writer.close()

    link._close = close
    link.local_port = writer.get_extra_info("sockname")[1]
    return link


async def _open_tcp_server(ep: Endpoint, on_data: OnData, allow: AllowList | None) -> Link:
    link = Link(ep)
    clients: dict[object, asyncio.StreamWriter] = {}
    tasks: set[asyncio.Task] = set()

    async def handle(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = writer.get_extra_info("peername")
        if allow is not None and (not peer or peer[0] not in allow):
            link.stats.rx_refused += 1
            writer.close()
            return
        clients[peer] = writer
        try:
            await _pump(reader, link, on_data, peer, lambda _r: None)
        finally:
            clients.pop(peer, None)
            writer.close()

    def on_client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        t = asyncio.get_running_loop().create_task(handle(reader, writer))
        tasks.add(t)
        t.add_done_callback(tasks.discard)

    server = await asyncio.start_server(on_client, ep.host, ep.port)

    def send(data: bytes) -> bool:
        sent = False
        for w in list(clients.values()):
            sent = _writer_send(w)(data) or sent
        return sent

    def close() -> None:
        server.close()
        for w in clients.values():
            w.close()
        for t in tasks:
            t.cancel()

    link._send, link._close = send, close
    link.local_port = server.sockets[0].getsockname()[1]
    return link


def _baud_constant(baud: int) -> int:
    const = getattr(termios, f"B{baud}", None)
    if const is None:
        raise LinkUrlError(f"serial baud rate {baud} is not supported by this system")
    return const


async def _open_serial(
    ep: Endpoint, on_data: OnData, on_lost: OnLost, polled: bool = False
) -> Link:
    loop = asyncio.get_running_loop()
    speed = _baud_constant(ep.baud)  # before opening: a bad baud must not leak the descriptor
    fd = os.open(ep.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except termios.error:
        pass  # a pty or a USB CDC device ignores line settings; the bytes still flow
    link = Link(ep)
    pending = bytearray()

    def lost(reason: str) -> None:
        if not link.closed:
            link.close()
            on_lost(reason)

    def readable() -> bool:
        """One read; False when nothing more is there (or the device is gone)."""
        try:
            data = os.read(fd, 65536)
        except BlockingIOError:
            return False
        except OSError as exc:  # device unplugged: EIO
            lost(f"serial device error: {exc}")
            return False
        if not data:
            lost("serial device closed")
            return False
        link.stats.rx_bytes += len(data)
        on_data(data, ep.device)
        return True

    def poll(limit: int, budget_s: float | None) -> int:
        n = 0
        until = loop.time() + budget_s if budget_s is not None else float("inf")
        while n < limit and (n == 0 or loop.time() < until):
            if link.closed or not readable():
                return n
            n += 1
        link.stats.rx_backlog += 1
        return n

    def writable() -> None:
        try:
            n = os.write(fd, pending)
        except BlockingIOError:
            return
        except OSError as exc:
            lost(f"serial device error: {exc}")
            return
        del pending[:n]
        if not pending:
            loop.remove_writer(fd)

    def send(data: bytes) -> bool:
        if len(pending) > 1 << 16:  # the port cannot keep up: drop, do not queue stale setpoints
            return False
        if not pending:
            try:
                n = os.write(fd, data)
            except BlockingIOError:
                n = 0
            except OSError as exc:  # unplugged (EIO): a lost link, never an exception to the caller
                lost(f"serial device error: {exc}")
                return False
            data = data[n:]
            if data:
                pending.extend(data)
                loop.add_writer(fd, writable)
        else:
            pending.extend(data)
        return True

    def close() -> None:
        with contextlib.suppress(Exception):
            loop.remove_reader(fd)
            loop.remove_writer(fd)
        with contextlib.suppress(OSError):
            os.close(fd)

    if polled:
        link._poll = poll
    else:
        loop.add_reader(fd, readable)
    link._send, link._close = send, close
    return link


async def open_link(
    url_or_endpoint: str | Endpoint,
    on_data: OnData,
    on_lost: OnLost | None = None,
    *,
    local_port: int | None = None,
    allow: object = None,
    peer_timeout_s: float = PEER_TIMEOUT_S,
    polled: bool = False,
) -> Link:
    """Open a link. Raises LinkUrlError for a bad URL or allow-list and OSError when it cannot
    be opened.

    `local_port` fixes the source port of a `udpout` link (PX4 SITL sends from 14580).
    `allow`: addresses/networks a udpin or tcpin link accepts (None or empty: any).
    `peer_timeout_s`: silence after which a bound udpin peer may be replaced.
    `polled`: UDP and serial links are read only by `link.poll()` (the module docstring); the
    TCP kinds keep their reader (`link.polled` tells which).
    """
    ep = parse_url(url_or_endpoint) if isinstance(url_or_endpoint, str) else url_or_endpoint
    lost = on_lost or (lambda _reason: None)
    allowed = AllowList(allow) if allow else None
    if ep.kind in ("udpin", "udpout"):
        return await _open_udp(ep, on_data, local_port, allowed, peer_timeout_s, polled)
    if ep.kind == "tcp":
        return await _open_tcp(ep, on_data, lost)
    if ep.kind == "tcpin":
        return await _open_tcp_server(ep, on_data, allowed)
    return await _open_serial(ep, on_data, lost, polled)
