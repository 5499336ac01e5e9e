"""cosim run's figures drawn by a child forked before its loop (cosim.results.figure_workers):
the same files as drawing them in the process, no child left behind, and a child that
has gone replaced by the parent."""
import os
import signal

import pytest

import cosim
from cosim.results.figure_workers import FigureWorkers
from cosim.forked import can_fork

pytestmark = pytest.mark.skipif(not can_fork(), reason="fork on Linux only")


@pytest.fixture(scope="module")
def result(short_scenario, fmu_dir):
    return cosim.simulate(short_scenario, fmus=fmu_dir)


def _gone(pids):
    for pid in pids:
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)


def test_the_workers_draw_the_files_the_process_draws(result, tmp_path):
    here = result.plot(tmp_path / "here")
    with FigureWorkers() as workers:
        pids = [workers.child.pid]
        drawn = workers.draw(result, tmp_path / "workers")
    assert os.getpid() not in pids
    assert [p.name for p in drawn] == [p.name for p in here]
    for a, b in zip(drawn, here):
        assert a.read_bytes() == b.read_bytes()
    _gone(pids)
    assert not list((tmp_path / "workers").glob("*partial*"))


def test_a_worker_that_has_gone_leaves_its_share_to_the_parent(result, tmp_path):
    with FigureWorkers() as workers:
        gone = workers.child.pid
        os.kill(gone, signal.SIGKILL)
        os.waitpid(gone, 0)
        workers.child.pid = None  # reaped here: the workers must not wait for it
        drawn = workers.draw(result, tmp_path)
    assert [p.name for p in drawn] == ["outputs.png", "wells.png", "error_norm.png",
                                       "events.png"]
    assert all(p.stat().st_size > 10_000 for p in drawn)


def test_a_run_that_fails_stops_the_workers_at_once(tmp_path):
    with pytest.raises(RuntimeError, match="the run failed"):
        with FigureWorkers() as workers:
            pids = [workers.child.pid]
            raise RuntimeError("the run failed")
    _gone(pids)
    assert list(tmp_path.iterdir()) == []


def test_no_plots_forks_nothing():
    with FigureWorkers(enabled=False) as workers:
        assert workers.child is None
