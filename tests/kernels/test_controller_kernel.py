"""The controller's C kernel against the numpy law (the definition), step by step, on
random laws (l, gains, zero to two demand rows, rate limits on or off) and random
samples: Q, nu and sigma within 1e-11 of the numpy ones' largest entry, the same
rate-limit flags on every step, the same refusals, and a refused step leaving the state
bit for bit as it was."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from controller_fmu.gains import PaperGains
from controller_fmu.kernel import ControllerKernel, supported
from controller_fmu.law import SampledSuperTwisting, SuperTwistingLaw, stacked_tracking_errors
from controller_fmu.nominal import nominal_B0
from controller_fmu.table import default_weights
from controller_fmu.weights import optimise_weights, scenario_pattern
from reservoir.parameters import PlantParameters
from reservoir.regions import output_regions

TOL = 1e-11
REGIONS = output_regions()
SI = PaperGains().si()
B0 = nominal_B0(REGIONS, SI["beta0"], PlantParameters().thickness)
W_ROWS = {0: None, 1: default_weights()[:1],
          2: optimise_weights(B0, scenario_pattern(2, 29), starts=4).W}
GAMMA10, R0STAR = SI["gamma10"], SI["R0star"]


class Harness:
    """A kernel over its own values (:meth:`ControllerKernel.standalone`), beside the
    numpy controller of the same law."""

    def __init__(self, law: SuperTwistingLaw, step):
        self.kernel, self.at = ControllerKernel.standalone(law, step, GAMMA10, R0STAR)
        self.values = self.kernel.values
        self.numpy = SampledSuperTwisting(law)

    def sample(self, y, r, D, Q_ff):
        for name, x in zip(("y", "r", "D", "Q_ff"), (y, r, D, Q_ff)):
            self.values[self.at[name]] = x
        sigma = stacked_tracking_errors(y, r, GAMMA10, R0STAR)
        return sigma, np.asarray(D, float), (Q_ff if np.any(Q_ff) else None)

    def out(self, name):
        return self.values[self.at[name]]


def random_samples(rng, law, scale_u, ff):
    m, n = law.m, law.n
    y = 35e6 + rng.normal(0, scale_u, m)
    y[-1] = R0STAR * 10 ** rng.uniform(-1, 1)
    r = 35e6 + rng.normal(0, scale_u, m)
    r[-1] = R0STAR * 10 ** rng.uniform(-1, 1)
    D = rng.normal(0, 100, law.n_r)
    Q_ff = rng.normal(0, 20, n) if ff else np.zeros(n)
    return y, r, D, Q_ff


def assert_close(got, want, what):
    assert np.max(np.abs(got - want)) <= TOL * np.max(np.abs(want)), what


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(l=st.sampled_from([-1.0, -0.5, 0.0]) | st.floats(-1.0, 0.0),
       gain=st.floats(-1.0, 1.0).map(lambda e: 10.0 ** e), n_r=st.sampled_from([0, 1, 2]),
       Q_max=st.none() | st.floats(1.0, 60.0), ff=st.booleans(),
       scale_u=st.sampled_from([1e3, 1e5, 3e6]), H=st.sampled_from([3600.0, 86400.0, 7 * 86400.0]),
       seed=st.integers(0, 2**32 - 1))
def test_kernel_steps_as_the_numpy_law(kernel_steps, l, gain, n_r, Q_max, ff, scale_u, H, seed):
    from controller_fmu.gains import gains_to_si
    K1, K2 = gains_to_si(gain * PaperGains().K1, gain * PaperGains().K2, l)
    law = SuperTwistingLaw(B0, K1, K2, l, W_ROWS[n_r], Q_max)
    assert supported(law)  # the paper's rows share no well
    h = Harness(law, kernel_steps["controller"])
    rng = np.random.default_rng(seed)
    out = h.numpy.start(*h.sample(*random_samples(rng, law, scale_u, ff)))
    h.kernel.load(h.numpy)
    for _ in range(8):
        out = h.numpy.step(H, *h.sample(*random_samples(rng, law, scale_u, ff)))
        assert h.kernel.step(H) == 0
        assert_close(h.out("Q"), out.Q, "Q")
        assert_close(h.out("nu"), h.numpy.nu, "nu")
        assert_close(h.out("sigma"), h.numpy.sigma, "sigma")
        assert h.out("limit")[0] == float(out.active)
        assert bool(h.kernel.flags[1]) == h.numpy.limited
        if law.n_r:
            want = law.W @ out.Q - h.numpy.demand
            assert np.max(np.abs(h.out("residual") - want)) <= 1e-9 * np.abs(h.numpy.demand).max()
    assert h.kernel.steps == 8


def test_the_rate_limit_is_active_and_agrees_on_every_step(kernel_steps):
    """Q_max well below the commands: limited on every step, the flags and the
    anti-windup's frozen nu as numpy has them."""
    law = SuperTwistingLaw(B0, *_paper_gains(), -0.5, W_ROWS[1], Q_max=0.05)
    h = Harness(law, kernel_steps["controller"])
    rng = np.random.default_rng(5)
    h.numpy.start(*h.sample(*random_samples(rng, law, 1e6, False)))
    h.kernel.load(h.numpy)
    frozen = 0
    for _ in range(50):
        nu = h.numpy.nu
        out = h.numpy.step(86400.0, *h.sample(*random_samples(rng, law, 1e6, False)))
        frozen += h.numpy.nu is nu
        assert h.kernel.step(86400.0) == 0
        assert out.active and h.out("limit")[0] == 1.0
        assert_close(h.out("Q"), out.Q, "Q")
        assert h.out("nu").tobytes() == h.numpy.nu.tobytes() or \
            np.max(np.abs(h.out("nu") - h.numpy.nu)) <= TOL * np.abs(h.numpy.nu).max()
    assert frozen > 0  # the anti-windup froze nu on some steps


def _paper_gains():
    from controller_fmu.gains import gains_to_si
    return gains_to_si(PaperGains().K1, PaperGains().K2, -0.5)


def test_a_refused_step_leaves_the_state_untouched(kernel_steps):
    law = SuperTwistingLaw(B0, *_paper_gains(), -0.5, W_ROWS[1])
    h = Harness(law, kernel_steps["controller"])
    rng = np.random.default_rng(1)
    h.numpy.start(*h.sample(*random_samples(rng, law, 1e6, False)))
    h.kernel.load(h.numpy)
    y, r, D, Q_ff = random_samples(rng, law, 1e6, False)
    y[0] = 1e308  # a finite input whose command overflows
    r[0] = -1e308
    with np.errstate(over="ignore"):
        h.sample(y, r, D, Q_ff)
    k = h.kernel
    before = [a.copy() for a in (k.nu, k.sigma, k.demand, k.feedforward, k.flags, h.values)]
    assert k.step(86400.0) == 2  # NOT_FINITE
    after = (k.nu, k.sigma, k.demand, k.feedforward, k.flags, h.values)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(after, before))
    h.values[h.at["D"][0]] = np.nan
    assert k.step(86400.0) == 1  # BAD_INPUT


def test_rows_that_share_wells_stay_in_python():
    W = W_ROWS[2].copy()
    W[0, -1] = 0.5  # the last well now in both rows
    law = SuperTwistingLaw(B0, *_paper_gains(), -0.5, W, Q_max=5.0)
    assert not supported(law)
    assert supported(SuperTwistingLaw(B0, *_paper_gains(), -0.5, W))


@pytest.mark.parametrize("n_r", [0, 1, 2])
def test_a_saved_state_continues_bitwise(kernel_steps, n_r):
    """get_state, then load into a fresh kernel: the same continuation, bit for bit."""
    law = SuperTwistingLaw(B0, *_paper_gains(), -0.5, W_ROWS[n_r], Q_max=20.0)
    a, b = Harness(law, kernel_steps["controller"]), Harness(law, kernel_steps["controller"])
    rng = np.random.default_rng(n_r)
    a.numpy.start(*a.sample(*random_samples(rng, law, 1e6, True)))
    a.kernel.load(a.numpy)
    samples = [random_samples(rng, law, 1e6, True) for _ in range(20)]
    for s in samples[:10]:
        a.sample(*s)
        assert a.kernel.step(86400.0) == 0
    b.numpy.set_state(a.kernel.get_state())
    b.kernel.load(b.numpy)
    for s in samples[10:]:
        a.sample(*s)
        b.sample(*s)
        assert a.kernel.step(86400.0) == b.kernel.step(86400.0) == 0
        assert a.values.tobytes() == b.values.tobytes()
