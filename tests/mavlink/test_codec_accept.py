"""The codec's `accept` set: only the types a reader uses are unpacked, the rest are checked and
counted (the daemon's receive path)."""

from __future__ import annotations

import pytest

from genex_companion.mavlink.codec import MavCodec, RejectReport

KEY = bytes(range(32))


def _frames(tx: MavCodec) -> tuple[bytes, bytes]:
    """A HEARTBEAT and a GLOBAL_POSITION_INT (a stream PX4 sends unasked)."""
    hb = tx.encode(tx.heartbeat_encode(2, 12, 0, 0, 4))
    gpi = tx.encode(tx.global_position_int_encode(1000, 473977418, 85455939, 500, 3000, 1, 2, 3, 0))
    return hb, gpi


def test_types_outside_accept_are_counted_not_unpacked_and_handed_on_as_bytes():
    # GIVEN a datagram codec that accepts HEARTBEAT only, with a sink for the rest
    kept: list[bytes] = []
    rx = MavCodec(255, 190, datagrams=True, accept=frozenset({"HEARTBEAT"}), on_ignored=kept.append)
    hb, gpi = _frames(MavCodec(1, 1))
    # WHEN a datagram holds both frames
    msgs = rx.decode(gpi + hb)
    # THEN only the HEARTBEAT comes out; the other frame is counted as ignored, not rejected,
    # and its exact bytes reach the sink (the tlog)
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.counters.rx_ignored == 1 and rx.counters.rejected() == 0
    assert kept == [gpi]
    # AND the rate-limited reject report does not call ignored frames rejected input
    assert RejectReport().due(0.0, rx.counters) is None


def test_an_ignored_type_with_a_bad_crc_is_junk_and_cannot_hide_the_frame_behind_it():
    # GIVEN a stream codec accepting HEARTBEAT, and a GLOBAL_POSITION_INT with a broken CRC
    rx = MavCodec(255, 190, accept=frozenset({"HEARTBEAT"}))
    hb, gpi = _frames(MavCodec(1, 1))
    bad = bytearray(gpi)
    bad[-1] ^= 0xFF
    # WHEN it arrives, followed by a good HEARTBEAT
    msgs = rx.decode(bytes(bad) + hb, "peer")
    # THEN the broken frame is junk (not "ignored") and the HEARTBEAT still arrives
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"]
    assert rx.counters.rx_ignored == 0 and rx.counters.rx_bad_data == 1


def test_ignored_types_still_pass_the_signature_check():
    # GIVEN signing on both sides and a receiver that ignores GLOBAL_POSITION_INT
    tx = MavCodec(1, 1, signing_key=KEY, wall_clock=lambda: 1.7e9)
    rx = MavCodec(255, 190, signing_key=KEY, accept=frozenset({"HEARTBEAT"}), datagrams=True,
                  wall_clock=lambda: 1.7e9)  # fmt: skip
    _, gpi = _frames(tx)
    plain = MavCodec(1, 1)
    unsigned = plain.encode(plain.global_position_int_encode(0, 0, 0, 0, 0, 0, 0, 0, 0))
    # WHEN a signed frame of the ignored type, its replay and an unsigned one arrive
    rx.decode(gpi)
    rx.decode(gpi)
    rx.decode(unsigned)
    # THEN the genuine one is ignored, the replay and the unsigned one are refused as before
    c = rx.counters
    assert (c.rx_ignored, c.rx_replayed, c.rx_unsigned_refused) == (1, 1, 1)
    # AND a later genuine HEARTBEAT of the same stream is taken
    hb = tx.encode(tx.heartbeat_encode(2, 12, 0, 0, 4))
    assert [m.get_type() for m in rx.decode(hb)] == ["HEARTBEAT"]


def test_accept_names_are_checked():
    # GIVEN a misspelt type name  THEN the codec refuses it at once, naming it
    with pytest.raises(ValueError, match="unknown MAVLink message types: HEARTBEET"):
        MavCodec(1, 1, accept=frozenset({"HEARTBEET", "ATTITUDE"}))


def test_without_accept_every_known_type_is_unpacked():
    # GIVEN the default codec (the built-in vehicle's, the tests' pair)
    rx = MavCodec(255, 190, datagrams=True)
    hb, gpi = _frames(MavCodec(1, 1))
    # THEN both frames come out as messages and nothing is ignored
    assert [m.get_type() for m in rx.decode(gpi + hb)] == ["GLOBAL_POSITION_INT", "HEARTBEAT"]
    assert rx.counters.rx_ignored == 0
