"""Files written whole or not at all: every file the tool writes goes through here.

A file is written beside its target as ``NAME.partial`` (``NAME.partial.png`` for a
figure, so the format is still known by its suffix) and renamed onto the target when it
is complete; on any error or interrupt the partial file is removed. A reader never sees
half a file. ``durable=True`` also flushes it to disk before the rename (checkpoints).
"""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path


def partial_of(path: Path, keep_suffix: bool = False, shared: bool = False) -> Path:
    path = Path(path)
    if keep_suffix:
        return path.with_name(f"{path.stem}.partial{path.suffix}")
    return path.with_name(path.name + (f".{os.getpid()}.partial" if shared else ".partial"))


@contextmanager
def replacing(path: Path, durable: bool = False, keep_suffix: bool = False,
              shared: bool = False):
    """Yields the partial path to write; renames it onto ``path`` on success.
    ``shared``: other processes may write ``path`` at the same time (the user cache), so
    the partial name carries this process's id and two writers never share one."""
    path = Path(path)
    partial = partial_of(path, keep_suffix, shared)
    try:
        yield partial
        if durable:
            with open(partial, "rb+") as f:
                os.fsync(f.fileno())
        os.replace(partial, path)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise


def atomic_write(path: Path, data: str | bytes, durable: bool = False,
                 shared: bool = False) -> Path:
    with replacing(path, durable, shared=shared) as partial:
        if isinstance(data, bytes):
            partial.write_bytes(data)
        else:
            partial.write_text(data, encoding="utf-8")
    return Path(path)
