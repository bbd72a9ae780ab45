"""config/vehicle.yaml and the fence files: documented defaults and clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from genex_sitl.config import (
    VehicleConfig,
    VehicleConfigError,
    load_config,
    load_fence,
    parse_config,
    parse_home,
)

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"


def test_the_shipped_vehicle_yaml_states_exactly_the_built_in_defaults():
    # GIVEN config/vehicle.yaml  WHEN loaded  THEN it equals the dataclass defaults
    assert load_config(ROOT / "config/vehicle.yaml") == VehicleConfig()


@pytest.mark.parametrize(
    ("raw", "where"),
    [
        ({"model": "plane"}, "model"),
        ({"home": {"lat_deg": 123}}, "home.lat_deg"),
        ({"multirotor": {"accel_lag_s": "fast"}}, "multirotor.accel_lag_s"),
        ({"multirotor": {"mass_kg": 1}}, "multirotor"),
        ({"feedforward": {"drag_per_s": -1}}, "feedforward.drag_per_s"),
        ({"feedforward": {"kdv": 1}}, "feedforward"),
        ({"px4": {"params": {"COM_OF_LOSS_T": -5}}}, "px4.params.COM_OF_LOSS_T"),
        ({"ardupilot": {"params": {"COM_OF_LOSS_T": 1}}}, "ardupilot.params"),
        ({"ardupilot": {"rc_throttle": "high"}}, "ardupilot.rc_throttle"),
        ({"fence": [{"lat_deg": 1, "lon_deg": 2}]}, "fence[0]"),
        ({"fence": [{"lat_deg": 1, "lon_deg": 2, "radius_m": 0}]}, "fence[0].radius_m"),
        ({"wind_ned_m_s": [1, 2]}, "wind_ned_m_s"),
        ({"noise": {"seed": 1.5}}, "noise.seed"),
        ({"colour": "red"}, "unknown field"),
    ],
)
def test_bad_config_names_the_field_and_what_was_expected(raw, where):
    with pytest.raises(VehicleConfigError, match=r"expected|unknown|missing") as err:
        parse_config(raw, "vehicle.yaml")
    assert where in str(err.value) and "vehicle.yaml" in str(err.value)


def test_fence_from_a_qgroundcontrol_plan():
    circles = load_fence(DATA / "keepout.plan")
    assert [(c.lat_deg, c.lon_deg, c.radius_m, c.inclusion) for c in circles] == [
        (47.3981, 8.5459, 6.5, False),
        (47.3977, 8.5456, 200.0, True),
    ]


def test_fence_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "f.yaml"
    bad.write_text("circles: [{lat_deg: 1, lon_deg: 2, radius_m: -3}]\n")
    with pytest.raises(VehicleConfigError, match=r"f\.yaml.*radius_m"):
        load_fence(bad)
    with pytest.raises(VehicleConfigError, match="cannot read"):
        load_fence(tmp_path / "missing.yaml")


def test_home_parsing():
    h = parse_home("-35.363262,149.165237,584")
    assert (h.lat_deg, h.lon_deg, h.alt_m) == (-35.363262, 149.165237, 584.0)
    with pytest.raises(VehicleConfigError, match="LAT,LON,ALT"):
        parse_home("1,2")
    with pytest.raises(VehicleConfigError, match="LAT"):
        parse_home("91,2,3")


@pytest.mark.parametrize(
    ("argv", "autopilot", "want"),
    [
        (["--drag", "0"], "px4", ("feedforward", "drag_per_s", 0.0)),
        (["--drag", "2.5", "--lag", "0.2"], "px4", ("feedforward", "lag_s", 0.2)),
        (["--drag", "0"], "ardupilot", ("multirotor", "drag_linear_per_s", 0.0)),
    ],
)
def test_drag_and_lag_from_the_command_line(argv, autopilot, want):
    # GIVEN genex-sitl --drag/--lag  WHEN the config is built  THEN the flavor's model has them
    from genex_companion.mavlink.autopilot import Autopilot
    from genex_sitl.cli import _config, build_parser

    args = build_parser().parse_args(
        ["--autopilot", autopilot, "--config", str(ROOT / "config/vehicle.yaml"), *argv]
    )
    cfg = _config(args, Autopilot(autopilot))
    section, name, value = want
    assert getattr(getattr(cfg, section), name) == value


def test_negative_drag_on_the_command_line_is_refused():
    from genex_sitl.cli import main

    assert main(["--drag", "-1", "--duration", "0"]) == 2
