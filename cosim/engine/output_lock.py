"""One writer per output folder: an exclusive lock on the folder itself.

Two ``cosim run`` into one ``--out`` interleaved their files: a run could exit 0 while the
folder held a results.csv of neither run, or the other run's. A command that writes into
a folder first takes an ``flock`` on the folder (its directory, opened read-only), so the
lock is keyed by the folder whatever path names it (a symlink, ``a/../a``) and leaves no
file behind. It is released when the holder closes it or ends, however it ends (the
kernel drops it with the last descriptor, a SIGKILL included).

The row writer of :mod:`cosim.results.row_writer` is a forked child and shares the lock: after
a SIGKILL of its parent it finishes writing what it was sent, and a resume must not cut
the file meanwhile. So a second writer waits up to :data:`GRACE_S` for the lock (that
child is done in well under a second) before it is refused in one line. Within a process
the lock is re-entrant: ``cosim run`` takes it when it checks ``--out``, before any work,
and the run into the folder takes it again. Where the file system has no locks (some
network mounts) writers are not serialised, as for the FMU builds.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

#: how long [s] a writer waits for a folder before it is refused
GRACE_S = 3.0
_POLL_S = 0.05

# (st_dev, st_ino) -> [descriptor, holds]: this process's locks
_held: dict[tuple[int, int], list[int]] = {}


class FolderInUse(ValueError):
    """Another process writes into the folder; the message names it."""


def acquire(folder: Path, option: str = "--out") -> tuple[int, int] | None:
    """Lock ``folder`` (which must exist) for this process; the key to :func:`release`,
    None where the file system has no locks."""
    try:
        import fcntl
    except ImportError:  # Windows: not serialised
        return None
    fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    st = os.fstat(fd)
    key = (st.st_dev, st.st_ino)
    if key in _held:
        os.close(fd)
        _held[key][1] += 1
        return key
    deadline = time.monotonic() + GRACE_S
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            if time.monotonic() >= deadline:
                os.close(fd)
                raise FolderInUse(f"{option + ' ' if option else ''}{folder}: another "
                                  f"cosim command is writing there; wait for it to end "
                                  f"or choose another folder") from None
            time.sleep(_POLL_S)
        except OSError:  # no locks on this file system
            os.close(fd)
            return None
    _held[key] = [fd, 1]
    return key


def release(key: tuple[int, int] | None) -> None:
    """Give back one hold of :func:`acquire`; the lock goes with the last."""
    if key is None or key not in _held:
        return
    entry = _held[key]
    entry[1] -= 1
    if entry[1] == 0:
        del _held[key]
        os.close(entry[0])


class OutputFolderError(ValueError):
    """An output folder that cannot be written; the message names it."""


#: the folders :func:`check_writable` created, outermost first: removed again, if still
#: empty, when the command fails (:func:`remove_made_folders`)
made: list[Path] = []


def check_writable(out: Path, option: str = "--out", parents: bool = False) -> Path:
    """Refuse an output folder that cannot be written, or that another command writes,
    before any simulation: a real write probe, since root ignores permission bits. The
    folder's lock (:mod:`cosim.engine.output_lock`) is then this process's until it ends. A
    folder whose parent does not exist is refused unless ``parents`` (the default
    results/NAME): a mistyped --out made a whole tree."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"{option} {out}: is a file, not a folder; name a folder")
    if not parents and not out.parent.is_dir():
        raise OutputFolderError(f"{option} {out}: its folder {out.parent} does not exist; "
                                f"create it first or name another")
    missing = [p for p in (out, *out.parents) if not p.exists()][::-1]
    try:
        out.mkdir(parents=True, exist_ok=True)
        made.extend(p for p in missing if p.is_dir())
        acquire(out, option)
        fd, probe = tempfile.mkstemp(prefix=".cosim-write-probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputFolderError(f"{option} {out}: cannot write there ({exc.strerror or exc}); "
                                f"choose another folder") from None
    return out


def remove_made_folders() -> None:
    """The folders :func:`check_writable` made, removed where still empty (a command
    that failed or was interrupted before writing there leaves none behind)."""
    for path in reversed(made):
        try:
            path.rmdir()
        except OSError:  # not empty, or gone: kept
            pass
    made.clear()
