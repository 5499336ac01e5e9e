"""Files written whole or not at all: every file the tool writes goes through here.

A file is written beside its target as ``NAME.<random>.partial`` (``STEM.<random>.partial
.SUFFIX`` for a figure, so the format is still known by its suffix) and renamed onto the
target when it is complete; on any error or interrupt the partial file is removed. A
reader never sees half a file. ``durable=True`` also flushes it to disk before the
rename (checkpoints).

The output folder may be one that other users can write to. A fixed partial name let
them plant a symlink there that the writer followed (a run as root overwrote a file the
link pointed to), so each partial is created new, under a name no one can guess, with
``O_CREAT | O_EXCL | O_NOFOLLOW``: a file or link already there is never opened. Its
name keeps ``.partial``, which is how the interrupt handling finds what to remove
(:mod:`cosim.interrupt`). The rename replaces a link planted at the target itself, it
never writes through it.
"""
from __future__ import annotations

import hashlib
import os
import secrets
from contextlib import contextmanager
from pathlib import Path

_NEW = os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_TRIES = 100


class PartialFileError(OSError):
    """A partial file that was not ours when it was to be renamed; nothing was renamed."""


def partial_pattern(path: Path, keep_suffix: bool = False) -> str:
    """The glob of ``path``'s partial files (to remove those a killed process left)."""
    path = Path(path)
    if keep_suffix:
        return f"{path.stem}.*.partial{path.suffix}"
    return f"{path.name}.*.partial"


def partial_of(path: Path, keep_suffix: bool = False, shared: bool = False) -> Path:
    """A partial file of ``path`` that exists now (the first by name), else the fixed
    name partials had, which none is written under: for looking, never for writing."""
    path = Path(path)
    found = sorted(path.parent.glob(partial_pattern(path, keep_suffix)))
    if found:
        return found[0]
    if keep_suffix:
        return path.with_name(f"{path.stem}.partial{path.suffix}")
    return path.with_name(path.name + ".partial")


def _partial_name(path: Path, keep_suffix: bool) -> Path:
    token = secrets.token_hex(6)
    if keep_suffix:
        return path.with_name(f"{path.stem}.{token}.partial{path.suffix}")
    return path.with_name(f"{path.name}.{token}.partial")


def create_new(path: Path, flags: int = os.O_WRONLY) -> int:
    """A descriptor of a file created at ``path`` now, by this call: an existing file or
    a symlink there (dangling or not) is refused with FileExistsError, never opened."""
    return os.open(path, flags | _NEW, 0o666)


def _create_partial(path: Path, keep_suffix: bool) -> tuple[int, Path]:
    for _ in range(_TRIES):
        partial = _partial_name(path, keep_suffix)
        try:
            return create_new(partial, os.O_RDWR), partial
        except FileExistsError:
            continue  # a name someone took (or planted): draw another
    raise FileExistsError(f"{path}: no free partial file name beside it after {_TRIES} "
                          f"tries")


def _same_file(fd: int, partial: Path) -> bool:
    try:
        there = os.stat(partial, follow_symlinks=False)
    except FileNotFoundError:
        return False
    ours = os.fstat(fd)
    return (there.st_dev, there.st_ino) == (ours.st_dev, ours.st_ino)


@contextmanager
def _publishing(path: Path, keep_suffix: bool, durable: bool):
    """(descriptor, name) of a new partial beside ``path``, renamed onto it when the block
    ends, removed (while it is still ours) when the block raises."""
    fd, partial = _create_partial(path, keep_suffix)
    try:
        yield fd, partial
        if durable:
            os.fsync(fd)
        os.replace(partial, path)
    except BaseException:
        if _same_file(fd, partial):
            partial.unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)


@contextmanager
def replacing(path: Path, durable: bool = False, keep_suffix: bool = False,
              shared: bool = False):
    """Yields the partial path to write (a new, empty file); renames it onto ``path`` on
    success. Every partial name is this call's own, so writers side by side (the user
    cache) never share one; ``shared`` is kept for the callers that say so."""
    path = Path(path)
    with _publishing(path, keep_suffix, durable) as (fd, partial):
        yield partial
        # the caller wrote through the name: if someone swapped the file under it, what
        # is there now is not what was written, and must not be published
        if not _same_file(fd, partial):
            raise PartialFileError(f"{partial}: replaced by another file while it was "
                                   f"written; {path.name} was not written")


def atomic_write(path: Path, data: str | bytes, durable: bool = False,
                 shared: bool = False) -> Path:
    """``data`` as the whole of ``path``, through a partial file written by its own
    descriptor (never reopened by name)."""
    path = Path(path)
    if isinstance(data, str):
        data = data.encode("utf-8")
    with _publishing(path, False, durable) as (fd, _):
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    return path


def open_new(path: Path, mode: str = "wb"):
    """``path`` opened for writing as a file made now (``results.csv.partial``, whose
    name resume looks for): a stale file or a link at the name is removed first (unlink
    never follows a link), and a new one planted in between is refused, not opened."""
    path = Path(path)
    path.unlink(missing_ok=True)
    return os.fdopen(create_new(path, os.O_RDWR if "+" in mode else os.O_WRONLY), mode)


def open_append(path: Path, mode: str = "a", **kwargs):
    """``path`` opened to append to, made if missing; a symlink there is refused (OSError
    ELOOP), not appended through: the sweep's ``samples.jsonl``."""
    flags = os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) \
        | getattr(os, "O_CLOEXEC", 0)
    return os.fdopen(os.open(path, flags, 0o666), mode, **kwargs)


def open_existing(path: Path, mode: str = "rb+"):
    """``path`` opened for update only if it is the file itself, not a symlink (which is
    refused with OSError ELOOP): the partial results a resume continues."""
    flags = (os.O_RDWR if "+" in mode else os.O_RDONLY) | getattr(os, "O_NOFOLLOW", 0) \
        | getattr(os, "O_CLOEXEC", 0)
    return os.fdopen(os.open(path, flags), mode)


def sha256_of(path: Path) -> str:
    """The sha256 of a file's bytes, read a MiB at a time."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
