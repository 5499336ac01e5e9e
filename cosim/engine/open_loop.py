"""``kind = "open-loop"``: the plant FMU alone under the scenario's feedforward schedule,
with no controller: the baseline "feedforward alone", and the check that a schedule does
through the FMU what ``cosim optimise`` says it does.

The plant starts from the scenario's spin-up, as a closed-loop run does, and steps
Q_ff held over each communication step. The summary has the events (counted from t0),
the demand the schedule meets (max_k |W Q_k - D_k| / max |D|), the largest |Q|, the
pressure limits (:class:`cosim.results.metrics.PressureLimits`) and, for an optimal schedule,
the design's own figures (``feedforward_design``).
"""
from __future__ import annotations

import time

import numpy as np

from reservoir.units import SECONDS_PER_YEAR

from . import closed_loop
from ..scenarios import signals
from .feedforward import schedule_of
from .event_blob import from_blob
from .fmu_instance import FmuInstance
from ..results.outputs import recorded
from .fmus import locate_fmus
from .master import Grid
from ..results.metrics import PressureLimits
from ..results.observers import Observer, Recorder
from .provenance import provenance
from ..results.result import Result
from ..scenarios.scenario import Scenario
from .spinup import fed_before_each_step, plant_alone, run_plant_alone
from ..results.table import Table


class _Events(Observer):
    """The events column's first and last rows (and each region's)."""

    def on_start(self, run) -> None:
        self.columns = [i for i, n in enumerate(run.columns)
                        if n == "plant.events" or n.startswith("plant.events_region[")]
        self.first = self.last = None

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        if self.first is None:
            self.first = rows[0, self.columns].copy()
        self.last = rows[-1, self.columns].copy()

    def counted(self) -> np.ndarray:
        return self.last - self.first


def run_open_loop(scenario: Scenario, fmus=None, observers=(), cache=None,
                  build: bool = True, record: bool = True) -> Result:
    from .simulation import _clock_start, _event_region_names, _spin_up
    wall = time.perf_counter()
    setup = closed_loop.prepare(scenario)
    schedule = schedule_of(scenario)
    (plant_path,) = locate_fmus(fmus, build, names=("ReservoirPlant",),
                                geometry=scenario.geometry)
    spin = _spin_up(setup, "fmu", plant_path, cache)
    pp, regions = setup.plant_params, setup.regions
    limits = PressureLimits(pp.u_lower, pp.u_upper, regions.total_area)
    events, recorder = _Events(), Recorder(scenario.record_every if record else 0)
    grid = Grid.uniform(setup.t0, setup.step, setup.n_steps)
    loop_wall = time.perf_counter()
    with FmuInstance(plant_path, "plant") as plant:
        master = plant_alone(plant, record_external=True)
        master.initialize(setup.t0, setup.t_end, {"plant": setup.plant_overrides},
                          fed_before_each_step(schedule.Q)[0],
                          {"plant": spin.state} if spin.state else None)
        columns, units = master.columns, master.units
        steps_wall = time.perf_counter()
        run = run_plant_alone(master, None, schedule.Q, [events, limits, recorder, *observers],
                              grid, recorded(columns, scenario.outputs, setup.n_r))
        steps_wall = time.perf_counter() - steps_wall
        events_map = from_blob(master.export_state()["plant"], scenario.geometry,
                               pp.refinement, _clock_start(setup), setup.t_end)
    D = signals.demand(scenario.demand, setup.production, setup.t0 + setup.t_rel[:-1],
                       setup.step)
    residual = schedule.Q @ setup.W.T - D
    D_max = float(np.abs(D).max()) if D.size else 0.0
    counted = events.counted()
    names = _event_region_names(setup.geometry)
    duration = setup.n_steps * setup.step
    base = spin.baseline["baseline.events"]
    summary = {
        "kind": "open-loop", "scenario": scenario.name, "source": scenario.source,
        "engine": "fmu", "start_date": scenario.start_date.isoformat(),
        "start_time_s": float(setup.t0), "step_s": setup.step, "steps": setup.n_steps,
        "duration_yr": duration / SECONDS_PER_YEAR, "record_every": scenario.record_every,
        "refinement": pp.refinement, "demand_rows": setup.n_r,
        "seismicity_start": scenario.seismicity_start, "geometry": setup.geometry,
        **provenance(scenario),
        "region_names": list(regions.names),
        "events": float(counted[0]),
        "events_by_region": {n: float(c) for n, c in zip(names, counted[1:])},
        "events_uncontrolled": float(base[-1] - base[0]),
        "events_background": pp.background_rate * duration,
        "background_rate_events_per_yr": pp.background_rate * SECONDS_PER_YEAR,
        "demand_residual_max_m3_per_s": float(np.abs(residual).max()) if D.size else 0.0,
        "demand_residual_max_relative": float(np.abs(residual).max()) / D_max if D_max
        else 0.0,
        "well_rate_max_m3_per_s": float(np.abs(schedule.Q).max()),
        "demand_volume_Mm3": float(D.sum()) * setup.step / 1e6,
        **limits.summary(),
        "feedforward_design": design_figures(schedule.summary),
        "weights": setup.W.tolist(),
        "wall_time_loop_s": time.perf_counter() - loop_wall, "wall_time_steps_s": steps_wall,
        "wall_time_spin_up_s": spin.wall_s, "wall_time_s": time.perf_counter() - wall,
    }
    return Result(Table(run.recorded_columns, run.recorded_units, recorder.rows()), summary,
                  scenario, spin.baseline, events_map)


def design_figures(summary: dict | None) -> dict | None:
    """What a run's summary keeps of the design's optimum.json."""
    if summary is None:
        return None
    keep = ("optimum", "bound", "bound_kind", "gap_relative", "u_min_MPa", "u_max_MPa",
            "u_lower_MPa", "u_upper_MPa", "physical", "q_max_m3_per_s", "block_steps")
    return {k: summary.get(k) for k in keep}

