"""The event functional E(Q) of cosim.optimal.events against the stepped plant, its
adjoint gradient against finite differences, and its convexity."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.optimal.events import dlog_psi, evaluate, log_psi
from tests.optimal.helpers import equal_split, random_schedule

U_SCALE = 35e6  # [Pa] the scale of the pressure tolerances


def stepped_plant(case, Q):
    """The plant model stepped from the spin-up under Q: (u after every step (K + 1, N),
    the events counted since the start)."""
    model = case.model
    model.state = case.start
    u = [model.state.u]
    for q in Q:
        assert model.step(q, case.step)
        u.append(model.state.u)
    return np.array(u), model.state.events - case.start.events


def steep(p):
    """+-50 and +-20 m^3/s on four wells: over a year the pressure spans ~1.5 to ~30 MPa."""
    Q = equal_split(p)
    Q[:, 0] += 50.0
    Q[:, 5] -= 50.0
    Q[:, 10] += 20.0
    Q[:, 20] -= 20.0
    return Q


def schedule_of(kind, p):
    return random_schedule(p, np.random.default_rng(3), 2.0) if kind == "random" else steep(p)


@pytest.mark.parametrize("case_name, kind", [("year", "random"), ("year", "steep"),
                                             ("sub3", "random"), ("sub3", "steep")])
def test_events_and_pressures_are_the_stepped_plants(request, case_name, kind):
    """One year (one sub-step a day, the modal recursion by filter) and 30 days of three
    sub-steps a day (the recursion by vector steps)."""
    case = request.getfixturevalue(case_name)
    p = case.problem
    Q = schedule_of(kind, p)
    u_plant, events_plant = stepped_plant(case, Q)
    ev = evaluate(p, Q, gradient=False)
    assert events_plant > 0.05
    assert abs(ev.events - events_plant) <= 1e-9 * events_plant
    assert np.abs(ev.u[-1] - u_plant[-1]).max() <= 1e-10 * U_SCALE
    assert np.abs(ev.u[::p.n_sub] - u_plant).max() <= 1e-10 * U_SCALE
    assert ev.u.shape == (p.n_sub_total + 1, p.n_nodes)
    assert ev.events == pytest.approx(p.events0 + p.w @ ev.node_events, rel=1e-14)


@pytest.mark.parametrize("case_name", ["year", "sub3"])
def test_mean_pressure_is_fixed_by_the_demand(request, case_name):
    """The mass balance the bounds rest on: w . u_s is the same at every sub-step for every
    schedule that meets the demand, and it is Problem.mean_pressure()."""
    p = request.getfixturevalue(case_name).problem
    mean = p.mean_pressure()
    for Q in (equal_split(p), random_schedule(p, np.random.default_rng(4), 3.0), steep(p)):
        assert np.abs(p.pressures(Q) @ p.w - mean).max() <= 1e-10 * U_SCALE


def central_difference(p, Q, d, h):
    return (evaluate(p, Q + h * d, False).events - evaluate(p, Q - h * d, False).events) / (2 * h)


@pytest.mark.parametrize("name", ["p60", "p_year", "sub3"])
def test_gradient_against_central_differences(request, name):
    p = request.getfixturevalue(name)
    p = getattr(p, "problem", p)
    rng = np.random.default_rng(5)
    Q = random_schedule(p, rng, 2.0)
    grad = evaluate(p, Q).grad
    assert grad.shape == Q.shape
    for _ in range(3):  # random directions, entries of unit size
        d = rng.normal(size=Q.shape)
        assert central_difference(p, Q, d, 1e-3) == pytest.approx(float((grad * d).sum()),
                                                                 rel=1e-6)
    K = p.n_steps
    for k, i in [(0, 3), (K // 2, 17), (K - 1, 28)]:  # one well in one step; the last step
        d = np.zeros_like(Q)  # moves only the final pressure: the adjoint's end condition
        d[k, i] = 1.0
        assert central_difference(p, Q, d, 1e-2) == pytest.approx(grad[k, i], rel=1e-6)


def test_events_are_convex_along_random_chords(p_year):
    p = p_year
    rng = np.random.default_rng(7)
    for scale in (1.0, 10.0):
        Q1, Q2 = random_schedule(p, rng, scale), random_schedule(p, rng, scale, hold=30)
        E1, E2 = (evaluate(p, Q, False).events for Q in (Q1, Q2))
        for t in (0.25, 0.5, 0.75):
            Et = evaluate(p, (1 - t) * Q1 + t * Q2, False).events
            assert Et <= (1 - t) * E1 + t * E2


def test_log_psi_and_its_derivative_against_their_series_near_zero():
    """ln psi(g) = g/2 + g^2/24 - g^4/2880 + ..., d/dg = 1/2 + g/12 - g^3/720 + ...:
    |g| < 1e-3, both signs, down to the smallest normal numbers (the plant's g is
    gamma1 (u_s - u_s+1) + gamma2 R* dt, which a rising pressure can bring to 0)."""
    g = np.concatenate([np.logspace(-300, -3, 400), -np.logspace(-300, -3, 400)])
    with np.errstate(all="ignore"):
        lp, dlp = log_psi(g), dlog_psi(g)
    np.testing.assert_allclose(lp, g / 2 + g**2 / 24 - g**4 / 2880, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(dlp, 0.5 + g / 12 - g**3 / 720, rtol=0, atol=1e-6)
    assert dlog_psi(np.array([0.0]))[0] == 0.5 and log_psi(np.array([0.0]))[0] == 0.0
    big = np.array([-700.0, -30.0, 30.0, 700.0])  # against the direct forms
    np.testing.assert_allclose(log_psi(big), np.log(np.expm1(big) / big), rtol=1e-12)
    np.testing.assert_allclose(dlog_psi(big), 1 / (1 - np.exp(-big)) - 1 / big, rtol=1e-12)
