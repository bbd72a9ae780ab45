"""Download the autopilot's geofence (mission protocol, mission_type FENCE) as keep-out circles.

Sans-I/O: :class:`FenceDownload` is a state machine fed with decoded messages and the time
(``now_s``, monotonic seconds); it returns the encoded bytes to send. The sequence:

    MISSION_REQUEST_LIST(FENCE) -> MISSION_COUNT(n)
    MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT(seq)        for seq = 0 .. n-1
    MISSION_ACK(ACCEPTED)

A request that gets no answer within ``timeout_s`` is sent again, at most ``max_retries`` times;
then the download fails. A MISSION_ACK with an error from the vehicle fails it at once.

Exclusion circles (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 5004: param1 radius m, x/y lat/lon
* 1e7) become :class:`FenceCircle` obstacles. Inclusion circles (5003) and polygons (5001/5002,
param1 = vertex count) are reported as not supported, never dropped silently; the return point
(5000) is not a zone. :func:`download_fence` is the thin asyncio adapter.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.codec import MavCodec, MAVLinkMessage

MAV_MISSION_TYPE_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE  # 1
CMD_RETURN_POINT = mavlink2.MAV_CMD_NAV_FENCE_RETURN_POINT  # 5000
CMD_POLYGON_INCLUSION = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
CMD_POLYGON_EXCLUSION = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION  # 5002
CMD_CIRCLE_INCLUSION = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003
CMD_CIRCLE_EXCLUSION = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION  # 5004


class FenceDownloadError(RuntimeError):
    """The fence could not be downloaded; str() says why (timeout, vehicle error, ...)."""


@dataclass(frozen=True)
class FenceCircle:
    """An exclusion circle of the vehicle's fence: centre (deg), radius_m; seq = item number."""

    seq: int
    lat_deg: float
    lon_deg: float
    radius_m: float


@dataclass(frozen=True)
class FenceContents:
    """The downloaded fence: the exclusion circles, and one line per item not used."""

    circles: tuple[FenceCircle, ...]
    not_supported: tuple[str, ...]
    item_count: int


def _result_name(code: int) -> str:
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry else f"MAV_MISSION_RESULT {code}"


class FenceDownload:
    """One fence download from (target_system, target_component).

    Parameters
    ----------
    codec:
        Our codec: it encodes the requests with our system/component id.
    timeout_s:
        Seconds to wait for each answer before sending the request again.
    max_retries:
        Resends of one request before the download fails.
    """

    def __init__(
        self,
        codec: MavCodec,
        target_system: int,
        target_component: int,
        *,
        timeout_s: float = 1.5,
        max_retries: int = 5,
    ) -> None:
        self.codec = codec
        self.target_system = target_system
        self.target_component = target_component
        self.timeout_s = timeout_s
        self.max_retries = max_retries
        self.state = "idle"  # idle -> count -> items -> done | failed
        self.count = 0
        self.items: dict[int, MAVLinkMessage] = {}
        self.retries_used = 0
        self.error: str | None = None
        self.result: FenceContents | None = None
        self._deadline_s = math.inf
        self._tries = 0

    # --- what the adapter needs -----------------------------------------------------------

    @property
    def finished(self) -> bool:
        return self.state in ("done", "failed")

    @property
    def deadline_s(self) -> float:
        """When poll() must next be called (inf when nothing is pending)."""
        return self._deadline_s

    def start(self, now_s: float) -> list[bytes]:
        """Ask for the fence item count."""
        if self.state != "idle":
            raise RuntimeError("FenceDownload.start() called twice")
        self.state = "count"
        return self._send_pending(now_s, first=True)

    def poll(self, now_s: float) -> list[bytes]:
        """Resend the pending request when its answer is overdue; fail after max_retries."""
        if self.finished or now_s < self._deadline_s:
            return []
        if self._tries > self.max_retries:
            what = "MISSION_COUNT" if self.state == "count" else f"fence item {self._next_seq()}"
            return self._fail(
                f"no {what} from system {self.target_system} after {self._tries} requests "
                f"{self.timeout_s:g} s apart"
            )
        self.retries_used += 1
        return self._send_pending(now_s, first=False)

    def handle(self, msg: MAVLinkMessage, now_s: float) -> list[bytes]:
        """Feed one decoded message (anything: the unrelated ones are ignored)."""
        if self.finished or msg.get_srcSystem() != self.target_system:
            return []
        if msg.get_srcComponent() != self.target_component:
            return []
        kind = msg.get_type()
        if getattr(msg, "mission_type", MAV_MISSION_TYPE_FENCE) != MAV_MISSION_TYPE_FENCE:
            return []  # another plan type's transfer (a GCS downloading the mission)
        if kind == "MISSION_ACK":
            if msg.type != mavlink2.MAV_MISSION_ACCEPTED:
                return self._fail(
                    f"the vehicle refused the fence download: {_result_name(msg.type)}"
                )
            return []
        if kind == "MISSION_COUNT" and self.state == "count":
            self.count = int(msg.count)
            if self.count == 0:
                return self._finish()
            self.state = "items"
            return self._send_pending(now_s, first=True)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.state == "items":
            if msg.seq != self._next_seq():
                return []  # a duplicate after a resend, or out of order: ask again on timeout
            self.items[int(msg.seq)] = msg
            if len(self.items) == self.count:
                return self._finish()
            return self._send_pending(now_s, first=True)
        return []

    # --- internals --------------------------------------------------------------------------

    def _next_seq(self) -> int:
        return len(self.items)

    def _send_pending(self, now_s: float, *, first: bool) -> list[bytes]:
        self._tries = 1 if first else self._tries + 1
        self._deadline_s = now_s + self.timeout_s
        ts, tc = self.target_system, self.target_component
        if self.state == "count":
            msg = self.codec.mission_request_list_encode(ts, tc, MAV_MISSION_TYPE_FENCE)
        else:
            msg = self.codec.mission_request_int_encode(
                ts, tc, self._next_seq(), MAV_MISSION_TYPE_FENCE
            )
        return [self.codec.encode(msg)]

    def _ack(self) -> bytes:
        return self.codec.encode(
            self.codec.mission_ack_encode(
                self.target_system,
                self.target_component,
                mavlink2.MAV_MISSION_ACCEPTED,
                MAV_MISSION_TYPE_FENCE,
            )
        )

    def _finish(self) -> list[bytes]:
        self.state = "done"
        self._deadline_s = math.inf
        self.result = interpret_fence([self.items[k] for k in range(self.count)])
        return [self._ack()]

    def _fail(self, reason: str) -> list[bytes]:
        self.state = "failed"
        self._deadline_s = math.inf
        self.error = reason
        return []


def _position(msg: MAVLinkMessage) -> tuple[float, float]:
    if msg.get_type() == "MISSION_ITEM_INT":
        return msg.x / 1e7, msg.y / 1e7
    return float(msg.x), float(msg.y)


def interpret_fence(items: list[MAVLinkMessage]) -> FenceContents:
    """Fence items (in seq order) -> exclusion circles + a line for each item not used."""
    circles: list[FenceCircle] = []
    skipped: list[str] = []
    seq = 0
    while seq < len(items):
        item = items[seq]
        cmd = item.command
        if cmd == CMD_CIRCLE_EXCLUSION:
            lat, lon = _position(item)
            radius = float(item.param1)
            if not (
                math.isfinite(radius) and radius > 0 and -90 <= lat <= 90 and -180 <= lon <= 180
            ):
                skipped.append(
                    f"fence item {seq}: exclusion circle with an invalid centre "
                    f"({lat}, {lon}) or radius ({radius}): not used"
                )
            else:
                circles.append(FenceCircle(seq, lat, lon, radius))
            seq += 1
        elif cmd == CMD_CIRCLE_INCLUSION:
            lat, lon = _position(item)
            skipped.append(
                f"fence item {seq}: inclusion circle (centre {lat:.7f}, {lon:.7f}, "
                f"radius {item.param1:g} m): keep-in zones are not supported"
            )
            seq += 1
        elif cmd in (CMD_POLYGON_INCLUSION, CMD_POLYGON_EXCLUSION):
            kind = "inclusion" if cmd == CMD_POLYGON_INCLUSION else "exclusion"
            vertices = int(item.param1) if math.isfinite(item.param1) else 0
            vertices = max(1, min(vertices, len(items) - seq))
            skipped.append(
                f"fence items {seq}-{seq + vertices - 1}: {kind} polygon "
                f"({vertices} vertices): polygons are not supported"
            )
            seq += vertices
        elif cmd == CMD_RETURN_POINT:
            seq += 1  # where to go on a breach: not a zone
        else:
            skipped.append(f"fence item {seq}: MAV_CMD {cmd} is not a fence zone: not used")
            seq += 1
    return FenceContents(tuple(circles), tuple(skipped), len(items))


async def download_fence(
    send: Callable[[bytes], None],
    subscribe: Callable[[Callable[[MAVLinkMessage], None]], Callable[[], None]],
    codec: MavCodec,
    target_system: int,
    target_component: int,
    *,
    timeout_s: float = 1.5,
    max_retries: int = 5,
    clock: Callable[[], float] = time.monotonic,
) -> FenceContents:
    """Download the vehicle's fence over a running link; raises FenceDownloadError.

    ``send(bytes)`` writes to the link (e.g. ``Link.send``); ``subscribe(callback)`` registers
    a callback for every decoded message and returns a function that unregisters it (the
    daemon's receive path keeps running; the fence transfer just listens in).
    """
    download = FenceDownload(
        codec, target_system, target_component, timeout_s=timeout_s, max_retries=max_retries
    )
    wake = asyncio.Event()

    def on_message(msg: MAVLinkMessage) -> None:
        for data in download.handle(msg, clock()):
            send(data)
        wake.set()

    unsubscribe = subscribe(on_message)
    try:
        for data in download.start(clock()):
            send(data)
        while not download.finished:
            wake.clear()
            delay_s = max(0.0, download.deadline_s - clock())
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(wake.wait(), timeout=delay_s)
            for data in download.poll(clock()):
                send(data)
    finally:
        unsubscribe()
    if download.error is not None:
        raise FenceDownloadError(download.error)
    assert download.result is not None
    return download.result


async def fetch_fence(
    url: str,
    *,
    system_id: int = 1,
    component_id: int = 191,
    target_system: int = 1,
    target_component: int = 1,
    heartbeat_timeout_s: float = 10.0,
    timeout_s: float = 1.5,
    max_retries: int = 5,
) -> FenceContents:
    """Open ``url``, wait for the autopilot's HEARTBEAT, download its fence and close.

    For tools that own the link (``check --fence-from``, tests); a running daemon uses
    :func:`download_fence` on its own link. Raises FenceDownloadError (also for no heartbeat)
    and OSError / LinkUrlError when the link cannot be opened.
    """
    from genex_companion.mavlink.transport import Link, open_link, parse_url

    codec = MavCodec(system_id, component_id, datagrams=parse_url(url).datagrams)
    opened: list[Link] = []
    listeners: list[Callable[[MAVLinkMessage], None]] = []
    heard = asyncio.Event()

    def on_data(data: bytes, source: object) -> None:
        for msg in codec.decode(data, source):
            if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == target_system:
                heard.set()
                if opened:
                    opened[0].bind_peer(source)  # udpin: answer the autopilot only
            for listener in list(listeners):
                listener(msg)

    def subscribe(callback: Callable[[MAVLinkMessage], None]) -> Callable[[], None]:
        listeners.append(callback)
        return lambda: listeners.remove(callback)

    link = await open_link(url, on_data)
    opened.append(link)
    try:
        # Our own 1 Hz HEARTBEAT (onboard controller) until the autopilot's arrives: a udpout or
        # mavlink-router endpoint learns where we are only once we have sent something.
        heartbeat = codec.heartbeat_encode(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
            mavlink2.MAV_STATE_ACTIVE,
        )  # fmt: skip
        deadline_s = time.monotonic() + heartbeat_timeout_s
        while not heard.is_set():
            if time.monotonic() >= deadline_s:
                raise FenceDownloadError(
                    f"{url}: no HEARTBEAT from system {target_system} within "
                    f"{heartbeat_timeout_s:g} s"
                )
            link.send(codec.encode(heartbeat))
            wait_s = min(1.0, deadline_s - time.monotonic())
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(heard.wait(), timeout=max(0.0, wait_s))
        return await download_fence(
            link.send,
            subscribe,
            codec,
            target_system,
            target_component,
            timeout_s=timeout_s,
            max_retries=max_retries,
        )
    finally:
        link.close()
