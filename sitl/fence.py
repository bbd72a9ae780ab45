"""The fence over the mission protocol (mission_type FENCE), as the built-in vehicle serves it.

Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT(seq) -> MISSION_ITEM_INT
-> MISSION_ACK. Upload: MISSION_COUNT -> the vehicle requests each item (re-request after 1.5 s,
give up after 5 tries) -> MISSION_ACK. Pure: messages and time in, `Out`s appended.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from .config import FenceCircle
from .outgoing import Out

M = mavlink2
FENCE = M.MAV_MISSION_TYPE_FENCE
# The mission-protocol messages FenceServer.handle takes.
FENCE_MESSAGES = (
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_CLEAR_ALL",
    "MISSION_ACK",
)
MAX_ITEMS = 100
RETRY_S = 1.5
RETRIES = 5
_CIRCLES = (M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION)
_FENCE_COMMANDS = (
    M.MAV_CMD_NAV_FENCE_RETURN_POINT,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    *_CIRCLES,
)


@dataclass
class FenceItem:
    """One stored fence item: command, param1 (radius m or vertex count), lat/lon * 1e7."""

    command: int
    param1: float
    lat_e7: int
    lon_e7: int
    frame: int = M.MAV_FRAME_GLOBAL

    @classmethod
    def circle(cls, c: FenceCircle) -> FenceItem:
        cmd = _CIRCLES[1] if c.inclusion else _CIRCLES[0]
        return cls(cmd, c.radius_m, round(c.lat_deg * 1e7), round(c.lon_deg * 1e7))


@dataclass
class _Upload:
    link: int
    sysid: int
    compid: int
    count: int
    items: list[FenceItem] = field(default_factory=list)
    last_request_s: float = 0.0
    retries: int = 0


def item_error(msg: mavlink2.MAVLink_message) -> int | None:
    """The MAV_MISSION_RESULT refusing an uploaded item, or None when it is usable."""
    if msg.command not in _FENCE_COMMANDS:
        return M.MAV_MISSION_UNSUPPORTED
    if msg.command in _CIRCLES and not (math.isfinite(msg.param1) and msg.param1 > 0):
        return M.MAV_MISSION_INVALID_PARAM1
    scale = 1.0 if msg.get_type() == "MISSION_ITEM" else 1e-7  # float degrees vs int * 1e7
    if not (math.isfinite(msg.x) and -90 <= msg.x * scale <= 90):
        return M.MAV_MISSION_INVALID_PARAM5_X
    if not (math.isfinite(msg.y) and -180 <= msg.y * scale <= 180):
        return M.MAV_MISSION_INVALID_PARAM6_Y
    return None


class FenceServer:
    """The vehicle's stored fence and the mission-protocol exchanges that read and write it."""

    def __init__(self, circles: tuple[FenceCircle, ...] = ()) -> None:
        self.items: list[FenceItem] = [FenceItem.circle(c) for c in circles]
        self.upload: _Upload | None = None

    def circles(self) -> list[FenceCircle]:
        return [
            FenceCircle(it.lat_e7 / 1e7, it.lon_e7 / 1e7, it.param1, it.command == _CIRCLES[1])
            for it in self.items
            if it.command in _CIRCLES
        ]

    @staticmethod
    def _ack(out: list[Out], link: int, sysid: int, compid: int, result: int, mtype: int) -> None:
        out.append(Out(M.MAVLink_mission_ack_message(sysid, compid, result, mtype), link))

    @staticmethod
    def _request(out: list[Out], link: int, sysid: int, compid: int, seq: int) -> None:
        out.append(Out(M.MAVLink_mission_request_int_message(sysid, compid, seq, FENCE), link))

    def handle(self, msg, now_s: float, link: int, out: list[Out]) -> str | None:
        """React to one MISSION_* message; returns an event for the log, if any."""
        kind = msg.get_type()
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "MISSION_REQUEST_LIST":
            count = len(self.items) if msg.mission_type == FENCE else 0  # no missions, no rally
            out.append(
                Out(M.MAVLink_mission_count_message(src, comp, count, msg.mission_type), link)
            )
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):  # answer both with the INT form
            if msg.mission_type != FENCE or not 0 <= msg.seq < len(self.items):
                self._ack(out, link, src, comp, M.MAV_MISSION_INVALID_SEQUENCE, msg.mission_type)
                return None
            it = self.items[msg.seq]
            out.append(
                Out(
                    M.MAVLink_mission_item_int_message(
                        src,
                        comp,
                        msg.seq,
                        it.frame,
                        it.command,
                        0,
                        0,
                        it.param1,
                        0.0,
                        0.0,
                        0.0,
                        it.lat_e7,
                        it.lon_e7,
                        0.0,
                        FENCE,
                    ),
                    link,
                )
            )
        elif kind == "MISSION_COUNT":
            return self._count(msg, now_s, link, out, src, comp)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._item(msg, now_s, link, out, src, comp)
        elif kind == "MISSION_CLEAR_ALL":
            if msg.mission_type == FENCE:
                self.items = []
            self._ack(out, link, src, comp, M.MAV_MISSION_ACCEPTED, msg.mission_type)
            return "fence cleared" if msg.mission_type == FENCE else None
        return None  # MISSION_ACK (end of a download), MISSION_CURRENT, ...: nothing to do

    def _count(self, msg, now_s, link, out, src, comp) -> str | None:
        if msg.mission_type != FENCE:
            self._ack(out, link, src, comp, M.MAV_MISSION_UNSUPPORTED, msg.mission_type)
            return None
        if msg.count == 0:
            self.items, self.upload = [], None
            self._ack(out, link, src, comp, M.MAV_MISSION_ACCEPTED, FENCE)
            return "fence cleared"
        if msg.count > MAX_ITEMS:
            self._ack(out, link, src, comp, M.MAV_MISSION_NO_SPACE, FENCE)
            return None
        self.upload = _Upload(link, src, comp, msg.count, last_request_s=now_s)
        self._request(out, link, src, comp, 0)
        return None

    def _item(self, msg, now_s, link, out, src, comp) -> str | None:
        up = self.upload
        if up is None or msg.mission_type != FENCE:
            self._ack(out, link, src, comp, M.MAV_MISSION_DENIED, msg.mission_type)
            return None
        if msg.seq != len(up.items):
            self._request(out, link, src, comp, len(up.items))  # ask again for the one we need
            return None
        error = item_error(msg)
        if error is not None:
            self.upload = None
            self._ack(out, link, src, comp, error, FENCE)
            return f"fence upload refused: item {msg.seq} ({error})"
        lat_e7, lon_e7 = int(msg.x), int(msg.y)
        if msg.get_type() == "MISSION_ITEM":
            lat_e7, lon_e7 = round(msg.x * 1e7), round(msg.y * 1e7)
        up.items.append(FenceItem(msg.command, float(msg.param1), lat_e7, lon_e7))
        up.last_request_s, up.retries = now_s, 0
        if len(up.items) < up.count:
            self._request(out, link, src, comp, len(up.items))
            return None
        self.items, self.upload = up.items, None
        self._ack(out, link, src, comp, M.MAV_MISSION_ACCEPTED, FENCE)
        return f"fence uploaded: {len(self.items)} items"

    def tick(self, now_s: float, out: list[Out]) -> None:
        """Re-request a missing upload item, or give the upload up."""
        up = self.upload
        if up is None or now_s - up.last_request_s < RETRY_S:
            return
        if up.retries >= RETRIES:
            self.upload = None
            self._ack(out, up.link, up.sysid, up.compid, M.MAV_MISSION_OPERATION_CANCELLED, FENCE)
            return
        up.retries += 1
        up.last_request_s = now_s
        self._request(out, up.link, up.sysid, up.compid, len(up.items))
