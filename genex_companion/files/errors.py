"""FileError: the base of every input file's error (mission, configs, .plan, truth CSV).

Its text is always one printable line: a user-written key or a file name holding a newline or
an ANSI escape is shown escaped, so an error can neither span lines nor drive the terminal.
"""

from __future__ import annotations


def one_line(text: str) -> str:
    """`text` with every non-printable character (newline, tab, ESC, ...) escaped."""
    if text.isprintable():
        return text
    out = []
    for ch in text:
        if ch.isprintable():
            out.append(ch)
        elif ord(ch) < 0x100:
            out.append(f"\\x{ord(ch):02x}")
        elif ord(ch) < 0x10000:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(f"\\U{ord(ch):08x}")
    return "".join(out)


class FileError(ValueError):
    """An input file that cannot be used. str() is one line: `FILE: FIELD: expected ...`.

    path: the file as given; field: the field at fault (None for the file as a whole)."""

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None):
        super().__init__(one_line(message))
        self.path = path
        self.field = field
