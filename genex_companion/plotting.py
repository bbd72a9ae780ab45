"""Pictures of a simulated flight to compare with the paper's figures (matplotlib, Agg).

2D (Figs 10-13): the map (obstacles, GMPs, destination, path) and the command u and heading
against time. 3D (Figs 14-27): a 3D view and u_h, u_v, heading and pitch against time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display on a companion board or in CI

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from genex_companion.core.geometry import Obstacle
from genex_companion.core.simulator import Flight

_OBSTACLE = "tab:red"
_GMP = "tab:blue"
_PATH = "k"


def plot_flight(
    flight: Flight,
    obstacles: Sequence[Obstacle],
    start_position_m: Sequence[float],
    path: str | Path,
    title: str = "",
    accel_limit_m_s2: float | None = None,
) -> None:
    """Write the flight's picture to `path` (PNG), in the mission's math frame."""
    if flight.dim == 2:
        fig = _plot_2d(flight, obstacles, start_position_m, accel_limit_m_s2)
    else:
        fig = _plot_3d(flight, obstacles, start_position_m, accel_limit_m_s2)
    status = "reached" if flight.reached else "NOT reached"
    clr = flight.min_clearance_m
    fig.suptitle(
        f"{title}  —  {status}, t = {flight.flight_time_s:.2f} s, miss "
        f"{flight.miss_distance_m:.3f} m, min clearance "
        f"{clr:.2f} m, peak |a| {flight.peak_accel_m_s2:.1f} m/s²",
        fontsize=10,
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _switch_lines(ax, flight: Flight) -> None:
    for k, t in enumerate(flight.reached_at_s[:-1]):
        if t is not None:
            ax.axvline(t, color=_GMP, lw=0.8, ls=":")
            ax.text(t, 1.0, f" GMP{k + 1}", color=_GMP, fontsize=7, va="top",
                    transform=ax.get_xaxis_transform())  # fmt: skip


def _accel_axes(ax, t, series, labels, limit) -> None:
    for y, label in zip(series, labels, strict=True):
        ax.plot(t, y, lw=1.0, label=label)
    peak = max((float(np.max(np.abs(y))) for y in series if len(y)), default=0.0)
    if limit is not None and math.isfinite(limit) and peak > 0.5 * limit:
        for s in (1, -1):
            ax.axhline(s * limit, color="0.6", lw=0.7, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("acceleration [m/s²]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def _plot_2d(flight: Flight, obstacles, start, limit):
    fig = plt.figure(figsize=(13, 6.5))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.2, 1.0))
    ax = fig.add_subplot(gs[:, 0])
    for k, ob in enumerate(obstacles):
        ax.add_patch(Circle(ob.center_m, ob.radius_m, fc=_OBSTACLE, alpha=0.25, ec=_OBSTACLE))
        ax.text(*ob.center_m, f"{k + 1}", ha="center", va="center", color=_OBSTACLE)
        if ob.safety_radius_m:
            ax.add_patch(Circle(ob.center_m, ob.radius_m + ob.safety_radius_m, fill=False,
                                ec=_OBSTACLE, ls=":", lw=0.6))  # fmt: skip
    p = flight.position_m
    ax.plot(p[:, 0], p[:, 1], color=_PATH, ls="--", lw=1.2, label="path")
    ax.plot(*start, "o", color="tab:green", label="start")
    _waypoint_marks_2d(ax, flight)
    ax.set_aspect("equal")
    ax.set_xlabel("x (east) [m]")
    ax.set_ylabel("y (north) [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.autoscale_view()

    t = flight.t_s
    a1 = fig.add_subplot(gs[0, 1])
    _accel_axes(a1, t, [flight.accel_horizontal_m_s2], ["u (normal command)"], limit)
    _switch_lines(a1, flight)
    a2 = fig.add_subplot(gs[1, 1], sharex=a1)
    a2.plot(t, np.degrees(np.unwrap(flight.heading_rad)), lw=1.0, label="heading ψ")
    _final_angle_marks(a2, flight, 0)
    a2.set_xlabel("time [s]")
    a2.set_ylabel("heading [deg]")
    a2.grid(alpha=0.3)
    a2.legend(fontsize=7)
    _switch_lines(a2, flight)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return fig


def _waypoint_marks_2d(ax, flight: Flight) -> None:
    wps = flight.waypoints
    for k, wp in enumerate(wps[:-1]):
        ax.add_patch(Circle(wp.position_m, 0.4, fill=False, ec=_GMP, lw=1.2))
        ax.annotate(f"GMP{k + 1}", wp.position_m, xytext=(6, -10), textcoords="offset points",
                    color=_GMP, fontsize=8)  # fmt: skip
        d = wp.direction
        ax.arrow(wp.position_m[0], wp.position_m[1], 2 * d[0], 2 * d[1], color=_GMP,
                 head_width=0.5, length_includes_head=True)  # fmt: skip
    dest = wps[-1]
    ax.plot(*dest.position_m, "x", color=_GMP, ms=10, mew=2, label="destination (DDP)")
    d = dest.direction
    ax.arrow(dest.position_m[0], dest.position_m[1], 3 * d[0], 3 * d[1], color=_GMP,
             head_width=0.6, length_includes_head=True)  # fmt: skip


def _final_angle_marks(ax, flight: Flight, which: int) -> None:
    """Dots at each waypoint's pass time at its final heading (which=0) / pitch (which=1)."""
    for wp, t in zip(flight.waypoints, flight.reached_at_s, strict=True):
        if t is None:
            continue
        d = wp.direction
        if which == 0:
            ang = math.degrees(math.atan2(d[1], d[0]))
            k = int(np.searchsorted(flight.t_s, t))
            k = min(k, len(flight.t_s) - 1)
            flown = float(np.degrees(np.unwrap(flight.heading_rad))[k])
            ang += 360.0 * round((flown - ang) / 360.0)
        else:
            ang = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
        ax.plot(t, ang, "o", mfc="none", color=_GMP, ms=7)


def _sphere(ax, c, r, color, alpha):
    u = np.linspace(0, 2 * np.pi, 24)
    v = np.linspace(0, np.pi, 12)
    x = c[0] + r * np.outer(np.cos(u), np.sin(v))
    y = c[1] + r * np.outer(np.sin(u), np.sin(v))
    z = c[2] + r * np.outer(np.ones_like(u), np.cos(v))
    ax.plot_surface(x, y, z, color=color, alpha=alpha, linewidth=0)


def _plot_3d(flight: Flight, obstacles, start, limit):
    fig = plt.figure(figsize=(15, 7.5))
    # no tight_layout: it does not handle 3D axes
    gs = fig.add_gridspec(2, 3, width_ratios=(1.6, 1.0, 1.0), left=0.02, right=0.98,
                          bottom=0.08, top=0.9, wspace=0.28, hspace=0.3)  # fmt: skip
    ax = fig.add_subplot(gs[:, 0], projection="3d")
    for k, ob in enumerate(obstacles):
        c = ob.center_m
        _sphere(ax, c, ob.radius_m, _OBSTACLE, 0.18)
        ax.text(c[0], c[1], c[2], f"{k + 1}", color=_OBSTACLE)
    p = flight.position_m
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color=_PATH, lw=1.4, label="path")
    ax.scatter(*start, color="tab:green", s=30, label="start")
    for k, wp in enumerate(flight.waypoints[:-1]):
        _sphere(ax, wp.position_m, 0.6, _GMP, 0.8)
        ax.text(*wp.position_m, f" GMP{k + 1}", color=_GMP, fontsize=8)
    dest = flight.waypoints[-1].position_m
    _sphere(ax, dest, 0.8, "tab:green", 0.8)
    ax.text(*dest, " DDP", color="tab:green", fontsize=8)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    pts = np.vstack([p, *[np.asarray(o.center_m) for o in obstacles]]) if obstacles else p
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, (hi - lo).max() / 2 + 5
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=22, azim=-120)
    ax.legend(fontsize=8, loc="upper left")

    t = flight.t_s
    a1 = fig.add_subplot(gs[0, 1])
    _accel_axes(a1, t, [flight.accel_horizontal_m_s2], ["u_h (horizontal)"], limit)
    _switch_lines(a1, flight)
    a2 = fig.add_subplot(gs[1, 1], sharex=a1)
    _accel_axes(a2, t, [flight.accel_vertical_m_s2], ["u_v (vertical)"], limit)
    _switch_lines(a2, flight)
    a3 = fig.add_subplot(gs[0, 2], sharex=a1)
    a3.plot(t, np.degrees(np.unwrap(flight.heading_rad)), lw=1.0, label="heading ψ")
    _final_angle_marks(a3, flight, 0)
    a3.set_ylabel("heading [deg]")
    a4 = fig.add_subplot(gs[1, 2], sharex=a1)
    a4.plot(t, np.degrees(flight.pitch_rad), lw=1.0, label="pitch γ")
    _final_angle_marks(a4, flight, 1)
    a4.set_ylabel("pitch [deg]")
    for a in (a3, a4):
        a.set_xlabel("time [s]")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
        _switch_lines(a, flight)
    return fig
