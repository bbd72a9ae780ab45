"""The vehicle's layout: one topic per module, imports in one direction, an explicit handler
table, and no branching on the flavor's name outside the flavor table."""

from __future__ import annotations

import ast
from pathlib import Path

from genex_sitl.vehicle import HANDLERS, Vehicle

SITL = Path(__file__).resolve().parents[2] / "sitl"
PARTS = ("commands", "setpoints", "modes", "ground", "telemetry")


def _imports(module: str) -> set[str]:
    tree = ast.parse((SITL / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level and node.module is None:
            out.update(a.name for a in node.names)  # from . import telemetry
        elif isinstance(node, ast.ImportFrom):
            out.add(node.module.split(".")[-1] if node.level else node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return out


def test_telemetry_and_the_vehicle_parts_do_not_import_the_vehicle():
    # GIVEN the vehicle's modules  THEN none of its parts imports vehicle.py (no cycle), and
    # vehicle.py imports them
    for part in PARTS:
        assert "vehicle" not in _imports(part), part
    assert set(PARTS) <= _imports("vehicle")


def test_handlers_are_an_explicit_table_of_existing_methods():
    # THEN every handled message type maps to a Vehicle method, and no handler is looked up by
    # building its name at run time
    assert HANDLERS["SET_POSITION_TARGET_LOCAL_NED"] is Vehicle._on_set_position_target_local_ned
    assert all(callable(h) for h in HANDLERS.values())
    for part in ("vehicle", *PARTS):
        assert 'getattr(self, "_on_"' not in (SITL / f"{part}.py").read_text()


def test_vehicle_modules_do_not_branch_on_the_flavor_name():
    # THEN the behaviour modules compare no Autopilot member: differences are Flavor fields
    for part in ("vehicle", *PARTS):
        tree = ast.parse((SITL / f"{part}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare):
                names = {ast.unparse(x) for x in (node.left, *node.comparators)}
                assert not any(n.startswith("Autopilot.") for n in names), (part, names)
