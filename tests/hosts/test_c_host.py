"""Both FMUs in a non-Python host: a small C program (fmi2_host.c, compiled here with the
system C compiler) loads each FMU's binary with dlopen(RTLD_LOCAL) in a process with no
environment variables at all, runs it, and must print the outputs fmpy computes; run
many times, it must never crash at exit."""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest

from cosim.engine.fmu_instance import FmuInstance

HOST = Path(__file__).with_name("fmi2_host.c")
TWO = Path(__file__).with_name("two_fmu_host.c")
INPUTS = {
    "plant": {"Q[1]": -0.5, "Q[2]": -0.5, "Q[20]": 0.25},
    "controller": {**{f"y_u[{i}]": 30e6 + i * 1e5 for i in range(1, 6)}, "y_R[1]": 3e-8,
                   **{f"r_u[{i}]": 29e6 for i in range(1, 6)}, "r_R[1]": 3.1e-8,
                   "D[1]": -1.5},
}
STEPS, H = 20, 86400.0


def _compile(source: Path, tmp_path_factory, shared: bool = False) -> Path:
    """``source`` compiled with the system C compiler: a program, or a shared library."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.fail("no C compiler: the host tests need cc or gcc")
    out = tmp_path_factory.mktemp("host") / (source.stem + (".so" if shared else ""))
    flags = ["-shared", "-fPIC"] if shared else []
    subprocess.run([cc, *flags, "-O1", "-Wall", "-o", str(out), str(source), "-ldl"],
                   check=True)
    return out


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    return _compile(HOST, tmp_path_factory)


def _unpacked(path: Path, tmp: Path) -> Path:
    out = tmp / path.stem
    with zipfile.ZipFile(path) as z:
        z.extractall(out)
    return out


def _run_host(host, fmu_path, tmp, name, env=None):
    md = fmpy.read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    folder = _unpacked(fmu_path, tmp)
    args = [str(host), str(folder), md.coSimulation.modelIdentifier, md.guid, str(STEPS),
            repr(H), ",".join(f"{vr[n]}={v!r}" for n, v in INPUTS[name].items()),
            ",".join(str(vr[n]) for n in outputs)]
    return subprocess.run(args, capture_output=True, text=True, env=env or {},
                          timeout=300), outputs


def _fmpy_rows(fmu_path, name, outputs):
    # one BLAS thread, as the FMU's layer sets in a C host: a threaded matvec sums in
    # another order
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"), FmuInstance(fmu_path, name) as inst:
        inst.setup(0.0)
        inst.enter_initialization()
        inst.set(INPUTS[name])
        inst.exit_initialization()
        rows = []
        for k in range(STEPS + 1):
            rows.append([k * H, *inst.get(outputs)])
            if k < STEPS:
                inst.set(INPUTS[name])
                inst.step(k * H, H)
    return np.array(rows)


@pytest.mark.parametrize("name", ["plant", "controller"])
def test_c_host_with_no_environment_matches_fmpy(host, name, plant_fmu_path,
                                                 controller_fmu_path, tmp_path):
    path = plant_fmu_path if name == "plant" else controller_fmu_path
    r, outputs = _run_host(host, path, tmp_path, name)
    assert r.returncode == 0, r.stderr[-3000:]
    rows = np.array([[float(x) for x in line.split(",")] for line in r.stdout.splitlines()])
    expected = _fmpy_rows(path, name, outputs)
    assert rows.shape == expected.shape
    assert np.array_equal(rows, expected), np.abs(rows - expected).max()


RUNS = [2, pytest.param(5, marks=pytest.mark.long)]


@pytest.mark.parametrize("runs", RUNS)
@pytest.mark.parametrize("name", ["plant", "controller"])
def test_no_crash_at_host_exit_over_many_runs(host, name, runs, plant_fmu_path,
                                              controller_fmu_path, tmp_path):
    """The crash seen in another C host ("free(): corrupted unsorted chunks" in
    pythonfmu's Py_Finalize with scipy loaded): our helper starts the interpreter and
    never finalises it, so pythonfmu does not either."""
    path = plant_fmu_path if name == "plant" else controller_fmu_path
    for run in range(runs):
        r, _ = _run_host(host, path, tmp_path / str(run), name)
        assert r.returncode == 0, (run, r.returncode, r.stderr[-2000:])
        assert "corrupted" not in r.stderr and "double free" not in r.stderr


def _two_fmu_host_args(tmp_path_factory, tmp, *fmu_paths) -> list[str]:
    """two_fmu_host.c compiled, and its command line for the FMUs unpacked into ``tmp``."""
    args = [str(_compile(TWO, tmp_path_factory))]
    for path in fmu_paths:
        md = fmpy.read_model_description(str(path))
        args += [str(_unpacked(path, tmp)), md.coSimulation.modelIdentifier, md.guid]
    return args


@pytest.mark.parametrize("runs", RUNS)
def test_both_fmus_in_one_c_host_exit_cleanly_every_time(tmp_path_factory, tmp_path, runs,
                                                         plant_fmu_path, controller_fmu_path):
    """Two pythonfmu FMUs in one process is where the exit crash lives: left to start and
    finalise Python itself, pythonfmu crashed this host at unload in 9 of 10 runs."""
    args = _two_fmu_host_args(tmp_path_factory, tmp_path, plant_fmu_path, controller_fmu_path)
    for run in range(runs):
        r = subprocess.run(args, capture_output=True, text=True, env={}, timeout=300)
        assert r.returncode == 0, (run, r.returncode, r.stderr[-2000:])
