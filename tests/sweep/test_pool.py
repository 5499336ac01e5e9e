"""The forked local workers of sweeps and studies (cosim.studies.pool): every task's
value, a dead worker's task reported and its work taken over, a failing task or an
interrupted client leaving no process behind."""
from __future__ import annotations

import os
import signal
import threading

import pytest

from cosim.forked import ChildFailed, can_fork
from cosim.studies import pool
from cosim.studies.pool import TaskLost, forked_tasks

pytestmark = pytest.mark.skipif(not can_fork(), reason="forked workers need os.fork")


@pytest.fixture
def forked(monkeypatch):
    """The pids of the workers forked, recorded as they are."""
    from cosim import forked as forking
    pids, real = [], forking.fork

    def fork(child):
        pids.append(real(child))
        return pids[-1]
    monkeypatch.setattr(forking, "fork", fork)  # what forking.served forks with
    return pids


def _all_reaped(pids) -> bool:
    """Every one of ``pids`` ended and waited for (a zombie still answers kill 0)."""
    for pid in pids:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            continue
        return False
    return bool(pids)


def test_every_task_gives_its_value_on_at_most_n_workers(forked):
    lock = threading.Lock()  # shared, not pickled: a lock cannot be

    def task(x, y, shared_lock):
        assert shared_lock is lock
        return x ** y, os.getpid()

    arguments = [(x, 3) for x in range(11)]
    with forked_tasks(task, arguments, 3, (lock,)) as done:
        got = dict(done)
    assert {i: v for i, (v, _) in got.items()} == {i: x ** 3 for i, (x, _) in
                                                  enumerate(arguments)}
    pids = {pid for _, pid in got.values()}
    assert pids <= set(forked) and len(forked) <= 3
    assert _all_reaped(forked)


def test_a_worker_that_dies_loses_its_task_only_and_another_takes_the_rest(forked):
    def task(i):
        if i == 2:
            os.kill(os.getpid(), signal.SIGKILL)
        return i * 10

    with forked_tasks(task, [(i,) for i in range(6)], 1) as done:  # one: it must be replaced
        got = dict(done)
    assert sorted(got) == list(range(6))
    assert isinstance(got[2], TaskLost) and "SIGKILL" in str(got[2])
    assert {i: v for i, v in got.items() if i != 2} == {i: i * 10 for i in range(6) if i != 2}
    assert len(forked) == 2 and _all_reaped(forked)  # the first, and one in its place


def test_a_task_that_raises_fails_the_call_with_its_reason_and_ends_every_worker(forked):
    def task(i):
        if i == 1:
            raise ValueError("no such well")
        return i

    with pytest.raises(ChildFailed, match="ValueError: no such well"):
        with forked_tasks(task, [(i,) for i in range(4)], 2) as done:
            list(done)
    assert _all_reaped(forked)


def test_an_interrupted_client_stops_the_busy_workers(monkeypatch, forked):
    monkeypatch.setattr(pool, "GRACE_S", 10.0)

    def task(i):
        if i > 0:
            threading.Event().wait(60)  # busy, as a long sample is
        return i

    with pytest.raises(KeyboardInterrupt):
        with forked_tasks(task, [(i,) for i in range(3)], 2) as done:
            for _ in done:
                raise KeyboardInterrupt  # Ctrl-C while the other worker is busy
    assert len(forked) == 2 and _all_reaped(forked)  # SIGTERM ended the busy one
