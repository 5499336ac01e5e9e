"""Where the events fall: the plant's nodal event integrals add up to its counts, follow
a closed form, ride along in the FMU's state and come back from a run folder."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import cosim
from cosim.results.event_map import FILE, EventMap
from cosim.engine.fmu_instance import FmuInstance
from cosim.engine.spinup import at_background
from fmi_facade import state_blob
from plant_fmu.model import PlantState, ReservoirModel
from reservoir.parameters import PlantParameters
from reservoir.units import SECONDS_PER_YEAR


def stepped(model: ReservoirModel, n: int, seed: int, H: float = 86400.0) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(n):
        assert model.step(rng.normal(0.0, 40.0, model.n_wells), H)


@pytest.mark.parametrize("level", [0, 1])
def test_node_events_add_up_to_the_whole_and_each_regions_count(level):
    """N = sum_n w_n node_events_n with the mean weights, and each region's share with
    its (A_i/A) w_i row: the same node integrals summed two ways."""
    model = ReservoirModel(PlantParameters(refinement=level))
    stepped(model, 40, seed=level)
    s, d = model.state, model.disc
    assert s.node_events.min() > 0.0
    assert d.mean_weights @ s.node_events == pytest.approx(s.events, rel=1e-13)
    shares = d.region_weights * (d.region_area / d.area)[:, None] @ s.node_events
    assert np.allclose(shares, s.events_region, rtol=1e-13, atol=0.0)


def test_at_rest_every_node_counts_the_background_rate_times_the_time():
    """With no pressure change and R = R*, R_t = R (gamma2 R* - gamma2 R) = 0: each node
    holds R* t exactly, and the density is uniform, R* t / A."""
    model = ReservoirModel()
    R_star = model.params.background_rate
    T = 0.0
    for H in (86400.0, 3 * 86400.0, 30 * 86400.0):
        assert model.step(np.zeros(model.n_wells), H)
        T += H
    assert np.allclose(model.state.node_events, R_star * T, rtol=1e-12, atol=0.0)
    m = EventMap(model.state.node_events, model.geometry.raw, 0, 0.0, T)
    assert np.allclose(m.density_per_km2(), R_star * T / model.disc.area * 1e6, rtol=1e-12)
    assert m.events == pytest.approx(R_star * T, rel=1e-13)


def test_the_clock_restart_clears_the_map():
    model = ReservoirModel()
    stepped(model, 5, seed=1)
    assert model.at_background().node_events is None  # zeros: nothing counted yet
    stepped(model, 1, seed=2)
    restarted = PlantState(model.state.u, model.state.R, 0.0)
    model.state = restarted
    stepped(model, 1, seed=3)
    assert model.disc.mean_weights @ model.state.node_events == \
        pytest.approx(model.state.events, rel=1e-13)


def started(path) -> FmuInstance:
    f = FmuInstance(path, "plant")
    f.setup(0.0)
    f.enter_initialization()
    f.exit_initialization()
    return f


def node_events(blob: bytes) -> np.ndarray:
    return state_blob.decode(blob, "ReservoirPlant", ReservoirModel().geometry.digest)[
        "node_events"]


def test_the_fmu_carries_the_map_in_its_state_and_restores_it_bit_for_bit(plant_fmu_path):
    model = ReservoirModel()
    f = started(plant_fmu_path)
    try:
        q = [f.vr(f"Q[{j + 1}]") for j in range(model.n_wells)]
        rng = np.random.default_rng(4)
        fluxes = rng.normal(0.0, 30.0, (12, model.n_wells))
        t = 0.0
        for k, Q in enumerate(fluxes):
            if k == 6:
                blob, t_mid = f.get_state_bytes(), t
            f.fmu.setReal(q, list(Q))
            f.step(t, 86400.0)
            model.step(Q, 86400.0)
            t += 86400.0
        end = node_events(f.get_state_bytes())
        assert np.allclose(end, model.state.node_events, rtol=1e-11, atol=0.0)
        f.set_state_bytes(blob)
        t = t_mid
        for Q in fluxes[6:]:
            f.fmu.setReal(q, list(Q))
            f.step(t, 86400.0)
            t += 86400.0
        assert node_events(f.get_state_bytes()).tobytes() == end.tobytes()
    finally:
        f.close()


def test_a_restarted_clock_in_the_blob_clears_the_map(plant_fmu_path):
    f = started(plant_fmu_path)
    try:
        f.fmu.setReal([f.vr("Q[1]")], [-50.0])
        f.step(0.0, 86400.0)
        blob = f.get_state_bytes()
        assert node_events(blob).max() > 0.0
        for keep in (False, True):  # the map is of the window, with or without the counts
            assert not node_events(at_background(blob, 3e-8, keep_events=keep)).any()
    finally:
        f.close()


@pytest.fixture(scope="module")
def runs(short_scenario, fmu_dir):
    return (cosim.simulate(short_scenario, fmus=fmu_dir),
            cosim.simulate(short_scenario, engine="inprocess"))


def test_a_runs_map_counts_its_events_through_the_fmu_as_in_process(runs):
    fmu, pure = runs
    for r in runs:
        assert r.events_map.events == pytest.approx(r.summary["events"], rel=1e-12)
        assert r.events_map.since_s == r.summary["start_time_s"]  # the clock restarts at t0
        assert r.events_map.until_s == pytest.approx(
            r.summary["start_time_s"] + r.summary["duration_yr"] * SECONDS_PER_YEAR)
    assert np.allclose(fmu.events_map.node_events, pure.events_map.node_events, rtol=1e-9,
                       atol=0.0)


def test_a_folder_keeps_its_map_and_cosim_plot_draws_it(runs, tmp_path):
    fmu, _ = runs
    fmu.save(tmp_path)
    back = cosim.Result.load(tmp_path).events_map
    assert back.node_events.tobytes() == fmu.events_map.node_events.tobytes()
    assert back.refinement == fmu.events_map.refinement
    assert (back.since_s, back.until_s) == (fmu.events_map.since_s, fmu.events_map.until_s)
    assert back.events == pytest.approx(fmu.summary["events"], rel=1e-12)
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "plot", "--map", str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "map.png").stat().st_size > 10_000
    (tmp_path / FILE).unlink()
    done = subprocess.run([sys.executable, "-m", "cosim.cli", "plot", "--map", str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode != 0
    assert done.stderr.count("\n") == 1 and "no event map" in done.stderr


def test_a_map_that_does_not_fit_its_mesh_is_refused(runs, tmp_path):
    m = runs[0].events_map
    bad = EventMap(m.node_events[:-1], m.geometry_raw, m.refinement, m.since_s, m.until_s)
    with pytest.raises(ValueError, match="nodes"):
        bad.density_per_km2()
    (tmp_path / FILE).write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not an event map"):
        EventMap.load(tmp_path)
