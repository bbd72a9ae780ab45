"""MAVLink 2 signing in the shared codec: signature first, then per-stream timestamps."""

from __future__ import annotations

from genex_companion.mavlink.codec import MavCodec, SigningState, signing_timestamp_now

KEY = bytes(range(32))
ARM = (1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


def _arm(codec: MavCodec) -> bytes:
    return codec.encode(codec.command_long_encode(*ARM))


def test_a_forged_far_future_frame_does_not_move_the_stream_timestamp():
    # GIVEN a vehicle that has accepted a genuine companion's frame
    vehicle = MavCodec(1, 1, signing_key=KEY)
    companion = MavCodec(255, 190, signing_key=KEY)
    assert len(vehicle.decode(_arm(companion))) == 1
    # WHEN a frame of the same stream (ids, link id) arrives with a bad signature and a
    # timestamp a year ahead (pymavlink 2.4.50 stores that timestamp before the check)
    forger = MavCodec(255, 190, signing_key=bytes(32))
    forger.mav.signing.timestamp = signing_timestamp_now() + 365 * 86400 * 100_000
    assert vehicle.decode(_arm(forger)) == []
    # THEN it is refused as a bad signature and the genuine companion is still heard
    assert vehicle.counters.rx_bad_signature == 1
    assert [m.get_type() for m in vehicle.decode(_arm(companion))] == ["COMMAND_LONG"]
    assert vehicle.counters.rx_replayed == 0


def test_a_replayed_frame_is_refused_and_counted():
    vehicle = MavCodec(1, 1, signing_key=KEY)
    companion = MavCodec(255, 190, signing_key=KEY)
    frame = _arm(companion)
    # GIVEN a signed ARM accepted once  WHEN the same bytes arrive again
    assert len(vehicle.decode(frame)) == 1
    # THEN refused as a replay; the companion's next frame is fine
    assert vehicle.decode(frame) == []
    assert vehicle.counters.rx_replayed == 1
    assert len(vehicle.decode(_arm(companion))) == 1


def test_codecs_sharing_a_signing_state_refuse_a_replay_from_another_source_or_link():
    # GIVEN the vehicle's two links (one datagram codec each) sharing one SigningState
    shared = SigningState(KEY)
    link0 = MavCodec(1, 1, signing=shared, link_id=0, datagrams=True)
    link1 = MavCodec(1, 1, signing=shared, link_id=1, datagrams=True)
    frame = _arm(MavCodec(255, 190, signing_key=KEY))
    assert len(link0.decode(frame, ("127.0.0.1", 40000))) == 1
    # WHEN the captured frame is replayed from a new port, and on the other link
    assert link0.decode(frame, ("127.0.0.1", 40001)) == []
    assert link1.decode(frame, ("127.0.0.1", 40002)) == []
    # THEN both are replays
    assert link0.counters.rx_replayed == 1 and link1.counters.rx_replayed == 1


def test_timestamps_are_per_system_component_and_link_id():
    vehicle = MavCodec(1, 1, signing_key=KEY)
    ahead = MavCodec(255, 190, signing_key=KEY, link_id=0)
    behind = MavCodec(255, 190, signing_key=KEY, link_id=1)
    ahead.mav.signing.timestamp = signing_timestamp_now() + 10 * 100_000  # 10 s ahead
    # GIVEN stream (link 0, 255, 190) ten seconds ahead of stream (link 1, 255, 190)
    assert len(vehicle.decode(_arm(ahead))) == 1
    # WHEN the link-1 stream sends with its own, older, timestamps  THEN they are accepted
    assert len(vehicle.decode(_arm(behind))) == 1
    other = MavCodec(255, 191, signing_key=KEY)
    assert len(vehicle.decode(_arm(other))) == 1
    assert vehicle.counters.rx_replayed == 0


def test_a_new_stream_more_than_a_minute_old_is_stale():
    # GIVEN a frame signed two minutes ago (a recording)
    now = 1_800_000_000.0
    old = MavCodec(255, 190, signing_key=KEY, wall_clock=lambda: now - 120.0)
    frame = _arm(old)
    vehicle = MavCodec(1, 1, signing_key=KEY, wall_clock=lambda: now)
    # WHEN it reaches a vehicle that has never heard that stream  THEN refused as stale
    assert vehicle.decode(frame) == []
    assert vehicle.counters.rx_stale == 1
    # AND one 30 s old is accepted (the spec's 1 minute)
    recent = MavCodec(255, 190, signing_key=KEY, wall_clock=lambda: now - 30.0)
    assert len(vehicle.decode(_arm(recent))) == 1


def test_outgoing_timestamps_follow_the_wall_clock_and_always_increase():
    t = [1_800_000_000.0]
    tx = MavCodec(1, 1, signing_key=KEY, wall_clock=lambda: t[0])
    rx = MavCodec(255, 190, signing_key=KEY, wall_clock=lambda: t[0])
    first = int.from_bytes(_arm(tx)[-12:-6], "little")
    second = int.from_bytes(_arm(tx)[-12:-6], "little")
    # GIVEN two frames in the same 10 us  THEN strictly increasing timestamps
    assert second == first + 1
    # WHEN an hour passes  THEN the next frame carries the new time (pymavlink alone would
    # add 1 per frame and fall behind a receiver's clock)
    t[0] += 3600.0
    third = int.from_bytes(_arm(tx)[-12:-6], "little")
    assert third == signing_timestamp_now(t[0])
    assert len(rx.decode(_arm(tx))) == 1


def test_unsigned_frames_only_for_the_allowed_ids():
    vehicle = MavCodec(1, 1, signing_key=KEY, unsigned_allowed_ids=frozenset({0}))
    plain = MavCodec(255, 190)
    # GIVEN signing on with HEARTBEAT allowed unsigned
    hb = vehicle.decode(plain.encode(plain.heartbeat_encode(6, 8, 0, 0, 4)))
    # THEN the unsigned HEARTBEAT passes (not marked signed), the unsigned ARM does not
    assert len(hb) == 1 and not hb[0]._signed
    assert vehicle.decode(_arm(plain)) == []
    assert vehicle.counters.rx_unsigned_refused == 1
    signed = vehicle.decode(_arm(MavCodec(255, 190, signing_key=KEY)))
    assert len(signed) == 1 and signed[0]._signed


def test_signing_streams_are_bounded():
    shared = SigningState(KEY, max_streams=8)
    vehicle = MavCodec(1, 1, signing=shared)
    # GIVEN 50 distinct signed streams  THEN at most 8 timestamps are kept
    for comp in range(1, 51):
        assert len(vehicle.decode(_arm(MavCodec(255, comp, signing_key=KEY)))) == 1
    assert len(shared._streams) == 8
