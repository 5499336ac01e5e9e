"""The seismicity clock, the region counts and the feasible design in the closed loop
(issue 12): Sum Q = D to round-off with W = 1, the regions' shares adding up to the
whole reservoir, R = R* at the start, and the FMUs built per geometry."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import cosim
from controller_fmu.configure import build_law
from cosim.engine import closed_loop
from cosim.scenarios.scenario import ScenarioError
from cosim.scenarios.reader import load_scenario
from reservoir.regions import output_regions

FEASIBLE = ("scenario-1-feasible", "scenario-2-feasible")
CORE = "reservoir/data/groningen-core.toml"


def _short(name: str, days: int = 365):
    s = load_scenario(name).with_options(duration=days * 86400.0)
    return dataclasses.replace(s, spin_up_step=30 * 86400.0, transient=90 * 86400.0)


@pytest.mark.parametrize("name", FEASIBLE)
def test_feasible_scenarios_meet_the_physical_demand_to_round_off(name):
    r = cosim.simulate(_short(name), engine="inprocess")
    setup = closed_loop.prepare(r.scenario)
    assert np.all(setup.W == 1.0 * (setup.W != 0))  # W = 1 on each row's wells
    assert np.all(setup.W.sum(axis=0) == 1.0)  # every well in exactly one row
    Q = np.column_stack([r[f"controller.Q[{j + 1}]"] for j in range(setup.regions.n)])
    D = np.column_stack([r[f"controller.D[{k + 1}]"] for k in range(setup.n_r)])
    scale = np.abs(D).max()
    assert np.abs(Q.sum(axis=1) - D.sum(axis=1)).max() <= 1e-12 * scale * Q.shape[1]
    s = r.summary
    assert abs(s["physical_total_Mm3"] - s["demand_volume_Mm3"]) <= \
        1e-10 * abs(s["demand_volume_Mm3"])
    assert s["net_injection_share_while_extracting"] == 0.0


def test_free_wells_have_zero_columns_and_W_one_is_of_full_rank():
    regions = output_regions(CORE)
    free = regions.incidence.sum(axis=0) == 0
    assert free.any() and regions.incidence[-1].any()  # free wells, and wells in the core
    assert regions.total_area > regions.area.sum()  # the free remainder
    setup = closed_loop.prepare(load_scenario("scenario-1-feasible"))
    law = build_law(setup.controller_params, setup.regions)  # refused if B0 W̄ singular
    assert np.all(law.B0[:, free] == 0.0)
    with pytest.raises(ScenarioError, match="full row rank"):
        closed_loop.prepare(dataclasses.replace(load_scenario("scenario-1"), weights="ones"))


@pytest.mark.parametrize("name", ["scenario-1", "scenario-1-feasible"])
def test_region_shares_add_up_and_the_run_starts_at_background(name):
    r = cosim.simulate(_short(name, 120), engine="inprocess")
    s = r.summary
    assert sum(s["events_by_region"].values()) == pytest.approx(s["events"], rel=1e-10)
    # R = R* everywhere at t0, no events counted: the column is the run's own count
    R_star = r.scenario.plant.get("background_rate") or \
        closed_loop.prepare(r.scenario).plant_params.background_rate
    assert r["plant.R_mean"][0] == pytest.approx(R_star, rel=1e-12)
    assert r["plant.y_R[1]"][0] == pytest.approx(R_star, rel=1e-12)
    assert r["plant.events"][0] == 0.0
    by = sum(r[f"plant.events_region[{i + 1}]"] for i in range(len(s["events_by_region"])))
    assert np.allclose(by, r["plant.events"], rtol=1e-10, atol=1e-14)


def test_history_start_keeps_the_spun_up_rate_with_the_same_pressure():
    s = _short("scenario-1", 30)
    bg = cosim.simulate(s, engine="inprocess")
    hist = cosim.simulate(dataclasses.replace(s, seismicity_start="history"),
                          engine="inprocess")
    assert hist["plant.u_mean"][0] == bg["plant.u_mean"][0]
    assert hist["plant.y_R[1]"][0] > 5 * bg["plant.y_R[1]"][0]  # the spun-up SR
    assert hist["plant.events"][0] > 100  # counted since 1963


@pytest.mark.long  # over 4 s: runs in CI; pytest -m 'not long' stays under 3 min
def test_fmus_built_per_geometry_equal_the_inprocess_loop(fmu_dir):
    s = _short("scenario-2-feasible", 60)
    plain = cosim.simulate(_short("scenario-2", 60), fmus=fmu_dir)  # another geometry first
    fmu = cosim.simulate(s, fmus=fmu_dir)
    ref = cosim.simulate(s, engine="inprocess")
    assert (fmu_dir / f"geometry-{output_regions(CORE).digest[:12]}").is_dir()
    for col in ("plant.y_u[1]", "plant.y_R[1]", "controller.Q[29]", "plant.events_region[7]"):
        assert np.allclose(fmu[col], ref[col], rtol=1e-10, atol=0)
    assert len(fmu.summary["events_by_region"]) == len(plain.summary["events_by_region"]) + 1
