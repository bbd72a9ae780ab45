"""The shared codec and the asyncio links, over real loopback sockets and a real pty."""

from __future__ import annotations

import asyncio
import os
import random

import pytest

from genex_companion.mavlink.codec import MavCodec
from genex_companion.mavlink.transport import LinkUrlError, open_link, parse_url


def _heartbeat(codec: MavCodec) -> bytes:
    return codec.encode(codec.heartbeat_encode(18, 8, 0, 0, 4))


@pytest.mark.parametrize(
    ("url", "kind", "where"),
    [
        ("udpin:0.0.0.0:14540", "udpin", 14540),
        ("udp:127.0.0.1:14550", "udpin", 14550),
        ("udpin://0.0.0.0:14540", "udpin", 14540),
        ("tcp:127.0.0.1:5760", "tcp", 5760),
        ("serial:/dev/ttyACM0:921600", "serial", 921600),
        ("serial:/dev/ttyAMA0", "serial", 57600),
        ("udpin:[::1]:14540", "udpin", 14540),
    ],
)
def test_parse_url_accepts_the_usual_forms(url, kind, where):
    # GIVEN a MAVProxy-style URL  WHEN parsed  THEN kind and port/baud are as written
    ep = parse_url(url)
    assert ep.kind == kind
    assert where in (ep.port, ep.baud)


@pytest.mark.parametrize(
    "url",
    [
        "",
        "udpin",
        "http:x:1",
        "tcp:host",
        "udpout:h:0",
        "serial:tty0",
        "serial:/dev/ttyACM0:abc",
        "udpin:[::1:5",
        "tcp: :5760",
    ],
)
def test_parse_url_rejects_bad_urls_with_a_clear_message(url):
    with pytest.raises(LinkUrlError, match="connection URL"):
        parse_url(url)


def test_codec_counts_and_drops_junk_and_bad_crc():
    # GIVEN a valid frame surrounded by junk and a frame with a broken CRC
    tx, rx = MavCodec(1, 1), MavCodec(255, 190)
    good = _heartbeat(tx)
    bad = bytearray(_heartbeat(tx))
    bad[-1] ^= 0xFF
    # WHEN decoded
    msgs = rx.decode(b"\x01\x02junk" + good + bytes(bad) + good)
    # THEN the two good frames come out and both bad pieces are counted
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    assert rx.counters.rx_bad_data == 2


def test_codec_with_signing_refuses_unsigned_and_wrongly_signed_frames():
    key = bytes(range(32))
    vehicle = MavCodec(1, 1, signing_key=key)
    signed = MavCodec(2, 191, signing_key=key)
    unsigned = MavCodec(2, 191)
    wrong = MavCodec(2, 191, signing_key=bytes(32))
    cmd = (1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert len(vehicle.decode(signed.encode(signed.command_long_encode(*cmd)))) == 1
    assert vehicle.decode(unsigned.encode(unsigned.command_long_encode(*cmd))) == []
    assert vehicle.decode(wrong.encode(wrong.command_long_encode(*cmd))) == []
    assert vehicle.counters.rx_unsigned_refused == 1
    assert vehicle.counters.rx_bad_signature == 1


def test_codec_survives_random_bytes():
    rng = random.Random(20250713)
    rx = MavCodec(1, 1)
    for _ in range(300):
        rx.decode(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))))
    tx = MavCodec(2, 1)
    # after a flood of junk a valid frame (sent twice: the first may be swallowed) gets through
    out = rx.decode(b"\x00" * 300 + _heartbeat(tx) + _heartbeat(tx))
    assert out and out[-1].get_type() == "HEARTBEAT"
    assert rx.counters.rx_bad_data > 0


async def _roundtrip(server_url: str, client_url_fmt: str) -> tuple[list[str], list[str]]:
    got_server: list[bytes] = []
    got_client: list[bytes] = []
    def at_server(data: bytes, source: object) -> None:
        got_server.append(data)
        server.bind_peer(source)  # udpin answers only a bound peer

    server = await open_link(server_url, at_server)
    client = await open_link(
        client_url_fmt.format(port=server.local_port), lambda d, _s: got_client.append(d)
    )
    tx, rx = MavCodec(1, 1), MavCodec(2, 1)
    for _ in range(50):
        client.send(_heartbeat(tx))
        await asyncio.sleep(0.01)
        if got_server:
            break
    server.send(_heartbeat(tx))
    for _ in range(50):
        await asyncio.sleep(0.01)
        if got_client:
            break
    client.close()
    server.close()
    return (
        [m.get_type() for m in rx.decode(b"".join(got_server))],
        [m.get_type() for m in MavCodec(3, 1).decode(b"".join(got_client))],
    )


@pytest.mark.parametrize(
    ("server", "client"),
    [
        ("udpin:127.0.0.1:0", "udpout:127.0.0.1:{port}"),
        ("tcpin:127.0.0.1:0", "tcp:127.0.0.1:{port}"),
    ],
)
def test_links_carry_frames_both_ways_over_loopback(server, client):
    # GIVEN a listening link and a client link  WHEN each sends a heartbeat
    at_server, at_client = asyncio.run(_roundtrip(server, client))
    # THEN each direction delivers it intact
    assert "HEARTBEAT" in at_server and "HEARTBEAT" in at_client


def test_tcp_client_reports_a_lost_link():
    async def scenario() -> str:
        lost: list[str] = []
        server = await open_link("tcpin:127.0.0.1:0", lambda d, s: None)
        client = await open_link(
            f"tcp:127.0.0.1:{server.local_port}", lambda d, s: None, lost.append
        )
        await asyncio.sleep(0.05)
        server.close()  # the vehicle goes away
        for _ in range(100):
            await asyncio.sleep(0.01)
            if lost:
                break
        client.close()
        return lost[0] if lost else ""

    # GIVEN a TCP client link  WHEN the server goes away  THEN on_lost says so
    reason = asyncio.run(scenario())
    assert "closed" in reason or "error" in reason


def test_serial_link_over_a_real_pty():
    async def scenario() -> list[str]:
        master, slave = os.openpty()
        got: list[bytes] = []
        link = await open_link(f"serial:{os.ttyname(slave)}:921600", lambda d, _s: got.append(d))
        tx, rx = MavCodec(1, 1), MavCodec(2, 1)
        os.write(master, _heartbeat(tx))
        link.send(_heartbeat(tx))
        for _ in range(100):
            await asyncio.sleep(0.01)
            if got:
                break
        echoed = os.read(master, 1024)
        link.close()
        os.close(master)
        os.close(slave)
        return [m.get_type() for m in rx.decode(b"".join(got) + echoed)]

    assert asyncio.run(scenario()).count("HEARTBEAT") == 2


def test_serial_device_unplugged_while_sending_is_a_lost_link_not_an_exception():
    async def scenario() -> tuple[list[str], int, bool]:
        master, slave = os.openpty()
        lost: list[str] = []
        url = f"serial:{os.ttyname(slave)}:921600"
        link = await open_link(url, lambda d, _s: None, lost.append)
        # GIVEN an open serial link  WHEN the device goes away (the pty master closes)
        os.close(master)
        # THEN sending neither raises nor blocks: the link reports the loss and counts drops
        for _ in range(3):
            link.send(b"x" * 100)
        await asyncio.sleep(0.02)
        link.close()
        os.close(slave)
        return lost, link.stats.tx_dropped, link.closed

    lost, dropped, closed = asyncio.run(scenario())
    assert lost and ("error" in lost[0] or "closed" in lost[0])
    assert dropped >= 1 and closed


def test_serial_bad_baud_is_refused_without_leaking_a_descriptor():
    async def scenario() -> None:
        await open_link("serial:/dev/null:12345", lambda d, _s: None)

    # GIVEN the open descriptors  WHEN a serial URL has a baud rate the system lacks
    before = len(os.listdir("/proc/self/fd"))
    with pytest.raises(LinkUrlError, match="baud rate 12345"):
        asyncio.run(scenario())
    # THEN a clear error and no descriptor left open
    assert len(os.listdir("/proc/self/fd")) == before


def test_tcp_receive_handler_failure_is_reported_as_a_lost_link():
    async def scenario() -> tuple[list[str], bool]:
        lost: list[str] = []
        server = await open_link("tcpin:127.0.0.1:0", lambda d, s: None)

        def broken(_data: bytes, _src: object) -> None:
            raise RuntimeError("handler bug")

        client = await open_link(f"tcp:127.0.0.1:{server.local_port}", broken, lost.append)
        await asyncio.sleep(0.05)
        # GIVEN a TCP client whose receive handler raises  WHEN bytes arrive
        server.send(b"\xfd" * 10)
        for _ in range(100):
            await asyncio.sleep(0.01)
            if lost:
                break
        server.close()
        client.close()
        return lost, client.closed

    # THEN the link says it is lost (and why) instead of going silently deaf
    lost, closed = asyncio.run(scenario())
    assert lost and "handler bug" in lost[0] and closed


def test_stream_state_is_bounded_per_source():
    # GIVEN a stream codec holding half a frame for each of 1000 TCP clients
    rx = MavCodec(1, 1, max_sources=16)
    half = _heartbeat(MavCodec(2, 1))[:7]
    for k in range(1000):
        rx.decode(half, ("127.0.0.1", 20000 + k))
    # THEN it keeps the 16 most recent; a client's frame split over two reads still decodes
    assert rx.sources == 16
    frame = _heartbeat(MavCodec(2, 1))
    assert rx.decode(frame[:5], "late") == []
    assert [m.get_type() for m in rx.decode(frame[5:], "late")] == ["HEARTBEAT"]


def test_reject_report_is_rate_limited_and_says_what_was_rejected():
    from genex_companion.mavlink.codec import RejectReport

    rx, report = MavCodec(1, 1, datagrams=True), RejectReport(period_s=5.0)
    # GIVEN junk arriving every 10 ms for 12 s
    lines = []
    for k in range(1200):
        rx.decode(b"\xfe\x1c\x00\x01\x01\x20")
        if (r := report.due(k * 0.01, rx.counters)) is not None:
            lines.append(r)
    # THEN at most one report per 5 s, each with the counts since the previous one
    assert len(lines) == 3
    assert lines[1] == {"rx_bad_data": 500, "rx_bad_bytes": 3000}
    # AND nothing is lost between reports; no news, no line
    rest = report.due(100.0, rx.counters)
    assert rest is not None
    assert sum(r["rx_bad_data"] for r in [*lines, rest]) == 1200
    assert report.due(200.0, rx.counters) is None
