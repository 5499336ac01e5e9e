"""Tasks on worker processes forked from this one: where ``cosim sweep`` and the studies
run without ``--scheduler``.

Dask's LocalCluster took 1.2-1.4 s to start here, and each of its workers then imported
the scientific stack and the FMUs' code, and ran the controller's W search again, before
its first sample: 2.0 s, against 1.0 s for the next ones. Workers forked from the client
once it has imported what the tasks use start in milliseconds and share those pages,
the tasks' arguments and the FMUs' bytes with it: nothing is pickled to them but a task's
index. Linux only (``os.fork``); elsewhere the tasks run on a LocalCluster.

Each worker (:func:`cosim.forked.fork`: SIGINT ignored, SIGTERM ends it) reads a task's
index from its pipe, runs it and sends back the answer (:func:`cosim.forked.answered`),
one task at a time; the next task goes to whichever worker answers first. A worker that
dies inside a task (a crash in native code, a kill) gives that task a :class:`TaskLost`
in place of its result, and a new worker takes its place while tasks remain. When the
client is interrupted or fails, every worker is sent SIGTERM and reaped (SIGKILL after
:data:`GRACE_S`) before the exception goes on.
"""
from __future__ import annotations

import os
import select
import signal
import struct
import time
from collections import deque
from contextlib import contextmanager
from typing import Callable, Iterator

from ..forked import answer_value, answered, receive, send, served

_INDEX = struct.Struct("<q")
GRACE_S = 5.0  # a worker's time to unwind after SIGTERM (a sample removes its FMU folder)


class TaskLost(RuntimeError):
    """The worker running the task ended before it answered."""


class _Worker:
    def __init__(self, fn: Callable, arguments: list[tuple], shared: tuple,
                 others: list[_Worker]):
        def serve(tasks, answers):
            while len(head := tasks.read(_INDEX.size)) == _INDEX.size:
                i = _INDEX.unpack(head)[0]
                send(answers, answered(lambda: fn(*arguments[i], *shared)))
        self.pid, self.tasks, self.answers = served(
            serve, [f for w in others for f in (w.tasks, w.answers)])
        self.task: int | None = None

    def give(self, i: int) -> None:
        self.task = i
        try:
            self.tasks.write(_INDEX.pack(i))
            self.tasks.flush()
        except BrokenPipeError:  # it has died: its answers pipe ends, and the task is lost
            pass

    def end(self, stop: bool) -> str:
        """Close the pipes and reap the process (``stop``: SIGTERM it first, SIGKILL
        after GRACE_S); how it ended, in words."""
        if stop:
            _signal(self.pid, signal.SIGTERM)
        for f in (self.tasks, self.answers):
            try:
                f.close()
            except OSError:
                pass
        deadline = time.monotonic() + GRACE_S
        while True:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                _signal(self.pid, signal.SIGKILL)
                _, status = os.waitpid(self.pid, 0)
                break
            time.sleep(0.01)
        if os.WIFSIGNALED(status):
            return f"killed by {signal.Signals(os.WTERMSIG(status)).name}"
        return f"exit status {os.waitstatus_to_exitcode(status)}"


def _signal(pid: int, signum: int) -> None:
    try:
        os.kill(pid, signum)
    except ProcessLookupError:
        pass


@contextmanager
def forked_tasks(fn: Callable, arguments: list[tuple], n_workers: int,
                 shared: tuple = ()) -> Iterator[Iterator[tuple[int, object]]]:
    """``with forked_tasks(fn, arguments, n) as done: for i, value in done: ...``: value
    is ``fn(*arguments[i], *shared)``, or a :class:`TaskLost`, as each task ends; a task
    that raised raises :class:`cosim.forked.ChildFailed` with its reason."""
    workers: list[_Worker] = []
    failed = True
    try:
        yield _results(fn, arguments, shared, max(1, min(n_workers, len(arguments))),
                       workers)
        failed = False
    finally:
        for w in workers:
            w.end(stop=failed or w.task is not None)


def _results(fn, arguments, shared, n_workers, workers):
    todo = deque(range(len(arguments)))
    busy: dict[int, _Worker] = {}  # by the fd of its answers
    while todo or busy:
        while todo and len(busy) < n_workers:
            free = [w for w in workers if w.task is None]
            w = free[0] if free else _Worker(fn, arguments, shared, workers)
            if not free:
                workers.append(w)
            w.give(todo.popleft())
            busy[w.answers.fileno()] = w
        ready, _, _ = select.select(list(busy), [], [])
        for fd in ready:
            w = busy.pop(fd)
            i, w.task = w.task, None
            data = receive(w.answers)
            if data is None:  # it died: the task is lost, a new worker takes the rest
                workers.remove(w)
                yield i, TaskLost(f"the worker process (pid {w.pid}) ended during the "
                                  f"task ({w.end(stop=True)})")
            else:
                yield i, answer_value(data, "the worker sent nothing")
