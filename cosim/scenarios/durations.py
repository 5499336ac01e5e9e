"""Durations on the command line: ``6h``, ``1d``, ``30d``, ``6mo``, ``5y`` or seconds."""
from __future__ import annotations

import math
import re

from reservoir.units import SECONDS_PER_YEAR

UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0, "d": 86400.0, "w": 7 * 86400.0,
         "mo": SECONDS_PER_YEAR / 12, "y": SECONDS_PER_YEAR, "yr": SECONDS_PER_YEAR}
_PATTERN = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-z]*)\s*$")


def parse_duration(text: str, option: str | None = None) -> float:
    """Seconds in ``text``; a bare number is seconds. Raises ValueError naming the text,
    and ``option`` (what the user typed it into, e.g. ``--step``) when given."""
    where = f"{option}: " if option else ""
    m = _PATTERN.match(str(text))
    unit = m.group(2) if m else None
    if not m or (unit and unit not in UNITS):
        raise ValueError(f"{where}invalid duration {text!r}: use a number and one of "
                         f"{', '.join(UNITS)} (e.g. 6h, 1d, 30d, 6mo, 5y)")
    seconds = float(m.group(1)) * UNITS[unit or "s"]
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"{where}invalid duration {text!r}: must be positive")
    return seconds


def shown_duration(seconds: float) -> str:
    """``seconds`` in the largest unit of at least one, to 4 significant digits
    (``10.33y``, ``1d``, ``0.5s``): as a user types a duration."""
    for unit in ("y", "d", "h", "min"):
        if seconds >= UNITS[unit]:
            return f"{seconds / UNITS[unit]:.4g}{unit}"
    return f"{seconds:.4g}s"
