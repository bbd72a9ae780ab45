"""Hostile input files against the real command lines: exit 2, one line on stderr, no traceback.

Each case runs `genex-companion check/simulate/run/plot/import-plan` or `genex-sitl --config` as
a subprocess, the way a user (or a service manager) would. Time is bounded by the subprocess
timeout: a hang (a FIFO, a /dev/zero symlink) or an alias bomb that expands fails the test with
TimeoutExpired instead of stalling the suite; no duration is asserted.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
MISSION_2D = ROOT / "config" / "missions" / "paper-2d-two.yaml"
TIMEOUT_S = 60

GOOD_2D = """name: t
start: {position_m: [0, 0], speed_m_s: 3, heading_deg: 90}
destination: {position_m: [30, 0], heading_deg: 90}
"""
GOOD_3D = """name: t3
start: {position_m: [0, 0, 5], speed_m_s: 3, heading_deg: 0, pitch_deg: 0}
destination: {position_m: [30, 0, DEST_Z], heading_deg: 0, pitch_deg: 0}
"""
TRUTH_HEADER = "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed\n"
# "billion laughs": 9 levels of 10 aliases each, 10^9 values once expanded
ALIAS_BOMB = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 10)}]\n" for i in range(8)
)
DEEP = "[" * 100_000 + "]" * 100_000


def genex(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "genex-companion"), *map(str, args)], capture_output=True,
                          text=True, timeout=TIMEOUT_S, cwd=ROOT)  # fmt: skip


def sitl(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "genex-sitl"), *map(str, args), "--duration", "1"],
                          capture_output=True, text=True, timeout=TIMEOUT_S, cwd=ROOT)  # fmt: skip


def refused(result: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 2 with exactly one printable line on stderr holding every needle; returns it."""
    assert result.returncode == 2, (result.returncode, result.stderr[-2000:])
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr[-2000:]
    (line,) = lines
    assert line.isprintable(), repr(line)
    for needle in needles:
        assert needle in line, line
    return line


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# --- the YAML files: mission (check, simulate, run), daemon config, vehicle config -------------


@pytest.mark.parametrize("command", ["check", "simulate", "run"])
def test_alias_bomb_mission(tmp_path, command):
    # GIVEN a mission that is a billion-laughs alias bomb
    bomb = write(tmp_path / "bomb.yaml", ALIAS_BOMB)
    # WHEN checked, simulated or run
    args = ["--mission", bomb] if command == "run" else [bomb]
    # THEN one line naming the bound, before anything expands
    refused(genex(command, *args), "bomb.yaml", "more than 20000 values (an alias counts")


def test_alias_bomb_daemon_config(tmp_path):
    # GIVEN an alias bomb as the daemon's config WHEN a good mission is checked with it
    bomb = write(tmp_path / "bomb-config.yaml", ALIAS_BOMB)
    # THEN the config is refused in one line
    refused(genex("check", MISSION_2D, "--config", bomb), "bomb-config.yaml", "more than 20000")


def test_alias_bomb_vehicle_config(tmp_path):
    # GIVEN an alias bomb as the built-in vehicle's config WHEN the vehicle starts
    bomb = write(tmp_path / "vehicle.yaml", ALIAS_BOMB)
    # THEN it exits 2 with one line
    refused(sitl("--config", bomb), "vehicle.yaml", "more than 20000 values")


@pytest.mark.parametrize("where", ["mission", "config", "vehicle"])
def test_100000_deep_nesting(tmp_path, where):
    # GIVEN 100 000 nested brackets in a mission, the daemon config or the vehicle config
    deep = write(tmp_path / "deep.yaml", f"tick: {DEEP}\n")
    # WHEN loaded by the real command  THEN one line, no RecursionError
    result = {
        "mission": lambda: genex("check", deep),
        "config": lambda: genex("check", MISSION_2D, "--config", deep),
        "vehicle": lambda: sitl("--config", deep),
    }[where]()
    refused(result, "deep.yaml", "nested too deeply (more than 64 levels)")


@pytest.mark.parametrize("digits", [400, 5000])
@pytest.mark.parametrize("where", ["mission", "config"])
def test_integers_with_too_many_digits(tmp_path, where, digits):
    # GIVEN a 400- or 5000-digit integer where a number is expected
    number = "7" * digits
    if where == "mission":
        path = write(tmp_path / "big.yaml", GOOD_2D.replace("speed_m_s: 3", f"speed_m_s: {number}"))
        result = genex("check", path)
    else:
        path = write(tmp_path / "big.yaml", f"telemetry:\n  stale_s: {number}\n")
        result = genex("check", MISSION_2D, "--config", path)
    # WHEN loaded  THEN refused with its size, not a ValueError traceback from int()
    refused(result, "big.yaml", f"an integer of at most 20 digits, got {digits} digits")


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
@pytest.mark.parametrize("where", ["mission", "config", "vehicle", "truth"])
def test_symlink_to_a_device(tmp_path, where, device):
    # GIVEN a file name that is a symlink to an endless device
    link = tmp_path / ("truth.csv" if where == "truth" else "link.yaml")
    link.symlink_to(device)
    # WHEN the command reads it  THEN refused before reading a byte (no MemoryError)
    result = {
        "mission": lambda: genex("check", link),
        "config": lambda: genex("check", MISSION_2D, "--config", link),
        "vehicle": lambda: sitl("--config", link),
        "truth": lambda: genex("plot", link, "--mission", MISSION_2D, "--out", tmp_path / "p.png"),
    }[where]()
    refused(result, link.name, "expected a regular file, got a character device")


@pytest.mark.parametrize("where", ["mission", "run", "config", "vehicle", "truth"])
def test_a_fifo_does_not_hang(tmp_path, where):
    # GIVEN a named pipe nobody writes to, given as an input file
    fifo = tmp_path / ("truth.csv" if where == "truth" else "pipe.yaml")
    os.mkfifo(fifo)
    # WHEN the command is started  THEN it returns at once (the timeout would fail the test)
    result = {
        "mission": lambda: genex("check", fifo),
        "run": lambda: genex("run", "--mission", fifo),
        "config": lambda: genex("check", MISSION_2D, "--config", fifo),
        "vehicle": lambda: sitl("--config", fifo),
        "truth": lambda: genex("plot", fifo, "--mission", MISSION_2D, "--out", tmp_path / "p.png"),
    }[where]()
    refused(result, fifo.name, "expected a regular file, got a FIFO (named pipe)")


def test_a_100_mb_mission_is_refused_by_size(tmp_path):
    # GIVEN a 100 MB mission (sparse: the size is what counts)
    big = tmp_path / "huge.yaml"
    with big.open("wb") as f:
        f.write(GOOD_2D.encode())
        f.truncate(100 * 1024 * 1024)
    # WHEN checked  THEN refused by the size cap, without parsing 100 MB
    refused(genex("check", big), "huge.yaml", "expected at most 1 MiB, got 104857600 bytes")


def test_not_utf8(tmp_path):
    # GIVEN a mission in Latin-1 WHEN checked THEN one line (no UnicodeDecodeError)
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(GOOD_2D.replace("name: t", "name: caf\xe9").encode("latin-1"))
    refused(genex("check", bad), "latin1.yaml", "not a UTF-8 text file (byte 9)")


def test_unknown_key_with_newline_and_ansi_escape_prints_one_escaped_line(tmp_path):
    # GIVEN an unknown key holding a newline and an ANSI colour escape (YAML escapes \n, \e)
    bad = write(tmp_path / "esc.yaml", GOOD_2D + '"evil\\n\\e[31mkey": 1\n')
    # WHEN checked
    line = refused(genex("check", bad), "esc.yaml")
    # THEN one line, the newline and the escape shown escaped, never raw
    assert "evil\\x0a\\x1b[31mkey: expected a known key" in line
    assert "\x1b" not in line


def test_a_mission_name_with_a_terminal_escape_is_refused(tmp_path):
    # GIVEN a mission name holding an ANSI escape (check prints the name, the daemon logs it)
    bad = write(tmp_path / "name.yaml", GOOD_2D.replace("name: t", 'name: "t\\e[2J"'))
    # WHEN checked  THEN refused, shown escaped
    line = refused(genex("check", bad), "name.yaml: name: expected a name of printable")
    assert "\\x1b[2J" in line


@pytest.mark.parametrize(
    ("value", "kind"),
    [("1:30", "sexagesimal number"), ("0777", "number"), ("1_000", "number")],
)
def test_yaml_1_1_numbers_are_refused_not_reinterpreted(tmp_path, value, kind):
    # GIVEN a heading written in a YAML 1.1 form (1:30 is 90 to PyYAML, 0777 is 511)
    bad = write(tmp_path / "yaml11.yaml", GOOD_2D.replace("heading_deg: 90}\ndest",
                                                          f"heading_deg: {value}}}\ndest"))
    # WHEN checked  THEN refused with the line, never flown as 90 or 511
    refused(genex("check", bad), "yaml11.yaml", f"'{value}' is a YAML 1.1 {kind}", "line 2")


def test_yaml_1_1_booleans_are_refused(tmp_path):
    # GIVEN `enabled: off` (a boolean in YAML 1.1, a string in 1.2)  THEN refused
    bad = write(tmp_path / "off.yaml", GOOD_2D + "barrier: {enabled: off}\n")
    refused(genex("check", bad), "off.yaml", "'off' is a YAML 1.1 boolean (write true or false)")


def test_yaml_1_2_numbers_are_numbers(tmp_path):
    # GIVEN 5e-1 and 3e0 (strings to YAML 1.1) in a mission  WHEN checked  THEN flyable
    ok = write(tmp_path / "e.yaml", GOOD_2D.replace("speed_m_s: 3", "speed_m_s: 3e0")
               + "vehicle: {width_m: 5e-1}\n")  # fmt: skip
    result = genex("check", ok)
    assert result.returncode == 0, result.stderr
    assert "flyable: yes" in result.stdout


def _obstacles(n: int) -> str:
    return "obstacles:\n" + "".join(f"  - {{center_m: [{k % 100 * 20 + 100}, "
                                    f"{k // 100 * 20 + 100}], radius_m: 1}}\n" for k in range(n))


def test_ten_thousand_obstacles_are_refused_at_load(tmp_path):
    # GIVEN a mission with 10 000 obstacles (the planner's gate graph grows with their pairs)
    many = write(tmp_path / "many.yaml", GOOD_2D + _obstacles(10_000))
    # WHEN checked  THEN refused while parsing, by the values bound (never planned)
    refused(genex("check", many), "many.yaml", "more than 20000 values")


def test_one_obstacle_more_than_the_documented_maximum_is_refused(tmp_path):
    # GIVEN 201 obstacles, one more than MAX_OBSTACLES  WHEN checked  THEN refused with it
    many = write(tmp_path / "many.yaml", GOOD_2D + _obstacles(201))
    refused(genex("check", many), "many.yaml", "obstacles: expected at most 200 entries, got 201")


def test_duplicate_keys_in_the_daemon_config(tmp_path):
    # GIVEN a config that sets telemetry.stale_s twice (YAML 1.1 silently keeps the last)
    cfg = write(tmp_path / "dup.yaml", "telemetry:\n  stale_s: 0.5\n  stale_s: 0.6\n")
    # WHEN used  THEN refused with the key and its line
    refused(genex("check", MISSION_2D, "--config", cfg), "dup.yaml", "duplicate key 'stale_s'",
            "line 3")  # fmt: skip


@pytest.mark.parametrize(
    ("section", "key", "bound"),
    [("telemetry", "stale_s", "<= 2"), ("telemetry", "max_position_jump_m", "<= 20"),
     ("telemetry", "max_velocity_jump_m_s", "<= 20"), ("connection", "link_timeout_s", "<= 30")],
)  # fmt: skip
def test_config_values_that_would_disable_a_safety_check(tmp_path, section, key, bound):
    # GIVEN a config value of 1e9 that would switch a check off (never stale, any jump accepted)
    cfg = write(tmp_path / "off.yaml", f"{section}:\n  {key}: 1e9\n")
    # WHEN used by check and by run  THEN refused with the documented bound
    for result in (genex("check", MISSION_2D, "--config", cfg),
                   genex("run", "--mission", MISSION_2D, "--config", cfg)):  # fmt: skip
        refused(result, "off.yaml", f"{section}.{key}: expected a number > 0 and {bound}")


# --- altitudes: the config's floor and ceiling -------------------------------------------------


@pytest.mark.parametrize("command", ["check", "run"])
def test_a_destination_underground_is_refused(tmp_path, command):
    # GIVEN a 3D mission whose destination is 25 m below the origin
    mission = write(tmp_path / "under.yaml", GOOD_3D.replace("DEST_Z", "-25"))
    args = ["--mission", mission] if command == "run" else [mission]
    # WHEN checked or run  THEN refused before anything flies (run: before connecting)
    refused(genex(command, *args), "under.yaml", "destination.position_m[2]: expected a height "
            "within altitude.floor_m..ceiling_m", "got -25 m")  # fmt: skip


@pytest.mark.parametrize("command", ["check", "run"])
def test_a_2d_altitude_of_a_million_metres_is_refused(tmp_path, command):
    # GIVEN a 2D mission flown at 1e6 m
    mission = write(tmp_path / "high.yaml", GOOD_2D + "altitude_m: 1e6\n")
    args = ["--mission", mission] if command == "run" else [mission]
    # WHEN checked or run  THEN refused with the ceiling
    refused(genex(command, *args), "high.yaml", "altitude_m: expected a height within",
            "0..120 m", "got 1e+06 m")  # fmt: skip


# --- truth CSV (plot) ----------------------------------------------------------------------


def test_truth_csv_with_1e400_names_the_line(tmp_path):
    # GIVEN a truth CSV whose second data row says armed=1e400 (inf once read)
    csv = write(tmp_path / "truth.csv", TRUTH_HEADER + "0,0,0,0,0,0,0,OFFBOARD,1\n"
                "0.1,0,0,0,0,0,0,OFFBOARD,1e400\n")  # fmt: skip
    # WHEN plotted  THEN one line naming the file, the line and the column
    refused(genex("plot", csv, "--mission", MISSION_2D, "--out", tmp_path / "p.png"),
            "truth.csv: line 3: armed: expected a finite number, got '1e400'")  # fmt: skip


def test_a_100_mb_truth_csv_without_line_breaks_is_refused_while_streaming(tmp_path):
    # GIVEN a 100 MB truth CSV: a header, then 100 MB without a line break (sparse zeros)
    csv = tmp_path / "truth.csv"
    with csv.open("wb") as f:
        f.write(TRUTH_HEADER.encode())
        f.truncate(100 * 1024 * 1024)
    # WHEN plotted  THEN refused at the first over-long line (read a buffer at a time, no
    # MemoryError, never the whole file in memory)
    refused(genex("plot", csv, "--mission", MISSION_2D, "--out", tmp_path / "p.png"),
            "truth.csv: line 2: expected a line of at most 4096 characters")  # fmt: skip


def test_a_truth_csv_beyond_the_cap_is_refused_by_size(tmp_path):
    # GIVEN a 600 MiB truth CSV (sparse)  WHEN plotted  THEN refused before reading
    csv = tmp_path / "truth.csv"
    with csv.open("wb") as f:
        f.write(TRUTH_HEADER.encode())
        f.truncate(600 * 1024 * 1024)
    refused(genex("plot", csv, "--mission", MISSION_2D, "--out", tmp_path / "p.png"),
            "truth.csv: (file): expected at most 512 MiB")  # fmt: skip


# --- QGroundControl .plan (import-plan) ------------------------------------------------------


PLAN = '{"fileType": "Plan", "version": VERSION, "geoFence": {"version": 2, "circles": []}}'


def test_plan_with_an_unknown_version_is_refused(tmp_path):
    # GIVEN a .plan whose file version this reader does not know
    plan = write(tmp_path / "new.plan", PLAN.replace("VERSION", "7"))
    # WHEN imported  THEN refused with the versions it knows (never read as a version 1 file)
    refused(genex("import-plan", plan), "new.plan: version: expected a format version this "
            "reader knows (1;", "got 7")  # fmt: skip


def test_plan_nested_100000_deep(tmp_path):
    plan = write(tmp_path / "deep.plan", PLAN.replace("VERSION", DEEP))
    refused(genex("import-plan", plan), "deep.plan: (file): expected JSON nested at most 64")


def test_plan_with_a_5000_digit_integer(tmp_path):
    plan = write(tmp_path / "big.plan", PLAN.replace("VERSION", "9" * 5000))
    refused(genex("import-plan", plan), "big.plan", "integers of at most 20 digits")


def test_plan_with_duplicate_keys(tmp_path):
    plan = write(tmp_path / "dup.plan", PLAN.replace("VERSION", '1, "version": 1'))
    refused(genex("import-plan", plan), "dup.plan", "without duplicate keys, got 'version' twice")
