"""Which columns a run records (``--outputs PATTERN ...``, ``simulate(outputs=[...])``).

Names or glob patterns, as fmpy's ``output=``: ``plant.y_u*``, ``controller.Q[1]`` (an
index in brackets is literal, not a glob class).
``time`` is always recorded. Without patterns a run records every column but those of
the demand rows it does not use (``controller.D[2]`` and ``controller.demand_residual[2]``
of a one-row scenario, 0 throughout; ``--outputs '*'`` keeps them). The observers, the
metrics among them, see every column whatever is recorded: only results.csv and the
result's table are cut.
"""
from __future__ import annotations

import difflib
import re
from fnmatch import fnmatchcase

from reservoir.regions import N_R_MAX

from ..scenarios.scenario import ScenarioError


def literal_indices(pattern: str) -> str:
    """``pattern`` with its indices literal: ``Q[1]`` names Q[1], not a class of "1"."""
    return re.sub(r"\[(\d+(?:,\d+)*)\]", r"[[]\1]", pattern)


def recorded(columns: list[str], patterns, n_r: int) -> list[int] | None:
    """The indices of the recorded columns (None: all of them)."""
    patterns = [literal_indices(p) for p in patterns]
    if not patterns:
        unused = {f"controller.{v}[{r + 1}]" for r in range(n_r, N_R_MAX)
                  for v in ("D", "demand_residual")}
        kept = [i for i, c in enumerate(columns) if c not in unused]
        return None if len(kept) == len(columns) else kept
    unmatched = [p for p in patterns if not any(fnmatchcase(c, p) for c in columns)]
    if unmatched:
        typed = unmatched[0].replace("[[]", "[")
        close = difflib.get_close_matches(typed, columns, n=3)
        raise ScenarioError(f"outputs: {typed!r} matches no column of the run"
                            + (f" (did you mean {', '.join(close)}?)" if close else "")
                            + "; cosim info plant / controller lists the variables")
    return [i for i, c in enumerate(columns)
            if i == 0 or any(fnmatchcase(c, p) for p in patterns)]
