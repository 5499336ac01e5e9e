"""A sweep's figures, drawn again by ``cosim plot`` from its folder: histograms of the
metrics with their axes named and the wall time left out, the envelope titled, its
pressures named by town, its legends above the bands."""
import json

import numpy as np
import pytest

from cosim import cli
from cosim.results import plots
from cosim.scenarios.reader import load_scenario
from cosim.studies.sweep import HEADER, METRICS, SAMPLES
from reservoir.regions import output_regions


def _sweep_folder(folder, samples=12):
    s = load_scenario("scenario-1")
    folder.mkdir()
    (folder / HEADER).write_text(json.dumps({"scenario": s.to_json(), "seed": 0}))
    m_u = output_regions().m - 1
    rng = np.random.default_rng(0)
    with open(folder / SAMPLES, "w") as f:
        for i in range(samples):
            t = np.arange(13) * 30 * 86400.0
            series = np.column_stack([t, *(19e6 - 1e5 * (j + 1) * t / t[-1] + rng.normal(0, 1e4)
                                           for j in range(m_u)),
                                      np.full(13, 3e-8 * (1 + 0.1 * rng.normal())),
                                      np.linspace(0, 2 + rng.random(), 13)])
            record = {"sample": i, "factors": {"diffusivity": 1 + 0.1 * rng.normal()},
                      "series": series.tolist(), "conditions_held": True}
            record.update({m: float(rng.random()) for m in METRICS})
            f.write(json.dumps(record) + "\n")


def test_plot_redraws_a_sweep_folder_with_named_axes(tmp_path, monkeypatch, capsys):
    _sweep_folder(tmp_path / "sweep")
    drawn = {}
    save = plots._save

    def keep(fig, path, layout=True):
        drawn[path.stem] = [(ax.get_xlabel(), ax.get_ylabel(), ax.get_title(),
                             ax.get_legend()) for ax in fig.axes if ax.axison]
        return save(fig, path, layout)
    monkeypatch.setattr(plots, "_save", keep)
    import cosim.studies.sweep_plots
    monkeypatch.setattr(cosim.studies.sweep_plots, "_save", keep)
    # both figures here, where keep() sees them (they are drawn in two processes)
    monkeypatch.setattr(cosim.studies.sweep_plots, "split", lambda jobs: [j() for j in jobs])
    assert cli.main(["plot", str(tmp_path / "sweep")]) == 0
    assert (tmp_path / "sweep" / "distributions.png").stat().st_size > 10_000
    hists = drawn["distributions"]
    assert [x for x, *_ in hists] == [m for m in METRICS if m != "wall_time_s"]
    assert all(y == "samples" for _, y, *_ in hists)
    envelope = drawn["envelope"]
    assert "12 samples" in envelope[0][2]
    towns = [t.get_text() for t in envelope[0][3].get_texts()]
    assert towns == list(output_regions().names[:-1])
    assert all(legend is not None for *_, legend in envelope)


def test_plot_of_a_folder_that_is_no_sweep_says_so(tmp_path, capsys):
    (tmp_path / HEADER).write_text("{}")
    assert cli.main(["plot", str(tmp_path)]) == 1
    assert "not a sweep's header" in capsys.readouterr().err

