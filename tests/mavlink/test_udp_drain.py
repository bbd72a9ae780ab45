"""The UDP link reads every queued datagram in one wake-up of the event loop, in order, but never
so many that a flood keeps the rest of the loop (the tick) waiting. Real sockets on loopback."""

from __future__ import annotations

import asyncio
import socket

from genex_companion.mavlink import transport
from genex_companion.mavlink.transport import open_link


def test_queued_datagrams_arrive_in_order_in_bounded_batches():
    async def scenario():
        loop = asyncio.get_running_loop()
        got: list[bytes] = []
        batches: list[int] = []  # datagrams delivered before other callbacks could run

        open_batch = [False]

        def close_batch(first: int) -> None:
            batches.append(len(got) - first)
            open_batch[0] = False

        def on_data(data: bytes, source: object) -> None:
            if not open_batch[0]:
                open_batch[0] = True
                # runs once the reader callback that delivered this datagram has returned
                loop.call_soon(close_batch, len(got))
            got.append(data)

        link = await open_link("udpin:127.0.0.1:0", on_data)
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        total = 3 * transport._MAX_DATAGRAMS_PER_WAKE + 5
        # GIVEN more datagrams queued on the socket than one wake-up may read
        for i in range(total):
            sender.sendto(f"d{i}".encode(), ("127.0.0.1", link.local_port))
        # WHEN the loop runs
        for _ in range(200):
            await asyncio.sleep(0.005)
            if len(got) == total:
                break
        link.close()
        sender.close()
        return got, batches, total

    got, batches, total = asyncio.run(scenario())
    # THEN every datagram arrived, in the order sent
    assert got == [f"d{i}".encode() for i in range(total)]
    # AND they came in few wake-ups, none of more than the bound: other callbacks ran between
    assert len(batches) < 10
    assert max(batches) == transport._MAX_DATAGRAMS_PER_WAKE
    assert sum(batches) == total


def test_a_closed_udp_link_stops_reading_and_releases_its_socket():
    async def scenario():
        got: list[bytes] = []
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(d))
        port = link.local_port
        # GIVEN a link that is closed
        link.close()
        link.close()  # idempotent
        sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # WHEN a datagram is sent to its old port
        sender.sendto(b"late", ("127.0.0.1", port))
        await asyncio.sleep(0.05)
        # THEN nothing is delivered, and the port can be bound again
        again = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        again.bind(("127.0.0.1", port))
        again.close()
        sender.close()
        link.send(b"x")  # a send on a closed link is counted as dropped, not raised
        return got, link.stats.tx_dropped

    assert asyncio.run(scenario()) == ([], 1)
