"""A one-line progress bar with an ETA on stderr: the command line's, and
``cosim.simulate(progress=True)``'s."""
from __future__ import annotations

import sys
import time


class Progress:
    """A one-line progress bar with ETA on stderr (only on a terminal unless forced)."""

    def __init__(self, label: str, enabled: bool):
        self.label, self.enabled, self.first = label, enabled, None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.first is None or done < self.first[1]:
            self.first = (time.perf_counter(), done)
        start, done0 = self.first
        rate = (done - done0) / (time.perf_counter() - start) if done > done0 else 0.0
        eta = f"ETA {(total - done) / rate:5.1f} s" if rate else "ETA    ... "  # no rate yet
        filled = int(30 * done / total)
        print(f"\r{self.label} [{'#' * filled}{'.' * (30 - filled)}] {100 * done / total:5.1f}% "
              f"{eta}", end="", file=sys.stderr, flush=True)
        if done >= total:
            print(file=sys.stderr)
