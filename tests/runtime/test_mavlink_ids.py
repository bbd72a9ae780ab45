"""The core may not import pymavlink (tests/test_layers.py), so the few MAVLink numbers it needs
are written out in its modules: each one must be pymavlink's, by name."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

RUNTIME = Path(__file__).resolve().parents[2] / "genex_companion" / "runtime"


def _written_out() -> list[tuple[str, str, int]]:
    """(module, NAME, value) of every module-level `MAV_* = <int>` / `MSG_* = <int>`."""
    found = []
    for path in sorted(RUNTIME.glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if (
                isinstance(node, ast.Assign)
                and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name)
                and isinstance(node.value, ast.Constant)
                and type(node.value.value) is int
            ):
                name = node.targets[0].id
                if name.startswith(("MAV_", "MSG_")):
                    found.append((path.name, name, node.value.value))
    return found


def _pymavlink(name: str) -> int:
    """pymavlink's value: MSG_X is the message id MAVLINK_MSG_ID_X, MAV_* the enum entry."""
    attr = "MAVLINK_MSG_ID_" + name[4:] if name.startswith("MSG_") else name
    if not hasattr(mavlink2, attr):
        raise AssertionError(f"{name}: pymavlink has no {attr}")
    return getattr(mavlink2, attr)


def test_the_core_writes_out_some_mavlink_numbers():
    # GIVEN the runtime's modules THEN the scan finds the ones known to be written out (the
    # test below checks something)
    names = {n for _, n, _ in _written_out()}
    assert {"MSG_LOCAL_POSITION_NED", "MAV_CMD_NAV_TAKEOFF", "MAV_CMD_DO_SET_MODE"} <= names


@pytest.mark.parametrize(("module", "name", "value"), _written_out())
def test_each_written_out_mavlink_number_is_pymavlinks(module, name, value):
    # GIVEN a MAVLink number written out in a core module THEN it equals pymavlink's
    assert value == _pymavlink(name), f"{module}: {name} = {value}"
