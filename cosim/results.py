"""Results on disk: ``results.csv`` written in chunks as the run goes, and atomic files.

``results.csv``: the first header line names the columns, ``time`` (s since the
scenario start) and then ``instance.variable``; the second gives each column's unit
(SI, as the FMUs declare them). One row per recorded communication point.

Memory is bounded on long runs. The loops append every communication point to a
:class:`Trace` of ``chunk`` rows. When it is full, the chunk goes to the listeners
(metrics that need every step) and its every k-th row is appended to the file, then the
chunk is reused. The file is written as ``results.csv.partial`` and renamed when the run
completes, so a ``results.csv`` is never half-written.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

CHUNK_ROWS = 2048


class CsvWriter:
    """``results.csv.partial``, renamed to ``results.csv`` by :meth:`close` on success.
    ``resume_at`` reopens a partial file cut back to that many bytes (a checkpoint's)."""

    def __init__(self, path: Path, names: list[str], units: list[str],
                 resume_at: int | None = None):
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume_at is None:
            self.file = open(self.partial, "wb")
            self.file.write((",".join(names) + "\n" + ",".join(units) + "\n").encode())
        else:
            self.file = open(self.partial, "rb+")
            self.file.truncate(resume_at)
            self.file.seek(resume_at)

    def write(self, rows: np.ndarray) -> None:
        # repr round-trips a float64 exactly, so a results file compares to 1e-16
        self.file.write("".join(",".join(map(repr, row)) + "\n"
                                for row in rows.tolist()).encode())

    def sync(self) -> int:
        """Flush to disk; the file's length in bytes."""
        self.file.flush()
        os.fsync(self.file.fileno())
        return self.file.tell()

    def close(self, complete: bool, keep_partial: bool = False) -> None:
        self.file.close()
        if complete:
            os.replace(self.partial, self.path)
        elif not keep_partial:
            self.partial.unlink(missing_ok=True)


class Trace:
    """Every communication point, in chunks; see the module docstring."""

    def __init__(self, names: list[str], every: int = 1, writer: CsvWriter | None = None,
                 listeners=(), chunk: int = CHUNK_ROWS, index: int = 0):
        self.names = list(names)
        self.column = {n: i for i, n in enumerate(self.names)}
        self.every, self.writer, self.listeners = every, writer, list(listeners)
        self.buffer = np.empty((chunk, len(self.names)))
        self.fill = 0
        self.index = index  # communication-point index of buffer row 0
        self.last = np.full(len(self.names), np.nan)  # the last row, for the final point

    def row(self) -> np.ndarray:
        """The next row to fill in place (flushing a full chunk first)."""
        if self.fill == len(self.buffer):
            self.flush(final=False)
        r = self.buffer[self.fill]
        self.fill += 1
        return r

    def flush(self, final: bool) -> None:
        block = self.buffer[: self.fill]
        if self.fill:
            for listener in self.listeners:
                listener(block)
            if self.writer:
                k = np.arange(self.index, self.index + self.fill)
                keep = (k % self.every == 0)
                if final:
                    keep[-1] = True  # the last point is always written
                self.writer.write(block[keep])
            self.last = block[-1].copy()
        self.index += self.fill
        self.fill = 0


def atomic_write(path: Path, text: str) -> None:
    path = Path(path)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text, encoding="utf-8")
    os.replace(partial, path)


def read_results(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    """(names, units, rows) of a results.csv."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as f:
            names = f.readline().strip().split(",")
            units = f.readline().strip().split(",")
            rows = np.loadtxt(f, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a results file ({exc})") from None
    if rows.shape[1] != len(names) or len(units) != len(names):
        raise ValueError(f"{path}: {len(names)} names, {len(units)} units and "
                         f"{rows.shape[1]} values per row do not match")
    return names, units, rows
