"""ScenarioSignals: the thin FMI facade over a table of signal samples."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from fmi_facade.slave import TableSlave
from fmi_facade.variables import Var, VariableTable
from reservoir.regions import N_R_MAX, output_regions

MODEL_IDENTIFIER = "ScenarioSignals"
TABLE_FILE = "signals.csv"


def signal_names(m_u: int, n_wells: int) -> list[str]:
    return [f"r_u[{i + 1}]" for i in range(m_u)] + ["r_R[1]"] \
        + [f"D[{r + 1}]" for r in range(N_R_MAX)] + [f"Q_ff[{j + 1}]" for j in range(n_wells)]


def signals_table() -> VariableTable:
    regions = output_regions()
    m_u, n = regions.m - 1, regions.n
    units = ["Pa"] * m_u + ["1/s"] + ["m3/s"] * (N_R_MAX + n)
    what = ["pressure reference"] * m_u + ["seismicity-rate reference"] \
        + ["demand row"] * N_R_MAX + ["feedforward well rate"] * n
    return VariableTable([Var(v, "output", "discrete", u, f"{w} {v} (piecewise constant "
                              f"from {TABLE_FILE})", depends_on=(), initial_depends_on=())
                          for v, u, w in zip(signal_names(m_u, n), units, what)])


class ScenarioSignals(TableSlave):
    TABLE = signals_table()
    DIGEST = output_regions().digest
    description = "Scenario references and demand from a table (induced-seismicity toolkit)"

    def build(self) -> None:
        if getattr(self, "samples", None) is not None:
            return
        path = Path(self.resources or ".") / TABLE_FILE
        try:
            data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        except (OSError, ValueError) as exc:
            raise ValueError(f"cannot read {path}: {exc}") from None
        if data.shape[1] != len(self.TABLE) + 1 or not np.all(np.isfinite(data)) \
                or np.any(np.diff(data[:, 0]) <= 0):
            raise ValueError(f"{path}: expected increasing times and {len(self.TABLE)} "
                             f"finite columns after them")
        self.times, self.samples = data[:, 0], data[:, 1:]

    def _at(self, t: float) -> None:
        k = int(np.searchsorted(self.times, t + 1e-6 * max(1.0, abs(t)), side="right")) - 1
        self.values[:] = self.samples[max(k, 0)]

    def initial_outputs(self) -> None:
        self.values[:] = self.samples[0]  # initialization mode: the table's first row

    def initialized(self) -> None:
        self._at(self.time)

    def advance(self, t: float, h: float) -> str | None:
        self._at(t + h)
        return None

    def model_arrays(self) -> dict[str, np.ndarray]:
        return {}

    def restore_arrays(self, arrays) -> None:
        self._at(self.time)
