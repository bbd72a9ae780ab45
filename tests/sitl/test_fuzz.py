"""Junk, malformed and hostile-but-valid frames at the vehicle: counted and dropped, no crash.

In memory with a fixed seed and a bounded number of frames; `test_loopback.py` repeats a short
version over a real socket against the real process.
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator.mavcrc import x25crc

from genex_companion.mavlink.autopilot import Autopilot
from tests.sitl.harness import Pair

M = mavlink2
# Messages the vehicle handles, fuzzed more often than the rest of the dialect.
HANDLED = [
    M.MAVLink_command_long_message, M.MAVLink_command_int_message,
    M.MAVLink_set_position_target_local_ned_message, M.MAVLink_param_request_read_message,
    M.MAVLink_param_set_message, M.MAVLink_param_request_list_message,
    M.MAVLink_mission_count_message, M.MAVLink_mission_item_int_message,
    M.MAVLink_mission_request_int_message, M.MAVLink_mission_request_list_message,
    M.MAVLink_mission_clear_all_message, M.MAVLink_mission_item_message,
    M.MAVLink_request_data_stream_message, M.MAVLink_heartbeat_message,
    M.MAVLink_ping_message, M.MAVLink_timesync_message,
]  # fmt: skip
_INT = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767),
        "uint16_t": (0, 65535), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
        "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1)}  # fmt: skip
_FLOATS = [0.0, -0.0, 1.0, -1.0, 1e38, -1e38, math.inf, -math.inf, math.nan, 21196.0, 148.0]


def _value(rng: random.Random, ftype: str):
    if ftype in ("float", "double"):
        return rng.choice(_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e4, 1e4)
    lo, hi = _INT[ftype]
    return rng.choice([lo, hi, 0, 1, rng.randint(lo, hi)])


def random_message(rng: random.Random) -> mavlink2.MAVLink_message:
    """A valid-CRC message of a random type with random (often extreme) field values."""
    cls = rng.choice(HANDLED) if rng.random() < 0.7 else rng.choice(list(M.mavlink_map.values()))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = lengths[name]
        if ftype == "char":
            args.append(
                bytes(rng.choice(b"ABCGUID_TIMEOUT\x00\xff") for _ in range(rng.randint(0, n)))
            )
        elif n:
            args.append([_value(rng, ftype) for _ in range(n)])
        else:
            args.append(_value(rng, ftype))
    msg = cls(*args)
    if cls in (M.MAVLink_command_long_message, M.MAVLink_command_int_message):
        msg.target_system = msg.target_component = 1
        msg.command = rng.choice([400, 176, 22, 21, 20, 511, 512, 520, 410, msg.command])
    return msg


def mutate(rng: random.Random, frame: bytes) -> bytes:
    b = bytearray(frame)
    op = rng.randrange(4)
    if op == 0 and b:
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif op == 1:
        b = b[: rng.randrange(len(b) + 1)]
    elif op == 2:
        b[1:2] = bytes([rng.randrange(256)])  # wrong length byte
    else:
        b += bytes(rng.randrange(256) for _ in range(rng.randrange(20)))
    return bytes(b)


@pytest.mark.parametrize("ap", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_fuzzed_frames_never_crash_the_vehicle_and_are_counted(ap):
    # GIVEN a flying vehicle (so setpoints, modes and failsafes are all live)
    rng = random.Random(20250713)
    p = Pair(ap)
    p.airborne(4.0)
    # WHEN 3000 random valid messages, 1500 mutated frames and 300 junk blobs arrive
    for i in range(4800):
        if i < 3000:
            p.send_bytes(p.c.encode(random_message(rng)))
        elif i < 4500:
            p.send_bytes(mutate(rng, p.c.encode(random_message(rng))))
        else:
            p.send_bytes(bytes(rng.randrange(256) for _ in range(rng.randint(2, 273))))
        if i % 50 == 0:
            p.run(0.02)
    p.run(1.0)
    # THEN nothing raised, no handler choked on a field value, the junk was counted,
    # and the vehicle still answers
    assert p.vehicle.input_errors == 0, p.vehicle.events
    c = p.rx[0].counters
    assert c.rx_bad_data > 100 and c.rx_messages > 2000
    p.send_bytes(bytes(300))  # flush whatever partial frame the parser holds
    name = b"GUID_TIMEOUT" if ap is Autopilot.ARDUPILOT else b"COM_OF_LOSS_T"
    back = p.send(p.c.param_request_read_encode(1, 1, name, -1))
    assert back and back[0].get_type() == "PARAM_VALUE"
    assert p.received("HEARTBEAT", since=p.t - 1.0)
    # AND no setpoint with a non-finite value was ever obeyed
    b = p.body
    assert all(math.isfinite(x) for x in (b.north_m, b.east_m, b.down_m, b.vn_m_s, b.ve_m_s))


def _v2(
    msgid: int, payload: bytes, crc_extra: int, *, incompat: int = 0, sig: bytes = b""
) -> bytes:
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), incompat, 0, 0, 255, 190,
                      msgid & 0xFFFF, msgid >> 16)  # fmt: skip
    crc = x25crc(hdr[1:] + payload)
    crc.accumulate(bytes([crc_extra]))
    return hdr + payload + struct.pack("<H", crc.crc) + sig


def test_the_traces_malformed_frames_get_the_traces_responses():
    p = Pair(Autopilot.ARDUPILOT)
    p.run(1.5)
    c = p.c
    arm = c.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    # CRC inverted: HEARTBEAT and an ARM command are dropped (stays disarmed, no ACK)
    for msg in (c.heartbeat_encode(6, 8, 0, 0, 4), arm):
        f = bytearray(c.encode(msg))
        f[-2] ^= 0xFF
        f[-1] ^= 0xFF
        p.send_bytes(bytes(f))
    assert not p.vehicle.armed and not p.received("COMMAND_ACK")
    assert p.rx[0].counters.rx_bad_data == 2
    # Unknown message id 60001 with a 20-byte payload: ignored, counted as unknown
    p.send_bytes(_v2(60001, bytes(20), 0))
    assert p.rx[0].counters.rx_unknown_id + p.rx[0].counters.rx_bad_data >= 3
    # A COMMAND_LONG with 12 extra payload bytes and a valid CRC: ACCEPTED (extras ignored)
    body = c.encode(c.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
    payload = body[10:-2] + bytes(33 - len(body[10:-2])) + bytes(12)
    p.send_bytes(_v2(76, payload, M.MAVLink_command_long_message.crc_extra))
    acks = p.received("COMMAND_ACK")
    assert acks and acks[-1].command == 512 and acks[-1].result == 0
    # A signed frame with a bogus signature while signing is off: answered
    req = c.encode(c.param_request_read_encode(1, 1, b"GUID_TIMEOUT", -1))
    pl = req[10:-2]
    p.send_bytes(_v2(20, pl, M.MAVLink_param_request_read_message.crc_extra, incompat=1,
                     sig=bytes(13)))  # fmt: skip
    assert p.received("PARAM_VALUE")
    # Afterwards a normal request is answered
    back = p.send(c.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0))
    assert back[0].result == 0
