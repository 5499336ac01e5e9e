"""A run into an output folder, as ``cosim run`` and ``cosim resume`` do it: the library
call with a CSV-writing observer (and a checkpointing one), then the baseline and the
summary beside it.

Folder contents: ``results.csv`` (streamed as the run goes, every ``record_every``-th
point, formatted by a child process where the system can fork: :mod:`cosim.results.row_writer`),
``baseline.csv``, ``summary.json``; with checkpoints also ``run.json`` and
``checkpoint.bin`` (:mod:`cosim.engine.checkpoint`) until the run completes. results.csv gets its
name last, so a folder that has it is complete. One command writes into a folder at a
time (:mod:`cosim.engine.output_lock`). A run that fails removes its ``results.csv.partial``,
unless it wrote a checkpoint, which resumes from it.

A resume continues only the run the folder's files record, checked before it touches
any of them, with FMUs of the run's identity from the caller's own FMU folder (built
there if needed), never from the folder run.json names: a folder received from
elsewhere brings numbers (a scenario, FMU states, rows), never code.
"""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import checkpoint, closed_loop, output_lock
from .checkpoint import RUN, CheckpointError
from ..files import sha256_of
from .fmus import CLOSED_LOOP, default_fmu_dir, fmu_identities, locate_fmus, source_identity
from ..results.observers import CsvObserver
from ..results.result import Result
from ..scenarios.scenario import Scenario, ScenarioError, scenario_from_json
from ..scenarios.scenario import check_run_fields
from .simulation import Resume, run_closed_loop, simulate
from ..results.table import Table, rounded

#: the summary's entries that tell a resumed run from an uninterrupted one
RESUME_KEYS = ("resumed_at_step",)



def run_into(scenario: Scenario, out: Path, fmus: Path, build: bool = True, observers=(),
             checkpoint_every: float | None = None, cache=None) -> Result:
    out = Path(out)
    with _locked(out, create=True):
        return _run_into(scenario, out, fmus, build, observers, checkpoint_every, cache)


def _run_into(scenario, out, fmus, build, observers, checkpoint_every, cache) -> Result:
    csv = CsvObserver(out / "results.csv", scenario.record_every,
                      keep_partial=bool(checkpoint_every), background=True, publish=False,
                      calendar=(scenario.start_date, scenario.step))
    extra = []
    if checkpoint_every and scenario.fmus:
        raise ValueError(f"{scenario.source}: --checkpoint-every runs our FMUs only (a resume "
                         f"checks their identity); this scenario's [fmus] names others")
    if checkpoint_every:
        paths = locate_fmus(fmus, build, geometry=scenario.geometry)
        run = {"scenario": _with_its_weights(scenario).to_json(),
               "fmus": fmu_identities(paths, scenario.geometry),
               "production_sha256": _production_sha256(scenario),
               "checkpoint_every_s": checkpoint_every,
               "fmu_dir": str(fmus)}  # where the run took them; a resume never uses it
        checkpoint.remove(out)
        checkpoint.write_run(out, run)
        extra = [checkpoint.Checkpointer(out, checkpoint_every, csv, checkpoint.run_id(run))]
    with _cleaned_up(csv, out):
        result = simulate(scenario, fmus=fmus, build=build,
                          observers=[csv, *extra, *observers], cache=cache)
        result.save(out, results=False)
        csv.publish()  # last: a folder with results.csv has its summary (even after a SIGKILL)
    return result


def _with_its_weights(scenario: Scenario) -> Scenario:
    """The scenario with the W it runs with written in as given weights, for run.json: a
    resume then gives the FMUs and the summary this W instead of optimising it again in
    another process, where the search (a local one, see controller_fmu.weights) could
    end in another corner."""
    if scenario.kind != "closed-loop":
        return scenario
    W = closed_loop.prepare(scenario).W
    return replace(scenario, weights="given", weight_values=tuple(map(tuple, W.tolist())))


def resume(out: Path, observers=(), fmus: Path | None = None, build: bool = True) -> Result:
    """Continue the run recorded in ``out`` from its last checkpoint (or from its start
    if it has none yet), with the FMUs of the run's identity from ``fmus`` (default
    :func:`cosim.engine.fmus.default_fmu_dir`), rebuilt there when stale unless ``build`` is
    False; the whole run's rows are then read back from the folder."""
    out = Path(out)
    with _locked(out, create=False):
        return _resume(out, observers, Path(fmus) if fmus else default_fmu_dir(), build)


def _resume(out: Path, observers, fmu_dir: Path, build: bool) -> Result:
    run = checkpoint.read_run(out)
    if (out / "results.csv").exists() and not (out / "results.csv.partial").exists():
        raise CheckpointError(f"{out}: the run is already complete")
    recorded, scenario = _recorded_scenario(out, run)
    if run["production_sha256"] != _production_sha256(scenario):
        raise CheckpointError(f"{scenario.production}: changed since the run started "
                              f"({out / RUN})")
    every = run["checkpoint_every_s"]
    point = checkpoint.verified(out, run, scenario.n_steps, scenario.step,
                                scenario.record_every)
    _recorded_fmus(out, run, scenario, fmu_dir, build)
    if point is None:  # interrupted before its first checkpoint: start again
        return _run_into(recorded, out, fmu_dir, False, observers, every, None)
    meta = point.meta
    csv = CsvObserver(out / "results.csv", scenario.record_every, resume_at=meta["csv_bytes"],
                      keep_partial=True, background=True, publish=False,
                      calendar=(scenario.start_date, scenario.step))
    start = Resume(meta["k"], point.states, (meta["metrics"], point.arrays),
                   meta["outputs_t0"], meta["spin_wall"], Table.from_csv(out / "baseline.csv"))
    with _cleaned_up(csv, out):
        result = run_closed_loop(scenario, fmus=fmu_dir, build=False, resume=start,
                                 observers=[csv, checkpoint.Checkpointer(
                                     out, every, csv, run["run_id"], point.rows),
                                            *observers])
        # the summary as the run's own: its file, not run.json (errors named that)
        result.summary["source"] = recorded.source
        result.summary["resumed_at_step"] = meta["k"]
        table = _complete(csv, scenario, result)
        result.save(out, results=False)
        csv.publish()
    return Result(table, result.summary, None, result.baseline, result.events_map)


def _recorded_scenario(out: Path, run: dict) -> tuple[Scenario, Scenario]:
    """run.json's scenario as recorded, and as run by the resume: checked as a scenario
    file is, its errors naming run.json."""
    where = out / RUN
    try:
        scenario = scenario_from_json(run["scenario"])
    except KeyError as exc:
        raise CheckpointError(f"{where}: no readable scenario (no {exc.args[0]!r})") from None
    except (AttributeError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{where}: no readable scenario ({exc})") from None
    # every value comes from run.json now, whatever file or --set it came from first; the
    # overrides stay marked (the summary records them), their errors naming run.json
    checked = replace(scenario, source=str(where),
                      overridden=tuple((key, str(where)) for key, _ in scenario.overridden))
    try:
        if checked.kind != "closed-loop":
            raise ScenarioError(f"{where}: kind: only closed-loop runs are checkpointed")
        check_run_fields(checked, str(where))
        closed_loop.prepare(checked)
    except ScenarioError as exc:
        message = str(exc)
        raise CheckpointError(message if message.startswith(str(where)) else
                              f"{where}: {message}") from None
    except (ArithmeticError, AttributeError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{where}: the scenario: {exc}") from None
    return scenario, checked


def _recorded_fmus(out: Path, run: dict, scenario: Scenario, fmu_dir: Path,
                   build: bool) -> None:
    """The run's FMUs in ``fmu_dir``, built there if the installed sources are the run's;
    refused unless their identity is the one run.json records."""
    recorded, geometry = run["fmus"], scenario.geometry
    ours = recorded == {n: source_identity(n, geometry) for n in CLOSED_LOOP}
    try:
        paths = locate_fmus(fmu_dir, build and ours, geometry=geometry)
    except FileNotFoundError:
        if ours:
            raise
        paths = None  # the sources changed since: no FMU of the run's identity here
    if paths is None or fmu_identities(paths, geometry) != recorded:
        raise CheckpointError(f"{out / RUN}: the FMUs in {fmu_dir} changed since the run "
                              f"started; resume with the FMUs it started with")


def _complete(csv: CsvObserver, scenario: Scenario, result: Result) -> Table:
    """The resumed run's whole results file, read back and checked before it is named
    results.csv: every row the run records, the columns it wrote."""
    path = csv.partial
    table = Table.from_csv(path)
    n = scenario.n_steps
    rows = n // scenario.record_every + 1 + (1 if n % scenario.record_every else 0)
    if table.names != result.table.names or len(table) != rows or \
            not np.array_equal(table.rows[-1], rounded(result.table.rows[-1]), equal_nan=True):
        raise CheckpointError(f"{path}: not the whole run ({len(table)} of {rows} rows); "
                              f"not renamed to results.csv")
    return table


def _production_sha256(scenario: Scenario) -> str | None:
    return sha256_of(Path(scenario.production)) if scenario.production else None


class _locked:
    """The folder's writer lock for a run into it (re-entrant: ``cosim run`` holds it
    already). ``create``: make the folder first (a run writes there); an empty folder
    made here is removed again if the run fails before writing anything."""

    def __init__(self, out: Path, create: bool):
        self.out, self.create = out, create

    def __enter__(self):
        self.made = self.create and not self.out.exists()
        if self.create:
            self.out.mkdir(parents=True, exist_ok=True)
        self.key = output_lock.acquire(self.out, "") if self.out.is_dir() else None
        return self

    def __exit__(self, kind, exc, tb):
        output_lock.release(self.key)
        if kind is not None and self.made and not any(self.out.iterdir()):
            self.out.rmdir()


class _cleaned_up:
    """On any failure of the run: its results.csv.partial removed, unless the run wrote
    a checkpoint (a resume continues from it)."""

    def __init__(self, csv: CsvObserver, out: Path):
        self.csv, self.out = csv, out

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None and not (self.out / checkpoint.CHECKPOINT).exists():
            self.csv.partial.unlink(missing_ok=True)
