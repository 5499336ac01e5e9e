"""Commands that fail before the work, not after it, and leave nothing behind; runs that
record what was changed; the demand's volume without its samples."""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import cosim
from cosim import cli
from cosim.cli.common import load
from cosim.cli.show import builtin_text
from cosim.cli.ssp import ecos_command
from cosim.scenarios import signals
from cosim.scenarios.durations import UNITS
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import load_scenario

YEAR, DAY = UNITS["y"], UNITS["d"]


def _main(capsys, *argv):
    code = cli.main(list(argv))
    return code, capsys.readouterr().err.strip()


@pytest.mark.parametrize("argv", [
    ["sweep", "--samples", "2", "--scheduler", "tcp://127.0.0.1:1"],
    ["study", "robustness", "--scheduler", "tcp://127.0.0.1:1"],
])
def test_a_scheduler_without_dask_is_refused_before_any_work(argv, monkeypatch, capsys,
                                                            tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    code, err = _main(capsys, *argv, "--out", str(tmp_path / "out"))
    assert code == 1 and f"cosim {' '.join(argv[:2 if argv[0] == 'study' else 1])} needs " \
        "dask.distributed" in err and "[sweep]" in err
    assert not (tmp_path / "out").exists()


def test_report_without_dask_is_refused_only_where_it_cannot_fork(monkeypatch, capsys,
                                                                 tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)
    monkeypatch.setattr("cosim.forked.can_fork", lambda: False)
    code, err = _main(capsys, "report", "--out", str(tmp_path / "report"))
    assert code == 1 and "cosim report needs dask.distributed" in err and "[sweep]" in err
    assert not (tmp_path / "report").exists()


def test_an_ecospy_whose_library_does_not_load_still_names_the_command(monkeypatch, tmp_path):
    (tmp_path / "ecospy.py").write_text(
        "raise OSError('libtbb.so.12: cannot open shared object file')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "ecospy", raising=False)
    monkeypatch.setattr("shutil.which", lambda name: None)
    assert "libtbb12" in ecos_command()


def test_convergence_levels_beyond_the_plant_are_refused(capsys):
    code, err = _main(capsys, "convergence", "--levels", "0-7")
    assert code == 1 and "0..6" in err and err.count("\n") == 0


@pytest.mark.parametrize("step_yr, suggested", [(10, "10.33y"), (7, "7.75y"), (5, "5.167y")])
def test_a_step_that_runs_past_the_duration_is_refused_naming_one_that_divides_it(
        step_yr, suggested):
    s = load_scenario("scenario-1")
    with pytest.raises(ScenarioError, match=rf"beyond the duration of 31y; take a step that "
                                            rf"divides it, e.g. {suggested}"):
        s.with_options(step=step_yr * YEAR)
    n = round(s.duration / (step_yr * YEAR))
    assert s.with_options(step=s.duration / n).n_steps == n


@pytest.mark.parametrize("duration", [31 * YEAR, YEAR, YEAR / 12, 60 * DAY])
def test_calendar_durations_at_a_day_are_run(duration):
    s = load_scenario("scenario-1").with_options(duration=duration)
    assert 0 <= s.n_steps * s.step - duration < DAY


def test_a_step_that_runs_a_little_past_the_duration_is_said(capsys):
    load(cli.parser().parse_args(["run", "--step", "2y"]))
    assert "16 steps of 2y run to 32y, 1y beyond the duration" in capsys.readouterr().err
    load(cli.parser().parse_args(["run", "--stop", "1mo"]))  # 0.56 d of 30.4 d: 1.8 %
    assert "beyond the duration" in capsys.readouterr().err
    load(cli.parser().parse_args(["run", "--stop", "1y"]))  # 0.75 d of 365.25 d
    assert capsys.readouterr().err == ""


def test_a_step_far_from_the_scenarios_is_warned_about_once_accepted(capsys):
    args = cli.parser().parse_args(["run", "--step", "6h", "--stop", "30d"])
    load(args)
    assert capsys.readouterr().err == ""
    args = cli.parser().parse_args(["run", "--step", "1h", "--stop", "30d"])
    assert load(args).step == 3600.0
    assert "0.0417 times the scenario's step (1d)" in capsys.readouterr().err


@pytest.mark.parametrize("signal", ["history", "constant", "series"])
def test_the_demands_volume_without_its_samples_is_the_sum_of_its_samples(
        monkeypatch, signal):
    """Beyond SAMPLES_AT_ONCE the volume is computed without the samples (a history's
    step means telescope); it must be the sum of them."""
    s = load_scenario("scenario-1")
    from reservoir.production import load_production
    production = load_production()
    row = s.demand[0]
    if signal == "constant":
        row = type(row)(signal="constant", value=-123.4, scale=1.0)
    elif signal == "series":
        row = type(row)(signal="series", times=(0.0, 3 * YEAR, 9 * YEAR),
                        values=(-50.0, -200.0, -10.0), scale=0.7)
    n, step = 5000, 0.5 * DAY
    sampled = signals.demand_volume((row,), production, s.start, step, n)
    monkeypatch.setattr(signals, "SAMPLES_AT_ONCE", 999)
    unsampled = signals.demand_volume((row,), production, s.start, step, n)
    assert unsampled == pytest.approx(sampled, rel=1e-12)


def test_history_cut_short_reports_no_count_for_a_window_it_does_not_cover(fmu_dir):
    r = cosim.simulate("history", stop="5y", fmus=fmu_dir)
    assert r.summary["events_dec1991_jan2023"] is None


def test_a_refused_command_leaves_no_folder_and_a_missing_parent_is_refused(
        capsys, tmp_path, monkeypatch, fmu_dir):
    code, err = _main(capsys, "run", "--set", "plant.nope=1", "--out", str(tmp_path / "run"))
    assert code == 1 and "not a parameter" in err
    assert not (tmp_path / "run").exists()
    out = tmp_path / "made" / "run"
    code, err = _main(capsys, "run", "--stop", "1d", "--out", str(out))
    assert code == 1 and f"its folder {tmp_path / 'made'} does not exist" in err
    monkeypatch.chdir(tmp_path)  # the default results/NAME is made with its parent
    code, err = _main(capsys, "run", "--stop", "2d", "--no-plots", "--quiet", "--fmus",
                      str(fmu_dir), "--set", "plant.compressibility=6e-10")
    assert code == 0, err
    assert "replaced" not in err
    # a run refused after the notice leaves the earlier results as they were
    before = (tmp_path / "results" / "scenario-1" / "results.csv").read_bytes()
    code, err = _main(capsys, "run", "--stop", "1d", "--no-plots", "--quiet", "--fmus",
                      str(fmu_dir), "--outputs", "plant.nothing*")
    assert code == 1 and "'plant.nothing*' matches no column" in err
    assert "replaced" not in err  # refused before the notice
    assert (tmp_path / "results" / "scenario-1" / "results.csv").read_bytes() == before
    code, err = _main(capsys, "run", "--stop", "1d", "--no-plots", "--quiet", "--fmus",
                      str(fmu_dir), "--set", "plant.compressibility=6e-10")
    assert code == 0 and "cosim: the results of an earlier run in results/scenario-1/ are " \
        "replaced when this one completes" in err
    summary = json.loads((tmp_path / "results" / "scenario-1" / "summary.json").read_text())
    assert summary["overrides"] == {"plant.compressibility": 6e-10}
    assert summary["plant_parameters"]["compressibility"] == 6e-10
    assert summary["versions"]["numpy"] == np.__version__
    from cosim.engine.fmus import fmu_identity
    assert summary["fmus"]["ReservoirPlant"] == fmu_identity(
        fmu_dir / "ReservoirPlant.fmu", "ReservoirPlant")


@pytest.mark.parametrize("setting, message", [
    ("controller.l=0.5", "--set controller.l=0.5: the controller cannot be built: l must"),
    ("controller.K1=1", "--set controller.K1=1: K1 is an array of 6 values (K1[1] .. K1[6]):"
                        " give all 6, controller.K1=V1,V2,..., or one element, "
                        "controller.K1[i]=VALUE"),
    ("controller.gamma1_mx=1", "not a parameter of the controller FMU; did you mean "
                               "gamma1_max"),
])
def test_a_refused_setting_names_what_the_user_typed(capsys, setting, message):
    code, err = _main(capsys, "run", "--stop", "1d", "--no-plots", "--set", setting)
    assert code == 1 and message in err and "scenario-1.toml" not in err


def test_controller_settings_for_a_run_without_controller_are_refused(capsys):
    code, err = _main(capsys, "run", "history", "--stop", "1d", "--set", "controller.l=-0.5")
    assert code == 1 and "a history scenario runs the plant alone" in err


def test_the_api_names_itself_and_an_unknown_unit_lists_the_columns():
    with pytest.raises(ScenarioError, match=r"^simulate\(\): duration: expected a positive"):
        cosim.simulate(stop=-1)
    with pytest.raises(ScenarioError, match=r"^simulate\(\): ordering: expected one of"):
        cosim.simulate(ordering="jac")
    from cosim.results.table import Table
    with pytest.raises(KeyError, match=r"no column 'nope' \(columns: time, x"):
        Table(["time", "x"], ["s", "1"], np.zeros((1, 2))).unit("nope")


def test_show_prints_a_builtin_that_runs_from_anywhere_once_copied(capsys, tmp_path):
    code = cli.main(["show", "scenario-1-feasible"])
    text = capsys.readouterr().out
    assert code == 0 and 'geometry = "groningen-core"' in text
    copy = tmp_path / "elsewhere" / "mine.toml"
    copy.parent.mkdir()
    copy.write_text(text.replace('name = "scenario-1-feasible"', 'name = "mine"'))
    mine, builtin = load_scenario(copy), load_scenario("scenario-1-feasible")
    assert mine.geometry == builtin.geometry and mine.geometry.endswith("groningen-core.toml")
    code, err = _main(capsys, "show", "scenario-1-feasable")
    assert code == 1 and "did you mean scenario-1-feasible?" in err


def test_cache_lists_and_clears_what_runs_kept(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    from cosim.engine.cache import default_cache_dir
    from cosim.engine.feedforward import optimal_cache_dir
    default_cache_dir().mkdir(parents=True)
    (default_cache_dir() / ("a" * 64 + ".spinup")).write_bytes(b"x" * 1000)
    (optimal_cache_dir() / "optimal-b").mkdir(parents=True)
    (optimal_cache_dir() / "optimal-b" / "optimum.json").write_text("{}")
    assert cli.main(["cache"]) == 0
    listed = capsys.readouterr().out
    assert "spin-up: " in listed and "(1 entries" in listed and "a" * 40 in listed
    assert "optimal: " in listed and "optimal-b" in listed
    assert cli.main(["cache", "clear"]) == 0
    assert "removed 2 entries" in capsys.readouterr().out
    assert list(default_cache_dir().iterdir()) == list(optimal_cache_dir().iterdir()) == []


def test_simulate_reports_progress_and_an_unwritable_fmu_folder_in_one_line(
        tmp_path, monkeypatch, fmu_dir):
    seen = []
    cosim.simulate(stop="20d", fmus=fmu_dir, progress=lambda done, total: seen.append(
        (done, total)))
    assert seen[-1] == (20, 20) and len(seen) >= 2
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker / "cache"))
    with pytest.raises(OSError, match="cannot make the FMU folder") as err:
        cosim.simulate(stop="2d")
    assert err.value.__suppress_context__ and "XDG_CACHE_HOME" in str(err.value)


def test_a_scenario_file_reports_every_bad_common_field_at_once(tmp_path):
    text = "\n".join(line for line in builtin_text("scenario-1").splitlines()
                     if not line.startswith("start")).replace('step = "1d"', 'step = "1q"')
    (tmp_path / "mine.toml").write_text(text)
    with pytest.raises(ScenarioError, match=r"mine.toml: start: missing; step: invalid "
                                            r"duration '1q'"):
        load_scenario(tmp_path / "mine.toml")


@pytest.mark.parametrize("summary, problem", [
    ('{"kind": "closed-loop"}', "no 'start_time_s'"),
    ("[1, 2]", "expected a JSON object, got list"),
    ('{"kind": "x", "start_time_s": 0}', "kind 'x' is none of"),
    ('{"kind": "history", "start_time_s": "0"}', "no 'scenario'"),
])
def test_plot_of_a_malformed_summary_is_one_line_naming_it(capsys, tmp_path, summary, problem):
    (tmp_path / "summary.json").write_text(summary)
    (tmp_path / "results.csv").write_text("time\ns\n0\n")
    code, err = _main(capsys, "plot", str(tmp_path))
    assert code == 1 and err.count("\n") == 0
    assert f"summary.json: not a run summary ({problem}" in err


def test_a_bad_out_is_refused_before_numpy_is_imported(tmp_path):
    """Issue 25: refusing a mistyped --out costs no scientific import (it was 1.6 s)."""
    import subprocess
    code = ("import sys; from cosim.cli import main; "
            f"code = main(['run', '--out', {str(tmp_path / 'no' / 'such')!r}]); "
            "print(code, sorted(m for m in ('numpy', 'scipy', 'skfem', 'fmpy', 'matplotlib') "
            "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.split(maxsplit=1) == ["1", "[]\n"], (done.stdout, done.stderr)
    assert "does not exist" in done.stderr and not (tmp_path / "no").exists()


@pytest.mark.parametrize("where, says", [("no/such/fmi.log", "its folder"),
                                         (".", "cannot write a file there")])
def test_an_fmi_log_that_cannot_be_written_is_refused_before_any_work(tmp_path, capsys,
                                                                     where, says):
    code, err = _main(capsys, "run", "--stop", "1d", "--out", str(tmp_path / "r"),
                      "--fmi-log", str(tmp_path / where))
    assert code == 1 and says in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r").exists()
