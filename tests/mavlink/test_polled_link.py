"""A polled link (open_link(polled=True)) is read only by poll(): everything queued, in order,
bounded in count and in time; the kernel's receive time and its drops are reported. Real
sockets on loopback, a real pty for serial."""

from __future__ import annotations

import asyncio
import os
import pty
import socket
import sys
import time

import pytest

from genex_companion.mavlink import transport
from genex_companion.mavlink.transport import open_link, parse_url

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux socket options")


def _sender(port: int, payloads: list[bytes]) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for p in payloads:
        s.sendto(p, ("127.0.0.1", port))
    s.close()


async def _settle() -> None:
    """Let loopback deliver and the loop run a few passes (a watched socket would be read)."""
    for _ in range(5):
        await asyncio.sleep(0.01)


def test_queued_datagrams_wait_for_poll_and_then_all_arrive_in_order():
    async def scenario():
        got: list[bytes] = []
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(d), polled=True)
        # GIVEN 40 datagrams queued on a polled link while the event loop runs
        _sender(link.local_port, [f"d{i}".encode() for i in range(40)])
        await _settle()
        before = list(got)
        # WHEN its owner polls once
        n = link.poll()
        after_first = list(got)
        # AND again with nothing queued
        again = link.poll()
        link.close()
        return before, n, after_first, again, link.polled, link.stats

    before, n, got, again, polled, stats = asyncio.run(scenario())
    # THEN nothing was read before the poll (no reader wakes the process per datagram)
    assert polled and before == []
    # AND that one poll delivered all 40, in the order sent; the next one had nothing
    assert n == 40 and got == [f"d{i}".encode() for i in range(40)]
    assert again == 0 and stats.rx_backlog == 0


def test_a_poll_stops_at_its_count_bound_and_the_rest_waits_for_the_next():
    async def scenario():
        got: list[bytes] = []
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(d), polled=True)
        # GIVEN 25 datagrams queued
        _sender(link.local_port, [f"d{i}".encode() for i in range(25)])
        await _settle()
        # WHEN polled with a bound of 10, three times
        counts = [link.poll(10) for _ in range(3)]
        link.close()
        return counts, got, link.stats.rx_backlog

    counts, got, backlog = asyncio.run(scenario())
    # THEN 10, 10 and the last 5 arrive, in order; the two bounded polls are counted
    assert counts == [10, 10, 5]
    assert got == [f"d{i}".encode() for i in range(25)]
    assert backlog == 2


def test_a_poll_stops_once_its_time_budget_is_spent():
    async def scenario():
        got: list[bytes] = []

        def slow(d: bytes, s: object) -> None:  # a handler that takes 4 ms per datagram
            got.append(d)
            time.sleep(0.004)

        link = await open_link("udpin:127.0.0.1:0", slow, polled=True)
        # GIVEN 20 datagrams queued and a handler slower than the budget allows for all
        _sender(link.local_port, [f"d{i}".encode() for i in range(20)])
        await _settle()
        # WHEN polled with a 10 ms budget
        n = link.poll(256, 0.010)
        link.close()
        return n, got, link.stats.rx_backlog

    n, got, backlog = asyncio.run(scenario())
    # THEN it read at most the three that start within 10 ms (each takes >= 4 ms, however
    # loaded the machine), the oldest first, and counted the stop
    assert 1 <= n <= 3 and got == [f"d{i}".encode() for i in range(n)]
    assert backlog == 1


@linux
def test_datagrams_the_kernel_could_not_hold_are_counted_as_overflow():
    async def scenario():
        got: list[bytes] = []
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(d), polled=True)
        sent = 3000
        # GIVEN a flood of 3000 small datagrams between two polls (more than the socket holds)
        _sender(link.local_port, [b"x" * 60] * sent)
        await _settle()
        # WHEN the owner polls until nothing is left
        while link.poll():
            pass
        link.close()
        return sent, len(got), link.stats

    sent, read, stats = asyncio.run(scenario())
    # THEN what was not read is exactly what the kernel dropped, and counted
    assert 0 < read < sent
    assert stats.rx_overflow == sent - read
    # AND the socket held about one poll's bound, not seconds of stale datagrams
    assert read <= 2 * transport.MAX_DATAGRAMS_PER_POLL


@linux
def test_a_polled_udp_link_gives_the_kernel_receive_time_of_each_datagram():
    async def scenario():
        stamps: list[float | None] = []
        link = None

        def on_data(d: bytes, s: object) -> None:
            stamps.append(link.rx_unix_s)

        link = await open_link("udpin:127.0.0.1:0", on_data, polled=True)
        # GIVEN datagrams sent between two wall-clock readings, then left queued for 50 ms
        t0 = time.time()
        _sender(link.local_port, [b"a", b"b"])
        t1 = time.time()
        await asyncio.sleep(0.05)
        # WHEN polled
        link.poll()
        link.close()
        return t0, t1, stamps

    t0, t1, stamps = asyncio.run(scenario())
    # THEN each carries its arrival time (within the send window, not the poll's 50 ms later)
    assert len(stamps) == 2
    assert all(s is not None and t0 - 1e-3 <= s <= t1 + 1e-3 for s in stamps)


def test_a_watched_link_is_not_polled_and_tcp_is_never_polled():
    # GIVEN the URL kinds THEN only UDP and serial can be polled
    assert [parse_url(u).pollable for u in ("udpin:127.0.0.1:1", "udpout:127.0.0.1:1")] == [
        True,
        True,
    ]
    assert parse_url("serial:/dev/ttyACM0").pollable
    assert not parse_url("tcp:127.0.0.1:1").pollable
    assert not parse_url("tcpin:127.0.0.1:0").pollable

    async def scenario():
        got: list[bytes] = []
        # WHEN a UDP link is opened without polled
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(d))
        _sender(link.local_port, [b"x"])
        await _settle()
        polled, n = link.polled, link.poll()
        link.close()
        return polled, n, got

    # THEN its reader delivers on arrival and poll() reads nothing
    assert asyncio.run(scenario()) == (False, 0, [b"x"])


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pty")
def test_a_polled_serial_link_reads_only_when_polled():
    master, slave = pty.openpty()

    async def scenario():
        got: list[bytes] = []
        link = await open_link(
            f"serial:{os.ttyname(slave)}:921600", lambda d, s: got.append(d), polled=True
        )
        # GIVEN bytes written by the device's other end while the loop runs
        os.write(master, b"\xfd" * 100)
        await _settle()
        before = list(got)
        # WHEN polled
        n = link.poll()
        link.close()
        return before, n, b"".join(got)

    try:
        before, n, data = asyncio.run(scenario())
    finally:
        os.close(master)
        os.close(slave)
    # THEN nothing was read before the poll; the poll read all of it
    assert before == [] and n >= 1 and data == b"\xfd" * 100

