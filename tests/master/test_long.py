"""Full 31-year scenarios and the H and mesh studies (marked ``long``: CI runs them,
``pytest -m 'not long'`` skips them)."""
from __future__ import annotations

import numpy as np
import pytest

from cosim import closed_loop
from cosim.convergence import mesh_convergence
from cosim.results import read_results
from cosim.run import run_closed_loop
from cosim.scenario import load_scenario

pytestmark = pytest.mark.long


@pytest.mark.parametrize("name", ["scenario-1", "scenario-2"])
def test_full_scenario_through_the_fmus(name, fmu_dir, tmp_path):
    s = load_scenario(name)
    summary = run_closed_loop(s, fmu_dir, tmp_path / "fmu")
    run_closed_loop(s, fmu_dir, tmp_path / "pure", engine="inprocess")
    (names, _, a), (_, _, b) = (read_results(tmp_path / d / "results.csv")
                                for d in ("fmu", "pure"))
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    assert np.max(np.abs(a - b) / scale) <= 1e-10
    assert summary["steps"] == 11323
    assert summary["demand_residual_max_relative"] <= 1e-12
    # the controller keeps the seismicity far below the uncontrolled history
    assert summary["events"] < 0.2 * summary["events_uncontrolled"]
    # mass: beta h A (u_mean(T) - u_mean(0)) = int sum Q dt, over 31 years
    setup = closed_loop.prepare(s)
    p = setup.plant_params
    storage = p.compressibility * p.thickness * closed_loop.output_regions().area.sum()
    col = {n: i for i, n in enumerate(names)}
    Q = a[:-1, [col[f"controller.Q[{j + 1}]"] for j in range(29)]]
    u = a[:, col["plant.u_mean"]]
    assert storage * (u[-1] - u[0]) == pytest.approx(Q.sum() * s.step, rel=1e-9)


def _daily_y_u(scenario, step):
    kept = []

    def keep(block, columns):
        kept.append(block[:, [0] + [columns.index(f"plant.y_u[{i + 1}]") for i in range(5)]])
    run_closed_loop(scenario.with_options(step=step), None, None, engine="inprocess",
                    listeners=[lambda b, c: keep(b.copy(), c)])
    rows = np.vstack(kept)
    days = 86400.0 * np.arange(int(rows[-1, 0] // 86400.0) + 1)
    return np.column_stack([np.interp(days, rows[:, 0], rows[:, 1 + i]) for i in range(5)])


def test_sampled_loop_converges_as_the_step_shrinks():
    """The sampled loop approaches its H -> 0 limit at first order (zero-order hold):
    the distance to H = 1 h falls about four-fold from H = 1 d to H = 6 h."""
    s = load_scenario("scenario-1").with_options(duration=5 * 365 * 86400.0)
    fine = _daily_y_u(s, 3600.0)
    d_day = np.abs(_daily_y_u(s, 86400.0) - fine).max()
    d_6h = np.abs(_daily_y_u(s, 21600.0) - fine).max()
    assert 2.5 < d_day / d_6h < 8.0


def test_mesh_refinement_converges():
    s = load_scenario("scenario-1").with_options(duration=365 * 86400.0)
    rows, table = mesh_convergence(s, [0, 1, 2])
    d = [np.abs(r["y_u"] - rows[-1]["y_u"]).max() for r in rows[:-1]]
    assert d[1] < d[0]
    assert rows[0]["u"] / rows[-1]["u"] == pytest.approx(1.0, abs=1e-3)
    assert "order" in table
