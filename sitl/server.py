"""The thin asyncio runner of the built-in vehicle: wall clock, sockets, ground-truth file.

It feeds received bytes to one decoding codec per link (UDP: each datagram parsed on its own;
TCP: one bounded partial frame per client, see `MavCodec`), hands the decoded messages to the
pure `Vehicle`, ticks it every few milliseconds against the event loop's monotonic clock, and
writes what comes out to the links (one encoding codec per link, so sequence numbers and
signing link ids are per link as on a real autopilot). With signing on, every codec shares one
`SigningState`: a signed frame replayed from a new port, or on another link, is refused.
A udpin link answers the last source that sent a valid (with signing: verified) frame, never
a source that only sent junk or refused frames.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from genex_companion.mavlink.codec import CodecCounters, MavCodec, RejectReport, SigningState
from genex_companion.mavlink.transport import Link, open_link

from .vehicle import Out, Vehicle

TICK_S = 0.005
TRUTH_HEADER = "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed\n"
# Always accepted unsigned when signing is on (PX4's list; ArduPilot is similar).
UNSIGNED_ALLOWED = frozenset({0, 109, 246, 247})  # HEARTBEAT, RADIO_STATUS, ADSB, COLLISION


@dataclass(frozen=True)
class LinkSpec:
    url: str
    local_port: int | None = None


class TruthWriter:
    """Ground truth as CSV, flushed at least every 0.2 s so a test can read it while running."""

    def __init__(self, path: str | Path, rate_hz: float = 50.0) -> None:
        self.path = Path(path)
        self.file: TextIO = self.path.open("w", buffering=1 << 16)
        self.file.write(TRUTH_HEADER)
        self.file.flush()
        self.period_s = 1.0 / rate_hz
        self.next_s = -1.0
        self.next_flush_s = 0.0
        self.rows = 0

    def write(self, row: tuple, now_s: float) -> None:
        if now_s < self.next_s:
            return
        # On the rate's grid while on time; after a late tick never two rows closer than half
        # a period (no catch-up bursts).
        self.next_s = max(self.next_s + self.period_s, now_s + 0.5 * self.period_s)
        t, n, e, d, vn, ve, vd, mode, armed = row
        self.file.write(
            f"{t:.3f},{n:.4f},{e:.4f},{d:.4f},{vn:.4f},{ve:.4f},{vd:.4f},{mode},{armed}\n"
        )
        self.rows += 1
        if now_s >= self.next_flush_s:
            self.file.flush()
            self.next_flush_s = now_s + 0.2

    def close(self) -> None:
        if not self.file.closed:
            self.file.flush()
            self.file.close()


class SitlServer:
    """Run one Vehicle on real links until `stop()` (or SIGINT/SIGTERM, or a duration)."""

    def __init__(
        self,
        make_vehicle: Callable[[float, float], Vehicle],
        links: list[LinkSpec],
        *,
        truth: TruthWriter | None = None,
        signing_key: bytes | None = None,
        log: TextIO | None = sys.stderr,
    ) -> None:
        self._make_vehicle = make_vehicle
        self.link_specs = links
        self.truth = truth
        self.signing_key = signing_key
        self.log = log
        self.links: list[Link] = []
        self.tx: list[MavCodec] = []
        self.rx: list[MavCodec] = []
        self.signing = SigningState(signing_key) if signing_key is not None else None
        self._rejects: list[RejectReport] = []  # per link: one log line per 5 s at most
        self.vehicle: Vehicle | None = None
        self._stop = asyncio.Event()
        self.crashes = 0

    def _codec(self, link_id: int, datagrams: bool) -> MavCodec:
        sysid = self.vehicle.system_id if self.vehicle is not None else 1
        return MavCodec(
            sysid, 1, signing=self.signing, link_id=link_id, datagrams=datagrams,
            unsigned_allowed_ids=UNSIGNED_ALLOWED,
        )  # fmt: skip

    def counters(self) -> CodecCounters:
        total = CodecCounters()
        for c in self.rx:
            total.add(c.counters)
        return total

    def stop(self) -> None:
        self._stop.set()

    def _say(self, text: str) -> None:
        if self.log is not None:
            print(f"genex-sitl: {text}", file=self.log, flush=True)

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        now = loop.time()
        self.vehicle = self._make_vehicle(now, time.time() - now)
        for i, spec in enumerate(self.link_specs):
            link = await open_link(
                spec.url,
                lambda data, src, i=i: self._receive(i, data, src),
                lambda reason, i=i: self._say(f"link {i} lost: {reason}"),
                local_port=spec.local_port,
            )
            self.links.append(link)
            self.tx.append(self._codec(i, link.datagrams))
            self.rx.append(self._codec(i, link.datagrams))
            self._rejects.append(RejectReport())
            self.vehicle.add_link(i)
            where = f" from local port {link.local_port}" if spec.url.startswith("udpout") else ""
            if spec.url.startswith(("udpin", "tcpin")):
                where = f" (port {link.local_port})"
            self._say(f"link {i}: {spec.url}{where}")

    def _receive(self, i: int, data: bytes, source: object) -> None:
        vehicle = self.vehicle
        if vehicle is None or i >= len(self.rx):
            return
        now = asyncio.get_running_loop().time()
        msgs = self.rx[i].decode(data, source)
        if (rejected := self._rejects[i].due(now, self.rx[i].counters)) is not None:
            self._say(f"link {i} input rejected: {rejected}")
        if msgs and (self.signing is None or any(m._signed for m in msgs)):
            self.links[i].bind_peer(source)
        for msg in msgs:
            try:
                outs = vehicle.handle(msg, now, i)
            except Exception as exc:  # the vehicle must never die on input; count and go on
                self.crashes += 1
                self._say(f"internal error on {msg.get_type()}: {exc!r}")
                continue
            self._send(outs)

    def _send(self, outs: list[Out]) -> None:
        for out in outs:
            targets = range(len(self.links)) if out.link is None else (out.link,)
            for j in targets:
                if j == out.exclude_link or j >= len(self.links):
                    continue
                data = out.raw if out.raw is not None else self.tx[j].encode(out.msg)
                self.links[j].send(data)

    async def run(self, duration_s: float | None = None) -> None:
        """Tick until stopped; links and the truth file are closed on the way out."""
        loop = asyncio.get_running_loop()
        if self.vehicle is None:
            await self.start()
        assert self.vehicle is not None
        vehicle = self.vehicle
        end = None if duration_s is None else loop.time() + duration_s
        for sig in (signal.SIGINT, signal.SIGTERM):
            # Not possible outside the main thread (tests run the server inside their loop).
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, self.stop)
        try:
            while not self._stop.is_set():
                now = loop.time()
                if end is not None and now >= end:
                    break
                self._send(vehicle.tick(now))
                for event in vehicle.events:
                    self._say(f"t={now - vehicle.boot_s:7.2f}s {event}")
                vehicle.events.clear()
                if self.truth is not None:
                    self.truth.write(vehicle.truth_row(), now)
                await asyncio.sleep(TICK_S)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                    loop.remove_signal_handler(sig)
            for link in self.links:
                link.close()
            if self.truth is not None:
                self.truth.write(vehicle.truth_row(), float("inf"))
                self.truth.close()
            c = self.counters()
            self._say(
                f"stopped: rx {c.rx_messages} msgs, {c.rx_bad_data} bad, "
                f"{c.rx_unknown_id} unknown id, {c.rx_unsigned_refused} unsigned refused, "
                f"{c.rx_bad_signature} bad signature, {c.rx_replayed} replayed, "
                f"{c.rx_stale} stale, {sum(k.stats.rx_foreign for k in self.links)} foreign, "
                f"{vehicle.input_errors} unusable, {self.crashes} internal errors"
            )
