"""The studies of the optimal schedule on the Dask machinery, over 60 days: every number
they report must respect what a bound is (no schedule that stays within the limits
gives fewer events than its certified bound) and agree with a direct run."""
from __future__ import annotations

import json
from dataclasses import replace

import pytest

from cosim.scenarios.reader import load_scenario
from cosim.engine.simulation import simulate

# each runs a Dask cluster and the optimiser: ~40 s apiece on 2 cores
pytestmark = pytest.mark.long

DAY = 86400.0


def short(name: str):
    s = load_scenario(name).with_options(duration=60 * DAY)
    s = replace(s, spin_up_step=60 * DAY, transient=30 * DAY)
    if s.feedforward.on:
        s = replace(s, feedforward=replace(s.feedforward, budget=10.0, block=10 * DAY))
    return s


def test_robustness_on_two_plants(fmu_dir, tmp_path):
    from cosim.studies.robustness import robustness_study
    st = robustness_study(short("scenario-1-optimal"), 2, 0, tmp_path, fmu_dir, own_optima=1,
                          bound_budget_s=2.0, optimum_budget_s=5.0, workers=2)
    assert json.loads((tmp_path / "robustness.json").read_text())["samples"] == 2
    assert len((tmp_path / "robustness.csv").read_text().splitlines()) == 3
    for row in st["plants"]:
        bound = row["bound"]
        for way in ("feedforward", "closed_loop", "own_optimum"):
            if way not in row:
                continue
            r = row[way]
            assert "error" not in r, r
            if r["violation_MPa"] <= 1e-3:  # a schedule within the limits: above the bound
                assert r["events"] >= bound * (1 - 1e-9)
            assert r["demand_residual_max_relative"] <= 1e-12
    first = st["plants"][0]
    assert first["own_optimum"]["events"] <= first["feedforward"]["events"] * (1 + 1e-6)
    # the closed loop of a sample is the scenario with the sample's plant
    from cosim.studies.sweep import factors, sample_scenario
    s = short("scenario-1-optimal")
    direct = simulate(sample_scenario(s, factors(s, 0, 1)), fmus=fmu_dir, record=False)
    assert st["plants"][1]["closed_loop"]["events"] == direct.summary["events"]


def test_frontier_of_one_scenario(fmu_dir, tmp_path):
    from cosim.studies.frontier import frontier_markdown, frontier_study
    pairs = [(short("scenario-1-optimal"), short("scenario-1-feasible"))]
    st = frontier_study(pairs, (None, 10.0), tmp_path, fmu_dir, bound_budget_s=2.0,
                        workers=2)
    assert (tmp_path / "frontier.png").stat().st_size > 0
    points = st["scenarios"][0]["points"]
    assert [p["Q_max_m3_per_s"] for p in points] == [None, 10.0]
    for p in points:
        assert not p["errors"], p["errors"]
        # the open-loop replay counts what the optimiser found
        assert p["optimal"] == pytest.approx(p["optimal_designed"], rel=1e-9)
        assert p["bound"] <= p["optimal"] * (1 + 1e-9)
        assert p["bound_physical"] <= p["optimal"] * (1 + 1e-9)
        assert p["optimal"] <= p["uncontrolled"]
    free = points[0]
    direct = simulate(short("scenario-1-feasible"), fmus=fmu_dir, record=False)
    assert free["current"] == direct.summary["events"]
    assert len(frontier_markdown(st)) == 2 + len(points)
