"""cosim sweep on a real dask.distributed LocalCluster with 2 worker processes."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from cosim.scenario import load_scenario
from cosim.sweep import SAMPLES, SweepError, factors, run_sample, sweep


@pytest.fixture(scope="module")
def quick():
    s = load_scenario("scenario-1").with_options(duration=60 * 86400.0)
    return replace(s, spin_up_step=120 * 86400.0, transient=30 * 86400.0)


def _lines(out):
    return [json.loads(line) for line in (out / SAMPLES).read_text().splitlines()]


def test_sweep_on_two_workers_matches_a_local_run_of_each_sample(quick, fmu_dir, tmp_path,
                                                                   plant_fmu_path,
                                                                   controller_fmu_path):
    result = sweep(quick, 4, 7, tmp_path, fmu_dir, workers=2)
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


def test_failed_samples_are_reported_not_lost(quick, fmu_dir, tmp_path):
    broken = quick.with_options(overrides={"plant": {"max_step": 1e-9}})
    result = sweep(broken, 2, 0, tmp_path, fmu_dir, workers=2)
    assert result["failed"] == 2 and result["samples"] == 2
    for r in _lines(tmp_path):
        assert "sub-steps of max_step" in r["error"] and "series" not in r
    assert "sub-steps of max_step" in (tmp_path / "metrics.csv").read_text()
    assert sweep(broken, 2, 0, tmp_path, fmu_dir, workers=2)["computed"] == 0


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


def test_sweep_on_an_external_cluster_started_with_the_dask_cli(quick, fmu_dir, tmp_path):
    """--scheduler: a scheduler and a worker started as a user would, with the dask CLI."""
    import socket
    import subprocess
    import sys
    import time
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    procs = [subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        time.sleep(2)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                       address, "--nthreads", "1", "--nworkers", "1",
                                       "--dashboard-address", ":0"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        result = sweep(quick, 2, 5, tmp_path, fmu_dir, scheduler=address)
        assert result["computed"] == 2 and result["failed"] == 0
    finally:
        for p in reversed(procs):
            p.terminate()
            p.wait(timeout=60)
