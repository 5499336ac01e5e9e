"""The problems of the optimal-schedule tests and schedules that meet their demand."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

YEAR = 365.25 * 86400.0


def build(duration: float | None = None) -> SimpleNamespace:
    """Scenario 1 (feasible) from its spin-up (R = R*): the problem, the spin-up state, the
    plant model it was built from and the step. ``duration`` None: the scenario's 31 years."""
    from cosim.scenarios import signals
    from cosim.engine.closed_loop import prepare
    from cosim.optimal.problem import problem_for
    from cosim.scenarios.reader import load_scenario
    from cosim.engine.spinup import spin_up_pure
    from plant_fmu.model import ReservoirModel

    s = load_scenario("scenario-1-feasible")
    if duration is not None:
        s = s.with_options(duration=duration)
    setup = prepare(s)
    spin = spin_up_pure(setup, baseline=False)
    model = ReservoirModel(setup.plant_params, setup.geometry)
    D = signals.demand(s.demand, setup.production, setup.t0 + setup.t_rel[:-1],
                       setup.step).sum(axis=1)
    return SimpleNamespace(problem=problem_for(model, spin.state, D, setup.step),
                           start=spin.state, model=model, step=setup.step)


def first_days(problem, days: int):
    """The same problem (plant, start, demand) over its first ``days`` steps only."""
    return dataclasses.replace(problem, D=problem.D[:days].copy())


def equal_split(p) -> np.ndarray:
    return np.repeat(p.D[:, None] / p.n_wells, p.n_wells, axis=1)


def random_schedule(p, rng, scale: float = 2.0, hold: int = 1) -> np.ndarray:
    """D_k / n on every well plus a zero-sum random part of size ``scale`` [m^3/s] held
    over ``hold`` steps: sum_i Q_k,i = D_k at every step."""
    x = rng.normal(0.0, scale, (-(-p.n_steps // hold), p.n_wells))
    x = np.repeat(x - x.mean(axis=1, keepdims=True), hold, axis=0)[:p.n_steps]
    return equal_split(p) + x


def random_schedules(p, seed: int, count: int = 20) -> list[np.ndarray]:
    """``count`` schedules that meet the demand: sizes 0.3 to 3 m^3/s, held 1 to 30 days."""
    rng = np.random.default_rng(seed)
    return [random_schedule(p, rng, (0.3, 1.0, 3.0)[j % 3], (1, 7, 30)[(j // 3) % 3])
            for j in range(count)]


def daily_box_schedules(p, q_max: float, seed: int, count: int = 20) -> list[np.ndarray]:
    """Random daily schedules with sum_i Q_k,i = D_k and |Q_k,i| <= q_max: random x
    projected row by row onto {sum x = 0, -q_max - D_k/n <= x <= q_max - D_k/n}."""
    from cosim.optimal.schedule import project_box
    rng = np.random.default_rng(seed)
    share = (p.D / p.n_wells)[:, None]
    return [share + project_box(rng.normal(0.0, (0.3, 1.0, 3.0)[j % 3] * q_max,
                                           (p.n_steps, p.n_wells)),
                                -q_max - share, q_max - share)
            for j in range(count)]
