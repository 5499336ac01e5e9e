"""``cosim optimise`` as a user runs it, and the files it writes, checked against the
plant: the schedule meets the demand, the replay's events are the optimum's."""
from __future__ import annotations

import json

import numpy as np
import pytest

from cosim.cli import main
from cosim.engine.optimise import Operation, optimal_operation
from cosim.scenarios.reader import load_scenario
from cosim.results.table import Table
from tests.optimal.helpers import build
from tests.test_cli import cosim

DAYS = 86400.0


@pytest.mark.long  # over 5 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_optimise_prints_bound_optimum_and_gap_and_writes_a_replayable_schedule(tmp_path):
    out = tmp_path / "opt"
    r = cosim("optimise", "scenario-1-feasible", "--stop", "60d", "--q-max", "10",
              "--budget", "8s", "--out", str(out), "--no-cache", "--quiet")
    assert r.returncode == 0, r.stderr
    for words in ("lower bound (demand)", "lower bound (pressure)",
                  "lower bound (linearised)", "optimal schedule", "gap to the bound"):
        assert words in r.stdout
    s = json.loads((out / "optimum.json").read_text())
    assert s["bound"] <= s["optimum"] and 0 <= s["gap_relative"] < 0.05
    assert s["bound"] == max(b["value"] for b in s["bounds"])
    Q = Table.from_csv(out / "schedule.csv")
    wells = Q.columns(Q.matching("Q"))
    assert wells.shape == (60, 29) and np.abs(wells).max() <= 10.0 + 1e-9
    setup_demand = build(60 * DAYS).problem.D
    np.testing.assert_allclose(wells.sum(axis=1), setup_demand, rtol=1e-12, atol=1e-12)
    traj = Table.from_csv(out / "trajectories.csv")
    assert len(traj) == 61
    events = traj["events"][-1] - traj["events"][0]
    assert abs(events - s["optimum"]) <= 1e-9 * s["optimum"]  # the replay counts the same
    assert abs(traj["u_min"].min() - 1e6 * s["u_min_MPa"]) <= 1e-9 * 35e6


def test_a_scenario_whose_demand_is_not_physical_is_refused_in_one_line(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["optimise", "scenario-1", "--stop", "30d", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "physical demand" in err
    assert not out.exists()


def test_bad_options_are_refused_in_one_line_before_any_folder(tmp_path, capsys):
    for args in (["--block", "36h"], ["--q-max", "-1"], ["--budget", "soon"],
                 ["--q-max", "0.01"], ["--set", "plant.u_lower=30e6"]):
        code = main(["optimise", "scenario-1-feasible", "--stop", "60d", "--out",
                     str(tmp_path / "x"), "--no-cache", "--quiet", *args])
        err = capsys.readouterr().err
        assert code == 1 and err.count("\n") == 1, (args, err)
    assert not (tmp_path / "x").exists()


@pytest.mark.long  # over 5 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_a_cached_result_is_the_computed_one(tmp_path):
    scenario = load_scenario("scenario-1-feasible").with_options(duration=60 * DAYS)
    first = optimal_operation(scenario, None, 30, True, 5.0, tmp_path)
    again = optimal_operation(scenario, None, 30, True, 5.0, tmp_path)
    assert again.summary == json.loads(json.dumps(first.summary))
    np.testing.assert_array_equal(again.schedule.rows, first.schedule.rows)
    other = optimal_operation(scenario, 20.0, 30, True, 5.0, tmp_path)
    assert other.summary["q_max_m3_per_s"] == 20.0  # another input, another entry
    assert len(list(tmp_path.glob("optimal-*"))) == 2
    assert Operation.read(next(tmp_path.glob("optimal-*"))).summary["scenario"] \
        == "scenario-1-feasible"


def test_a_history_start_counts_from_1963_in_the_optimum_and_its_replay():
    """With the seismicity clock kept from 1963 the optimum, its bound and its replay all
    count the events since then (events0 > 0): they must agree with each other."""
    import dataclasses
    s = dataclasses.replace(load_scenario("scenario-1-feasible"), seismicity_start="history")
    s = s.with_options(duration=60 * DAYS)
    summary = optimal_operation(s, None, 30, True, 3.0).summary
    assert summary["bound"] > 500  # the events since 1963 are in every figure
    assert summary["bound"] <= summary["optimum"]
    assert summary["replay_agreement_relative"] <= 1e-9
