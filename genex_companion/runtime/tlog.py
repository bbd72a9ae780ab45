"""`.tlog` recording of the MAVLink traffic (the format MAVProxy writes, MAVExplorer reads).

Each record: an 8-byte big-endian UNIX time in microseconds, then one raw MAVLink packet.
pymavlink's `mavutil.mavlink_connection("x.tlog")` reads it back. Writes are buffered and
flushed about once a second (a crash loses at most that much, the loop never waits on a disk).
"""

from __future__ import annotations

import struct
import time
from pathlib import Path

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append packets with their wall-clock time; `close()` flushes."""

    def __init__(self, path: str | Path, flush_period_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "wb")  # noqa: SIM115 - lives as long as the daemon
        self._flush_period_s = flush_period_s
        self._next_flush = time.monotonic() + flush_period_s
        self.records = 0

    def write(self, packet: bytes, unix_s: float | None = None) -> None:
        """One complete MAVLink packet (sent or received)."""
        if self._f.closed:
            return
        t = time.time() if unix_s is None else unix_s
        self._f.write(_STAMP.pack(int(t * 1e6)) + packet)
        self.records += 1
        now = time.monotonic()
        if now >= self._next_flush:
            self._f.flush()
            self._next_flush = now + self._flush_period_s

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
