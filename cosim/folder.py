"""A run into an output folder, as ``cosim run`` and ``cosim resume`` do it: the library
call with a CSV-writing observer (and a checkpointing one), then the baseline and the
summary beside it.

Folder contents: ``results.csv`` (streamed as the run goes, every ``record_every``-th
point, formatted by a child process where the system can fork: :mod:`cosim.row_writer`),
``baseline.csv``, ``summary.json``; with checkpoints also ``run.json`` and
``checkpoint.bin`` (:mod:`cosim.checkpoint`) until the run completes. results.csv gets its
name last, so a folder that has it is complete.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import replace
from pathlib import Path

from . import checkpoint, closed_loop
from .fmus import locate_fmus
from .observers import CsvObserver
from .result import Result
from .scenario import Scenario, scenario_from_json
from .simulation import Resume, run_closed_loop, simulate
from .table import Table


class OutputFolderError(ValueError):
    """An output folder that cannot be written; the message names it."""


def check_writable(out: Path, option: str = "--out") -> Path:
    """Refuse an output folder that cannot be written, before any simulation: a real
    write probe, since root ignores permission bits."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"{option} {out}: is a file, not a folder; name a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".cosim-write-probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputFolderError(f"{option} {out}: cannot write there ({exc.strerror or exc}); "
                                f"choose another folder") from None
    return out


def run_into(scenario: Scenario, out: Path, fmus: Path, build: bool = True, observers=(),
             checkpoint_every: float | None = None, cache=None) -> Result:
    out = Path(out)
    csv = CsvObserver(out / "results.csv", scenario.record_every,
                      keep_partial=bool(checkpoint_every), background=True, publish=False)
    extra = []
    if checkpoint_every:
        paths = locate_fmus(fmus, build, geometry=scenario.geometry)
        checkpoint.write_run(out, {"scenario": _with_its_weights(scenario).to_json(),
                                   "fmu_dir": str(fmus),
                                   "fmu_sha256": [_sha256(p) for p in paths],
                                   "checkpoint_every_s": checkpoint_every})
        checkpoint.remove(out)
        extra = [checkpoint.Checkpointer(out, checkpoint_every, csv)]
    result = simulate(scenario, fmus=fmus, build=build, observers=[csv, *extra, *observers],
                      cache=cache)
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


def resume(out: Path, observers=()) -> Result:
    """Continue the run recorded in ``out`` from its last checkpoint (or from its start
    if it has none yet); the whole run's rows are then read back from the folder."""
    out = Path(out)
    run = checkpoint.read_run(out)
    if (out / "results.csv").exists() and not (out / "results.csv.partial").exists():
        raise checkpoint.CheckpointError(f"{out}: the run is already complete")
    try:
        scenario = scenario_from_json(run["scenario"])
    except (KeyError, TypeError, ValueError) as exc:
        raise checkpoint.CheckpointError(f"{out / checkpoint.RUN}: no readable scenario "
                                         f"({exc})") from None
    fmu_dir = Path(run["fmu_dir"])
    # the scenario's own geometry: its FMUs are in their own sub-folder (run_into's)
    now = [_sha256(p) for p in locate_fmus(fmu_dir, build=False, geometry=scenario.geometry)]
    if now != run["fmu_sha256"]:
        raise checkpoint.CheckpointError(f"{out / checkpoint.RUN}: the FMUs in {fmu_dir} "
                                         f"changed since the run started; resume with the "
                                         f"FMUs it started with")
    every = run["checkpoint_every_s"]
    loaded = checkpoint.load(out)
    if loaded is None:  # interrupted before its first checkpoint: start again
        return run_into(scenario, out, fmu_dir, False, observers, every)
    if not (out / "results.csv.partial").exists():
        raise checkpoint.CheckpointError(f"{out}: results.csv.partial is missing")
    meta, states, arrays = loaded
    csv = CsvObserver(out / "results.csv", scenario.record_every, resume_at=meta["csv_bytes"],
                      keep_partial=True, background=True, publish=False)
    point = Resume(meta["k"], states, (meta["metrics"], arrays), meta["outputs_t0"],
                   meta["spin_wall"], Table.from_csv(out / "baseline.csv"))
    result = run_closed_loop(scenario, fmus=fmu_dir, build=False, resume=point,
                             observers=[csv, checkpoint.Checkpointer(out, every, csv),
                                        *observers])
    result.save(out, results=False)
    csv.publish()
    return Result.load(out)


def _sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
