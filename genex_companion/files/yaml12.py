"""YAML for the project's files: the YAML 1.2 core schema, bounded, without silent surprises.

PyYAML implements YAML 1.1, where `5e-1` is a string, `yes`/`on`/`off` are booleans, `1:30` is
the sexagesimal number 90 and `0777` is octal 511. Here plain scalars follow the YAML 1.2 core
schema (null, true/false, decimal/0o/0x integers, decimal floats, .inf, .nan), and the YAML 1.1
forms that a 1.1 reader would read as something else are refused with their line (quote them for
a string): yes/no/on/off booleans, sexagesimal and `_`-grouped numbers, 0b binary and 0-prefixed
octal integers. Dates stay strings (as in 1.2). Merge keys (`<<`) are plain keys.

Also refused: a key given twice (YAML 1.1 keeps the last silently, hiding an edit), nesting
deeper than MAX_DEPTH, more than MAX_NODES values with aliases expanded (a "billion laughs"
alias bomb), recursive aliases, integers longer than MAX_INT_DIGITS digits.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.events import AliasEvent, ScalarEvent

from genex_companion.files.errors import FileError
from genex_companion.files.reading import MAX_DOCUMENT_BYTES, read_text

MAX_DEPTH = 64
"""Nesting levels of sequences and mappings."""
MAX_NODES = 20_000
"""Values in a document, every alias counted as the values it stands for (the largest shipped
file holds a few hundred; parsing 20 000 takes about a second, docs/benchmarks.md)."""
MAX_INT_DIGITS = 20
"""Digits in an integer (2**64 has 20)."""

_YAML11_TAG = "tag:genex-companion,2026:yaml11"


class _Refused(yaml.MarkedYAMLError):
    pass


class Yaml12Loader(yaml.SafeLoader):
    """SafeLoader with the YAML 1.2 core schema and the bounds of this module."""

    yaml_implicit_resolvers: dict = {}  # noqa: RUF012 (PyYAML's class-level table, replaced)

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0
        self._sizes: dict[str, int] = {}

    def _count(self, n: int, mark: Any) -> None:
        self._nodes += n
        if self._nodes > MAX_NODES:
            raise _Refused(None, None, f"more than {MAX_NODES} values (an alias counts what it "
                           "expands to)", mark)  # fmt: skip

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(AliasEvent):
            event = self.peek_event()
            if event.anchor in self.anchors and event.anchor not in self._sizes:
                raise _Refused(None, None, f"a recursive alias *{event.anchor}", event.start_mark)
            self._count(self._sizes.get(event.anchor, 0), event.start_mark)
            return super().compose_node(parent, index)
        event = self.peek_event()
        level = 0 if isinstance(event, ScalarEvent) else 1  # depth counts containers
        self._depth += level
        if self._depth > MAX_DEPTH:
            raise _Refused(None, None, f"nested too deeply (more than {MAX_DEPTH} levels)",
                           event.start_mark)  # fmt: skip
        before = self._nodes
        self._count(1, event.start_mark)
        node = super().compose_node(parent, index)
        self._depth -= level
        if event.anchor is not None:
            self._sizes[event.anchor] = self._nodes - before
        return node

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:
                continue  # unhashable: the base class reports it
            if duplicate:
                raise ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        return super().construct_mapping(node, deep=deep)

    def construct_yaml12_int(self, node: yaml.ScalarNode) -> int:
        text = self.construct_scalar(node)
        digits = text.lstrip("+-")
        if len(digits) > MAX_INT_DIGITS:
            raise _Refused(None, None, f"an integer of at most {MAX_INT_DIGITS} digits, got "
                           f"{len(digits)} digits", node.start_mark)  # fmt: skip
        if digits.startswith(("0o", "0x")):
            return int(digits[2:], 8 if digits[1] == "o" else 16)
        return int(text, 10)

    def construct_yaml12_float(self, node: yaml.ScalarNode) -> float:
        text = self.construct_scalar(node).lower()
        if text.endswith((".inf", ".nan")):
            return float(text.replace(".", ""))
        return float(text)

    def construct_yaml11_form(self, node: yaml.ScalarNode) -> Any:
        text = self.construct_scalar(node)
        raise _Refused(None, None, f"{text!r} is a YAML 1.1 {_yaml11_kind(text)}, read "
                       "differently by YAML 1.1 and 1.2 readers (quote it for a string)",
                       node.start_mark)  # fmt: skip


def _yaml11_kind(text: str) -> str:
    if text.lower() in ("yes", "no", "on", "off"):
        return "boolean (write true or false)"
    if ":" in text:
        return "sexagesimal number (write it in decimal)"
    return "number (write it in decimal, without _)"


_NUMBER_START = list("-+0123456789")
# Order matters within a first character: the first pattern that matches wins. YAML 1.1-only
# integer forms come before the 1.2 float pattern, which would read `0777` as 777.0.
_RESOLVERS = (
    ("tag:yaml.org,2002:null", r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    ("tag:yaml.org,2002:bool", r"true|True|TRUE|false|False|FALSE", list("tTfF")),
    ("tag:yaml.org,2002:int", r"[-+]?(?:0|[1-9][0-9]*)|0o[0-7]+|0x[0-9a-fA-F]+", _NUMBER_START),
    # YAML 1.1 only (PyYAML's own patterns), refused:
    (_YAML11_TAG, r"yes|Yes|YES|no|No|NO|on|On|ON|off|Off|OFF", list("yYnNoO")),
    (_YAML11_TAG, r"[-+]?0b[0-1_]+|[-+]?0[0-9_]+|[-+]?0x[0-9a-fA-F_]+|[-+]?[0-9][0-9_]*"
     r"|[-+]?[1-9][0-9_]*(?::[0-5]?[0-9])+", _NUMBER_START),
    ("tag:yaml.org,2002:float",
     r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)"
     r"|\.(?:nan|NaN|NAN)", [*_NUMBER_START, "."]),
    (_YAML11_TAG, r"[-+]?(?:[0-9][0-9_]*)?\.[0-9_]*(?:[eE][-+][0-9]+)?"
     r"|[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*", [*_NUMBER_START, "."]),
)  # fmt: skip
for _tag, _pattern, _first in _RESOLVERS:
    Yaml12Loader.add_implicit_resolver(_tag, re.compile(f"^(?:{_pattern})$"), _first)
Yaml12Loader.add_constructor("tag:yaml.org,2002:int", Yaml12Loader.construct_yaml12_int)
Yaml12Loader.add_constructor("tag:yaml.org,2002:float", Yaml12Loader.construct_yaml12_float)
Yaml12Loader.add_constructor(_YAML11_TAG, Yaml12Loader.construct_yaml11_form)


def parse_yaml(text: str, source: str, error: type[FileError] = FileError) -> Any:
    """One YAML document -> Python data. Raises `error` with one line:
    `SOURCE: (file): expected valid YAML, PROBLEM at line L, column C`."""
    try:
        return yaml.load(text, Loader=Yaml12Loader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = exc.problem or exc.context or "invalid YAML"
        if isinstance(exc, ComposerError | ConstructorError | _Refused) and exc.context:
            problem = f"{exc.context}: {problem}" if exc.problem else exc.context
        raise error(f"{source}: (file): expected valid YAML, {problem}{where}",
                    path=source) from None  # fmt: skip
    except yaml.reader.ReaderError as exc:
        char = exc.character if isinstance(exc.character, int) else ord(exc.character)
        raise error(
            f"{source}: (file): expected valid YAML, a character YAML does not allow "
            f"(#x{char:04x}) at character {exc.position + 1}",
            path=source,
        ) from None
    except yaml.YAMLError as exc:
        raise error(f"{source}: (file): expected valid YAML, {exc}", path=source) from None
    except RecursionError:  # a deep structure below the composer's depth bound
        raise error(f"{source}: (file): expected valid YAML, nested too deeply",
                    path=source) from None  # fmt: skip


def load_yaml(path: str | Path, error: type[FileError] = FileError, *,
              max_bytes: int = MAX_DOCUMENT_BYTES) -> Any:  # fmt: skip
    """Read (reading.read_text) and parse (parse_yaml) a YAML file."""
    return parse_yaml(read_text(path, error, max_bytes=max_bytes, kind="YAML (UTF-8 text)"),
                      str(path), error)  # fmt: skip
