"""The figures' decimation (cosim.results.plots.minmax): no more points than pixel columns, and
every extreme of a chattering signal kept, where plain subsampling loses them."""
from __future__ import annotations

import numpy as np

from cosim.results.plots import MAX_POINTS, minmax, run_ends, runs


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


def test_a_run_beyond_a_pressure_limit_is_stamped_not_physical_on_its_figures():
    from cosim.results.plots import _pyplot, stamp_unphysical
    crossed = {"scenario": "x", "physical": False, "u_min_MPa": -17.56, "u_lower_MPa": 0.0,
               "u_min_time_yr": 28.1, "area_below_max_percent": 31.6,
               "area_below_max_time_yr": 29.0, "area_below_max_km2": 200.0,
               "u_max_MPa": 30.0, "u_upper_MPa": 35.0, "area_above_max_km2": 0.0}
    plt = _pyplot()
    for summary, stamped in ((crossed, True), ({**crossed, "physical": True}, False)):
        fig = plt.figure()
        stamp_unphysical(fig, summary)
        texts = [t.get_text() for t in fig.texts]
        plt.close(fig)
        assert ("NOT PHYSICAL" in texts) is stamped
        assert any(t.startswith("x: not physical: u fell to -17.56 MPa (below u_lower = 0 "
                                "MPa) at 28.1 y") for t in texts) is stamped
