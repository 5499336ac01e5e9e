"""Full 31-year scenarios and the H and mesh studies (marked ``long``: CI runs them,
``pytest -m 'not long'`` skips them)."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.engine import closed_loop
from cosim.studies.convergence import mesh_convergence
from cosim.studies.reference import SCENARIO_RTOL, scenario_deviations
from cosim.scenarios.reader import load_scenario
from cosim.engine.simulation import simulate
from tests.columns import assert_columns_close

pytestmark = pytest.mark.long


@pytest.mark.parametrize("name", ["scenario-1", "scenario-2"])
def test_full_scenario_through_the_fmus(name, fmu_dir, tmp_path):
    s = load_scenario(name)
    fmu = simulate(s, fmus=fmu_dir)
    summary, names, a = fmu.summary, fmu.names, fmu.table.rows
    b = simulate(s, engine="inprocess").table.rows
    # the FMUs step in C, the in-process loop with numpy: round-off apart, over 31 years
    assert_columns_close(names, a, b, 1e-9)
    assert summary["steps"] == 11323
    # the regression guard: no theory gives these numbers; `cosim reference --update
    # --scenarios` regenerates them when a change is meant to move them
    deviations = scenario_deviations(name, summary)
    assert max(deviations.values()) <= SCENARIO_RTOL, deviations
    assert summary["demand_residual_max_relative"] <= 1e-12
    # events = int R_mean dt: the plant integrates R exactly over each sub-step (the
    # daily points here, max_step = H), so the trapezoid of the recorded R_mean carries
    # its own O(H^2) error: 1.9e-7 (scenario-1) and 1.1e-6 (scenario-2) relative, the
    # amount the count moved on 2026-12-18 when it stopped being that trapezoid
    R = fmu["plant.R_mean"]
    assert summary["events"] == pytest.approx(np.sum(0.5 * (R[1:] + R[:-1])) * s.step,
                                              rel=5e-6)
    # mass: beta h A (u_mean(T) - u_mean(0)) = int sum Q dt, over 31 years
    setup = closed_loop.prepare(s)
    p = setup.plant_params
    storage = p.compressibility * p.thickness * closed_loop.output_regions().area.sum()
    col = {n: i for i, n in enumerate(names)}
    Q = a[:-1, [col[f"controller.Q[{j + 1}]"] for j in range(29)]]
    u = a[:, col["plant.u_mean"]]
    assert storage * (u[-1] - u[0]) == pytest.approx(Q.sum() * s.step, rel=1e-9)


def _daily_y_u(scenario, step):
    r = simulate(scenario, step=step, engine="inprocess")
    days = 86400.0 * np.arange(int(r.time[-1] // 86400.0) + 1)
    return np.column_stack([np.interp(days, r.time, r[f"plant.y_u[{i + 1}]"])
                            for i in range(5)])


def test_sampled_loop_converges_at_first_order_in_the_step():
    """The zero-order hold makes the sampled loop first order in H: with e(H) = C H^p
    and the H = 1 h run as the reference, d(H) = C (H^p - (1 h)^p), fitted in the least
    squares of log d over H = 2 d, 1 d, 12 h and 6 h, gives p. p = 1 is the theory; the
    band +-0.35 allows the pre-asymptotic range of a discontinuous law. One pair of step
    sizes alone is not enough there: from one pair to the next the estimate moved from
    1.23 to 1.54 to 0.75 (2026-12-22, R = R* at the start, sigma_R(t0) = 0 exactly); the
    fit over the four gave 1.23."""
    from scipy.optimize import least_squares
    s = load_scenario("scenario-1").with_options(duration=5 * 365 * 86400.0)
    fine = _daily_y_u(s, 3600.0)
    hours = np.array([48.0, 24.0, 12.0, 6.0])
    d = []
    for h in hours:
        y = _daily_y_u(s, 3600.0 * h)
        n = min(len(y), len(fine))  # a 2-day grid ends on another day
        d.append(np.abs(y[:n] - fine[:n]).max())
    fit = least_squares(lambda x: x[0] + np.log(hours ** x[1] - 1) - np.log(d),
                        [np.log(d[1]), 1.0])
    p = fit.x[1]
    assert p == pytest.approx(1.0, abs=0.35), (d, p)


def test_closed_loop_mesh_refinement_converges_at_the_p1_rate():
    """P1 elements converge at O(h^2) in L^2 (the region averages are L^2 functionals).
    Against level 3 as the reference, the distance of the pressure outputs at t0 (the
    plant after its 28-year spin-up) falls from level 0 to level 2 (h / 4) at a mean order
    log2(d0 / d2) / 2 within 0.5 of 2 (measured 2.2); the reference's own error (1/16 of
    level 2's at order 2) biases it by less than that. In the closed loop the distance
    keeps falling over the first month, but not beyond: the super-twisting law is
    discontinuous, and once its switching differs between two meshes the runs differ by
    its band, a few kPa (5.1, 4.6 and 4.4 kPa at levels 0-2 over one year, measured with
    R = R* at the start), whatever h. The L^2 norm of u over the run agrees to 1e-4 on
    every level."""
    s = load_scenario("scenario-1").with_options(duration=30 * 86400.0)
    rows, _ = mesh_convergence(s, [0, 1, 2, 3])
    d0 = [np.abs(r["y_u"][0] - rows[-1]["y_u"][0]).max() for r in rows[:-1]]
    assert d0[0] > d0[1] > d0[2] > 0
    assert np.log2(d0[0] / d0[2]) / 2 == pytest.approx(2.0, abs=0.5), d0
    d = [np.abs(r["y_u"] - rows[-1]["y_u"]).max() for r in rows[:-1]]
    assert d[0] > d[1] > d[2] > 0, d
    for r in rows:
        assert r["u"] / rows[-1]["u"] == pytest.approx(1.0, abs=1e-4)
