"""The uncontrolled history: the plant alone under the historical extraction, spread
equally over the wells (the paper's validation, fig:uvalidation and fig:validation).

The paper counts 712 observed events from December 1991 to January 2023; the model's
count over the same window is ``events(Jan 2023) - events(Dec 1991)``.

The catalogue starts in December 1991, and so does the paper's seismicity clock: with
``seismicity_start`` (default: the window's start) the pressure runs from 1963, and the
rate field is set to R* everywhere at that time (:meth:`ReservoirModel.at_background`).
``seismicity_start=None`` runs the SR ODE from 1963 (the old reading).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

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
    outputs: np.ndarray  # (len(t), outputs), ReservoirModel.outputs order
    events_index: int = -1  # the column of ``events``

    def events_between(self, t0: float, t1: float) -> float:
        events = self.outputs[:, self.events_index]
        return float(np.interp(t1, self.t, events) - np.interp(t0, self.t, events))


def run_history(model: ReservoirModel, production: ProductionHistory | None = None,
                step: float = 86400.0, stop: float | None = None,
                factor: float = RESERVOIR_M3_PER_SURFACE_M3,
                seismicity_start: float | None = WINDOW[0]) -> HistoryRun:
    """Step the model from the start of the data to ``stop`` (default Jan 2023); the
    grid has a point at ``seismicity_start``, where R is set to R*."""
    production = production or load_production()
    stop = WINDOW[1] if stop is None else stop
    t, fluxes = history_grid(production, step, stop, model.n_wells, seismicity_start, factor)
    k_sr = None if seismicity_start is None else int(np.searchsorted(t, seismicity_start))
    out = np.empty((len(t), len(model.outputs())))
    out[0] = model.outputs()
    for k, Q in enumerate(fluxes):
        if k == k_sr:
            events = model.state.events
            model.state = replace(model.at_background(), events=events)
        if not model.step(Q, t[k + 1] - t[k]):
            raise FloatingPointError(f"the history run left finite values at t = {t[k]} s")
        out[k + 1] = model.outputs()
    return HistoryRun(t, out, model.events_index)


def history_grid(production: ProductionHistory, step: float, stop: float, n_wells: int,
                 seismicity_start: float | None = None,
                 factor: float = RESERVOIR_M3_PER_SURFACE_M3):
    """The history's steps, from the start of the data to ``stop``, with a point at
    ``seismicity_start`` (the step before it shortened to land there)."""
    if seismicity_start is None or not production.start < seismicity_start < stop:
        return history_steps(production, step, stop, n_wells, factor)
    t1, f1 = history_steps(production, step, seismicity_start, n_wells, factor)
    t2, f2 = history_steps(production, step, stop, n_wells, factor, start=seismicity_start)
    return np.concatenate([t1, t2[1:]]), np.vstack([f1, f2])
