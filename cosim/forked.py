"""Independent jobs shared with one forked child process: the figures at the end of
``cosim run``, which took as long as the run's loop, drawn on both cores.

:func:`split` runs every other job in a child (Linux only: elsewhere, for fewer than two
jobs, or when the system refuses a process, all run here) and returns every job's result
in order. The child inherits the imported modules and the data, ignores SIGINT (Ctrl-C
is the parent's decision), and leaves with ``os._exit`` so that no exit handler of the
parent runs twice. If the parent
is interrupted or fails, it stops the child with SIGTERM, which the child turns into an
exception, so a file it was writing (cosim.files.replacing) is removed, and waits for it
(a SIGTERM swallowed in a callback is sent again: :func:`_terminated_again`).
A job that fails in the child fails the call in the parent with the child's reason.
"""
from __future__ import annotations

import os
import pickle
import signal
import struct
import sys
from typing import Callable

from . import interrupt


def can_fork() -> bool:
    return sys.platform.startswith("linux") and hasattr(os, "fork")


class ChildFailed(RuntimeError):
    """A job failed in the child; the message is the child's exception."""


def fork(child: Callable[[], None]) -> int:
    """``os.fork``; the child runs ``child()`` and leaves with ``os._exit`` (status 0 if it
    returned, 1 if it raised), with SIGINT ignored and SIGTERM raising SystemExit. A
    signal that reaches the parent meanwhile is delivered after the fork, in the parent's
    own code (:func:`cosim.interrupt.held`). Returns the child's pid."""
    with interrupt.held():
        pid = os.fork()
        if pid == 0:
            status = 1
            try:
                signal.signal(signal.SIGALRM, signal.SIG_IGN)  # the parent's re-checks
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, _terminated)
                sys.unraisablehook = _terminated_again
                child()
                status = 0
            finally:
                os._exit(status)
    return pid


def split(jobs: list[Callable[[], object]]) -> list[object]:
    if len(jobs) < 2 or not can_fork():
        return [job() for job in jobs]
    mine, theirs = jobs[0::2], jobs[1::2]
    read_end, write_end = os.pipe()

    def child():
        os.close(read_end)
        with open(write_end, "wb") as out:
            out.write(answered(lambda: [job() for job in theirs]))
    try:
        pid = fork(child)
    except OSError:  # no process to spare: all of them here
        os.close(read_end)
        os.close(write_end)
        return [job() for job in jobs]
    os.close(write_end)
    answer = open(read_end, "rb")
    try:
        done = [job() for job in mine]
        data = answer.read()
    except BaseException:
        os.kill(pid, signal.SIGTERM)
        raise
    finally:
        answer.close()
        _, status = os.waitpid(pid, 0)
    value = answer_value(data, f"the child ended ({status})")
    results = [None] * len(jobs)
    results[0::2], results[1::2] = done, value
    return results


def in_child(job: Callable[[], object]) -> object:
    """``job()`` run in a forked child, its result returned here: for work whose single
    native call runs long (a factorisation at a fine mesh level took over 60 s, with
    SIGINT and SIGTERM held until it returned). The parent waits in a read, which a
    signal interrupts at once; it then kills the child (SIGKILL: the job writes no
    file, and a child inside that call would not see a SIGTERM either) and reaps it.
    Where the system cannot fork, or refuses a process, the job runs here."""
    if not can_fork():
        return job()
    read_end, write_end = os.pipe()

    def child():
        os.close(read_end)
        with open(write_end, "wb") as out:
            out.write(answered(job))
    try:
        pid = fork(child)
    except OSError:
        os.close(read_end)
        os.close(write_end)
        return job()
    os.close(write_end)
    try:
        with open(read_end, "rb") as answer:
            data = answer.read()
    except BaseException:
        os.kill(pid, signal.SIGKILL)
        raise
    finally:
        _, status = os.waitpid(pid, 0)
    return answer_value(data, f"the child ended ({status})")


def answered(job: Callable[[], object]) -> bytes:
    """What a child sends back: ``job()``'s result, or its exception as text."""
    try:
        return pickle.dumps((True, job()))
    except Exception as exc:
        return pickle.dumps((False, f"{type(exc).__name__}: {exc}"))


def served(serve: Callable, inherited=()) -> tuple[int, object, object]:
    """A child (:func:`fork`) that runs ``serve(requests, answers)`` on two pipes, binary
    files it reads and writes; it first closes ``inherited``, files of this process it
    must not hold (a copy of another child's request pipe would keep that child from
    ever reading its end). Returns the pid and this side's ends: the requests to write,
    the answers to read. Raises OSError, with no descriptor left open, when the system
    refuses a process."""
    request_r, request_w = os.pipe()
    answer_r, answer_w = os.pipe()

    def child():
        for f in inherited:
            f.close()
        os.close(request_w)
        os.close(answer_r)
        with open(request_r, "rb") as requests, open(answer_w, "wb") as answers:
            serve(requests, answers)
    try:
        pid = fork(child)
    except BaseException:
        for fd in (request_r, request_w, answer_r, answer_w):
            os.close(fd)
        raise
    os.close(request_r)
    os.close(answer_w)
    return pid, open(request_w, "wb"), open(answer_r, "rb")


_LENGTH = struct.Struct("<q")


def send(pipe, payload: bytes) -> None:
    """``payload`` on a pipe (a binary file), with its length before it."""
    pipe.write(_LENGTH.pack(len(payload)) + payload)
    pipe.flush()


def receive(pipe) -> bytes | None:
    """What :func:`send` sent, or None when the pipe ended first (its writer has gone)."""
    head = pipe.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    n = _LENGTH.unpack(head)[0]
    data = pipe.read(n)
    return data if len(data) == n else None


def answer_value(data: bytes, ended: str) -> object:
    """The result that :func:`answered` sent; :class:`ChildFailed` with the child's
    reason, or ``ended`` when it sent nothing."""
    ok, value = pickle.loads(data) if data else (False, ended)
    if not ok:
        raise ChildFailed(value)
    return value


def _terminated(signum, frame):
    raise SystemExit(1)


def _terminated_again(unraisable) -> None:
    """The child's unraisable hook. A SIGTERM that lands in a weakref callback or a
    __del__ (matplotlib runs many while drawing) raises there, where Python cannot
    propagate it: it would print "Exception ignored" with a traceback and draw on.
    Instead the same exception comes again 10 ms later from a timer (a signal sent from
    here would be handled here, inside the hook), so that it raises in ordinary code and
    the child unwinds (removing its partial file) with nothing printed."""
    if isinstance(unraisable.exc_value, SystemExit):
        signal.signal(signal.SIGALRM, _terminated)
        signal.setitimer(signal.ITIMER_REAL, 0.01)
    else:
        sys.__unraisablehook__(unraisable)
