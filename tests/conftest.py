"""Suite-wide collection order: the real-process (loopback) tests first.

They are the long ones (a flight flies in real time, 10-90 s each) and mostly wait on the wall
clock; `-n 2 --dist loadgroup` hands tests out one at a time as a worker frees up, so starting
with them and filling in with the many short in-memory tests leaves no long test alone at the
end with the other worker idle. The order inside each part is the collection order (every
worker collects the same order, as xdist requires).
"""

from __future__ import annotations

import importlib
import pkgutil

import genex_companion
import genex_sitl
import tools


def _import_the_project() -> None:
    """Import every module of the project's packages before any test runs.

    Hypothesis mixes constants found in the loaded local modules into its examples
    (hypothesis.internal.conjecture.providers, "local constants"), so a derandomized property
    test drew other examples when an earlier test in the same process had imported more of the
    project (tests/core/test_planner_campaign.py before test_planner_properties.py: a map the
    test alone never drew). With every module loaded up front the examples are the same in any
    order and on any xdist worker."""
    for package in (genex_companion, genex_sitl, tools):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if info.name.rsplit(".", 1)[-1] != "__main__":  # a __main__ runs the CLI
                importlib.import_module(info.name)


_import_the_project()


def pytest_collection_modifyitems(session, config, items) -> None:
    loopback = [item for item in items if item.get_closest_marker("loopback") is not None]
    if not loopback:
        return
    chosen = {id(item) for item in loopback}
    items[:] = loopback + [item for item in items if id(item) not in chosen]
