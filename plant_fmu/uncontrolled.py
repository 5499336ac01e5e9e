"""The uncontrolled history: the plant alone under the historical extraction, spread
equally over the wells (the paper's validation, fig:uvalidation and fig:validation).

The paper counts 712 observed events from December 1991 to January 2023; the model's
count over the same window is ``events(Jan 2023) - events(Dec 1991)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .history import (RESERVOIR_M3_PER_SURFACE_M3, ProductionHistory, date_to_seconds,
                      load_production, uniform_well_fluxes)
from .model import ReservoirModel

OBSERVED_EVENTS = 712  # paper, section 4.1: Dec 1991 to Jan 2023
WINDOW = (date_to_seconds(1991, 12), date_to_seconds(2023, 1))


@dataclass(frozen=True)
class HistoryRun:
    t: np.ndarray  # s since 1 Jan 1963
    outputs: np.ndarray  # (len(t), m_u + 4), ReservoirModel.outputs order

    def events_between(self, t0: float, t1: float) -> float:
        events = self.outputs[:, -1]
        return float(np.interp(t1, self.t, events) - np.interp(t0, self.t, events))


def history_steps(production: ProductionHistory, step: float, stop: float, n_wells: int,
                  factor: float = RESERVOIR_M3_PER_SURFACE_M3, start: float | None = None):
    """The grid t_k = start + k H (start defaults to the start of the data), its last step
    shortened so that it ends exactly at ``stop``, and, per step, the well fluxes that
    extract exactly the produced volume of [t_k, t_k+1], spread equally over the wells."""
    start = production.start if start is None else float(start)
    n = max(1, int(np.ceil((stop - start) / step - 1e-9)))
    t = start + step * np.arange(n + 1)
    t[-1] = stop
    rates = production.mean_reservoir_rate(t[:-1], t[1:], factor)
    fluxes = (uniform_well_fluxes(rate, n_wells) for rate in rates)
    return t, fluxes


def run_history(model: ReservoirModel, production: ProductionHistory | None = None,
                step: float = 86400.0, stop: float | None = None,
                factor: float = RESERVOIR_M3_PER_SURFACE_M3) -> HistoryRun:
    """Step the model from the start of the data to ``stop`` (default Jan 2023)."""
    production = production or load_production()
    t, fluxes = history_steps(production, step, WINDOW[1] if stop is None else stop,
                              model.n_wells, factor)
    out = np.empty((len(t), len(model.outputs())))
    out[0] = model.outputs()
    for k, Q in enumerate(fluxes):
        if not model.step(Q, t[k + 1] - t[k]):
            raise FloatingPointError(f"the history run left finite values at t = {t[k]} s")
        out[k + 1] = model.outputs()
    return HistoryRun(t, out)
