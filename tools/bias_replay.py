"""Replay the daemon's velocity-bias observer on recorded tlogs (development tool).

    .venv/bin/python -m tools.bias_replay MISSION.yaml:FLIGHT.tlog[:SYSTEM_ID] ... \\
        [--variant WINDOW_S:TAU_S ...]

PX4 SIH reports a velocity that is not the derivative of its own positions; the daemon
estimates the difference (runtime/control.py, tracking.velocity_bias_window_s / _tau_s) and
carries it in the velocity setpoint. This replays that estimator, for each variant, on the
autopilot's LOCAL_POSITION_NED of each tlog and prints the RMS of its error across the
destination's direction over the last 2 s before the pass (core/arrival.py), against the bias
measured afterwards (reported velocity minus the position derivative over +-2 samples).
Open loop: the recorded flight was flown with whatever the daemon carried then.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from genex_companion.core.arrival import track_arrival
from genex_companion.mission import load_mission
from tools.judge_tlog import positions


def observe(t: np.ndarray, p: np.ndarray, v: np.ndarray, window_s: float, tau_s: float):
    """The observer's estimate after every sample (control.py's update, per sample)."""
    b = np.zeros(3)
    out = np.zeros((len(t), 3))
    j = 0
    for i in range(len(t)):
        while j + 1 < i and t[i] - t[j + 1] >= window_s:
            j += 1
        span = t[i] - t[j]
        if i > 0 and window_s <= span <= window_s + 0.6:
            mean_v = v[j : i + 1].mean(axis=0)
            track_v = (p[i] - p[j]) / span
            k = min(1.0, (t[i] - t[i - 1]) / tau_s)
            b = b + k * ((mean_v - track_v) - b)
        out[i] = b
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("flights", nargs="+", help="MISSION.yaml:FLIGHT.tlog[:SYSTEM_ID]")
    ap.add_argument("--variant", action="append", default=None, help="WINDOW_S:TAU_S")
    args = ap.parse_args(argv)
    specs = args.variant or ["0.4:1", "0.2:0.15"]
    variants = [tuple(float(x) for x in s.split(":")) for s in specs]
    rms: dict[tuple, list[float]] = {w: [] for w in variants}
    for spec in args.flights:
        parts = spec.split(":")
        mission = load_mission(parts[0])
        t, p, v = positions(parts[1], int(parts[2]) if len(parts) > 2 else 1)
        dim = mission.dim
        dest, u = mission.destination.position_m, mission.destination.direction
        speed = np.linalg.norm(v[:, :dim], axis=1)
        fwd = v[:, :dim] @ np.asarray(u) > 0.5
        near = np.where(fwd, np.linalg.norm(p[:, :dim] - np.asarray(dest), axis=1), np.inf)
        k = int(np.argmin(near))
        keep = slice(int(np.nonzero(speed > 0.5)[0][0]), k + 2)
        t, p, v = t[keep], p[keep], v[keep]
        arr = track_arrival(t, p[:, :dim], dest, u, 0.5)
        h = 2
        bias = v[h:-h] - (p[2 * h :] - p[: -2 * h]) / (t[2 * h :] - t[: -2 * h])[:, None]
        tt = t[h:-h]
        u3 = np.array(tuple(u) + ((0.0,) if dim == 2 else ()))
        last = (tt > arr.pass_time_s - 2.0) & (tt <= arr.pass_time_s)
        row = []
        for w in variants:
            e = bias - observe(t, p, v, *w)[h:-h]
            e = e - np.outer(e @ u3, u3)
            r = float(np.sqrt(np.mean(np.sum(e[last] ** 2, axis=1))))
            rms[w].append(r)
            row.append(f"{w[0]:g}:{w[1]:g} {r:.3f}")
        print(f"{parts[1]}: " + "  ".join(row))
    print("mean: " + "  ".join(f"{w[0]:g}:{w[1]:g} {np.mean(x):.3f} m/s" for w, x in rms.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
