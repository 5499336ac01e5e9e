"""``cosim run``: a scenario end to end through both FMUs, or in-process for comparison.

Writes into the output folder:
  * ``results.csv``: every ``record_every``-th communication point (:mod:`cosim.results`);
  * ``baseline.csv``: the uncontrolled plant over the same grid (:mod:`cosim.spinup`);
  * ``summary.json``: the acceptance metrics (:mod:`cosim.metrics`) and the run's facts;
  * the plots (:mod:`cosim.plots`).
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from controller_fmu.build import build_controller_fmu
from controller_fmu.nominal import output_regions
from fmi_facade.variables import SECONDS_PER_YEAR
from plant_fmu.build import build_plant_fmu

from . import closed_loop
from .fmu_instance import FmuInstance
from .inprocess import run_inprocess
from .master import Master
from .metrics import LoopMetrics
from .results import CsvWriter, Trace, atomic_write
from .scenario import Scenario
from .spinup import BASELINE_COLUMNS, BASELINE_UNITS, spin_up_fmu, spin_up_pure


def build_fmus(fmu_dir: Path, force: bool = False) -> tuple[Path, Path]:
    return build_plant_fmu(fmu_dir, force=force), build_controller_fmu(fmu_dir, force=force)


def _metrics(setup, columns) -> LoopMetrics:
    regions = output_regions()
    p = setup.controller_params
    s = setup.scenario
    return LoopMetrics({n: i for i, n in enumerate(columns)}, regions.m - 1, regions.n,
                       setup.n_r, setup.W, p["gamma10"], p["R0star"], s.transient, s.step,
                       setup.n_steps * s.step)


def _units(instances: dict[str, FmuInstance], columns: list[str]) -> list[str]:
    units = ["s"]
    for c in columns[1:]:
        inst, var = c.split(".", 1)
        units.append(instances[inst].variables[var].unit or "1")
    return units


def run_closed_loop(scenario: Scenario, fmu_dir: Path, out_dir: Path | None,
                    progress=None, engine: str = "fmu", listeners=()) -> dict:
    """Run through the FMUs (``engine="fmu"``) or the pure classes (``"inprocess"``).
    Returns the summary; writes the files when ``out_dir`` is given. ``listeners`` get
    every chunk of rows (see :class:`cosim.results.Trace`), with the columns in
    ``Trace.names``."""
    setup = closed_loop.prepare(scenario)
    regions = output_regions()
    m_u = regions.m - 1
    wall = time.perf_counter()
    if engine == "fmu":
        plant_fmu, controller_fmu = build_fmus(fmu_dir)
        spin = spin_up_fmu(plant_fmu, setup)
    else:
        spin = spin_up_pure(setup)
    spin_wall = time.perf_counter() - wall
    start = closed_loop.start_conditions(setup, spin.outputs_t0[:m_u], spin.outputs_t0[-3])
    external = closed_loop.external_samples(setup, start)
    external_names = closed_loop.external_inputs(m_u)

    def trace_for(columns, units):
        writer = CsvWriter(out_dir / "results.csv", columns, units) if out_dir else None
        metrics = _metrics(setup, columns)
        trace = Trace(columns, scenario.record_every, writer, [metrics])
        for listener in listeners:
            trace.listeners.append(lambda block, f=listener, c=columns: f(block, c))
        return trace, writer, metrics

    loop_wall = time.perf_counter()
    writer = None
    try:
        if engine == "fmu":
            with FmuInstance(plant_fmu, "plant") as plant, \
                    FmuInstance(controller_fmu, "controller") as controller:
                instances = {"plant": plant, "controller": controller}
                master = Master(instances, closed_loop.connections(m_u, regions.n),
                                external_names, scenario.ordering)
                trace, writer, metrics = trace_for(master.columns,
                                                   _units(instances, master.columns))
                master.initialize(setup.t0, setup.t_end,
                                  {"plant": setup.plant_overrides,
                                   "controller": setup.controller_overrides},
                                  external[0], {"plant": spin.state} if spin.state else None)
                steps_wall = time.perf_counter()
                master.run(setup.t0, setup.step, setup.n_steps, external, trace, progress)
                trace.flush(final=True)
                steps_wall = time.perf_counter() - steps_wall
        else:
            columns, units = inprocess_columns(external_names)
            trace, writer, metrics = trace_for(columns, units)
            steps_wall = time.perf_counter()
            run_inprocess(setup, spin, external, trace)
            trace.flush(final=True)
            steps_wall = time.perf_counter() - steps_wall
    except BaseException:
        if writer:
            writer.close(complete=False)
        raise
    loop_wall = time.perf_counter() - loop_wall
    summary = _summary(setup, metrics, spin, engine, loop_wall, spin_wall, start.storage)
    summary["wall_time_steps_s"] = steps_wall
    if out_dir:
        writer.close(complete=True)
        write_baseline(out_dir, spin.baseline)
        atomic_write(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def inprocess_columns(external_names: list[str]) -> tuple[list[str], list[str]]:
    """The master's columns and units, from the FMUs' variable tables (no FMU loaded)."""
    from controller_fmu.table import controller_table
    from plant_fmu.fmu import ReservoirPlant
    columns, units = ["time"], ["s"]
    for instance, table in (("plant", ReservoirPlant.TABLE), ("controller", controller_table())):
        for v in table.rows:
            if v.causality == "output" and v.type == "Real":
                columns.append(f"{instance}.{v.name}")
                units.append(v.unit)
    ctrl = controller_table()
    for name in external_names:
        columns.append(name)
        units.append(ctrl.rows[ctrl.vr(name.split(".", 1)[1])].unit)
    return columns, units


def write_baseline(out_dir: Path, baseline: np.ndarray) -> None:
    writer = CsvWriter(out_dir / "baseline.csv", BASELINE_COLUMNS, BASELINE_UNITS)
    writer.write(baseline)
    writer.close(complete=True)


def _summary(setup, metrics: LoopMetrics, spin, engine: str, loop_wall: float,
             spin_wall: float, storage: float) -> dict:
    s = setup.scenario
    duration = setup.n_steps * s.step
    R_star = setup.plant_params.background_rate
    base = spin.baseline
    out = {
        "kind": "closed-loop", "scenario": s.name, "source": s.source, "engine": engine,
        "ordering": s.ordering,
        "start_date": s.start_date.isoformat(), "start_time_s": setup.t0,
        "step_s": s.step, "steps": setup.n_steps, "duration_yr": duration / SECONDS_PER_YEAR,
        "record_every": s.record_every, "refinement": setup.plant_params.refinement,
        "demand_rows": setup.n_r,
    }
    out.update(metrics.summary())
    # With no-flux boundaries beta h A d(u_mean)/dt = sum_j Q_j: what the demand alone
    # would do to the mean pressure, next to what the wells did (u_mean_end - start).
    out["u_mean_change_implied_by_demand_MPa"] = out["demand_volume_Mm3"] * 1e6 / storage / 1e6
    out.update({
        "events_uncontrolled": float(base[-1, 3] - base[0, 3]),
        "events_background": R_star * duration,
        "background_rate_events_per_yr": R_star * SECONDS_PER_YEAR,
        "weights": setup.W.tolist(),
        "wall_time_loop_s": loop_wall, "wall_time_spin_up_s": spin_wall,
    })
    return out
