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

from .dates import COLUMN as DATE_COLUMN
from .dates import with_date
from ..files import atomic_write


class Table:
    def __init__(self, names: list[str], units: list[str], rows: np.ndarray):
        self.names, self.units = list(names), list(units)
        self.rows = np.asarray(rows, float).reshape(-1, len(self.names))
        self.index = {n: i for i, n in enumerate(self.names)}

    def __getitem__(self, name: str) -> np.ndarray:
        return self.rows[:, self.column(name)]

    def __contains__(self, name: str) -> bool:
        return name in self.index

    def __len__(self) -> int:
        return len(self.rows)

    def unit(self, name: str) -> str:
        return self.units[self.column(name)]

    def column(self, name: str) -> int:
        """The index of column ``name``; a KeyError that lists the columns otherwise."""
        try:
            return self.index[name]
        except KeyError:
            raise KeyError(f"no column {name!r} (columns: {', '.join(self.names[:8])}, ...)") \
                from None

    def matching(self, prefix: str) -> list[str]:
        """The names of a vector, e.g. ``matching("plant.y_u")`` -> plant.y_u[1], ..."""
        return [n for n in self.names if n.startswith(prefix + "[")]

    def columns(self, names: list[str]) -> np.ndarray:
        return self.rows[:, [self.index[n] for n in names]]

    def header(self) -> str:
        return csv_header(self.names, self.units)

    def to_csv(self, path: Path, digits: int | None = None, dates=None) -> Path:
        """The table as CSV: every number exact (``repr``), or to ``digits`` significant
        digits (results.csv: :data:`RESULT_DIGITS`). ``dates``: a function of the time
        column (:func:`cosim.results.dates.row_dates`) whose text goes after it, as a date
        column."""
        if dates is None:
            return atomic_write(path, self.header() + format_rows(self.rows, digits))
        header = csv_header(*with_date(self.names, self.units))
        return atomic_write(path, header + format_rows(self.rows, digits,
                                                       dates(self.rows[:, 0])))

    @classmethod
    def from_csv(cls, path: Path) -> "Table":
        path = Path(path)
        try:
            with open(path, encoding="utf-8", newline="") as f:
                reader = csv.reader(f)
                names, units = next(reader), next(reader)
                # results.csv's date column is text, and the time column says the same
                numbers = [i for i, n in enumerate(names) if n != DATE_COLUMN]
                rows = np.loadtxt(f, delimiter=",", ndmin=2,
                                  usecols=numbers if len(numbers) < len(names) else None)
                if len(units) == len(names):
                    names, units = [names[i] for i in numbers], [units[i] for i in numbers]
        except (OSError, ValueError, StopIteration, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: not a results file ({exc or 'empty'})") from None
        if rows.size and rows.shape[1] != len(names) or len(units) != len(names):
            raise ValueError(f"{path}: {len(names)} names, {len(units)} units and "
                             f"{rows.shape[1]} values per row do not match")
        return cls(names, units, rows)


#: results.csv's significant digits: a number reads back within 5e-12 of itself, enough
#: for comparing runs at 1e-10, and a block of rows formats 2.3x faster than with repr
#: (0.20 against 0.46 s for a 31-year run here), which the loop waited for
RESULT_DIGITS = 12


def format_rows(rows: np.ndarray, digits: int | None = None, dates=None) -> str:
    """The CSV lines of ``rows``. ``digits=None``: each number as its ``repr``, the
    shortest text that reads back to the same double (baseline.csv, schedules: files a
    run reads back). Else ``%.{digits}g``, one format operation for the whole block.
    ``dates``: text put after each row's first number (results.csv's date column)."""
    if digits is None:
        return "".join(",".join(map(repr, row)) + "\n" for row in rows.tolist())
    if not rows.size:
        return ""
    number = f"%.{digits}g"
    if dates is None:
        line = ",".join([number] * rows.shape[1]) + "\n"
        return (line * len(rows)) % tuple(rows.ravel().tolist())
    values = np.empty((len(rows), rows.shape[1] + 1), dtype=object)
    values[:, 0], values[:, 1], values[:, 2:] = rows[:, 0], dates, rows[:, 1:]
    line = ",".join([number, "%s"] + [number] * (rows.shape[1] - 1)) + "\n"
    return (line * len(rows)) % tuple(values.ravel().tolist())


def rounded(rows: np.ndarray, digits: int = RESULT_DIGITS) -> np.ndarray:
    """``rows`` as a file written with ``digits`` reads them back."""
    text = format_rows(np.atleast_2d(rows), digits)
    return np.loadtxt(io.StringIO(text), delimiter=",", ndmin=2).reshape(np.shape(rows))


def csv_header(names: list[str], units: list[str]) -> str:
    buffer = io.StringIO()
    w = csv.writer(buffer, lineterminator="\n")
    w.writerow(names)
    w.writerow(units)
    return buffer.getvalue()

