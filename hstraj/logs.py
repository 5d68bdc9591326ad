"""The ``hstraj`` logger: what the command line prints, and more with ``--verbose``.

Every module logs to a child of the ``hstraj`` logger (``logging.getLogger(__name__)``); the
library adds no handler of its own (a `logging.NullHandler` on ``hstraj``), so an
application decides what to show. The command line calls `configure_cli_logging`: INFO
messages (the plan summary, the files written) go to stdout as plain lines, warnings and
errors to stderr prefixed ``hstraj: warning:``, DEBUG (``--verbose``) to stderr prefixed by
the module.
"""

from __future__ import annotations

import logging
import sys
from typing import TextIO

__all__ = ["configure_cli_logging"]

_ROOT = "hstraj"


class _CurrentStream(logging.StreamHandler):
    """A handler writing to the *current* sys.stdout or sys.stderr (swapped by test runners)."""

    def __init__(self, name: str) -> None:
        super().__init__()
        self._name = name

    @property
    def stream(self) -> TextIO:
        stream: TextIO = getattr(sys, self._name)
        return stream

    @stream.setter
    def stream(self, value: TextIO) -> None:  # StreamHandler.__init__ assigns it
        pass


class _Format(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"hstraj: {record.levelname.lower()}: {text}"
        if record.levelno < logging.INFO:
            return f"[{record.name}] {text}"
        return text


def configure_cli_logging(*, quiet: bool = False, verbose: bool = False) -> logging.Logger:
    """Route the ``hstraj`` logger to the terminal, as the command line shows it.

    Args:
        quiet: warnings and errors only.
        verbose: DEBUG messages too (what was loaded, each stage's time, each file).

    Returns:
        The ``hstraj`` logger. Calling this again replaces the handlers it added before.
    """
    logger = logging.getLogger(_ROOT)
    for handler in list(logger.handlers):
        if isinstance(handler, _CurrentStream):
            logger.removeHandler(handler)
    out, err = _CurrentStream("stdout"), _CurrentStream("stderr")
    out.addFilter(lambda r: logging.INFO <= r.levelno < logging.WARNING)
    err.addFilter(lambda r: r.levelno >= logging.WARNING or r.levelno < logging.INFO)
    for handler in (out, err):
        handler.setFormatter(_Format())
        logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False
    return logger
