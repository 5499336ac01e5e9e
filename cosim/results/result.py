"""What :func:`cosim.simulate` returns: the recorded columns with their units, the
uncontrolled baseline, the summary, and the scenario as run.

    r = cosim.simulate("scenario-1")
    r["plant.y_u[1]"]          # Pa, one value per recorded communication point
    r.time, r.years            # s since the start; decimal years on the data's calendar
    r.summary["events"]        # whole-reservoir events over the run
    r.plot("out/")             # the PNG figures
    r.events_map.density_per_km2()  # where the events fell (cosim.results.event_map)
    r.save("out/")             # results.csv, baseline.csv, event_map.npz, summary.json
"""
from __future__ import annotations

import datetime as dt
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from reservoir.production import EPOCH_YEAR
from reservoir.units import SECONDS_PER_YEAR

from .dates import row_dates
from .event_map import FILE as EVENT_MAP_FILE
from .event_map import EventMap
from ..files import atomic_write
from ..scenarios.scenario import Scenario
from .table import RESULT_DIGITS, Table
from ..write_errors import naming


@dataclass
class Result:
    table: Table  # the recorded rows: time [s since the start], then instance.variable
    summary: dict
    scenario: Scenario | None = None  # None when read back from a folder
    baseline: Table | None = None  # closed loop: the uncontrolled plant over the same grid
    #: where the events fell (:mod:`cosim.results.event_map`); None for a plant that keeps none
    events_map: EventMap | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.table[name]

    def __contains__(self, name: str) -> bool:
        return name in self.table

    @property
    def names(self) -> list[str]:
        return self.table.names

    def unit(self, name: str) -> str:
        return self.table.unit(name)

    @property
    def time(self) -> np.ndarray:
        return self.table["time"]

    @property
    def years(self) -> np.ndarray:
        return EPOCH_YEAR + (self.summary["start_time_s"] + self.time) / SECONDS_PER_YEAR

    @property
    def dates(self) -> np.ndarray:
        """Each row's calendar date as ISO 8601 text, results.csv's date column
        (:mod:`cosim.results.dates`)."""
        dates = self._dates()
        if dates is None:
            raise KeyError("this result's summary has no start_date and step_s")
        return dates(self.time)

    def _dates(self):
        if "start_date" not in self.summary or "step_s" not in self.summary:
            return None
        return row_dates(dt.date.fromisoformat(self.summary["start_date"]),
                         self.summary["step_s"])

    def plot(self, out_dir: Path, processes: int = 1) -> list[Path]:
        from .plots import plot_result
        return plot_result(self, Path(out_dir), processes)

    def plot_map(self, path: Path) -> Path:
        """``map.png`` (:mod:`cosim.results.map_figure`): the geometry and mesh, and where the
        run's events fell against the fitted density."""
        if self.events_map is None:
            raise ValueError("this result has no event map (its plant keeps none, or it "
                             "was saved before plants kept one: run it again)")
        from .map_figure import plot_map
        return plot_map(self.events_map, Path(path), self.summary.get("scenario", ""),
                        self.summary)

    def save(self, out_dir: Path, results: bool = True) -> Path:
        """Write ``results.csv`` (to 12 significant digits; not if ``results`` is False,
        e.g. when an observer already streamed it), ``baseline.csv`` (exact: a resumed
        run reads it back), ``event_map.npz`` and ``summary.json``."""
        out_dir = Path(out_dir)
        with naming(out_dir):
            out_dir.mkdir(parents=True, exist_ok=True)
        if results:
            with naming(out_dir / "results.csv"):
                self.table.to_csv(out_dir / "results.csv", RESULT_DIGITS, self._dates())
        if self.baseline is not None:
            with naming(out_dir / "baseline.csv"):
                self.baseline.to_csv(out_dir / "baseline.csv")
        if self.events_map is not None:
            with naming(out_dir / EVENT_MAP_FILE):
                self.events_map.save(out_dir)
        with naming(out_dir / "summary.json"):
            atomic_write(out_dir / "summary.json", json.dumps(self.summary, indent=2) + "\n")
        return out_dir

    @classmethod
    def load(cls, out_dir: Path) -> "Result":
        out_dir = Path(out_dir)
        try:
            summary = json.loads((out_dir / "summary.json").read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{out_dir / 'summary.json'}: cannot read a run summary "
                             f"({exc})") from None
        problem = _summary_problem(summary)
        if problem:  # the figures read these: a bare KeyError or TypeError otherwise
            raise ValueError(f"{out_dir / 'summary.json'}: not a run summary ({problem})")
        baseline = out_dir / "baseline.csv"
        events_map = EventMap.load(out_dir) if (out_dir / EVENT_MAP_FILE).exists() else None
        return cls(Table.from_csv(out_dir / "results.csv"), summary, None,
                   Table.from_csv(baseline) if baseline.exists() else None, events_map)


#: what the figures read of a summary, by kind
_NEEDED = {"history": ("scenario",),
           "open-loop": ("scenario", "step_s", "events", "events_uncontrolled",
                         "events_background", "background_rate_events_per_yr"),
           "closed-loop": ("scenario", "step_s", "ordering", "events", "events_uncontrolled",
                           "events_background", "background_rate_events_per_yr")}


def _summary_problem(summary) -> str | None:
    if not isinstance(summary, dict):
        return f"expected a JSON object, got {type(summary).__name__}"
    kind = summary.get("kind")
    if kind not in _NEEDED:
        return f"kind {kind!r} is none of {', '.join(_NEEDED)}"
    for key in ("start_time_s",) + _NEEDED[kind]:
        if key not in summary:
            return f"no {key!r}"
    if isinstance(summary["start_time_s"], bool) or \
            not isinstance(summary["start_time_s"], (int, float)):
        return f"start_time_s is {summary['start_time_s']!r}, not a number"
    return None
