"""MIMO super-twisting output-feedback law with demand rows (paper section 3), sampled.

Errors (eq:error), in Pa when y_u, r_u are in Pa, y_R, r_R, R*0 in 1/s and gamma10 in 1/Pa:

    sigma_u = y_u - r_u,        sigma_R = (y_R - r_R) / (gamma10 R*0).

Control (eq:Qr). ⌈x⌋^p = |x|^p sign(x) acts element-wise, a1 = 1/(1-l),
a2 = (1+l)/(1-l), l in [-1, 0]:

    Q   = Q_ff + W̄ (B0 W̄)^+ [-K1 ⌈sigma⌋^a1 + nu] + W^T (W W^T)^-1 (D - W Q_ff),
    nu' = -K2 ⌈sigma⌋^a2.

Q_ff [m^3/s] is an optional feedforward schedule (ours, not the paper's; 0 gives eq:Qr).
Only its part in the null space of W passes, so the demand rows stay exact whatever
Q_ff is: with references that the schedule itself produces on the nominal model, sigma
is 0 there and the feedback corrects only what the model got wrong.

W̄ is an orthonormal basis of the null space of W (SVD), so W Q = D holds to round-off
whatever sigma. W̄ (B0 W̄)^+ is the minimum-norm right inverse of B0 on {W Q = 0}, so the
basis choice does not matter. With no demand rows the law is eq:Q,
Q = B0^+ [-K1 ⌈sigma⌋^a1 + nu], with the right pseudo-inverse B0^+ = B0^T (B0 B0^T)^-1.

Sampled controller (what one step does)
---------------------------------------
The controller sees sigma only at the samples t_k. It holds Q constant in between
(zero-order hold), and nu is the exact integral of nu' with the sample sigma_k held over
[t_k, t_k + H), i.e. forward Euler:

    start:  nu_0 = 0,                      Q_0     = Q(sigma_0, nu_0, D_0)
    step:   nu_k+1 = nu_k - H K2 ⌈sigma_k⌋^a2,   Q_k+1 = Q(sigma_k+1, nu_k+1, D_k+1)

``step(H, sigma_k+1, D_k+1)`` therefore returns the command for the new sample from the
measurement taken at that sample (direct feedthrough). The integrator only uses samples
it has already seen. Discrete super-twisting keeps sigma in a band of order K2 H^2
(l = -1); l = 0 is a discrete PI law.

Rate limits (optional, :mod:`controller_fmu.saturation`): the applied Q is the projection
of the command above onto {|Q_i| <= Q_max, W Q = D}. For anti-windup, nu is integrated
conditionally. After a sample whose command was limited, the Euler update is kept only
if it does not push that command further outside the box (it does not raise the excess
||max(|Q*| - Q_max, 0)|| at the held sample); otherwise nu stays frozen.

The state is explicit: nu and the held sample (sigma, D, Q_ff, limited), all arrays
(:meth:`SampledSuperTwisting.get_state`, :meth:`SampledSuperTwisting.set_state`).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import null_space

from .gains import exponents
from .saturation import Limited, RateLimits, excess

RANK_TOL = 1e-10  # relative singular-value floor for "full row rank"


def spow(x, p: float) -> np.ndarray:
    """⌈x⌋^p = |x|^p sign(x), element-wise (0 at x = 0, also for p = 0)."""
    x = np.asarray(x, float)
    if p == 0.0:  # l = -1 gives a2 = 0: the sign alone (and 0 at 0, where 0^0 = 1)
        return np.sign(x)
    return np.copysign(np.abs(x) ** p, x)


def tracking_errors(y_u, y_R, r_u, r_R, gamma10: float, R0star: float) -> np.ndarray:
    """sigma = [y_u - r_u, (y_R - r_R)/(gamma10 R*0)] (eq:error)."""
    return stacked_tracking_errors(
        np.concatenate([np.atleast_1d(np.asarray(y_u, float)), np.atleast_1d(y_R)]),
        np.concatenate([np.atleast_1d(np.asarray(r_u, float)), np.atleast_1d(r_R)]),
        gamma10, R0star)


def stacked_tracking_errors(y, r, gamma10: float, R0star: float) -> np.ndarray:
    """:func:`tracking_errors` of y = [y_u, y_R] and r = [r_u, r_R], as the plant's outputs
    and the controller's inputs lie (two operations: the stepping loop's form)."""
    sigma = np.subtract(y, r, dtype=float)
    sigma[-1] /= gamma10 * R0star
    return sigma


def _full_row_rank(A: np.ndarray, what: str, why: str) -> None:
    s = np.linalg.svd(A, compute_uv=False)
    rank = int(np.sum(s > RANK_TOL * (s[0] if s.size else 1.0)))
    if rank < A.shape[0]:
        raise ValueError(f"{what} must have full row rank ({why}): rank {rank} < {A.shape[0]}")


class SuperTwistingLaw:
    """The memoryless part of eq:Qr / eq:Q with its matrices built once.

    Parameters
    ----------
    B0 : (m, n) nominal control matrix [pressure rate per unit Q].
    K1, K2 : (m,) positive diagonals, in the units fixed by sigma and time (see
        :mod:`controller_fmu.gains`).
    l : exponent parameter in [-1, 0].
    W : (n_r, n) participation matrix, or None / zero rows for eq:Q.
    Q_max : optional well-rate limit (> 0), or None for no limit.
    """

    def __init__(self, B0, K1, K2, l: float, W=None, Q_max: float | None = None):
        B0 = np.array(B0, float)
        if B0.ndim != 2 or not np.all(np.isfinite(B0)):
            raise ValueError("B0 must be a finite 2-D matrix")
        m, n = B0.shape
        W = np.zeros((0, n)) if W is None else np.array(W, float).reshape(-1, n)
        if not np.all(np.isfinite(W)):
            raise ValueError("W entries must be finite")
        n_r = W.shape[0]
        if not (np.isfinite(l) and -1.0 <= l <= 0.0):
            raise ValueError(f"l must lie in [-1, 0] (eq:Q), got {l!r}")
        K1, K2 = (np.broadcast_to(np.asarray(k, float), (m,)).copy() for k in (K1, K2))
        for name, k in (("K1", K1), ("K2", K2)):
            if not np.all(np.isfinite(k) & (k > 0)):
                raise ValueError(f"{name} must be a positive diagonal matrix (eq:ks), got {k}")
        if m + n_r > n:
            raise ValueError(f"eq:restriction needs n_r + m <= n: {n_r} + {m} > {n}")
        if Q_max is not None and not (np.isfinite(Q_max) and Q_max > 0):
            raise ValueError(f"Q_max must be positive and finite, got {Q_max!r}")
        if n_r:
            _full_row_rank(W, "W", "eq:restriction")
            W_bar = null_space(W)
            _full_row_rank(B0 @ W_bar, "B0 W̄", "eq:Qr; W constant on every output region "
                           "makes it singular")
            self.P = W_bar @ np.linalg.pinv(B0 @ W_bar)
            self.W_pinv = np.linalg.pinv(W)
        else:
            _full_row_rank(B0, "B0", "eq:Q, Assumption 4")
            self.P = np.linalg.pinv(B0)
            self.W_pinv = np.zeros((n, 0))
        self.B0, self.W, self.K1, self.K2, self.l, self.Q_max = B0, W, K1, K2, float(l), Q_max
        self.a1, self.a2 = exponents(self.l)
        self._minus_K1, self._minus_K2 = -K1, -K2
        self._limits = None if Q_max is None else RateLimits(W, Q_max)
        for a in (self.B0, self.W, self.K1, self.K2, self.P, self.W_pinv):
            a.flags.writeable = False

    @property
    def m(self) -> int:
        return self.B0.shape[0]

    @property
    def n(self) -> int:
        return self.B0.shape[1]

    @property
    def n_r(self) -> int:
        return self.W.shape[0]

    def feedback(self, sigma, nu) -> np.ndarray:
        """-K1 ⌈sigma⌋^a1 + nu: the pressure rate asked of B0 Q."""
        f = self._minus_K1 * spow(sigma, self.a1)
        f += nu
        return f

    def nu_rate(self, sigma) -> np.ndarray:
        """nu' = -K2 ⌈sigma⌋^a2."""
        return self._minus_K2 * spow(sigma, self.a2)

    def unconstrained(self, sigma, nu, D, Q_ff=None) -> np.ndarray:
        """Q* of eq:Qr (eq:Q when n_r = 0) with the feedforward ``Q_ff`` (None: 0),
        before any rate limit."""
        Q = self.P @ self.feedback(sigma, nu)
        D = np.asarray(D, float).reshape(-1)
        if Q_ff is not None:
            # Q_ff + W^+ (D - W Q_ff), in this order: for a schedule that meets the
            # demand the correction is its round-off, and Q is Q_ff to the last bits
            Q += Q_ff
            D = D - self.W @ Q_ff
        if self.W.shape[0]:
            Q += self.W_pinv @ D
        return Q

    def limit(self, Q_star: np.ndarray, D) -> Limited:
        """Q* projected onto the limits when they are on."""
        if self._limits is None:
            return Limited(Q_star, False, True)
        return self._limits(Q_star, np.asarray(D, float).reshape(-1))

    def command(self, sigma, nu, D, Q_ff=None) -> Limited:
        """The applied command."""
        return self.limit(self.unconstrained(sigma, nu, D, Q_ff), D)


class SampledSuperTwisting:
    """The sampled controller with explicit state (see the module docstring)."""

    def __init__(self, law: SuperTwistingLaw):
        self.law = law
        m, n_r = law.m, law.n_r
        self.nu = np.zeros(m)
        self.sigma = np.zeros(m)  # held sample
        self.demand = np.zeros(n_r)  # held sample
        self.feedforward = None  # held sample of Q_ff; None: 0
        self.limited = False  # command at the held sample was limited
        #: (Q*, excess(Q*)) at the held sample when it was limited; None: not worked out
        self._held: tuple[np.ndarray, float] | None = None

    def start(self, sigma, D=(), Q_ff=None) -> Limited:
        """Initialise at t0 from the first sample; nu_0 = 0."""
        self.nu = np.zeros(self.law.m)
        return self._hold(sigma, D, self.nu, Q_ff)

    def step(self, H: float, sigma, D=(), Q_ff=None) -> Limited:
        """Integrate nu over [t_k, t_k + H) with the held sample, then command from the
        new sample (sigma_k+1, D_k+1, Q_ff k+1)."""
        delta = self.law.nu_rate(self.sigma)
        delta *= H
        nu = self.nu + delta
        if self.limited:
            law = self.law
            if self._held is None:  # after set_state
                Q_star = law.unconstrained(self.sigma, self.nu, self.demand,
                                           self.feedforward)
                self._held = (Q_star, excess(Q_star, law.Q_max))
            Q_star, before = self._held
            # Q* is affine in nu: the held command moved by P delta, with no second
            # feedback term
            after = excess(Q_star + law.P @ delta, law.Q_max)
            if after > before:
                nu = self.nu
        return self._hold(sigma, D, nu, Q_ff)

    def _hold(self, sigma, D, nu, Q_ff) -> Limited:
        """``nu`` is kept as it is: a new array, or the held one (never written in place)."""
        sigma = np.array(sigma, float).reshape(self.law.m)
        D = np.array(D, float).reshape(self.law.n_r)
        if Q_ff is not None:
            Q_ff = np.array(Q_ff, float).reshape(self.law.n)
        Q_star = self.law.unconstrained(sigma, nu, D, Q_ff)
        out = self.law.limit(Q_star, D)
        self.nu, self.sigma, self.demand, self.limited = nu, sigma, D, out.active
        self.feedforward = Q_ff
        self._held = (Q_star, excess(Q_star, self.law.Q_max)) if out.active else None
        return out

    def snapshot(self) -> tuple:
        """Everything :meth:`step` changes, for :meth:`restore` (a refused step)."""
        return self.nu, self.sigma, self.demand, self.feedforward, self.limited, self._held

    def restore(self, snapshot: tuple) -> None:
        self.nu, self.sigma, self.demand, self.feedforward, self.limited, self._held = snapshot

    def get_state(self) -> dict[str, np.ndarray]:
        state = {"nu": self.nu.copy(), "sigma": self.sigma.copy(),
                 "demand": self.demand.copy(), "limited": np.array(self.limited)}
        if self.feedforward is not None:
            state["feedforward"] = self.feedforward.copy()
        return state

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        for key, size in (("nu", self.law.m), ("sigma", self.law.m), ("demand", self.law.n_r)):
            if np.shape(state[key]) != (size,):
                raise ValueError(f"state array {key!r} must have shape ({size},)")
        self.nu = np.array(state["nu"], float)
        self.sigma = np.array(state["sigma"], float)
        self.demand = np.array(state["demand"], float)
        self.limited = bool(state["limited"])
        ff = state.get("feedforward")
        if ff is not None and np.shape(ff) != (self.law.n,):
            raise ValueError(f"state array 'feedforward' must have shape ({self.law.n},)")
        self.feedforward = None if ff is None else np.array(ff, float)
        self._held = None
