"""Resident memory stays flat over 10^5 co-simulation steps through both FMUs."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cosim.observers import Observer
from cosim.simulation import run_closed_loop
from cosim.scenario import load_scenario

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
            samples.append((rows[-1, 0] / 3600.0, _rss_bytes()))
    summary = run_closed_loop(s, fmus=fmu_dir, observers=[Probe()], record=False).summary
    assert summary["steps"] == 100_000
    steps, rss = np.array(samples).T
    half = steps >= steps[-1] / 2
    slope = np.polyfit(steps[half], rss[half], 1)[0]  # bytes per step, second half
    assert slope * 100_000 < 4e6, (slope, rss[-1] - rss[0])
