"""A process, forked before ``cosim run``'s loop, that draws its figures after it.

Drawing the figures cost as much as the run: matplotlib's import (0.4-0.6 s here) and
its first text layout, then about 0.3 s a figure. :class:`FigureWorkers` forks a child
(:func:`cosim.forked.fork`: SIGINT ignored, SIGTERM ends it) once the scientific stack
is imported, so it imports matplotlib and draws a throw-away figure on the other core
while the run steps. After the run, :meth:`draw` sends it the result (its table,
baseline and summary, pickled: milliseconds); the child draws the figures on both cores
as ``cosim plot`` does (:func:`cosim.results.plots.plot_result` with ``processes=2``: it forks
once more, with matplotlib imported and warm), and :meth:`draw` waits for it. The
figures are complete when ``draw`` returns, as before: the command's files are all there
when it ends. Where the system cannot fork, or the child has gone, they are drawn here.
"""
from __future__ import annotations

import os
import pickle
import signal
import struct
from pathlib import Path

from ..forked import answer_value, answered, can_fork, fork

_LENGTH = struct.Struct("<q")


def _send(fd_file, payload: bytes) -> None:
    fd_file.write(_LENGTH.pack(len(payload)) + payload)
    fd_file.flush()


def _receive(fd_file) -> bytes | None:
    head = fd_file.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    n = _LENGTH.unpack(head)[0]
    data = fd_file.read(n)
    return data if len(data) == n else None


class _Child:
    def __init__(self):
        to_child_r, self._to_child_w = os.pipe()
        self._from_child_r, from_child_w = os.pipe()

        def serve():
            os.close(self._to_child_w)
            os.close(self._from_child_r)
            with open(to_child_r, "rb") as requests, open(from_child_w, "wb") as answers:
                from .plots import plot_result, warm
                warm()
                request = _receive(requests)
                if request is None:
                    return  # the run failed or was interrupted: nothing to draw
                result, out_dir = pickle.loads(request)
                _send(answers, answered(lambda: plot_result(result, out_dir, processes=2)))
        self.pid = fork(serve)
        os.close(to_child_r)
        os.close(from_child_w)
        self.requests = open(self._to_child_w, "wb")
        self.answers = open(self._from_child_r, "rb")

    def ask(self, payload: bytes) -> bool:
        try:
            _send(self.requests, payload)
            return True
        except BrokenPipeError:  # the child has gone: the caller draws its share
            return False

    def answer(self) -> bytes | None:
        return _receive(self.answers) or None

    def close(self, stop: bool) -> None:
        if stop and self.pid is not None:
            os.kill(self.pid, signal.SIGTERM)
        for f in (self.requests, self.answers):
            try:
                f.close()
            except BrokenPipeError:
                pass
        if self.pid is not None:
            os.waitpid(self.pid, 0)
            self.pid = None


class FigureWorkers:
    """``with FigureWorkers() as figures: ...; figures.draw(result, out)``. ``enabled``
    False (``--no-plots``) forks nothing."""

    def __init__(self, enabled: bool = True):
        self.child: _Child | None = None
        if enabled and can_fork():
            try:
                self.child = _Child()
            except OSError:  # no process to spare: drawn here, later
                pass

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        self.close(stop=True)  # not asked to draw: no need to wait for a warm-up

    def close(self, stop: bool = True) -> None:
        if self.child is not None:
            self.child.close(stop)
            self.child = None

    def draw(self, result, out_dir: Path) -> list[Path]:
        """``result``'s figures in ``out_dir``."""
        from .plots import plot_result
        from .result import Result
        light = Result(result.table, result.summary, None, result.baseline)
        answer = None
        try:
            if self.child is not None and self.child.ask(pickle.dumps((light, Path(out_dir)))):
                answer = self.child.answer()
            if answer is None:  # no child, or it has gone
                return plot_result(result, out_dir, processes=2)
        except BaseException:
            self.close(stop=True)
            raise
        self.close(stop=False)
        return answer_value(answer, "the figure process ended")
