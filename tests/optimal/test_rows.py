"""Several demand rows on disjoint wells, sum_{i in S_r} Q_k,i = D_r,k for each row r: the
feasible design of scenario 2 (extraction by wells 1-14, injection by wells 15-29) over
60 days from its spin-up. The optimiser's schedules meet each row and the box, the box
projection is the nearest point row by row, the bounds stay below the two-row optimum
(and the one-row optimum of the total demand, a relaxation, below it too), and
``cosim optimise`` refuses, in one line, the rows it cannot take."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog, minimize

from cosim.optimal.bound import demand_bound, linearised
from cosim.optimal.events import evaluate
from cosim.optimal.problem import coarse_problem, problem_for
from cosim.optimal.schedule import Blocks, optimise, project_box

DAYS = 86400.0
Q_MAX = 0.3  # m^3/s: binds (the unlimited optimum reaches 14), feasible (row 2 needs 0.14)
BLOCK = 10  # steps


def events(p, Q) -> float:
    return evaluate(p, Q, gradient=False).events


def row_matrix(p) -> np.ndarray:
    """W (n_r, n): 1 on each row's wells."""
    W = np.zeros((p.n_rows, p.n_wells))
    for r, g in enumerate(p.well_groups):
        W[r, g] = 1.0
    return W


def assert_meets_each_row(p, Q, q_max=None):
    assert Q.shape == (p.n_steps, p.n_wells)
    residual = Q @ row_matrix(p).T - p.demand_rows
    assert np.abs(residual).max() <= 1e-9 * np.abs(p.demand_rows).max()
    if q_max is not None:
        assert np.abs(Q).max() <= q_max + 1e-12


@pytest.fixture(scope="module")
def two():
    """scenario-2-feasible over 60 days from its spin-up, as ``cosim optimise`` builds it:
    the two-row problem, and the one-row problem of the same plant and total demand."""
    from cosim.engine.closed_loop import prepare
    from cosim.engine.optimise import demand_groups, demand_rows_of
    from cosim.scenarios.reader import load_scenario
    from cosim.engine.spinup import spin_up_pure
    from plant_fmu.model import ReservoirModel
    s = load_scenario("scenario-2-feasible").with_options(duration=60 * DAYS)
    setup = prepare(s)
    spin = spin_up_pure(setup, baseline=False)
    model = ReservoirModel(setup.plant_params, setup.geometry)
    D_rows = demand_rows_of(s, setup)
    groups = demand_groups(setup.W)
    p = problem_for(model, spin.state, D_rows, setup.step, groups=groups)
    one = dataclasses.replace(p, groups=None, D_rows=None)  # sum_i Q_i = sum_r D_r only
    return SimpleNamespace(problem=p, one=one, model=model, start=spin.state,
                           step=setup.step, D_rows=D_rows, groups=groups)


@pytest.fixture(scope="module")
def optima(two):
    """The two-row and one-row optima in 10-day blocks, unlimited and with |Q_i| <= Q_MAX."""
    p, one = two.problem, two.one
    return {(name, q): optimise(prob, BLOCK, q_max=q, budget_s=60)
            for name, prob in (("two", p), ("one", one)) for q in (None, Q_MAX)}


# ----- the problem's rows ---------------------------------------------------------------------
def test_the_problem_keeps_each_rows_wells_and_demand(two):
    p = two.problem
    assert p.n_rows == 2 and p.n_wells == 29
    np.testing.assert_array_equal(p.well_groups[0], np.arange(14))
    np.testing.assert_array_equal(p.well_groups[1], np.arange(14, 29))
    assert np.all(p.demand_rows[:, 0] < 0) and np.all(p.demand_rows[:, 1] > 0)
    np.testing.assert_array_equal(p.D, two.D_rows.sum(axis=1))  # the total, for the bounds
    share = p.share()
    np.testing.assert_allclose(share @ row_matrix(p).T, p.demand_rows, rtol=1e-14)
    assert np.all(share[:, :14] == share[:, :1]) and np.all(share[:, 14:] == share[:, 14:15])
    short = p.first_steps(20)
    assert short.n_steps == 20 and short.demand_rows.shape == (20, 2)
    with pytest.raises(ValueError, match="well 15 is in 2 demand rows"):
        dataclasses.replace(p, groups=(np.arange(15), np.arange(14, 29)))
    with pytest.raises(ValueError, match="well 29 is in 0 demand rows"):
        dataclasses.replace(p, groups=(np.arange(14), np.arange(14, 28)))
    with pytest.raises(ValueError, match="not the sum"):
        dataclasses.replace(p, D=2.0 * p.D)


def test_coarse_problem_averages_each_row(two):
    c = coarse_problem(two.model, two.start, two.D_rows, two.step, BLOCK, two.groups)
    assert c.n_steps == 6 and c.n_rows == 2 and c.H == BLOCK * two.step
    np.testing.assert_allclose(c.demand_rows, two.D_rows.reshape(6, BLOCK, 2).mean(axis=1),
                               rtol=1e-14)
    np.testing.assert_allclose(c.D, c.demand_rows.sum(axis=1), rtol=1e-14)


def test_blocks_meet_each_row_and_their_box_is_per_well(two):
    p = two.problem
    blocks = Blocks(p, BLOCK)
    W = row_matrix(p)
    assert blocks.N.shape == (29, 27)
    np.testing.assert_allclose(blocks.N.T @ blocks.N, np.eye(27), atol=1e-13)
    assert np.abs(W @ blocks.N).max() <= 1e-13
    rng = np.random.default_rng(31)
    assert_meets_each_row(p, blocks.schedule(blocks.x_of(rng.normal(0.0, 2.0, blocks.size))))
    lo, hi = blocks.box(Q_MAX)
    assert lo.shape == hi.shape == (blocks.n_blocks, 29)
    for g in p.well_groups:  # the same box for the wells of a row, another for each row
        assert np.all(lo[:, g] == lo[:, g[:1]]) and np.all(hi[:, g] == hi[:, g[:1]])
    assert np.all(lo[:, 0] != lo[:, 14])
    x = blocks.project(rng.normal(0.0, 1.0, (blocks.n_blocks, 29)), lo, hi)
    assert_meets_each_row(p, blocks.schedule(x), Q_MAX)
    # row 1 needs 1.50 / 14 = 0.107 m^3/s a well, row 2 2.04 / 15 = 0.136: 0.12 fails row 2
    with pytest.raises(ValueError, match=r"cannot meet the demand of row 2 \(wells 15-29\)"):
        blocks.box(0.12)


# ----- 1. the optimiser meets each row ---------------------------------------------------------
@pytest.mark.parametrize("q_max", [None, Q_MAX])
def test_every_optimum_meets_each_row_and_the_box(two, optima, q_max):
    p = two.problem
    o = optima["two", q_max]
    assert not o.stopped_by_budget
    assert_meets_each_row(p, o.Q, q_max)
    assert o.events == pytest.approx(events(p, o.Q), rel=1e-14)
    assert o.events < events(p, p.share())  # better than each row's equal split
    if q_max is not None:
        assert np.abs(optima["two", None].Q).max() > 2 * q_max  # the limit binds
    # started from the coarse problem's optimum, as cosim optimise runs it
    coarse = coarse_problem(two.model, two.start, two.D_rows, two.step, BLOCK, two.groups)
    started = optimise(p, BLOCK, q_max=q_max, budget_s=60, coarse=coarse)
    assert_meets_each_row(p, started.Q, q_max)
    assert started.events == pytest.approx(o.events, rel=1e-5)


def test_an_optimum_with_pressure_limits_meets_each_row(two):
    p = two.problem
    o = optimise(p, BLOCK, q_max=Q_MAX, pressure_limits=(p.u_lower, p.u_upper), budget_s=20,
                 round_iterations=50)
    assert_meets_each_row(p, o.Q, Q_MAX)
    assert o.violation_MPa <= 1e-3


# ----- 2. the projection, group by group -------------------------------------------------------
def grouped_cases(seed: int, count: int):
    """Random x (3, 8) and boxes lo <= 0 <= hi; the groups cover the columns or leave some
    out (those must come back unchanged)."""
    rng = np.random.default_rng(seed)
    layouts = [([0, 3, 5], [1, 2], [4, 6, 7]), ([0, 1, 2, 3, 4, 5, 6, 7],),
               ([6, 1], [0, 2, 4]), ([5], [0, 7, 2, 3])]
    for j in range(count):
        groups = tuple(np.array(g) for g in layouts[j % len(layouts)])
        lo = -rng.uniform(0.0, 3.0, (3, 8))
        hi = rng.uniform(0.0, 3.0, (3, 8))
        x = rng.normal(0.0, rng.choice([0.1, 1.0, 10.0]), (3, 8))
        yield x, lo, hi, groups


def test_project_box_by_group_is_the_nearest_point_of_the_set():
    """In the box, each group's sum 0, and the minimiser of |x' - x| there: against SLSQP
    (one equality a group) and by the KKT conditions of each group (one tau a group)."""
    for x, lo, hi, groups in grouped_cases(seed=32, count=40):
        y = project_box(x, lo, hi, groups)
        width = (hi - lo).max()
        tol = 1e-9 * width
        grouped = np.concatenate(groups)
        rest = np.setdiff1d(np.arange(8), grouped)
        assert np.all(lo[:, grouped] <= y[:, grouped]) and np.all(y[:, grouped] <= hi[:, grouped])
        np.testing.assert_array_equal(y[:, rest], x[:, rest])
        for g in groups:
            assert np.abs(y[:, g].sum(axis=1)).max() <= tol
        for xi, yi, li, hi_ in zip(x, y, lo, hi):
            for g in groups:  # KKT: x - x' = tau where free, >= at hi, <= at lo
                r, yg, lg, hg = xi[g] - yi[g], yi[g], li[g], hi_[g]
                free = (yg > lg + tol) & (yg < hg - tol)
                if free.any():
                    tau = r[free].mean()
                    assert np.all(np.abs(r[free] - tau) <= tol)
                else:
                    tau = 0.5 * (r[yg >= hg - tol].min(initial=np.inf)
                                 + r[yg <= lg + tol].max(initial=-np.inf))
                assert np.all(r[yg >= hg - tol] >= tau - tol)
                assert np.all(r[yg <= lg + tol] <= tau + tol)
            s = max(np.abs(xi).max(), (hi_ - li).max())
            cons = [dict(type="eq", fun=(lambda v, g=g: v[g].sum()),
                         jac=(lambda v, g=g: np.isin(np.arange(8), g).astype(float)))
                    for g in groups]
            res = minimize(lambda v: 0.5 * np.sum((v - xi / s) ** 2), np.zeros(8),
                           jac=lambda v: v - xi / s, method="SLSQP",
                           bounds=list(zip(li / s, hi_ / s)), constraints=cons,
                           options=dict(ftol=1e-15, maxiter=1000))
            assert res.success, res.message
            keep = np.isin(np.arange(8), grouped)  # the solver moves only the grouped ones
            np.testing.assert_allclose(yi[keep], s * res.x[keep], rtol=0,
                                       atol=1e-7 * (hi_ - li).max())
            assert (np.sum((yi - xi)[keep] ** 2)
                    <= np.sum((s * res.x - xi)[keep] ** 2) * (1 + 1e-12) + 1e-24)


def test_project_box_with_one_group_of_every_column_is_the_plain_projection():
    """The same to round-off (a group's columns are a copy, whose sums may round apart)."""
    for x, lo, hi, _ in grouped_cases(seed=33, count=10):
        np.testing.assert_allclose(project_box(x, lo, hi, (np.arange(8),)),
                                   project_box(x, lo, hi), rtol=0,
                                   atol=1e-14 * max(1.0, np.abs(x).max()))


# ----- 3. the bounds and the relaxation to the total ------------------------------------------
def test_bounds_are_below_the_two_row_optimum_and_the_one_row_optimum_too(two, optima):
    """The demand bound uses the total alone: it is the same number for both problems.
    Meeting each row is one way of meeting the total, so the one-row optimum (of the
    total, over every well) is below the two-row one, with or without the box."""
    p, one = two.problem, two.one
    bound = demand_bound(p)[0]
    assert bound.value == demand_bound(one)[0].value
    for q in (None, Q_MAX):
        o2, o1 = optima["two", q], optima["one", q]
        assert not o1.stopped_by_budget
        assert bound.value <= o1.events <= o2.events * (1 + 1e-9)
    o = optima["two", Q_MAX]
    daily = linearised(p, o.events, o.Q, o.grad, Q_MAX)
    blocked = linearised(p, o.events, o.Q, o.grad, Q_MAX, BLOCK)
    assert "each of the 2 demand rows" in daily.covers
    assert bound.value <= daily.value <= blocked.value <= o.events
    # first order at the converged block optimum: no block schedule lowers the linear term
    assert blocked.value >= o.events * (1 - 1e-6)
    # the one-row optimum in the same box is a schedule the two-row bound does not cover
    assert optima["one", Q_MAX].events < daily.value


# ----- 4. the linearised bound against random schedules of both rows ------------------------
def daily_two_row_schedules(p, q_max: float, seed: int, count: int = 20) -> list[np.ndarray]:
    """Random daily schedules that meet each row within |Q| <= q_max."""
    rng = np.random.default_rng(seed)
    share = p.share()
    lo, hi = -q_max - share, q_max - share
    return [share + project_box(rng.normal(0.0, (0.3, 1.0, 3.0)[j % 3] * q_max,
                                           (p.n_steps, p.n_wells)), lo, hi, p.well_groups)
            for j in range(count)]


def linear_minimum(p, grad, q_max):
    """min of grad . Q over the daily schedules that meet each row in the box (HiGHS on
    costs scaled to 1), and its minimiser."""
    K, n = grad.shape
    A = sp.kron(sp.eye(K), row_matrix(p), format="csr")
    scale = np.abs(grad).max()
    res = linprog(grad.ravel() / scale, A_eq=A, b_eq=p.demand_rows.ravel(),
                  bounds=(-q_max, q_max), method="highs")
    assert res.status == 0, res.message
    return res.fun * scale, res.x.reshape(K, n)


def test_linearised_bound_is_below_random_two_row_schedules(two, optima):
    p = two.problem
    inside = daily_two_row_schedules(p, Q_MAX, seed=34)
    for Q in inside:
        assert_meets_each_row(p, Q, Q_MAX)
    tried = min(events(p, Q) for Q in inside)
    points = {"optimiser": optima["two", Q_MAX].Q, "equal share": p.share(),
              "random": daily_two_row_schedules(p, Q_MAX, seed=35, count=1)[0]}
    for name, Q_hat in points.items():
        ev = evaluate(p, Q_hat)
        bound = linearised(p, ev.events, Q_hat, ev.grad, Q_MAX)
        lp, vertex = linear_minimum(p, ev.grad, Q_MAX)
        assert bound.value == pytest.approx(ev.events + lp - float((ev.grad * Q_hat).sum()),
                                            rel=1e-9), name
        assert bound.value <= ev.events, name
        assert bound.value <= tried, name
        assert bound.value <= events(p, vertex), name


# ----- 5. cosim optimise: the rows it takes and those it refuses ------------------------------
@pytest.fixture(scope="module")
def scenario2():
    from cosim.scenarios.reader import load_scenario
    return load_scenario("scenario-2-feasible").with_options(duration=30 * DAYS)


def refusal(scenario, q_max=None) -> str:
    from cosim.engine.closed_loop import prepare
    from cosim.engine.optimise import check_can_optimise
    from cosim.scenarios.scenario import ScenarioError
    with pytest.raises(ScenarioError) as info:
        check_can_optimise(scenario, prepare(scenario), q_max)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{scenario.name}: ")
    return message


def with_wells(scenario, *wells):
    rows = tuple(dataclasses.replace(row, wells=tuple(w)) for row, w in
                 zip(scenario.demand, wells))
    return dataclasses.replace(scenario, demand=rows)


def test_check_can_optimise_takes_disjoint_rows_that_cover_every_well(scenario2):
    from cosim.engine.closed_loop import prepare
    from cosim.engine.optimise import check_can_optimise
    check_can_optimise(scenario2, prepare(scenario2))
    check_can_optimise(scenario2, prepare(scenario2), Q_MAX)


def test_check_can_optimise_refuses_rows_it_cannot_take(scenario2):
    s = scenario2
    overlapping = refusal(with_wells(s, range(15), range(14, 29)))
    assert "disjoint" in overlapping and "well 15 is in demand rows 1, 2" in overlapping
    free = refusal(with_wells(s, range(14), range(14, 27)))
    assert "well(s) 28-29 are in no demand row" in free
    weighted = refusal(dataclasses.replace(
        s, weights="given", weight_values=((0.5,) * 14 + (0.0,) * 15,
                                           (0.0,) * 14 + (1.0,) * 15)))
    assert "physical demand" in weighted and "1 on each demand row's wells" in weighted
    optimised = refusal(dataclasses.replace(s, weights="optimised"))
    assert "physical demand" in optimised
    # the limit covers the total (29 wells) and row 1 (1.50 / 14), not row 2 (2.04 / 15)
    limited = refusal(s, 0.12)
    assert "Q_max = 0.12 m3/s cannot meet the demand of row 2 (wells 15-29)" in limited
    assert "its 15 wells give 1.8 m3/s at most" in limited


def test_optimal_operation_meets_each_row_and_reports_the_rows(scenario2):
    from cosim.engine.optimise import optimal_operation, report_lines
    s = scenario2
    op = optimal_operation(s, 0.5, BLOCK, True, 6.0)
    summary = op.summary
    assert summary["demand_rows"] == 2
    assert summary["demand_residual_max_relative"] <= 1e-12
    assert summary["bound"] <= summary["optimum"]
    assert summary["replay_agreement_relative"] <= 1e-9
    assert summary["well_rate_max_m3_per_s"] <= 0.5 + 1e-12
    Q = op.schedule.columns(op.schedule.matching("Q"))
    from cosim.engine.closed_loop import prepare
    from cosim.engine.optimise import demand_rows_of
    D_rows = demand_rows_of(s, prepare(s))
    np.testing.assert_allclose(np.column_stack([Q[:, :14].sum(axis=1), Q[:, 14:].sum(axis=1)]),
                               D_rows, rtol=1e-12, atol=1e-12)
    lines = report_lines(summary)
    assert "W Q = D (2 rows) at every step" in lines[0]
    assert "sum_i Q_i = D" in report_lines({**summary, "demand_rows": 1})[0]
