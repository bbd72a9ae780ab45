"""MAVLink codec shared by the companion daemon and the built-in vehicle (no sockets).

Bytes in, messages out; messages in, bytes out. pymavlink's generated `common` dialect packs
and unpacks the payloads; the framing and the signature check are ours:

* Framing that cannot be desynchronised. A datagram codec (UDP) parses each datagram on its
  own: a truncated or corrupt frame never reaches into the next datagram. A stream codec (TCP,
  serial) keeps at most one partial frame (< 280 bytes) per source and, when a candidate frame
  turns out bad, resumes at the next start byte *inside* it, so a bogus header cannot swallow
  the valid frames that follow. Per-source stream state is bounded (`max_sources`, LRU).
* MAVLink 2 signing per the spec, which pymavlink 2.4.50 gets wrong (see `SigningState`).

Junk, bad CRCs, unknown message ids and refused signatures are counted and dropped, never raised.
A codec given `accept` unpacks only those message types: a well-formed frame of another type is
checked (CRC, signature) like any other and then counted as ignored, without building a message
(the daemon reads a dozen of the types an autopilot streams at it).
"""

from __future__ import annotations

import hashlib
import hmac
import operator
import struct
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field, fields

from pymavlink.dialects.v20 import common as mavlink2

MAVLinkMessage = mavlink2.MAVLink_message

# Seconds between the UNIX epoch and the MAVLink signing epoch (2015-01-01 00:00:00 UTC).
_SIGNING_EPOCH_UNIX_S = 1420070400
# Spec: a new signing stream is refused when its timestamp is more than 1 minute (10 us units)
# behind ours.
_STALE_NEW_STREAM = 60 * 100_000
_V1, _V2 = 0xFE, 0xFD
_IFLAG_SIGNED = 0x01
_SIG_LEN = 13  # link id (1) + timestamp (6) + signature (6)
MAX_FRAME_BYTES = 10 + 255 + 2 + _SIG_LEN  # 280
# Defaults for the bounded state, documented in docs/safety.md.
MAX_STREAM_SOURCES = 64  # stream codec: sources with a partial frame kept (LRU beyond)
MAX_SIGNING_STREAMS = 1024  # (link id, system, component) timestamps kept (LRU beyond)


@dataclass
class CodecCounters:
    """What the decoder saw; every rejected frame or junk run lands in exactly one counter."""

    rx_messages: int = 0
    rx_bad_data: int = 0  # runs of junk: bytes between frames, bad CRC, impossible headers
    rx_bad_bytes: int = 0  # bytes in those runs
    rx_unknown_id: int = 0  # well-framed frames with a message id the dialect lacks
    rx_unsigned_refused: int = 0  # signing on and the frame was unsigned (id not allowed)
    rx_bad_signature: int = 0  # signing on and the signature does not match the key
    rx_replayed: int = 0  # good signature, timestamp not newer than the stream's last
    rx_stale: int = 0  # good signature, new stream more than 1 min behind our clock
    rx_ignored: int = 0  # good frames of a type outside `accept` (not unpacked; not rejected)
    tx_messages: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def add(self, other: CodecCounters) -> None:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    def rejected(self) -> int:
        """Everything that arrived and was not handed out as a message."""
        return (
            self.rx_bad_data + self.rx_unknown_id + self.rx_unsigned_refused
            + self.rx_bad_signature + self.rx_replayed + self.rx_stale
        )  # fmt: skip


def signing_timestamp_now(unix_s: float | None = None) -> int:
    """MAVLink signing timestamp: 10 us units since 2015-01-01 UTC."""
    unix_s = time.time() if unix_s is None else unix_s
    return int((unix_s - _SIGNING_EPOCH_UNIX_S) * 100_000)


class SigningState:
    """Incoming signature check and per-stream timestamps, shareable by several codecs.

    pymavlink's `MAVLink.check_signature` stores a frame's timestamp for its stream *before*
    comparing the signature, so one forged frame with a far-future timestamp makes every later
    genuine frame of that stream "old". Here the signature is compared first and only a
    verified frame moves any timestamp. Streams are (link id, system, component) as the spec
    says; the vehicle shares one state over all its links and sources, so a frame replayed
    from a new port or on another link is still a replay.
    """

    def __init__(
        self,
        key: bytes,
        *,
        max_streams: int = MAX_SIGNING_STREAMS,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        if len(key) != 32:
            raise ValueError("MAVLink signing key must be 32 bytes")
        self.key = key
        self.max_streams = max_streams
        self._wall_clock = wall_clock
        self._streams: OrderedDict[tuple[int, int, int], int] = OrderedDict()
        self._highest_seen = 0  # highest verified timestamp (spec: our clock follows it)

    def local_timestamp(self) -> int:
        return max(signing_timestamp_now(self._wall_clock()), self._highest_seen)

    def check(self, frame: bytes | bytearray) -> str | None:
        """None when `frame` (a whole signed v2 frame) is authentic and new, else the counter
        name that refuses it."""
        expected = hashlib.sha256(self.key + bytes(frame[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(frame[-6:])):
            return "rx_bad_signature"
        link_id = frame[-13]
        timestamp = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, frame[5], frame[6])
        last = self._streams.get(key)
        if last is not None:
            # Strictly newer: senders add 1 per frame, so an equal timestamp is a replay.
            if timestamp <= last:
                return "rx_replayed"
        elif timestamp + _STALE_NEW_STREAM < self.local_timestamp():
            return "rx_stale"
        self._streams[key] = timestamp
        self._streams.move_to_end(key)
        while len(self._streams) > self.max_streams:
            self._streams.popitem(last=False)
        self._highest_seen = max(self._highest_seen, timestamp)
        return None


@dataclass
class _Stream:
    pending: bytearray = field(default_factory=bytearray)
    in_junk: bool = False  # the last byte seen was junk (one run, one count)
    quiet_end: int = 0  # bytes before this index lie inside an unknown-id frame, not junk


class MavCodec:
    """Encode and decode MAVLink for one local system/component id on one link.

    Parameters
    ----------
    system_id, component_id:
        Our own MAVLink identity, stamped on every frame we encode.
    signing_key:
        32-byte secret. When set, outgoing frames are signed and incoming frames must carry a
        valid, new signature, except for the message ids in `unsigned_allowed_ids`.
    signing:
        A `SigningState` to share with other codecs (its key is then the signing key).
    link_id:
        Our signing link id (one per link of a system, so each is its own stream).
    datagrams:
        True for UDP: each `decode()` call is one datagram, parsed on its own. False (TCP,
        serial): a byte stream per source, a partial frame carried over to the next call.
    max_sources:
        Stream mode: sources whose partial frame is kept; the least recently heard is dropped.
    wall_clock:
        UNIX seconds, for signing timestamps (tests pass a fixed clock); unused with `signing`.
    accept:
        Message type names (``"HEARTBEAT"``, ...) to unpack; None: all. Frames of other types
        pass the same checks, are counted in ``rx_ignored`` and handed, as bytes, to
        `on_ignored` (the runner's tlog keeps the whole traffic).
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        *,
        signing_key: bytes | None = None,
        signing: SigningState | None = None,
        link_id: int = 0,
        unsigned_allowed_ids: frozenset[int] = frozenset(),
        datagrams: bool = False,
        max_sources: int = MAX_STREAM_SOURCES,
        wall_clock: Callable[[], float] = time.time,
        accept: frozenset[str] | None = None,
        on_ignored: Callable[[bytes], None] | None = None,
    ) -> None:
        self.mav = mavlink2.MAVLink(None, system_id, component_id)
        self._accept_ids: frozenset[int] | None = None
        if accept is not None:
            ids = {cls.msgname: i for i, cls in mavlink2.mavlink_map.items()}
            unknown = sorted(set(accept) - set(ids))
            if unknown:
                raise ValueError(f"unknown MAVLink message types: {', '.join(unknown)}")
            self._accept_ids = frozenset(ids[name] for name in accept)
        self.on_ignored = on_ignored
        # Unpacks payloads only: signatures are checked by `self.signing` before it is called.
        self._unpacker = mavlink2.MAVLink(None, system_id, component_id)
        self.counters = CodecCounters()
        self.datagrams = datagrams
        self.max_sources = max_sources
        self._streams: OrderedDict[Hashable, _Stream] = OrderedDict()
        if signing is None and signing_key is not None:
            signing = SigningState(signing_key, wall_clock=wall_clock)
        self.signing = signing
        if signing is not None:
            self.mav.signing.secret_key = signing.key
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = signing.local_timestamp()
            self.mav.signing.sign_outgoing = True
        self._unsigned_allowed_ids = unsigned_allowed_ids
        self._msgid = 0  # the message being encoded (read by _frame)

    @property
    def system_id(self) -> int:
        return self.mav.srcSystem

    @property
    def component_id(self) -> int:
        return self.mav.srcComponent

    @property
    def signing_enabled(self) -> bool:
        return self.signing is not None

    @property
    def sources(self) -> int:
        """Stream mode: sources with parser state held now (at most `max_sources`)."""
        return len(self._streams)

    # ------------------------------------------------------------------ decode
    def decode(self, data: bytes, source: Hashable = None) -> list[MAVLinkMessage]:
        """Feed bytes received from `source`; return the valid messages they complete.

        Datagram mode: `data` is one whole datagram. Stream mode: `data` continues `source`'s
        byte stream. Rejections are added to `self.counters`.
        """
        if self.datagrams:
            one = self._one_frame(data)
            if one is not None:
                return one
            return self._parse(bytearray(data), _Stream(), final=True)
        stream = self._streams.get(source)
        if stream is None:
            stream = self._streams[source] = _Stream()
            while len(self._streams) > self.max_sources:
                self._streams.popitem(last=False)
        else:
            self._streams.move_to_end(source)
        buf = stream.pending + data if stream.pending else bytearray(data)
        return self._parse(buf, stream, final=False)

    def _one_frame(self, data: bytes) -> list[MAVLinkMessage] | None:
        """The common datagram, handled without the parser: exactly one well-formed MAVLink 2
        frame of a known type, its CRC good. Judged and counted as `_parse` would (signature,
        rx_ignored and the tlog for a type outside `accept`); None leaves anything else (junk,
        a bad CRC, several frames, MAVLink 1) to `_parse`."""
        n = len(data)
        if n < 12 or data[0] != _V2:
            return None
        flags = data[2]
        if flags & ~_IFLAG_SIGNED:
            return None
        sig = _SIG_LEN if flags else 0
        if n != 12 + data[1] + sig:
            return None
        msgid = data[7] | (data[8] << 8) | (data[9] << 16)
        extra = _CRC_EXTRA.get(msgid)
        if extra is None:
            return None
        end = n - 2 - sig
        crc = data[end] | (data[end + 1] << 8)
        if _crc16(data[1:end] + extra) != crc:
            return None
        accept = self._accept_ids
        msg = None
        if accept is None or msgid in accept:
            try:
                msg = _unpack_plain(data, msgid, sig, crc) or self._unpacker.decode(bytearray(data))
            except Exception:  # a payload pymavlink cannot unpack: the parser calls it junk
                return None
        refused, verified = self._judge(data, msgid)
        if refused is not None:
            setattr(self.counters, refused, getattr(self.counters, refused) + 1)
            return []
        if msg is None:
            self.counters.rx_ignored += 1
            if self.on_ignored is not None:
                self.on_ignored(bytes(data))
            return []
        msg._signed = verified
        self.counters.rx_messages += 1
        return [msg]

    def forget(self, source: Hashable) -> None:
        """Drop a source's partial frame (a TCP client that went away)."""
        self._streams.pop(source, None)

    def _junk(self, stream: _Stream, a: int, b: int) -> None:
        """Bytes a..b of the buffer are not part of any frame (those an unknown-id frame
        covers are not junk)."""
        a = max(a, stream.quiet_end)
        if b <= a:
            return
        if not stream.in_junk:
            self.counters.rx_bad_data += 1
            stream.in_junk = True
        self.counters.rx_bad_bytes += b - a

    def _parse(self, buf: bytearray, stream: _Stream, *, final: bool) -> list[MAVLinkMessage]:
        """Split `buf` into frames. `final`: nothing follows (a datagram's end).

        A candidate frame that fails (impossible header, cut short, bad CRC) costs only its
        start byte: parsing resumes at the next start byte inside it, so junk can delay the
        frames behind it (by at most MAX_FRAME_BYTES on a stream) but never swallow them.
        """
        out: list[MAVLinkMessage] = []
        i, n = 0, len(buf)
        stream.pending = bytearray()
        while i < n:
            j = _next_start(buf, i)
            self._junk(stream, i, j)
            if j >= n:
                break
            need = _frame_length(buf, j)
            if need is not None and need and j + need <= n:
                frame = buf[j : j + need]
            elif need is None or (need and not final):
                # Header or frame not complete yet: wait for more of the stream; a datagram
                # ends here, the rest of it is junk.
                if final:
                    self._junk(stream, j, n)
                else:
                    self._keep(stream, buf, j)
                break
            else:
                # Impossible header, or a datagram's frame cut short: resume at the next start
                # byte inside it (a whole frame may sit there).
                self._junk(stream, j, j + 1)
                i = j + 1
                continue
            msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16) if frame[0] == _V2 else frame[5]
            if msgid not in mavlink2.mavlink_map:
                # No CRC_EXTRA to check it against. Its bytes are scanned for frames like junk
                # (a bogus header must not hide the frames behind it), but when the next frame
                # starts right after it (or the datagram ends there) it is counted as a frame
                # of another dialect, not as junk.
                after = j + need
                if after == n and not final:
                    self._keep(stream, buf, j)
                    break
                if after == n or buf[after] in (_V1, _V2):
                    if stream.quiet_end <= j:
                        self.counters.rx_unknown_id += 1
                    stream.in_junk = False
                    stream.quiet_end = max(stream.quiet_end, after)
                else:
                    self._junk(stream, j, j + 1)
                i = j + 1
                continue
            accept = self._accept_ids
            if accept is not None and msgid not in accept:
                msg = None
                if not _crc_ok(frame, msgid):
                    self._junk(stream, j, j + 1)
                    i = j + 1
                    continue
            else:
                try:
                    msg = self._unpacker.decode(frame)
                except Exception:  # bad CRC or a payload pymavlink cannot unpack
                    self._junk(stream, j, j + 1)
                    i = j + 1
                    continue
            stream.in_junk = False
            # A valid frame inside an "unknown-id frame" shows that one was a bogus header:
            # what follows is judged as junk again.
            stream.quiet_end = min(stream.quiet_end, j)
            i = j + need
            refused, verified = self._judge(frame, msgid)
            if refused is not None:
                setattr(self.counters, refused, getattr(self.counters, refused) + 1)
                continue
            if msg is None:
                self.counters.rx_ignored += 1
                if self.on_ignored is not None:
                    self.on_ignored(bytes(frame))
                continue
            msg._signed = verified  # only a signature checked against our key counts
            out.append(msg)
        if not stream.pending:
            stream.quiet_end = 0
        self.counters.rx_messages += len(out)
        return out

    @staticmethod
    def _keep(stream: _Stream, buf: bytearray, j: int) -> None:
        """Carry buf[j:] over to the next read (always < MAX_FRAME_BYTES)."""
        stream.pending = buf[j:]
        stream.quiet_end = max(0, stream.quiet_end - j)

    def _judge(self, frame: bytearray, msgid: int) -> tuple[str | None, bool]:
        """(the counter that refuses the frame or None, whether its signature was verified)."""
        signing = self.signing
        if signing is None:
            return None, False
        if frame[0] == _V2 and frame[2] & _IFLAG_SIGNED:
            refused = signing.check(frame)
            if refused is None:
                return None, True
            # A badly signed frame of an id we would take unsigned is still taken, as unsigned
            # (as pymavlink does); replays and stale frames are not.
            if refused == "rx_bad_signature" and msgid in self._unsigned_allowed_ids:
                return None, False
            return refused, False
        if msgid in self._unsigned_allowed_ids:
            return None, False
        return "rx_unsigned_refused", False

    # ------------------------------------------------------------------ encode
    def encode(self, msg: MAVLinkMessage) -> bytes:
        """Pack a message with our ids, the next sequence number and (signing on) a timestamp
        that follows the wall clock (pymavlink only adds 1 per frame)."""
        if self.signing is not None:
            self.mav.signing.timestamp = max(
                self.mav.signing.timestamp, self.signing.local_timestamp()
            )
        if self.signing is None:
            # pymavlink packs the payload (its field order, arrays, strings); the frame around
            # it is built here without pymavlink's per-frame header and checksum objects
            self._msgid = msg._header.msgId  # (not msg.id: STATUSTEXT has a field "id")
            msg._pack = self._frame  # an instance attribute: msg.pack() calls it
            buf = msg.pack(self.mav)
        else:
            buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.counters.tx_messages += 1
        return buf

    def _frame(self, mav, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
        """An unsigned MAVLink 2 frame around `payload`, byte for byte as pymavlink's
        MAVLink_message._pack builds it (trailing zeros cut, at least one payload byte)."""
        if force_mavlink1:
            raise ValueError("MavCodec encodes MAVLink 2 only")
        body = payload.rstrip(b"\0") or payload[:1]
        msgid = self._msgid
        frame = _HEADER_V2.pack(
            _V2, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
            msgid & 0xFFFF, msgid >> 16,
        ) + body  # fmt: skip
        crc = _crc16(frame[1:] + bytes((crc_extra,)))
        return frame + bytes((crc & 0xFF, crc >> 8))

    def __getattr__(self, name: str) -> Callable[..., MAVLinkMessage]:
        """`codec.heartbeat_encode(...)` etc.: the dialect's message constructors."""
        if name.endswith("_encode"):
            return getattr(self.mav, name)
        raise AttributeError(name)


# Each known type's CRC_EXTRA as the byte appended to the checksummed bytes.
_CRC_EXTRA = {i: bytes((cls.crc_extra,)) for i, cls in mavlink2.mavlink_map.items()}
# magic, length, incompat and compat flags, sequence, system, component, message id (24 bit)
_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_PLAIN: dict[int, tuple] = {}  # filled below, once the helpers exist


def _plain_types() -> dict[int, tuple]:
    """Types whose fields are all single numbers (no arrays, no strings): (class, payload size,
    the wire-to-field order), for `_unpack_plain`."""
    out = {}
    for i, cls in mavlink2.mavlink_map.items():
        if all(n == 1 for n in cls.lengths) and "char" not in cls.fieldtypes:
            out[i] = (cls, cls.unpacker.size, operator.itemgetter(*cls.orders))
    return out


def _unpack_plain(frame: bytes, msgid: int, sig: int, crc: int) -> MAVLinkMessage | None:
    """The message in `frame` (one whole checked MAVLink 2 frame) as pymavlink's decode builds
    it, for a type of numbers only; None for other types (pymavlink decodes those)."""
    plain = _PLAIN.get(msgid)
    if plain is None:
        return None
    cls, size, order = plain
    payload = frame[10 : 10 + frame[1]]
    if len(payload) < size:  # MAVLink 2 cuts trailing zeros
        payload += bytes(size - len(payload))
    fields = order(cls.unpacker.unpack(payload))
    msg = cls(*fields) if len(cls.orders) > 1 else cls(fields)
    buf = bytearray(frame)
    msg._msgbuf = buf
    msg._payload = buf[6 : len(buf) - 2 - sig]  # (sic: from index 6, as pymavlink sets it)
    msg._crc = crc
    msg._header = mavlink2.MAVLink_header(
        msgid, frame[2], frame[3], frame[1], frame[4], frame[5], frame[6]
    )
    return msg


def _crc16_python(buf: bytes) -> int:
    return mavlink2.x25crc(buf).crc


# MAVLink's X.25 checksum (CRC-16/MCRF4XX) of a bytes object: in C when pymavlink has fastcrc.
_crc16 = mavlink2.mcrf4xx or _crc16_python


def _crc_ok(frame: bytearray, msgid: int) -> bool:
    """The frame's checksum (X.25 over the header after the start byte, the payload and the
    type's CRC_EXTRA), as pymavlink's decode checks it, without unpacking the payload."""
    end = len(frame) - 2 - (_SIG_LEN if frame[0] == _V2 and frame[2] & _IFLAG_SIGNED else 0)
    crcbuf = frame[1:end]
    crcbuf.append(mavlink2.mavlink_map[msgid].crc_extra)
    return mavlink2.x25crc(crcbuf).crc == frame[end] | (frame[end + 1] << 8)


def _next_start(buf: bytearray, i: int) -> int:
    """Index of the next 0xFD/0xFE at or after i (len(buf) when none)."""
    if buf[i] in (_V1, _V2):  # the usual case: frames back to back
        return i
    a = buf.find(b"\xfd", i)
    b = buf.find(b"\xfe", i)
    if a < 0:
        return len(buf) if b < 0 else b
    return a if b < 0 else min(a, b)


def _frame_length(buf: bytearray, j: int) -> int | None:
    """Whole length of the frame starting at j; None when its header is not all here yet;
    0 when the header is impossible (unknown incompatibility flags)."""
    if buf[j] == _V1:
        if len(buf) - j < 2:
            return None
        return 6 + buf[j + 1] + 2
    if len(buf) - j < 3:
        return None
    flags = buf[j + 2]
    if flags & ~_IFLAG_SIGNED:
        return 0
    return 10 + buf[j + 1] + 2 + (_SIG_LEN if flags & _IFLAG_SIGNED else 0)


class RejectReport:
    """Rate-limits the caller's log line about rejected input: `due(now_s, counters)` returns
    what was rejected since the last report (counter name -> count), at most once per
    `period_s`, and None when nothing new was rejected or it is too soon."""

    def __init__(self, period_s: float = 5.0) -> None:
        self.period_s = period_s
        self._next_s = float("-inf")
        self._last: dict[str, int] = {}
        self._last_total = 0  # rejected() + rx_bad_bytes at the last report

    def due(self, now_s: float, counters: CodecCounters) -> dict[str, int] | None:
        if now_s < self._next_s:
            return None
        # called for every datagram: nothing new rejected is the common case, and cheap
        total = counters.rejected() + counters.rx_bad_bytes
        if total == self._last_total:
            return None
        self._last_total = total
        now = counters.as_dict()
        delta = {
            k: v - self._last.get(k, 0)
            for k, v in now.items()
            if k not in ("rx_messages", "rx_ignored", "tx_messages") and v != self._last.get(k, 0)
        }
        if not delta:
            return None
        self._last = now
        self._next_s = now_s + self.period_s
        return delta


_PLAIN.update(_plain_types())
