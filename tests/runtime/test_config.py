"""config/companion.yaml: documented defaults, one clear error per bad value."""

from __future__ import annotations

import pytest

from genex_companion.runtime.config import (
    CompanionConfig,
    ConfigError,
    load_config,
    parse_config,
)


def test_shipped_file_holds_exactly_the_built_in_defaults():
    # GIVEN config/companion.yaml THEN it parses to the dataclass defaults (the file documents
    # every default; they cannot drift apart)
    assert load_config("config/companion.yaml") == CompanionConfig()


@pytest.mark.parametrize(
    ("data", "field", "expected"),
    [
        ({"tick": {"rate_hz": 0}}, "tick.rate_hz", "between 1 and 1000"),
        ({"tick": {"rate_hz": "fast"}}, "tick.rate_hz", "a number"),
        ({"engage": {"mode": "yolo"}}, "engage.mode", "auto, operator"),
        ({"telemetry": {"stale_s": -1.0}}, "telemetry.stale_s", "> 0"),
        (
            {"vehicle": {"max_accel_horizontal_m_s2": float("nan")}},
            "vehicle.max_accel_horizontal_m_s2",
            "finite",
        ),
        ({"connection": {"signing_key_hex": "abc"}}, "connection.signing_key_hex", "64 hex"),
        ({"connection": {"system_id": 300}}, "connection.system_id", "1-255"),
        ({"speed": {"policy": "maybe"}}, "speed.policy", "fit, refuse"),
        ({"nonsense": {}}, "nonsense", "known section"),
        ({"tick": {"rate": 50}}, "tick.rate", "known key"),
        ({"engage": {"command_retries": True}}, "engage.command_retries", "a number"),
    ],
)
def test_bad_values_name_the_file_the_field_and_the_expectation(data, field, expected):
    with pytest.raises(ConfigError) as err:
        parse_config(data, "my.yaml")
    msg = str(err.value)
    assert msg.startswith(f"my.yaml: {field}: expected") and expected in msg


def test_command_line_overrides_win_over_the_file(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("engage: {mode: operator}\nconnection: {url: 'tcp:127.0.0.1:5760'}\n")
    cfg = load_config(f).with_overrides(url="udpin:0.0.0.0:14540", engage="auto", rate_hz=200)
    assert cfg.connection.url == "udpin:0.0.0.0:14540"
    assert cfg.engage.mode == "auto" and cfg.tick.rate_hz == 200.0


def test_unreadable_or_invalid_yaml_is_a_config_error(tmp_path):
    # GIVEN a missing file, broken YAML, binary junk  WHEN loaded  THEN one ConfigError each
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("tick: [1,\n")
    with pytest.raises(ConfigError, match="valid YAML"):
        load_config(bad)
    # AND bytes that are not UTF-8 text are one error too (not a UnicodeDecodeError traceback)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00tick")
    with pytest.raises(ConfigError, match="UTF-8"):
        load_config(binary)
