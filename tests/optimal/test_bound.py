"""The lower bounds of cosim.optimal.bound: below the events of every schedule they claim to
cover, and checked against independent computations of the relaxation, its minimum, the
dual with pressure limits and the linear programme of the linearised bound."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog, minimize

from cosim.optimal.bound import (
    demand_bound,
    linearised,
    mass_feasible,
    pressure_bound,
    relaxed_events,
)
from cosim.optimal.events import evaluate
from cosim.optimal.schedule import optimise
from tests.optimal.helpers import (daily_box_schedules, equal_split, random_schedule,
                                   random_schedules)


def events(p, Q) -> float:
    return evaluate(p, Q, gradient=False).events


# ----- the relaxation, written out from the module docstring ------------------------------
def relaxation_terms(p):
    """(b (N,), c (S,), Delta (S,)): b_n = ln(gamma2 R0_n dt), c_s = gamma2 R* dt (s + 1/2)
    and the mean mid-step depletion Delta_s that the demand fixes."""
    dt, S = p.dt, p.n_sub_total
    mean = p.mean_pressure()
    return (np.log(p.gamma2 * p.R0 * dt), p.gamma2 * p.background_rate * dt * (np.arange(S) + 0.5),
            p.w @ p.u0 - 0.5 * (mean[:-1] + mean[1:]))


def F(p, delta):
    """events0 + sum_n (w_n / gamma2) ln(1 + sum_s e^{gamma1_n delta_sn + b_n + c_s})."""
    b, c, _ = relaxation_terms(p)
    X = p.gamma1 * delta + b + c[:, None]
    top = np.maximum(X.max(axis=0), 0.0)
    return p.events0 + float(p.w @ ((top + np.log(np.exp(-top) + np.exp(X - top).sum(axis=0)))
                                    / p.gamma2))


def depletion(p, Q):
    """delta_sn = u0_n - (u_s,n + u_s+1,n) / 2 of the schedule Q."""
    u = p.pressures(Q)
    return p.u0 - 0.5 * (u[:-1] + u[1:])


def zero_mean_field(p, rng, size):
    """A random (S, N) field with sum_n w_n xi_sn = 0 at every s, entries ~ size [Pa]."""
    xi = rng.normal(0.0, size, (p.n_sub_total, p.n_nodes))
    return xi - (xi @ p.w)[:, None]


# ----- the demand bound -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def dual_year(p_year):
    return demand_bound(p_year)


def test_demand_bound_is_below_every_schedule_that_meets_the_demand(p_year, dual_year):
    bound = dual_year[0].value
    tried = [events(p_year, Q) for Q in random_schedules(p_year, seed=11)]
    tried.append(events(p_year, equal_split(p_year)))
    assert 0 < bound <= min(tried)


def test_demand_bound_is_below_the_optimum(p60, opt60):
    bound = demand_bound(p60)[0].value
    assert bound <= opt60.events
    assert opt60.events < events(p60, equal_split(p60))


def test_demand_bound_with_three_sub_steps_a_day(sub3):
    """Sub-steps of a third of the day: the bound has one multiplier a sub-step."""
    p = sub3.problem
    bound, delta = demand_bound(p)
    assert delta.shape == (3 * p.n_steps, p.n_nodes)
    assert (bound.primal - bound.value) / bound.value <= 1e-6
    tried = [events(p, Q) for Q in random_schedules(p, seed=18, count=6)]
    assert 0 < bound.value <= min(tried + [events(p, equal_split(p))])


def test_dual_value_is_the_relaxed_minimum(p_year, dual_year):
    bound, delta = dual_year
    _, _, Delta = relaxation_terms(p_year)
    assert (bound.primal - bound.value) / bound.value <= 1e-6
    assert bound.residual <= 1e-9 * np.abs(Delta).max()
    assert np.abs(delta @ p_year.w - Delta).max() <= 1e-9 * np.abs(Delta).max()
    feasible = mass_feasible(p_year, delta)
    # weak duality; the minimum is attained (strong duality), so equal to round-off
    assert relaxed_events(p_year, feasible) >= bound.value * (1 - 1e-12)
    assert F(p_year, feasible) == pytest.approx(bound.primal, rel=1e-12)


def test_relaxation_is_below_the_events_of_each_schedule(p_year):
    """Jensen within each sub-step: F(delta(Q)) <= E(Q), and the delta of a schedule that
    meets the demand has the mean depletion the bound assumes."""
    p = p_year
    _, _, Delta = relaxation_terms(p)
    for Q in random_schedules(p, seed=12, count=4) + [equal_split(p)]:
        delta = depletion(p, Q)
        assert np.abs(delta @ p.w - Delta).max() <= 1e-9 * np.abs(Delta).max()
        # the shift is the mass-balance residual just checked: round-off of delta's size
        np.testing.assert_allclose(mass_feasible(p, delta), delta, rtol=0,
                                   atol=1e-13 * np.abs(delta).max() * p.n_nodes)
        assert relaxed_events(p, delta) == pytest.approx(F(p, delta), rel=1e-12)
        assert relaxed_events(p, delta) <= events(p, Q)


def test_recovered_primal_minimises_the_relaxation_on_the_mass_balance_set(p_year, dual_year):
    """Independently of the dual: at the minimum of F on {sum_n w_n delta_sn = Delta_s},
    dF/d delta_sn = mu_s w_n with one mu_s >= 0 a sub-step (the KKT condition), and no
    move within the set lowers F below the bound."""
    p = p_year
    bound, delta = dual_year
    delta = mass_feasible(p, delta)
    b, c, _ = relaxation_terms(p)
    X = p.gamma1 * delta + b + c[:, None]
    dF = (p.w * p.gamma1 / p.gamma2) * np.exp(X) / (1.0 + np.exp(X).sum(axis=0))
    mu = dF / p.w  # (S, N): the same in every column
    assert np.all(mu > 0)
    assert np.abs(mu / mu[:, :1] - 1.0).max() <= 1e-8
    rng = np.random.default_rng(13)
    for size in (1e2, 1e4, 1e5, 1e6):  # Pa
        for _ in range(3):
            moved = delta + zero_mean_field(p, rng, size)
            assert relaxed_events(p, moved) >= bound.value * (1 - 1e-12)


# ----- the pressure-limit bound -----------------------------------------------------------
def inner_minimum_brute(p, mu, u_lower, u_upper):
    """q(mu) of the pressure-limited dual with each node's inner minimum found by a
    general box-constrained solver (L-BFGS-B on theta = gamma1 delta, all nodes at once:
    the problem separates by node)."""
    b, c, Delta = relaxation_terms(p)
    S, N = p.n_sub_total, p.n_nodes
    kappa = p.gamma2 / p.gamma1
    lo, hi = p.gamma1 * (p.u0 - u_upper), p.gamma1 * (p.u0 - u_lower)

    def phi(theta):  # sum_n ln sigma_n - kappa_n mu . theta_n, and its gradient
        t = theta.reshape(S, N)
        X = t + b + c[:, None]
        top = np.maximum(X.max(axis=0), 0.0)
        s = np.exp(-top) + np.exp(X - top).sum(axis=0)
        per_node = top + np.log(s) - kappa * (mu @ t)
        grad = np.exp(X - top) / s - kappa * mu[:, None]
        return per_node, grad.ravel()

    x0 = np.broadcast_to(np.clip(0.0, lo, hi), (S, N)).ravel()
    bounds = np.column_stack([np.broadcast_to(lo, (S, N)).ravel(),
                              np.broadcast_to(hi, (S, N)).ravel()])
    def total(theta):
        per_node, grad = phi(theta)
        return per_node.sum(), grad

    res = minimize(total, x0, jac=True, method="L-BFGS-B",
                   bounds=bounds, options=dict(maxiter=20000, maxcor=30, ftol=1e-16,
                                               gtol=1e-13))
    return p.events0 + float(mu @ Delta) + float((p.w / p.gamma2) @ phi(res.x)[0])


def within(u, limits, slack=0.0) -> bool:
    return limits[0] - slack <= u.min() and u.max() <= limits[1] + slack


def test_pressure_bound_is_at_least_the_demand_bound(p30, limits30, pressure30):
    """Limits only shrink the set the bound covers (converged duals)."""
    demand = demand_bound(p30)[0].value
    limited, mu = pressure30
    assert limited.value >= demand * (1 - 1e-9)
    assert limited.value > 1.05 * demand  # these limits bind
    narrower, _ = pressure_bound(p30, limits30[0], 19.0e6, start=mu)  # start max 18.996
    assert narrower.value >= 1.01 * limited.value  # u_upper binds too


def test_pressure_bound_value_is_q_at_its_multipliers(p30, limits30, pressure30):
    """The value reported is the dual function at the multipliers returned, for the
    converged ones and for arbitrary ones of either sign (budget_s=0: the value at the
    start), computed here with a general solver for each node's inner minimum."""
    value, mu = pressure30[0].value, pressure30[1]
    assert value == pytest.approx(inner_minimum_brute(p30, mu, *limits30), rel=1e-9)
    rng = np.random.default_rng(14)
    start = mu * rng.uniform(-1.0, 3.0, mu.size)
    any_bound, any_mu = pressure_bound(p30, *limits30, start=start, budget_s=0.0)
    np.testing.assert_allclose(any_mu, start, rtol=1e-12)
    assert any_bound.value == pytest.approx(inner_minimum_brute(p30, any_mu, *limits30),
                                            rel=1e-9, abs=1e-9 * value)
    assert any_bound.value <= value * (1 + 1e-9)


def test_pressure_bound_is_below_schedules_within_the_limits(p30, pressure30):
    """Limits set to the envelope of a family of schedules, so that every member keeps
    them: the bound for those limits (converged, and at arbitrary multipliers) is below
    the events of every member."""
    p = p30
    rng = np.random.default_rng(15)
    family = [equal_split(p)] + [random_schedule(p, rng, 0.2, hold) for hold in (1, 5, 30)
                                 for _ in range(3)]
    u = [p.pressures(Q) for Q in family]
    limits = (min(x.min() for x in u), max(x.max() for x in u))
    assert all(within(x, limits) for x in u)
    tried = [events(p, Q) for Q in family]
    start = pressure30[1]
    bound, mu = pressure_bound(p, *limits, start=start, maxiter=60)
    assert demand_bound(p)[0].value < bound.value <= min(tried)
    arbitrary, _ = pressure_bound(p, *limits, start=start * rng.uniform(-1.0, 3.0, start.size),
                                  budget_s=0.0)
    assert arbitrary.value <= min(tried)


def test_pressure_bound_refuses_limits_that_exclude_the_start(p30):
    with pytest.raises(ValueError, match="outside the pressure limits"):
        pressure_bound(p30, p30.u0.min() + 1e3, 35e6)


# ----- the linearised bound ----------------------------------------------------------------
def linear_minimum(p, grad, q_max):
    """min over daily Q with sum_i Q_k,i = D_k, |Q_k,i| <= q_max of grad . Q, and its
    minimiser: one linear programme (HiGHS, on costs scaled to 1: its tolerances are
    absolute, and the gradient is ~1e-4 events per m^3/s)."""
    K, n = grad.shape
    A = sp.kron(sp.eye(K), np.ones((1, n)), format="csr")
    scale = np.abs(grad).max()
    res = linprog(grad.ravel() / scale, A_eq=A, b_eq=p.D, bounds=(-q_max, q_max),
                  method="highs")
    assert res.status == 0, res.message
    return res.fun * scale, res.x.reshape(K, n)


@pytest.fixture(scope="module", params=[10.0, 3.0])
def box_case(request, p_year):
    """q_max, 20 random daily schedules within it, and the schedules to linearise at: a
    random one in the box, the equal split and the optimiser's after half a second."""
    q_max = request.param
    inside = daily_box_schedules(p_year, q_max, seed=16)
    best = optimise(p_year, block_steps=30, q_max=q_max, budget_s=0.5)
    at = {"random": daily_box_schedules(p_year, q_max, seed=17, count=1)[0],
          "equal split": equal_split(p_year), "optimiser": best.Q}
    return q_max, inside, [events(p_year, Q) for Q in inside], at


@pytest.mark.parametrize("point", ["random", "equal split", "optimiser"])
def test_linearised_bound_is_below_every_daily_schedule_in_the_box(p_year, box_case, point):
    p = p_year
    q_max, inside, tried, at = box_case
    Q_hat = at[point]
    assert np.abs(Q_hat).max() <= q_max + 1e-9
    assert np.abs(Q_hat.sum(axis=1) - p.D).max() <= 1e-9
    ev = evaluate(p, Q_hat)
    bound = linearised(p, ev.events, Q_hat, ev.grad, q_max)
    lp, vertex = linear_minimum(p, ev.grad, q_max)
    linear = float((ev.grad * Q_hat).sum())
    # HiGHS's optimum to its tolerance, in a difference of terms larger than the bound
    scale = abs(ev.events) + abs(lp) + abs(linear)
    assert bound.value == pytest.approx(ev.events + lp - linear, rel=0, abs=1e-9 * scale)
    assert bound.value <= ev.events
    assert bound.value <= min(tried)
    assert bound.value <= events(p, vertex)  # the linear programme's own minimiser
    assert bound.value <= events(p, 0.5 * (vertex + Q_hat))


def test_linearised_bound_at_a_converged_box_optimum(p30, opt30_box):
    """First order at a converged optimum of one 30-day block with |Q_i| <= 3: no block
    schedule in the box lowers the linearisation (the block problem's optimality), so the
    bound's gap there comes from the daily schedules it also covers."""
    p, o = p30, opt30_box
    assert not o.stopped_by_budget
    assert np.abs(o.Q).max() == pytest.approx(3.0)  # the limit binds
    G = o.grad.sum(axis=0)  # one block: d E / d x
    share = p.D / p.n_wells
    res = linprog(G / np.abs(G).max(), A_eq=np.ones((1, p.n_wells)), b_eq=[0.0],
                  bounds=(-3.0 - share.min(), 3.0 - share.max()), method="highs")
    block_gain = float(G @ res.x) - float(G @ o.x[0])
    assert block_gain >= -1e-6 * o.events
    bound = linearised(p, o.events, o.Q, o.grad, 3.0)
    assert bound.value <= o.events
    assert demand_bound(p)[0].value <= o.events


def test_lagrangian_bound_is_below_block_schedules_within_both_limits(p60):
    """The linearised Lagrangian (any multipliers >= 0, at the optimiser's result or not)
    is below every 30-day block schedule that keeps both the well-rate box and the
    pressure limits; the limits are the envelope of such a family, so each member keeps
    them."""
    from cosim.optimal.bound import lagrangian
    from cosim.optimal.schedule import Blocks, project_box
    p, q_max = p60, 3.0
    blocks = Blocks(p, 30)
    lo, hi = blocks.box(q_max)
    rng = np.random.default_rng(21)
    family = [blocks.schedule(project_box(rng.normal(0.0, s, (blocks.n_blocks, p.n_wells)),
                                          lo, hi)) for s in (0.5, 1.0, 2.0, 4.0) * 3]
    u = [p.pressures(Q) for Q in family]
    limits = (min(x[1:].min() for x in u), max(x[1:].max() for x in u))
    tried = min(events(p, Q) for Q in family)
    best = optimise(p, 30, q_max, limits, budget_s=3.0)
    shape = (2, p.n_sub_total, p.n_nodes)
    for multipliers in (best.multipliers, rng.exponential(0.01, shape), np.zeros(shape)):
        for at in (best.Q, family[0]):
            L, grad = lagrangian(p, at, multipliers, limits)
            assert linearised(p, L, at, grad, q_max, 30).value <= tried


def test_bounds_are_below_the_controllers_own_schedule():
    """The feasible design's super-twisting loop (in-process, 180 days): its recorded
    well rates meet the demand, the functional counts the run's own events from them, and
    both bounds lie below (the controller's pressures stay within its run's envelope)."""
    import cosim
    from tests.optimal.helpers import build
    run = cosim.simulate("scenario-1-feasible", engine="inprocess", stop="180d")
    Q = run.table.columns(run.table.matching("controller.Q"))[:-1]  # Q_k over step k
    p = build(180 * 86400.0).problem
    np.testing.assert_allclose(Q.sum(axis=1), p.D, rtol=1e-12, atol=1e-12)
    counted = run["plant.events"][-1] - run["plant.events"][0]
    ev = evaluate(p, Q, False)
    assert abs(ev.events - p.events0 - counted) <= 1e-9 * counted
    assert demand_bound(p)[0].value <= ev.events
    limits = (min(run["plant.u_min"]), max(run["plant.u_max"]))
    assert pressure_bound(p, *limits, budget_s=10.0)[0].value <= ev.events
