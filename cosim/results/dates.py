"""results.csv's ``date`` column: each row's calendar date, the scenario's ``start`` plus
the row's ``time``, in ISO 8601 (``1991-12-01``; with a time of day, ``...T06:00:00``,
when the step is not whole days).

On the proleptic Gregorian calendar, whatever the production data's calendar (decimal
years of 365.25 days, :mod:`reservoir.production`): the FMUs' clock counts seconds, and a
date is where those seconds fall. Over a 31-year run the two calendars' month starts
differ by a day or two; the first row is the scenario's ``start`` exactly.
"""
from __future__ import annotations

import datetime as dt

import numpy as np

COLUMN, UNIT = "date", "ISO 8601"


def row_dates(start: dt.date, step: float):
    """A function: the rows' ``time`` [s since ``start``] -> their dates as text. Whole
    days when the step is whole days, else whole seconds, else milliseconds."""
    unit = "D" if step % 86400 == 0 else "s" if step % 1 == 0 else "ms"
    seconds_per_unit = {"D": 86400.0, "s": 1.0, "ms": 1e-3}[unit]
    origin = np.datetime64(start, unit)

    def dates(seconds: np.ndarray) -> np.ndarray:
        ticks = np.rint(np.asarray(seconds) / seconds_per_unit).astype(np.int64)
        return np.datetime_as_string(origin + ticks.astype(f"timedelta64[{unit}]"))
    return dates


def with_date(names: list[str], units: list[str]) -> tuple[list[str], list[str]]:
    """A results header's names and units with the date column after ``time``."""
    return [names[0], COLUMN, *names[1:]], [units[0], UNIT, *units[1:]]
