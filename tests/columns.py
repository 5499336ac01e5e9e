"""Comparing two runs column by column, for the tests that hold a run through the FMUs
(whose steps run in C) against the pure numpy model or loop."""
from __future__ import annotations

import numpy as np


def column_scale(names: list[str], rows: np.ndarray, j: int) -> float:
    """The size a difference in column ``j`` is measured against: its largest entry, or
    for a demand residual W Q - D, which is round-off of terms as large as the demand,
    the largest demand of its row."""
    name = names[j]
    scale = np.abs(rows[:, j]).max()
    if "demand_residual[" in name:
        demand = name.replace("demand_residual[", "D[")
        if demand in names:
            scale = max(scale, np.abs(rows[:, names.index(demand)]).max())
    return max(scale, 1e-300)


def assert_columns_close(names: list[str], a: np.ndarray, b: np.ndarray, rtol: float) -> None:
    """max_t |a - b| <= rtol * scale, column by column (:func:`column_scale` of b)."""
    assert a.shape == b.shape
    for j, name in enumerate(names):
        error = np.abs(a[:, j] - b[:, j]).max()
        assert error <= rtol * column_scale(names, b, j), (name, error)
