"""structlog set-up: JSON lines when stdout is not a terminal (journal, Docker, tests), readable
coloured lines on a terminal. One call at start-up; modules then use `structlog.get_logger()`."""

from __future__ import annotations

import logging
import sys

import structlog


def configure(json: bool | None = None, level: int = logging.INFO, stream=None) -> None:
    """json: force JSON (True) or console lines (False); None = JSON unless stdout is a TTY."""
    stream = sys.stdout if stream is None else stream
    if json is None:
        json = not stream.isatty()
    processors: list = [
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
    ]
    if json:
        processors += [
            structlog.processors.format_exc_info,
            structlog.processors.JSONRenderer(),
        ]
    else:
        processors.append(structlog.dev.ConsoleRenderer(colors=stream.isatty()))
    structlog.configure(
        processors=processors,
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=structlog.PrintLoggerFactory(file=stream),
        cache_logger_on_first_use=False,
    )
