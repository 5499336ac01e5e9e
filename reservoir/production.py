"""Historical extraction: the demand f(t) and the uncontrolled well fluxes.

Times are seconds since the model epoch, 1 January 1963 (the first year of the data),
with Julian years: t(y) = (y - 1963) * 365.25 d. Production is read as bcm/yr of gas at
surface conditions, held constant over each calendar year, and converted to a reservoir
volume flux by one effective factor (see :data:`RESERVOIR_M3_PER_SURFACE_M3`).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .units import SECONDS_PER_YEAR

EPOCH_YEAR = 1963
DEFAULT_PRODUCTION = Path(__file__).parent / "data" / "groningen_production.csv"

#: Effective reservoir volume per surface volume of gas [m^3/m^3]. One number for the
#: whole history, chosen so that the reservoir-average pressure of the default plant
#: (beta = 5.7e-4 1/MPa, h = 200 m, A = 886 km^2) falls from 35 MPa in 1963 to about
#: 8 MPa in 2023, as in the paper's fig:uvalidation:
#:   27 MPa * beta h A / 2308 bcm = 1.17e-3.
#: It lumps the gas formation volume factor with the paper's mixture compressibility.
RESERVOIR_M3_PER_SURFACE_M3 = 1.17e-3


def year_to_seconds(year):
    """Seconds since the epoch for a decimal year (1991.917 is 1 December 1991); scalars
    or arrays."""
    return (np.asarray(year, float) - EPOCH_YEAR) * SECONDS_PER_YEAR


def date_to_seconds(year: int, month: int = 1) -> float:
    return year_to_seconds(year + (month - 1) / 12)


class ProductionFileError(ValueError):
    """A production CSV that cannot be used; the message names the file and the line."""


@dataclass(frozen=True)
class ProductionHistory:
    """Annual production, constant over each calendar year."""

    years: np.ndarray  # first day of each year, decimal
    bcm_per_year: np.ndarray

    @property
    def start(self) -> float:
        return year_to_seconds(self.years[0])

    @property
    def end(self) -> float:
        return year_to_seconds(self.years[-1] + 1)

    def surface_rate(self, t: np.ndarray | float) -> np.ndarray:
        """f(t) [surface m^3/s] (zero outside the data)."""
        y = EPOCH_YEAR + np.asarray(t, float) / SECONDS_PER_YEAR
        k = np.searchsorted(self.years, y, side="right") - 1
        inside = (k >= 0) & (y < self.years[-1] + 1)
        rate = np.where(inside, self.bcm_per_year[np.clip(k, 0, len(self.years) - 1)], 0.0)
        return rate * 1e9 / SECONDS_PER_YEAR

    def mean_reservoir_rate(self, t0, t1, factor: float = RESERVOIR_M3_PER_SURFACE_M3):
        """Average total extraction over [t0, t1] [m^3/s]: exact volume, whatever the step.
        Scalars or arrays of interval ends."""
        return factor * (self.cumulative_surface_volume(t1)
                         - self.cumulative_surface_volume(t0)) / (np.asarray(t1) - t0)

    def cumulative_surface_volume(self, t):
        """int_start^t f dt [surface m^3], exact for the piecewise-constant rate."""
        edges = year_to_seconds(np.append(self.years, self.years[-1] + 1))
        rates = self.bcm_per_year * 1e9 / SECONDS_PER_YEAR
        overlap = np.clip(np.asarray(t, float)[..., None] - edges[:-1], 0.0, np.diff(edges))
        return overlap @ rates


def load_production(path: str | Path = DEFAULT_PRODUCTION) -> ProductionHistory:
    path = Path(path)
    # No message quotes the file: it may be any file the user can name (production =
    # "/etc/passwd" echoed one of its lines).
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ProductionFileError(f"{path}: not a production CSV (not UTF-8 text at byte "
                                  f"{exc.start})") from None
    except OSError as exc:
        raise ProductionFileError(f"{path}: cannot read production file "
                                  f"({exc.strerror or exc})") from None
    years, values = [], []
    rows = csv.reader(line for line in text.splitlines() if line.strip() and not line.startswith("#"))
    for lineno, row in enumerate(rows, start=1):
        if lineno == 1 and row and not row[0].strip().lstrip("-").isdigit():
            continue  # header
        try:
            year, value = int(row[0]), float(row[1])
        except (IndexError, ValueError):
            raise ProductionFileError(f"{path}: data row {lineno}: expected 'year,bcm_per_year' "
                                      f"({_what_is_wrong(row)})") from None
        if not np.isfinite(value) or value < 0:
            raise ProductionFileError(f"{path}: year {year}: production must be a finite "
                                      f"non-negative number, got {value!r}")
        if years and year != years[-1] + 1:
            raise ProductionFileError(f"{path}: year {year}: years must be consecutive "
                                      f"(previous {years[-1]})")
        years.append(year)
        values.append(value)
    if not years:
        raise ProductionFileError(f"{path}: no data rows")
    return ProductionHistory(np.array(years, float), np.array(values))


def _what_is_wrong(row: list[str]) -> str:
    """What a data row lacks, in words that quote none of it."""
    if len(row) < 2:
        return f"the row has {len(row)} field{'' if len(row) == 1 else 's'}"
    try:
        int(row[0])
    except ValueError:
        return "its year is not an integer"
    return "its production is not a number"


OBSERVED_EVENTS = 712  # paper, section 4.1: Dec 1991 to Jan 2023
WINDOW = (date_to_seconds(1991, 12), date_to_seconds(2023, 1))


def history_steps(production: ProductionHistory, step: float, stop: float, n_wells: int,
                  factor: float = RESERVOIR_M3_PER_SURFACE_M3, start: float | None = None):
    """The grid t_k = start + k H (start defaults to the start of the data), its last step
    shortened so that it ends exactly at ``stop``, and, per step, the well fluxes that
    extract exactly the produced volume of [t_k, t_k+1], spread equally over the wells:
    ``(t, fluxes)`` with ``fluxes`` of shape (len(t) - 1, n_wells)."""
    start = production.start if start is None else float(start)
    n = max(1, int(np.ceil((stop - start) / step - 1e-9)))
    t = start + step * np.arange(n + 1)
    t[-1] = stop
    rates = production.mean_reservoir_rate(t[:-1], t[1:], factor)
    fluxes = np.repeat(-np.asarray(rates, float)[:, None] / n_wells, n_wells, axis=1)
    return t, fluxes
