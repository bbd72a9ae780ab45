"""Flown flights from files: the built-in vehicle's ground-truth CSV or a .tlog, into arrays.

`read_truth_csv` and `read_tlog` give a FlightLog in NED (as recorded); `to_flight` turns the
part flown under companion control into a core `Flight` in the mission's math frame (x east,
y north, z up), so genex_companion.plotting draws it like an offline simulation. The
acceleration shown is the one the vehicle achieved (differentiated ground-truth velocity).
"""

from __future__ import annotations

import csv
import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from genex_companion import frames
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import Waypoint
from genex_companion.core.simulator import Flight, clearance_along, normal_components
from genex_companion.files.errors import FileError
from genex_companion.files.fields import show
from genex_companion.files.reading import MAX_TLOG_BYTES, open_stream, require_regular_file

OFFBOARD_MODES = ("OFFBOARD", "GUIDED")
TRUTH_COLUMNS = (
    "t_s",
    "north_m",
    "east_m",
    "down_m",
    "vn_m_s",
    "ve_m_s",
    "vd_m_s",
    "mode",
    "armed",
)


class FlightLogError(FileError):
    """A file that is not a readable truth CSV or .tlog; the message names it."""


@dataclass(frozen=True)
class FlightLog:
    """A recorded flight. t_s (N,) [s]; position_ned_m, velocity_ned_m_s (N, 3);
    mode (N,) mode names; armed (N,) bool. source: the file."""

    t_s: np.ndarray
    position_ned_m: np.ndarray
    velocity_ned_m_s: np.ndarray
    mode: tuple[str, ...]
    armed: np.ndarray
    source: str

    def __len__(self) -> int:
        return len(self.t_s)


def read_truth_csv(path: str | Path) -> FlightLog:
    """The built-in vehicle's `--truth` CSV (header t_s,north_m,...,mode,armed), streamed row by
    row into compact arrays: memory about 75 bytes a row, not the text (bench/bench_files.py).
    Read by genex_companion.files.reading.open_stream: a regular file of at most
    MAX_TRUTH_CSV_BYTES. Raises FlightLogError naming the line of a row that is not finite
    numbers."""
    source = str(path)
    numbers = array("d")
    armed = array("b")
    modes: list[str] = []
    names: dict[str, str] = {}  # one string per mode name, however many rows
    line = 0  # lines read whole so far
    try:
        with open_stream(path, FlightLogError) as f:
            reader = csv.reader(_bounded_lines(f, source))
            header = next(reader, None) or []
            line = reader.line_num
            missing = [c for c in TRUTH_COLUMNS if c not in header]
            if missing:
                raise FlightLogError(f"{source}: not a truth CSV: missing columns {missing}")
            index = [header.index(c) for c in TRUTH_COLUMNS]
            width = max(index) + 1
            for row in reader:
                line = reader.line_num
                if not row:
                    continue
                if len(row) < width:
                    raise FlightLogError(f"{source}: line {line}: expected {len(header)} columns, "
                                         f"got {len(row)} (data row {len(modes) + 1})")  # fmt: skip
                values = [_finite(source, line, len(modes) + 1, TRUTH_COLUMNS[k], row[i])
                          for k, i in enumerate(index[:7])]  # fmt: skip
                numbers.extend(values)
                flag = _finite(source, line, len(modes) + 1, "armed", row[index[8]])
                armed.append(flag != 0.0)
                mode = row[index[7]]
                modes.append(names.setdefault(mode, mode))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise FlightLogError(f"{source}: line {line + 1}: not a truth CSV ({exc})") from None
    if not modes:
        raise FlightLogError(f"{source}: no samples")
    num = np.frombuffer(numbers, dtype=float).reshape(-1, 7)
    return FlightLog(num[:, 0], num[:, 1:4], num[:, 4:7], tuple(modes),
                     np.frombuffer(armed, dtype=np.int8) != 0, source)  # fmt: skip


MAX_CSV_LINE_CHARS = 4096  # a truth row is about 80 characters


def _bounded_lines(f, source: str):
    """The stream's lines, refusing one longer than MAX_CSV_LINE_CHARS (a file without line
    breaks would otherwise be read whole as one line)."""
    for number, line in enumerate(iter(lambda: f.readline(MAX_CSV_LINE_CHARS + 1), ""), 1):
        if len(line) > MAX_CSV_LINE_CHARS:
            raise FlightLogError(f"{source}: line {number}: expected a line of at most "
                                 f"{MAX_CSV_LINE_CHARS} characters (not a truth CSV)")  # fmt: skip
        yield line


def _finite(source: str, line: int, row: int, column: str, text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise FlightLogError(f"{source}: line {line}: {column}: expected a number, got "
                             f"{show(text)} (data row {row} is not numbers)") from None  # fmt: skip
    if not math.isfinite(x):
        # the vehicle writes finite numbers only: NaN/inf is a damaged file, never plotted
        raise FlightLogError(f"{source}: line {line}: {column}: expected a finite number, got "
                             f"{show(text)} (data row {row} has a non-finite number)")  # fmt: skip
    return x


def read_tlog(path: str | Path, system_id: int = 1, component_id: int = 1) -> FlightLog:
    """LOCAL_POSITION_NED and HEARTBEAT of one autopilot from a .tlog (as the daemon records)."""
    from pymavlink import mavutil

    from genex_companion.mavlink.autopilot import Autopilot, mode_name

    source = str(path)
    require_regular_file(path, FlightLogError, max_bytes=MAX_TLOG_BYTES)
    try:
        conn = mavutil.mavlink_connection(source, dialect="common")
    except Exception as exc:
        raise FlightLogError(f"{source}: cannot open as a .tlog ({exc})") from None
    t, pos, vel, modes, armed = [], [], [], [], []
    mode, is_armed = "UNKNOWN", False
    try:
        while True:
            m = conn.recv_match(type=["LOCAL_POSITION_NED", "HEARTBEAT"])
            if m is None:
                break
            if m.get_srcSystem() != system_id or m.get_srcComponent() != component_id:
                continue
            if m.get_type() == "HEARTBEAT":
                ap = Autopilot.from_heartbeat(m.autopilot)
                if ap is not None:
                    mode = mode_name(ap, m.custom_mode)
                    is_armed = bool(m.base_mode & 128)
                continue
            values = (m.x, m.y, m.z, m.vx, m.vy, m.vz)
            if not all(math.isfinite(v) for v in values):
                continue
            t.append(m.time_boot_ms / 1000.0)
            pos.append(values[:3])
            vel.append(values[3:])
            modes.append(mode)
            armed.append(is_armed)
    finally:
        conn.close()
    if not t:
        raise FlightLogError(f"{source}: no LOCAL_POSITION_NED from {system_id}/{component_id}")
    order = np.argsort(np.asarray(t), kind="stable")
    tt = np.asarray(t)[order]
    keep = np.concatenate([[True], np.diff(tt) > 0])  # drop repeated samples
    idx = order[keep]
    return FlightLog(
        tt[keep],
        np.asarray(pos)[idx],
        np.asarray(vel)[idx],
        tuple(modes[i] for i in idx),
        np.asarray(armed)[idx],
        source,
    )


def read_flight_log(path: str | Path) -> FlightLog:
    """By extension: .tlog (or .bin-less MAVLink logs) or a truth CSV."""
    return read_tlog(path) if str(path).endswith(".tlog") else read_truth_csv(path)


def controlled_window(log: FlightLog, min_speed_m_s: float = 0.3) -> slice:
    """Rows flown under companion control: armed in OFFBOARD/GUIDED, from the first to the last
    row moving faster than min_speed_m_s horizontally (the speed-up to the stop)."""
    ctl = log.armed & np.array([m in OFFBOARD_MODES for m in log.mode])
    moving = ctl & (
        np.hypot(log.velocity_ned_m_s[:, 0], log.velocity_ned_m_s[:, 1]) > min_speed_m_s
    )
    if not moving.any():
        if not ctl.any():
            raise FlightLogError(f"{log.source}: the vehicle never flew under companion control")
        k = np.flatnonzero(ctl)
        return slice(int(k[0]), int(k[-1]) + 1)
    k = np.flatnonzero(moving)
    return slice(int(k[0]), int(k[-1]) + 1)


def to_flight(
    log: FlightLog,
    dim: int,
    waypoints: Sequence[Waypoint],
    obstacles: Sequence[Obstacle],
    reach_tolerance_m: float = 1.0,
    window: slice | None = None,
) -> Flight:
    """The controlled part of `log` as a core Flight (math frame, `dim` components)."""
    w = controlled_window(log) if window is None else window
    t = log.t_s[w] - log.t_s[w][0]
    p3 = frames.ned_to_enu(log.position_ned_m[w])
    v3 = frames.ned_to_enu(log.velocity_ned_m_s[w])
    if len(t) < 3:
        raise FlightLogError(f"{log.source}: too few samples under companion control")
    a3 = np.gradient(v3, t, axis=0)
    k = max(1, round(0.1 / max(float(np.median(np.diff(t))), 1e-3)))  # 0.1 s smoothing
    kernel = np.ones(k) / k
    a3 = np.stack([np.convolve(a3[:, i], kernel, mode="same") for i in range(3)], axis=1)
    p, v, a = p3[:, :dim], v3[:, :dim], a3[:, :dim]
    heading, pitch, a_h, a_v = normal_components(v, a)
    wps = tuple(waypoints)
    dest = np.asarray(wps[-1].position_m, dtype=float)
    dist = np.linalg.norm(p - dest, axis=1)
    kmin = int(np.argmin(dist))
    miss = float(dist[kmin])
    fd = wps[-1].direction
    fh = math.atan2(fd[1], fd[0])
    fp = math.atan2(fd[2], math.hypot(fd[0], fd[1])) if dim == 3 else 0.0
    reached_at: list[float | None] = []
    for wp in wps:
        d = np.linalg.norm(p - np.asarray(wp.position_m), axis=1)
        j = int(np.argmin(d))
        reached_at.append(float(t[j]) if d[j] <= 2.0 else None)
    err_h = math.atan2(math.sin(heading[kmin] - fh), math.cos(heading[kmin] - fh))
    return Flight(
        t_s=t,
        position_m=p,
        velocity_m_s=v,
        accel_m_s2=a,
        genex_accel_m_s2=np.zeros_like(a),
        barrier_accel_m_s2=np.zeros_like(a),
        accel_horizontal_m_s2=a_h,
        accel_vertical_m_s2=a_v,
        heading_rad=heading,
        pitch_rad=pitch,
        waypoint_index=np.zeros(len(t), dtype=int),
        waypoints=wps,
        reached_at_s=tuple(reached_at),
        complete=miss <= reach_tolerance_m,
        reached=miss <= reach_tolerance_m,
        miss_distance_m=miss,
        final_heading_error_rad=float(err_h),
        final_pitch_error_rad=float(pitch[kmin] - fp) if dim == 3 else 0.0,
        min_clearance_m=float(np.min(clearance_along(p, obstacles))) if obstacles else math.inf,
        peak_accel_m_s2=float(np.max(np.linalg.norm(a, axis=1))),
        flight_time_s=float(t[kmin]),
        dim=dim,
    )


def min_clearance_m(
    log: FlightLog, obstacles: Sequence[Obstacle], dim: int, airborne_only: bool = True
) -> float:
    """Smallest distance from the recorded path to any obstacle surface [m] (negative: inside).
    2D obstacles are vertical cylinders; airborne_only skips rows on the ground (< 0.2 m up)."""
    p3 = frames.ned_to_enu(log.position_ned_m)
    if airborne_only:
        p3 = p3[p3[:, 2] > 0.2]
    if not len(p3) or not obstacles:
        return math.inf
    return float(np.min(clearance_along(p3[:, :dim] if dim == 2 else p3, obstacles)))
