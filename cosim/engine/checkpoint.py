"""Checkpoints of a closed-loop run, so that ``cosim resume DIR`` continues it.

A run with ``--checkpoint-every DURATION`` writes into its output folder:
  * ``run.json`` at the start: the whole scenario as run (file and command line), the
    FMUs' identities (:func:`cosim.engine.fmus.fmu_identity`), the production file's sha256,
    the interval, and ``run_id``, the sha256 of all of these: the run's identity;
  * ``checkpoint.bin`` every DURATION of simulated time: both FMU states
    (fmi2SerializeFMUstate), the metrics' accumulators, the step index k, the length of
    ``results.csv.partial`` at k, which was flushed to disk first, the sha256 of those
    bytes and of ``baseline.csv``, and the run's ``run_id``.
The :class:`Checkpointer` observer writes them (:mod:`cosim.results.observers`: its
``on_state`` comes once every earlier row has reached every observer).
``checkpoint.bin`` is written as ``checkpoint.bin.partial`` and renamed, so it is always a
complete checkpoint; the results file only becomes ``results.csv`` when the run
completes. Resuming truncates ``results.csv.partial`` to the recorded length and steps
on from k, and gives the same files as a run that was never interrupted (same
checkpoint schedule; a test kills a real run with SIGKILL). The file is the pickle-free,
checksummed container of :mod:`fmi_facade.state_blob`.

The three files belong together only through ``run_id`` and the digests:
:func:`verified` checks them against each other before a resume touches any file (a
checkpoint of another run, a partial of another run or cut short, an edited
baseline, a step the run never checkpoints are refused, naming the file).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmi_facade import state_blob

from ..files import atomic_write, open_existing, partial_pattern, sha256_of
from ..results.observers import CsvObserver, Observer, RunInfo
from ..results.table import rounded
from ..write_errors import naming

CHECKPOINT, RUN = "checkpoint.bin", "run.json"
_KIND, _DIGEST = "cosim-checkpoint", "v3"
#: what run.json must hold
RUN_KEYS = ("scenario", "fmus", "production_sha256", "checkpoint_every_s", "run_id")
_META_KEYS = ("k", "csv_bytes", "run_id", "rows_sha256", "baseline_sha256", "metrics",
              "outputs_t0", "spin_wall")
_CHUNK = 1 << 20


class CheckpointError(ValueError):
    """A checkpoint or run folder that cannot be resumed; the message names the file."""


def run_id(run: dict) -> str:
    """The identity of the run that ``run`` (run.json's content) records."""
    bound = {k: run[k] for k in RUN_KEYS if k != "run_id"}
    return hashlib.sha256(json.dumps(bound, sort_keys=True).encode()).hexdigest()


def state_every(every_s: float, step: float) -> int:
    """The steps between two checkpoints."""
    return max(1, round(every_s / step))


def save(out_dir: Path, meta: dict, states: dict[str, bytes],
         arrays: dict[str, np.ndarray]) -> None:
    items = {"meta": np.frombuffer(json.dumps(meta).encode(), np.uint8)}
    items.update({f"state:{k}": np.frombuffer(v, np.uint8) for k, v in states.items()})
    items.update({f"array:{k}": v for k, v in arrays.items()})
    path = Path(out_dir) / CHECKPOINT
    with naming(path):
        atomic_write(path, state_blob.encode(_KIND, _DIGEST, items), durable=True)


def load(out_dir: Path) -> tuple[dict, dict[str, bytes], dict[str, np.ndarray]] | None:
    """(meta, FMU states, arrays), or None when the run has no checkpoint yet."""
    path = Path(out_dir) / CHECKPOINT
    if not path.exists():
        return None
    try:
        items = state_blob.decode(path.read_bytes(), _KIND, _DIGEST)
        meta = json.loads(items.pop("meta").tobytes())
    except (OSError, ValueError, KeyError) as exc:
        raise CheckpointError(f"{path}: not a usable checkpoint ({exc})") from None
    missing = [k for k in _META_KEYS if k not in meta] if isinstance(meta, dict) else ["meta"]
    if missing:
        raise CheckpointError(f"{path}: not a usable checkpoint (no {missing[0]!r})")
    states = {k[6:]: v.tobytes() for k, v in items.items() if k.startswith("state:")}
    arrays = {k[6:]: v for k, v in items.items() if k.startswith("array:")}
    return meta, states, arrays


def write_run(out_dir: Path, run: dict) -> None:
    """run.json, with its ``run_id``."""
    out_dir = Path(out_dir)
    with naming(out_dir / RUN):
        out_dir.mkdir(parents=True, exist_ok=True)
        atomic_write(out_dir / RUN, json.dumps({**run, "run_id": run_id(run)}, indent=2)
                     + "\n", durable=True)


def read_run(out_dir: Path) -> dict:
    """run.json's content, whole and unedited since the run wrote it."""
    path = Path(out_dir) / RUN
    try:
        run = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no run to resume here (was it started with "
                              f"--checkpoint-every?)") from None
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: unreadable ({exc})") from None
    missing = [k for k in RUN_KEYS if k not in run] if isinstance(run, dict) else ["run_id"]
    if missing:
        raise CheckpointError(f"{path}: not a run record of this version of cosim (no "
                              f"{missing[0]!r}); start the run again")
    if run["run_id"] != run_id(run):
        raise CheckpointError(f"{path}: changed since the run wrote it (its run_id no longer "
                              f"matches what it records)")
    return run


def remove(out_dir: Path) -> None:
    """The checkpoint, and the partial ones a killed run left."""
    out_dir = Path(out_dir)
    for path in [out_dir / CHECKPOINT, *out_dir.glob(partial_pattern(out_dir / CHECKPOINT))]:
        path.unlink(missing_ok=True)


@dataclass
class Prefix:
    """A running sha256 of the first ``length`` bytes of a file, and their lines."""

    hasher: object
    length: int = 0
    lines: int = 0

    @classmethod
    def new(cls) -> "Prefix":
        return cls(hashlib.sha256())

    def extend(self, path: Path, length: int) -> None:
        """Hash the file's bytes from :attr:`length` up to ``length``."""
        with open_existing(path, "rb") as f:
            f.seek(self.length)
            while self.length < length:
                chunk = f.read(min(_CHUNK, length - self.length))
                if not chunk:
                    break
                self.hasher.update(chunk)
                self.lines += chunk.count(b"\n")
                self.length += len(chunk)

    def digest(self) -> str:
        return self.hasher.hexdigest()


def _last_line(path: Path, end: int) -> bytes:
    """The last whole line of the file's first ``end`` bytes (which end with one)."""
    with open_existing(path, "rb") as f:
        back = 1 << 16
        while True:
            f.seek(max(0, end - back))
            tail = f.read(min(end, back))
            if tail.count(b"\n") >= 2 or back >= end:
                return tail[:-1].rsplit(b"\n", 1)[-1]
            back *= 4


@dataclass
class Verified:
    """A checkpoint checked against its run and the files beside it."""

    meta: dict
    states: dict[str, bytes]
    arrays: dict[str, np.ndarray]
    rows: Prefix  # of results.csv.partial, up to the checkpoint


def verified(out_dir: Path, run: dict, n_steps: int, step: float,
             record_every: int) -> Verified | None:
    """The checkpoint in ``out_dir`` of the run ``run`` records, checked, reading only:
    its run, its step, the partial results' rows up to it and the baseline. None when
    the run has no checkpoint yet."""
    out_dir = Path(out_dir)
    loaded = load(out_dir)
    if loaded is None:
        return None
    meta, states, arrays = loaded
    path, partial = out_dir / CHECKPOINT, out_dir / "results.csv.partial"
    if meta["run_id"] != run["run_id"]:
        raise CheckpointError(f"{path}: a checkpoint of another run than the one in "
                              f"{out_dir / RUN} (another scenario, FMUs or interval); "
                              f"resume continues only the run that wrote it")
    k, every = meta["k"], state_every(run["checkpoint_every_s"], step)
    if not (type(k) is int and 0 < k < n_steps and k % every == 0):
        raise CheckpointError(f"{path}: step k = {k!r} is not one this run checkpoints "
                              f"(every {every} of its {n_steps} steps)")
    size = meta["csv_bytes"]
    if not partial.exists():
        raise CheckpointError(f"{out_dir}: results.csv.partial is missing")
    if type(size) is not int or partial.stat().st_size < size:
        raise CheckpointError(f"{partial}: shorter than at the checkpoint ({size!r} bytes); "
                              f"not the results this run wrote")
    rows = Prefix.new()
    rows.extend(partial, size)
    if rows.digest() != meta["rows_sha256"]:
        raise CheckpointError(f"{partial}: its rows up to the checkpoint are not those the "
                              f"checkpoint recorded; not the results this run wrote")
    recorded = k // record_every + 1
    if rows.lines != 2 + recorded:  # the two header lines, then rows 0, every, ... up to k
        raise CheckpointError(f"{path}: step k = {k} needs {recorded} rows before it, "
                              f"{partial.name} has {rows.lines - 2}")
    if k % record_every == 0 and not _is_row(_last_line(partial, size),
                                                  arrays.get("recorded_last")):
        raise CheckpointError(f"{path}: its state at k = {k} is not that of the last row of "
                              f"{partial.name}")
    baseline = out_dir / "baseline.csv"
    if not baseline.is_file() or sha256_of(baseline) != meta["baseline_sha256"]:
        raise CheckpointError(f"{baseline}: missing or changed since the run wrote it")
    if not (isinstance(meta["metrics"], dict) and all(
            type(v) in (int, float) for v in meta["metrics"].values())
            and isinstance(arrays.get("first"), np.ndarray)):
        raise CheckpointError(f"{path}: not a usable checkpoint (its metrics are not numbers)")
    return Verified(meta, states, arrays, rows)


def _is_row(line: bytes, row) -> bool:
    """Whether a results line holds ``row``'s numbers as the results file writes them
    (after time, the date of :mod:`cosim.results.dates`, which the time determines)."""
    fields = line.split(b",")
    if row is not None and len(fields) == len(row) + 1:
        del fields[1]
    try:
        values = np.array([float(x) for x in fields])
    except ValueError:
        return False
    return row is not None and values.shape == np.shape(row) and \
        np.array_equal(values, rounded(row), equal_nan=True)


class Checkpointer(Observer):
    """Saves a checkpoint every ``every_s`` of simulated time into ``out_dir``; ``csv`` is
    the run's results writer, whose length and digest are recorded so that a resume
    checks the file and cuts it back. ``rows``: the digest of a resumed run's partial
    up to its checkpoint, which this one continues."""

    def __init__(self, out_dir: Path, every_s: float, csv: CsvObserver, run_id: str,
                 rows: Prefix | None = None):
        self.out_dir, self.every_s, self.csv = Path(out_dir), every_s, csv
        self.run_id, self.rows = run_id, rows or Prefix.new()

    def on_start(self, run: RunInfo) -> None:
        self.run = run
        self.state_every = state_every(self.every_s, run.step)
        baseline = self.out_dir / "baseline.csv"
        if run.first == 0 and run.baseline is not None:  # a resume reads it back
            with naming(baseline):
                run.baseline.to_csv(baseline)
        self.baseline_sha256 = sha256_of(baseline) if baseline.exists() else None

    def on_state(self, k: int, master) -> None:
        meta, arrays = self.run.checkpoint_state()
        # the last row as results.csv holds it (its recorded columns), for the resume's check
        arrays["recorded_last"] = self.run.kept(arrays["last"][None])[0]
        self.rows.extend(self.csv.partial, self.csv.sync())
        meta.update(k=k, csv_bytes=self.rows.length, run_id=self.run_id,
                    rows_sha256=self.rows.digest(), baseline_sha256=self.baseline_sha256)
        save(self.out_dir, meta, master.export_state(), arrays)

    def on_end(self, completed: bool) -> None:
        if completed:
            remove(self.out_dir)
