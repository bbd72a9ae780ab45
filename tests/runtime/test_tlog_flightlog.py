"""The .tlog format (read back by pymavlink's mavutil) and flight logs into arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil

from genex_companion import flightlog
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import Waypoint
from genex_companion.mavlink.autopilot import Autopilot, custom_mode_for
from genex_companion.mavlink.codec import MavCodec
from genex_companion.runtime.tlog import TlogWriter


def _write_tlog(path, n=50):
    vehicle = MavCodec(1, 1)
    other = MavCodec(2, 1)
    w = TlogWriter(path)
    offboard = custom_mode_for(Autopilot.PX4, "OFFBOARD")
    w.write(vehicle.encode(vehicle.heartbeat_encode(2, 12, 129, offboard, 4)), 1000.0)
    for k in range(n):
        t = 1000.0 + 0.02 * (k + 1)
        m = vehicle.local_position_ned_encode(20 * k, 0.04 * k, 0.0, -5.0, 2.0, 0.0, 0.0)
        w.write(vehicle.encode(m), t)
        # a foreign system's telemetry in the same file must not mix in
        w.write(other.encode(other.local_position_ned_encode(20 * k, 99, 99, 99, 0, 0, 0)), t)
    w.close()
    return w


def test_tlog_records_are_timestamped_raw_packets_mavutil_reads(tmp_path):
    # GIVEN a tlog written by the daemon's writer
    path = tmp_path / "f.tlog"
    w = _write_tlog(path)
    # WHEN pymavlink reads it
    conn = mavutil.mavlink_connection(str(path))
    msgs = []
    while (m := conn.recv_match()) is not None:
        msgs.append(m)
    # THEN every record comes back with its UNIX timestamp
    assert len(msgs) == w.records == 101
    assert msgs[0].get_type() == "HEARTBEAT" and msgs[0]._timestamp == pytest.approx(1000.0)
    assert msgs[1]._timestamp == pytest.approx(1000.02)


def test_read_tlog_keeps_one_autopilot_and_its_mode(tmp_path):
    path = tmp_path / "f.tlog"
    _write_tlog(path)
    log = flightlog.read_tlog(path)
    assert len(log) == 50 and set(log.mode) == {"OFFBOARD"} and log.armed.all()
    assert np.allclose(log.position_ned_m[:, 2], -5.0)


def test_truth_csv_to_flight_measures_miss_and_clearance(tmp_path):
    # GIVEN a truth CSV of a straight flight north at 2 m/s, 5 m up, past (0, 10)
    rows = ["t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed"]
    for k in range(300):
        t = 0.02 * k
        rows.append(f"{t:.3f},{2 * t:.4f},0.0,-5.0,2.0,0.0,0.0,OFFBOARD,1")
    f = tmp_path / "truth.csv"
    f.write_text("\n".join(rows) + "\n")
    log = flightlog.read_truth_csv(f)
    # WHEN turned into a flight with the destination (0, 10) and an obstacle at (3, 5) r 1
    flight = flightlog.to_flight(
        log, 2, [Waypoint((0.0, 10.0), (0.0, 1.0))], [Obstacle((3.0, 5.0), 1.0)]
    )
    # THEN miss, clearance and heading come from the ground truth (x east, y north)
    assert flight.miss_distance_m < 0.05 and flight.reached
    assert flight.min_clearance_m == pytest.approx(2.0)
    assert math.degrees(flight.heading_rad[10]) == pytest.approx(90.0)
    assert flightlog.min_clearance_m(log, [Obstacle((3.0, 5.0), 1.0)], 2) == pytest.approx(2.0)


def test_a_csv_without_the_truth_columns_is_refused_with_its_name(tmp_path):
    f = tmp_path / "x.csv"
    f.write_text("a,b\n1,2\n")
    with pytest.raises(flightlog.FlightLogError, match=r"x\.csv: not a truth CSV"):
        flightlog.read_truth_csv(f)


@pytest.mark.parametrize(
    ("body", "message"),
    [
        (b"0,nan,0,0,0,0,0,OFFBOARD,1\n", "data row 1 has a non-finite number"),
        (b"0,0,0,0,0,0,0,OFFBOARD,1\n1,0,inf,0,0,0,0,OFFBOARD,1\n", "data row 2"),
        (b"\xff\xfe\x00\n", "not a truth CSV"),
    ],
)
def test_a_damaged_truth_csv_is_one_clear_error(tmp_path, body, message):
    # GIVEN a truth CSV with a NaN/inf sample, or bytes that are not UTF-8 text
    path = tmp_path / "truth.csv"
    path.write_bytes(b"t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed\n" + body)
    # WHEN it is read  THEN FlightLogError names the file and the problem (no NaN plotted)
    with pytest.raises(flightlog.FlightLogError, match=message) as info:
        flightlog.read_truth_csv(path)
    assert str(path) in str(info.value)
