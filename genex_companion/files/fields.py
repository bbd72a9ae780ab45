"""The field checker: validating parsed data once, at the edge, with one-line errors.

Every error reads `FILE: FIELD: expected WHAT[, got VALUE]`; VALUE is shown bounded (a huge or
deeply shared structure is never printed whole) and the whole line is escaped (errors.one_line).
"""

from __future__ import annotations

import math
import reprlib
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn

from genex_companion.files.errors import FileError

_NOTHING = object()
_REPR = reprlib.Repr()
_REPR.maxlevel = 3
_REPR.maxstring = 50
_REPR.maxother = 50
_REPR.maxlong = 30
for _name in ("maxlist", "maxtuple", "maxdict", "maxset"):
    setattr(_REPR, _name, 6)


def show(value: Any) -> str:
    """A short, bounded repr of a user's value for an error message."""
    text = _REPR.repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def where(fld: str, key: Any) -> str:
    """The field name of `key` inside `fld` ("(top level)" has no prefix)."""
    return str(key) if fld in ("", "(top level)") else f"{fld}.{key}"


class Fields:
    """Checks values of one file; every failure raises `error` (a FileError class)."""

    def __init__(self, source: str, error: type[FileError] = FileError) -> None:
        self.source = source
        self.error = error

    def fail(self, fld: str, expected: str, got: Any = _NOTHING) -> NoReturn:
        tail = "" if got is _NOTHING else f", got {show(got)}"
        raise self.error(f"{self.source}: {fld}: expected {expected}{tail}",
                         path=self.source, field=fld)  # fmt: skip

    def mapping(self, value: Any, fld: str, allowed: Sequence[str] | None = None,
                *, what: str = "a mapping (key: value)") -> Mapping[Any, Any]:  # fmt: skip
        """`value` as a mapping whose keys are all in `allowed` (None: any key)."""
        if not isinstance(value, Mapping):
            self.fail(fld, what, value)
        if allowed is not None:
            for key in value:
                if key not in allowed:
                    self.fail(where(fld, key), f"a known key (one of: {', '.join(allowed)})")
        return value

    def required(self, m: Mapping[Any, Any], key: str, fld: str) -> Any:
        if key not in m:
            self.fail(fld, "this key to be present")
        return m[key]

    def sequence(self, value: Any, fld: str, what: str, *, max_items: int | None = None) -> list:
        """`value` as a list (YAML sequence / JSON array) of at most `max_items` entries."""
        if not isinstance(value, list | tuple):
            self.fail(fld, what, value)
        if max_items is not None and len(value) > max_items:
            self.fail(fld, f"at most {max_items} entries, got {len(value)}")
        return list(value)

    def number(self, value: Any, fld: str, *, minimum: float | None = None,
               maximum: float | None = None, exclusive: bool = False,
               magnitude: float | None = None) -> float:  # fmt: skip
        """A finite real number (bool is not one) in [minimum, maximum] (`exclusive`: the
        minimum itself is refused), of absolute value <= `magnitude`."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(fld, "a number", value)
        try:
            x = float(value)
        except OverflowError:  # an integer beyond a double
            self.fail(fld, "a finite number", value)
        if not math.isfinite(x):
            self.fail(fld, "a finite number", value)
        if magnitude is not None and abs(x) > magnitude:
            self.fail(fld, f"a number of magnitude <= {magnitude:g}", value)
        if maximum is not None and x > maximum:
            self.fail(fld, f"a number <= {maximum:g}", value)
        if minimum is not None and (x <= minimum if exclusive else x < minimum):
            self.fail(fld, f"a number {'>' if exclusive else '>='} {minimum:g}", value)
        return x

    def integer(self, value: Any, fld: str, *, minimum: int | None = None,
                maximum: int | None = None, what: str = "an integer") -> int:  # fmt: skip
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(fld, what, value)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            self.fail(fld, what, value)
        return value

    def boolean(self, value: Any, fld: str) -> bool:
        if not isinstance(value, bool):
            self.fail(fld, "true or false", value)
        return value

    def string(self, value: Any, fld: str, choices: Sequence[str] | None = None) -> str:
        if choices is not None and value not in choices:
            self.fail(fld, f"one of {', '.join(choices)}", value)
        if not isinstance(value, str):
            self.fail(fld, "a string", value)
        return value
