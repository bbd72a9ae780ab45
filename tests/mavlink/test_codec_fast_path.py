"""The codec's cheap paths give the same result as the general ones: a datagram holding one frame
of an ignored type (checked without the parser) and the frame built around an encoded payload
(without pymavlink's per-frame objects)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.codec import MavCodec

KEY = bytes(range(32))
ACCEPT = frozenset({"HEARTBEAT", "LOCAL_POSITION_NED"})


def _streams(tx: MavCodec, k: int) -> list[bytes]:
    """One frame of each kind a PX4 streams at the daemon (accepted and not), values from k."""
    return [
        tx.encode(tx.heartbeat_encode(2, 12, 1, k % 7, 4)),
        tx.encode(tx.local_position_ned_encode(k, 0.5 * k, -1.0, -3.0, 0.1, 0.0, 0.0)),
        tx.encode(tx.global_position_int_encode(k, 473977418, 85455939, 500, 3000, 1, 2, 3, 0)),
        tx.encode(tx.sys_status_encode(1, 1, 1, 300, 12000, -1, 80, 0, 0, 0, 0, 0, 0)),
        tx.encode(tx.system_time_encode(1_700_000_000_000_000 + k, k)),
        tx.encode(tx.statustext_encode(6, b"preflight ok")),
    ]


def _datagram(frames: list[bytes], pick: int, damage: int, at: int) -> bytes:
    """A datagram: one frame, or one damaged (a flipped byte, cut short, junk after, two)."""
    f = frames[pick % len(frames)]
    if damage == 1:
        b = bytearray(f)
        b[at % len(b)] ^= 0x5A
        return bytes(b)
    if damage == 2:
        return f[: max(1, at % len(f))]
    if damage == 3:
        return f + b"\x00junk"
    if damage == 4:
        return f + frames[(pick + 1) % len(frames)]
    return f


def _outcome(rx: MavCodec, datagrams: list[bytes], sink: list[bytes]):
    got = [m.get_msgbuf() for d in datagrams for m in rx.decode(d)]
    counters = rx.counters.as_dict()
    return [bytes(g) for g in got], counters, list(sink)


@settings(max_examples=60, deadline=None)
@given(
    signed=st.booleans(),
    picks=st.lists(
        st.tuples(st.integers(0, 5), st.integers(0, 4), st.integers(0, 400)), min_size=1,
        max_size=12,
    ),
)  # fmt: skip
def test_a_datagram_of_an_ignored_type_is_judged_as_the_parser_judges_it(signed, picks):
    # GIVEN the frames a PX4 streams (signed or not), some damaged, each datagram on its own
    tx = MavCodec(1, 1, signing_key=KEY if signed else None)
    datagrams = [_datagram(_streams(tx, k), p, d, a) for k, (p, d, a) in enumerate(picks)]
    # WHEN a daemon-like codec (accepting two types) decodes them, and a codec accepting every
    # type decodes the same datagrams
    kept: list[bytes] = []
    fast = MavCodec(255, 190, datagrams=True, accept=ACCEPT, on_ignored=kept.append,
                    signing_key=KEY if signed else None)  # fmt: skip
    full = MavCodec(255, 190, datagrams=True, signing_key=KEY if signed else None)
    got, counters, ignored = _outcome(fast, datagrams, kept)
    all_got, all_counters, _ = _outcome(full, datagrams, [])
    # THEN the accepted messages are the same, the frames of other types are exactly the
    # ignored ones (in order, as bytes), and every rejection counter agrees
    ids = {mavlink2.mavlink_map[i].msgname: i for i in mavlink2.mavlink_map}
    accepted = {ids[n] for n in ACCEPT}

    def msgid(frame: bytes) -> int:
        return frame[7] | (frame[8] << 8) | (frame[9] << 16)

    assert got == [f for f in all_got if msgid(f) in accepted]
    assert ignored == [f for f in all_got if msgid(f) not in accepted]
    assert counters["rx_ignored"] == len(ignored)
    assert counters["rx_messages"] + counters["rx_ignored"] == all_counters["rx_messages"]
    for name in ("rx_bad_data", "rx_bad_bytes", "rx_unknown_id", "rx_unsigned_refused",
                 "rx_bad_signature", "rx_replayed", "rx_stale"):  # fmt: skip
        assert counters[name] == all_counters[name], name


@settings(max_examples=60, deadline=None)
@given(
    seq=st.integers(0, 255),
    values=st.lists(
        st.one_of(st.just(0.0), st.floats(-1e4, 1e4, allow_nan=False)), min_size=11, max_size=11
    ),
    mask=st.sampled_from([0, 3072, 3135, 3527, 0xFFFF]),
    text=st.binary(min_size=0, max_size=50).map(lambda b: b.replace(b"\0", b"x")),
)
def test_an_encoded_frame_is_byte_for_byte_pymavlinks(seq, values, mask, text):
    # GIVEN our codec and pymavlink's own packer at the same sequence number
    codec = MavCodec(1, 191)
    ref = mavlink2.MAVLink(None, 1, 191)
    messages = [
        lambda m: m.set_position_target_local_ned_encode(7, 1, 1, 1, mask, *values),
        lambda m: m.heartbeat_encode(18, 8, 0, 0, 4),
        lambda m: m.command_long_encode(1, 1, 176, 0, 1.0, 6.0, *values[:5]),
        lambda m: m.statustext_encode(6, text),  # a string field, and a field named "id"
        lambda m: m.system_time_encode(0, 0),  # a payload of zeros: one byte is kept
    ]
    for build in messages:
        codec.mav.seq = ref.seq = seq
        # WHEN both encode the message
        ours = codec.encode(build(codec))
        theirs = build(ref).pack(ref)
        # THEN the bytes are the same (trailing zeros cut the same way, same checksum), and
        # our decoder reads it back
        assert ours == theirs
        assert MavCodec(2, 1, datagrams=True).decode(ours)[0].get_msgbuf() == ours


@settings(max_examples=40, deadline=None)
@given(seed=st.binary(min_size=300, max_size=300), seq=st.integers(0, 255))
def test_every_type_decodes_to_what_pymavlink_builds(seed, seq):
    # GIVEN for every message type of the dialect a frame with an arbitrary payload (cut of its
    # trailing zeros as senders do) and a good checksum
    rx = MavCodec(2, 1, datagrams=True)
    ref = mavlink2.MAVLink(None, 2, 1)
    for msgid, cls in mavlink2.mavlink_map.items():
        size = cls.unpacker.size
        payload = (seed * 2)[msgid % 50 : msgid % 50 + size].rstrip(b"\0") or b"\0"
        header = bytes((0xFD, len(payload), 0, 0, seq, 1, 1, msgid & 0xFF, (msgid >> 8) & 0xFF,
                        msgid >> 16))  # fmt: skip
        crc = mavlink2.x25crc(header[1:] + payload + bytes((cls.crc_extra,))).crc
        frame = header + payload + bytes((crc & 0xFF, crc >> 8))
        try:
            theirs = ref.decode(bytearray(frame))
        except Exception:
            # THEN a payload pymavlink cannot unpack is junk to us too
            assert rx.decode(frame) == []
            continue
        # WHEN our codec decodes it
        (ours,) = rx.decode(frame)

        # THEN it is the same message: fields, buffers, checksum and header
        def state(m):
            return {k: repr(v) for k, v in vars(m).items() if k not in ("_header", "_signed")}

        assert state(ours) == state(theirs), cls.msgname
        assert vars(ours._header) == vars(theirs._header)
        assert ours._signed is False
