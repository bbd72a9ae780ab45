"""HANDLED_MESSAGES: the message types the daemon's codec unpacks for the core."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.codec import MavCodec
from genex_companion.runtime.companion import HANDLED_MESSAGES
from tests.runtime.pair import CorePair

ROOT = Path(__file__).resolve().parents[2] / "genex_companion"
# the core and every part it hands a decoded message to
READERS = [
    "runtime/companion.py",
    "runtime/planning.py",
    "runtime/keepout.py",
    "runtime/loss.py",
    "runtime/authority.py",
    "runtime/engagement.py",
    "runtime/telemetry.py",
    "mavlink/fence.py",
]
NAMES = {cls.msgname for cls in mavlink2.mavlink_map.values()}


def test_every_message_type_the_core_reads_is_unpacked():
    # GIVEN every string constant in the modules that read decoded messages
    named = set()
    for rel in READERS:
        for node in ast.walk(ast.parse((ROOT / rel).read_text())):
            if isinstance(node, ast.Constant) and node.value in NAMES:
                named.add(node.value)
    # THEN each MAVLink type name among them is in HANDLED_MESSAGES (a type compared against
    # get_type() but not listed would never reach the core through the daemon's codec)
    assert named, "the scan found no message type names: the readers moved?"
    assert named <= HANDLED_MESSAGES, sorted(named - HANDLED_MESSAGES)
    assert HANDLED_MESSAGES <= NAMES


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_a_flight_through_the_restricted_codec_is_the_same_flight(autopilot):
    # GIVEN two in-memory pairs, one whose core codec unpacks only HANDLED_MESSAGES
    full = CorePair(autopilot)
    lean = CorePair(autopilot)
    c = lean.cfg.connection
    lean.codec = MavCodec(c.system_id, c.component_id, accept=HANDLED_MESSAGES)
    # WHEN both fly the mission to the end
    assert full.run(90.0) and lean.run(90.0)
    # THEN they pass the same states and end the same way, with the same setpoint count
    assert lean.states() == full.states()
    assert lean.core.exit_reason() == full.core.exit_reason()
    assert lean.core.reached() and lean.setpoints_sent() == full.setpoints_sent()
    # AND the restricted codec left the other streams packed (the vehicle sends some)
    assert lean.codec.counters.rx_ignored > 0
    assert lean.codec.counters.rx_messages < full.codec.counters.rx_messages
