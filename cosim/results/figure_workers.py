"""A process, forked before ``cosim run``'s loop (or a sweep's samples), that draws
its figures after it.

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
:meth:`FigureWorkers.call` runs another drawing function there the same way: ``cosim
sweep`` forks the child as it starts, while its other core is idle, and has it draw the
sweep's figures (:func:`cosim.studies.sweep_plots.plot_sweep`) once the samples are in.
"""
from __future__ import annotations

import os
import pickle
import signal
from pathlib import Path

from ..forked import answer_value, answered, can_fork, receive, send, served


def _serve(requests, answers) -> None:
    from .plots import warm
    warm()
    request = receive(requests)
    if request is None:
        return  # the run failed or was interrupted: nothing to draw
    job, args = pickle.loads(request)
    send(answers, answered(lambda: job(*args)))


class _Child:
    def __init__(self):
        self.pid, self.requests, self.answers = served(_serve)

    def ask(self, payload: bytes) -> bool:
        try:
            send(self.requests, payload)
            return True
        except BrokenPipeError:  # the child has gone: the caller draws its share
            return False

    def answer(self) -> bytes | None:
        return receive(self.answers) or None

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
        from .result import Result
        from reservoir import regions
        light = Result(result.table, result.summary, None, result.baseline)
        return self.call(_plot_result_on_two, light, Path(out_dir), regions.known())

    def call(self, job, *args):
        """``job(*args)`` in the child (here if there is none, or it has gone): ``job`` a
        module-level function, its arguments pickled to it."""
        answer = None
        try:
            if self.child is not None and self.child.ask(pickle.dumps((job, args))):
                answer = self.child.answer()
            if answer is None:  # no child, or it has gone
                return job(*args)
        except BaseException:
            self.close(stop=True)
            raise
        self.close(stop=False)
        return answer_value(answer, "the figure process ended")


def _plot_result_on_two(result, out_dir: Path, known_regions) -> list[Path]:
    """The figures of ``result`` on two processes, with the output regions (which wells
    lie where) that the run's process computed."""
    from reservoir import regions

    from .plots import plot_result
    regions.remember(known_regions)
    return plot_result(result, out_dir, processes=2)
