"""Judge a flight from the autopilot's own LOCAL_POSITION_NED in a tlog (development tool).

    .venv/bin/python -m tools.judge_tlog MISSION.yaml FLIGHT.tlog [--system-id N] [--json]

The daemon's --tlog records both directions; only LOCAL_POSITION_NED from the autopilot
(system id N, component 1) is used: what the autopilot believes, not what the daemon believes.
Figures, over the flight (first motion to the first stop after it): closest approach to the
destination (interpolated between samples), the heading and pitch error of the track there
(the displacement over the 0.5 s before it; the reported velocity's too), the smallest
clearance to every obstacle surface and which obstacle, the speed-up start to closest-approach
time. The track's direction is core/arrival.py's least-squares fit, as the daemon's (its
standard error and span given). Pass/fail with the acceptance bounds: destination within
0.5 m, clearance above 0.1 m, heading (and pitch in 3D) within 2 degrees.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
from pymavlink import mavutil

from genex_companion import frames
from genex_companion.core.arrival import track_arrival
from genex_companion.core.geometry import heading_pitch_rad, wrap_angle_rad
from genex_companion.core.simulator import clearance_along
from genex_companion.mission import load_mission

MISS_M, CLEARANCE_M, ANGLE_DEG = 0.5, 0.1, 2.0
WINDOW_S = 0.5  # the track's direction: its displacement over this before the pass
MAX_SE_DEG = 0.35  # its fit's span: the shortest with this standard error (monitor.*)


def positions(path: str, system_id: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s, position ENU, velocity ENU) of the autopilot's LOCAL_POSITION_NED samples."""
    conn = mavutil.mavlink_connection(path, dialect="common")
    t, p, v = [], [], []
    while (m := conn.recv_match(type="LOCAL_POSITION_NED")) is not None:
        if m.get_srcSystem() != system_id or m.get_srcComponent() != 1:
            continue
        t.append(m.time_boot_ms / 1000.0)
        p.append((m.x, m.y, m.z))
        v.append((m.vx, m.vy, m.vz))
    conn.close()
    if not t:
        raise SystemExit(f"{path}: no LOCAL_POSITION_NED from system {system_id}")
    return np.asarray(t), frames.ned_to_enu(np.asarray(p)), frames.ned_to_enu(np.asarray(v))


def judge(mission_path: str, tlog: str, system_id: int = 1) -> dict:
    mission = load_mission(mission_path)
    dim = mission.dim
    t, p, v = positions(tlog, system_id)
    dest = np.asarray(mission.destination.position_m)
    # The flight: from the first motion to the first stop after it (the braking at the
    # destination, or a hold); what the autopilot does afterwards (its hold mode returning to
    # a point) is not the pass.
    clear = clearance_along(p[:, :dim], mission.obstacles)  # the whole log
    j = int(np.argmin(clear)) if len(mission.obstacles) else 0
    per = [
        float(np.min(np.linalg.norm(p[:, : ob.dim] - np.asarray(ob.center_m), axis=1)))
        - ob.radius_m
        for ob in mission.obstacles
    ]
    nearest = int(np.argmin(per)) + 1 if per else None
    closest_at = [round(float(x), 2) for x in p[j, :dim]] if per else None
    speed = np.linalg.norm(v[:, :dim], axis=1)
    fast = np.nonzero(speed > 0.5)[0]
    pass_by = None
    if len(fast):
        k0 = int(fast[0])
        slow = np.nonzero(speed[k0:] < 0.2)[0]
        k1 = k0 + int(slow[0]) + 1 if len(slow) else len(t)
        t, p, v = t[: max(k1, 2)], p[: max(k1, 2)], v[: max(k1, 2)]
        # the pass is sought while the vehicle still flies along the destination's direction
        # (> 0.5 m/s): a braking that overshoots comes back over the destination, slowly and
        # the other way, and that is not the pass
        fwd = v[:, :dim] @ np.asarray(mission.destination.direction) > 0.5
        if fwd.any():
            near = np.where(fwd, np.linalg.norm(p[:, :dim] - dest, axis=1), np.inf)
            k_near = int(np.argmin(near))
            after = np.nonzero(~fwd[k_near:])[0]
            pass_by = float(t[k_near + int(after[0])]) if len(after) else None
    # The closest approach (between samples) and the heading judged there are the track's:
    # the fitted displacement over the 0.5 s before the pass, computed
    # by the daemon's own completion check (core/arrival.py). The reported velocity's heading
    # is given too; on PX4 SIH it is rotated by up to 19 deg from the track the positions draw
    # (an estimator artefact), so it does not say where the vehicle went.
    arr = track_arrival(
        t, p[:, :dim], dest, mission.destination.direction, WINDOW_S, MAX_SE_DEG, pass_by
    )
    k = arr.pass_index
    w = (arr.pass_time_s - t[k]) / (t[k + 1] - t[k]) if t[k + 1] > t[k] else 0.0
    vel = (1.0 - w) * v[k, :dim] + w * v[k + 1, :dim]
    fh, fp = heading_pitch_rad(mission.destination.direction)
    hv, pv = heading_pitch_rad(vel)
    moving = np.nonzero(np.linalg.norm(v[:, :2], axis=1) > 0.3)[0]
    out = {
        "mission": mission.name,
        "tlog": tlog,
        "samples": len(t),
        "miss_m": round(arr.miss_m, 3),
        "heading_error_deg": round(math.degrees(arr.heading_error_rad), 2),
        "pitch_error_deg": round(math.degrees(arr.pitch_error_rad), 2) if dim == 3 else None,
        "arrival_se_deg": round(arr.error_se_deg, 2) if math.isfinite(arr.error_se_rad) else None,
        "fit_span_s": list(arr.fit_span_s),
        "velocity_heading_error_deg": round(math.degrees(wrap_angle_rad(hv - fh)), 2),
        "velocity_pitch_error_deg": round(math.degrees(pv - fp), 2) if dim == 3 else None,
        "min_clearance_m": round(float(clear[j]), 3) if per else None,
        "closest_obstacle": nearest,
        "closest_at_m": closest_at,
        "speed_at_destination_m_s": round(float(np.linalg.norm(vel)), 2),
        "flight_time_s": round(arr.pass_time_s - float(t[moving[0]]), 1) if len(moving) else None,
    }
    ok = out["miss_m"] <= MISS_M and abs(out["heading_error_deg"]) <= ANGLE_DEG
    ok = ok and (out["min_clearance_m"] is None or out["min_clearance_m"] > CLEARANCE_M)
    ok = ok and (dim == 2 or abs(out["pitch_error_deg"]) <= ANGLE_DEG)
    out["pass"] = bool(ok)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mission")
    ap.add_argument("tlog")
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = judge(args.mission, args.tlog, args.system_id)
    if args.json:
        print(json.dumps(r))
    else:
        print(" ".join(f"{k}={v}" for k, v in r.items() if k != "tlog"))
    return 0 if r["pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
