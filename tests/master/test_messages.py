"""--log-level and --fmi-log, run the way the user guide shows them; the call log checked
against the run's own results (every step's call, the values it read)."""
import datetime as dt
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from fmpy import read_model_description

import cosim
from cosim.results.table import Table

STEPS = 5


def cosim_cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def _calls(log: str, instance: str, function: str) -> list[str]:
    return [line for line in log.splitlines() if line.startswith(f"{instance}: {function}(")]


def _values(line: str, name: str) -> list[float]:
    return [float(v) for v in re.search(rf"{name}=\[([^\]]*)\]", line).group(1).split(", ")]


@pytest.fixture(scope="module")
def logged_run(tmp_path_factory, fmu_dir):
    """The guide's first example: five days, warnings only, every FMI call to fmi.log."""
    cwd = tmp_path_factory.mktemp("logged")
    r = cosim_cli("run", "--stop", f"{STEPS}d", "--no-plots", "--log-level", "warning",
                  "--fmi-log", "fmi.log", "--fmus", str(fmu_dir), cwd=cwd)
    assert r.returncode == 0, r.stderr
    return cwd, r


def test_the_call_log_holds_every_step_of_the_loop_with_what_it_read(logged_run, fmu_dir):
    cwd, _ = logged_run
    log = (cwd / "fmi.log").read_text()
    out = cwd / "results" / "scenario-1"
    summary = json.loads((out / "summary.json").read_text())
    results = Table.from_csv(out / "results.csv")
    for instance in ("plant", "controller"):
        steps = _calls(log, instance, "fmi2DoStep")
        # the master's fast path (bare ctypes calls) is logged, one line a step
        assert len(steps) == STEPS
        t = [float(re.search(r"currentCommunicationPoint=([^,]+)", s).group(1)) for s in steps]
        assert t == pytest.approx(summary["start_time_s"] + 86400.0 * np.arange(STEPS),
                                  rel=1e-15)
        assert all(s.endswith("-> OK") for s in steps)
        assert _calls(log, instance, "fmi2Instantiate") and \
            _calls(log, instance, "fmi2FreeInstance")
    # what each of the plant's fmi2GetReal after a step read is that step's row
    md = read_model_description(str(next(fmu_dir.glob("**/ReservoirPlant.fmu"))))
    names = {v.valueReference: f"plant.{v.name}" for v in md.modelVariables}
    lines = log.splitlines()
    reads = []
    for k, line in enumerate(lines):
        if line.startswith("plant: fmi2DoStep("):
            reads.append(next(x for x in lines[k:] if x.startswith("plant: fmi2GetReal(")))
    for k, line in enumerate(reads, start=1):
        vrs, values = _values(line, "vr"), _values(line, "value")
        for vr, value in zip(vrs, values):
            name = names[int(vr)]
            if name in results.names:
                assert results[name][k] == pytest.approx(value, rel=1e-11, abs=1e-300)
    # and the FMUs' own messages, in their order among the calls
    assert any(line.startswith("plant: [OK] ReservoirPlant: stepping path") for line in lines)


def test_warning_level_prints_no_info_lines(logged_run):
    _, r = logged_run
    assert "results in results/scenario-1/" in r.stdout
    assert not [line for line in r.stderr.splitlines() if line.startswith("cosim: ")]


def test_error_level_is_silent_on_a_run_with_a_warning_and_debug_shows_the_fmus(
        tmp_path, fmu_dir):
    # --step 3d over 100 days runs to 102 days: a warning at info and warning level
    args = ("run", "--stop", "100d", "--step", "3d", "--no-plots", "--fmus", str(fmu_dir))
    quiet = cosim_cli(*args, "--log-level", "error", "--out", "e", cwd=tmp_path)
    assert quiet.returncode == 0 and quiet.stderr == ""
    loud = cosim_cli(*args, "--log-level", "warning", "--out", "w", cwd=tmp_path)
    assert loud.returncode == 0 and "warning: 34 steps of 3d run to " in loud.stderr
    # the guide's second example; the level may also come before the command
    debug = cosim_cli("--log-level", "debug", *args, "--out", "d", cwd=tmp_path)
    assert debug.returncode == 0, debug.stderr
    said = debug.stderr.splitlines()
    assert any(re.match(r"cosim: debug: plant: \[OK\] ReservoirPlant: stepping path", s)
               for s in said)
    assert any(s.startswith("cosim: debug: scenario-1: 34 steps of 259200 s") for s in said)
    assert "warning: 34 steps of 3d" in debug.stderr


def test_simulate_logs_the_calls_of_its_fmus(tmp_path, short_scenario, fmu_dir):
    log = tmp_path / "calls.log"
    r = cosim.simulate(short_scenario, stop="10d", fmus=fmu_dir, fmi_log=log)
    assert len(_calls(log.read_text(), "plant", "fmi2DoStep")) == len(r.time) - 1 == 10
    # off again after the call: the next run logs nothing there
    size = log.stat().st_size
    cosim.simulate(short_scenario, stop="2d", fmus=fmu_dir)
    assert log.stat().st_size == size


def test_the_date_column_is_the_start_plus_the_time(tmp_path):
    from cosim.results.dates import row_dates
    start = dt.date(1991, 12, 1)
    daily = row_dates(start, 86400.0)(np.array([0.0, 86400.0, 31 * 86400.0]))
    assert list(daily) == ["1991-12-01", "1991-12-02", "1992-01-01"]
    hourly = row_dates(start, 6 * 3600.0)(np.array([0.0, 6 * 3600.0, 86400.0 + 1e-7]))
    assert list(hourly) == ["1991-12-01T00:00:00", "1991-12-01T06:00:00",
                            "1991-12-02T00:00:00"]
    half = row_dates(start, 0.5)(np.array([0.5]))
    assert list(half) == ["1991-12-01T00:00:00.500"]
