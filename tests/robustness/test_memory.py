"""Resident memory stays flat over 10^5 co-simulation steps through both FMUs."""
from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest

from cosim.results.observers import Observer
from cosim.scenarios.reader import load_scenario
from cosim.engine.simulation import run_closed_loop

pytestmark = pytest.mark.long


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096


def test_rss_is_flat_over_100k_steps(fmu_dir):
    s = load_scenario("scenario-1").with_options(step=3600.0, duration=100_000 * 3600.0)
    s = replace(s, spin_up=False)
    samples = []

    class Probe(Observer):
        def on_block(self, k0, rows):  # every chunk of 2048 steps
            samples.append((rows[-1, 0] / 3600.0, _rss_bytes(), len(rows)))
    summary = run_closed_loop(s, fmus=fmu_dir, observers=[Probe()], record=False).summary
    assert summary["steps"] == 100_000
    steps, rss, rows = np.array(samples).T
    # Only the full chunks: the last, partial one is flushed after the stepping loop has
    # returned, not in the steady state (its resident set read megabytes lower here), and
    # a fit through it could hide a leak.
    full = rows == rows.max()
    steps, rss = steps[full], rss[full]
    half = steps >= steps[-1] / 2
    slope = np.polyfit(steps[half], rss[half], 1)[0]  # bytes per step, second half
    # A step that kept one new Python object would grow by at least the smallest one,
    # sys.getsizeof(object()) = 16 B, i.e. 0.8 MB over the 50 000 steps of the fit; the
    # resident set moves in 4 KiB pages, under 0.1 B/step over that span. Less than half
    # an object per step:
    assert slope < sys.getsizeof(object()) / 2, (slope, rss[-1] - rss[0])
