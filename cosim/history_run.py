"""The ``history`` scenario: the plant FMU alone under the historical extraction, spread
equally over the wells, from the start of the data (the uncontrolled validation).

Writes ``results.csv`` (time in s since the start, then ``plant.<output>``; the second
header line gives the units), ``summary.json`` and the plots.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from reservoir.production import OBSERVED_EVENTS, WINDOW, history_steps, load_production

from .fmu_instance import FmuInstance
from .results import CsvWriter, Trace, atomic_write
from .scenario import Scenario
from .spinup import start_alone


class _Window:
    """Events at the window ends and the first and last rows, from every step."""

    def __init__(self, t0: float, time_col: int, events_col: int):
        self.t0, self.c_t, self.c_e = t0, time_col, events_col
        self.first = self.last = None
        self.at = {}

    def __call__(self, block: np.ndarray) -> None:
        if self.first is None:
            self.first = block[0].copy()
        rows = block if self.last is None else np.vstack([self.last, block])
        t = rows[:, self.c_t] + self.t0
        for bound in WINDOW:
            if t[0] <= bound <= t[-1]:
                self.at[bound] = float(np.interp(bound, t, rows[:, self.c_e]))
        self.last = block[-1].copy()

    def events(self) -> float:
        ends = [self.at.get(b) for b in WINDOW]
        first, last = self.first[self.c_e], self.last[self.c_e]
        return (last if ends[1] is None else ends[1]) - (first if ends[0] is None else ends[0])


def run_history_fmu(scenario: Scenario, fmu_dir: Path, out_dir: Path, progress=None,
                    build: bool = True) -> dict:
    from .closed_loop import check_geometry
    from .run import locate_fmus
    check_geometry(scenario)
    production = load_production(scenario.production) if scenario.production \
        else load_production()
    (plant_fmu,) = locate_fmus(fmu_dir, build, names=("ReservoirPlant",))
    t0 = scenario.start
    stop = t0 + scenario.n_steps * scenario.step
    wall = time.perf_counter()
    with FmuInstance(plant_fmu, "plant") as plant:
        outputs, q, y = start_alone(plant, t0, stop, scenario.plant)
        units = [plant.variables[name].unit or "1" for name in outputs]
        t, fluxes = history_steps(production, scenario.step, stop, q.n, start=t0)
        names = ["time"] + [f"plant.{o}" for o in outputs]
        writer = CsvWriter(out_dir / "results.csv", names, ["s"] + units)
        window = _Window(t0, 0, names.index("plant.events"))
        u_col = names.index("plant.u_mean")
        trace = Trace(names, scenario.record_every, writer, [window])
        try:
            trace.row()[:] = np.concatenate([[0.0], y.get()])
            n = len(t) - 1
            for k, Q in enumerate(fluxes):
                q.set(Q)
                plant.step(t[k], t[k + 1] - t[k])
                row = trace.row()
                row[0] = t[k + 1] - t0
                row[1:] = y.get()
                if progress and (k + 1) % max(1, n // 200) == 0:
                    progress(k + 1, n)
            trace.flush(final=True)
        except BaseException:
            writer.close(complete=False)
            raise
        writer.close(complete=True)
    summary = {
        "kind": "history", "scenario": scenario.name, "source": scenario.source,
        "start_date": scenario.start_date.isoformat(), "start_time_s": t0,
        "step_s": scenario.step, "steps": n, "record_every": scenario.record_every,
        "events_dec1991_jan2023": window.events(), "events_observed": OBSERVED_EVENTS,
        "u_mean_start_MPa": float(window.first[u_col] / 1e6),
        "u_mean_end_MPa": float(window.last[u_col] / 1e6),
        "wall_time_s": time.perf_counter() - wall,
    }
    atomic_write(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary
