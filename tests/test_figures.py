"""What the figures must show: the references on top of the curves, the legends clear of
the data, the error norm's axis on the run's errors, the regions' shares in colours that
can be told apart, counts on linear axes (a log panel apart), the observed total as the
one value it is, the seismicity clock's reset marked, and the map of where the events
fell."""
import numpy as np
import pytest
from matplotlib.colors import to_rgb

import cosim
from cosim.results import plots


def drawn_figures(r, folder) -> dict:
    """The figures of ``r`` by name, as matplotlib drew them (not saved)."""
    drawn = {}

    def keep(fig, path, layout=True, summary=None):
        drawn[path.stem] = fig
        return path
    mp = pytest.MonkeyPatch()
    mp.setattr(plots, "_save", keep)
    try:
        plots.plot_result(r, folder)
    finally:
        mp.undo()
    return drawn


@pytest.fixture(scope="module")
def figures(short_scenario, fmu_dir, tmp_path_factory):
    r = cosim.simulate(short_scenario, fmus=fmu_dir)
    return r, drawn_figures(r, tmp_path_factory.mktemp("figures"))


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


def test_the_well_rates_leave_a_band_for_the_legend_above_every_curve(figures):
    r, drawn = figures
    ax = drawn["wells"].axes[0]
    top = max(float(r[n].max()) for n in r.names if n.startswith("controller.Q["))
    bottom = min(float(r[n].min()) for n in r.names if n.startswith("controller.Q["))
    low, high = ax.get_ylim()
    assert high - top >= 0.2 * (top - bottom)
    assert ax.get_legend()._loc == 9  # upper center, in that band


def test_the_error_norms_axis_starts_at_the_runs_errors_not_at_t0(figures):
    r, drawn = figures
    ax = drawn["error_norm"].axes[0]
    y = ax.get_lines()[0].get_ydata()
    assert ax.get_ylim()[0] >= 0.4 * float(np.min(y[1:][y[1:] > 1e-12]))


def test_the_regions_shares_have_colours_apart_and_none_grey(figures):
    r, drawn = figures
    shares = [line for line in drawn["events"].axes[1].get_lines()
              if line.get_label() != "whole reservoir"]
    colours = [np.array(to_rgb(line.get_color())) for line in shares]
    assert len(shares) == len(r.summary["events_by_region"])
    for i, a in enumerate(colours):
        assert np.ptp(a) > 0.2  # not a grey
        for b in colours[i + 1:]:
            assert np.abs(a - b).sum() > 0.3


def test_counts_are_on_linear_axes_with_the_shares_on_a_log_panel_apart(figures):
    """A symlog axis bent the straight R* t line where it crossed 1 event."""
    r, drawn = figures
    for fig in drawn.values():
        assert all(ax.get_yscale() != "symlog" for ax in fig.axes)
    linear, log = drawn["events"].axes
    assert linear.get_yscale() == "linear" and log.get_yscale() == "log"
    background = [line for line in linear.get_lines() if "R* t" in line.get_label()][0]
    x, y = background.get_xdata(), background.get_ydata()
    slope = np.diff(y) / np.diff(x)
    assert np.ptp(slope) <= 1e-9 * np.max(slope)  # drawn straight: R* t in data coordinates


@pytest.fixture(scope="module")
def history_figures(fmu_dir, tmp_path_factory):
    r = cosim.simulate("history", fmus=fmu_dir, stop="30y")
    return r, drawn_figures(r, tmp_path_factory.mktemp("history"))


def test_history_marks_the_clock_reset_and_draws_the_observed_total_as_one_value(
        history_figures):
    r, drawn = history_figures
    rate, counts = drawn["history"].axes[2], drawn["history"].axes[3]
    reset = 1963 + r.summary["seismicity_start_time_s"] / plots.SECONDS_PER_YEAR
    for ax in (rate, counts):
        assert any(np.allclose(line.get_xdata(), reset) for line in ax.get_lines())
    observed = [line for line in counts.get_lines() if "observed" in line.get_label()]
    assert len(observed) == 1 and len(observed[0].get_xdata()) == 1  # a point, not a line
    assert observed[0].get_ydata()[0] == plots.OBSERVED_EVENTS
    assert any("not in this repository" in t.get_text() for t in counts.texts)


def test_the_figure_process_takes_the_runs_regions_and_builds_no_mesh(tmp_path):
    """cosim run sends the output regions it computed to the process that draws its
    figures (reservoir.regions.known, remember): that process then imports no
    scikit-fem and discretises nothing (it did, 0.45 s after the loop, where no stored
    discretisation was set)."""
    import pickle
    import subprocess
    import sys

    from reservoir import regions
    mine = regions.output_regions()
    (tmp_path / "known.pickle").write_bytes(pickle.dumps(regions.known()))
    code = f"""
import pickle, sys
from reservoir import regions
regions.remember(pickle.loads(open({str(tmp_path / "known.pickle")!r}, "rb").read()))
r = regions.output_regions()
print(r.names, r.incidence.tolist(), "skfem" in sys.modules, "scipy.spatial" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == f"{mine.names} {mine.incidence.tolist()} False False"


def test_a_log_axis_is_labelled_in_powers_of_ten_as_plain_text():
    """The decades as text (no mathtext to parse for each figure), and a value that is
    no power of ten as itself."""
    assert [plots._decade(v) for v in (1e-3, 1.0, 100.0, 1e12)] == ["10⁻³", "10⁰", "10²",
                                                                    "10¹²"]
    assert plots._decade(2.0) == "2" and plots._decade(0.0) == ""
