"""The seismicity rate as the paper reads it (issue 12): the exact identity of eq:SR at
every node, the per-region event counts, the clock started at R = R* in Dec 1991, and the
shipped calibration of d(x) against the catalogue's 712 events."""
from __future__ import annotations

import numpy as np
import pytest

from plant_fmu.model import ReservoirModel
from plant_fmu.uncontrolled import run_history
from reservoir.parameters import PlantParameters
from reservoir.production import OBSERVED_EVENTS, WINDOW

DAY = 86400.0


def _identity_error(max_step: float, years: float = 2.0) -> float:
    """Largest nodal error of int (R - R*) dt = [g1 (u0 - u) - ln(R/R0)] / g2, the
    left side by the trapezoid over the sub-steps, relative to max |int (R - R*) dt|."""
    params = PlantParameters(max_step=max_step)
    model = ReservoirModel(params)
    Q = np.full(model.n_wells, -1.5)  # extraction: R rises well above R*
    Q[::3] = 2.0  # and injection elsewhere: R falls below R* there
    s0 = model.state
    integral = np.zeros_like(s0.R)
    R_prev = s0.R
    for _ in range(int(round(years * 365.25 * DAY / max_step))):
        assert model.step(Q, max_step)
        R = model.state.R
        integral += 0.5 * max_step * (R_prev + R) - params.background_rate * max_step
        R_prev = R
    s = model.state
    rhs = (model.gamma1 * (s0.u - s.u) - np.log(s.R / s0.R)) / params.gamma2
    return float(np.abs(integral - rhs).max() / np.abs(rhs).max())


def test_sr_identity_holds_at_every_node_to_the_time_stepping_tolerance():
    # The logistic update is exact for u_t held over a sub-step, so the identity holds
    # for the exact path; the trapezoid of R is second order, so the gap must fall 4x
    # per halving of the step and be small at a daily step.
    coarse, fine = _identity_error(2 * DAY), _identity_error(DAY)
    assert fine < 1e-3
    assert np.log2(coarse / fine) == pytest.approx(2.0, abs=0.3)


def test_the_plant_count_satisfies_the_sr_identity_to_round_off():
    """The plant integrates R exactly over each sub-step, so its counts satisfy the same
    identity with no time-stepping error: node by node int R dt = R* T + [g1 (u0 - u) -
    ln(R/R0)] / g2, weighted by the reservoir mean (events) and by each region's
    (A_i/A) w_i (events_region)."""
    model = ReservoirModel()
    p = model.params
    Q = np.full(model.n_wells, -1.5)
    Q[::3] = 2.0
    s0 = model.state
    T = 0.0
    for H in (DAY, 10 * DAY, 0.3 * DAY, 100 * DAY, 7 * DAY):  # sub-steps of several sizes
        assert model.step(Q, H)
        T += H
    s = model.state
    per_node = p.background_rate * T + (model.gamma1 * (s0.u - s.u)
                                        - np.log(s.R / s0.R)) / p.gamma2
    d = model.disc
    assert s.events == pytest.approx(d.mean_weights @ per_node, rel=1e-11)
    shares = (d.region_weights * (d.region_area / d.area)[:, None]) @ per_node
    np.testing.assert_allclose(s.events_region, shares, rtol=1e-11)


def test_region_shares_add_up_to_the_whole_reservoir_count():
    for geometry in (None, "reservoir/data/groningen-core.toml"):
        model = ReservoirModel(PlantParameters(), geometry)
        Q = np.linspace(-2.0, 1.0, model.n_wells)
        for _ in range(200):
            model.step(Q, DAY)
        out = model.outputs()
        k = model.events_index
        by_region = out[k + 1:model.limits_index]
        assert len(by_region) == len(model.geometry.event_region_names)
        assert by_region.sum() == pytest.approx(out[k], rel=1e-12)
        assert np.all(by_region > 0)


def test_background_start_keeps_the_pressure_and_restarts_the_rate():
    model = ReservoirModel()
    for _ in range(100):
        model.step(np.full(model.n_wells, -1.0), DAY)
    before = model.state
    model.state = model.at_background()
    assert np.array_equal(model.state.u, before.u)
    assert np.all(model.state.R == PlantParameters().background_rate)
    assert model.mean_rate() == pytest.approx(PlantParameters().background_rate, rel=1e-12)
    assert model.outputs()[model.events_index] == 0.0


def test_shipped_calibration_gives_the_observed_count():
    # the width in the geometry file, not a rerun of the bisection
    run = run_history(ReservoirModel())
    assert run.events_between(*WINDOW) == pytest.approx(OBSERVED_EVENTS, rel=0.05)


def test_the_history_grid_has_a_point_at_the_seismicity_start():
    run = run_history(ReservoirModel(), stop=WINDOW[0] + 30 * DAY)
    k = int(np.searchsorted(run.t, WINDOW[0]))
    assert run.t[k] == WINDOW[0]
    R_mean = run.outputs[:, ReservoirModel().m_u + 2]
    # R = R* is set at the start of the step that begins there
    assert R_mean[k + 1] == pytest.approx(PlantParameters().background_rate, rel=0.05)
