"""One writer per output folder: a second ``cosim run`` into a folder that a command is
writing is refused in one line, whatever path names the folder, before it writes
anything; the lock leaves no file and creates no folder of its own."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from cosim.engine import output_lock

RUN = ["run", "--stop", "30d", "--no-plots", "--quiet", "--no-cache"]


def _cosim(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *args], text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


@pytest.mark.long  # over 4 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_a_second_writer_is_refused_in_one_line(tmp_path, fmu_dir):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "alias").symlink_to(out, target_is_directory=True)
    key = output_lock.acquire(out)  # this process writes there
    try:
        for spelling in (tmp_path / "alias", out / ".." / "out"):
            r = _cosim(*RUN, "--out", str(spelling), "--fmus", str(fmu_dir))
            _, err = r.communicate(timeout=120)
            assert r.returncode == 1 and err.count("\n") == 1, err
            assert f"--out {spelling}: another cosim command is writing there" in err
        assert list(out.iterdir()) == []  # nothing written, not even a probe
    finally:
        output_lock.release(key)


@pytest.mark.long  # 8 s on 2 cores: CI runs it, -m 'not long' skips it
def test_two_runs_into_one_folder_do_not_mix(tmp_path, fmu_dir):
    """The first run holds the folder for all of its run; the second is refused. The
    first is stopped (SIGSTOP) in its loop, so that it still holds the folder when the
    second has waited out its grace, however fast its 31 years run (1 s since the
    steps run in C)."""
    import signal
    out = tmp_path / "out"
    first = _cosim("run", "--no-plots", "--quiet", "--checkpoint-every", "30d",
                   "--out", str(out), "--fmus", str(fmu_dir))
    try:
        deadline = time.monotonic() + 120
        while not (out / "checkpoint.bin").exists() and time.monotonic() < deadline:
            time.sleep(0.005)  # the first run is in its loop
        first.send_signal(signal.SIGSTOP)
        second = _cosim(*RUN, "--out", str(out), "--fmus", str(fmu_dir))
        _, err = second.communicate(timeout=120)
        assert second.returncode == 1 and "another cosim command is writing there" in err
        ended = first.poll()
    finally:
        first.kill()
        first.wait()
    assert ended is None, f"the first run ended ({ended}) first: {first.stderr.read()}"
    assert not (out / "results.csv").exists() and not (out / "summary.json").exists()


def test_the_lock_is_the_processs_own_and_reentrant(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    first = output_lock.acquire(out)
    again = output_lock.acquire(tmp_path / "." / "out")  # cosim run: --out, then the run
    assert again == first
    output_lock.release(again)
    other = subprocess.run([sys.executable, "-c", "import sys; from cosim.engine import "
                            "output_lock; output_lock.GRACE_S = 0; "
                            "output_lock.acquire(sys.argv[1])", str(out)],
                           capture_output=True, text=True)
    assert other.returncode == 1 and "another cosim command" in other.stderr
    output_lock.release(first)
    assert subprocess.run([sys.executable, "-c", "import sys; from cosim.engine import "
                           "output_lock; output_lock.acquire(sys.argv[1])",
                           str(out)]).returncode == 0
    assert sorted(os.listdir(out)) == []
