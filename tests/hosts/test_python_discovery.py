"""Python found on the target machine: an FMU built in a virtual environment that is then
moved away, run by a C host (``fmi2_host.c``) with no environment but PATH.

* With a Python 3.x (the build's minor version) on PATH whose environment has the
  packages, the FMU must run, every time, with the outputs of a run on the build machine.
* With none (only a python3 that lacks them, or no PATH at all), fmi2Instantiate must
  return NULL after one log line naming what each candidate lacks and the fix, and the
  host must exit cleanly (no abort, no segfault).
* ``cosim retarget FMU --python PATH`` makes the FMU run again with no Python on PATH.

The environments are small venvs (``--without-pip``) whose site-packages reach the test
environment's through a ``.pth`` line, so nothing is copied.
"""
from __future__ import annotations

import subprocess
import sys
import sysconfig
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import fmpy
import pytest

from tests.hosts.test_c_host import HOST, INPUTS, _compile

STEPS, H = 20, 86400.0
LONG_RUNS, QUICK_RUNS = 10, 1


def _venv(path: Path, with_packages: bool) -> Path:
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(path)], check=True)
    if with_packages:
        site = Path(sysconfig.get_paths(vars={"base": str(path)})["purelib"])
        ours = sysconfig.get_paths()["purelib"]
        (site / "_test_env.pth").write_text(f"import site; site.addsitedir({ours!r})\n")
    return path / "bin" / "python"


@pytest.fixture(scope="module")
def moved(tmp_path_factory):
    """(the FMU built in a venv that was then moved away, a venv with the packages, a bin
    folder whose python3 lacks them, the host)."""
    tmp = tmp_path_factory.mktemp("discovery")
    build_python = _venv(tmp / "buildenv", True)
    out = tmp / "fmus"
    subprocess.run([str(build_python), "-c", "import sys; from controller_fmu.build import "
                    "build_controller_fmu as b; b(sys.argv[1], force=True)", str(out)],
                   check=True, cwd=tmp)
    fmu = out / "SuperTwistingController.fmu"
    with zipfile.ZipFile(fmu) as z:
        assert f"build = {build_python}" in z.read("resources/python.txt").decode()
    (tmp / "buildenv").rename(tmp / "buildenv-moved")  # the build machine is gone
    good = _venv(tmp / "target", True)
    bare = tmp / "bare"
    bare.mkdir()
    (bare / "python3").symlink_to(getattr(sys, "_base_executable", sys.executable))
    return fmu, good, bare, _compile(HOST, tmp_path_factory)


def _host(host, folder: Path, md, env):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    args = [str(host), str(folder), md.coSimulation.modelIdentifier, md.guid, str(STEPS),
            repr(H), ",".join(f"{vr[n]}={v!r}" for n, v in INPUTS["controller"].items()),
            ",".join(str(vr[n]) for n in outputs)]
    return subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)


def _unpack(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


def _outcomes(moved, tmp_path, runs: int):
    fmu, good, bare, host = moved
    md = fmpy.read_model_description(str(fmu))
    folder = _unpack(fmu, tmp_path / "fmu")
    reference = _host(host, folder, md, {"PATH": str(good.parent)})
    assert reference.returncode == 0, reference.stderr[-3000:]
    assert len(reference.stdout.splitlines()) == STEPS + 1
    envs = [{"PATH": str(good.parent)}] * runs + [{"PATH": str(bare)}] * runs + [{}]
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda env: (env, _host(host, folder, md, env)), envs))
    for env, r in results:
        if env.get("PATH") == str(good.parent):
            assert r.returncode == 0, r.stderr[-3000:]
            assert r.stdout == reference.stdout  # the same outputs every time
            continue
        # no Python with the packages: NULL at fmi2Instantiate, one line, a clean exit
        assert r.returncode == 4 and r.stdout == "", (env, r.returncode, r.stderr[-3000:])
        lines = [line for line in r.stderr.splitlines() if line.startswith("[")]
        assert len(lines) == 1, r.stderr
        line = lines[0]
        assert "no Python 3." in line and "build: " in line and "does not exist" in line, line
        assert "cosim retarget" in line and "python.txt" in line, line
        if env:  # the base interpreter of this test has numpy and scipy, not scikit-fem
            assert f"{bare}/python3 cannot import" in line and "skfem" in line, line
        assert "corrupted" not in r.stderr and "Segmentation" not in r.stderr


def test_moved_build_environment_quick(moved, tmp_path):
    _outcomes(moved, tmp_path, QUICK_RUNS)


@pytest.mark.long
def test_moved_build_environment_10_runs_each(moved, tmp_path):
    _outcomes(moved, tmp_path, LONG_RUNS)


def test_retarget_points_a_moved_fmu_at_another_python(moved, tmp_path):
    fmu, good, bare, host = moved
    copy = tmp_path / fmu.name
    copy.write_bytes(fmu.read_bytes())
    cosim = Path(sys.executable).with_name("cosim")
    wrong = subprocess.run([str(cosim), "retarget", str(copy), "--python", str(bare / "python3")],
                           capture_output=True, text=True)
    assert wrong.returncode == 1 and "skfem" in wrong.stderr, wrong.stderr
    r = subprocess.run([str(cosim), "retarget", str(copy), "--python", str(good)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with zipfile.ZipFile(copy) as z:
        config = z.read("resources/python.txt").decode()
    assert f"python = {good}" in config and "\nbuild = \n" in config
    md = fmpy.read_model_description(str(copy))
    run = _host(host, _unpack(copy, tmp_path / "fmu"), md, {})  # no PATH at all
    assert run.returncode == 0, run.stderr[-3000:]
    assert len(run.stdout.splitlines()) == STEPS + 1


def test_fmpy_without_a_package_fails_at_instantiate_naming_it(plant_fmu_path, tmp_path):
    """A Python host whose environment cannot import scipy: fmi2Instantiate returns NULL
    after one log line naming scipy, with debug logging off (fmpy alone would only say
    "Failed to instantiate model")."""
    python = _venv(tmp_path / "env", True)
    site = Path(sysconfig.get_paths(vars={"base": str(tmp_path / "env")})["purelib"])
    blocked = site / "blocked"
    blocked.mkdir()
    (blocked / "scipy.py").write_text(
        'raise ImportError("No module named scipy (blocked for the test)", name="scipy")\n')
    (site / "_block.pth").write_text(f"import sys; sys.path.insert(0, {str(blocked)!r})\n")
    r = subprocess.run([str(python), "-c", "import sys, fmpy; fmpy.simulate_fmu(sys.argv[1], "
                        "stop_time=86400.0, output_interval=86400.0)", str(plant_fmu_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode != 0 and "Failed to instantiate model" in r.stderr
    lines = [line for line in (r.stdout + r.stderr).splitlines() if line.startswith("[")]
    assert len(lines) == 1, lines
    assert "cannot import scipy" in lines[0] and "install" in lines[0], lines[0]
    assert "Segmentation" not in r.stderr and "corrupted" not in r.stderr


def test_one_environments_python_and_python3_build_one_fmu(tmp_path, monkeypatch):
    """`cosim` (a script that says python3) and `python -m cosim.cli` are one interpreter:
    their FMUs must have one fingerprint, or each switch rebuilds the FMUs and misses the
    spin-up cache. Another environment's Python is another interpreter."""
    from fmi_facade.build import fingerprint
    from plant_fmu.build import PACKAGES
    real = Path(sys.executable).resolve()
    prints = {}
    for env, name in [("a", "python"), ("a", "python3"), ("b", "python")]:
        exe = tmp_path / env / "bin" / name
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.symlink_to(real)
        monkeypatch.setattr(sys, "executable", str(exe))
        prints[env, name] = fingerprint(PACKAGES, extra="ReservoirPlant")
    assert prints["a", "python"] == prints["a", "python3"]
    assert prints["a", "python"] != prints["b", "python"]
