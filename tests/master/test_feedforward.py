"""Scenarios with a feedforward schedule ([feedforward], cosim.engine.feedforward): the optimum
of `cosim optimise` replayed open loop through the plant FMU counts the optimiser's
events; on the nominal plant the closed loop sees sigma = 0 and applies the schedule; on
a wrong plant the FMUs equal the in-process loop and the demand rows stay exact."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim.engine.feedforward import schedule_of
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import load_scenario
from cosim.engine.simulation import simulate
from tests.columns import assert_columns_close

DAY = 86400.0


def short(name: str, days: int = 90, **feedforward):
    s = load_scenario(name).with_options(duration=days * DAY)
    return replace(s, spin_up_step=30 * DAY, transient=30 * DAY,
                   feedforward=replace(s.feedforward, budget=30.0, **feedforward))


@pytest.fixture(scope="module")
def design():
    return schedule_of(short("scenario-1-optimal"), say=lambda text: None)


def test_the_open_loop_replay_through_the_fmu_counts_the_optimums_events(design, fmu_dir):
    r = simulate(short("scenario-1-feedforward"), fmus=fmu_dir)
    s = r.summary
    assert s["kind"] == "open-loop"
    assert abs(s["events"] - design.summary["optimum"]) <= 1e-9 * design.summary["optimum"]
    assert s["demand_residual_max_relative"] <= 1e-13
    assert s["physical"] and s["u_min_MPa"] >= design.summary["u_lower_MPa"] - 1e-3
    Q = np.column_stack([r[c] for c in r.table.matching("plant.Q")])[1:]
    assert np.array_equal(Q, design.Q)  # row k holds the rates of the step that ends there


def test_on_the_nominal_plant_the_loop_stays_in_its_band_around_the_schedule(design,
                                                                              fmu_dir):
    """sigma starts at round-off (the schedule's y_u is the numpy model's, the FMU's plant
    steps in C: 1e-5 Pa of 19 MPa), and round-off (1e-9 Pa) is enough for the discrete
    super-twisting (l = -1: K2 sign(sigma)) to chatter: the band is K2 H^2, not 0."""
    s = short("scenario-1-optimal")
    r = simulate(s, fmus=fmu_dir)
    sigma = np.column_stack([r[c] for c in r.table.matching("controller.sigma")])
    K2_H2 = s.controller["K2[1]"] * 1e6  # Pa: K2 [MPa/d^2] times (1 d)^2
    y_u0 = np.array([r[f"plant.y_u[{i + 1}]"][0] for i in range(5)])
    assert np.all(np.abs(sigma[0, :5]) <= 1e-11 * y_u0) and sigma[0, 5] == 0.0
    assert np.abs(sigma[:, :5]).max() <= 2 * K2_H2
    assert abs(r.summary["events"] / design.summary["optimum"] - 1) <= 1e-4


@pytest.mark.parametrize("limit", [False, True])
def test_on_a_wrong_plant_the_fmus_equal_the_pure_loop_and_the_demand_holds(
        design, fmu_dir, limit):
    settings = {"plant.compressibility": 0.75 * 5.7e-10}
    if limit:  # active: below the schedule's own largest rate
        settings.update({"controller.rate_limit": 1.0,
                         "controller.Q_max": 0.9 * float(np.abs(design.Q).max())})
    s = short("scenario-1-optimal")
    fmu = simulate(s, fmus=fmu_dir, set=settings)
    pure = simulate(s, engine="inprocess", set=settings)
    sigma = np.column_stack([fmu[c] for c in fmu.table.matching("controller.sigma")])
    assert np.abs(sigma[1:, :5]).max() > 1e3  # the feedback has something to correct
    assert_columns_close(fmu.table.names, fmu.table.rows, pure.table.rows, 1e-10)
    assert fmu.summary["demand_residual_max_relative"] <= 1e-12
    if limit:
        Q = np.column_stack([fmu[c] for c in fmu.table.matching("controller.Q")])
        q_max = settings["controller.Q_max"]
        assert q_max * (1 - 1e-12) <= np.abs(Q).max() <= q_max * (1 + 1e-12)  # it acted


def test_the_design_is_shared_and_computed_once(design):
    said = []
    again = schedule_of(short("scenario-1-feedforward"), say=said.append)
    assert said == [] and np.array_equal(again.Q, design.Q)


def test_a_schedule_from_a_cosim_optimise_folder_replays_the_same(design, fmu_dir, tmp_path):
    from cosim.engine.optimise import Operation
    from cosim.results.table import Table
    Operation(design.summary, Table(["time"] + [f"Q[{j + 1}]" for j in range(29)],
                                    ["s"] + ["m3/s"] * 29,
                                    np.column_stack([DAY * np.arange(90), design.Q])),
              Table(["time", *[f"y_u[{i + 1}]" for i in range(5)], "y_R[1]"], ["s"] * 7,
                    np.column_stack([DAY * np.arange(91), design.y_u, design.y_R]))
              ).write(tmp_path / "opt")
    s = short("scenario-1-feedforward")
    from_folder = replace(s, feedforward=replace(s.feedforward, schedule=str(tmp_path / "opt")))
    assert simulate(from_folder, fmus=fmu_dir).summary["events"] == \
        simulate(s, fmus=fmu_dir).summary["events"]
    # a bare schedule CSV: the trajectories are replayed on the nominal model
    csv = replace(s, feedforward=replace(s.feedforward,
                                         schedule=str(tmp_path / "opt" / "schedule.csv")))
    replayed = schedule_of(csv)
    assert np.allclose(replayed.y_u, design.y_u, rtol=1e-12, atol=0)


def test_a_schedule_that_does_not_fit_the_run_is_refused(design, tmp_path):
    s = short("scenario-1-feedforward")
    rows = ["time," + ",".join(f"Q[{j + 1}]" for j in range(29)), "s" + ",m3/s" * 29]
    rows += [",".join(["0.0"] + ["0.1"] * 29)]
    (tmp_path / "one.csv").write_text("\n".join(rows) + "\n")
    bad = replace(s, feedforward=replace(s.feedforward, schedule=str(tmp_path / "one.csv")))
    with pytest.raises(ScenarioError, match="feedforward.schedule: 1 rows of Q"):
        schedule_of(bad)


@pytest.mark.parametrize("text, message", [
    ('kind = "open-loop"\n', "feedforward.schedule: missing"),
    ('[references.pressure]\nprofile = "feedforward"\n', "needs \\[feedforward\\] schedule"),
    ('[feedforward]\nschedule = "nowhere.csv"\n', "feedforward.schedule: expected"),
    ('[feedforward]\nschedule = "optimal"\nu_lower = 4e7\n', "must be below u_upper"),
])
def test_scenario_errors_name_the_field(tmp_path, text, message):
    path = tmp_path / "s.toml"
    path.write_text('start = 1991-12-01\nduration = "1y"\n' + text)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


@pytest.mark.long
@pytest.mark.parametrize("name", ["scenario-1-optimal", "scenario-2-optimal"])
def test_the_optimal_scenarios_stay_within_the_pressure_limits_on_the_nominal_plant(
        name, fmu_dir):
    """31 years. The design's budget is cut to 20 s (the built-ins take 5 min) for CI: a
    design stopped short may use some of its 2 MPa margin, but neither it nor the closed
    loop may leave the plant's 0..35 MPa."""
    s = load_scenario(name)
    s = replace(s, feedforward=replace(s.feedforward, budget=20.0))
    design = schedule_of(s, say=lambda text: None)
    assert 0.0 <= design.summary["u_min_MPa"] and design.summary["u_max_MPa"] <= 35.0, \
        design.summary
    r = simulate(s, fmus=fmu_dir, record=False).summary
    assert r["physical"] and r["u_min_MPa"] >= 0.0 and r["u_max_MPa"] <= 35.0
    assert r["demand_residual_max_relative"] <= 1e-12
    assert abs(r["events"] / design.summary["optimum"] - 1) <= 1e-3
    assert r["events"] < r["events_uncontrolled"]
