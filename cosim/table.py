"""Named columns with units: what a run returns and what its CSV files hold.

A CSV of ours has a first header line of column names (``time`` in s since the run's
start, then ``instance.variable``), a second of SI units, then one row per recorded
communication point. Names are written with the csv module, so a name with a comma
(``B0_incidence[6,28]``) is quoted, and read back the same way.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from .files import atomic_write


class Table:
    def __init__(self, names: list[str], units: list[str], rows: np.ndarray):
        self.names, self.units = list(names), list(units)
        self.rows = np.asarray(rows, float).reshape(-1, len(self.names))
        self.index = {n: i for i, n in enumerate(self.names)}

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.rows[:, self.index[name]]
        except KeyError:
            raise KeyError(f"no column {name!r} (columns: {', '.join(self.names[:8])}, ...)") \
                from None

    def __contains__(self, name: str) -> bool:
        return name in self.index

    def __len__(self) -> int:
        return len(self.rows)

    def unit(self, name: str) -> str:
        return self.units[self.index[name]]

    def matching(self, prefix: str) -> list[str]:
        """The names of a vector, e.g. ``matching("plant.y_u")`` -> plant.y_u[1], ..."""
        return [n for n in self.names if n.startswith(prefix + "[")]

    def columns(self, names: list[str]) -> np.ndarray:
        return self.rows[:, [self.index[n] for n in names]]

    def header(self) -> str:
        return csv_header(self.names, self.units)

    def to_csv(self, path: Path) -> Path:
        return atomic_write(path, self.header() + format_rows(self.rows))

    @classmethod
    def from_csv(cls, path: Path) -> "Table":
        path = Path(path)
        try:
            with open(path, encoding="utf-8", newline="") as f:
                reader = csv.reader(f)
                names, units = next(reader), next(reader)
                rows = np.loadtxt(f, delimiter=",", ndmin=2)
        except (OSError, ValueError, StopIteration, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not a results file ({exc or 'empty'})") from None
        if rows.size and rows.shape[1] != len(names) or len(units) != len(names):
            raise ValueError(f"{path}: {len(names)} names, {len(units)} units and "
                             f"{rows.shape[1]} values per row do not match")
        return cls(names, units, rows)


def format_rows(rows: np.ndarray) -> str:
    """The CSV lines of ``rows``, each number as its ``repr``: the shortest text that
    reads back to the same double, so a file compares to its run to 1e-16."""
    return "".join(",".join(map(repr, row)) + "\n" for row in rows.tolist())


def csv_header(names: list[str], units: list[str]) -> str:
    buffer = io.StringIO()
    w = csv.writer(buffer, lineterminator="\n")
    w.writerow(names)
    w.writerow(units)
    return buffer.getvalue()

