"""``cosim optimise``: how few events the wells can give while the demand is met.

For a scenario whose demand is the physical one (rows of W with 1 on each row's wells,
the rows' wells disjoint and together every well: sum_(i in S_r) Q_i = D_r at every step)
this computes, on the scenario's own plant, mesh and spun-up start:

  * certified lower bounds (cosim.optimal.bound): the per-step Jensen dual for every
    schedule that meets the demand; with the pressure limits, its boxed form; with a
    well-rate limit, the linearisation of the convex count at the optimum over the box,
    and with both, that of the Lagrangian over the block schedules;
  * the optimal schedule in blocks of whole steps (cosim.optimal.schedule), and its gap
    to the best bound;
  * the schedule replayed through the plant model (ReservoirModel, as the FMU steps it):
    the region pressures and rates a scenario can follow, and the events again, which
    must agree with the functional.

Results are files: ``schedule.csv`` (the daily Q a scenario can replay), ``trajectories.csv``
(the replay's outputs at every step) and ``optimum.json`` (bounds, optimum, gap, limits,
timings). They are cached per input in the user's cache folder, like the spin-up.
"""

# Over 300 lines, for a reason: a scenario's optimal operation is one pipeline (the demand
# rows, the checks, the cache key, the bound, the schedule, its replay and its report) whose
# steps each take the previous one's values.

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from plant_fmu.model import ReservoirModel
from reservoir.units import SECONDS_PER_YEAR

from ..scenarios import signals
from .closed_loop import prepare
from ..files import atomic_write
from ..results.metrics import LIMIT_TOLERANCE
from ..optimal import bound as bounds
from ..optimal.problem import coarse_problem, problem_for
from ..optimal.schedule import optimise
from ..scenarios.scenario import Scenario, ScenarioError
from ..results.table import Table

MPA = 1e6
_VERSION = "optimal-v1"


@dataclass
class Operation:
    """The answer of :func:`optimal_operation`; ``summary`` is optimum.json."""

    summary: dict
    schedule: Table  # time [s since the start], Q[1..n] [m^3/s]
    trajectories: Table  # the replay's plant outputs at every step

    def write(self, folder: Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.schedule.to_csv(folder / "schedule.csv")
        self.trajectories.to_csv(folder / "trajectories.csv")
        atomic_write(folder / "optimum.json", json.dumps(self.summary, indent=1) + "\n")
        return folder

    @classmethod
    def read(cls, folder: Path) -> "Operation":
        folder = Path(folder)
        return cls(json.loads((folder / "optimum.json").read_text()),
                   Table.from_csv(folder / "schedule.csv"),
                   Table.from_csv(folder / "trajectories.csv"))


def demand_rows_of(scenario: Scenario, setup) -> np.ndarray:
    """(K, n_r) D_r of each communication step and row [m^3/s] (the master's samples)."""
    return signals.demand(scenario.demand, setup.production, setup.t0 + setup.t_rel[:-1],
                          setup.step)


def demand_of(scenario: Scenario, setup) -> np.ndarray:
    """(K,) sum_r D_r of each communication step [m^3/s] (the master's samples)."""
    return demand_rows_of(scenario, setup).sum(axis=1)


def demand_groups(W: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each demand row's wells (0-based), for a W that :func:`check_can_optimise` accepts."""
    return tuple(np.flatnonzero(row == 1.0) for row in W)


def check_can_optimise(scenario: Scenario, setup, q_max: float | None = None) -> None:
    """Refuse, naming why, a scenario whose demand is not the physical one, or a well-rate
    limit under which the wells cannot meet it. The physical demand: rows of W with 1 on
    each row's wells and 0 elsewhere, the rows' wells disjoint and together every well
    (sum_{i in S_r} Q_i = D_r for each row r; one row over all wells is sum_i Q_i = D)."""
    from ..optimal.problem import well_ranges
    W = setup.W
    name = scenario.name
    if W.shape[0] < 1 or not np.all((W == 0.0) | (W == 1.0)):
        raise ScenarioError(
            f"{name}: cosim optimise needs the physical demand sum_(i in S_r) Q_i = D_r: "
            f"W with 1 on each demand row's wells and 0 elsewhere ([weights] method = "
            f"\"ones\"); this scenario's W has {W.shape[0]} row(s) and entries from "
            f"{W.min(initial=0.0):.3g} to {W.max(initial=0.0):.3g}")
    empty = [r + 1 for r in range(W.shape[0]) if not W[r].any()]
    if empty:
        raise ScenarioError(f"{name}: cosim optimise needs the physical demand: demand row "
                            f"{empty[0]} has no wells (W is 0 on its row)")
    per_well = W.sum(axis=0)
    if np.any(per_well > 1):
        j = int(np.flatnonzero(per_well > 1)[0])
        rows = [r + 1 for r in np.flatnonzero(W[:, j])]
        raise ScenarioError(f"{name}: cosim optimise needs the physical demand on disjoint "
                            f"wells: well {j + 1} is in demand rows "
                            f"{', '.join(map(str, rows))}")
    if np.any(per_well == 0):
        free = np.flatnonzero(per_well == 0)
        raise ScenarioError(f"{name}: cosim optimise needs the physical demand over every "
                            f"well: well(s) {well_ranges(free)} are in no demand row")
    if q_max is not None:
        D = demand_rows_of(scenario, setup)
        if W.shape[0] == 1:
            need = float(np.abs(D.sum(axis=1)).max())
            if need > W.shape[1] * q_max:
                raise ScenarioError(
                    f"{name}: Q_max = {q_max:g} m3/s cannot meet the demand: "
                    f"{W.shape[1]} wells give {W.shape[1] * q_max:g} m3/s at most, the demand "
                    f"needs {need:.4g} m3/s")
            return
        for r, wells in enumerate(demand_groups(W)):
            need = float(np.abs(D[:, r]).max(initial=0.0))
            if need > wells.size * q_max:
                raise ScenarioError(
                    f"{name}: Q_max = {q_max:g} m3/s cannot meet the demand of row {r + 1} "
                    f"(wells {well_ranges(wells)}): its {wells.size} wells give "
                    f"{wells.size * q_max:g} m3/s at most, the row needs {need:.4g} m3/s")


def _key(scenario: Scenario, options: dict) -> str:
    """The cache key: the inputs, the versions and the sources the result comes from
    (fmi_facade.build.fingerprint over cosim/optimal, plant_fmu and reservoir, with this
    file's digest)."""
    import scipy

    import plant_fmu
    import reservoir
    from fmi_facade.build import fingerprint
    from .. import optimal
    here = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    sources = fingerprint([Path(m.__file__).parent for m in (optimal, plant_fmu, reservoir)],
                          extra=f"{_VERSION} {here}")
    return hashlib.sha256(json.dumps({"scenario": scenario.to_json(), "options": options,
                                      "numpy": np.__version__, "scipy": scipy.__version__,
                                      "sources": sources}, sort_keys=True,
                                     default=str).encode()).hexdigest()


@dataclass
class _Problem:
    setup: object
    spin: object
    model: ReservoirModel
    D_rows: np.ndarray
    groups: tuple
    problem: object


def _problem(scenario: Scenario, setup) -> _Problem:
    """The scenario's plant as the optimiser's problem, from its spin-up (one BLAS thread
    is the caller's)."""
    from .simulation import _spin_up
    spin = _spin_up(setup, "inprocess", None, None)
    model = ReservoirModel(setup.plant_params, setup.geometry)
    D_rows = demand_rows_of(scenario, setup)
    groups = demand_groups(setup.W)
    return _Problem(setup, spin, model, D_rows, groups,
                    problem_for(model, spin.state, D_rows, setup.step, setup.t0, groups))


def lower_bound(scenario: Scenario, budget_s: float = 15.0) -> dict:
    """The best certified lower bound for the scenario's own plant within its pressure
    limits (plant.u_lower, plant.u_upper), with no optimum: the demand dual, then the
    boxed dual for ``budget_s`` (any multipliers give a valid bound, so a short budget
    gives a weaker one, never a wrong one)."""
    from .simulation import _blas
    setup = prepare(scenario)
    check_can_optimise(scenario, setup)
    p = setup.plant_params
    with _blas(1):
        problem = _problem(scenario, setup).problem
        demand, _ = bounds.demand_bound(problem)
        limited, _ = bounds.pressure_bound(problem, p.u_lower, p.u_upper, budget_s=budget_s)
    best = max(demand, limited, key=lambda b: b.value)
    return {"value": best.value, "kind": "demand" if best is demand else "pressure",
            "covers": best.covers, "demand": demand.value, "pressure": limited.value}


def optimal_operation(scenario: Scenario, q_max: float | None = None, block_steps: int = 30,
                      pressure_limits: bool = True, budget_s: float = 600.0,
                      cache_dir: Path | None = None, say=None, announce=None,
                      start_schedule: np.ndarray | None = None) -> Operation:
    """Bound, optimum and replay for ``scenario`` (see the module docstring). ``say``: a
    callable for progress lines; ``announce``: called once before the work when there is
    no cached result; ``cache_dir``: where results are kept (None: nowhere);
    ``start_schedule``: a (K, n) schedule that meets the demand, to start the optimiser
    from (another plant's optimum, say) instead of the coarse problem's."""
    say = say or (lambda text: None)
    setup = prepare(scenario)
    check_can_optimise(scenario, setup, q_max)
    p = setup.plant_params
    limits = (p.u_lower, p.u_upper) if pressure_limits else None
    options = dict(q_max=q_max, block_steps=block_steps, limits=limits, budget_s=budget_s)
    key = _key(scenario, options) if cache_dir is not None else None
    if key is not None:
        try:
            return Operation.read(Path(cache_dir) / f"optimal-{key}")
        except (OSError, ValueError, KeyError):
            pass
    if announce:
        announce()
    from ..optimal.schedule import Blocks
    from .simulation import _blas
    wall = time.perf_counter()
    with _blas(1):  # one BLAS thread: small products, and threads only contend here
        built = _problem(scenario, setup)
        spin, model, D_rows, groups, problem = (built.spin, built.model, built.D_rows,
                                                built.groups, built.problem)
        D = D_rows.sum(axis=1)  # demand_of
        say("lower bound ...")
        demand, _ = bounds.demand_bound(problem)
        found = [dict(kind="demand", value=demand.value, covers=demand.covers,
                      dual_gap=demand.primal - demand.value, residual_Pa=demand.residual)]
        if limits:
            limited, _ = bounds.pressure_bound(problem, *limits, budget_s=budget_s / 6)
            found.append(dict(kind="pressure", value=limited.value, covers=limited.covers,
                              residual_Pa=limited.residual))
        say(f"optimal schedule (budget {budget_s:g} s) ...")
        x0 = coarse = None
        if start_schedule is not None:  # near the limits already, like the coarse start
            blocks = Blocks(problem, block_steps)
            x0 = np.asarray(start_schedule, float)[blocks.starts] - blocks.base[blocks.starts]
            if q_max is not None:
                x0 = blocks.project(x0, *blocks.box(q_max))
        elif problem.n_steps >= 2 * block_steps:
            coarse = coarse_problem(model, spin.state, D_rows, setup.step, block_steps, groups)
        best = optimise(problem, block_steps, q_max, limits, budget_s, x0=x0, coarse=coarse,
                        weight=1e2 if x0 is not None else 1.0)
        if q_max is not None:
            lin = bounds.linearised(problem, best.events, best.Q, best.grad, q_max)
            found.append(dict(kind="linearised", value=lin.value, covers=lin.covers))
        if q_max is not None and limits:
            L, grad_L = bounds.lagrangian(problem, best.Q, best.multipliers, limits)
            lag = bounds.linearised(problem, L, best.Q, grad_L, q_max, block_steps,
                                    f" and {limits[0] / MPA:g} <= u <= {limits[1] / MPA:g} MPa")
            found.append(dict(kind="lagrangian", value=lag.value, covers=lag.covers))
        say("replay through the plant model ...")
        trajectories, replayed = replay(model, spin.state, best.Q, setup.step)
        replayed += problem.events0  # E counts from the plant's clock, like the optimum
    lower = max(found, key=lambda b: b["value"])
    summary = dict(
        scenario=scenario.name, steps=problem.n_steps, step_s=setup.step,
        block_steps=block_steps, q_max_m3_per_s=q_max,
        pressure_limits_MPa=[limits[0] / MPA, limits[1] / MPA] if limits else None,
        bound=lower["value"], bound_kind=lower["kind"], bound_covers=lower["covers"],
        bounds=found, optimum=best.events, gap_relative=(best.events - lower["value"])
        / lower["value"], optimum_replayed=replayed,
        replay_agreement_relative=abs(replayed - best.events) / best.events,
        u_min_MPa=best.u_min / MPA, u_max_MPa=best.u_max / MPA,
        u_lower_MPa=p.u_lower / MPA, u_upper_MPa=p.u_upper / MPA,
        physical=bool(best.u_min >= p.u_lower - LIMIT_TOLERANCE
                      and best.u_max <= p.u_upper + LIMIT_TOLERANCE),
        pressure_violation_MPa=None if limits is None else best.violation_MPa,
        well_rate_max_m3_per_s=float(np.abs(best.Q).max()),
        demand_rows=len(groups),
        # the worst row's |sum_(i in S_r) Q_i - D_r|, relative to the largest row demand
        # (one row: Q summed whole, as its copy Q[:, g] may round its sum otherwise)
        demand_residual_max_relative=max(
            float(np.max(np.abs((best.Q if len(groups) == 1 else best.Q[:, g]).sum(axis=1)
                                - D_rows[:, r]))) for r, g in enumerate(groups))
        / max(np.abs(D_rows).max(), 1e-300),
        iterations=best.iterations, evaluations=best.evaluations,
        stopped_by_budget=best.stopped_by_budget, budget_s=budget_s,
        wall_time_s=time.perf_counter() - wall)
    t = setup.step * np.arange(problem.n_steps)
    n = problem.n_wells
    schedule = Table(["time"] + [f"Q[{i + 1}]" for i in range(n)], ["s"] + ["m3/s"] * n,
                     np.column_stack([t, best.Q]))
    result = Operation(summary, schedule, trajectories)
    if key is not None:
        try:
            result.write(Path(cache_dir) / f"optimal-{key}")
        except OSError:
            pass  # a cache that cannot be kept is slower, not wrong
    return result


def replay(model: ReservoirModel, state, Q: np.ndarray, H: float) -> tuple[Table, float]:
    """The plant model stepped under Q from ``state``: its outputs at every step (time
    since the start) and the events counted over the schedule."""
    model.state = state
    names = model.output_names()
    rows = np.empty((Q.shape[0] + 1, len(names) + 1))
    rows[0] = [0.0, *model.outputs()]
    for k in range(Q.shape[0]):
        if not model.step(Q[k], H):
            raise FloatingPointError(f"the plant gives non-finite values at step {k + 1}")
        rows[k + 1, 0] = (k + 1) * H
        rows[k + 1, 1:] = model.last_outputs
    events = float(rows[-1, 1 + names.index("events")] - rows[0, 1 + names.index("events")])
    from plant_fmu.fmu import plant_table
    units = {v.name: v.unit for v in plant_table(model.geometry).rows}
    return Table(["time"] + names, ["s"] + [units.get(nm, "") for nm in names], rows), events


def _events(x: float) -> str:
    return f"{x:.1f}" if abs(x) >= 100 else f"{x:.4g}"


def report_lines(s: dict) -> list[str]:
    """The command line's printout of optimum.json."""
    limits = []
    if s["q_max_m3_per_s"] is not None:
        limits.append(f"|Q_i| <= {s['q_max_m3_per_s']:g} m3/s")
    if s["pressure_limits_MPa"]:
        lo, hi = s["pressure_limits_MPa"]
        limits.append(f"{lo:g} <= u <= {hi:g} MPa")
    rows = s.get("demand_rows", 1)
    demand = "sum_i Q_i = D" if rows == 1 else f"W Q = D ({rows} rows)"
    lines = [f"{s['scenario']}: {s['steps']} steps of {s['step_s'] / 86400:g} d, {demand} "
             f"at every step, {s['block_steps']}-step blocks"
             + (", " + ", ".join(limits) if limits else ", no other limit")]
    for b in s["bounds"]:
        lines.append(f"  lower bound ({b['kind']}): {_events(b['value'])} events, for "
                     f"{b['covers']}")
    lines.append(f"  optimal schedule: {_events(s['optimum'])} events (replayed through the "
                 f"plant model: {_events(s['optimum_replayed'])}, relative difference "
                 f"{s['replay_agreement_relative']:.1g})")
    lines.append(f"  gap to the bound: {100 * s['gap_relative']:.2g} % "
                 f"({s['optimum'] - s['bound']:.2g} events)")
    where = ""
    if s["pressure_violation_MPa"] is not None:
        where = (f"; outside the limits by {s['pressure_violation_MPa']:.2g} MPa at most"
                 if s["pressure_violation_MPa"] > 1e-3 else "; within the limits")
    lines.append(f"  u from {s['u_min_MPa']:.2f} to {s['u_max_MPa']:.2f} MPa{where}; largest "
                 f"|Q| {s['well_rate_max_m3_per_s']:.3g} m3/s; {s['evaluations']} evaluations "
                 f"in {s['wall_time_s']:.0f} s" + (" (stopped by the budget)"
                                                   if s["stopped_by_budget"] else ""))
    if not s["physical"]:
        lines.append(f"  NOT PHYSICAL: u leaves [{s['u_lower_MPa']:g}, {s['u_upper_MPa']:g}] MPa "
                     f"(plant.u_lower, plant.u_upper); the events of such a schedule are not "
                     f"a result" + (" (--no-pressure-limits)" if not s["pressure_limits_MPa"]
                                    else ""))
    return lines
