"""A scenario's feedforward schedule ``[feedforward]`` and the trajectories it gives on
the nominal model.

    [feedforward]
    schedule = "optimal"   # or the path of a `cosim optimise` folder or schedule CSV
    block = "30d"          # the optimal schedule's blocks
    u_lower = 2e6          # Pa: the design's pressure limits, a margin inside the
    u_upper = 35e6         #     plant's (0 and 35 MPa by default)
    budget = "5min"        # optimisation time on first use
    # q_max = 10.0         # m^3/s: a well-rate limit for the design

``optimal`` is :func:`cosim.engine.optimise.optimal_operation` on the *design*: the scenario with
the plant of its file (the nominal model; ``--set`` and sweeps change the plant that is
run, never the design) and the limits above. It is computed on first use and cached per
input in the user's cache folder, like the spin-up, so a sweep's samples all read one
schedule. A file schedule (time [s since the start], Q[1..n] [m^3/s], one row a step)
is replayed on the nominal model for its trajectories.

What a run gets (:class:`Schedule`): Q_ff over each step and the nominal region
pressures y_u and rate y_R at every t_k, which the references ``profile =
"feedforward"`` follow. On the nominal plant the loop then sees sigma = 0 to round-off,
and the feedback acts only on what the model got wrong.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..scenarios.scenario import (
    Feedforward,
    PressureReference,
    Scenario,
    ScenarioError,
    SeismicityReference,
)

#: the fields of a scenario that the design does not depend on, at fixed values, so that
#: a closed-loop scenario and its open-loop twin share one cached optimum
_NEUTRAL = dict(name="feedforward-design", description="", source="", kind="closed-loop",
                ordering="gauss-seidel", record_every=1, transient=0.0, controller={},
                pressure=PressureReference(), seismicity=SeismicityReference(),
                overridden=(), feedforward=Feedforward())


@dataclass(frozen=True)
class Schedule:
    Q: np.ndarray  # (K, n) m^3/s, held over [t_k, t_k+1)
    y_u: np.ndarray  # (K + 1, m_u) Pa, the nominal model under Q at every t_k
    y_R: np.ndarray  # (K + 1,) 1/s
    #: optimum.json of the design when the schedule is ``optimal`` (else None)
    summary: dict | None = None

    def at_samples(self) -> np.ndarray:
        """(K + 1, n): Q_ff at every t_k, the last step's held at t_K (the master feeds
        a sample for the end of the grid too)."""
        return np.vstack([self.Q, self.Q[-1:]])


def design(s: Scenario) -> Scenario:
    """The scenario the optimal schedule is computed on (see the module docstring)."""
    ff = s.feedforward
    plant = {**ff.plant, "u_lower": ff.u_lower, "u_upper": ff.u_upper}
    return replace(s, **_NEUTRAL, plant=plant, sweep={})


def own_design(s: Scenario) -> Scenario:
    """The design problem of the plant as it is run (``s.plant``: with ``--set`` or a
    sweep's draws) within that plant's own pressure limits: what a plant's own bound and
    optimum are computed on."""
    from reservoir.parameters import PlantParameters
    default = PlantParameters()
    ff = replace(s.feedforward, plant=s.plant,
                 u_lower=s.plant.get("u_lower", default.u_lower),
                 u_upper=s.plant.get("u_upper", default.u_upper))
    return design(replace(s, feedforward=ff))


def optimal_cache_dir() -> Path:
    from .cache import default_cache_dir
    return default_cache_dir().parent / "optimal"


def schedule_of(s: Scenario, cache_dir: Path | None = ..., say=None) -> Schedule:
    """The scenario's schedule over its grid (refused, naming the file, when a file's
    schedule does not fit it)."""
    ff = s.feedforward
    if not ff.on:
        raise ValueError(f"{s.name}: no [feedforward] schedule")
    steps = s.n_steps
    if ff.schedule == "optimal":
        from .optimise import optimal_operation
        d = design(s)
        cache = optimal_cache_dir() if cache_dir is ... else cache_dir
        say = say or _stderr
        try:
            op = optimal_operation(d, ff.q_max, ff.block_steps(s.step), True, ff.budget, cache,
                                   say=lambda text: say(f"{s.name}: feedforward: {text}"),
                                   announce=lambda: say(
                                       f"{s.name}: computing the optimal schedule on the "
                                       f"nominal plant (first use, up to {ff.budget:g} s; "
                                       f"then cached in {cache})"))
        except ScenarioError as exc:
            raise ScenarioError(f"{s.source}: feedforward: {str(exc).split(': ', 1)[-1]}") \
                from None
        return _schedule(s, _rates(s, op.schedule, steps), op.trajectories, op.summary)
    from .optimise import Operation
    path = Path(ff.schedule)
    try:
        if path.is_dir():
            op = Operation.read(path)
            return _schedule(s, _rates(s, op.schedule, steps), op.trajectories, op.summary)
        from ..results.table import Table
        table = Table.from_csv(path)
    except (OSError, ValueError, KeyError) as exc:
        raise ScenarioError(f"{s.source}: feedforward.schedule: {exc}") from None
    Q = _rates(s, table, steps)
    return _schedule(s, Q, _replayed(s, Q), None)


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _rates(s: Scenario, schedule, steps: int) -> np.ndarray:
    """(steps, n) the schedule's first rows, checked against the scenario's grid and wells."""
    from reservoir.regions import output_regions

    from .closed_loop import geometry_file
    where = f"{s.source}: feedforward.schedule"
    names, n = schedule.matching("Q"), output_regions(geometry_file(s)).n
    if "time" not in schedule or len(names) != n:
        raise ScenarioError(f"{where}: expected the columns time and Q[1..{n}] (one a well "
                            f"of the geometry), got {', '.join(schedule.names[:4])}, ...")
    if len(schedule) < steps:
        raise ScenarioError(f"{where}: {len(schedule)} rows of Q[1..n] for {steps} steps")
    if not np.allclose(schedule["time"][:steps], s.step * np.arange(steps), rtol=0,
                       atol=1e-6 * s.step):
        raise ScenarioError(f"{where}: the rows must be the run's steps of {s.step:g} s from "
                            f"0 (time since the start)")
    Q = schedule.columns(names)[:steps]
    if not np.all(np.isfinite(Q)):
        raise ScenarioError(f"{where}: the rates must be finite")
    return Q


def _schedule(s: Scenario, Q: np.ndarray, trajectories, summary) -> Schedule:
    k = len(Q) + 1
    if len(trajectories) < k:
        raise ScenarioError(f"{s.source}: feedforward.schedule: {len(trajectories)} rows of "
                            f"trajectories for {k} points")
    return Schedule(Q, trajectories.columns(trajectories.matching("y_u"))[:k],
                    trajectories["y_R[1]"][:k], summary)


def _replayed(s: Scenario, Q: np.ndarray):
    """The nominal model under the rates Q, from the design's spin-up."""
    from plant_fmu.model import ReservoirModel

    from .closed_loop import prepare
    from .optimise import replay
    from .simulation import _spin_up
    setup = prepare(design(s))
    spin = _spin_up(setup, "inprocess", None, None)
    model = ReservoirModel(setup.plant_params, setup.geometry)
    return replay(model, spin.state, Q, s.step)[0]
