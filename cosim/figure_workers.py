"""Two processes, forked before ``cosim run``'s loop, that draw its figures after it.

Drawing the figures cost as much as the run: matplotlib's import (0.4-0.6 s here) and
its first text layout, then about 0.3 s a figure. :class:`FigureWorkers` forks its
children (:func:`cosim.forked.fork`: SIGINT ignored, SIGTERM ends them) once the
scientific stack is imported, so each imports matplotlib and draws a throw-away figure
on the other core while the run steps; after the run, :meth:`draw` sends each child the
result (its table, baseline and summary, pickled: milliseconds) and the names of half of
the figures, and waits for both. The figures are complete when ``draw`` returns, as
before: the command's files are all there when it ends. Where the system cannot fork,
or a child has gone, the figures are drawn here instead.
"""
from __future__ import annotations

import os
import pickle
import signal
import struct
from pathlib import Path

from .forked import ChildFailed, can_fork, fork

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
                result, out_dir, names = pickle.loads(request)
                try:
                    answer = (True, plot_result(result, out_dir, only=names))
                except Exception as exc:
                    answer = (False, f"{type(exc).__name__}: {exc}")
                _send(answers, pickle.dumps(answer))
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

    def answer(self):
        data = _receive(self.answers)
        return pickle.loads(data) if data else None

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
    """``with FigureWorkers() as workers: ...; workers.draw(result, out)``. ``enabled``
    False (``--no-plots``) forks nothing."""

    def __init__(self, enabled: bool = True, processes: int = 2):
        self.children: list[_Child] = []
        if enabled and can_fork():
            try:
                for _ in range(processes):
                    self.children.append(_Child())
            except OSError:  # no process to spare: drawn here, later
                pass

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        self.close(stop=True)  # not asked to draw: no need to wait for a warm-up

    def close(self, stop: bool = True) -> None:
        for child in self.children:
            child.close(stop)
        self.children = []

    def draw(self, result, out_dir: Path) -> list[Path]:
        """``result``'s figures in ``out_dir``, every other one in each child."""
        from .plots import figure_names, plot_result
        from .result import Result
        names = figure_names(result.summary)
        if not self.children:
            return plot_result(result, out_dir, processes=2)
        light = Result(result.table, result.summary, None, result.baseline)
        shares = [names[i::len(self.children)] for i in range(len(self.children))]
        asked = [child.ask(pickle.dumps((light, Path(out_dir), share)))
                 for child, share in zip(self.children, shares)]
        paths = {}
        try:
            for child, share, sent in zip(self.children, shares, asked):
                answer = child.answer() if sent else None
                if answer is None:  # the child has gone: its share here
                    answer = (True, plot_result(result, out_dir, only=share))
                ok, value = answer
                if not ok:
                    raise ChildFailed(value)
                paths.update(zip(share, value))
        except BaseException:
            self.close(stop=True)
            raise
        self.close(stop=False)
        return [paths[n] for n in names]
