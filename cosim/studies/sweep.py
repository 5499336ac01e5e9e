"""``cosim sweep``: Monte Carlo over the uncertain plant parameters, each sample a
full co-simulation through the two FMUs, the controller keeping its nominal values
(the paper's robustness claim, Assumption 3).

Sample i draws, from ``numpy.random.default_rng([seed, i])`` (so sample i is the same
whatever N), a factor uniform in [1 - r, 1 + r] for each parameter of
``Scenario.sweep`` (c_hy, beta, gamma1^M, gamma2, R*, the width of d(x); r = 0.3 unless
the scenario's ``[sweep.ranges]`` says otherwise) and multiplies the plant's value.

Where it runs: ``--scheduler tcp://host:port`` uses an existing dask.distributed cluster;
without it one worker process per core, forked from this one (:mod:`.pool`; a Dask
LocalCluster where the system cannot fork). The FMUs travel with the tasks as bytes, and
each task writes them into a folder of its own, loads them there and removes it, so
workers need no shared file system. The controller's W search runs once, here, and its
result goes to the workers with the FMUs. A sample runs no uncontrolled baseline: none of
its metrics uses one.

Nothing is lost: each finished sample, or its error, is appended to ``samples.jsonl``
(flushed and fsynced) as it arrives. Running the same command again reads that file and
submits only the samples that are missing. ``sweep.json`` records what the folder holds
(scenario, seed, ranges); another sweep into the same folder is refused.

Outputs: ``metrics.csv`` (one row per sample), ``distributions.png`` and
``envelope.png`` (the 5-50-95 % band and the extremes of the outputs over time).
"""

# Over 300 lines, for a reason: a sweep's two sides, the task a worker runs and the client
# that submits it, records each sample as it arrives and resumes, share the sample record,
# so that a resumed sweep reads what the workers wrote.

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import traceback
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from reservoir.parameters import PlantParameters
from reservoir.regions import output_regions

from ..files import atomic_write, open_append, open_existing, replacing
from ..forked import can_fork
from ..results.observers import Observer, RunInfo
from ..scenarios.scenario import Scenario, scenario_from_json

SAMPLES, HEADER = "samples.jsonl", "sweep.json"
SERIES_EVERY = 30 * 86400.0  # the envelope's resolution [s]
METRICS = ("pressure_error_max_after_transient_MPa", "pressure_error_mean_after_transient_MPa",
           "sr_deviation_max_after_transient_events_per_yr",
           "sr_deviation_mean_after_transient_events_per_yr", "events",
           "demand_residual_max_relative", "delta_B_u", "delta_B_R", "wall_time_s")


class SweepError(ValueError):
    """A sweep that cannot run or resume; the message names the file."""


def factors(scenario: Scenario, seed: int, i: int) -> dict[str, float]:
    rng = np.random.default_rng([seed, i])
    names = sorted(scenario.sweep)
    draws = rng.uniform(-1.0, 1.0, len(names))
    return {n: 1.0 + scenario.sweep[n] * u for n, u in zip(names, draws)}


def sample_scenario(scenario: Scenario, f: dict[str, float]) -> Scenario:
    nominal = PlantParameters(**{k: v for k, v in scenario.plant.items()
                                 if k != "refinement"})
    plant = {n: getattr(nominal, n) * f[n] for n in f}
    return scenario.with_options(overrides={"plant": plant})


def delta_B(setup) -> tuple[float, float]:
    """The two entries of ||Delta B|| (eq:DeltaB2, in the pointwise form of
    :func:`controller_fmu.nominal.check_constants`) for the sample's true beta and
    gamma1^M against the controller's nominal values; the proof needs both < 1."""
    p, c = setup.plant_params, setup.controller_params
    d_u = abs(c["beta0"] / p.compressibility - 1.0)
    d_R = abs(c["beta0"] * p.gamma1_max * c["R_bound"]
              / (p.compressibility * c["gamma10"] * c["R0star"]) - 1.0)
    return d_u, d_R


# ----- on a worker ---------------------------------------------------------------------------

@contextmanager
def _fmu_folder(fmus: dict[str, bytes]):
    """The FMUs as files for one task, in a folder removed when the task ends (and the
    folders fmpy extracted them to for the task's instances with it). A folder
    kept for the worker process's lifetime was never removed (and a worker that the
    cluster's close kills runs no clean-up): a sweep left one per worker, 0.85 MB each.
    Writing them costs milliseconds; a sample takes seconds. The name carries the
    worker's pid: a worker killed inside a task (Ctrl-C ends the cluster) cannot remove
    its folder, so each task first removes those of processes that are gone."""
    from ..engine.compat import extracted, remove_extracted
    _remove_orphans(Path(tempfile.gettempdir()))
    folder = Path(tempfile.mkdtemp(prefix=f"{_FOLDER_PREFIX}{os.getpid()}-"))
    before = extracted()
    try:
        for name, blob in fmus.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)  # per-geometry FMUs
            (folder / name).write_bytes(blob)
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        remove_extracted(before)  # fmpy's folders of the task's instances, all freed


_FOLDER_PREFIX = "cosim-sweep-fmus-"


def _remove_orphans(tmp: Path) -> None:
    """The FMU folders of sweep workers that no longer run."""
    for folder in tmp.glob(f"{_FOLDER_PREFIX}*-*"):
        pid = folder.name[len(_FOLDER_PREFIX):].split("-", 1)[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:  # gone (a PermissionError: alive, another user's)
            shutil.rmtree(folder, ignore_errors=True)
        except OSError:
            pass


def _fmu_bundle(scenario: Scenario, fmu_dir: Path, build: bool) -> dict[str, bytes]:
    """The closed-loop FMUs the scenario runs on, by path relative to ``fmu_dir`` (its
    geometry's sub-folder where it names one), for :func:`_fmu_folder` on the workers.
    A feedforward schedule is computed here first (or read from its cache), so that the
    workers read it from the cache instead of each computing it again."""
    from ..engine.fmus import geometry_dir, locate_fmus
    if scenario.feedforward.on:
        from ..engine.feedforward import schedule_of
        schedule_of(scenario)
    base = Path(fmu_dir)
    paths = locate_fmus(base, build, geometry=scenario.geometry)
    sub = geometry_dir(base, scenario.geometry).relative_to(base)
    return {str(sub / p.name): p.read_bytes() for p in paths}


@contextmanager
def _tasks(fn, arguments: list[tuple], shared: tuple, scheduler: str | None,
           n_workers: int):
    """``with _tasks(...) as done: for i, value in done``: value is
    ``fn(*arguments[i], *shared)`` as each task ends, or a :class:`.pool.TaskLost` for one
    whose worker died. On workers forked from here (:mod:`.pool`), unless a scheduler is
    named or the system cannot fork: then on Dask, ``shared`` sent once to every
    worker."""
    if scheduler is None and can_fork():
        from .pool import forked_tasks
        with forked_tasks(fn, arguments, n_workers, shared) as done:
            yield done
        return
    from dask.distributed import KilledWorker, as_completed
    from .pool import TaskLost
    with _client(scheduler, n_workers) as client:
        extra = [client.scatter([x], broadcast=True)[0] for x in shared]
        futures = {client.submit(fn, *args, *extra, pure=False): i
                   for i, args in enumerate(arguments)}

        def done():
            for future in as_completed(list(futures)):
                try:
                    yield futures[future], future.result()
                except KilledWorker as exc:
                    yield futures[future], TaskLost(f"Dask gave the task up: {exc}")
        yield done()


@contextmanager
def _client(scheduler: str | None, n_workers: int):
    """A Dask client on ``scheduler``, or on a local cluster of ``n_workers`` processes
    (one thread each) that is closed with it."""
    from dask.distributed import Client, LocalCluster
    cluster = None
    if scheduler is None:
        with _workers_ignore_ctrl_c():
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
    client = Client(scheduler or cluster)
    try:
        yield client
    except BaseException:
        _quiet_dask_here()  # the shutdown of an interrupted or failed sweep
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _quiet_dask_here() -> None:
    """Dask's loggers in this process at errors only: after a Ctrl-C the cluster's
    shutdown warns about workers still busy ("Worker process still alive after 4.0
    seconds, killing", seen on a loaded machine), noise under the line that reports it."""
    import logging
    for name in [n for n in logging.root.manager.loggerDict if n.startswith("distributed")]:
        logging.getLogger(name).setLevel(logging.ERROR)
    logging.getLogger("distributed").setLevel(logging.ERROR)


@contextmanager
def _workers_ignore_ctrl_c():
    """While the local cluster starts its worker processes, which inherit both: SIGINT
    ignored (a Python started with SIGINT ignored keeps it so, and asyncio then installs
    no handler) and Dask's logging at errors only. A Ctrl-C in the terminal reaches the
    whole process group: each worker printed a KeyboardInterrupt traceback, and then a
    warning for each task the client's shutdown cancelled, under the one line that says
    the sweep was interrupted. The price: a Ctrl-C in the second or two the cluster
    takes to start is lost."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    logging = os.environ.get(_WORKER_LOGGING)
    os.environ[_WORKER_LOGGING] = "error"
    try:
        yield
    finally:
        if logging is None:
            del os.environ[_WORKER_LOGGING]
        else:
            os.environ[_WORKER_LOGGING] = logging
        if main:
            signal.signal(signal.SIGINT, previous)


#: read by distributed when a worker process imports it (the workers' only, not ours)
_WORKER_LOGGING = "DASK_LOGGING__DISTRIBUTED"


class _Series(Observer):
    """The envelope's columns every SERIES_EVERY of simulated time."""

    def on_start(self, run: RunInfo) -> None:
        self.every = max(1, round(SERIES_EVERY / run.step))
        m_u = output_regions().m - 1
        self.cols = [0] + [run.column[f"plant.y_u[{j + 1}]"] for j in range(m_u)] \
            + [run.column["plant.y_R[1]"], run.column["plant.events"]]
        self.blocks = []

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        k = np.arange(k0, k0 + len(rows))
        self.blocks.append(rows[k % self.every == 0][:, self.cols])

    def rows(self) -> np.ndarray:
        rows = np.vstack(self.blocks)
        rows[:, -1] -= rows[0, -1]  # events since the start
        return rows


def _drop_fmu_resources_from_path() -> None:
    """A worker process starts with its parent's sys.path. If the parent loaded an FMU
    with plain fmpy, pythonfmu left that FMU's resources/ on it, and the worker's first
    ``import pythonfmu`` would find the FMU's copy (its run-time part only, without the
    builder our imports need). Done before anything here imports pythonfmu."""
    sys.path[:] = [p for p in sys.path if not (
        Path(p).name == "resources" and (Path(p).parent / "modelDescription.xml").is_file())]


def run_sample(scenario_json: dict, seed: int, i: int, fmus: dict[str, bytes],
               weights: dict | None = None) -> dict:
    """One sample, never raising: the metrics and the output series, or the error.
    ``weights``: W searches already run (:func:`controller_fmu.weights.searches`)."""
    _drop_fmu_resources_from_path()
    from controller_fmu.weights import remember

    from ..engine import closed_loop
    from ..engine.simulation import simulate
    start = time.perf_counter()
    remember(weights or {})
    scenario = scenario_from_json(scenario_json)
    f = factors(scenario, seed, i)
    out = {"sample": i, "factors": f, "worker_pid": os.getpid()}
    try:
        s = sample_scenario(scenario, f)
        out["delta_B_u"], out["delta_B_R"] = delta_B(closed_loop.prepare(s))
        series = _Series()
        with _fmu_folder(fmus) as folder:
            summary = simulate(s, fmus=folder, build=False, observers=[series],
                               record=False, baseline=False).summary
        out.update({k: summary[k] for k in METRICS if k in summary})
        out["series"] = series.rows().tolist()
        out["conditions_held"] = bool(out["delta_B_u"] < 1 and out["delta_B_R"] < 1)
    except Exception as exc:  # reported, not lost
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc(limit=5)
    out["wall_time_s"] = time.perf_counter() - start
    return out


# ----- on the client -------------------------------------------------------------------------

def _read_done(path: Path) -> dict[int, dict]:
    """The samples already in the file; a last line cut by an interruption is dropped.
    A whole line that is not a sample record (an edited or foreign file) is refused,
    naming the line: it failed later, in the table or the plots, naming nothing."""
    done = {}
    if not path.exists():
        return done
    good = 0
    with open_existing(path, "rb") as f:
        for lineno, line in enumerate(f, start=1):
            try:
                record = json.loads(line)
            except ValueError:
                break
            problem = _record_problem(record)
            if problem:
                raise SweepError(f"{path}: line {lineno}: not a sample record ({problem}); "
                                 f"use another --out")
            done[record["sample"]] = record
            good += len(line)
    if good != path.stat().st_size:
        with open_existing(path) as f:
            f.truncate(good)
    return done


def _record_problem(record) -> str | None:
    """What is wrong with a line of samples.jsonl as :func:`run_sample` writes it."""
    if not isinstance(record, dict):
        return "not a JSON object"
    number = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)
    sample = record.get("sample")
    if not (isinstance(sample, int) and not isinstance(sample, bool) and sample >= 0):
        return "sample: expected a sample number"
    factors = record.get("factors")
    if not (isinstance(factors, dict) and all(number(v) for v in factors.values())):
        return "factors: expected a table of numbers"
    if "error" in record:
        return None if isinstance(record["error"], str) else "error: expected text"
    for key in METRICS:
        if key in record and record[key] is not None and not number(record[key]):
            return f"{key}: expected a number"
    series = record.get("series")
    if not (isinstance(series, list) and series and all(
            isinstance(row, list) and len(row) == len(series[0]) and len(row) >= 3
            and all(number(v) for v in row) for row in series)):
        return "series: expected rows of numbers"
    if not isinstance(record.get("conditions_held"), bool):
        return "conditions_held: expected true or false"
    return None


def _check_header(out: Path, header: dict) -> None:
    header = json.loads(json.dumps(header))  # as it reads back (tuples become lists)
    path = out / HEADER
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            raise SweepError(f"{path}: unreadable") from None
        if old != header:
            raise SweepError(f"{path}: this folder holds another sweep (scenario, seed or "
                             f"ranges differ); use another --out")
    else:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(header, indent=2) + "\n")


def sweep(scenario: Scenario, samples: int, seed: int, out: Path, fmu_dir: Path,
          scheduler: str | None = None, workers: int | None = None, progress=None,
          build: bool = True, figures=None) -> dict:
    """``figures``: a :class:`cosim.results.figure_workers.FigureWorkers` that draws the
    figures (default: drawn here)."""
    from controller_fmu.weights import searches

    from ..engine import closed_loop
    out = Path(out)
    header = {"scenario": scenario.to_json(), "seed": seed}
    _check_header(out, header)
    done = _read_done(out / SAMPLES)
    missing = [i for i in range(samples) if i not in done]
    fmus = _fmu_bundle(scenario, fmu_dir, build)
    wall = time.perf_counter()
    if missing:
        closed_loop.prepare(scenario)  # its W search, here once instead of on each worker
        scenario_json = scenario.to_json()
        with _tasks(run_sample, [(scenario_json, seed, i) for i in missing],
                    (fmus, searches()), scheduler, workers or os.cpu_count() or 1) as ended:
            with open_append(out / SAMPLES, encoding="utf-8") as f:
                for n, (k, record) in enumerate(ended, start=1):
                    if isinstance(record, Exception):  # its worker died
                        i = missing[k]
                        record = {"sample": i, "factors": factors(scenario, seed, i),
                                  "error": f"{type(record).__name__}: {record}"}
                    f.write(json.dumps(record) + "\n")
                    f.flush()
                    os.fsync(f.fileno())
                    done[record["sample"]] = record
                    if progress:
                        progress(n, len(missing))
    wall = time.perf_counter() - wall
    records = [done[i] for i in sorted(done) if i < samples]
    write_table(out, records)
    from .sweep_plots import plot_sweep
    if figures is None:
        plot_sweep(out, records, scenario, METRICS)
    else:
        figures.call(plot_sweep, out, records, scenario, METRICS)
    failed = [r for r in records if "error" in r]
    return {"samples": len(records), "computed": len(missing), "failed": len(failed),
            "wall_time_s": wall, "out": str(out), "records": records}


def write_table(out: Path, records: list[dict]) -> None:
    """``metrics.csv``: one row per sample, written with the csv module. Every cell of a
    numeric column reads back with ``float()``: ``nan`` where a sample has no value (it
    failed, or the run ended before the transient); ``conditions_held`` is 1 or 0, empty
    for a failed sample; ``error`` is text, empty when the sample ran."""
    names = sorted({k for r in records for k in r.get("factors", {})})
    header = ["sample", "error"] + [f"factor_{n}" for n in names] + list(METRICS) \
        + ["conditions_held"]
    number = lambda v: "nan" if v is None else repr(float(v))
    with replacing(out / "metrics.csv") as partial, \
            open(partial, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for r in records:
            held = r.get("conditions_held")
            w.writerow([r["sample"], " ".join(r.get("error", "").split())]
                       + [number(r["factors"].get(n, np.nan)) for n in names]
                       + [number(r.get(m)) for m in METRICS]
                       + ["" if held is None else int(bool(held))])


def replot(out: Path) -> list[Path]:
    """The sweep's figures again, from the samples its folder holds."""
    from .sweep_plots import plot_sweep
    out = Path(out)
    try:
        header = json.loads((out / HEADER).read_text())
        scenario = scenario_from_json(header["scenario"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SweepError(f"{out / HEADER}: not a sweep's header ({exc})") from None
    done = _read_done(out / SAMPLES)
    records = [done[i] for i in sorted(done)]
    if not records:
        raise SweepError(f"{out / SAMPLES}: no samples to plot")
    return plot_sweep(out, records, scenario, METRICS)


def summarise(records: list[dict]) -> dict:
    ok = [r for r in records if "error" not in r]
    pick = lambda k: np.array([r[k] for r in ok if r.get(k) is not None], float)
    out = {"samples": len(records), "failed": len(records) - len(ok),
           "conditions_held": int(sum(r.get("conditions_held", False) for r in ok))}
    for k in METRICS:
        v = pick(k)
        if v.size:
            out[k] = {"min": float(v.min()), "median": float(np.median(v)),
                      "p95": float(np.percentile(v, 95)), "max": float(v.max())}
    return out


# ----- cases: one scenario under a list of parameter settings (cosim study) ----------------

CASE_SUMMARY = ("events", "events_by_region", "pressure_error_max_after_transient_MPa",
                "pressure_error_mean_after_transient_MPa",
                "sr_deviation_max_after_transient_events_per_yr",
                "sr_deviation_mean_after_transient_events_per_yr", "well_rate_max_m3_per_s",
                "balance_gap_Mm3", "demand_volume_Mm3", "physical_total_Mm3",
                "events_uncontrolled", "events_background", "wall_time_s",
                "demand_residual_max_relative", "u_min_MPa", "u_max_MPa", "u_lower_MPa",
                "u_upper_MPa", "physical", "feedforward_design")


def run_case(scenario_json: dict, settings: dict, fmus: dict[str, bytes]) -> dict:
    """One run of the scenario with ``settings`` ({"controller.Q_max": 10.0, ...}),
    never raising: the summary's CASE_SUMMARY entries, or the error."""
    _drop_fmu_resources_from_path()
    from ..engine.simulation import simulate
    start = time.perf_counter()
    out = {"settings": settings, "worker_pid": os.getpid()}
    try:
        with _fmu_folder(fmus) as folder:
            summary = simulate(scenario_from_json(scenario_json), fmus=folder, build=False,
                               set=settings, record=False).summary
        out.update({k: summary[k] for k in CASE_SUMMARY if k in summary})
    except Exception as exc:  # reported, not lost
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc(limit=5)
    out["wall_time_s"] = time.perf_counter() - start
    return out


def run_cases(scenario: Scenario, cases: list[dict], fmu_dir: Path,
              scheduler: str | None = None, workers: int | None = None, progress=None,
              build: bool = True) -> list[dict]:
    """Every case on Dask (a local cluster unless ``scheduler`` names one), in order."""
    return run_scenario_cases([(scenario, c) for c in cases], fmu_dir, scheduler, workers,
                              progress, build)


def run_scenario_cases(pairs: list[tuple[Scenario, dict]], fmu_dir: Path,
                       scheduler: str | None = None, workers: int | None = None,
                       progress=None, build: bool = True) -> list[dict]:
    """:func:`run_case` of every (scenario, settings) pair on Dask, in order."""
    fmus: dict[str, bytes] = {}
    unique = {json.dumps(s.to_json(), sort_keys=True, default=str): s for s, _ in pairs}
    for s in unique.values():
        fmus.update(_fmu_bundle(s, fmu_dir, build))
    return run_tasks(run_case, [(s.to_json(), c) for s, c in pairs], scheduler, workers,
                     progress, shared=fmus)


def run_tasks(fn, arguments: list[tuple], scheduler: str | None = None,
              workers: int | None = None, progress=None, shared=None) -> list:
    """``fn(*args)`` (``fn(*args, shared)`` when ``shared`` is given: one object sent
    once to every worker) for every tuple of ``arguments`` (:func:`_tasks`), in order. A
    task whose worker died raises its :class:`.pool.TaskLost`."""
    if not arguments:
        return []
    results = [None] * len(arguments)
    with _tasks(fn, arguments, () if shared is None else (shared,), scheduler,
                workers or min(len(arguments), os.cpu_count() or 1)) as done:
        for n, (i, value) in enumerate(done, start=1):
            if isinstance(value, Exception):
                raise value
            results[i] = value
            if progress:
                progress(n, len(arguments))
    return results
