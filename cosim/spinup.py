"""Spin-up and uncontrolled baseline: the plant alone under the historical extraction.

The plant steps from the start of the production data to the scenario's start t0 (the
last step shortened to land on t0). Its state there is what the scenario's plant starts
from: serialised with fmi2SerializeFMUstate for the FMU master, copied for the in-process
loop. The same instance then continues, still uncontrolled, over the scenario's grid up
to t_end: the baseline "what would have happened without the controller" for the
cumulative-events plot and summary.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plant_fmu.model import PlantState, ReservoirModel
from reservoir.production import history_steps
from reservoir.regions import output_regions

from .closed_loop import LoopSetup
from .fmu_instance import FmuInstance

BASELINE_COLUMNS = ["time", "baseline.y_R[1]", "baseline.u_mean", "baseline.events"]
BASELINE_UNITS = ["s", "1/s", "Pa", "1"]


@dataclass
class SpinUp:
    outputs_t0: np.ndarray  # plant outputs at t0 (ReservoirModel.outputs order)
    state: bytes | PlantState | None  # None: the plant starts fresh at t0
    baseline: np.ndarray  # (n_steps + 1, 4) BASELINE_COLUMNS, time since t0


def _grids(setup: LoopSetup, n_wells: int):
    p = setup.production
    if setup.scenario.spin_up:
        spin = history_steps(p, setup.scenario.spin_up_step, setup.t0, n_wells)
    else:
        spin = (np.array([setup.t0]), iter(()))
    after = history_steps(p, setup.step, setup.t_end, n_wells, start=setup.t0)
    return spin, after


def _columns(outputs: np.ndarray, t: float, t0: float) -> list[float]:
    return [t - t0, outputs[-4], outputs[-3], outputs[-1]]  # y_R, u_mean, events


def start_alone(plant: FmuInstance, t0: float, stop: float | None, parameters: dict):
    """Initialise a plant instance that runs alone (no controller); returns its output
    names and the groups of its well inputs and of its outputs."""
    names = [v.name for v in plant.description.modelVariables if v.causality == "output"]
    n_wells = sum(1 for v in plant.description.modelVariables if v.causality == "input")
    plant.setup(t0, stop)
    plant.set(parameters)
    plant.enter_initialization()
    plant.exit_initialization()
    return names, plant.group([f"Q[{j + 1}]" for j in range(n_wells)]), plant.group(names)


def spin_up_fmu(plant_fmu: Path, setup: LoopSetup) -> SpinUp:
    with FmuInstance(plant_fmu, "plant-spin-up") as plant:
        (t_spin, spin_fluxes), (t_after, after_fluxes) = _grids(setup, output_regions().n)
        _, q, y = start_alone(plant, float(t_spin[0]), None, setup.plant_overrides)
        for k, Q in enumerate(spin_fluxes):
            q.set(Q)
            plant.step(t_spin[k], t_spin[k + 1] - t_spin[k])
        outputs_t0 = y.get().copy()
        state = plant.get_state_bytes() if setup.scenario.spin_up else None
        baseline = [_columns(outputs_t0, setup.t0, setup.t0)]
        for k, Q in enumerate(after_fluxes):
            q.set(Q)
            plant.step(t_after[k], t_after[k + 1] - t_after[k])
            baseline.append(_columns(y.get(), t_after[k + 1], setup.t0))
    return SpinUp(outputs_t0, state, np.array(baseline))


def spin_up_pure(setup: LoopSetup, baseline: bool = True) -> SpinUp:
    """As :func:`spin_up_fmu` on the pure model; ``baseline=False`` skips the baseline."""
    model = ReservoirModel(setup.plant_params)
    (t_spin, spin_fluxes), (t_after, after_fluxes) = _grids(setup, model.n_wells)
    if not baseline:
        after_fluxes = iter(())
    for k, Q in enumerate(spin_fluxes):
        model.step(Q, t_spin[k + 1] - t_spin[k])
    outputs_t0 = model.outputs()
    state = model.state if setup.scenario.spin_up else None
    baseline = [_columns(outputs_t0, setup.t0, setup.t0)]
    for k, Q in enumerate(after_fluxes):
        model.step(Q, t_after[k + 1] - t_after[k])
        baseline.append(_columns(model.outputs(), t_after[k + 1], setup.t0))
    return SpinUp(outputs_t0, state, np.array(baseline))
