"""Reading an input file safely: regular files only, a size cap, strict UTF-8.

The file is stat-ed before it is opened (a FIFO, a device such as /dev/zero or /dev/urandom, or
a symlink to one is refused without reading a byte) and opened with O_NONBLOCK, so a FIFO
swapped in after the check cannot hang the open; the open descriptor is checked again.
"""

from __future__ import annotations

import contextlib
import io
import os
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from genex_companion.files.errors import FileError

MAX_DOCUMENT_BYTES = 1024 * 1024
"""Mission and configuration files (YAML) [bytes]: the shipped ones are a few kB."""
MAX_PLAN_BYTES = 8 * 1024 * 1024
"""QGroundControl .plan files (JSON) [bytes]: surveys hold their generated items."""
MAX_TRUTH_CSV_BYTES = 512 * 1024 * 1024
"""The built-in vehicle's truth CSV [bytes]: streamed, about 10 h at 200 Hz."""
MAX_TLOG_BYTES = 2 * 1024 * 1024 * 1024
"""A .tlog [bytes]: streamed by pymavlink."""

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _size(n: int) -> str:
    return f"{n // (1024 * 1024)} MiB" if n % (1024 * 1024) == 0 else f"{n} bytes"


def require_regular_file(path: str | Path, error: type[FileError] = FileError, *,
                         max_bytes: int) -> None:  # fmt: skip
    """For files a library opens itself (a .tlog through pymavlink): a regular file of at
    most `max_bytes`, or `error`."""
    with _open_regular(path, error, max_bytes):
        pass


@contextlib.contextmanager
def _open_regular(path: str | Path, error: type[FileError], max_bytes: int) -> Iterator[int]:
    source = str(path)
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{source}: (file): expected a regular file, got {_kind(st.st_mode)}",
                        path=source)  # fmt: skip
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise error(f"{source}: cannot read the file ({exc.strerror or exc})",
                    path=source) from None  # fmt: skip
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):  # replaced between the stat and the open
            raise error(f"{source}: (file): expected a regular file, got {_kind(st.st_mode)}",
                        path=source)  # fmt: skip
        if st.st_size > max_bytes:
            raise error(f"{source}: (file): expected at most {_size(max_bytes)}, got "
                        f"{st.st_size} bytes", path=source)  # fmt: skip
        yield fd
    finally:
        os.close(fd)


def read_text(path: str | Path, error: type[FileError] = FileError, *,
              max_bytes: int = MAX_DOCUMENT_BYTES, kind: str = "UTF-8 text") -> str:  # fmt: skip
    """The whole file as text. Raises `error` (a FileError class) for a missing, unreadable,
    non-regular, oversized or non-UTF-8 file. `kind` names what was expected in that error."""
    source = str(path)
    with _open_regular(path, error, max_bytes) as fd:
        chunks = []
        total = 0
        try:
            while total <= max_bytes:
                chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
                if not chunk:
                    break
                chunks.append(chunk)
                total += len(chunk)
        except OSError as exc:
            raise error(f"{source}: cannot read the file ({exc.strerror or exc})",
                        path=source) from None  # fmt: skip
    if total > max_bytes:  # grew after the check
        raise error(f"{source}: (file): expected at most {_size(max_bytes)}", path=source)
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{source}: (file): expected {kind}, but it is not a UTF-8 text file "
                    f"(byte {exc.start})", path=source) from None  # fmt: skip


class _Limited(io.RawIOBase):
    """A raw reader over `fd` that stops with `fail()` once more than `max_bytes` were read
    (a regular file can still grow while it is read)."""

    def __init__(self, fd: int, max_bytes: int, fail) -> None:
        super().__init__()
        self.fd = fd
        self.left = max_bytes
        self.fail = fail

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        view = memoryview(buffer)
        n = os.readv(self.fd, [view[: min(len(view), self.left + 1)]])
        self.left -= n
        if self.left < 0:
            self.fail()
        return n


@contextlib.contextmanager
def open_stream(path: str | Path, error: type[FileError] = FileError, *,
                max_bytes: int = MAX_TRUTH_CSV_BYTES) -> Iterator[IO[str]]:  # fmt: skip
    """The file as a text stream (universal newlines off, for csv) read a buffer at a time,
    for files too big to hold as one string. Bytes that are not UTF-8 raise
    UnicodeDecodeError while reading: the caller knows the line and says so."""
    source = str(path)

    def too_big() -> None:
        raise error(f"{source}: (file): expected at most {_size(max_bytes)}", path=source)

    with _open_regular(path, error, max_bytes) as fd:
        raw = _Limited(fd, max_bytes, too_big)
        yield io.TextIOWrapper(io.BufferedReader(raw), encoding="utf-8", errors="strict",
                               newline="")  # fmt: skip
