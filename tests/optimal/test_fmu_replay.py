"""The event functional against the plant FMU itself: a schedule replayed through
ReservoirPlant.fmu (fmpy, the master's plant-alone loop) counts the events that
cosim.optimal.events computes from the pure model's matrices."""
from __future__ import annotations

import numpy as np

from cosim.engine.closed_loop import prepare
from cosim.engine.fmu_instance import FmuInstance
from cosim.engine.fmus import locate_fmus
from cosim.optimal.events import evaluate
from cosim.optimal.problem import problem_for
from cosim.engine.optimise import demand_of
from cosim.scenarios.reader import load_scenario
from cosim.engine.spinup import _Baseline, plant_alone, run_plant_alone, spin_up_fmu, spin_up_pure
from plant_fmu.model import ReservoirModel


def test_a_steep_schedule_through_the_plant_fmu_counts_the_functional_s_events(fmu_dir):
    scenario = load_scenario("scenario-1-feasible").with_options(duration=120 * 86400.0)
    setup = prepare(scenario)
    (plant,) = locate_fmus(fmu_dir, True, ("ReservoirPlant",), geometry=scenario.geometry)
    D = demand_of(scenario, setup)
    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 8.0, (D.size, setup.regions.n))
    Q = D[:, None] / x.shape[1] + x - x.mean(axis=1, keepdims=True)  # sum_i Q_i = D

    pure = spin_up_pure(setup, baseline=False)
    problem = problem_for(ReservoirModel(setup.plant_params, setup.geometry), pure.state, D,
                          setup.step)
    expected = evaluate(problem, Q, gradient=False).events - problem.events0

    spin = spin_up_fmu(plant, setup, baseline=False)
    record = _Baseline()
    with FmuInstance(plant, "replay") as instance:
        master = plant_alone(instance)
        master.initialize(setup.t0, None, {"plant": setup.plant_overrides}, Q[0])
        master.import_state({"plant": spin.state})
        run_plant_alone(master, setup.t0 + setup.t_rel, Q, [record])
    counted = record.table()["baseline.events"]
    assert abs((counted[-1] - counted[0]) - expected) <= 1e-9 * expected, \
        (counted[-1] - counted[0], expected)
