"""Our own messages on stderr, filtered by ``cosim --log-level {error,warning,info,debug}``.

Every message goes through the ``cosim`` logger of :mod:`logging`:
  * ``warning``: something a user should know about a result (``warning: ...``): a limit
    crossed, a step far from the scenario's, a cache not kept;
  * ``info`` (the command line's default): what the tool is doing (``cosim: ...``): the
    FMUs built, earlier results replaced, the progress bar;
  * ``debug``: how it does it (``cosim: debug: ...``): which FMUs and cache entries a run
    uses, its grid, each phase's time, and every message the FMUs logged.
An error ends a command and is always printed (:func:`cosim.cli.main`). Results go to
stdout at every level. In Python (``cosim.simulate``) nothing is configured: the logger
then follows the application's logging set-up, and without one Python prints warnings
only.
"""
from __future__ import annotations

import logging
import sys

LEVELS = ("error", "warning", "info", "debug")
log = logging.getLogger("cosim")

_PREFIX = {logging.DEBUG: "cosim: debug: ", logging.INFO: "cosim: ",
           logging.WARNING: "warning: ", logging.ERROR: "cosim: error: "}


class _Format(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return _PREFIX.get(record.levelno, "cosim: ") + record.getMessage()


def configure(level: str = "info") -> None:
    """Print the ``cosim`` logger's messages at ``level`` and above on stderr."""
    handler = logging.StreamHandler(sys.stderr)  # flushes after each message
    handler.setFormatter(_Format())
    log.handlers[:] = [handler]
    log.setLevel(level.upper())
    log.propagate = False  # printed once, in our format, whatever the root logger does


def shows(level: str) -> bool:
    """Whether a message at ``level`` would be printed (the progress bar is info)."""
    return log.isEnabledFor(getattr(logging, level.upper()))
