"""A run that fails leaves no results.csv.partial, unless it wrote a checkpoint (which
resumes from it), and a full disk is reported naming the file it could not write."""
from __future__ import annotations

import contextlib
import subprocess
import sys

import pytest

from cosim.engine.folder import run_into
from cosim.results.observers import Observer

RUN = ["run", "--stop", "1y", "--no-plots", "--quiet"]


def cosim(*args, **kw):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, timeout=600, **kw)


def one_error_line(r) -> bool:
    """Exit 1 with one line on stderr, besides the notes of an FMU build."""
    lines = [line for line in r.stderr.splitlines() if not line.startswith("cosim: buil")]
    return r.returncode == 1 and len(lines) == 1 and lines[0].startswith("cosim: error: ")


@contextlib.contextmanager
def small_disk(folder, kib):
    """A tmpfs of ``kib`` KiB mounted on ``folder`` (root with mount rights only)."""
    folder.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kib}k", "tmpfs", str(folder)],
                       capture_output=True)
    if r.returncode:
        pytest.skip("no tmpfs mount here (needs root)")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


@pytest.mark.long  # 6 s on 2 cores: CI runs it, -m 'not long' skips it
def test_a_run_failing_after_its_loop_leaves_no_partial(tmp_path, fmu_dir):
    """summary.json cannot be written (a folder stands there): the results' rows were
    complete, yet the run failed, so they must not stay as results.csv.partial."""
    out = tmp_path / "out"
    (out / "summary.json" / "taken").mkdir(parents=True)
    r = cosim("run", "--stop", "30d", "--no-plots", "--quiet", "--out", str(out),
              "--fmus", str(fmu_dir))
    assert one_error_line(r) and "summary.json" in r.stderr, r.stderr
    assert not (out / "results.csv.partial").exists() and not (out / "results.csv").exists()


@pytest.mark.parametrize("record_every, blamed", [
    (1, "results.csv.partial"),  # the disk fills while the rows stream
    (1000, "baseline.csv"),  # the rows fit; the baseline written after them does not
])
def test_a_full_disk_names_the_file_and_leaves_no_partial(tmp_path, fmu_dir, record_every,
                                                          blamed):
    with small_disk(tmp_path / "disk", 16) as disk:
        out = disk / "out"
        r = cosim(*RUN, "--record-every", str(record_every), "--out", str(out),
                  "--fmus", str(fmu_dir))
        assert one_error_line(r), r.stderr
        assert blamed in r.stderr and "No space left on device" in r.stderr, r.stderr
        assert not (out / "results.csv.partial").exists()
        assert not (out / "results.csv").exists()


def test_a_checkpointed_run_keeps_its_partial_only_once_it_has_a_checkpoint(
        short_scenario, fmu_dir, tmp_path):
    class Fail(Observer):
        def __init__(self, at):
            self.state_every, self.at = 1, at

        def on_state(self, k, master):
            if k == self.at:
                raise RuntimeError("the run fails here")
    for at, kept in ((30, False), (90, True)):  # before, after the first checkpoint (60)
        out = tmp_path / f"at-{at}"
        with pytest.raises(RuntimeError):
            run_into(short_scenario, out, fmu_dir, checkpoint_every=60 * 86400.0,
                     observers=[Fail(at)])
        assert (out / "results.csv.partial").exists() is kept, at
        assert (out / "checkpoint.bin").exists() is kept
        assert (out / "run.json").exists()
