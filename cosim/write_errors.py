"""Write errors that name their file.

A write that fails on a full disk (or past a file-size limit) raises an ``OSError`` with
no file name: "[Errno 28] No space left on device" alone, with a results folder of
several files. :func:`naming` gives such an error the file it was writing.
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path


@contextmanager
def naming(path: Path):
    try:
        yield
    except OSError as exc:
        if exc.filename is not None or exc.errno is None or str(path) in str(exc):
            raise
        raise OSError(exc.errno, exc.strerror, str(path)) from None
