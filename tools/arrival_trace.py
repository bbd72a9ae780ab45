"""The last seconds before the destination in a daemon tlog (development tool).

    .venv/bin/python -m tools.arrival_trace MISSION.yaml FLIGHT.tlog [--system-id N] [--last S]

Why a flight arrived off its heading, from what the autopilot reported (LOCAL_POSITION_NED of
system N, component 1) and what the daemon sent (SET_POSITION_TARGET_LOCAL_NED, type_mask 3072:
its position is the vehicle's foot point on the planned path, its velocity the path's tangent
times the speed plus the velocity bias carried back). Every 0.25 s up to the pass (the closest
approach): the distance to go; the track's heading/pitch error (its displacement over the 0.5 s
before, as tools/judge_tlog and the daemon's completion check judge it) and the reported
velocity's; the cross-track offset from the daemon's position setpoint; the track's velocity
across the path; the velocity bias across the path (reported minus the track's) and the part of
it the daemon carried in its setpoint. All in the mission's frame (x east, y north, z up).
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np
from pymavlink import mavutil

from genex_companion import frames
from genex_companion.core.arrival import track_arrival
from genex_companion.core.geometry import heading_pitch_rad, wrap_angle_rad
from genex_companion.mission import load_mission

PVA_MASK = 3072


def read(path: str, system_id: int):
    """(receive t_s, boot t_s, position, velocity) of the autopilot and (receive t_s, position,
    velocity) of the daemon's position+velocity+acceleration setpoints, ENU."""
    conn = mavutil.mavlink_connection(path, dialect="common")
    lp, sp = [], []
    while (m := conn.recv_match(type=["LOCAL_POSITION_NED", "SET_POSITION_TARGET_LOCAL_NED"])) \
            is not None:  # fmt: skip
        if m.get_type() == "LOCAL_POSITION_NED":
            if m.get_srcSystem() == system_id and m.get_srcComponent() == 1:
                lp.append((m._timestamp, m.x, m.y, m.z, m.vx, m.vy, m.vz, m.time_boot_ms / 1e3))
        elif m.type_mask == PVA_MASK:
            sp.append((m._timestamp, m.x, m.y, m.z, m.vx, m.vy, m.vz))
    conn.close()
    if len(lp) < 2 or len(sp) < 2:
        raise SystemExit(f"{path}: no flight of system {system_id} with pva setpoints")
    a, b = np.asarray(lp), np.asarray(sp)

    def enu(x: np.ndarray) -> np.ndarray:
        return frames.ned_to_enu(x)

    return (a[:, 0], a[:, 7], enu(a[:, 1:4]), enu(a[:, 4:7])), (b[:, 0], enu(b[:, 1:4]),
                                                               enu(b[:, 4:7]))  # fmt: skip


def _perp(x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return x - (x @ u) * u


def trace(mission_path: str, tlog: str, system_id: int, last_s: float) -> list[str]:
    mission = load_mission(mission_path)
    dim = mission.dim
    (t, tb, p, v), (ts, ps, vs) = read(tlog, system_id)
    if dim == 2:
        p, v, ps, vs = p[:, :2], v[:, :2], ps[:, :2], vs[:, :2]
    dest = np.asarray(mission.destination.position_m)
    u_dest = np.asarray(mission.destination.direction)
    # the flight: up to the last setpoint of the path (the braking after it is not the pass);
    # the pass and its window on the autopilot's clock, as the daemon and judge_tlog take them
    keep = t <= ts[-1] + 0.05
    arr = track_arrival(tb[keep], p[keep], dest, u_dest, 0.5)
    t_pass = float(np.interp(arr.pass_time_s, tb[keep], t[keep]))
    fh, fp = heading_pitch_rad(u_dest)
    lines = [
        f"pass: miss {arr.miss_m:.3f} m, heading {math.degrees(arr.heading_error_rad):+.2f} deg"
        + (f", pitch {math.degrees(arr.pitch_error_rad):+.2f} deg" if dim == 3 else ""),
        "  t_s  to_go_m  track_h/p_deg   velocity_h/p_deg  offset_m  track_across_m_s  "
        "bias_across_m_s (carried)",
    ]
    for dt in np.arange(-last_s, 1e-9, 0.25):
        tt = t_pass + dt
        i = min(int(np.searchsorted(t, tt)), len(t) - 1)
        j = int(np.searchsorted(tb, tb[i] - 0.5))
        if i - j < 2:
            continue
        disp = p[i] - p[j]
        track_v = disp / (tb[i] - tb[j])
        rep_v = v[j : i + 1].mean(axis=0)
        s = min(int(np.searchsorted(ts, tt)), len(ts) - 1)
        s0 = int(np.searchsorted(ts, ts[s] - 0.25))
        tan = ps[s] - ps[s0]
        n = float(np.linalg.norm(tan))
        if n < 1e-3:
            continue
        tan = tan / n
        h, pc = heading_pitch_rad(disp)
        hv, pv = heading_pitch_rad(rep_v)
        angles = f"{math.degrees(wrap_angle_rad(h - fh)):+6.2f}"
        vangles = f"{math.degrees(wrap_angle_rad(hv - fh)):+6.2f}"
        if dim == 3:
            angles += f"/{math.degrees(pc - fp):+5.2f}"
            vangles += f"/{math.degrees(pv - fp):+5.2f}"
        off = float(np.linalg.norm(_perp(p[i] - ps[s], tan)))
        across = float(np.linalg.norm(_perp(track_v, tan)))
        bias = _perp(rep_v - track_v, tan)
        carried = _perp(vs[s], tan)
        miss = float(np.linalg.norm(bias - carried))
        lines.append(
            f"{dt:+5.2f} {float(np.linalg.norm(p[i] - dest)):7.2f}  {angles:>13s}  "
            f"{vangles:>13s}  {off:7.3f}  {across:8.3f}  {float(np.linalg.norm(bias)):8.3f} "
            f"({float(np.linalg.norm(carried)):.3f}, error {miss:.3f})"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mission")
    ap.add_argument("tlog")
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--last", type=float, default=4.0, help="seconds before the pass")
    args = ap.parse_args(argv)
    print("\n".join(trace(args.mission, args.tlog, args.system_id, args.last)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
