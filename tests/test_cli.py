"""The installed ``cosim`` command, run as a user runs it (in a subprocess)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest


def cosim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_history_writes_results_matching_the_pure_model(tmp_path):
    from plant_fmu.model import ReservoirModel
    from plant_fmu.uncontrolled import run_history
    r = cosim("history", "--stop", "3y", "--step", "10d", "--quiet",
              "--out", str(tmp_path / "h"), "--fmus", str(tmp_path / "fmus"))
    assert r.returncode == 0, r.stderr
    rows = (tmp_path / "h" / "results.csv").read_text().splitlines()
    assert rows[0].startswith("time,plant.y_u[1]") and rows[1].startswith("s,Pa")
    last = [float(x) for x in rows[-1].split(",")]
    pure = run_history(ReservoirModel(), step=864000.0, stop=last[0])
    assert last[1:] == pytest.approx(list(pure.outputs[-1]), rel=1e-12)
    summary = json.loads((tmp_path / "h" / "summary.json").read_text())
    assert summary["steps"] == len(rows) - 3


@pytest.mark.parametrize("args,message", [
    (["history", "--step", "1 fortnight"], "invalid duration '1 fortnight'"),
    (["validate", "missing.fmu"], "missing.fmu: no such FMU"),
])
def test_errors_are_one_readable_line(tmp_path, args, message):
    r = cosim(*args, cwd=tmp_path)
    assert r.returncode != 0
    assert r.stderr.strip().count("\n") == 0 and message in r.stderr
    assert "Traceback" not in r.stderr


def test_validate_exit_code_counts_problems(plant_fmu_path):
    r = cosim("validate", str(plant_fmu_path))
    assert r.returncode == 0 and "no problems" in r.stdout
