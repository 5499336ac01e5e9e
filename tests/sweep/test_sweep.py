"""cosim sweep on 2 local worker processes (forked, cosim.studies.pool) and on a Dask
cluster started with the dask CLI."""
from __future__ import annotations

import json
import os
from dataclasses import replace

import numpy as np
import pytest

from cosim.scenarios.reader import load_scenario
from cosim.studies.sweep import SAMPLES, SweepError, factors, run_sample, sweep


@pytest.fixture(scope="module")
def quick():
    s = load_scenario("scenario-1").with_options(duration=60 * 86400.0)
    return replace(s, spin_up_step=120 * 86400.0, transient=30 * 86400.0)


def _lines(out):
    return [json.loads(line) for line in (out / SAMPLES).read_text().splitlines()]


@pytest.mark.long  # 13 s on 2 cores: CI runs it, -m 'not long' skips it
def test_sweep_on_two_workers_matches_a_local_run_of_each_sample(quick, fmu_dir, tmp_path,
                                                                   plant_fmu_path,
                                                                   controller_fmu_path,
                                                                   monkeypatch):
    import tempfile
    workers_tmp = tmp_path / "tmp"  # the workers' temporary folder: forked, they inherit
    workers_tmp.mkdir()             # tempfile's, and a process started takes TMPDIR
    monkeypatch.setenv("TMPDIR", str(workers_tmp))
    monkeypatch.setattr(tempfile, "tempdir", str(workers_tmp))
    result = sweep(quick, 4, 7, tmp_path / "out", fmu_dir, workers=2)
    # nothing left there: each worker kept its copy of the FMUs in a folder it never
    # removed, and fmpy's folders of the instances stayed (three a sample)
    assert not list(workers_tmp.iterdir())
    tmp_path = tmp_path / "out"
    assert result == {**result, "samples": 4, "computed": 4, "failed": 0}
    records = {r["sample"]: r for r in _lines(tmp_path)}
    assert sorted(records) == [0, 1, 2, 3]
    assert len({r["worker_pid"] for r in records.values()}) == 2  # each loads its own FMUs
    for i, r in records.items():
        f = factors(quick, 7, i)
        assert r["factors"] == f and all(0.7 <= v <= 1.3 for v in f.values())
        assert r["conditions_held"] == (r["delta_B_u"] < 1 and r["delta_B_R"] < 1)
    # sample 2 again, in this process: the same numbers (the draw depends on (seed, i) only)
    fmus = {p.name: p.read_bytes() for p in (plant_fmu_path, controller_fmu_path)}
    again = run_sample(quick.to_json(), 7, 2, fmus)
    for key in ("events", "pressure_error_max_after_transient_MPa", "delta_B_R"):
        assert again[key] == records[2][key]
    assert np.array_equal(np.array(again["series"]), np.array(records[2]["series"]))
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0]
    assert header.startswith("sample,error,factor_background_rate")
    assert (tmp_path / "envelope.png").exists() and (tmp_path / "distributions.png").exists()


@pytest.mark.long  # its own Dask cluster: ~8 s, in CI
def test_failed_samples_are_reported_not_lost(quick, fmu_dir, tmp_path):
    broken = quick.with_options(overrides={"plant": {"max_step": 1e-9}})
    result = sweep(broken, 2, 0, tmp_path, fmu_dir, workers=2)
    assert result["failed"] == 2 and result["samples"] == 2
    for r in _lines(tmp_path):
        assert "sub-steps of max_step" in r["error"] and "series" not in r
    assert "sub-steps of max_step" in (tmp_path / "metrics.csv").read_text()
    assert sweep(broken, 2, 0, tmp_path, fmu_dir, workers=2)["computed"] == 0


@pytest.mark.long  # a sweep of 3 samples: ~8 s, in CI
def test_a_sample_whose_worker_dies_is_recorded_as_failed_and_the_sweep_goes_on(
        quick, fmu_dir, tmp_path, monkeypatch):
    """A crash in native code ends the worker process: that sample's record says so, the
    others run on a new worker, and the table and the summary count it as failed."""
    import faulthandler
    import signal

    import cosim.studies.sweep as sweeping
    real = sweeping.run_sample

    def crashing(scenario_json, seed, i, *shared):
        if i == 1:
            faulthandler.disable()  # pytest's would print the crash's stacks
            os.kill(os.getpid(), signal.SIGSEGV)
        return real(scenario_json, seed, i, *shared)
    monkeypatch.setattr(sweeping, "run_sample", crashing)  # the forked workers inherit it
    result = sweep(quick, 3, 0, tmp_path, fmu_dir, workers=2)
    assert result["samples"] == 3 and result["failed"] == 1
    records = {r["sample"]: r for r in _lines(tmp_path)}
    assert "TaskLost" in records[1]["error"] and "SIGSEGV" in records[1]["error"]
    assert records[1]["factors"] == factors(quick, 0, 1)
    assert all("error" not in records[i] for i in (0, 2))


def test_a_sample_runs_no_baseline_and_its_closed_loop_is_the_same(quick, fmu_dir):
    """baseline=False skips the uncontrolled run only: the closed loop's summary is the
    same to the bit."""
    from cosim.engine.simulation import simulate
    with_baseline = simulate(quick, fmus=fmu_dir, record=False)
    without = simulate(quick, fmus=fmu_dir, record=False, baseline=False)
    assert with_baseline.baseline is not None and without.baseline is None
    assert with_baseline.summary["events_uncontrolled"] > 0
    assert without.summary["events_uncontrolled"] is None
    timed = {k for k in with_baseline.summary if k.startswith("wall_time")}
    differ = {k for k in with_baseline.summary
              if k not in timed and with_baseline.summary[k] != without.summary[k]}
    assert differ == {"events_uncontrolled"}


@pytest.mark.long
def test_resume_computes_only_missing_samples(quick, fmu_dir, tmp_path):
    assert sweep(quick, 2, 3, tmp_path, fmu_dir, workers=2)["computed"] == 2
    first = (tmp_path / SAMPLES).read_text()
    with open(tmp_path / SAMPLES, "a") as f:  # a line cut by a kill
        f.write('{"sample": 2, "fact')
    result = sweep(quick, 4, 3, tmp_path, fmu_dir, workers=2)
    assert result["computed"] == 2 and result["samples"] == 4
    text = (tmp_path / SAMPLES).read_text()
    assert text.startswith(first) and sorted(r["sample"] for r in _lines(tmp_path)) == [0, 1, 2, 3]
    with pytest.raises(SweepError, match="holds another sweep"):
        sweep(quick, 4, 4, tmp_path, fmu_dir, workers=2)


def _wait_until(condition, what: str, procs, timeout: float = 60.0) -> None:
    """Poll ``condition`` until it holds; fail at once if one of ``procs`` has exited
    and after ``timeout`` seconds otherwise (a generous deadline: it only bounds a
    broken start, a working one returns at the first condition that holds)."""
    import time
    deadline = time.monotonic() + timeout
    while not condition():
        for p in procs:
            if p.poll() is not None:
                pytest.fail(f"waiting for {what}: {' '.join(p.args[1:3])} exited with "
                            f"code {p.returncode}")
        if time.monotonic() > deadline:
            pytest.fail(f"waiting for {what}: not within {timeout} s")
        time.sleep(0.05)


def _accepts_connections(port: int) -> bool:
    import socket
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1.0):
            return True
    except OSError:
        return False


@pytest.mark.long
def test_sweep_on_an_external_cluster_started_with_the_dask_cli(quick, fmu_dir, tmp_path):
    """--scheduler: a scheduler and a worker started as a user would, with the dask CLI."""
    import socket
    import subprocess
    import sys

    from dask.distributed import Client
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        # the scheduler is up once its port accepts connections
        _wait_until(lambda: _accepts_connections(port), "the scheduler's port", procs)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                       address, "--nthreads", "1", "--nworkers", "1",
                                       "--dashboard-address", ":0"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        # and the cluster is usable once the worker has registered with it (else a worker
        # that failed to start would leave the sweep waiting for ever)
        with Client(address, timeout=30) as client:
            _wait_until(lambda: len(client.scheduler_info()["workers"]) >= 1,
                        "the worker to register", procs)
        result = sweep(quick, 2, 5, tmp_path, fmu_dir, scheduler=address)
        assert result["computed"] == 2 and result["failed"] == 0
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=60)


@pytest.mark.long  # a real sweep on its own cluster: ~25 s, in CI
def test_ctrl_c_in_the_terminal_stops_a_sweep_with_one_line(fmu_dir, tmp_path, plant_fmu_path,
                                                           controller_fmu_path):
    """A terminal's Ctrl-C reaches the whole process group, the Dask workers included:
    exit 130 and the one line, no worker traceback or task warnings, no process left.
    Samples of 31 years keep a worker busy when the signal comes, so the shutdown has to
    kill it (the nanny's warning, seen in CI)."""
    import os
    import signal
    import subprocess
    import sys
    out = tmp_path / "sweep"
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "sweep", "--samples", "4",
                             "--stop", "31y", "--quiet", "--no-build", "--out", str(out),
                             "--fmus", str(fmu_dir)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)

    def samples_done() -> bool:
        path = out / SAMPLES
        return path.is_file() and bool(path.read_text().strip())
    _wait_until(samples_done, "a first sample", [proc])  # the workers are busy
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["cosim: interrupted (SIGINT)"], err

    def group_empty() -> bool:  # multiprocessing's resource tracker takes a second or two
        return not subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True,
                                  text=True).stdout.strip()
    _wait_until(group_empty, "the workers to end", [], timeout=30)


@pytest.mark.parametrize("bad, problem", [
    ([], "not a JSON object"),
    ({"sample": 1, "factors": [1.0, 2.0], "error": "x"}, "factors: expected a table"),
    ({"sample": 1, "factors": {"gamma2": 1.0}, "events": 3.0, "series": [[0.0, "a", 1.0]],
      "conditions_held": True}, "series: expected rows of numbers"),
])
def test_a_samples_file_with_a_line_that_is_no_sample_is_refused_naming_it(
        bad, problem, tmp_path, fmu_dir, plant_fmu_path, controller_fmu_path):
    """A whole line of samples.jsonl that is not a record run_sample writes failed in the
    table or the plots, naming neither the file nor the line ("'list' object has no
    attribute ...")."""
    import subprocess
    import sys
    scenario = load_scenario("scenario-1").with_options(duration=30 * 86400.0)
    out = tmp_path / "sw"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"scenario": scenario.to_json(), "seed": 0}))
    good = {"sample": 0, "factors": factors(scenario, 0, 0), "error": "RuntimeError: x"}
    (out / SAMPLES).write_text(json.dumps(good) + "\n" + json.dumps(bad) + "\n")
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "sweep", "--samples", "2", "--stop",
                        "30d", "--quiet", "--out", str(out), "--fmus", str(fmu_dir),
                        "--no-build"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stdout + r.stderr
    assert r.stderr.startswith(f"cosim: error: {out / SAMPLES}: line 2: not a sample record "
                               f"({problem}"), r.stderr
    assert r.stderr.count("\n") == 1, r.stderr
