"""genex_companion.files: the YAML 1.2 dialect, the JSON bounds, the reader, the field checker."""

from __future__ import annotations

import math

import pytest

from genex_companion.files import FileError, one_line
from genex_companion.files.fields import Fields
from genex_companion.files.jsonfile import parse_json
from genex_companion.files.reading import read_text
from genex_companion.files.yaml12 import MAX_DEPTH, parse_yaml


@pytest.mark.parametrize(
    ("scalar", "value"),
    [("5e-1", 0.5), ("1E5", 1e5), ("3.", 3.0), (".5", 0.5), ("-0", 0), ("12", 12),
     ("0x1F", 31), ("0o17", 15), ("true", True), ("False", False), ("~", None), ("null", None),
     ("", None), ("-.inf", -math.inf), ("2024-01-01", "2024-01-01"), ("y", "y"),
     ("'1:30'", "1:30"), ('"yes"', "yes"), ("1e400", math.inf)],
)  # fmt: skip
def test_plain_scalars_follow_the_yaml_1_2_core_schema(scalar, value):
    # GIVEN one scalar  WHEN parsed  THEN the YAML 1.2 core schema's value (quoted: a string)
    assert parse_yaml(f"k: {scalar}", "x.yaml") == {"k": value}


def test_nan_is_a_float_for_the_field_checker_to_refuse():
    (value,) = parse_yaml("k: .nan", "x.yaml").values()
    assert math.isnan(value)
    with pytest.raises(FileError, match=r"^x\.yaml: k: expected a finite number, got nan$"):
        Fields("x.yaml").number(value, "k")


@pytest.mark.parametrize("scalar", ["yes", "No", "ON", "off", "1:30", "190:20:30.15", "0777",
                                    "09", "0b101", "1_000", "1.5_0", "0x1_F"])  # fmt: skip
def test_yaml_1_1_only_forms_are_refused_with_their_position(scalar):
    with pytest.raises(FileError, match=r"YAML 1\.1 .* at line 2, column 4$"):
        parse_yaml(f"a: 1\nk: {scalar}\n", "x.yaml")


def test_nesting_is_bounded_at_max_depth():
    # GIVEN sequences nested right at the bound (a number inside) and one level deeper
    assert parse_yaml("[" * MAX_DEPTH + "1" + "]" * MAX_DEPTH, "x.yaml") is not None
    # THEN only the deeper one is refused
    with pytest.raises(FileError, match="nested too deeply"):
        parse_yaml("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "x.yaml")


def test_aliases_count_what_they_expand_to_and_cannot_recurse():
    # GIVEN a few aliases well under the bound THEN they load (anchors stay usable)
    assert parse_yaml("a: &p [1, 2]\nb: *p\n", "x.yaml") == {"a": [1, 2], "b": [1, 2]}
    # GIVEN an alias inside its own anchor THEN refused (not an endless structure)
    with pytest.raises(FileError, match=r"a recursive alias \*a"):
        parse_yaml("a: &a [1, *a]\n", "x.yaml")


def test_json_refuses_nan_duplicates_long_integers_and_depth():
    assert parse_json('{"a": [1, 2.5, null]}', "p.plan") == {"a": [1, 2.5, None]}
    for text, problem in [('{"a": NaN}', "got NaN"), ('{"a": 1, "a": 2}', "'a' twice"),
                          ("1" * 21, "at most 20 digits, got 21"),
                          ("[" * 65 + "]" * 65, "nested at most 64")]:  # fmt: skip
        with pytest.raises(FileError, match=problem):
            parse_json(text, "p.plan")


def test_one_line_escapes_every_control_character():
    assert one_line("a\nb\x1b[0m\t\u2028c") == "a\\x0ab\\x1b[0m\\x09\\u2028c"
    assert str(FileError("bad\rname.yaml: x: expected y")) == "bad\\x0dname.yaml: x: expected y"


def test_field_checker_shows_huge_values_bounded():
    # GIVEN a value that is a huge shared structure (what an alias expands to)
    level = [1] * 10
    for _ in range(8):
        level = [level] * 10
    # WHEN refused  THEN the message is short (never the 10^9 expanded values)
    with pytest.raises(FileError) as info:
        Fields("x.yaml").number(level, "k")
    assert len(str(info.value)) < 150


def test_read_text_refuses_a_directory_and_a_missing_file(tmp_path):
    with pytest.raises(FileError, match="expected a regular file, got a directory"):
        read_text(tmp_path)
    with pytest.raises(FileError, match=r"cannot read the file \(No such file or directory\)"):
        read_text(tmp_path / "missing.yaml")
    small = tmp_path / "s.yaml"
    small.write_text("x" * 11)
    with pytest.raises(FileError, match="expected at most 10 bytes, got 11 bytes"):
        read_text(small, max_bytes=10)
    assert read_text(small, max_bytes=11) == "x" * 11
