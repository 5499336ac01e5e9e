"""A sweep worker's FMU folders: one a task, removed after it, and those of workers
that were killed inside a task removed by the next task."""
import os
import subprocess
import sys
import tempfile

from cosim.studies import sweep


def test_a_task_removes_the_fmu_folders_of_workers_that_are_gone(tmp_path, monkeypatch):
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    orphan = tmp_path / f"cosim-sweep-fmus-{gone}-abc"
    mine = tmp_path / f"cosim-sweep-fmus-{os.getpid()}-def"
    for folder in (orphan, mine):
        folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with sweep._fmu_folder({"x.fmu": b"fmu"}) as folder:
        assert (folder / "x.fmu").read_bytes() == b"fmu"
    assert not orphan.exists() and mine.exists() and not folder.exists()
