"""What the closed-loop figures must show: the references on top of the curves, the
legends clear of the data, the error norm's axis on the run's errors, and the regions'
shares in colours that can be told apart."""
import numpy as np
import pytest
from matplotlib.colors import to_rgb

import cosim
from cosim import plots


@pytest.fixture(scope="module")
def figures(short_scenario, fmu_dir, tmp_path_factory):
    r = cosim.simulate(short_scenario, fmus=fmu_dir)
    drawn = {}

    def keep(fig, path):
        drawn[path.stem] = fig
        return path
    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "_save", keep)
    try:
        plots.plot_result(r, tmp_path_factory.mktemp("figures"))
    finally:
        mp.undo()
    return r, drawn


def test_the_references_are_drawn_over_the_pressures_with_room_for_the_legend(figures):
    r, drawn = figures
    ax = drawn["outputs"].axes[0]
    solid = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
    dashed = [line for line in ax.get_lines() if line.get_linestyle() != "-"]
    assert len(solid) == 5 and dashed
    assert min(d.get_zorder() for d in dashed) > max(s.get_zorder() for s in solid)
    top = max(float(np.max(s.get_ydata())) for s in solid)
    low, high = ax.get_ylim()
    assert high - top >= 0.2 * (top - low)  # the legend's band above every curve


def test_the_error_norms_axis_starts_at_the_runs_errors_not_at_t0(figures):
    r, drawn = figures
    ax = drawn["error_norm"].axes[0]
    y = ax.get_lines()[0].get_ydata()
    assert ax.get_ylim()[0] >= 0.4 * float(np.min(y[1:][y[1:] > 1e-12]))


def test_the_regions_shares_have_colours_apart_and_none_grey(figures):
    r, drawn = figures
    shares = [line for line in drawn["events"].axes[0].get_lines()
              if line.get_label().startswith("share of")]
    colours = [np.array(to_rgb(line.get_color())) for line in shares]
    assert len(shares) == len(r.summary["events_by_region"])
    for i, a in enumerate(colours):
        assert np.ptp(a) > 0.2  # not a grey
        for b in colours[i + 1:]:
            assert np.abs(a - b).sum() > 0.3
