"""Spin-up and uncontrolled baseline: the plant alone under the historical extraction.

The plant steps from the start of the production data to the scenario's start t0 (the
last step shortened to land on t0). Its state there is what the scenario's plant starts
from: serialised with fmi2SerializeFMUstate for the FMU master, copied for the in-process
loop. The same instance then continues, still uncontrolled, over the scenario's grid up
to t_end: the baseline "what would have happened without the controller" for the
cumulative-events plot and summary.

With the scenario's ``[seismicity] start = "background"`` (the default) the seismicity
clock restarts at t0: the state keeps the spun-up pressure, R = R* at every node and no
events counted (:func:`at_background`; the FMU's state blob is edited, so the FMU needs
no parameter for it). The baseline continues from that state too. ``"history"`` keeps
the spun-up R and the events counted since 1963.

Through the FMU this is the co-simulation master (:class:`cosim.engine.master.Master`) with
the plant alone and the well rates as its external input, the same loop as the
closed-loop run.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmi_facade import state_blob
from plant_fmu.model import PlantState, ReservoirModel
from reservoir.production import history_steps
from reservoir.regions import output_regions

from .closed_loop import LoopSetup
from .fmu_instance import FmuInstance
from .master import Grid, Master
from ..results.observers import Dispatch, Observer, RunInfo
from ..results.table import Table

BASELINE_COLUMNS = ["time", "baseline.y_R[1]", "baseline.u_mean", "baseline.events"]
BASELINE_UNITS = ["s", "1/s", "Pa", "1"]
_KEPT = ["y_R[1]", "u_mean", "events"]


@dataclass
class SpinUp:
    #: plant outputs at t0, by name (y_u[1..m_u], y_R[1], u_mean, R_mean, events)
    outputs_t0: dict[str, float]
    state: bytes | PlantState | None  # None: the plant starts fresh at t0
    baseline: Table  # BASELINE_COLUMNS, time since t0
    wall_s: float = 0.0

    def y_u0(self) -> np.ndarray:
        m_u = sum(1 for n in self.outputs_t0 if n.startswith("y_u["))
        return np.array([self.outputs_t0[f"y_u[{i + 1}]"] for i in range(m_u)])


def background(setup: LoopSetup) -> bool:
    """Whether the run starts its seismicity clock at t0 (R = R*, no events)."""
    return setup.scenario.seismicity_start == "background"


def schedules(setup: LoopSetup, n_wells: int):
    """The spin-up's and the baseline's grids, each with its well fluxes:
    ``((t_spin, fluxes), (t_after, fluxes))``, fluxes[k] over [t_k, t_k+1]."""
    p = setup.production
    if setup.scenario.spin_up:
        spin = history_steps(p, setup.scenario.spin_up_step, setup.t0, n_wells)
    else:
        spin = (np.array([setup.t0]), np.zeros((0, n_wells)))
    after = history_steps(p, setup.step, setup.t_end, n_wells, start=setup.t0)
    return spin, after


def fed_before_each_step(fluxes: np.ndarray) -> np.ndarray:
    """The master feeds external[k + 1] before the step [t_k, t_k+1]; row 0 is the
    initialization's."""
    first = fluxes[:1] if len(fluxes) else np.zeros((1, fluxes.shape[1]))
    return np.vstack([first, fluxes])


def at_background(blob: bytes, background_rate: float, keep_events: bool = False,
                  geometry: str | None = None) -> bytes:
    """The plant FMU's serialised state with the seismicity clock restarted: R = R* at
    every node, no events counted (unless ``keep_events``: a window's count is then a
    difference) and none at any node (the event map is of the window), the pressure and
    everything else as they were. ``geometry``: the FMU's geometry file (default: the
    installed one)."""
    from .fmus import model_identifier
    digest = output_regions(str(geometry)).digest if geometry else output_regions().digest
    model = model_identifier("ReservoirPlant", geometry)
    arrays = state_blob.decode(blob, model, digest)
    arrays["R"] = np.full_like(arrays["R"], background_rate)
    if "node_events" in arrays:  # the map always restarts with the clock: of the window
        arrays["node_events"] = np.zeros_like(arrays["node_events"])
    if not keep_events:
        arrays["events"] = np.zeros_like(arrays["events"])
        if "events_region" in arrays:
            arrays["events_region"] = np.zeros_like(arrays["events_region"])
    return state_blob.encode(model, digest, arrays)


def restart_seismicity(master: Master, background_rate: float,
                       keep_events: bool = False, geometry: str | None = None) -> None:
    """Set the plant of ``master`` to :func:`at_background` of its current state."""
    blob = master.export_state()["plant"]
    master.import_state({"plant": at_background(blob, background_rate, keep_events,
                                                geometry)})


def plant_alone(plant: FmuInstance, record_external: bool = False) -> Master:
    """The master over one plant instance, its well rates fed from outside (and recorded
    as ``plant.Q[j]`` columns when ``record_external``)."""
    n_wells = sum(1 for v in plant.description.modelVariables if v.causality == "input")
    return Master({"plant": plant}, [], [f"plant.Q[{j + 1}]" for j in range(n_wells)],
                  record_external=record_external)


class _Baseline(Observer):
    def on_start(self, run: RunInfo) -> None:
        self.cols = [0] + [run.column[f"plant.{n}"] for n in _KEPT]
        self.blocks = []

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        self.blocks.append(rows[:, self.cols].copy())

    def table(self) -> Table:
        return Table(BASELINE_COLUMNS, BASELINE_UNITS, np.vstack(self.blocks))


def run_plant_alone(master: Master, times: np.ndarray, fluxes: np.ndarray, observers=(),
                    grid: Grid | None = None, recorded: list[int] | None = None) -> RunInfo:
    """``recorded``: the columns the run records (:mod:`cosim.results.outputs`; None: all)."""
    grid = grid or Grid(times)
    run = RunInfo(master.columns, master.units, grid.t0, grid.n, recorded=recorded)
    dispatch = Dispatch(observers, run)
    dispatch.start()
    completed = False
    try:
        master.simulate(grid, fed_before_each_step(fluxes), dispatch)
        completed = True
    finally:
        dispatch.end(completed)
    return run


def spin_up_fmu(plant_fmu: Path, setup: LoopSetup, baseline: bool = True) -> SpinUp:
    wall = time.perf_counter()
    with FmuInstance(plant_fmu, "plant-spin-up") as plant:
        master = plant_alone(plant)
        (t_spin, f_spin), (t_after, f_after) = schedules(setup, setup.regions.n)
        master.initialize(float(t_spin[0]), None, {"plant": setup.plant_overrides},
                          fed_before_each_step(f_spin)[0])
        run_plant_alone(master, t_spin, f_spin)
        if background(setup):
            restart_seismicity(master, setup.plant_params.background_rate,
                               geometry=setup.geometry)
        names = master.output_names["plant"]
        outputs_t0 = dict(zip(names, master.outputs("plant").tolist()))
        state = master.export_state()["plant"] if setup.scenario.spin_up else None
        base = _Baseline()
        if baseline:
            run_plant_alone(master, t_after, f_after, [base])
    table = base.table() if baseline else None
    return SpinUp(outputs_t0, state, table, time.perf_counter() - wall)


def spin_up_pure(setup: LoopSetup, baseline: bool = True) -> SpinUp:
    """As :func:`spin_up_fmu` on the pure model; ``baseline=False`` skips the baseline."""
    wall = time.perf_counter()
    model = ReservoirModel(setup.plant_params, setup.geometry)
    names = model.output_names()
    (t_spin, f_spin), (t_after, f_after) = schedules(setup, model.n_wells)
    for k, Q in enumerate(f_spin):
        model.step(Q, t_spin[k + 1] - t_spin[k])
    if background(setup):
        model.state = model.at_background()
    outputs_t0 = dict(zip(names, model.outputs().tolist()))
    state = model.state if setup.scenario.spin_up else None
    table = None
    if baseline:
        keep = [names.index(n) for n in _KEPT]
        rows = [[0.0] + model.outputs()[keep].tolist()]
        for k, Q in enumerate(f_after):
            model.step(Q, t_after[k + 1] - t_after[k])
            rows.append([t_after[k + 1] - setup.t0] + model.outputs()[keep].tolist())
        table = Table(BASELINE_COLUMNS, BASELINE_UNITS, np.array(rows))
    return SpinUp(outputs_t0, state, table, time.perf_counter() - wall)
