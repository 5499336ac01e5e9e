"""The exact one-row projection of the rate limit against two independent solvers: the
general active-set method of the same module (started from bounded least squares) and
scipy's SLSQP on the QP as written, on random cases; and the KKT conditions."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear, minimize

from controller_fmu.saturation import _project, limit_rates, project_on_row


def _active_set(q, w, d, u):
    W = w[None, :]
    Q0 = np.clip(lsq_linear(W, [d], bounds=(-u, u), method="bvls", tol=1e-14).x, -u, u)
    reachable = abs(d) <= u * np.abs(w).sum() * (1 + 1e-12)
    return _project(q, W, np.array([d]) if reachable else W @ Q0, u, Q0), reachable


@pytest.mark.parametrize("seed", range(4))
def test_one_row_projection_equals_the_active_set_method(seed):
    rng = np.random.default_rng(seed)
    for _ in range(250):
        n = int(rng.integers(2, 30))
        q, u = rng.normal(0, 5, n), rng.uniform(0.5, 4)
        w = rng.uniform(0.8, 1.2, n) * rng.choice([-1, 1], n)
        d = rng.normal(0, 2 * u * n ** 0.5)
        x, ok = project_on_row(q, w, d, u)
        ref, reachable = _active_set(q, w, d, u)
        assert ok == reachable
        assert np.max(np.abs(x - ref)) <= 1e-10 * (1 + u)
        assert np.all(np.abs(x) <= u * (1 + 1e-15))
        if ok:
            assert w @ x == pytest.approx(d, abs=1e-10 * u * n)


def test_one_row_projection_is_the_qp_minimiser_and_meets_kkt():
    rng = np.random.default_rng(7)
    for _ in range(20):
        n, u = 12, 1.5
        q, w = rng.normal(0, 3, n), rng.uniform(0.8, 1.2, n)
        d = rng.uniform(-0.8, 0.8) * u * w.sum()  # reachable
        x, ok = project_on_row(q, w, d, u)
        assert ok
        qp = minimize(lambda y: 0.5 * np.sum((y - q) ** 2), np.clip(q, -u, u), jac=lambda y: y - q,
                      constraints=[{"type": "eq", "fun": lambda y: w @ y - d,
                                    "jac": lambda y: w}],
                      bounds=[(-u, u)] * n, method="SLSQP", options={"ftol": 1e-14,
                                                                      "maxiter": 500})
        assert np.max(np.abs(x - qp.x)) <= 1e-6
        # KKT: x_i - q_i = lam w_i on the free entries, with one lam for all of them
        free = np.abs(x) < u * (1 - 1e-12)
        lam = (x - q)[free] / w[free]
        assert np.ptp(lam) <= 1e-10 * (1 + np.abs(lam).max())
        # and at a bound the pull lam w_i points outward
        bound = ~free
        assert np.all(np.sign(x[bound]) * (q[bound] + lam[0] * w[bound] - x[bound]) >= -1e-10)


def test_limit_rates_uses_the_exact_path_for_separate_rows_and_keeps_the_demand():
    """Scenario 2's two rows share no well: each is projected on its own, exactly."""
    rng = np.random.default_rng(3)
    n = 29
    W = np.zeros((2, n))
    W[0, :14], W[1, 14:] = rng.uniform(0.8, 1.2, 14), rng.uniform(0.8, 1.2, 15)
    q, u = rng.normal(0, 6, n), 2.0
    D = np.array([-10.0, 12.0])
    out = limit_rates(q, W, D, u)
    assert out.active and out.feasible
    assert np.allclose(W @ out.Q, D, rtol=0, atol=1e-12)
    for r, on in enumerate((slice(0, 14), slice(14, n))):
        ref, _ = _active_set(q[on], W[r, on], D[r], u)
        assert np.max(np.abs(out.Q[on] - ref)) <= 1e-10
    # out of reach: the nearest reachable demand, flagged
    far = limit_rates(q, W, np.array([-1e3, 12.0]), u)
    assert not far.feasible and np.allclose(far.Q[:14], -u)
