"""The installed ``cosim`` command, run as a user runs it (in a subprocess)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

SUBCOMMANDS = ["build", "run", "resume", "ssp", "sweep", "plot", "list", "reference", "validate",
               "convergence", "show", "cache"]


def cosim(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600, env=env)


def test_run_default_scenario_writes_results_summary_and_plots(tmp_path, fmu_dir):
    out, tmp = tmp_path / "r", tmp_path / "tmp"
    tmp.mkdir()
    r = cosim("run", "--stop", "60d", "--quiet", "--out", str(out), "--fmus", str(fmu_dir),
              env=dict(os.environ, TMPDIR=str(tmp)))
    assert r.returncode == 0, r.stderr
    # the command ends with os._exit once main returns (cosim.cli.entry): the exit
    # handlers still ran, which remove fmpy's folders of the instances
    assert not list(tmp.iterdir())
    assert "scenario-1: 60 steps of 86400 s (gauss-seidel)" in r.stdout
    lines = (out / "results.csv").read_text().splitlines()
    names, units = lines[0].split(","), lines[1].split(",")
    assert names[:3] == ["time", "date", "plant.y_u[1]"]
    assert units[:3] == ["s", "ISO 8601", "Pa"]
    # the date column: the scenario's start (1 December 1991) plus each row's time
    import datetime as dt
    for line in lines[2:]:
        t, date = line.split(",")[:2]
        assert date == (dt.date(1991, 12, 1) + dt.timedelta(seconds=float(t))).isoformat()
    assert "controller.Q[29]" in names and "controller.D[1]" in names
    assert units[names.index("controller.Q[1]")] == "m3/s"
    assert len(lines) == 2 + 61
    import re
    from pathlib import Path
    guide = (Path(__file__).parent.parent / "docs" / "user-guide.md").read_text()
    said = re.search(r"(\d+) columns for the\s+paper's scenarios", guide)
    assert said and len(names) == int(said.group(1))  # what the guide says, from a run
    assert units[names.index("plant.area_below")] == "m2"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "scenario-1" and summary["steps"] == 60
    assert summary["physical"] is True and "not physical" not in r.stderr
    for png in ("outputs", "wells", "error_norm", "events"):
        assert (out / f"{png}.png").stat().st_size > 10_000
    (out / "events.png").unlink()
    r = cosim("plot", str(out))
    assert r.returncode == 0 and (out / "events.png").exists()


def test_a_run_that_crosses_a_pressure_limit_says_so_in_one_warning_line(tmp_path, fmu_dir):
    """u_lower = 34 MPa is above the whole spun-up field (about 19 MPa): the run is not
    physical from its first point, all of the field below the limit."""
    out = tmp_path / "r"
    r = cosim("run", "--stop", "30d", "--quiet", "--no-plots", "--set", "plant.u_lower=34e6",
              "--out", str(out), "--fmus", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["physical"] is False and s["u_lower_MPa"] == 34.0
    lines = (out / "results.csv").read_text().splitlines()
    names = lines[0].split(",")
    names.remove("date")  # text; the time column is the first
    rows = [[float(v) for i, v in enumerate(line.split(",")) if i != 1] for line in lines[2:]]
    u_min = [row[names.index("plant.u_min")] for row in rows]
    below = [row[names.index("plant.area_below")] for row in rows]
    # results.csv holds 12 significant digits of the values the summary saw
    assert s["u_min_MPa"] == pytest.approx(min(u_min) / 1e6, rel=1e-11)
    assert s["u_min_time_s"] == pytest.approx(rows[u_min.index(min(u_min))][0], rel=1e-11)
    assert s["u_min_time_yr"] == pytest.approx(s["u_min_time_s"] / (365.25 * 86400))
    assert s["area_below_max_km2"] == pytest.approx(max(below) / 1e6, rel=1e-11)
    assert s["area_below_max_percent"] == pytest.approx(100.0, rel=1e-12)  # all of it
    assert s["area_below_max_time_s"] == 0.0  # from the first point
    assert s["area_above_max_km2"] == 0.0 and s["area_above_max_time_s"] is None
    warning, = [line for line in r.stderr.splitlines() if "not physical" in line]
    assert warning.startswith(f"warning: not physical: u fell to {s['u_min_MPa']:.4g} MPa "
                              f"(below u_lower = 34 MPa) at ")
    assert warning.endswith("; up to 100.0 % of the field was below it (at 0.0 y)"), warning


def test_run_with_a_cache_folder_that_cannot_be_made_warns_and_succeeds(tmp_path, fmu_dir):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "--stop", "30d", "--quiet",
                        "--no-plots", "--out", str(tmp_path / "r"), "--fmus", str(fmu_dir)],
                       capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, XDG_CACHE_HOME=str(blocker)))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "r" / "results.csv").is_file()
    warning, = [line for line in r.stderr.splitlines() if "cache" in line]
    assert warning.startswith("warning: the spin-up cache was not kept (" + str(blocker))


@pytest.mark.long  # three FMU builds: ~10 s, in CI
def test_builds_started_together_in_one_folder_all_succeed(tmp_path):
    """Three `cosim build` at once into one empty folder (as runs started together do):
    every one succeeds, and the FMUs they leave are whole and up to date."""
    from cosim.engine.fmus import stale
    out = tmp_path / "fmus"
    runs = [subprocess.Popen([sys.executable, "-m", "cosim.cli", "build", "--out", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(3)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in runs]
    assert all(code == 0 for code, _ in results), results
    assert stale(out, ["ReservoirPlant", "SuperTwistingController"]) == []
    assert sorted(f.name for f in out.iterdir() if "partial" in f.name) == []


@pytest.mark.long  # two FMU builds: ~10 s, in CI
def test_an_fmu_left_without_its_fmi_layer_is_rebuilt_where_a_compiler_is(tmp_path):
    """An FMU whose sources are current but that lacks our C layer (built where there was
    no compiler, or by an interrupted build before that stopped it) is rebuilt, once."""
    import zipfile
    out = tmp_path / "fmus"
    assert cosim("build", "--out", str(out)).returncode == 0
    fmu = out / "ReservoirPlant.fmu"
    with zipfile.ZipFile(fmu) as z:
        entries = {i.filename: z.read(i.filename) for i in z.infolist()}
    layerless = {n: b for n, b in entries.items() if not n.endswith("_pythonfmu.so")}
    assert len(layerless) == len(entries) - 1
    with zipfile.ZipFile(fmu, "w") as z:
        for name, data in layerless.items():
            z.writestr(name, data)
    r = cosim("build", "--out", str(out))
    assert r.returncode == 0 and "building ReservoirPlant.fmu in" in r.stderr, r.stderr
    with zipfile.ZipFile(fmu) as z:
        assert any(n.endswith("_pythonfmu.so") for n in z.namelist())
    r = cosim("build", "--out", str(out))
    assert r.returncode == 0 and "building" not in r.stderr


def test_run_history_and_list(tmp_path, fmu_dir):
    r = cosim("run", "history", "--stop", "2y", "--step", "10d", "--quiet", "--no-plots",
              "--out", str(tmp_path / "h"), "--fmus", str(fmu_dir))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "h" / "summary.json").read_text())["kind"] == "history"
    r = cosim("list")
    assert r.returncode == 0
    assert [line.split()[0] for line in r.stdout.splitlines()] == \
        ["history", "scenario-1", "scenario-1-feasible", "scenario-1-feedforward",
         "scenario-1-optimal", "scenario-2", "scenario-2-feasible", "scenario-2-feedforward",
         "scenario-2-optimal"]
    # and the user guide names every one (scenario-N-... for both numbers)
    from pathlib import Path
    guide = (Path(__file__).parent.parent / "docs" / "user-guide.md").read_text()
    listed = guide[guide.index("**`cosim list`**"):].split("\n\n", 1)[0]
    for line in r.stdout.splitlines():
        name = line.split()[0]
        assert f"`{name}`" in listed or f"`{name.replace('1', 'N').replace('2', 'N')}`" \
            in listed, name


@pytest.mark.parametrize("args,message", [
    (["run", "--step", "1 fortnight"], "invalid duration '1 fortnight'"),
    (["run", "nosuch"], "nosuch: no such scenario file or built-in scenario"),
    (["run", "--set", "plant.refinment=2"],
         "--set plant.refinment=2: not a parameter of the plant FMU"),
        (["run", "--set", "plant.diffusivity=-1"],
         "--set plant.diffusivity=-1: diffusivity must be positive"),
        # outside the range the FMU declares: named as typed, before any FMU is loaded
        (["run", "--set", "plant.diffusivity=1e308"],
         "--set plant.diffusivity=1e+308: 1e+308 is outside the FMU's range [1e-06, 10000.0]"),
        (["run", "--set", "controller.Q_max=1e9"],
         "--set controller.Q_max=1000000000.0: 1000000000.0 is outside the FMU's range "
         "[1e-06, 1000000.0]"),
        (["run", "--step", "0"], "--step: invalid duration '0': must be positive"),
        (["run", "--stop", "0"], "--stop: invalid duration '0': must be positive"),
        (["validate", "bad.toml"], "bad.toml: not an FMU (an FMU is a zip archive"),
    (["run", "--set", "controller.beta0=2e-9"], "eq:constants requires beta0 < 2 beta"),
    (["run", "--set", "plant=3"], "expected plant.NAME=VALUE"),
    (["run", "bad.toml"], "bad.toml: not valid TOML"),
    (["plot", "nowhere"], "summary.json: cannot read a run summary"),
    (["validate", "missing.fmu"], "missing.fmu: no such FMU"),
])
def test_errors_are_one_readable_line(tmp_path, args, message):
    (tmp_path / "bad.toml").write_text("name = [unclosed\n")
    r = cosim(*args, cwd=tmp_path)
    assert r.returncode != 0
    assert r.stderr.strip().count("\n") == 0 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_help_everywhere(command):
    r = cosim(command, "--help")
    assert r.returncode == 0 and "usage: cosim" in r.stdout


def test_validate_exit_code_counts_problems(plant_fmu_path, controller_fmu_path, fmu_dir):
    from signals_fmu.build import build_signals_fmu
    r = cosim("validate", str(plant_fmu_path), str(controller_fmu_path),
              str(build_signals_fmu(fmu_dir)))
    assert r.returncode == 0 and r.stdout.count("no problems") == 3
    assert r.stdout.count("stepping: C kernels") == 2
    assert r.stdout.count("stepping: Python (this model has no C kernel)") == 1


def test_validate_tells_an_fmu_without_its_c_layer(plant_fmu_path, tmp_path):
    """pythonfmu's binary alone (an FMU built where no C compiler was found): numpy."""
    import zipfile
    bare = tmp_path / "ReservoirPlant.fmu"
    with zipfile.ZipFile(plant_fmu_path) as z, zipfile.ZipFile(bare, "w") as out:
        for name in z.namelist():
            if name == "binaries/linux64/ReservoirPlant.so":
                continue
            data = z.read(name)
            out.writestr(name.replace("_pythonfmu.so", ".so"), data)
    r = cosim("validate", str(bare))
    assert "stepping: numpy (no C layer" in r.stdout, r.stdout


def test_an_unwritable_output_folder_is_refused_before_anything_runs(tmp_path):
    """A file named as the folder, and (where chattr works) an immutable folder, which
    even root cannot write: one line naming --out, before any FMU is built."""
    (tmp_path / "taken").write_text("not a folder")
    r = cosim("run", "--out", "taken", "--quiet", cwd=tmp_path)
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "--out taken: is a file, not a folder" in r.stderr
    assert not (tmp_path / "fmus").exists()
    locked = tmp_path / "locked"
    locked.mkdir()
    if subprocess.run(["chattr", "+i", str(locked)], capture_output=True).returncode:
        pytest.skip("chattr +i is not available here")
    try:
        r = cosim("run", "--out", "locked", "--quiet", cwd=tmp_path)
    finally:
        subprocess.run(["chattr", "-i", str(locked)])
    assert r.returncode == 1 and r.stderr.count("\n") == 1, r.stderr
    assert "--out locked: cannot write there" in r.stderr
    assert not (tmp_path / "fmus").exists()


@pytest.mark.long  # a CLI sweep starts its own Dask cluster: ~14 s, in CI
def test_sweep_writes_a_table_that_loads_as_numbers(tmp_path, fmu_dir):
    """metrics.csv reads back with the csv module and float() on every numeric cell."""
    import csv
    out, tmp = tmp_path / "sw", tmp_path / "tmp"
    tmp.mkdir()
    r = cosim("sweep", "scenario-1", "--samples", "2", "--stop", "30d", "--workers", "1",
              "--quiet", "--out", str(out), "--fmus", str(fmu_dir),
              env=dict(os.environ, TMPDIR=str(tmp)))
    assert r.returncode == 0, r.stderr
    assert not list(tmp.glob("cosim-sweep-fmus-*"))  # the worker's copy of the FMUs stayed
    assert "scenario-1: 2 samples (2 computed now" in r.stdout
    with open(out / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(row["sample"]) for row in rows] == [0, 1]
    for row in rows:
        assert row["error"] == ""
        for name, cell in row.items():
            if name not in ("sample", "error"):
                float(cell)  # a number (nan for the metrics after a transient not reached)
        assert row["conditions_held"] in ("0", "1")
        assert 0.7 <= float(row["factor_diffusivity"]) <= 1.3
