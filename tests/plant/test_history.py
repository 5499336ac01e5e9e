"""The uncontrolled history against the paper's validation figures."""
from __future__ import annotations

import numpy as np
import pytest

from plant_fmu.model import ReservoirModel
from plant_fmu.uncontrolled import run_history
from reservoir.geometry import load_geometry
from reservoir.parameters import PlantParameters
from reservoir.production import (
    OBSERVED_EVENTS,
    RESERVOIR_M3_PER_SURFACE_M3,
    WINDOW,
    load_production,
    year_to_seconds,
)

#: How closely the calibration pins the width of d(x). ``plant_fmu/calibration.py`` bisects
#: the width over [1, 10] km until the bracket is narrower than tol_km = 0.01 km: ten
#: halvings leave a bracket of 9 km / 2**10 = 0.0088 km, whose midpoint is within 0.0044 km
#: of the root; the geometry file then holds that midpoint rounded to 0.01 km (4.71), at
#: most 0.005 km further. The calibration ran ``run_history(ReservoirModel())``: level 0,
#: H = max_step = 1 d, the seismicity clock started at R = R* in December 1991.
CALIBRATION_STEP = 86400.0
WIDTH_TOLERANCE_KM = 9.0 / 2**10 / 2 + 0.005


@pytest.fixture(scope="module")
def history():
    return run_history(ReservoirModel())  # the calibration's settings


def _events(step=CALIBRATION_STEP, width_scale=1.0):
    params = PlantParameters(max_step=step, density_width_scale=width_scale)
    return run_history(ReservoirModel(params), step=step).events_between(*WINDOW)


@pytest.fixture(scope="module")
def width_bracket():
    """Counts at the calibration's step for the widths w -/+ WIDTH_TOLERANCE_KM."""
    scale = WIDTH_TOLERANCE_KM / load_geometry().density.width_km
    return _events(width_scale=1 - scale), _events(width_scale=1 + scale)


def test_cumulative_events_match_observed_count_within_the_bisection_tolerance(
        history, width_bracket):
    """The paper: 712 events from Dec 1991 to Jan 2023. The count grows monotonically with
    the width w, so "w is the root within WIDTH_TOLERANCE_KM" means exactly that 712 lies
    between the counts at w -/+ that tolerance (about +-2 events, 0.3 %, here)."""
    below, above = width_bracket
    assert below < OBSERVED_EVENTS < above
    assert below < history.events_between(*WINDOW) < above


@pytest.fixture(scope="module")
def step_ladder(history):
    """Counts with the sub-step equal to H (max_step = H) for H = 8, 4, 2, 1 d."""
    coarse = [_events(step=k * CALIBRATION_STEP) for k in (8, 4, 2)]
    return np.array(coarse + [history.events_between(*WINDOW)])


def test_event_count_converges_at_first_order_in_the_step(step_ladder):
    """Backward Euler (the pressure, and the u_t that drives the exact logistic update and
    the exact count of each sub-step) is the only time-step error, and first order: each
    halving of H removes about half of the remaining error, so the differences between
    successive counts keep one sign and shrink by a factor 2 (e = C1 H + C2 H^2: the
    ratio is 2 (1 + 1.5 (C2/C1) H) + O(H^2), within 10 % of 2 here and closer to 2 at
    each halving; measured 1.889 and 1.924 for H = 8 to 1 d). The count was the
    trapezoidal rule over the sub-steps until 2026-12-18, whose H^2 error pushed the
    ratios above 2 (2.74, 2.43)."""
    differences = -np.diff(step_ladder)
    assert np.all(differences > 0) or np.all(differences < 0)
    ratios = differences[:-1] / differences[1:]
    assert np.all(np.abs(ratios - 2) < 0.2), ratios
    assert np.all(np.diff(np.abs(ratios - 2)) < 0), ratios


def test_time_step_error_is_negligible_against_the_calibration_tolerance(step_ladder,
                                                                        width_bracket):
    """The time-step error of the calibrated count, estimated by Richardson extrapolation at
    first order (e(H) ~ C H, so e(1 d) ~ N(2 d) - N(1 d); conservative since the observed
    order is >= 1), must be below 1 % of the count band the width tolerance allows: then
    the calibrated width does not depend on the step it was fitted at. The extrapolated
    H -> 0 count must still lie in that band around 712."""
    below, above = width_bracket
    band = min(OBSERVED_EVENTS - below, above - OBSERVED_EVENTS)
    step_error = abs(step_ladder[-2] - step_ladder[-1])
    assert step_error < 0.01 * band
    converged = 2 * step_ladder[-1] - step_ladder[-2]
    assert below < converged < above


def test_average_pressure_declines_as_in_the_paper(history):
    u_mean = history.outputs[:, ReservoirModel().m_u + 1]
    assert u_mean[0] == pytest.approx(35e6)
    assert u_mean[-1] < 10e6
    assert np.all(np.diff(u_mean) <= 1e-6)  # extraction only: never rises


def test_pressure_drop_equals_produced_volume(history):
    """Mass balance over 60 years: the mean pressure drop is the extracted reservoir
    volume over beta h A, independently of the mesh and of the diffusion."""
    p = ReservoirModel().params
    area = ReservoirModel().disc.area
    production = load_production()
    volume = RESERVOIR_M3_PER_SURFACE_M3 * production.cumulative_surface_volume(history.t[-1])
    i = ReservoirModel().m_u + 1  # u_mean
    drop = history.outputs[0, i] - history.outputs[-1, i]
    assert drop == pytest.approx(volume / (p.compressibility * p.thickness * area), rel=1e-10)


def test_production_file_errors_name_the_line(tmp_path):
    from reservoir.production import ProductionFileError
    bad = tmp_path / "bad.csv"
    bad.write_text("year,bcm\n1963,0.4\n1964,abc\n")
    with pytest.raises(ProductionFileError, match="data row 3"):
        load_production(bad)
    gap = tmp_path / "gap.csv"
    gap.write_text("1963,0.4\n1965,1.0\n")
    with pytest.raises(ProductionFileError, match="consecutive"):
        load_production(gap)


def test_window_is_dec_1991_to_jan_2023():
    assert WINDOW[0] == pytest.approx(year_to_seconds(1991 + 11 / 12))
    assert WINDOW[1] == pytest.approx(year_to_seconds(2023))
