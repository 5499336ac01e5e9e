"""The optimal schedule of cosim.optimal.schedule: the projection onto a block's well-rate
box, the block parametrisation, and the optimiser's results against the demand, the
limits, the equal split and the bounds."""
from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.optimize import minimize

from cosim.optimal.bound import demand_bound, linearised, pressure_bound
from cosim.optimal.events import evaluate
from cosim.optimal.problem import coarse_problem
from cosim.optimal.schedule import Blocks, optimise, project_box
from tests.optimal.helpers import YEAR, build, equal_split, first_days


def events(p, Q) -> float:
    return evaluate(p, Q, gradient=False).events


def assert_meets_demand(p, Q):
    assert Q.shape == (p.n_steps, p.n_wells)
    assert np.abs(Q.sum(axis=1) - p.D).max() <= 1e-12 * max(1.0, np.abs(Q).max()) * p.n_wells


# ----- the projection -------------------------------------------------------------------------
def box_cases(seed: int, count: int):
    """Random rows x with per-entry boxes lo <= 0 <= hi (so that sum = 0 is feasible)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n = int(rng.integers(2, 12))
        lo = -rng.uniform(0.0, 3.0, (3, n))
        hi = rng.uniform(0.0, 3.0, (3, n))
        x = rng.normal(0.0, rng.choice([0.1, 1.0, 10.0]), (3, n))
        yield x, lo, hi


def test_project_box_is_in_the_set_and_meets_the_kkt_conditions():
    """x' = argmin |x' - x| on {sum x' = 0, lo <= x' <= hi} if and only if there is one tau
    with x - x' = tau where lo < x' < hi, >= tau where x' = hi, <= tau where x' = lo."""
    for x, lo, hi in box_cases(seed=21, count=200):
        y = project_box(x, lo, hi)
        width = (hi - lo).max()
        assert np.abs(y.sum(axis=1)).max() <= 1e-9 * width
        assert np.all(lo <= y) and np.all(y <= hi)
        r = x - y
        tol = 1e-9 * width
        for ri, yi, li, hi_ in zip(r, y, lo, hi):
            free = (yi > li + tol) & (yi < hi_ - tol)
            tau = ri[free].mean() if free.any() else None
            if tau is None:  # every entry at a bound: tau between the two groups
                tau = 0.5 * (ri[yi >= hi_ - tol].min(initial=np.inf)
                             + ri[yi <= li + tol].max(initial=-np.inf))
            assert np.all(np.abs(ri[free] - tau) <= tol)
            assert np.all(ri[yi >= hi_ - tol] >= tau - tol)
            assert np.all(ri[yi <= li + tol] <= tau + tol)


def test_project_box_against_a_general_solver():
    """SLSQP on the same problem, scaled to entries of order one."""
    for x, lo, hi in box_cases(seed=22, count=30):
        y = project_box(x, lo, hi)
        for xi, yi, li, hi_ in zip(x, y, lo, hi):
            s = max(np.abs(xi).max(), (hi_ - li).max())
            res = minimize(lambda v: 0.5 * np.sum((v - xi / s) ** 2), np.zeros_like(xi),
                           jac=lambda v: v - xi / s, method="SLSQP",
                           bounds=list(zip(li / s, hi_ / s)),
                           constraints=[dict(type="eq", fun=np.sum, jac=np.ones_like)],
                           options=dict(ftol=1e-15, maxiter=1000))
            assert res.success, res.message
            np.testing.assert_allclose(yi, s * res.x, rtol=0, atol=1e-8 * (hi_ - li).max())
            assert np.sum((yi - xi) ** 2) <= np.sum((s * res.x - xi) ** 2) * (1 + 1e-12)


def test_project_box_keeps_a_point_of_the_set_and_broadcasts_a_common_box():
    rng = np.random.default_rng(23)
    lo, hi = -np.full((4, 1), 2.0), np.full((4, 1), 1.0)
    inside = project_box(rng.normal(0.0, 5.0, (4, 7)), lo, hi)
    np.testing.assert_allclose(project_box(inside, lo, hi), inside, rtol=0, atol=1e-12)
    assert np.all(lo <= inside) and np.all(inside <= hi)


# ----- the block parametrisation ---------------------------------------------------------------
def test_blocks_meet_the_demand_and_their_box_is_the_well_rate_limit(p60):
    p = first_days(p60, 45)  # 30-day blocks: one full, one of 15 days
    blocks = Blocks(p, 30)
    assert blocks.n_blocks == 2 and blocks.size == 2 * (p.n_wells - 1)
    rng = np.random.default_rng(24)
    x = blocks.x_of(rng.normal(0.0, 2.0, blocks.size))
    assert np.abs(x.sum(axis=1)).max() <= 1e-12
    Q = blocks.schedule(x)
    assert_meets_demand(p, Q)
    np.testing.assert_allclose(Q - equal_split(p), x[np.arange(45) // 30], rtol=0, atol=1e-12)
    lo, hi = blocks.box(3.0)
    Qb = blocks.schedule(project_box(rng.normal(0.0, 5.0, x.shape), lo, hi))
    assert np.abs(Qb).max() <= 3.0 + 1e-9
    assert_meets_demand(p, Qb)
    with pytest.raises(ValueError, match="cannot meet the demand"):
        blocks.box(0.9 * np.abs(p.D).max() / p.n_wells)


# ----- the optimiser -------------------------------------------------------------------------
def test_optimum_meets_the_demand_and_beats_the_equal_split(p60, opt60):
    o = opt60
    assert_meets_demand(p60, o.Q)
    assert not o.stopped_by_budget
    assert o.events == pytest.approx(events(p60, o.Q), rel=1e-14)
    assert demand_bound(p60)[0].value <= o.events < events(p60, equal_split(p60))
    blocks = Blocks(p60, 30)  # stationary in the block null space
    g = blocks.x_gradient(o.grad) @ blocks.N
    assert np.abs(g).max() <= 1e-3 * np.abs(blocks.x_gradient(evaluate(
        p60, equal_split(p60)).grad) @ blocks.N).max()


def test_box_optimum_keeps_the_well_rate_limit(p30, opt30_box):
    o = opt30_box
    assert_meets_demand(p30, o.Q)
    assert np.abs(o.Q).max() <= 3.0 + 1e-9
    assert o.events < events(p30, equal_split(p30))
    assert linearised(p30, o.events, o.Q, o.grad, 3.0).value <= o.events
    unlimited = optimise(p30, block_steps=30)
    assert np.abs(unlimited.Q).max() > 3.5  # the limit binds
    assert unlimited.events <= o.events * (1 + 1e-9)


def test_pressure_limited_optimum_keeps_the_limits_and_is_above_their_bound(
        p30, limits30, pressure30, opt30_limited):
    p, o = p30, opt30_limited
    assert_meets_demand(p, o.Q)
    assert o.pressure_limits == limits30
    u = p.pressures(o.Q)
    assert o.u_min == pytest.approx(u.min(), abs=1e-3) and o.u_max == pytest.approx(u.max(), abs=1e-3)
    assert evaluate(p, equal_split(p), False).u.min() < limits30[0]  # the limit binds
    assert o.violation_MPa <= 1e-3
    assert o.violation_MPa == pytest.approx(max(0.0, limits30[0] - u.min(),
                                                u.max() - limits30[1]) / 1e6, abs=1e-9)
    # the bound for the limits widened by the violation covers the optimum exactly
    slack = o.violation_MPa * 1e6 + 1.0
    widened, _ = pressure_bound(p, limits30[0] - slack, limits30[1] + slack,
                                start=pressure30[1], maxiter=30)
    assert widened.value <= o.events
    assert pressure30[0].value <= o.events


@pytest.mark.parametrize("q_max", [None, 3.0])
def test_a_budget_that_runs_out_returns_the_schedule_reached(p_year, q_max):
    """Half a second on one year is some dozens of evaluations: the schedule returned is
    the best reached, not the start (the equal split)."""
    p = p_year
    t = time.perf_counter()
    o = optimise(p, block_steps=30, q_max=q_max, budget_s=0.5)
    assert time.perf_counter() - t < 5.0
    assert o.stopped_by_budget and o.evaluations >= 5
    assert_meets_demand(p, o.Q)
    if q_max is not None:
        assert np.abs(o.Q).max() <= q_max + 1e-9
    assert o.events < 0.9 * events(p, equal_split(p))
    assert demand_bound(p)[0].value <= o.events


# ----- long: the full scenario ---------------------------------------------------------------
@pytest.mark.long
def test_optimiser_over_180_days_with_each_limit(p_year):
    p = first_days(p_year, 180)
    equal = events(p, equal_split(p))
    bound = demand_bound(p)[0].value
    free = optimise(p, block_steps=30)
    boxed = optimise(p, block_steps=30, q_max=3.0, budget_s=120)
    u_eq_min = evaluate(p, equal_split(p), False).u.min()
    limits = (u_eq_min + 0.5 * (min(p.mean_pressure()[-1], p.u0.min()) - u_eq_min), 35e6)
    limited = optimise(p, block_steps=30, pressure_limits=limits, budget_s=240)
    limit_bound, _ = pressure_bound(p, *limits, budget_s=120)
    for o in (free, boxed, limited):
        assert_meets_demand(p, o.Q)
        assert bound <= o.events
    assert free.events < equal and boxed.events < equal
    assert np.abs(boxed.Q).max() <= 3.0 + 1e-9
    assert linearised(p, boxed.events, boxed.Q, boxed.grad, 3.0).value <= boxed.events
    assert limited.violation_MPa <= 1e-3
    assert limit_bound.value <= limited.events
    print(f"\n180 days: equal split {equal:.5f}, bound {bound:.5f}, free {free.events:.5f} "
          f"({free.wall_s:.1f} s), |Q| <= 3 {boxed.events:.5f} ({boxed.wall_s:.1f} s), "
          f"u >= {limits[0] / 1e6:.4f} MPa {limited.events:.5f} ({limited.wall_s:.1f} s, "
          f"violation {limited.violation_MPa:.2e} MPa, bound {limit_bound.value:.5f})")


@pytest.mark.long
def test_optimum_over_31_years_is_within_5_percent_of_the_bound():
    case = build()
    p = case.problem
    assert p.n_steps * p.H > 30 * YEAR
    bound = demand_bound(p)[0].value
    coarse = coarse_problem(case.model, case.start, p.D, case.step, 30)
    o = optimise(p, budget_s=90, coarse=coarse)  # as cosim optimise runs it
    gap = (o.events - bound) / bound
    print(f"\n31 years: bound {bound:.3f}, optimum {o.events:.3f}, gap {100 * gap:.2f} %, "
          f"{o.wall_s:.0f} s, {o.evaluations} evaluations, stopped by budget: "
          f"{o.stopped_by_budget}")
    assert_meets_demand(p, o.Q)
    assert bound <= o.events
    assert gap <= 0.05
