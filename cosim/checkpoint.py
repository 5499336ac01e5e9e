"""Checkpoints of a closed-loop run, so that ``cosim resume DIR`` continues it.

A run with ``--checkpoint-every DURATION`` writes into its output folder:
  * ``run.json`` at the start: the whole scenario as run (file and command line), the
    FMU folder and the FMUs' sha256, enough to start the run again from nothing;
  * ``checkpoint.bin`` every DURATION of simulated time: both FMU states
    (fmi2SerializeFMUstate), the metrics' accumulators, the step index k and the length
    of ``results.csv.partial`` at k, which was flushed to disk first.
The :class:`Checkpointer` observer writes them (:mod:`cosim.observers`: its
``on_state`` comes once every earlier row has reached every observer).
``checkpoint.bin`` is written as ``checkpoint.bin.partial`` and renamed, so it is always a
complete checkpoint; the results file only becomes ``results.csv`` when the run
completes. Resuming truncates ``results.csv.partial`` to the recorded length and steps
on from k, and gives the same files as a run that was never interrupted (same
checkpoint schedule; a test kills a real run with SIGKILL). The file is the pickle-free,
checksummed container of :mod:`fmi_facade.state_blob`.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fmi_facade import state_blob

from .files import atomic_write
from .observers import CsvObserver, Observer, RunInfo

CHECKPOINT, RUN = "checkpoint.bin", "run.json"
_KIND, _DIGEST = "cosim-checkpoint", "v2"


class CheckpointError(ValueError):
    """A checkpoint or run folder that cannot be resumed; the message names the file."""


def save(out_dir: Path, meta: dict, states: dict[str, bytes],
         arrays: dict[str, np.ndarray]) -> None:
    items = {"meta": np.frombuffer(json.dumps(meta).encode(), np.uint8)}
    items.update({f"state:{k}": np.frombuffer(v, np.uint8) for k, v in states.items()})
    items.update({f"array:{k}": v for k, v in arrays.items()})
    atomic_write(Path(out_dir) / CHECKPOINT, state_blob.encode(_KIND, _DIGEST, items),
                 durable=True)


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
    states = {k[6:]: v.tobytes() for k, v in items.items() if k.startswith("state:")}
    arrays = {k[6:]: v for k, v in items.items() if k.startswith("array:")}
    return meta, states, arrays


def write_run(out_dir: Path, run: dict) -> None:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(out_dir / RUN, json.dumps(run, indent=2) + "\n", durable=True)


def read_run(out_dir: Path) -> dict:
    path = Path(out_dir) / RUN
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no run to resume here (was it started with "
                              f"--checkpoint-every?)") from None
    except (OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: unreadable ({exc})") from None


def remove(out_dir: Path) -> None:
    for name in (CHECKPOINT, CHECKPOINT + ".partial"):
        (Path(out_dir) / name).unlink(missing_ok=True)


class Checkpointer(Observer):
    """Saves a checkpoint every ``every_s`` of simulated time into ``out_dir``; ``csv`` is
    the run's results writer, whose length is recorded so that a resume cuts it back."""

    def __init__(self, out_dir: Path, every_s: float, csv: CsvObserver):
        self.out_dir, self.every_s, self.csv = Path(out_dir), every_s, csv

    def on_start(self, run: RunInfo) -> None:
        self.run = run
        self.state_every = max(1, round(self.every_s / run.step))
        if run.first == 0 and run.baseline is not None:  # a resume reads it back
            run.baseline.to_csv(self.out_dir / "baseline.csv")

    def on_state(self, k: int, master) -> None:
        meta, arrays = self.run.checkpoint_state()
        meta.update(k=k, csv_bytes=self.csv.sync())
        save(self.out_dir, meta, master.export_state(), arrays)

    def on_end(self, completed: bool) -> None:
        if completed:
            remove(self.out_dir)
