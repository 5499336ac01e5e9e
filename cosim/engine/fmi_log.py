"""``--fmi-log FILE`` and ``simulate(fmi_log=FILE)``: every FMI call the master makes, with
its arguments and status, and every message the FMUs log, in one text file.

One line a call, in fmpy's ``fmi_call_logger`` format, after the instance's name::

    plant: fmi2DoStep(component=0x..., currentCommunicationPoint=9.1e+08, ...) -> OK
    controller: fmi2GetReal(component=0x..., vr=[7, 8], nvr=2, value=[0.1, 0.2]) -> OK
    plant: [OK] ReservoirPlant: stepping path C kernel: 29 of 30 steps ran in C ...

The stepping loop's calls are logged too: with a log open, :meth:`FmuInstance.bound`
and :meth:`FmuInstance.fast` return wrappers that log what the bare ctypes call did (a
formatted line a call; without a log they are the bare calls and cost nothing). The
FMUs' debug logging is always on (fmi2Instantiate with loggingOn = fmi2True): the master
reads every message to tell a refused call from an accepted one, and the log file gets
them as they come. Values are those after the call (fmpy's convention): an fmi2GetReal
shows what it read.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import TextIO

_sink: TextIO | None = None


@contextlib.contextmanager
def fmi_calls_to(path: str | Path | None):
    """Log the FMI calls of every instance made inside the block to ``path`` (None:
    nothing). The file is written as the calls happen, so a failed run keeps its log."""
    global _sink
    if path is None:
        yield None
        return
    previous = _sink
    try:
        file = open(path, "w", encoding="utf-8", buffering=1)
    except OSError as exc:
        raise OSError(f"FMI log {path}: cannot write it ({exc.strerror or exc})") from None
    with file:
        _sink = file
        try:
            yield file
        finally:
            _sink = previous


def check_path(path: str | Path, option: str = "--fmi-log") -> None:
    """Refuse, before any work, a log whose folder is missing or not writable."""
    folder = Path(path).parent
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: its folder {folder} does not exist")
    if Path(path).is_dir() or not os.access(folder, os.W_OK):
        raise ValueError(f"{option} {path}: cannot write a file there")


def sink() -> TextIO | None:
    """The open call log, if any: an instance made now logs into it."""
    return _sink
