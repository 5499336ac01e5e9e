"""The uncontrolled history against the paper's validation figures."""
from __future__ import annotations

import numpy as np
import pytest

from plant_fmu.model import ReservoirModel
from plant_fmu.uncontrolled import run_history
from reservoir.production import (
    OBSERVED_EVENTS,
    RESERVOIR_M3_PER_SURFACE_M3,
    WINDOW,
    load_production,
    year_to_seconds,
)


@pytest.fixture(scope="module")
def history():
    return run_history(ReservoirModel())


def test_cumulative_events_match_observed_count(history):
    """The paper: 712 events from Dec 1991 to Jan 2023; the calibrated model within 15 %."""
    events = history.events_between(*WINDOW)
    assert events == pytest.approx(OBSERVED_EVENTS, rel=0.15)


def test_average_pressure_declines_as_in_the_paper(history):
    u_mean = history.outputs[:, -3]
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
    drop = history.outputs[0, -3] - history.outputs[-1, -3]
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
