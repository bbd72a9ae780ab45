"""Property tests of the codec's framing: junk never costs a valid frame.

Hypothesis builds byte streams and datagrams out of valid frames interleaved with random
bytes, truncated frames, frames with one byte changed, bogus headers (the issue's 10-byte v2
header and 6-byte v1 header) and, with signing, forged frames with far-future timestamps.
Examples and time per example are bounded; the database is off so a run leaves no files.
"""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from genex_companion.mavlink.codec import MAX_FRAME_BYTES, MavCodec, signing_timestamp_now

FUZZ = settings(
    max_examples=150,
    deadline=2000,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
KEY = bytes(range(32))


def _frames(codec: MavCodec, count: int = 12) -> list[bytes]:
    """Valid frames of several types and lengths (sequence numbers make each one unique)."""
    makers = [
        lambda k: codec.heartbeat_encode(2, 12, 0x81, k, 4),
        lambda k: codec.local_position_ned_encode(k * 20, k, -k, -3.0, 0.5, 0.0, math.pi),
        lambda k: codec.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        lambda k: codec.statustext_encode(4, b"fuzz \xfd\xfe %d" % k),
        lambda k: codec.attitude_encode(k, 0.1, -0.2, 3.0, 0, 0, 0),
        lambda k: codec.param_value_encode(b"\xfdPARAM", float(k), 9, 300, k),
    ]
    return [codec.encode(makers[k % len(makers)](k)) for k in range(count)]


PLAIN = _frames(MavCodec(1, 1))


def _pieces(frames: list[bytes]):
    """One piece of a stream: ("ok", frame) or ("bad", bytes that hold no whole frame)."""
    k = st.integers(0, len(frames) - 1)
    junk = st.binary(min_size=1, max_size=60).map(lambda b: ("bad", b))
    starts = st.lists(st.sampled_from([0xFD, 0xFE, 0x00, 0xFF, 0x12]), min_size=1, max_size=20)
    start_heavy = starts.map(lambda b: ("bad", bytes(b)))
    truncated = st.tuples(k, st.integers(1, 300)).map(
        lambda t: ("bad", frames[t[0]][: max(1, min(t[1], len(frames[t[0]]) - 1))])
    )
    corrupted = st.tuples(k, st.integers(0, 300), st.integers(1, 255)).map(
        lambda t: ("bad", _flip(frames[t[0]], t[1], t[2]))
    )
    bogus_v2 = st.binary(min_size=9, max_size=9).map(lambda b: ("bad", b"\xfd" + b))
    bogus_v1 = st.binary(min_size=5, max_size=5).map(lambda b: ("bad", b"\xfe" + b))
    ok = k.map(lambda i: ("ok", frames[i]))
    return st.one_of(ok, ok, junk, start_heavy, truncated, corrupted, bogus_v2, bogus_v1)


def _flip(frame: bytes, pos: int, xor: int) -> bytes:
    b = bytearray(frame)
    b[pos % len(b)] ^= xor
    return bytes(b)


def _assert_in_order(expected: list[bytes], got: list) -> None:
    """Every expected frame came out, in order (junk may, very rarely, be a frame itself)."""
    it = iter(m.get_msgbuf() for m in got)
    missing = [f for f in expected if not any(bytes(g) == f for g in it)]
    assert missing == [], f"{len(missing)} of {len(expected)} valid frames lost"


@FUZZ
@given(
    pieces=st.lists(_pieces(PLAIN), min_size=1, max_size=30),
    cuts=st.lists(st.integers(1, 97), min_size=1, max_size=30),
)
def test_stream_mode_decodes_every_valid_frame_whatever_surrounds_it(pieces, cuts):
    # GIVEN a TCP/serial byte stream of valid frames, junk, truncated and corrupted frames,
    # arriving in reads of arbitrary sizes, and followed by MAX_FRAME_BYTES more bytes
    # (a stream keeps flowing: a bogus header waits at most that long for its "payload")
    stream = b"".join(b for _, b in pieces) + bytes(MAX_FRAME_BYTES)
    rx = MavCodec(255, 190)
    got, pos, c = [], 0, 0
    while pos < len(stream):
        step = cuts[c % len(cuts)]
        got += rx.decode(stream[pos : pos + step], "tcp")
        pos, c = pos + step, c + 1
    # THEN every valid frame was decoded, in order, and the junk was counted
    _assert_in_order([b for kind, b in pieces if kind == "ok"], got)
    if any(kind == "bad" for kind, _ in pieces):
        assert rx.counters.rx_bad_data + rx.counters.rx_unknown_id > 0
    assert rx.sources == 1


@FUZZ
@given(datagrams=st.lists(st.lists(_pieces(PLAIN), min_size=1, max_size=6), max_size=20))
def test_datagram_mode_decodes_every_valid_frame_and_no_datagram_reaches_into_the_next(datagrams):
    # GIVEN UDP datagrams each holding valid frames mixed with junk, a frame cut short at the
    # end being the typical bad datagram
    rx = MavCodec(255, 190, datagrams=True)
    got = []
    for pieces in datagrams:
        # WHEN each is decoded on its own
        got += rx.decode(b"".join(b for _, b in pieces), ("127.0.0.1", 14580))
    # THEN every valid frame of every datagram came out, and no state is kept between them
    _assert_in_order([b for d in datagrams for kind, b in d if kind == "ok"], got)
    assert rx.sources == 0


@FUZZ
@given(
    a=st.lists(_pieces(PLAIN), min_size=1, max_size=12),
    b=st.lists(_pieces(PLAIN), min_size=1, max_size=12),
    cut=st.integers(1, 40),
)
def test_stream_mode_keeps_sources_apart(a, b, cut):
    # GIVEN two TCP clients whose reads interleave, each stream with its own junk
    rx = MavCodec(1, 1)
    sa = b"".join(x for _, x in a) + bytes(MAX_FRAME_BYTES)
    sb = b"".join(x for _, x in b) + bytes(MAX_FRAME_BYTES)
    got_a, got_b = [], []
    for pos in range(0, max(len(sa), len(sb)), cut):
        got_a += rx.decode(sa[pos : pos + cut], "client-a")
        got_b += rx.decode(sb[pos : pos + cut], "client-b")
    # THEN one client's partial junk never eats the other's frames
    _assert_in_order([x for kind, x in a if kind == "ok"], got_a)
    _assert_in_order([x for kind, x in b if kind == "ok"], got_b)


# One fixed wall clock for sender and receiver: frames signed at import are not "stale" when a
# slow run reaches this test minutes later.
NOW_S = 1_800_000_000.0


def _signed_frames() -> tuple[list[bytes], list[bytes]]:
    genuine = MavCodec(1, 1, signing_key=KEY, wall_clock=lambda: NOW_S)
    forger = MavCodec(1, 1, signing_key=bytes(32))  # same ids, wrong key
    far_future = signing_timestamp_now(NOW_S) + 10 * 365 * 86400 * 100_000
    forger.mav.signing.timestamp = far_future
    forged = _frames(forger, 6)
    return _frames(genuine, 40), forged


SIGNED, FORGED = _signed_frames()


@FUZZ
@given(
    order=st.lists(st.tuples(st.booleans(), st.integers(0, len(FORGED) - 1)), max_size=40),
    datagrams=st.booleans(),
)
def test_forged_far_future_frames_never_block_the_genuine_stream(order, datagrams):
    # GIVEN a signing receiver and the genuine sender's frames in order, with forged frames
    # (the same system/component and link id, a wrong key, timestamps ten years ahead) put
    # anywhere between them
    rx = MavCodec(255, 190, signing_key=KEY, datagrams=datagrams, wall_clock=lambda: NOW_S)
    expected, got, g = [], [], 0
    for forged_first, f in order:
        if forged_first:
            got += rx.decode(FORGED[f], "peer")
        if g < len(SIGNED):
            expected.append(SIGNED[g])
            got += rx.decode(SIGNED[g], "peer")
            g += 1
    # THEN every genuine frame is accepted and every forged one refused as a bad signature
    _assert_in_order(expected, got)
    assert len(got) == len(expected)
    assert rx.counters.rx_bad_signature == sum(1 for forged, _ in order if forged)
    assert rx.counters.rx_replayed == rx.counters.rx_stale == 0
