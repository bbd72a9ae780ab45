"""Properties of the SET_POSITION_TARGET_LOCAL_NED rules over every type_mask and frame."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    ACC_IGNORE_BITS,
    FORCE_SET_BIT,
    POS_IGNORE_BITS,
    VEL_IGNORE_BITS,
    Autopilot,
)
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle

M = mavlink2
FRAMES = st.integers(min_value=0, max_value=21)
MASKS = st.integers(min_value=0, max_value=0xFFFF)
VALUES = st.floats(allow_nan=True, allow_infinity=True, width=32)


def _msg(frame: int, mask: int, vals: list[float]):
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *vals)


@settings(max_examples=400, deadline=None)
@given(FRAMES, MASKS, st.lists(VALUES, min_size=11, max_size=11))
def test_px4_and_ardupilot_type_mask_rules(frame, mask, vals):
    # GIVEN any frame, type_mask and field values
    groups = [
        (POS_IGNORE_BITS, vals[0:3]),
        (VEL_IGNORE_BITS, vals[3:6]),
        (ACC_IGNORE_BITS, vals[6:9]),
    ]
    for ap, frames in ((Autopilot.PX4, {1, 8}), (Autopilot.ARDUPILOT, {1, 7, 8, 9})):
        v = Vehicle(ap, VehicleConfig(), now_s=0.0)
        # WHEN parsed by the flavor
        sp, _ = v._parse_setpoint(_msg(frame, mask, vals), 0.0)
        # THEN a bad frame or FORCE_SET is always rejected
        if frame not in frames or mask & FORCE_SET_BIT:
            assert sp is None
            continue
        if sp is None:
            # THEN a rejection has a reason: nothing used or a non-finite used value
            enabled = [raw for bits, raw in groups if mask & bits == 0]
            partial = any(mask & bits not in (0, bits) for bits, _ in groups)
            px4 = ap is Autopilot.PX4
            assert (
                not enabled
                or any(not math.isfinite(x) for g in enabled for x in g)
                or (all(mask & bits for bits, _ in groups) and not (px4 and partial))
            )
            continue
        if ap is Autopilot.PX4 and any(mask & bits not in (0, bits) for bits, _ in groups):
            # THEN PX4 replaces a setpoint with a partial group by a velocity-zero hold
            assert (sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2) == (None, (0, 0, 0), (0, 0, 0))
            continue
        # AND an accepted setpoint uses exactly the fully-enabled groups, all finite
        used = [
            g
            for g, (bits, _) in zip(
                (sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2), groups, strict=True
            )
            if g is not None
        ]
        assert used, "all groups ignored must be rejected"
        for got, (bits, _raw) in zip(
            (sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2), groups, strict=True
        ):
            if mask & bits == 0:
                assert got is not None and all(math.isfinite(x) for x in got)
            else:
                assert got is None  # partial or fully ignored: not used
