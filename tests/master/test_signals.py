"""The scenario's signals against their definitions."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.scenarios import signals
from cosim.scenarios.scenario import DemandRow, PressureReference
from reservoir.production import (
    RESERVOIR_M3_PER_SURFACE_M3,
    date_to_seconds,
    load_production,
)

YEAR = 365.25 * 86400.0


def test_sigmoid_runs_from_zero_to_one_monotonically():
    T = 15 * YEAR
    tau = np.linspace(-YEAR, T + YEAR, 2001)
    S = signals.sigmoid(tau, T, 10.0)
    assert S[0] == 0.0 and S[-1] == 1.0
    assert signals.sigmoid(0.0, T, 10.0) == 0.0 and signals.sigmoid(T, T, 10.0) == 1.0
    assert np.all(np.diff(S) >= 0) and signals.sigmoid(T / 2, T, 10.0) == pytest.approx(0.5)


def test_history_demand_delivers_the_produced_volume_of_every_step():
    p = load_production()
    H = 86400.0
    t = date_to_seconds(1991, 12) + H * np.arange(3000)
    D = signals.demand((DemandRow("history", scale=-1.0),), p, t, H)[:, 0]
    produced = RESERVOIR_M3_PER_SURFACE_M3 * (p.cumulative_surface_volume(t[-1] + H)
                                              - p.cumulative_surface_volume(t[0]))
    assert -D.sum() * H == pytest.approx(produced, rel=1e-12)


def test_mass_balance_target_is_the_mean_pressure_the_demand_implies():
    start = signals.StartConditions(np.array([20e6, 19e6, 18e6]), 19.5e6, storage=2e5,
                                    background_rate=1e-8)
    spec = PressureReference(duration=10 * YEAR)
    volume = -1e6  # m3 extracted over the reference's duration
    r = signals.pressure_references(spec, np.array([0.0, 5 * YEAR, 10 * YEAR, 12 * YEAR]),
                                    start, volume)
    assert np.array_equal(r[0], start.y_u)
    assert np.allclose(r[2:], 19.5e6 - 1e6 / 2e5, rtol=0, atol=1e-6)
    initial = signals.pressure_references(PressureReference(target="initial-mean"),
                                          np.array([20 * YEAR]), start, volume)
    assert np.allclose(initial, 19e6)
