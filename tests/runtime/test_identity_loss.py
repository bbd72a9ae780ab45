"""Autopilot identity and its setpoint-loss behaviour, read by the core at start-up (in memory).

GIVEN / WHEN / THEN against the built-in vehicle through the shared codec (tests/runtime/pair.py).
"""

from __future__ import annotations

import pytest

from genex_companion.mavlink.autopilot import Autopilot
from tests.runtime.pair import CorePair, companion_config


def test_an_autopilot_with_another_system_id_is_named_at_once():
    # GIVEN the only autopilot on the link says system id 3 (a stock PX4 instance 2), the
    # config says 1
    p = CorePair(Autopilot.PX4, cfg=companion_config("operator"), vehicle_system_id=3)
    # WHEN its first HEARTBEAT arrives
    p.run(1.5, until=lambda: bool(p.events("autopilot_id_mismatch")))
    # THEN the log says so at once, with the id to configure, and nothing is flown
    (rec,) = p.events("autopilot_id_mismatch")
    assert rec.level == "warning" and rec.fields["heard_system_id"] == 3
    assert "target_system_id: 3 (or auto)" in rec.fields["hint"]
    assert p.t <= 1.5
    p.run(5.0)
    assert p.state == "connecting" and len(p.events("autopilot_id_mismatch")) == 1


def test_target_system_auto_flies_the_autopilot_it_hears():
    # GIVEN connection.target_system_id: auto and an autopilot with system id 3
    cfg = companion_config("operator", connection={"target_system_id": "auto"})
    p = CorePair(Autopilot.PX4, cfg=cfg, vehicle_system_id=3)
    # WHEN it is heard  THEN the core selects it, trusts its telemetry and plans
    assert p.run_until_state("waiting_engage", 15.0), p.states()
    (rec,) = p.events("autopilot_selected")
    assert rec.fields["system_id"] == 3 and p.core.target == (3, 1)
    assert not p.events("autopilot_id_mismatch")


@pytest.mark.parametrize(
    ("autopilot", "param", "timeout_s", "action"),
    [
        (Autopilot.ARDUPILOT, "GUID_TIMEOUT", 3.0, "brake to a stop"),
        (Autopilot.PX4, "COM_OF_LOSS_T", 1.0, "position mode (hold)"),
    ],
)
def test_the_loss_behaviour_is_read_and_reported_at_the_planned_speed(
    autopilot, param, timeout_s, action
):
    # GIVEN the vehicle's default loss parameters
    p = CorePair(autopilot)
    # WHEN the core has connected and planned
    assert p.run_until_state("waiting_engage", 20.0)
    # THEN it logs what a companion crash would cause: the timeout, the action and the distance
    # travelled at the planned speed before the vehicle stands (v*T + v^2 / (2 a))
    (rec,) = p.events("autopilot_loss_behaviour")
    f = rec.fields
    v = p.core.plan.cruise_speed_m_s
    a = p.cfg.vehicle.max_accel_horizontal_m_s2
    assert f["param"] == param and f["timeout_s"] == timeout_s and f["action"] == action
    assert f["distance_before_stop_m"] == pytest.approx(v * timeout_s + v * v / (2 * a), abs=0.05)


@pytest.mark.parametrize(
    ("autopilot", "param"),
    [(Autopilot.ARDUPILOT, "GUID_TIMEOUT"), (Autopilot.PX4, "COM_OF_LOSS_T")],
)
def test_the_loss_timeout_can_be_set_at_start_up(autopilot, param):
    # GIVEN connection.setpoint_loss_timeout_s: 0.5
    cfg = companion_config(connection={"setpoint_loss_timeout_s": 0.5})
    p = CorePair(autopilot, cfg=cfg)
    # WHEN the core connects
    assert p.run_until_state("waiting_engage", 20.0)
    # THEN the autopilot's parameter is 0.5 s, confirmed by its PARAM_VALUE, and the report
    # uses it
    assert p.vehicle.params[param] == pytest.approx(0.5)
    assert p.events("setpoint_loss_timeout_set")[0].fields["param"] == param
    assert p.events("autopilot_loss_behaviour")[0].fields["timeout_s"] == 0.5
