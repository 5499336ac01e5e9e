"""Jobs shared with a forked child (cosim.forked): results in order, the child's failure
raised with its reason, an interrupted parent leaves no child and no partial file."""
import os
import time

import numpy as np
import pytest

from cosim.files import partial_of, replacing
from cosim.forked import ChildFailed, can_fork, in_child, split

pytestmark = pytest.mark.skipif(not can_fork(), reason="fork on Linux only")


def test_every_job_runs_once_and_the_results_keep_their_order(tmp_path):
    def job(i):
        def run():
            (tmp_path / f"{i}.pid").write_text(str(os.getpid()))
            return i * i
        return run
    assert split([job(i) for i in range(5)]) == [0, 1, 4, 9, 16]
    pids = {int((tmp_path / f"{i}.pid").read_text()) for i in range(5)}
    assert os.getpid() in pids and len(pids) == 2  # half of them in a child


def test_a_job_that_fails_in_the_child_fails_the_call_with_its_reason():
    def bad():
        raise ValueError("no such column 'plant.x'")
    with pytest.raises(ChildFailed, match="ValueError: no such column 'plant.x'"):
        split([lambda: 1, bad])


def test_an_interrupted_parent_stops_the_child_and_its_partial_file_goes(tmp_path):
    figure = tmp_path / "wells.png"

    def slow_write():
        with replacing(figure, keep_suffix=True) as partial:
            partial.write_text("half")
            time.sleep(30)

    def interrupted():
        while not partial_of(figure, keep_suffix=True).exists():
            time.sleep(0.01)
        raise KeyboardInterrupt
    start = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        split([interrupted, slow_write])
    assert time.perf_counter() - start < 10  # the child did not sleep on
    assert list(tmp_path.iterdir()) == []


def test_without_a_process_to_spare_every_job_runs_here(monkeypatch, tmp_path):
    from cosim import forked
    from cosim.results.observers import CsvObserver, RunInfo

    def refused():
        raise BlockingIOError(11, "Resource temporarily unavailable")
    monkeypatch.setattr(forked.os, "fork", refused)
    assert split([os.getpid, os.getpid]) == [os.getpid()] * 2
    csv = CsvObserver(tmp_path / "results.csv", background=True)
    csv.on_start(RunInfo(["time", "x"], ["s", "1"], 0.0, 1, 1.0))
    csv.on_block(0, np.array([[0.0, 1.5], [1.0, 2.5]]))
    csv.on_end(True)
    assert (tmp_path / "results.csv").read_text().endswith("0,1.5\n1,2.5\n")  # 12 significant digits


def test_a_sigterm_that_lands_in_a_callback_still_stops_the_child(tmp_path, capfd):
    """matplotlib runs weakref callbacks while it draws; a SIGTERM handled in one raises
    where Python only prints "Exception ignored" and goes on. The child must still stop,
    remove its partial file and print nothing."""
    import signal
    import weakref
    figure = tmp_path / "wells.png"

    def drawing():
        with replacing(figure, keep_suffix=True) as partial:
            partial.write_text("half")

            def callback(_):
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(1000):  # the handler runs here, inside the callback
                    pass

            class Artist:
                pass
            artist = Artist()
            ref = weakref.ref(artist, callback)  # noqa: F841
            del artist
            time.sleep(5)  # only reached if the signal was lost
        return "drawn"
    with pytest.raises(ChildFailed, match="the child ended"):
        split([lambda: 1, drawing])
    assert list(tmp_path.iterdir()) == []
    assert "Exception ignored" not in capfd.readouterr().err


def test_a_job_in_a_child_returns_its_result_or_its_reason():
    assert in_child(lambda: (os.getpid(), np.arange(3)))[0] != os.getpid()
    assert np.array_equal(in_child(lambda: np.arange(3)), np.arange(3))

    def bad():
        raise ValueError("level 7 is not a level")
    with pytest.raises(ChildFailed, match="ValueError: level 7 is not a level"):
        in_child(bad)
