"""The feedforward Q_ff of the law (controller_fmu.law): the demand rows stay exact
whatever Q_ff is, with and without the rate limit; on a plant that the schedule itself
describes (sigma = 0) the command is Q_ff; and a controller restored from its state
continues bit for bit."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller_fmu.law import SampledSuperTwisting, SuperTwistingLaw
from fmi_facade.variables import SECONDS_PER_DAY as DAY

from .test_law import B0, SI, W1, W2

finite = st.floats(-1e3, 1e3, allow_nan=False)


def law(W, Q_max=None):
    return SuperTwistingLaw(B0, SI["K1"], SI["K2"], -1.0, W, Q_max)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e8, 1e8, allow_nan=False), min_size=6, max_size=6),
       st.lists(finite, min_size=29, max_size=29), finite, finite,
       st.sampled_from([None, 0.5, 3.0]))
def test_demand_rows_stay_exact_whatever_the_feedforward(sigma, q_ff, d1, d2, Q_max):
    rng = np.random.default_rng(abs(int(d1 * 1e3)) % 2**32)
    nu = rng.normal(scale=1e-2, size=6)
    for W, D in ((W1, np.array([d1])), (W2, np.array([d1, d2]))):
        if Q_max is not None:  # a demand the box can deliver: the rows are then exact
            D = D * min(1.0, 0.9 * Q_max * np.abs(W).sum(axis=1).min()
                        / max(np.abs(D).max(), 1e-300))
        out = law(W, Q_max).command(sigma, nu, D, np.array(q_ff))
        assert out.feasible
        scale = max(np.linalg.norm(D), np.linalg.norm(W) * np.linalg.norm(out.Q))
        assert np.linalg.norm(W @ out.Q - D) <= 1e-12 * scale
        if Q_max is not None:
            assert np.all(np.abs(out.Q) <= Q_max * (1 + 1e-14))


def test_with_sigma_zero_the_command_is_a_feedforward_that_meets_the_demand():
    rng = np.random.default_rng(3)
    q_ff = rng.normal(size=29)
    for W in (W1, W2):
        D = W @ q_ff
        Q = law(W).command(np.zeros(6), np.zeros(6), D, q_ff).Q
        assert np.allclose(Q, q_ff, rtol=0, atol=1e-13 * np.abs(q_ff).max())


def test_only_the_null_space_part_of_the_feedforward_passes():
    """Q_ff that breaks the demand moves Q by its part with W x = 0 alone."""
    rng = np.random.default_rng(4)
    sigma, nu, D = rng.normal(scale=1e5, size=6), rng.normal(scale=1e-2, size=6), [-2.0]
    x = rng.normal(size=29)
    base = law(W1).command(sigma, nu, D).Q
    moved = law(W1).command(sigma, nu, D, x).Q
    w = W1[0]
    assert np.allclose(moved - base, x - w * (w @ x) / (w @ w), rtol=0, atol=1e-13)


def test_a_zero_feedforward_is_bitwise_none():
    rng = np.random.default_rng(5)
    sigma, nu = rng.normal(scale=1e5, size=6), rng.normal(scale=1e-2, size=6)
    a = law(W1, 0.3).command(sigma, nu, [-1.0]).Q
    b = law(W1, 0.3).command(sigma, nu, [-1.0], np.zeros(29)).Q
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("Q_max", [None, 0.4])
def test_a_controller_with_feedforward_restored_from_its_state_continues_bitwise(Q_max):
    rng = np.random.default_rng(6)
    schedule = rng.normal(scale=0.3, size=(120, 29))
    schedule -= (schedule @ W1[0] / (W1[0] @ W1[0]) + 1.0 / (W1[0] @ W1[0]))[:, None] * W1[0]

    def run(restore_at=None):
        ctrl, sigma = SampledSuperTwisting(law(W1, Q_max)), np.zeros(6)
        out = ctrl.start(sigma, [-1.0], schedule[0])
        rows = []
        for k in range(1, 120):
            sigma = sigma + DAY * (B0 @ (out.Q - schedule[k - 1]) + 0.02)
            if k == restore_at:
                twin = SampledSuperTwisting(law(W1, Q_max))
                twin.set_state(ctrl.get_state())
                ctrl = twin
            out = ctrl.step(DAY, sigma, [-1.0], schedule[k])
            assert abs(W1 @ out.Q + 1.0) <= 1e-12
            rows.append(out.Q.tobytes() + ctrl.nu.tobytes())
        return rows
    assert run() == run(restore_at=60)
