"""Observers: the one way to watch a run, after libcosim's observer interface.

Every engine (the FMU master, the in-process loop, the plant-alone spin-up and history)
produces one row per communication point t_k, k = 0..n: ``time`` (s since the run's
start) and then the columns of :attr:`RunInfo.columns`. An observer sees them through

  * ``on_start(run)``: once, with the :class:`RunInfo` (columns, units, grid);
  * ``on_step(k, t, row)``: at every point, ``t`` on the FMUs' clock [s], ``row`` a view
    that is reused: copy what you keep;
  * ``on_block(k0, rows)``: the same rows in chunks of up to :data:`CHUNK_ROWS`, rows
    k0, k0 + 1, ...: for observers that work on arrays (metrics, files). An observer
    defines ``on_step`` or ``on_block`` (or neither), and pays only for what it defines;
  * ``on_state(k, master)``: every ``state_every`` points (0: never), once every row up
    to k has reached every observer, so a checkpoint taken there is consistent;
    ``master.export_state()`` gives the FMU states (FMU engine only);
  * ``on_end(completed)``: once, ``completed`` False when the run stopped on an error or
    an interrupt (the observer then cleans up what it must not leave behind).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import row_writer
from .dates import row_dates, with_date
from ..files import open_existing, open_new
from ..forked import can_fork
from .table import csv_header
from ..write_errors import naming

CHUNK_ROWS = 2048


@dataclass
class RunInfo:
    columns: list[str]
    units: list[str]
    t0: float  # s on the FMUs' clock of row 0
    n_steps: int
    step: float | None = None  # H [s] of a uniform grid, None otherwise
    #: the point the run starts from: 0, or the checkpoint's k of a resumed run
    first: int = 0
    #: (meta, arrays) of the run's own state for a checkpoint (metrics, start values)
    checkpoint_state: Callable[[], tuple[dict, dict]] | None = None
    #: the closed loop's uncontrolled baseline (a :class:`cosim.results.table.Table`), if any
    baseline: object = None
    #: the indices of the columns the run records (:mod:`cosim.results.outputs`); None: all
    recorded: list[int] | None = None
    column: dict[str, int] = field(init=False)

    def __post_init__(self):
        self.column = {n: i for i, n in enumerate(self.columns)}

    @property
    def recorded_columns(self) -> list[str]:
        return self.columns if self.recorded is None else \
            [self.columns[i] for i in self.recorded]

    @property
    def recorded_units(self) -> list[str]:
        return self.units if self.recorded is None else [self.units[i] for i in self.recorded]

    def kept(self, rows: np.ndarray) -> np.ndarray:
        """``rows`` with the recorded columns only."""
        return rows if self.recorded is None else rows[:, self.recorded]


class Observer:
    """Base class: every hook does nothing. Subclass and define what you need."""

    state_every = 0

    def on_start(self, run: RunInfo) -> None:
        pass

    def on_state(self, k: int, master) -> None:
        pass

    def on_end(self, completed: bool) -> None:
        pass


class Dispatch:
    """What an engine talks to: it fills :meth:`row` and calls :meth:`emit` once per
    point; the rows reach the observers as steps and as blocks."""

    def __init__(self, observers, run: RunInfo, chunk: int = CHUNK_ROWS):
        self.observers = list(observers)
        self.run, self.chunk = run, chunk
        self.buffer = np.empty((1, len(run.columns)))
        self.steppers, self.blockers, self.states = [], [], []
        self.fill = 0
        self.k0 = run.first
        #: (column index, values by k): columns known before the run (time, the external
        #: inputs), written a block of rows at a time instead of at every row
        self.known: list[tuple[slice | int, np.ndarray]] = []

    def start(self) -> None:
        """on_start for every observer; what each then wants (it may set state_every)."""
        for o in self.observers:
            o.on_start(self.run)
        self.steppers = [o.on_step for o in self.observers if hasattr(o, "on_step")]
        self.blockers = [o.on_block for o in self.observers if hasattr(o, "on_block")]
        self.states = [o for o in self.observers if getattr(o, "state_every", 0)]
        if self.blockers:
            self.buffer = np.empty((self.chunk, len(self.run.columns)))

    def row(self, k: int | None = None) -> np.ndarray:
        """The next row to fill in place, that of point ``k``: its :attr:`known` columns
        are filled already."""
        if self.fill == 0 and self.known and k is not None:
            n = len(self.buffer)
            for column, values in self.known:
                part = values[k:k + n]
                self.buffer[:len(part), column] = part
        return self.buffer[self.fill]

    def emit(self, k: int, t: float, master=None) -> None:
        row = self.buffer[self.fill]
        for f in self.steppers:
            f(k, t, row)
        if self.blockers:
            if self.fill == 0:
                self.k0 = k
            self.fill += 1
            if self.fill == len(self.buffer):
                self.flush()
        for o in self.states:
            if k % o.state_every == 0 and 0 < k < self.run.n_steps:
                self.flush()
                o.on_state(k, master)

    def flush(self) -> None:
        if self.fill:
            block = self.buffer[: self.fill]
            for f in self.blockers:
                f(self.k0, block)
            self.k0 += self.fill
            self.fill = 0

    def end(self, completed: bool) -> None:
        if completed:
            self.flush()
        errors = []
        for o in self.observers:
            try:
                o.on_end(completed)
            except BaseException as exc:  # every observer gets to clean up
                errors.append(exc)
        if errors and completed:
            raise errors[0]


# ----- the built-in observers ---------------------------------------------------------------

class Recorder(Observer):
    """Keeps every ``every``-th row and the last one in memory (the :class:`Result`'s);
    ``every = 0`` keeps none."""

    def __init__(self, every: int = 1):
        self.every = max(0, int(every))
        self.blocks: list[np.ndarray] = []
        self.last: np.ndarray | None = None
        self.last_k = -1

    def on_start(self, run: RunInfo) -> None:
        self.run = run

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        if not self.every:
            return
        k = np.arange(k0, k0 + len(rows))
        self.blocks.append(self.run.kept(rows[k % self.every == 0]).copy())
        self.last, self.last_k = self.run.kept(rows[-1:])[0].copy(), k[-1]

    def rows(self) -> np.ndarray:
        rows = np.vstack(self.blocks) if self.blocks else \
            np.empty((0, len(self.run.recorded_columns)))
        if self.last is not None and self.last_k % self.every:
            rows = np.vstack([rows, self.last])  # the last point is always kept
        return rows


class CsvObserver(Observer):
    """``results.csv``: names, then units, then every ``every``-th row and the last.
    Written as ``results.csv.partial`` and renamed when the run completes, so a
    ``results.csv`` is never half-written; ``resume_at`` reopens a partial file cut back
    to that many bytes (a checkpoint's, checked before: :func:`cosim.engine.checkpoint.verified`).
    ``keep_partial`` keeps the partial file of an unfinished run (a checkpointed run
    resumes from it); otherwise it is removed, however the run failed. Errors name the
    file."""

    def __init__(self, path: Path, every: int = 1, resume_at: int | None = None,
                 keep_partial: bool = False, background: bool = False, publish: bool = True,
                 calendar=None):
        self.path = Path(path)
        #: (the scenario's start, a datetime.date, and its step [s]): a date column after
        #: time (:mod:`cosim.results.dates`)
        self.calendar = calendar
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.every, self.resume_at, self.keep_partial = max(1, int(every)), resume_at, \
            keep_partial
        #: rows formatted by a child process where the system can fork
        #: (:mod:`cosim.results.row_writer`; ``cosim run`` asks for it)
        self.background = background and can_fork()
        #: rename the complete file at on_end; False: the caller calls :meth:`publish`
        #: (after writing what must exist whenever results.csv does, the summary)
        self.publish_at_end = publish
        self.writer = None
        #: the length the writer reached when the run completed (what publish checks)
        self.length: int | None = None

    def on_start(self, run: RunInfo) -> None:
        self.n_steps, self.run = run.n_steps, run
        self.path.parent.mkdir(parents=True, exist_ok=True)
        names, units, dates = run.recorded_columns, run.recorded_units, None
        if self.calendar is not None:
            names, units = with_date(names, units)
            dates = row_dates(*self.calendar)
        with naming(self.partial):
            if self.resume_at is None:
                file = open_new(self.partial, "wb")
                file.write(csv_header(names, units).encode())
            else:
                file = open_existing(self.partial, "rb+")
                file.truncate(self.resume_at)
                file.seek(self.resume_at)
        self.writer = None
        if self.background:
            try:
                self.writer = row_writer.ForkedWriter(file, len(run.recorded_columns),
                                                      self.partial.name, dates)
            except OSError:  # fork refused (a process limit): the same bytes, from here
                pass
        if self.writer is None:
            self.writer = row_writer.InlineWriter(file, len(run.recorded_columns), dates)

    def on_block(self, k0: int, rows: np.ndarray) -> None:
        k = np.arange(k0, k0 + len(rows))
        with naming(self.partial):
            self.writer.write(self.run.kept(rows[(k % self.every == 0) | (k == self.n_steps)]))

    def sync(self) -> int:
        """Flush to disk; the file's length in bytes (for a checkpoint)."""
        with naming(self.partial):
            return self.writer.sync()

    def on_end(self, completed: bool) -> None:
        if self.writer is None:
            return
        writer, self.writer = self.writer, None
        try:
            with naming(self.partial):
                synced = False
                try:
                    if completed:
                        self.length = writer.sync()
                        synced = True
                finally:  # the child stopped and waited for, whatever failed
                    writer.close(synced)
            if completed and self.publish_at_end:
                self.publish()
        except BaseException:
            if not self.keep_partial:
                self.partial.unlink(missing_ok=True)
            raise
        if not completed and not self.keep_partial:
            self.partial.unlink(missing_ok=True)

    def publish(self) -> None:
        """results.csv.partial, complete, renamed to results.csv: only with the length
        its writer reached when the run completed."""
        size = self.partial.stat().st_size if self.partial.exists() else None
        if self.length is None or size != self.length:
            raise OSError(f"{self.partial}: {size} bytes where the run wrote "
                          f"{self.length}; not renamed to {self.path.name}")
        os.replace(self.partial, self.path)


class ProgressObserver(Observer):
    """Calls ``callback(done, total)`` about 200 times over the run."""

    def __init__(self, callback):
        self.callback = callback

    def on_start(self, run: RunInfo) -> None:
        self.total = run.n_steps
        self.every = max(1, run.n_steps // 200)

    def on_step(self, k: int, t: float, row) -> None:
        if k and k % self.every == 0 or k == self.total:
            self.callback(k, self.total)
