"""The plant's numerics alone, against physics and closed forms."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.linalg import eigh
from scipy.sparse.linalg import eigsh
from skfem import Basis, ElementTriP1, Functional

from plant_fmu.model import PlantState, ReservoirModel
from plant_fmu.seismicity import logistic_events, logistic_integral, logistic_step
from reservoir.fem import discretize
from reservoir.parameters import PlantParameters

YEAR = 365.25 * 86400.0


def total_pressure_volume(model: ReservoirModel) -> float:
    """int u dA [Pa m^2]."""
    return model.disc.area * model.mean_pressure()


def test_mass_balance_to_round_off():
    """d/dt int u dA = sum Q / (beta h): exact for the discrete scheme, any step sizes."""
    model = ReservoirModel()
    p = model.params
    rng = np.random.default_rng(1)
    before = total_pressure_volume(model)
    injected = 0.0
    for H in rng.uniform(0.3, 40.0, size=60) * 86400.0:
        Q = rng.normal(0.0, 5.0, model.n_wells)
        assert model.step(Q, H)
        injected += Q.sum() * H / (p.compressibility * p.thickness)
    change = total_pressure_volume(model) - before
    assert change == pytest.approx(injected, rel=1e-11, abs=1e-12 * model.disc.area * p.initial_pressure)


def test_relaxes_to_conserved_mean_without_flow():
    """Without flow, backward Euler with a fixed sub-step dt multiplies the component of
    u - mean along each generalised eigenvector K v = lam M v by (1 + c lam dt)^-1 per
    sub-step, and keeps the mean. The model must follow that modal solution, computed
    here from a dense eigendecomposition of its M and K, to round-off: at most one ulp
    of the mean pressure per sub-step, accumulated linearly (the scheme contracts every
    non-constant mode, so round-off is never amplified). After 10 years the slowest
    mode has decayed by (1 + c lam_2 dt)^-N ~ 4e-16, so the field is uniform to that
    same round-off."""
    model = ReservoirModel()
    p = model.params
    x, y = model.disc.mesh.mesh.p
    u0 = 30e6 + 5e6 * np.cos(np.pi * x / 3e4) * np.sin(np.pi * y / 4e4)
    model.state = PlantState(u=u0, R=model.state.R, events=0.0)
    mean0 = model.mean_pressure()
    M, K = model.disc.M.toarray(), model.disc.K.toarray()
    lam, V = eigh(K, M)  # V^T M V = I; lam[0] = 0 is the constant mode
    coefficients = V[:, 1:].T @ (M @ (u0 - mean0))
    H = 0.25 * YEAR
    n = int(np.ceil(H / p.max_step))  # equal sub-steps of at most max_step
    dt = H / n
    ulp = np.finfo(float).eps * mean0
    for k in range(1, 41):
        assert model.step(np.zeros(model.n_wells), H)
        if k in (4, 40):  # 1 and 10 years
            decay = (1 + p.diffusivity * lam[1:] * dt) ** (-k * n)
            exact = mean0 + V[:, 1:] @ (coefficients * decay)
            assert np.abs(model.state.u - exact).max() <= k * n * ulp
    assert (1 + p.diffusivity * lam[1] * dt) ** (-40 * n) < 1e-15
    assert model.mean_pressure() == pytest.approx(mean0, rel=1e-13)
    assert np.ptp(model.state.u) <= 2 * 40 * n * ulp


def test_p1_spatial_convergence_rate_is_two(rectangle_geometry):
    """Neumann eigenmode on a rectangle: u = exp(-c k^2 t) cos(k x), k = pi/L.

    The semi-discrete solution is integrated exactly in time, so the error is the P1
    spatial error alone; its L2 norm must fall as h^2. Exact in time: the modes of
    K v = lam M v with c T lam > 40 are damped below e^-40 ~ 4e-18 of the data, so the
    lowest modes from a sparse shift-invert eigensolver (K is singular: shift below 0)
    give exp(-c T M^-1 K) u0 to double precision, with no dense eigendecomposition.

    Asserted, as theory gives for smooth solutions (error = C h^2 (1 + O(h))): the fitted
    order is 2 within 0.05; the order between successive levels approaches 2, its
    pre-asymptotic deviation shrinking with h (at least by 0.6 per halving, a halving with
    20 % slack); and the finest error is within a small factor (3) of the P1
    interpolation error of the same exact solution, the best-approximation scale
    C h^2 |u|_H2 that a quasi-optimal Galerkin solution cannot be far from."""
    geometry = rectangle_geometry(edge=2.0)
    c = PlantParameters().diffusivity
    L = 20e3
    k = np.pi / L
    T = 1.0 / (c * k**2)  # one e-folding
    exact_at_T = np.exp(-c * k**2 * T)
    errors, interpolation = [], []
    for level in range(4):
        disc = discretize(geometry, level)
        mesh = disc.mesh.mesh
        basis = Basis(mesh, ElementTriP1())
        u0 = np.cos(k * mesh.p[0])
        lam, V = eigsh(disc.K, k=min(60, mesh.p.shape[1] - 2), M=disc.M, sigma=-k**2)
        assert c * T * lam.max() > 40  # every mode left out is negligible
        uT = V @ (np.exp(-c * T * lam) * (V.T @ (disc.M @ u0)))  # V^T M V = I

        @Functional
        def squared_error(w):
            return (w["uh"] - exact_at_T * np.cos(k * w.x[0])) ** 2

        errors.append(np.sqrt(squared_error.assemble(basis, uh=basis.interpolate(uT))))
        interpolation.append(np.sqrt(squared_error.assemble(
            basis, uh=basis.interpolate(exact_at_T * u0))))
    h = 0.5 ** np.arange(4)
    slope = np.polyfit(np.log(h), np.log(errors), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.05), (errors, slope)
    deviation = np.abs(np.log2(np.array(errors[:-1]) / errors[1:]) - 2.0)
    assert np.all(deviation[1:] <= 0.6 * deviation[:-1]), (errors, deviation)
    assert errors[-1] <= 3 * interpolation[-1], (errors, interpolation)


@pytest.mark.parametrize("u_rate", [-2e-7, 0.0, 3e-7])  # Pa/s: strong extraction to injection
def test_logistic_step_matches_ode_solution(u_rate):
    p = PlantParameters()
    gamma1 = p.gamma1_max * np.array([0.05, 0.5, 1.0])
    R0 = np.array([0.3, 1.0, 20.0]) * p.background_rate
    alpha = p.gamma2 * p.background_rate - gamma1 * u_rate
    T = 5 * YEAR

    def rhs(t, R):
        return R * (-gamma1 * u_rate - p.gamma2 * (R - p.background_rate))

    ref = solve_ivp(rhs, (0, T), R0, method="Radau", rtol=1e-12, atol=1e-30).y[:, -1]
    one_step = logistic_step(R0, alpha, p.gamma2, T)
    assert one_step == pytest.approx(ref, rel=1e-8)
    many = R0
    for _ in range(100):  # the exact update composes: 100 steps equal one
        many = logistic_step(many, alpha, p.gamma2, T / 100)
    assert many == pytest.approx(one_step, rel=1e-11)


@pytest.mark.parametrize("g", [-50.0, -1.0, -1e-6, 0.0, 1e-6, 1.0, 50.0])
def test_step_event_count_is_the_integral_of_the_closed_form_rate(g):
    """int_0^dt R dt' of one sub-step on one node against adaptive quadrature of the
    closed-form R(t) (seismicity module docstring), to 1e-12 relative, from well below to
    far above R*; the plant's cheap form (no g = 0) and the exact path both."""
    p = PlantParameters()
    dt = p.max_step
    alpha = g / dt
    for R0 in np.array([1e-4, 1.0, 30.0, 1e6]) * p.background_rate:
        def rate(t):
            if alpha == 0.0:
                return R0 / (1 + p.gamma2 * R0 * t)
            return R0 / (np.exp(-alpha * t) - p.gamma2 * R0 * np.expm1(-alpha * t) / alpha)

        exact, err = quad(rate, 0.0, dt, epsabs=0.0, epsrel=1e-13, limit=200)
        assert err < 1e-13 * exact
        paths = (True,) if g == 0.0 else (False, True)
        for exact_at_zero in paths:
            with np.errstate(invalid="ignore", divide="ignore"):  # the caller silences 0/0
                got = logistic_integral(np.array([R0]), np.array([-g]), p.gamma2 * dt,
                                        exact_at_zero)[0] / p.gamma2
            assert got == pytest.approx(exact, rel=1e-12, abs=0), (R0, exact_at_zero)
        assert logistic_events(np.array([R0]), np.array([alpha]), p.gamma2, dt)[0] \
            == pytest.approx(exact, rel=1e-12, abs=0)


def test_events_of_a_step_equal_the_closed_form_over_its_sub_steps():
    """The model's events over one communication step of n sub-steps, and each region's
    share, against the closed form E = sum_n w_n (1/gamma2) ln(1 + gamma2 R0_n
    sum_k dt e^{A_kn} expm1(g_kn)/g_kn), A_kn = sum_{j<k} g_jn, with the g_kn of the
    same backward-Euler pressures, to 1e-12 relative."""
    model = ReservoirModel()
    p = model.params
    Q = np.linspace(-6.0, 3.0, model.n_wells)  # R rises at some nodes, falls at others
    for _ in range(50):  # a state away from the uniform one
        assert model.step(Q, p.max_step)
    s0 = model.state
    H = 30 * p.max_step + 1234.5  # 31 sub-steps
    n, dt = model.substeps(H)
    assert n == 31
    stepper = model.diffusion.stepper(dt)
    u, g = s0.u, []
    for _ in range(n):
        u_new = stepper.step(u, stepper.forcing(-Q, dt))  # extraction and injection swapped
        g.append(p.gamma2 * p.background_rate * dt - model.gamma1 * (u_new - u))
        u = u_new
    g = np.array(g)
    assert g.min() < 0 < g.max()
    A = np.vstack([np.zeros(g.shape[1]), np.cumsum(g, axis=0)[:-1]])
    per_node = np.log1p(p.gamma2 * s0.R * np.sum(dt * np.exp(A) * np.expm1(g) / g, axis=0)) \
        / p.gamma2
    assert model.step(-Q, H)
    d = model.disc
    got = model.outputs()[model.events_index:model.events_index + 1 + model.n_event_regions]
    want = np.concatenate([[d.mean_weights @ per_node],
                           (d.region_weights * (d.region_area / d.area)[:, None]) @ per_node])
    previous = np.concatenate([[s0.events], s0.events_region])
    np.testing.assert_allclose(got - previous, want, rtol=1e-12, atol=0)
    assert np.array_equal(model.state.u, u)  # the same pressures as the model's


def test_a_node_with_g_exactly_zero_takes_the_limit_not_nan():
    """alpha dt = 0 exactly: the ratio (1 - e^-g)/g is 0/0. The plant's cheap form gives
    NaN there and the step is redone with the exact limit, R' = -gamma2 R^2 solved in
    closed form: R = R0 / (1 + gamma2 R0 dt). The step is accepted, not refused."""
    p = PlantParameters()
    model = ReservoirModel(p)
    Q = np.full(model.n_wells, -3.0)
    dt = p.max_step
    probe = model.advance(model.state, Q, dt)
    du = probe.u - model.state.u
    i = int(np.argmax(np.abs(du)))
    drive_dt = p.gamma2 * p.background_rate * dt
    gamma1 = model.gamma1.copy()
    gamma1[i] = drive_dt / du[i]
    while drive_dt - gamma1[i] * du[i] != 0.0:  # land on g = 0 exactly
        gamma1[i] = np.nextafter(gamma1[i], np.inf if drive_dt - gamma1[i] * du[i] > 0
                                 else -np.inf)
    model.gamma1 = gamma1
    R0 = model.state.R[i]
    assert model.step(Q, dt)
    assert model.state.R[i] == pytest.approx(R0 / (1 + p.gamma2 * R0 * dt), rel=1e-14)
    assert np.isfinite(model.state.R).all()


def test_model_sr_equals_closed_form_for_uniform_pressure_rate():
    """With Q = 0 and uniform u, u_t = 0 and R relaxes along the logistic to R*:
    R(t) = R* R0 / (R0 + (R* - R0) e^{-gamma2 R* t})."""
    model = ReservoirModel()
    p = model.params
    R0 = 25 * p.background_rate
    model.state = PlantState(u=model.state.u, R=np.full(model.disc.n_nodes, R0), events=0.0)
    t = 0.0
    for H in [0.5 * YEAR, 2 * YEAR, 7 * YEAR]:
        model.step(np.zeros(model.n_wells), H)
        t += H
        rs = p.background_rate
        exact = rs * R0 / (R0 + (rs - R0) * np.exp(-p.gamma2 * rs * t))
        assert model.seismicity_region_rate() == pytest.approx(exact, rel=1e-12)
        assert model.mean_rate() == pytest.approx(exact, rel=1e-12)


@pytest.mark.parametrize("Q_total", [-1e7, 1e7])  # m^3/s, absurd extraction and injection
def test_rate_stays_positive_and_finite_under_extreme_flow(Q_total):
    model = ReservoirModel()
    Q = np.full(model.n_wells, Q_total / model.n_wells)
    for _ in range(20):
        assert model.step(Q, 30 * 86400.0)
    R = model.state.R
    assert np.all(np.isfinite(R)) and np.all(R > 0)
    if Q_total < 0:  # saturates at the logistic ceiling alpha/gamma2, never beyond
        # One more day (one sub-step, so u_t = du/dt is that of the logistic update):
        # alpha = gamma2 R* - gamma1 u_t >= 0.02 /s here, so over the day the exact
        # logistic reaches its fixed point alpha/gamma2 within e^-(alpha dt) ~ e^-2000.
        p = model.params
        u = model.state.u
        assert model.step(Q, p.max_step)
        alpha = p.gamma2 * p.background_rate - model.gamma1 * (model.state.u - u) / p.max_step
        assert np.all(alpha * p.max_step > 100)
        assert model.state.R == pytest.approx(alpha / p.gamma2, rel=1e-12)


def test_substeps_make_accuracy_independent_of_communication_step():
    """One 30-day call equals thirty 1-day calls when max_step = 1 day (same sub-steps)."""
    a, b = ReservoirModel(), ReservoirModel()
    Q = np.linspace(-20, 5, a.n_wells)
    a.step(Q, 30 * 86400.0)
    for _ in range(30):
        b.step(Q, 86400.0)
    assert a.outputs() == pytest.approx(b.outputs(), rel=1e-12)


def test_refinement_keeps_regions_and_supports():
    coarse, fine = discretize_pair()
    assert fine.region_area == pytest.approx(coarse.region_area, rel=1e-12)
    assert np.array_equal(fine.well_region, coarse.well_region)
    assert fine.F.sum(axis=0) == pytest.approx(np.ones(coarse.F.shape[1]), rel=1e-14)


def discretize_pair():
    from reservoir.geometry import load_geometry
    g = load_geometry()
    return discretize(g, 0), discretize(g, 2)


def test_invalid_parameters_name_the_field():
    for field, value in [("compressibility", 0.0), ("diffusivity", -1.0),
                         ("thickness", float("nan")), ("refinement", 1.5)]:
        with pytest.raises(ValueError, match=field):
            dataclasses.replace(PlantParameters(), **{field: value})
