"""Who a link answers: udpin binds to one peer, an allow-list refuses others, udpout hears only
its destination. Real sockets on loopback."""

from __future__ import annotations

import asyncio
import socket

import pytest

from genex_companion.mavlink.transport import AllowList, LinkUrlError, open_link
from genex_companion.runtime.config import ConfigError, parse_config


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _recv(s: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(s.recv(65536))
        except BlockingIOError:
            return out


async def _settle() -> None:
    await asyncio.sleep(0.05)


def test_udpin_answers_only_the_bound_peer_and_ignores_others_while_it_is_alive():
    async def scenario():
        got: list[tuple[bytes, object]] = []
        link = await open_link(
            "udpin:127.0.0.1:0", lambda d, s: got.append((d, s)), peer_timeout_s=0.3
        )
        port = link.local_port
        autopilot, intruder = _sock(), _sock()
        # GIVEN an intruder that speaks first, and nothing bound yet
        intruder.sendto(b"junk", ("127.0.0.1", port))
        await _settle()
        link.send(b"reply-0")
        # WHEN the owner binds the autopilot's address (its HEARTBEAT came from there)
        autopilot.sendto(b"hb", ("127.0.0.1", port))
        await _settle()
        assert link.bind_peer(got[-1][1])
        intruder.sendto(b"junk", ("127.0.0.1", port))
        await _settle()
        link.send(b"reply-1")
        # AND the intruder tries to take over while the autopilot is alive
        refused = link.bind_peer(intruder.getsockname())
        await _settle()
        result = (got, _recv(autopilot), _recv(intruder), refused, link.stats, link.peer)
        link.close()
        autopilot.close()
        intruder.close()
        return result

    got, at_autopilot, at_intruder, refused, stats, peer = asyncio.run(scenario())
    # THEN nothing went out before the bind, replies go to the autopilot only, the intruder's
    # datagram after the bind was not delivered, and the takeover was refused
    assert at_autopilot == [b"reply-1"] and at_intruder == []
    assert [d for d, _ in got] == [b"junk", b"hb"]
    assert stats.tx_dropped == 1 and stats.rx_foreign == 1
    assert refused is False and peer[1] != 0


def test_udpin_may_rebind_once_the_peer_has_been_silent_for_the_timeout():
    async def scenario():
        got: list[object] = []
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(s),
                               peer_timeout_s=0.2)  # fmt: skip
        old, new = _sock(), _sock()
        old.sendto(b"a", ("127.0.0.1", link.local_port))
        await _settle()
        link.bind_peer(got[-1])
        # GIVEN a bound autopilot that goes silent (restarted on a new port)
        await asyncio.sleep(0.3)
        new.sendto(b"b", ("127.0.0.1", link.local_port))
        await _settle()
        # WHEN its new address is bound  THEN replies go there
        ok = link.bind_peer(got[-1])
        link.send(b"reply")
        await _settle()
        result = ok, _recv(new), _recv(old)
        link.close()
        old.close()
        new.close()
        return result

    ok, at_new, at_old = asyncio.run(scenario())
    assert ok and at_new == [b"reply"] and at_old == []


def test_allow_list_refuses_other_senders_before_parsing():
    async def scenario():
        got: list[bytes] = []
        link = await open_link("udpin:127.0.0.1:0", lambda d, s: got.append(d),
                               allow=["10.0.0.0/8"])  # fmt: skip
        s = _sock()
        # GIVEN an allow-list without loopback  WHEN a loopback process sends
        s.sendto(b"x", ("127.0.0.1", link.local_port))
        await _settle()
        result = got, link.stats.rx_refused
        link.close()
        s.close()
        return result

    got, refused = asyncio.run(scenario())
    # THEN it is counted and never delivered
    assert got == [] and refused == 1


def test_udpout_hears_only_the_address_it_sends_to():
    async def scenario():
        peer, other = _sock(), _sock()
        got: list[bytes] = []
        link = await open_link(f"udpout:127.0.0.1:{peer.getsockname()[1]}",
                               lambda d, s: got.append(d))  # fmt: skip
        link.send(b"hello")
        await _settle()
        _, addr = peer.recvfrom(100)
        # GIVEN a udpout link  WHEN its destination and a stranger both send to its port
        peer.sendto(b"from-peer", addr)
        other.sendto(b"from-other", addr)
        await _settle()
        result = got, link.stats.rx_foreign
        link.close()
        peer.close()
        other.close()
        return result

    got, foreign = asyncio.run(scenario())
    # THEN only the destination's datagram is delivered
    assert got == [b"from-peer"] and foreign == 1


def test_allow_list_entries_are_validated():
    assert "127.0.0.1" in AllowList(["127.0.0.0/8"])
    assert "::ffff:10.1.2.3" in AllowList(["10.1.2.0/24"])
    assert "10.1.3.1" not in AllowList(["10.1.2.0/24"])
    with pytest.raises(LinkUrlError, match="not an IP address"):
        AllowList(["10.0.0.0/33"])
    with pytest.raises(LinkUrlError, match="list of addresses"):
        AllowList("10.0.0.1")


@pytest.mark.parametrize("value", ["127.0.0.1", ["localhost"], ["1.2.3.4/40"], [None], 5])
def test_config_allow_from_must_be_a_list_of_addresses(value):
    # GIVEN connection.allow_from that is not a list of IP addresses/networks
    # THEN one line naming the field
    with pytest.raises(ConfigError, match=r"connection\.allow_from: expected a list of IP"):
        parse_config({"connection": {"allow_from": value}})


def test_config_allow_from_accepts_addresses_and_networks():
    cfg = parse_config({"connection": {"allow_from": ["127.0.0.1", "192.168.1.0/24"]}})
    assert cfg.connection.allow_from == ("127.0.0.1", "192.168.1.0/24")
    # the default listens on loopback only (PX4 SITL and mavlink-router send to 127.0.0.1)
    assert parse_config({}).connection.url == "udpin:127.0.0.1:14540"
