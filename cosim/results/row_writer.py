"""results.csv's rows formatted on the other core.

Each number of a results file is written to 12 significant digits
(:data:`cosim.results.table.RESULT_DIGITS`), one format operation a block, 0.2 us a number here
(``repr`` took 0.4-0.8): a 31-year run at H = 1 day has 0.76 M of them, which took as
long to format as the closed loop took to run. Where the
system can fork (Linux), :class:`ForkedWriter` hands the raw float64 rows through a pipe
(8 bytes a number, milliseconds for a whole run) to a child process that formats and
writes them, so the run and its file take the time of the slower of the two instead of
their sum. Elsewhere :class:`InlineWriter` formats them in the calling process. The bytes
are the same either way (tests/master/test_row_writer.py).

The child (:func:`cosim.forked.fork`) inherits the open file (and its offset) and nothing
else of use: it ignores SIGINT, so that Ctrl-C is the parent's decision, never touches an
FMU and leaves with ``os._exit``, so no exit handler of the parent (an FMU's cleanup, a
temporary folder) runs twice. It ends when the pipe closes: at the end of the run, or
when the parent dies, after writing what it was sent. A write error in the child (a full
disk) reaches the parent as an ``OSError`` with the child's reason, at the next
:meth:`sync` or at :meth:`close`.
"""
from __future__ import annotations

import os
import signal
import struct

import numpy as np

from ..forked import fork
from .table import RESULT_DIGITS, format_rows

_ROWS, _SYNC = b"R", b"S"
_MESSAGE = struct.Struct("<cq")  # kind, number of rows
_ANSWER = struct.Struct("<q")  # the file's length after a sync; -1: an error follows
_PIPE_BYTES = 1 << 20  # a block of rows fits (Linux allows this size unprivileged)


class InlineWriter:
    """Formats in the calling process; the interface of :class:`ForkedWriter`."""

    def __init__(self, file, n_columns: int, dates=None):
        self.file, self.dates = file, dates

    def write(self, rows: np.ndarray) -> None:
        dates = None if self.dates is None else self.dates(rows[:, 0])
        self.file.write(format_rows(rows, RESULT_DIGITS, dates).encode())

    def sync(self) -> int:
        self.file.flush()
        os.fsync(self.file.fileno())
        return self.file.tell()

    def close(self, completed: bool) -> None:
        self.file.close()


class ForkedWriter:
    """The rows of ``file`` (opened by the caller, positioned where rows go) written by a
    child process. ``close(completed=False)`` stops the child without waiting for what
    it has not written yet (the caller removes or truncates the file). ``name``: the
    file's, for errors (a file opened from a descriptor has none of its own)."""

    def __init__(self, file, n_columns: int, name: str | None = None, dates=None):
        own = getattr(file, "name", None)
        self.name = name or (os.path.basename(own) if isinstance(own, str) else "rows")
        file.flush()
        rows_r, rows_w = os.pipe()
        answers_r, answers_w = os.pipe()
        try:
            import fcntl
            fcntl.fcntl(rows_w, fcntl.F_SETPIPE_SZ, _PIPE_BYTES)
        except (ImportError, AttributeError, OSError):
            pass  # a smaller pipe only makes the run wait more often for the child

        def child():
            os.close(rows_w)
            os.close(answers_r)
            _child(file.fileno(), rows_r, answers_w, n_columns, dates)
        try:
            pid = fork(child)
        except OSError:  # no process to spare: the caller writes inline instead
            for fd in (rows_r, rows_w, answers_r, answers_w):
                os.close(fd)
            raise
        os.close(rows_r)
        os.close(answers_w)
        file.close()  # the child writes it from now on
        self.pid = pid
        self.rows = open(rows_w, "wb")
        self.answers = open(answers_r, "rb")

    def write(self, rows: np.ndarray) -> None:
        self._send(_ROWS, np.ascontiguousarray(rows, dtype=float))

    def sync(self) -> int:
        self._send(_SYNC)
        answer = self.answers.read(_ANSWER.size)
        if len(answer) < _ANSWER.size or _ANSWER.unpack(answer)[0] < 0:
            self._failed(answer)
        return _ANSWER.unpack(answer)[0]

    def close(self, completed: bool) -> None:
        if self.pid is None:
            return
        if not completed:  # first: the rows still in the pipe need no reader
            os.kill(self.pid, signal.SIGKILL)
        try:
            self.rows.close()
        except BrokenPipeError:  # the child has gone (its reason follows, if any)
            pass
        pid, self.pid = self.pid, None
        _, status = os.waitpid(pid, 0)
        try:
            if completed and status != 0:
                self._failed()
        finally:
            self.answers.close()

    def _send(self, kind: bytes, rows: np.ndarray | None = None) -> None:
        n = 0 if rows is None else len(rows)
        try:
            self.rows.write(_MESSAGE.pack(kind, n))
            if n:
                self.rows.write(memoryview(rows).cast("B"))
            self.rows.flush()
        except BrokenPipeError:
            self._failed()

    def _failed(self, read: bytes = b""):
        answer = read + self.answers.read()
        failure = _ANSWER.pack(-1)
        reason = answer[len(failure):].decode("utf-8", "replace") \
            if answer.startswith(failure) else "the writer process ended without a reason"
        raise OSError(f"writing {self.name}: {reason}")


def _child(fd: int, rows_r: int, answers_w: int, n_columns: int, dates) -> None:
    rows = open(rows_r, "rb")
    answers = open(answers_w, "wb", buffering=0)
    try:
        out = InlineWriter(open(os.dup(fd), "wb"), n_columns, dates)
        row_bytes = 8 * n_columns
        while True:
            head = rows.read(_MESSAGE.size)
            if len(head) < _MESSAGE.size:
                break  # the parent closed the pipe: the run is over
            kind, n = _MESSAGE.unpack(head)
            if kind == _ROWS:
                data = rows.read(n * row_bytes)
                if len(data) < n * row_bytes:
                    break  # the parent died mid-message: write nothing of it
                out.write(np.frombuffer(data).reshape(n, n_columns))
            else:
                answers.write(_ANSWER.pack(out.sync()))
        out.close(completed=True)
    except BaseException as exc:
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        answers.write(_ANSWER.pack(-1) + reason.encode("utf-8", "replace"))
        raise
