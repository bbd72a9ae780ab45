"""JSON for the project's files (QGroundControl .plan), with the YAML loader's bounds.

Refused, each with one line: a key given twice in an object, NaN/Infinity (not JSON; QGC writes
null), integers longer than yaml12.MAX_INT_DIGITS digits (Python would spend quadratic time or
raise on them), nesting deeper than yaml12.MAX_DEPTH.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from genex_companion.files.errors import FileError
from genex_companion.files.reading import MAX_PLAN_BYTES, read_text
from genex_companion.files.yaml12 import MAX_DEPTH, MAX_INT_DIGITS


class _Refused(ValueError):
    pass


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _Refused(f"an object without duplicate keys, got {key!r} twice")
        out[key] = value
    return out


def _integer(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Refused(f"integers of at most {MAX_INT_DIGITS} digits, got {len(text)} digits")
    return int(text)


def _constant(name: str) -> Any:
    raise _Refused(f"numbers, got {name} (not JSON; write null)")


def _depth(data: Any) -> int:
    """Nesting depth of decoded JSON, without recursion."""
    deepest = 0
    stack = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict | list):
            deepest = max(deepest, depth)
            if depth > MAX_DEPTH:
                break
            children = value.values() if isinstance(value, dict) else value
            stack.extend((child, depth + 1) for child in children)
    return deepest


def parse_json(text: str, source: str, error: type[FileError] = FileError) -> Any:
    """One JSON document -> Python data. Raises `error` with one line
    `SOURCE: (file): expected JSON, PROBLEM at line L, column C`."""
    try:
        data = json.loads(text, object_pairs_hook=_pairs, parse_int=_integer,
                          parse_constant=_constant)  # fmt: skip
    except json.JSONDecodeError as exc:
        raise error(f"{source}: (file): expected JSON, {exc.msg} at line {exc.lineno}, "
                    f"column {exc.colno}", path=source) from None  # fmt: skip
    except _Refused as exc:
        raise error(f"{source}: (file): expected JSON {exc}", path=source) from None
    except RecursionError:
        data = None
        depth = MAX_DEPTH + 1
    else:
        depth = _depth(data)
    if depth > MAX_DEPTH:
        raise error(f"{source}: (file): expected JSON nested at most {MAX_DEPTH} levels, "
                    "nested too deeply", path=source)  # fmt: skip
    return data


def load_json(path: str | Path, error: type[FileError] = FileError, *,
              max_bytes: int = MAX_PLAN_BYTES) -> Any:  # fmt: skip
    """Read (reading.read_text) and parse (parse_json) a JSON file."""
    return parse_json(read_text(path, error, max_bytes=max_bytes, kind="JSON (UTF-8 text)"),
                      str(path), error)  # fmt: skip
