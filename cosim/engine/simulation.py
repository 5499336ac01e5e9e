"""``cosim.simulate()``: a scenario in, a :class:`~cosim.results.result.Result` out.

    import cosim
    r = cosim.simulate("scenario-1", set={"plant.compressibility": 1.2 * 5.7e-10})
    print(r.summary["events"], r["plant.y_u[1]"][-1])

Keyword arguments, after FMPy's ``simulate_fmu``:
  * ``scenario``: a built-in name (``cosim list``), a TOML file or a :class:`Scenario`;
  * ``engine``: ``"fmu"`` (the two FMUs through the fmpy master) or ``"inprocess"``
    (the same pure classes with no FMI in between: the reference the FMUs are tested
    against);
  * ``step``, ``stop`` [s or a duration string such as ``"6h"``, ``"5y"``], ``ordering``,
    ``record_every``: the scenario's fields, overridden;
  * ``set``: FMU parameters, ``{"plant.diffusivity": 0.01, "controller.l": -0.5}``, an
    array as a list (``{"controller.K1": [0.02] * 6}``);
  * ``outputs``: the recorded columns, names or glob patterns (:mod:`cosim.results.outputs`);
  * ``observers``: :mod:`cosim.results.observers` objects that see every row (the one extension
    point: progress, files, checkpoints, your own metrics);
  * ``cache``: a :class:`cosim.engine.cache.SpinUpCache` that keeps spin-ups and baselines;
  * ``fmus``, ``build``: the FMU folder (default: a per-user cache folder,
    :func:`cosim.engine.fmus.default_fmu_dir`) and whether stale FMUs are rebuilt there;
  * ``record=False`` keeps no rows in the result (only the summary): for long runs
    whose rows the observers already take;
  * ``baseline=False`` skips the uncontrolled run beside a closed loop (a third of a
    sample's time in a sweep, which uses none of it): the result then has no baseline
    and the summary's ``events_uncontrolled`` is None;
  * ``fmi_log``: a file that gets every FMI call with its arguments and status, and
    every message the FMUs log (:mod:`cosim.engine.fmi_log`);
  * ``blas_threads``: the BLAS threads (numpy's OpenBLAS) during the run, restored after
    it; 1 by default, because the plant's small matrix products get slower, not faster,
    with a second thread on a busy machine (a 252 x 252 product took 15 us with two
    threads and 7 us with one here, with another process on the other core). ``None``
    leaves them as they are.

It writes no result files: what to keep is the caller's choice (``Result.save``, or a
:class:`cosim.results.observers.CsvObserver` that streams the rows). The only files it touches
are the FMUs it builds, the cache it is given and the FMI log it is asked for.
"""

# Over 300 lines, for a reason: simulate() is one run of any kind: the scenario's options,
# the closed loop through the FMUs or in process, its spin-up, the summary and the result;
# the kinds that differ live in open_loop.py and inprocess.py.

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reservoir.production import OBSERVED_EVENTS, WINDOW, history_steps, load_production
from reservoir.regions import output_regions
from reservoir.units import SECONDS_PER_YEAR

from . import closed_loop, foreign
from .connections import Connection
from ..scenarios.durations import parse_duration
from ..results.event_map import EventMap, geometry_bytes
from .event_blob import from_blob
from .fmi_log import fmi_calls_to
from .fmu_instance import FmuInstance
from .fmus import CLOSED_LOOP, locate_fmus
from .inprocess import inprocess_columns, run_inprocess
from .master import Grid, Master
from ..messages import log
from ..results.metrics import LoopMetrics, PressureLimits
from ..results.observers import Dispatch, Observer, ProgressObserver, Recorder, RunInfo
from ..results.outputs import recorded
from .provenance import provenance
from ..results.result import Result
from ..scenarios.scenario import Scenario, ScenarioError
from ..scenarios.reader import load_scenario
from .spinup import (
    SpinUp,
    background,
    fed_before_each_step,
    plant_alone,
    restart_seismicity,
    run_plant_alone,
    spin_up_fmu,
    spin_up_pure,
)
from ..results.table import Table

ENGINES = ("fmu", "inprocess")


def simulate(scenario: str | Path | Scenario = "scenario-1", *, engine: str = "fmu",
             step: float | str | None = None, stop: float | str | None = None,
             ordering: str | None = None, record_every: int | None = None,
             set: dict | None = None, observers=(), cache=None,
             fmus: str | Path | None = None, build: bool = True, record: bool = True,
             blas_threads: int | None = 1, progress=False, outputs=None,
             fmi_log: str | Path | None = None, baseline: bool = True) -> Result:
    """``progress``: True for a bar on stderr, or a callable ``(done, total)`` called
    about 200 times over the run."""
    with fmi_calls_to(fmi_log):
        return _simulate(scenario, engine, step, stop, ordering, record_every, set,
                         observers, cache, fmus, build, record, blas_threads, progress,
                         outputs, baseline)


def _simulate(scenario, engine, step, stop, ordering, record_every, set, observers, cache,
              fmus, build, record, blas_threads, progress, outputs, baseline) -> Result:
    s = scenario_with(scenario, step=step, stop=stop, ordering=ordering,
                      record_every=record_every, set=set, outputs=outputs)
    if progress:
        from .progress import Progress
        bar = progress if callable(progress) else Progress(s.name, True)
        observers = [*observers, ProgressObserver(bar)]
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if s.kind == "history":
        if engine != "fmu":
            raise ValueError("the history scenario runs through the plant FMU only "
                             "(engine='fmu'); plant_fmu.uncontrolled.run_history is its "
                             "pure-model twin")
        return run_history(s, fmus, observers, build, blas_threads)
    if s.kind == "open-loop":
        if engine != "fmu":
            raise ValueError("an open-loop scenario runs through the plant FMU only "
                             "(engine='fmu'); cosim.engine.optimise.replay is its pure-model twin")
        from .open_loop import run_open_loop
        with _blas(blas_threads):
            return run_open_loop(s, fmus, observers, cache, build, record)
    return run_closed_loop(s, engine=engine, fmus=fmus, observers=observers, cache=cache,
                           build=build, record=record, blas_threads=blas_threads,
                           baseline=baseline)


def scenario_with(scenario, step=None, stop=None, ordering=None, record_every=None,
                  set=None, outputs=None) -> Scenario:
    """The scenario with the keyword overrides applied and checked."""
    s = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    seconds = lambda v, what: parse_duration(v, what) if isinstance(v, str) else \
        (None if v is None else float(v))
    overrides: dict[str, dict] = {}
    for key, value in (set or {}).items():
        section, dot, name = str(key).partition(".")
        if section not in ("plant", "controller") or not dot or not name:
            raise ScenarioError(f"set: {key!r}: expected 'plant.NAME' or 'controller.NAME'")
        overrides.setdefault(section, {})[name] = value
    ordering = {"gs": "gauss-seidel"}.get(ordering, ordering)
    return s.with_options(step=seconds(step, "step"), duration=seconds(stop, "stop"),
                          ordering=ordering, record_every=record_every,
                          overrides=overrides or None, origin="set=", outputs=outputs)


# ----- the closed loop -----------------------------------------------------------------------

@dataclass
class Resume:
    """Where a checkpointed run continues (:mod:`cosim.engine.checkpoint`)."""

    k: int
    states: dict[str, bytes]
    metrics: tuple[dict, dict]  # accumulators, first and last rows
    outputs_t0: dict[str, float]
    spin_wall: float
    baseline: Table


def run_closed_loop(scenario: Scenario, engine: str = "fmu", fmus=None, observers=(),
                    cache=None, build: bool = True, resume: Resume | None = None,
                    record: bool = True, blas_threads: int | None = 1,
                    baseline: bool = True) -> Result:
    with _blas(blas_threads):
        return _closed_loop(scenario, engine, fmus, observers, cache, build, resume, record,
                            baseline)


def _blas(threads: int | None):
    """BLAS pinned to ``threads`` for a run (see :func:`simulate`)."""
    if threads is None:
        return contextlib.nullcontext()
    from threadpoolctl import threadpool_limits
    return threadpool_limits(limits=threads, user_api="blas")


def _closed_loop(scenario, engine, fmus, observers, cache, build, resume, record,
                 baseline) -> Result:
    if resume and engine != "fmu":
        raise ValueError("only FMU runs are checkpointed and resumed")
    setup = closed_loop.prepare(scenario)
    regions = setup.regions
    m_u = regions.m - 1
    check_outputs(setup)
    wall = time.perf_counter()
    plant_path = controller_path = None
    our_plant, our_controller = foreign.ours(scenario, "plant"), \
        foreign.ours(scenario, "controller")
    log.debug(f"{scenario.name}: {setup.n_steps} steps of {setup.step:g} s from t0 = "
              f"{setup.t0:.6g} s, engine {engine}, ordering {scenario.ordering}")
    if engine == "fmu":
        plant_path, controller_path = _loop_fmus(setup, fmus, build)
        log.debug(f"FMUs: plant {plant_path}, controller {controller_path}")
    elif scenario.fmus:
        raise ValueError("the in-process engine runs our models only: a scenario with "
                         "[fmus] runs through the FMUs (engine='fmu')")
    if resume is not None:
        spin = SpinUp(resume.outputs_t0, None, resume.baseline, resume.spin_wall)
    elif our_plant:
        spin = _spin_up(setup, engine, plant_path, cache, baseline)
    else:
        spin = foreign_start(plant_path, setup)
    start = closed_loop.start_conditions(setup, spin.y_u0(), spin.outputs_t0["u_mean"])
    schedule = None
    if scenario.feedforward.on:
        from .feedforward import schedule_of
        schedule = schedule_of(scenario)
    external = closed_loop.external_samples(setup, start, schedule)
    n_ff = closed_loop.feedforward_wells(setup)
    p = setup.controller_params
    pp = setup.plant_params
    metrics = LoopMetrics(m_u, regions.n, setup.n_r, setup.W, p["gamma10"], p["R0star"],
                          scenario.transient, scenario.step, setup.n_steps * scenario.step,
                          _event_region_names(setup.geometry) if our_plant else (),
                          PressureLimits(pp.u_lower, pp.u_upper, regions.total_area)
                          if our_plant else None)
    if resume:
        metrics.set_state(*resume.metrics)
    recorder = Recorder(scenario.record_every if record else 0)
    every = [metrics, recorder, *observers]

    def checkpoint_state():
        acc, rows = metrics.get_state()
        return {"metrics": acc, "outputs_t0": spin.outputs_t0, "spin_wall": spin.wall_s}, rows

    first = resume.k if resume else 0
    grid = Grid.uniform(setup.t0, setup.step, setup.n_steps)
    loop_wall = time.perf_counter()
    if engine == "fmu":
        with FmuInstance(plant_path, "plant") as plant, \
                FmuInstance(controller_path, "controller") as controller:
            instances = {"plant": plant, "controller": controller}
            names = foreign.Names.of(scenario)
            inputs = closed_loop.external_inputs(m_u, n_ff)
            fed = _fed_inputs(inputs, setup.n_r, names, controller)
            external = external[:, fed]
            master = Master(instances, [Connection(names.theirs(c.source),
                                                   names.theirs(c.target))
                                        for c in closed_loop.connections(m_u, regions.n)],
                            [names.theirs(inputs[k]) for k in fed], scenario.ordering)
            columns, units = [names.column(c) for c in master.columns], master.units
            dispatch = _dispatch(every, columns, units, setup, first, checkpoint_state,
                                 spin.baseline)
            parameters = {"plant": setup.plant_overrides,
                          "controller": setup.controller_overrides}

            def run():
                if resume:
                    master.restore(setup.t0, setup.t_end, parameters, resume.states)
                else:
                    master.initialize(setup.t0, setup.t_end, parameters, external[0],
                                      {"plant": spin.state} if spin.state else None)
                master.simulate(grid, external, dispatch, first)
                if our_plant:  # a plant not ours keeps no map
                    end_state.append(plant.get_state_bytes())
            end_state: list[bytes] = []
            steps_wall = _observed(dispatch, run)
        events_map = from_blob(end_state[0], scenario.geometry, setup.plant_params.refinement,
                               _clock_start(setup), setup.t_end) if end_state else None
    else:
        columns, units = inprocess_columns(closed_loop.external_inputs(m_u, n_ff), setup)
        dispatch = _dispatch(every, columns, units, setup, first, checkpoint_state,
                             spin.baseline)
        plant: list = []
        steps_wall = _observed(dispatch, lambda: run_inprocess(setup, spin, external, dispatch,
                                                               on_model=plant.append))
        events_map = EventMap(_node_events(plant[0].state), geometry_bytes(scenario.geometry),
                              setup.plant_params.refinement, _clock_start(setup),
                              setup.t_end)
    loop_wall = time.perf_counter() - loop_wall
    summary = _summary(setup, metrics, spin, engine, start.storage)
    if engine == "fmu":  # what a checkpoint's run.json records of them, too
        summary["fmus"] = _identities(setup, plant_path, controller_path)
    if scenario.fmus:
        summary.update(foreign.summary_notes(
            scenario, our_plant, setup.scenario.pressure.target != scenario.pressure.target))
    if schedule is not None:
        from .open_loop import design_figures
        summary["feedforward_design"] = design_figures(schedule.summary)
    summary.update(wall_time_loop_s=loop_wall, wall_time_steps_s=steps_wall,
                   wall_time_spin_up_s=spin.wall_s, wall_time_s=time.perf_counter() - wall)
    log.debug(f"{scenario.name}: spin-up {spin.wall_s:.2f} s, loop {loop_wall:.2f} s (steps "
              f"{steps_wall:.2f} s), in all {summary['wall_time_s']:.2f} s")
    run = dispatch.run
    return Result(Table(run.recorded_columns, run.recorded_units, recorder.rows()), summary,
                  scenario, spin.baseline, events_map)


def check_outputs(setup) -> None:
    """A closed loop of our FMUs: its ``outputs`` patterns against its columns, known
    before any work (those of an FMU not ours only once it is loaded)."""
    s = setup.scenario
    if s.outputs and not s.fmus:
        external = closed_loop.external_inputs(setup.regions.m - 1,
                                               closed_loop.feedforward_wells(setup))
        recorded(inprocess_columns(external, setup)[0], s.outputs, setup.n_r)


def check_fmus_not_ours(setup) -> None:
    """The ports of the FMUs a scenario names in place of ours
    (:mod:`cosim.engine.foreign`), against their modelDescriptions: before any work, ours
    built or not."""
    s = setup.scenario
    if not s.fmus:
        return
    from fmpy import read_model_description
    descriptions = {}
    for inst in foreign.INSTANCES:
        if inst in s.fmus:
            try:
                descriptions[inst] = read_model_description(s.fmus[inst])
            except Exception as exc:  # fmpy raises several kinds for a file no FMU
                raise ScenarioError(f"{s.source}: fmus.{inst}: {s.fmus[inst]} is not an FMU "
                                    f"({exc})") from None
    foreign.check_ports(s, descriptions, setup.regions.m - 1, setup.regions.n, setup.n_r,
                        closed_loop.feedforward_wells(setup))


def _loop_fmus(setup, fmu_dir, build: bool) -> tuple[Path, Path]:
    """The plant's and the controller's FMU: ours (built when stale) unless the scenario
    names another (whose ports are checked first)."""
    s = setup.scenario
    check_fmus_not_ours(setup)
    mine = [n for n, inst in zip(CLOSED_LOOP, foreign.INSTANCES) if foreign.ours(s, inst)]
    located = dict(zip(mine, locate_fmus(fmu_dir, build, names=tuple(mine),
                                         geometry=s.geometry))) if mine else {}
    paths = [Path(s.fmus[inst]) if inst in s.fmus else located[name]
             for name, inst in zip(CLOSED_LOOP, foreign.INSTANCES)]
    return paths[0], paths[1]


def _fed_inputs(external: list[str], n_r: int, names, controller) -> np.ndarray:
    """The indices of the scenario's inputs to feed: all for our controller; for another,
    the demand rows beyond the scenario's only where it has them (D[2] of a one-row
    scenario is 0 throughout)."""
    keep = []
    for k, e in enumerate(external):
        row = e.startswith("controller.D[") and int(e[len("controller.D["):-1]) > n_r
        if not row or names.theirs(e).partition(".")[2] in controller.variables:
            keep.append(k)
    return np.array(keep, dtype=np.intp)


def _identities(setup, plant_path: Path, controller_path: Path) -> dict:
    from .fmus import fmu_identity
    return {name: fmu_identity(path, name, setup.scenario.geometry)
            if foreign.ours(setup.scenario, inst) else foreign.file_identity(path)
            for name, inst, path in zip(CLOSED_LOOP, foreign.INSTANCES,
                                        (plant_path, controller_path))}


def foreign_start(plant_path: Path, setup) -> SpinUp:
    """A plant not ours at t0, from its own initial state: its outputs there (no spin-up,
    no baseline). u_mean, if it gives none, is the mean of its region pressures (what
    the initial-mean references use)."""
    wall = time.perf_counter()
    names = foreign.Names.of(setup.scenario)
    m_u = setup.regions.m - 1
    ports = [f"y_u[{i + 1}]" for i in range(m_u)] + ["y_R[1]"]
    with FmuInstance(plant_path, "plant-t0") as plant:
        plant.setup(setup.t0, setup.t_end)
        plant.set(setup.plant_overrides)
        plant.enter_initialization()
        plant.exit_initialization()
        values = plant.get([names.theirs(f"plant.{p}").partition(".")[2] for p in ports])
        u_mean = plant.get(["u_mean"])[0] if "u_mean" in plant.variables else \
            float(np.mean(values[:m_u]))
    outputs = dict(zip(ports, values.tolist()), u_mean=float(u_mean))
    return SpinUp(outputs, None, None, time.perf_counter() - wall)


def _clock_start(setup) -> float:
    """When the plant's seismicity clock started: t0, or with the history start the
    first production date the spin-up starts from."""
    if background(setup) or not setup.scenario.spin_up:
        return float(setup.t0)
    return float(setup.production.start)


def _node_events(state) -> np.ndarray:
    return np.zeros_like(state.u) if state.node_events is None else state.node_events.copy()


def _event_region_names(geometry: str) -> tuple[str, ...]:
    from reservoir.geometry import load_geometry
    return load_geometry(geometry).event_region_names


def _spin_up(setup, engine: str, plant_path: Path | None, cache, baseline=True) -> SpinUp:
    """The spin-up (and the baseline unless not ``baseline``): from ``cache`` if it has
    them, else run, and kept there if it is complete."""
    key = None
    if cache is not None:
        from .cache import spin_up_key
        key = spin_up_key(setup, engine, plant_path)
        hit = cache.get(key, setup.n_steps)
        log.debug(f"spin-up cache {'hit' if hit else 'miss'}: {cache.folder / key}.spinup")
        if hit is not None:
            return hit
    spin = spin_up_fmu(plant_path, setup, baseline) if engine == "fmu" else \
        spin_up_pure(setup, baseline)
    log.debug(f"spin-up ({engine}) to t0 = {setup.t0:.6g} s in {spin.wall_s:.2f} s")
    if cache is not None and baseline:
        cache.put(key, spin)
    return spin


def _dispatch(observers, columns, units, setup, first, checkpoint_state, baseline):
    return Dispatch(observers, RunInfo(columns, units, setup.t0, setup.n_steps, setup.step,
                                       first, checkpoint_state, baseline,
                                       recorded(columns, setup.scenario.outputs, setup.n_r)))


def _observed(dispatch: Dispatch, run) -> float:
    """Run with the observers started and ended, whatever happens; the wall time [s]."""
    dispatch.start()
    completed = False
    wall = time.perf_counter()
    try:
        run()
        completed = True
    finally:
        dispatch.end(completed)
    return time.perf_counter() - wall


def _summary(setup, metrics: LoopMetrics, spin: SpinUp, engine: str, storage: float) -> dict:
    s = setup.scenario
    duration = setup.n_steps * s.step
    R_star = setup.plant_params.background_rate
    out = {
        "kind": "closed-loop", "scenario": s.name, "source": s.source, "engine": engine,
        "ordering": s.ordering,
        "start_date": s.start_date.isoformat(), "start_time_s": float(setup.t0),
        "step_s": s.step, "steps": setup.n_steps, "duration_yr": duration / SECONDS_PER_YEAR,
        "record_every": s.record_every,
        "refinement": setup.plant_params.refinement if foreign.ours(s, "plant") else None,
        "demand_rows": setup.n_r, "seismicity_start": s.seismicity_start,
        "geometry": setup.geometry, "region_names": list(setup.regions.names),
        **provenance(s),
    }
    out.update(metrics.summary())
    # With no-flux boundaries beta h A d(u_mean)/dt = sum_j Q_j: what the demand alone
    # would do to the mean pressure, next to what the wells did (u_mean_end - start).
    out["u_mean_change_implied_by_demand_MPa"] = out["demand_volume_Mm3"] * 1e6 / storage / 1e6
    ours = foreign.ours(s, "plant")
    if not ours:  # our plant's storage and R*: nothing to do with another plant
        out["u_mean_change_implied_by_demand_MPa"] = None
    events = spin.baseline["baseline.events"] if spin.baseline is not None else None
    out.update({
        "events_uncontrolled": None if events is None else float(events[-1] - events[0]),
        "events_background": R_star * duration if ours else None,
        "background_rate_events_per_yr": R_star * SECONDS_PER_YEAR,
        "weights": setup.W.tolist(),
    })
    return out


# ----- the history -------------------------------------------------------------------------

class _Window(Observer):
    """Events at the ends of the catalogue's window (interpolated between the points)."""

    def on_start(self, run: RunInfo) -> None:
        self.t0, self.c_e = run.t0, run.column["plant.events"]
        self.c_u = run.column["plant.u_mean"]
        self.first = self.last = None
        self.at = {}

    def on_block(self, k0: int, block: np.ndarray) -> None:
        if self.first is None:
            self.first = block[0].copy()
        rows = block if self.last is None else np.vstack([self.last, block])
        t = rows[:, 0] + self.t0
        for bound in WINDOW:
            if t[0] <= bound <= t[-1]:
                self.at[bound] = float(np.interp(bound, t, rows[:, self.c_e]))
        self.last = block[-1].copy()

    def events(self) -> float | None:
        """The events over the whole window; None when the run does not cover it (a
        count over part of it compares with no observed number)."""
        ends = [self.at.get(b) for b in WINDOW]
        return None if None in ends else ends[1] - ends[0]


class _SeismicityClock(Observer):
    """Restarts the plant's seismicity at row ``k``: R = R* at every node, the events
    counted so far kept (so the window's count is a difference, as before)."""

    def __init__(self, k: int, background_rate: float):
        self.state_every, self.k, self.rate = k, k, background_rate

    def on_state(self, k: int, master) -> None:
        if k == self.k:
            restart_seismicity(master, self.rate, keep_events=True)


def _plant_rate(scenario: Scenario) -> float:
    return _plant_value(scenario, "background_rate")


def _plant_value(scenario: Scenario, name: str) -> float:
    """A plant parameter of the scenario, or its default."""
    from reservoir.parameters import PlantParameters
    return float(scenario.plant.get(name, getattr(PlantParameters(), name)))


def run_history(scenario: Scenario, fmus=None, observers=(), build: bool = True,
                blas_threads: int | None = 1) -> Result:
    """The plant FMU alone under the historical extraction, spread equally over the
    wells, from the scenario's start (the uncontrolled validation)."""
    with _blas(blas_threads):
        return _history(scenario, fmus, observers, build)


def _history(scenario: Scenario, fmus, observers, build: bool) -> Result:
    closed_loop.check_geometry(scenario)
    closed_loop.check_no_controller(scenario)
    production = load_production(scenario.production) if scenario.production \
        else load_production()
    (plant_path,) = locate_fmus(fmus, build, names=("ReservoirPlant",))
    t0 = scenario.start
    stop = t0 + scenario.n_steps * scenario.step
    wall = time.perf_counter()
    background = scenario.seismicity_start == "background" and t0 < WINDOW[0] < stop
    if background:  # the catalogue's clock: R = R* in Dec 1991, the pressure from t0
        t1, f1 = history_steps(production, scenario.step, WINDOW[0], output_regions().n,
                               start=t0)
        t2, f2 = history_steps(production, scenario.step, stop, output_regions().n,
                               start=WINDOW[0])
        t, fluxes = np.concatenate([t1, t2[1:]]), np.vstack([f1, f2])
    else:
        t, fluxes = history_steps(production, scenario.step, stop, output_regions().n,
                                  start=t0)
    window, recorder = _Window(), Recorder(scenario.record_every)
    limits = PressureLimits(_plant_value(scenario, "u_lower"), _plant_value(scenario, "u_upper"),
                            output_regions().total_area)
    clock = [_SeismicityClock(len(t1) - 1, _plant_rate(scenario))] if background else []
    with FmuInstance(plant_path, "plant") as plant:
        master = plant_alone(plant)
        master.initialize(t0, stop, {"plant": scenario.plant}, fed_before_each_step(fluxes)[0])
        run = run_plant_alone(master, t, fluxes, [window, recorder, limits, *clock, *observers],
                              recorded=recorded(master.columns, scenario.outputs, 0))
        events_map = from_blob(master.export_state()["plant"], None,
                               _plant_value(scenario, "refinement"),
                               WINDOW[0] if background else t0, float(t[-1]))
    summary = {
        "kind": "history", "scenario": scenario.name, "source": scenario.source,
        "start_date": scenario.start_date.isoformat(), "start_time_s": float(t0),
        "step_s": scenario.step, "steps": len(t) - 1, "record_every": scenario.record_every,
        "seismicity_start": scenario.seismicity_start,
        "seismicity_start_time_s": float(WINDOW[0]) if background else float(t0),
        **provenance(scenario),
        "events_dec1991_jan2023": window.events(), "events_observed": OBSERVED_EVENTS,
        "u_mean_start_MPa": float(window.first[window.c_u] / 1e6),
        "u_mean_end_MPa": float(window.last[window.c_u] / 1e6),
        **limits.summary(),
        "wall_time_s": time.perf_counter() - wall,
    }
    return Result(Table(run.recorded_columns, run.recorded_units, recorder.rows()), summary,
                  scenario, None, events_map)
