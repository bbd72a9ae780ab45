"""MAVLink 2 codec shared by the companion daemon and the built-in vehicle (no I/O).

A thin wrapper around pymavlink's generated `common` dialect: bytes in, messages out;
messages in, bytes out. Junk, bad CRCs, unknown message ids and (with signing on)
unsigned frames are counted and dropped, never raised.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

MAVLinkMessage = mavlink2.MAVLink_message

# Seconds between the UNIX epoch and the MAVLink signing epoch (2015-01-01 00:00:00 UTC).
_SIGNING_EPOCH_UNIX_S = 1420070400


@dataclass
class CodecCounters:
    """What the decoder saw; every rejected frame lands in exactly one counter."""

    rx_messages: int = 0
    rx_bad_data: int = 0  # junk bytes, bad CRC, malformed headers
    rx_unknown_id: int = 0  # well-formed frames with a message id the dialect lacks
    rx_unsigned_refused: int = 0  # signing on and the frame was unsigned or badly signed
    tx_messages: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


def signing_timestamp_now(unix_s: float | None = None) -> int:
    """MAVLink signing timestamp: 10 us units since 2015-01-01 UTC."""
    unix_s = time.time() if unix_s is None else unix_s
    return int((unix_s - _SIGNING_EPOCH_UNIX_S) * 100_000)


class MavCodec:
    """Encode and decode MAVLink 2 for one local system/component id.

    Parameters
    ----------
    system_id, component_id:
        Our own MAVLink identity, stamped on every frame we encode.
    signing_key:
        32-byte secret. When set, outgoing frames are signed and incoming unsigned frames are
        refused except for the message ids in `unsigned_allowed_ids`.
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        *,
        signing_key: bytes | None = None,
        link_id: int = 0,
        unsigned_allowed_ids: frozenset[int] = frozenset(),
    ) -> None:
        self.mav = mavlink2.MAVLink(None, system_id, component_id)
        self.mav.robust_parsing = True
        self.counters = CodecCounters()
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ValueError("MAVLink signing key must be 32 bytes")
            self.mav.signing.secret_key = signing_key
            self.mav.signing.link_id = link_id
            self.mav.signing.timestamp = signing_timestamp_now()
            self.mav.signing.sign_outgoing = True
            self.mav.signing.allow_unsigned_callback = self._allow_unsigned
        self._unsigned_allowed_ids = unsigned_allowed_ids

    @property
    def system_id(self) -> int:
        return self.mav.srcSystem

    @property
    def component_id(self) -> int:
        return self.mav.srcComponent

    @property
    def signing_enabled(self) -> bool:
        return self.mav.signing.secret_key is not None

    def _allow_unsigned(self, _mav: object, msg_id: int) -> bool:
        # A refusal comes back from parse_buffer as BAD_DATA "Invalid signature" (counted there).
        return msg_id in self._unsigned_allowed_ids

    def decode(self, data: bytes) -> list[MAVLinkMessage]:
        """Feed received bytes; return the complete, valid messages they finish."""
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises on a few malformed inputs even when robust
            self.counters.rx_bad_data += 1
            return []
        good: list[MAVLinkMessage] = []
        for msg in msgs:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                if getattr(msg, "reason", "") == "Invalid signature":
                    self.counters.rx_unsigned_refused += 1
                else:
                    self.counters.rx_bad_data += 1
            elif kind.startswith("UNKNOWN_"):
                self.counters.rx_unknown_id += 1
            else:
                good.append(msg)
        self.counters.rx_messages += len(good)
        return good

    def encode(self, msg: MAVLinkMessage) -> bytes:
        """Pack a message with our ids and the next sequence number."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.counters.tx_messages += 1
        return buf

    def __getattr__(self, name: str) -> Callable[..., MAVLinkMessage]:
        """`codec.heartbeat_encode(...)` etc.: the dialect's message constructors."""
        if name.endswith("_encode"):
            return getattr(self.mav, name)
        raise AttributeError(name)
