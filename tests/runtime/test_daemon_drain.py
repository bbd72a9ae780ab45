"""The daemon reads its UDP link at each tick (tick.receive: tick): every datagram queued since
the previous tick reaches the core, in arrival order, before that tick's Companion.tick; a flood
is bounded per tick and counted, and the ticks go on. A real Daemon on a real socket."""

from __future__ import annotations

import asyncio
import signal
import socket
import time

import pytest

from genex_companion.mavlink import transport
from genex_companion.mavlink.codec import MavCodec
from genex_companion.runtime.daemon import Daemon
from tests.runtime.pair import companion_config, low_mission
from tools.loopback import free_port


def _daemon(receive: str = "tick") -> tuple[Daemon, int]:
    port = free_port()
    cfg = companion_config(tick=dict(receive=receive)).with_overrides(
        url=f"udpin:127.0.0.1:{port}"
    )
    return Daemon(low_mission(), cfg), port


def _record(d: Daemon) -> list[tuple]:
    """Wrap the core: ("tick", t) per tick, ("msg", text, in_tick) per STATUSTEXT handled."""
    events: list[tuple] = []
    tick, handle, drain = d.core.tick, d.core.handle, d._tick
    in_tick = [False]

    def ticked(now_s):
        events.append(("tick", now_s))
        return tick(now_s)

    def handled(msg, now_s):
        if msg.get_type() == "STATUSTEXT":
            events.append(("msg", msg.text, in_tick[0]))
        return handle(msg, now_s)

    def tick_of_daemon(deadline):
        in_tick[0] = True
        try:
            drain(deadline)
        finally:
            in_tick[0] = False

    d.core.tick, d.core.handle, d._tick = ticked, handled, tick_of_daemon
    return events


def _texts(n: int) -> list[bytes]:
    vehicle = MavCodec(1, 1)
    return [vehicle.encode(vehicle.statustext_encode(6, f"m{i}".encode())) for i in range(n)]


async def _run(d: Daemon, scenario) -> None:
    run = asyncio.create_task(d.run())
    try:
        await scenario()
    finally:
        d._on_signal(signal.SIGTERM)  # as the signal handler: the core's stop path
        await asyncio.wait_for(run, 10)


async def _link_up(d: Daemon) -> None:
    for _ in range(200):
        if d.link is not None:
            return
        await asyncio.sleep(0.01)
    raise AssertionError("the daemon's link did not open")


def test_a_burst_between_two_ticks_reaches_the_core_in_order_inside_the_tick():
    d, port = _daemon()
    events = _record(d)
    frames = _texts(40)

    async def scenario():
        await _link_up(d)
        # GIVEN a running daemon WHEN 40 datagrams arrive at once between two ticks
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for f in frames:
            tx.sendto(f, ("127.0.0.1", port))
        tx.close()
        await asyncio.sleep(0.2)

    asyncio.run(_run(d, scenario))
    msgs = [e for e in events if e[0] == "msg"]
    # THEN every one reached the core, in the order sent, each from a tick's drain (no reader
    # woke the process for a datagram)
    assert [m[1] for m in msgs] == [f"m{i}" for i in range(40)]
    assert d.polled and all(m[2] for m in msgs)
    # AND they came in at most two ticks (a tick boundary may fall inside the burst), each
    # handled before that tick's Companion.tick
    drains, current = [], 0
    for e in events[events.index(msgs[0]) :]:
        if e[0] == "msg":
            current += 1
        elif current:
            drains.append(current)
            current = 0
    assert len(drains) <= 2 and sum(drains) == 40


@pytest.mark.skipif(not transport._LINUX, reason="kernel drop counter is Linux only")
def test_a_flood_is_bounded_per_tick_counted_and_the_ticks_go_on():
    d, port = _daemon()
    events = _record(d)
    polls: list[int] = []
    original = transport.Link.poll

    def counted(self, *args, **kwargs):
        n = original(self, *args, **kwargs)
        polls.append(n)
        return n

    sent = 4 * transport.MAX_DATAGRAMS_PER_POLL
    stats = {}

    async def scenario():
        await _link_up(d)
        await asyncio.sleep(0.1)
        # GIVEN a running daemon WHEN a flood of junk datagrams, far more than one tick may
        # read and more than the socket holds, arrives between two ticks
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        start = len(events)
        t0 = time.monotonic()
        for _ in range(sent):
            tx.sendto(b"\x00" * 60, ("127.0.0.1", port))
        tx.close()
        await asyncio.sleep(0.3)
        stats.update(d.link.stats.__dict__, ticks=sum(1 for e in events[start:] if e[0] == "tick"))
        stats["wall_s"] = time.monotonic() - t0

    transport.Link.poll = counted
    try:
        asyncio.run(_run(d, scenario))
    finally:
        transport.Link.poll = original
    # THEN no tick read more than the bound
    assert max(polls) <= transport.MAX_DATAGRAMS_PER_POLL
    # AND every datagram sent was read or counted as dropped by the kernel
    assert sum(polls) + stats["rx_overflow"] == sent
    assert stats["rx_overflow"] > 0
    # AND the ticks went on through the flood (at 50 Hz over the 0.3 s and more: at least half)
    assert stats["ticks"] >= 0.5 * stats["wall_s"] * d.cfg.tick.rate_hz


def test_with_receive_arrival_the_reader_hands_each_datagram_over_at_once():
    d, port = _daemon("arrival")
    events = _record(d)

    async def scenario():
        await _link_up(d)
        # GIVEN a daemon with tick.receive: arrival WHEN datagrams arrive
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for f in _texts(5):
            tx.sendto(f, ("127.0.0.1", port))
        tx.close()
        await asyncio.sleep(0.2)
        assert not d.link.polled

    asyncio.run(_run(d, scenario))
    msgs = [e for e in events if e[0] == "msg"]
    # THEN they reach the core in order from the link's reader, outside any tick
    assert [m[1] for m in msgs] == [f"m{i}" for i in range(5)]
    assert not any(m[2] for m in msgs)


@pytest.mark.skipif(not transport._LINUX, reason="kernel receive times are Linux only")
def test_the_tlog_records_a_frame_at_its_kernel_receive_time_not_at_the_drain(tmp_path):
    from pymavlink import mavutil

    port = free_port()
    cfg = companion_config(tick=dict(receive="tick")).with_overrides(
        url=f"udpin:127.0.0.1:{port}"
    )
    path = tmp_path / "f.tlog"
    d = Daemon(low_mission(), cfg, tlog_path=str(path))
    window = {}

    async def scenario():
        await _link_up(d)
        # GIVEN a running daemon writing a tlog WHEN a STATUSTEXT arrives and the loop is then
        # kept busy for 200 ms (the drain, at the next tick, comes at least that late)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        window["before"] = time.time()
        tx.sendto(_texts(1)[0], ("127.0.0.1", port))
        window["after"] = time.time()
        tx.close()
        time.sleep(0.2)
        await asyncio.sleep(0.1)

    asyncio.run(_run(d, scenario))
    log = mavutil.mavlink_connection(str(path))
    stamps = []
    while (m := log.recv_match(type="STATUSTEXT")) is not None:
        stamps.append(m._timestamp)
    # THEN its record carries the time it reached the socket, not the drain's 200 ms later
    assert len(stamps) == 1
    assert window["before"] - 1e-3 <= stamps[0] <= window["after"] + 1e-3
