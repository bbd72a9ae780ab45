"""Suite-wide collection order: the real-process (loopback) tests first.

They are the long ones (a flight flies in real time, 10-90 s each) and mostly wait on the wall
clock; `-n 2 --dist loadgroup` hands tests out one at a time as a worker frees up, so starting
with them and filling in with the many short in-memory tests leaves no long test alone at the
end with the other worker idle. The order inside each part is the collection order (every
worker collects the same order, as xdist requires).
"""

from __future__ import annotations


def pytest_collection_modifyitems(session, config, items) -> None:
    loopback = [item for item in items if item.get_closest_marker("loopback") is not None]
    if not loopback:
        return
    chosen = {id(item) for item in loopback}
    items[:] = loopback + [item for item in items if id(item) not in chosen]
