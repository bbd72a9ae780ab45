"""Read a MAVLink telemetry log (.tlog) as written by MAVProxy/pymavlink, without mavutil.

Each record is an 8-byte big-endian UNIX timestamp in microseconds followed by one raw
MAVLink 1 or 2 packet. The recordings in `shared/reference/traces/` put the link in the two
low bits of the timestamp (0 vehicle->companion, 1 companion->vehicle, 2 vehicle->GCS,
3 GCS->vehicle).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

VEHICLE_TO_COMPANION, COMPANION_TO_VEHICLE, VEHICLE_TO_GCS, GCS_TO_VEHICLE = 0, 1, 2, 3


@dataclass(frozen=True)
class Record:
    t_s: float  # UNIX seconds
    link: int
    msg: mavlink2.MAVLink_message
    raw: bytes


class TlogError(ValueError):
    pass


def _packet_length(data: bytes, i: int) -> int:
    stx = data[i]
    if stx == 0xFD:
        signed = data[i + 2] & 0x01
        return 10 + data[i + 1] + 2 + (13 if signed else 0)
    if stx == 0xFE:
        return 6 + data[i + 1] + 2
    raise TlogError(f"offset {i}: expected a MAVLink start byte, got 0x{stx:02x}")


def parse_tlog(data: bytes) -> list[Record]:
    """All records, in file order; packets that do not decode are skipped."""
    parsers: dict[int, mavlink2.MAVLink] = {}
    out: list[Record] = []
    i = 0
    while i + 9 <= len(data):
        (stamp,) = struct.unpack(">Q", data[i : i + 8])
        i += 8
        n = _packet_length(data, i)
        raw = data[i : i + n]
        i += n
        link = stamp & 3
        mav = parsers.get(link)
        if mav is None:
            mav = parsers[link] = mavlink2.MAVLink(None)
            mav.robust_parsing = True
        for msg in mav.parse_buffer(raw) or []:
            if msg.get_type() != "BAD_DATA":
                out.append(Record(stamp / 1e6, link, msg, bytes(raw)))
    return out


def read_tlog(path: str | Path) -> list[Record]:
    return parse_tlog(Path(path).read_bytes())
