"""The figures' decimation (cosim.plots.minmax): no more points than pixel columns, and
every extreme of a chattering signal kept, where plain subsampling loses them."""
from __future__ import annotations

import numpy as np

from cosim.plots import MAX_POINTS, minmax, run_ends, runs


def chattering(n: int = 11324, seed: int = 0) -> np.ndarray:
    """A slow drift with a +-1 band switching every step or two, and rare spikes, up and
    down (one in every 12th pixel column at most, so that each is its column's extreme)."""
    rng = np.random.default_rng(seed)
    y = np.linspace(0, 5, n) + np.where(rng.random(n) < 0.6, 1.0, -1.0)
    edges = runs(n)
    spikes = edges[:-1][::12] + 3 if edges is not None else np.arange(3, n, 97)
    y[spikes] += rng.choice([-30.0, 30.0], len(spikes)) * rng.uniform(1, 2, len(spikes))
    return y


def test_every_run_keeps_its_minimum_and_maximum_in_order():
    y = chattering()
    edges = runs(len(y))
    drawn = minmax(y, edges)
    assert len(drawn) <= MAX_POINTS
    for r, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        run = y[a:b]
        pair = drawn[2 * r: 2 * r + 2]
        assert sorted(pair) == [run.min(), run.max()]
        # in the order they occur (the first of each, where a value repeats)
        assert (pair[0] == run.min()) == (run.argmin() <= run.argmax())


def test_every_extreme_survives_where_subsampling_loses_them():
    y = chattering()
    drawn = minmax(y, runs(len(y)))
    spikes = np.flatnonzero(np.abs(y - np.linspace(0, 5, len(y))) > 10)
    assert set(y[spikes]) <= set(drawn)  # each spike, up or down
    assert drawn.max() == y.max() and drawn.min() == y.min()
    subsampled = y[:: -(-len(y) // MAX_POINTS)]
    assert not set(y[spikes]) <= set(subsampled)  # what the figures did before


def test_the_abscissa_pairs_each_run_with_its_ends():
    x = np.arange(5000.0)
    edges = runs(len(x))
    ends = run_ends(x, edges)
    assert len(ends) == len(minmax(x, edges)) and np.all(np.diff(ends) >= 0)
    assert ends[0] == 0.0 and ends[-1] == 4999.0
    assert np.array_equal(minmax(x, edges), ends)  # a rising line is its runs' ends


def test_short_columns_are_drawn_as_they_are():
    y = chattering(MAX_POINTS)
    assert runs(len(y)) is None and minmax(y, None) is y
