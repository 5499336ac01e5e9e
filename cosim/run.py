"""``cosim run``: a scenario end to end through both FMUs, or in-process for comparison.

Writes into the output folder:
  * ``results.csv``: every ``record_every``-th communication point (:mod:`cosim.results`);
  * ``baseline.csv``: the uncontrolled plant over the same grid (:mod:`cosim.spinup`);
  * ``summary.json``: the acceptance metrics (:mod:`cosim.metrics`) and the run's facts;
  * the plots (:mod:`cosim.plots`).
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from controller_fmu.build import build_controller_fmu
from fmi_facade.build import fmu_geometry
from plant_fmu.build import build_plant_fmu
from reservoir.geometry import DEFAULT_GEOMETRY
from reservoir.regions import output_regions
from reservoir.units import SECONDS_PER_YEAR

from . import checkpoint, closed_loop
from .fmu_instance import FmuInstance
from .inprocess import run_inprocess
from .master import Master
from .metrics import LoopMetrics
from .results import CsvWriter, Trace, atomic_write, read_results
from .scenario import Scenario, scenario_from_json
from .spinup import BASELINE_COLUMNS, BASELINE_UNITS, spin_up_fmu, spin_up_pure


def _builders() -> dict:
    from signals_fmu.build import build_signals_fmu
    return {"ReservoirPlant": build_plant_fmu, "SuperTwistingController": build_controller_fmu,
            "ScenarioSignals": build_signals_fmu}


def build_fmus(fmu_dir: Path, force: bool = False) -> tuple[Path, Path]:
    return build_plant_fmu(fmu_dir, force=force), build_controller_fmu(fmu_dir, force=force)


def locate_fmus(fmu_dir: Path, build: bool = True, names=("ReservoirPlant",
                                                          "SuperTwistingController")):
    """The FMUs ``names`` in ``fmu_dir``, (re)built when stale unless ``build`` is False;
    each must carry the geometry this installation uses."""
    if build:
        builders = _builders()
        paths = tuple(builders[n](fmu_dir) for n in names)
    else:
        paths = tuple(Path(fmu_dir) / f"{n}.fmu" for n in names)
        for p in paths:
            if not p.is_file():
                raise FileNotFoundError(f"{p}: no such FMU (run 'cosim build --out "
                                        f"{fmu_dir}')")
    installed = output_regions().digest
    for p in paths:
        built_for = fmu_geometry(p)
        if built_for != installed:
            raise ValueError(f"{p}: built for geometry sha256 {str(built_for)[:12]}, not the "
                             f"installed {DEFAULT_GEOMETRY.name} (sha256 {installed[:12]}); "
                             f"rebuild it with 'cosim build --out {Path(p).parent}'")
    return paths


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


def run_closed_loop(scenario: Scenario, fmu_dir: Path | None, out_dir: Path | None,
                    progress=None, engine: str = "fmu", listeners=(),
                    checkpoint_every: float | None = None, resume: tuple | None = None,
                    build: bool = True) -> dict:
    """Run through the FMUs (``engine="fmu"``) or the pure classes (``"inprocess"``).
    Returns the summary; writes the files when ``out_dir`` is given. ``listeners`` get
    every chunk of rows (see :class:`cosim.results.Trace`) and the columns.
    ``checkpoint_every`` [s of simulated time] writes checkpoints (:mod:`cosim.checkpoint`);
    ``resume`` is a loaded checkpoint to continue from (see :func:`resume_run`)."""
    if resume and engine != "fmu":
        raise ValueError("only FMU runs are checkpointed and resumed")
    setup = closed_loop.prepare(scenario)
    regions = output_regions()
    m_u = regions.m - 1
    wall = time.perf_counter()
    if engine == "fmu":
        plant_fmu, controller_fmu = locate_fmus(fmu_dir, build)
    if resume:
        meta, states, arrays = resume
        outputs_t0, spin_wall = arrays["outputs_t0"], meta["spin_wall"]
        baseline = read_results(out_dir / "baseline.csv")[2]
    else:
        spin = spin_up_fmu(plant_fmu, setup) if engine == "fmu" else spin_up_pure(setup)
        outputs_t0, baseline, spin_wall = spin.outputs_t0, spin.baseline, \
            time.perf_counter() - wall
        if out_dir:
            write_baseline(out_dir, baseline)
    start = closed_loop.start_conditions(setup, outputs_t0[:m_u], outputs_t0[-3])
    external = closed_loop.external_samples(setup, start)
    external_names = closed_loop.external_inputs(m_u)
    first = meta["k"] if resume else 0
    saving = bool(checkpoint_every and out_dir and engine == "fmu")

    def trace_for(columns, units):
        writer = CsvWriter(out_dir / "results.csv", columns, units,
                           meta["csv_bytes"] if resume else None) if out_dir else None
        metrics = _metrics(setup, columns)
        if resume:
            metrics.set_state(meta["metrics"], arrays)
        trace = Trace(columns, scenario.record_every, writer, [metrics],
                      index=first + 1 if resume else 0)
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
                parameters = {"plant": setup.plant_overrides,
                              "controller": setup.controller_overrides}
                if resume:
                    master.restore(setup.t0, setup.t_end, parameters, states)
                else:
                    master.initialize(setup.t0, setup.t_end, parameters, external[0],
                                      {"plant": spin.state} if spin.state else None)

                def save(k: int) -> None:
                    trace.flush(final=False)
                    acc, rows = metrics.get_state()
                    checkpoint.save(out_dir, {"k": k, "csv_bytes": writer.sync(),
                                              "metrics": acc, "spin_wall": spin_wall},
                                    master.states(), {**rows, "outputs_t0": outputs_t0})
                every = max(1, round(checkpoint_every / setup.step)) if saving else 0
                steps_wall = time.perf_counter()
                master.run(setup.t0, setup.step, setup.n_steps, external, trace, progress,
                           first=first, checkpoint=(every, save) if saving else None)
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
        if writer:  # a checkpointed run keeps its partial results for cosim resume
            writer.close(complete=False, keep_partial=saving)
        raise
    loop_wall = time.perf_counter() - loop_wall
    summary = _summary(setup, metrics, baseline, engine, loop_wall, spin_wall, start.storage)
    summary["wall_time_steps_s"] = steps_wall
    if out_dir:
        writer.close(complete=True)
        checkpoint.remove(out_dir)
        atomic_write(out_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def start_checkpointed(scenario: Scenario, out_dir: Path, fmu_dir: Path,
                       checkpoint_every: float, build: bool = True) -> None:
    """Record the run in ``out_dir`` (the whole scenario, the FMUs and their digests) so
    that ``cosim resume`` can continue it, or start it again if no checkpoint exists."""
    fmus = [str(p) for p in locate_fmus(fmu_dir, build)]
    checkpoint.write_run(out_dir, {"scenario": scenario.to_json(), "fmu_dir": str(fmu_dir),
                                   "fmu_sha256": [_sha256(p) for p in fmus],
                                   "checkpoint_every_s": checkpoint_every})
    checkpoint.remove(out_dir)


def resume_run(out_dir: Path, progress=None) -> dict:
    """Continue the run recorded in ``out_dir`` from its last checkpoint (or from its
    start if it has none yet)."""
    out_dir = Path(out_dir)
    run = checkpoint.read_run(out_dir)
    if (out_dir / "results.csv").exists() and not (out_dir / "results.csv.partial").exists():
        raise checkpoint.CheckpointError(f"{out_dir}: the run is already complete")
    try:
        scenario = scenario_from_json(run["scenario"])
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"{out_dir / checkpoint.RUN}: no readable scenario "
                                         f"({exc})") from None
    fmu_dir = Path(run["fmu_dir"])
    now = [_sha256(p) for p in locate_fmus(fmu_dir, build=False)]
    if now != run["fmu_sha256"]:
        raise checkpoint.CheckpointError(f"{out_dir / checkpoint.RUN}: the FMUs in {fmu_dir} "
                                         f"changed since the run started; resume with the "
                                         f"FMUs it started with")
    loaded = checkpoint.load(out_dir)
    if loaded is not None and not (out_dir / "results.csv.partial").exists():
        raise checkpoint.CheckpointError(f"{out_dir}: results.csv.partial is missing")
    return run_closed_loop(scenario, fmu_dir, out_dir, progress,
                           checkpoint_every=run["checkpoint_every_s"], resume=loaded,
                           build=False)


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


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


def _summary(setup, metrics: LoopMetrics, baseline, engine: str, loop_wall: float,
             spin_wall: float, storage: float) -> dict:
    s = setup.scenario
    duration = setup.n_steps * s.step
    R_star = setup.plant_params.background_rate
    base = baseline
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
