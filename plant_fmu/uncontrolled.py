"""The uncontrolled history: the plant alone under the historical extraction, spread
equally over the wells (the paper's validation, fig:uvalidation and fig:validation).

The paper counts 712 observed events from December 1991 to January 2023; the model's
count over the same window is ``events(Jan 2023) - events(Dec 1991)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reservoir.production import (
    RESERVOIR_M3_PER_SURFACE_M3,
    WINDOW,
    ProductionHistory,
    history_steps,
    load_production,
)

from .model import ReservoirModel


@dataclass(frozen=True)
class HistoryRun:
    t: np.ndarray  # s since 1 Jan 1963
    outputs: np.ndarray  # (len(t), m_u + 4), ReservoirModel.outputs order

    def events_between(self, t0: float, t1: float) -> float:
        events = self.outputs[:, -1]
        return float(np.interp(t1, self.t, events) - np.interp(t0, self.t, events))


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
