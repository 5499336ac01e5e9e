"""The controller's numerics alone: the law against eq:Q/eq:Qr, sampled closed loops on
a known uncertain plant, the unit conversion, the checks, the weights and the limits."""
from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear, minimize

from controller_fmu.gains import PaperGains, exponents, gains_to_si
from controller_fmu.law import (
    SampledSuperTwisting,
    SuperTwistingLaw,
    spow,
    tracking_errors,
)
from controller_fmu.nominal import check_constants, nominal_B0
from controller_fmu.saturation import limit_rates
from controller_fmu.table import default_weights
from controller_fmu.weights import cost, optimise_weights, scenario_pattern
from fmi_facade.variables import SECONDS_PER_DAY as DAY
from fmi_facade.variables import SECONDS_PER_YEAR as YR
from reservoir.geometry import load_geometry
from reservoir.parameters import PlantParameters
from reservoir.regions import output_regions

REGIONS = output_regions()
PLANT = PlantParameters()
SI = PaperGains().si()
B0 = nominal_B0(REGIONS, SI["beta0"], PLANT.thickness)
W1 = default_weights()[:1]
W2 = optimise_weights(B0, scenario_pattern(2, 29), starts=4).W


def uncertainty(seed: int, norm: float, symmetric: bool = False) -> np.ndarray:
    """I + Delta B with ||Delta B|| = norm < 1 (eq:DeltaBbound)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    if symmetric:
        Qo, _ = np.linalg.qr(A)
        return np.eye(6) + Qo @ np.diag(np.linspace(-norm, norm, 6)) @ Qo.T
    return np.eye(6) + norm * A / np.linalg.norm(A, 2)


# ----- the law ------------------------------------------------------------------------------
def test_signed_power_is_elementwise_and_odd():
    x = np.array([-4.0, -1.0, 0.0, 2.25])
    assert np.array_equal(spow(x, 0.5), [-2.0, -1.0, 0.0, 1.5])
    assert np.array_equal(spow(x, 0.0), [-1.0, -1.0, 0.0, 1.0])


def test_errors_follow_eq_error():
    sigma = tracking_errors([2.0, 3.0], [5.0], [1.0, 1.0], [1.0], gamma10=2.0, R0star=0.5)
    assert np.array_equal(sigma, [1.0, 2.0, 4.0])


def test_without_demand_rows_the_law_is_eq_Q():
    law = SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0)
    rng = np.random.default_rng(1)
    sigma, nu = rng.normal(scale=1e5, size=6), rng.normal(scale=1e-2, size=6)
    B0_right = B0.T @ np.linalg.inv(B0 @ B0.T)  # B0^+ = B0^T (B0 B0^T)^-1
    expected = B0_right @ (-SI["K1"] * np.sqrt(np.abs(sigma)) * np.sign(sigma) + nu)
    Q = law.command(sigma, nu, []).Q
    assert np.allclose(Q, expected, rtol=1e-12, atol=0)
    assert np.allclose(B0 @ Q, law.feedback(sigma, nu), rtol=1e-12)


def test_demand_term_is_minimum_norm_and_feedback_stays_in_null_space():
    law = SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W1)
    D = np.array([-2.0])
    Q0 = law.command(np.zeros(6), np.zeros(6), D).Q
    assert np.allclose(Q0, W1[0] * D[0] / (W1[0] @ W1[0]), rtol=1e-13)
    v = np.random.default_rng(2).normal(size=6)
    Qv = law.command(np.zeros(6), v, [0.0]).Q
    assert abs(W1[0] @ Qv) < 1e-13 * np.linalg.norm(W1) * np.linalg.norm(Qv)
    assert np.allclose(B0 @ Qv, v, rtol=1e-10)  # B0 W̄ (B0 W̄)^+ = I


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e9, 1e9, allow_nan=False), min_size=6, max_size=6),
       st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=6, max_size=6),
       st.floats(-1e3, 1e3, allow_nan=False), st.floats(-1e3, 1e3, allow_nan=False))
def test_demand_holds_whatever_sigma(sigma, nu, d1, d2):
    for W, D in ((W1, np.array([d1])), (W2, np.array([d1, d2]))):
        Q = SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W).command(sigma, nu, D).Q
        scale = max(np.linalg.norm(D), np.linalg.norm(W) * np.linalg.norm(Q))
        assert np.linalg.norm(W @ Q - D) <= 1e-12 * scale


# ----- sampled closed loop on a known uncertain plant ----------------------------------
def closed_loop(law, M, H, T, sigma0, d_integral, D_of_t, check_demand=True):
    """sigma' = M B0 Q + d(t) integrated exactly over each hold interval."""
    ctrl = SampledSuperTwisting(law)
    sigma = np.array(sigma0, float)
    out = ctrl.start(sigma, D_of_t(0.0))
    history = []
    for k in range(int(round(T / H))):
        t = k * H
        sigma = sigma + H * M @ (B0 @ out.Q) + d_integral(t, t + H)
        D = D_of_t(t + H)
        out = ctrl.step(H, sigma, D)
        if check_demand:
            scale = max(np.linalg.norm(D), np.linalg.norm(law.W) * np.linalg.norm(out.Q))
            assert np.linalg.norm(law.W @ out.Q - D) <= 1e-12 * scale
        history.append(sigma.copy())
    return np.array(history)


def test_super_twisting_band_shrinks_with_H_squared():
    """l = -1: after reaching, |sigma| stays in a band of order K2 H^2 (discrete ST).

    The band is measured as the RMS of sigma over the last third of each run: the peak of
    a limit cycle depends on where the samples fall in its phase (peak-based orders
    scatter over 1.7..2.2 between successive H), its RMS does not. O(H^2) with one
    constant means a fitted order of 2 (within 0.1, as for the mesh convergence) and the
    same normalised band RMS / (K2 H^2) at every H (within 10 %, i.e. an order within
    log2(1.1) / 3 = 0.05 of 2 over the factor 8 in H)."""
    rng = np.random.default_rng(3)
    M = uncertainty(3, 0.4)
    amp = 0.5e6 / YR * rng.uniform(0.5, 1.0, 6)  # 0.5 MPa/yr, |d'| ~ 3 MPa/yr^2
    w = 2 * np.pi / YR * rng.uniform(0.5, 2.0, 6)
    phase = rng.uniform(0, 2 * np.pi, 6)

    def d_integral(t0, t1):
        return amp / w * (np.cos(w * t0 + phase) - np.cos(w * t1 + phase))

    def demand(t):  # seasonal extraction
        return np.array([-1.5 * (1 + 0.3 * np.sin(2 * np.pi * t / YR))])

    law = SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W1)
    steps = np.array([4.0, 2.0, 1.0, 0.5]) * DAY
    bands = []
    for H in steps:
        s = closed_loop(law, M, H, 3 * YR, 1e5 * np.sign(rng.normal(size=6)), d_integral, demand)
        bands.append(np.sqrt(np.mean(s[-len(s) // 3:] ** 2)))
    order = np.polyfit(np.log(steps), np.log(bands), 1)[0]
    assert order == pytest.approx(2.0, abs=0.1), (order, bands)
    normalised = np.array(bands) / (SI["K2"][0] * steps**2)
    assert normalised.max() / normalised.min() < 1.1, normalised


def test_linear_law_decays_exponentially_at_the_predicted_rate():
    """l = 0 is PI: with a constant perturbation sigma -> 0 exponentially. The sampled
    loop in (sigma, nu - nu*) is x_k+1 = (I + H A) x_k with
    A = [[-M K1, M], [-K2, 0]], so the rate is -log rho(I + H A) / H, which tends to
    -max Re eig(A) as H -> 0. The last channel is made slowest so that one mode
    dominates the fit."""
    K1, K2 = gains_to_si(np.r_[np.full(5, 0.1), 0.02], np.r_[np.full(5, 1e-3), 4e-5], 0.0)
    law = SuperTwistingLaw(B0, K1, K2, 0.0, W1)
    M = uncertainty(5, 0.4)
    d = np.random.default_rng(5).normal(scale=1e-2, size=6)  # constant perturbation [Pa/s]
    H = DAY
    s = closed_loop(law, M, H, 3000 * DAY, np.full(6, 1e5), lambda t0, t1: d * (t1 - t0),
                    lambda t: np.array([-1.0]))
    t = H * np.arange(1, len(s) + 1)
    window = t > 1000 * DAY
    rate = -np.polyfit(t[window], np.log(np.linalg.norm(s[window], axis=1)), 1)[0]
    A = np.block([[-M @ np.diag(K1), M], [-np.diag(K2), np.zeros((6, 6))]])
    discrete = -np.log(np.abs(np.linalg.eigvals(np.eye(12) + H * A)).max()) / H
    continuous = -np.linalg.eigvals(A).real.max()
    assert rate == pytest.approx(discrete, rel=1e-4)
    assert rate == pytest.approx(continuous, rel=5e-3)
    assert np.linalg.norm(s[-1]) < 1e-3 * np.linalg.norm(s[0])


# ----- units --------------------------------------------------------------------------------
def test_paper_gains_in_si():
    assert SI["K1"][0] == pytest.approx(1.5e-2 * 1e3 / 86400.0, rel=1e-15)
    assert SI["K2"][0] == pytest.approx(1.1e-4 * 1e6 / 86400.0**2, rel=1e-15)
    assert SI["gamma10"] == pytest.approx(5.52e-2)
    assert SI["beta0"] == pytest.approx(0.8 * 5.7e-10)
    # Levant's tuning K1 = 1.5 sqrt(L), K2 = 1.1 L with one L: the paper's gains are a pair.
    L = PaperGains().K2 / 1.1
    assert PaperGains().K1 == pytest.approx(1.5 * np.sqrt(L), rel=1e-12)


@pytest.mark.parametrize("l", [-1.0, -0.5, 0.0])
def test_si_law_equals_paper_unit_law(l):
    """The same physical run in (Pa, s, m^3/s) and in (MPa, day, m^3/day)."""
    P, T = 1e6, DAY
    K1p, K2p = np.full(6, 1.5e-2), np.full(6, 1.1e-4)
    K1, K2 = gains_to_si(K1p, K2p, l)
    si = SampledSuperTwisting(SuperTwistingLaw(B0, K1, K2, l, W1))
    paper = SampledSuperTwisting(SuperTwistingLaw(B0 / P, K1p, K2p, l, W1))
    rng = np.random.default_rng(7)
    H = 0.7 * DAY
    for k in range(50):
        sigma, D = rng.normal(scale=2e5, size=6), rng.normal(scale=2.0, size=1)
        if k == 0:
            a, b = si.start(sigma, D), paper.start(sigma / P, D * T)
        else:
            a, b = si.step(H, sigma, D), paper.step(H / T, sigma / P, D * T)
        assert np.allclose(b.Q / T, a.Q, rtol=0, atol=1e-12 * np.abs(a.Q).max())
        assert np.allclose(paper.nu * P / T, si.nu, rtol=0, atol=1e-12 * np.abs(si.nu).max())


def test_exponents():
    assert exponents(-1.0) == (0.5, 0.0)
    assert exponents(0.0) == (1.0, 1.0)


# ----- refusals ----------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, message", [
    ({"W": np.ones((1, 29))}, "B0 W̄ must have full row rank"),
    ({"W": np.vstack([W1, 2 * W1])}, "W must have full row rank"),
    ({"l": 0.5}, "l must lie in [-1, 0]"),
    ({"l": -1.5}, "l must lie in [-1, 0]"),
    ({"K1": -1.0}, "K1 must be a positive diagonal"),
    ({"K2": 0.0}, "K2 must be a positive diagonal"),
    ({"W": np.ones((24, 29))}, "n_r + m <= n"),
    ({"Q_max": 0.0}, "Q_max must be positive"),
    ({"W": np.full((1, 29), np.nan)}, "W entries must be finite"),
])
def test_law_refuses_bad_configurations(kwargs, message):
    args = {"B0": B0, "K1": SI["K1"], "K2": SI["K2"], "l": -1.0, "W": W1} | kwargs
    with pytest.raises(ValueError, match=re.escape(message)):
        SuperTwistingLaw(**args)


def test_B0_without_a_well_in_a_region_is_refused():
    e = REGIONS.incidence.copy()
    e[0] = 0.0
    with pytest.raises(ValueError, match="B0 must have full row rank"):
        SuperTwistingLaw(nominal_B0(REGIONS, SI["beta0"], 200.0, e), 1.0, 1.0, -1.0)


@pytest.mark.parametrize("change, message", [
    ({"beta0": 2.0 * 5.7e-10}, "beta0 < 2 beta"),
    ({"gamma10": 1e-7}, r"\|Delta B_R\| < 1"),
    ({"R0star": -1.0}, "R0star must be positive"),
])
def test_constants_of_the_proof_are_checked(change, message):
    args = {"beta0": SI["beta0"], "beta": PLANT.compressibility, "gamma10": SI["gamma10"],
            "R0star": SI["R0star"], "gamma1_max": PLANT.gamma1_max,
            "R_bound": 100 * PLANT.background_rate} | change
    with pytest.raises(ValueError, match=message):
        check_constants(**args)


def test_paper_constants_pass_the_checks():
    check_constants(SI["beta0"], PLANT.compressibility, SI["gamma10"], SI["R0star"],
                    PLANT.gamma1_max, 100 * PLANT.background_rate)


def test_B0_follows_eq_B01():
    for i in range(6):
        for j in range(29):
            inside = REGIONS.incidence[i, j] == 1
            expected = REGIONS.sign[i] / (SI["beta0"] * 200.0 * REGIONS.area[i]) if inside else 0
            assert B0[i, j] == pytest.approx(expected, rel=1e-15)
    assert np.all(REGIONS.incidence.sum(axis=0) == 1)  # each well in exactly one region
    # the six output regions partition the outline: their areas add up to the polygon's
    # (shoelace formula on the geometry file's vertices), to round-off
    x, y = np.asarray(load_geometry().outline_km, float).T * 1e3
    outline = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert REGIONS.area.sum() == pytest.approx(outline, rel=1e-12)


# ----- weights -----------------------------------------------------------------------------
def test_cost_is_the_stacked_minimum_norm_inverse():
    """W̄ (B0 W̄)^+ = first m columns of pinv([B0; W]) (same minimum-norm solution)."""
    stacked = np.linalg.pinv(np.vstack([B0, W1]))[:, :6]
    assert cost(B0, W1) == pytest.approx(np.linalg.norm(stacked, 2), rel=1e-10)


@pytest.mark.parametrize("scenario", [1, 2])
def test_optimised_weights_respect_pattern_and_bounds_and_beat_ones(scenario):
    pattern = scenario_pattern(scenario, 29)
    result = optimise_weights(B0, pattern, starts=8)
    on = pattern != 0
    assert np.all(result.W[~on] == 0)
    assert np.all((result.W[on] >= 0.8) & (result.W[on] <= 1.2))
    assert result.cost_ones == np.inf  # W constant on every region is singular
    assert np.isfinite(result.cost) and result.cost == pytest.approx(cost(B0, result.W))
    rng = np.random.default_rng(11)
    for _ in range(20):  # no random admissible W does better
        W = np.where(on, rng.uniform(0.8, 1.2, pattern.shape), 0.0)
        assert cost(B0, W) >= result.cost


def test_optimiser_matches_brute_force_on_a_small_problem():
    """2 regions x 3 wells: every corner of [0.8, 1.2]^6 enumerated."""
    small = np.array([[1.0, 1, 1, 0, 0, 0], [0, 0, 0, -0.5, -0.5, -0.5]])
    corners = np.array(np.meshgrid(*[[0.8, 1.2]] * 6)).reshape(6, -1).T
    best = min(cost(small, c[None, :]) for c in corners)
    assert optimise_weights(small, np.ones((1, 6)), starts=8).cost <= best * (1 + 1e-9)


def test_a_search_kept_by_another_process_is_bitwise_the_search(monkeypatch, tmp_path):
    from controller_fmu import weights
    from cosim.engine.cache import SpinUpCache
    pattern = scenario_pattern(2, 29)
    fresh = optimise_weights(B0, pattern, starts=3, seed=5)
    SpinUpCache(tmp_path).save_weights()  # what `cosim run` keeps for the next run
    monkeypatch.setattr(weights, "_FOUND", {})  # a new process
    monkeypatch.setattr(weights, "_optimise", lambda *a: pytest.fail("searched again"))
    SpinUpCache(tmp_path).load_weights()
    kept = optimise_weights(B0, pattern, starts=3, seed=5)
    assert kept.W.tobytes() == fresh.W.tobytes() and not kept.W.flags.writeable
    assert (kept.cost, kept.cost_ones) == (fresh.cost, fresh.cost_ones)
    # other inputs are another search, and a damaged file is no result at all
    monkeypatch.setattr(weights, "_FOUND", {})
    (tmp_path / "weights.json").write_text('{"key": {"W": "x"}, "other": 1')
    SpinUpCache(tmp_path).load_weights()
    with pytest.raises(pytest.fail.Exception, match="searched again"):
        optimise_weights(B0, pattern, starts=3, seed=6)


# ----- rate limits -------------------------------------------------------------------------
def qp_reference(q, W, D, u):
    res = minimize(lambda x: 0.5 * np.sum((x - q) ** 2), np.clip(q, -u, u), jac=lambda x: x - q,
                   method="SLSQP", bounds=[(-u, u)] * len(q),
                   constraints=[{"type": "eq", "fun": lambda x: W @ x - D, "jac": lambda x: W}],
                   options={"ftol": 1e-15, "maxiter": 500})
    return res.x


@pytest.mark.parametrize("seed", range(6))
def test_limits_project_onto_box_and_demand(seed):
    rng = np.random.default_rng(seed)
    W = W2 if seed % 2 else W1
    q = rng.normal(scale=1.0, size=29)
    D = rng.uniform(-3, 3, size=W.shape[0])
    out = limit_rates(q, W, D, 0.6)
    assert out.active and out.feasible
    assert np.all(np.abs(out.Q) <= 0.6 * (1 + 1e-14))
    assert np.linalg.norm(W @ out.Q - D) <= 1e-12 * np.linalg.norm(D)
    # Optimality (KKT) of min |x - q|^2 / 2 subject to W x = D, |x| <= u, checked
    # directly: x = clip(q - W^T lam, -u, u) for one multiplier lam. The free entries fix
    # lam (least squares, exact to round-off); each entry at a bound must be pushed
    # beyond it by q - W^T lam.
    x, u = out.Q, 0.6
    free = np.abs(x) < u * (1 - 1e-12)
    lam = np.linalg.lstsq(W[:, free].T, (q - x)[free], rcond=None)[0]
    unclipped = q - W.T @ lam
    assert np.allclose(unclipped[free], x[free], rtol=0, atol=1e-12)
    assert np.all(unclipped[x >= u * (1 - 1e-12)] >= u - 1e-12)
    assert np.all(unclipped[x <= -u * (1 - 1e-12)] <= -u + 1e-12)
    # and the general-purpose solver: ftol = 1e-15 on an objective of unit strong
    # convexity puts its answer within sqrt(2 ftol) ~ 4.5e-8 of the optimum
    assert np.allclose(x, qp_reference(q, W, D, u), rtol=0, atol=1e-7)


def test_infeasible_demand_meets_the_nearest_deliverable_demand():
    D = np.array([-40.0])  # more than 29 wells at 1 m^3/s with weights <= 1.2 can extract
    law = SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W1, Q_max=1.0)
    out = law.command(np.zeros(6), np.zeros(6), D)
    assert not out.feasible and out.active
    best = lsq_linear(W1, D, bounds=(-1.0, 1.0)).x
    assert W1 @ out.Q == pytest.approx(W1 @ best, rel=1e-12)
    assert np.allclose(out.Q, -1.0)  # every participating well at the limit


def test_limits_without_demand_rows_clip():
    q = np.linspace(-2, 2, 29)
    assert np.array_equal(limit_rates(q, np.zeros((0, 29)), np.zeros(0), 1.0).Q,
                          np.clip(q, -1, 1))


def _pushed_loop(Q_max, days=800, push_days=200):
    """sigma' = B0 Q + d with d = 0.05 Pa/s (1.6 MPa/yr) on every region for
    ``push_days``, then 0; the daily nu, limit flags and max |sigma|."""
    ctrl = SampledSuperTwisting(SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W1, Q_max))
    sigma = np.zeros(6)
    out = ctrl.start(sigma, [-1.0])
    nus, active, band = [], [], []
    for k in range(days):
        d = np.full(6, 0.05) if k < push_days else np.zeros(6)
        sigma = sigma + DAY * (B0 @ out.Q + d)
        out = ctrl.step(DAY, sigma, [-1.0])
        if Q_max is not None:
            assert np.all(np.abs(out.Q) <= Q_max * (1 + 1e-14)) and out.feasible
        assert abs(W1 @ out.Q + 1.0) <= 1e-12
        nus.append(ctrl.nu.copy())
        active.append(out.active)
        band.append(np.abs(sigma).max())
    return np.array(nus), active, np.array(band)


def test_a_limited_controller_restored_from_its_state_continues_bitwise():
    """The anti-windup test needs the excess at the held sample, which the controller
    keeps from its last command; a controller given only get_state() must find the same."""
    def law():
        return SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W1, 0.4)
    ctrl, sigma = SampledSuperTwisting(law()), np.zeros(6)
    out = ctrl.start(sigma, [-1.0])
    # the twin has a life of its own before (another push): nothing of it may remain
    twin, other = SampledSuperTwisting(law()), np.zeros(6)
    other_out = twin.start(other, [-1.0])
    runs = {"kept": [], "restored": []}
    for k in range(120):
        sigma = sigma + DAY * (B0 @ out.Q + 0.05)
        if k < 60:
            other = other + DAY * (B0 @ other_out.Q + 0.2)
            other_out = twin.step(DAY, other, [-1.0])
        if k == 60:
            assert ctrl.limited and twin.limited  # taken while the limit is pushed
            twin.set_state(ctrl.get_state())
        out = ctrl.step(DAY, sigma, [-1.0])
        runs["kept"].append((out.Q, ctrl.nu))
        if k >= 60:
            twin_out = twin.step(DAY, sigma, [-1.0])
            runs["restored"].append((twin_out.Q, twin.nu))
    for (Q, nu), (Q_twin, nu_twin) in zip(runs["kept"][60:], runs["restored"]):
        assert Q.tobytes() == Q_twin.tobytes() and nu.tobytes() == nu_twin.tobytes()


def test_anti_windup_freezes_nu_while_the_limit_is_pushed():
    """A perturbation the limited wells cannot reject for 200 days, then none: nu stays
    put while the limit is pushed (no wind-up), W Q = D and |Q| <= Q_max hold throughout,
    and the loop recovers to the unlimited band once the perturbation is gone."""
    Q_max = 0.4  # unlimited rejection of d needs about 0.67 m^3/s per well
    nus, active, band = _pushed_loop(Q_max)
    assert all(active[50:200])
    assert np.array_equal(nus[50], nus[199])  # frozen, not integrating K2 H each day
    # l = -1 (a2 = 0): a step that is not frozen moves each nu by exactly H K2 sign(sigma),
    # so nu holds at most what the steps before the limit engaged integrated (+1: the
    # step in which it engaged)
    free_steps = 1 + sum(not a for a in active[:200])
    assert np.abs(nus[199]).max() <= free_steps * DAY * SI["K2"][0] * (1 + 1e-12)
    # recovered: the band of the same loop without the limit, from the same start under
    # the same perturbation (the limit cycle it settles into does not remember the push)
    _, _, band_unlimited = _pushed_loop(None)
    assert not active[-1]
    assert band[-100:].max() == pytest.approx(band_unlimited[-100:].max(), rel=1e-6)
