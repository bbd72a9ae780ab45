"""Checks of the planner's arguments: plain ValueErrors naming the argument (never NoRouteError)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from genex_companion.core.geometry import Obstacle


def vector(name: str, value: Sequence[float], dim: int | None = None) -> np.ndarray:
    """value as a finite float array of 2 or 3 components (dim of them when given)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.size not in (2, 3) or (dim is not None and arr.size != dim):
        want = f"{dim}" if dim is not None else "2 or 3"
        raise ValueError(f"{name} must have {want} components, got {value!r}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def direction(name: str, value: Sequence[float], dim: int) -> np.ndarray:
    """value as a unit vector of dim components."""
    arr = vector(name, value, dim)
    length = float(np.linalg.norm(arr))
    if length < 1e-9:
        raise ValueError(f"{name} must be a non-zero direction, got {value!r}")
    return arr / length


def positive(name: str, value: float | None, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if value is None or not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a positive number, got {value!r}")


def finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")


def obstacle_arrays(obstacles: Sequence[Obstacle], dim: int) -> tuple[np.ndarray, np.ndarray]:
    """(centres (n, dim), radii (n,)) of valid obstacles of the start's dimension."""
    for k, ob in enumerate(obstacles):
        if len(ob.center_m) != dim:
            raise ValueError(
                f"obstacle {k + 1} has {len(ob.center_m)} coordinates, the start has {dim}"
            )
    centres = np.array([ob.center_m for ob in obstacles], dtype=float).reshape(-1, dim)
    radii = np.array([ob.radius_m for ob in obstacles], dtype=float)
    # checked as arrays (one pass for a thousand obstacles), the first bad one named
    bad = ~(np.isfinite(centres).all(axis=1) & np.isfinite(radii) & (radii > 0.0))
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"obstacle {k + 1} needs a finite centre and a positive radius")
    return centres, radii
