"""Reading the project's input files, one behaviour for all of them (docs/missions.md, "The
YAML dialect and the file limits").

- reading: regular files only, a size cap, UTF-8 (reading.read_text, reading.open_stream);
- yaml12: YAML 1.2 with bounded nesting and alias expansion, duplicate keys refused;
- jsonfile: JSON with the same bounds (QGroundControl .plan files);
- fields: the field checker whose errors are one line, `FILE: FIELD: expected ...`;
- errors: FileError, the base of every file's error class, and the one-line escaping.
"""

from genex_companion.files.errors import FileError, one_line

__all__ = ["FileError", "one_line"]
