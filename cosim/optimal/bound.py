"""Lower bounds on the events of every schedule that meets the physical demand.

**The relaxation.** Jensen's inequality within each sub-step,
dt e^{A_s} psi(g_s) = int_0^dt e^{A_s + tau g_s / dt} dtau >= dt e^{A_s + g_s / 2}, turns the
count (cosim.optimal.events) into a function of the mid-step depletions
delta_{s,n} = u0_n - (u_{s,n} + u_{s+1,n}) / 2 alone:

    E >= F(delta) = events0 + sum_n (w_n/gamma2) ln(1 + sum_s e^{gamma1_n delta_{s,n} + b_n + c_s}),
    b_n = ln(gamma2 R0_n dt),   c_s = gamma2 R* dt (s + 1/2).

Of the plant only the exact mass balance is kept: a schedule with sum_i Q_i = D at every
step fixes the mean depletion, sum_n w_n delta_{s,n} = Delta_s (Problem.mean_pressure).
Every such schedule, with any wells, regions, rates or controller, gives a feasible delta,
so min F over that set bounds them all.

**The dual** has one multiplier mu_s a sub-step. With kappa_n = gamma2 / gamma1_n and the
conjugate of ln(1 + sum e^y), h*(p) = sum p ln p + (1 - sum p) ln(1 - sum p),

    q(mu) = events0 + mu . Delta + sum_n (w_n/gamma2) [kappa_n mu . (b_n + c) - h*(kappa_n mu)],

and every mu >= 0 with kappa_n sum_s mu_s < 1 gives q(mu) <= min F (weak duality): the bound
is the number q(mu) itself, whatever the optimiser did. Here q depends on mu through
M = sum mu, mu . (Delta + C c) and sum mu ln mu only (C = sum_n w_n / gamma1_n), so for each
M the best mu is M softmax((Delta + C c) / C) and the dual is a concave function of M
alone, maximised by a scalar root search.

**Pressure limits** u_lower <= u <= u_upper at every node keep delta in a box,
u0_n - u_upper <= delta_{s,n} <= u0_n - u_lower. Each node's inner minimum is then the
root of one scalar equation (:func:`_boxed_inner`), mu is free in sign, and q(mu) is
maximised by L-BFGS: again any mu gives a valid bound.

**Well-rate limits** |Q_i| <= Q_max enter through convexity: for any schedule Q^,
E(Q) >= E(Q^) + grad E(Q^) . (Q - Q^), so E(Q^) + the minimum of the linear term over the
daily schedules that meet the demand within the box bounds them all. That minimum
separates by step and is found by filling the cheapest wells first (:func:`linearised`).

**Demand rows** on disjoint wells, sum_{i in S_r} Q_i = D_r at every step
(``Problem.groups``): the demand, pressure and Lagrangian duals use only the total
D = sum_r D_r (through the mass balance), which every schedule that meets each row also
meets. So they stay valid lower bounds for the rows' schedules: bounds of a larger set,
possibly less tight. The linearised bound takes the rows as they are: its linear
programme separates by step and by row, each row filling its cheapest wells first.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq, minimize
from scipy.special import logsumexp

from .problem import Problem


@dataclass
class Bound:
    value: float  # the certified lower bound [events]
    covers: str  # which schedules it holds for
    primal: float = float("nan")  # F at the relaxed primal recovered from the dual
    residual: float = float("nan")  # its largest mass-balance residual [Pa]


@dataclass
class _Relaxed:
    b: np.ndarray  # (N,)
    c: np.ndarray  # (S,)
    Delta: np.ndarray  # (S,) mean mid-step depletion [Pa]
    C: float  # sum_n w_n / gamma1_n [Pa]


def _relaxed(p: Problem) -> _Relaxed:
    dt = p.dt
    mean = p.mean_pressure()
    s = np.arange(mean.size - 1)
    return _Relaxed(b=np.log(p.gamma2 * p.R0 * dt),
                    c=p.gamma2 * p.background_rate * dt * (s + 0.5),
                    Delta=float(p.w @ p.u0) - 0.5 * (mean[:-1] + mean[1:]),
                    C=float(np.sum(p.w / p.gamma1)))


def relaxed_events(p: Problem, delta: np.ndarray, r: _Relaxed | None = None) -> float:
    """F(delta) of the module docstring, delta (S, N) [Pa]."""
    r = r or _relaxed(p)
    X = p.gamma1 * delta + r.b + r.c[:, None]
    return p.events0 + float(p.w @ (np.logaddexp(0.0, logsumexp(X, axis=0)) / p.gamma2))


def mass_feasible(p: Problem, delta: np.ndarray, r: _Relaxed | None = None) -> np.ndarray:
    """delta shifted by a constant a step so that sum_n w_n delta = Delta exactly."""
    r = r or _relaxed(p)
    return delta + (r.Delta - delta @ p.w)[:, None]


def demand_bound(p: Problem) -> tuple[Bound, np.ndarray]:
    """The bound for every schedule that meets the demand at every sub-step (no other
    limit), and the relaxed primal delta (S, N) it comes from."""
    r = _relaxed(p)
    kappa = p.gamma2 / p.gamma1
    v = (r.Delta + r.C * r.c) / r.C
    lnZ = float(logsumexp(v))
    B = float(np.sum(p.w / p.gamma1 * (r.b - np.log(kappa))))
    wg = p.w / p.gamma1

    # dq/dM, decreasing: +inf at M -> 0, -inf at M -> 1 / max kappa; the upper end stays
    # 1e-12 short of it, far more than the round-off of exp(ln M), so 1 - kappa M > 0
    def slope(lnM):
        M = np.exp(lnM)
        return r.C * (lnZ - lnM) + B + float(wg @ np.log1p(-kappa * M))

    top = -np.log(kappa.max())
    end = top + np.log1p(-1e-12)
    # any M in the domain gives a bound: the end itself if the maximum lies beyond it
    lnM = end if slope(end) >= 0 else brentq(slope, top - 800.0, end, xtol=1e-14,
                                             rtol=1e-15, maxiter=500)
    M = np.exp(lnM)
    mu = M * np.exp(v - lnZ)
    one_minus = 1.0 - kappa * M
    q = (p.events0 + r.C * M * (lnZ - lnM) + B * M
         - float(np.sum(p.w / p.gamma2 * one_minus * np.log(one_minus))))
    # the relaxed primal: y = ln(kappa mu) - ln(1 - kappa M), delta = (y - b - c) / gamma1
    y = np.log(mu)[:, None] + np.log(kappa) - np.log(one_minus)
    delta = (y - r.b - r.c[:, None]) / p.gamma1
    residual = float(np.abs(r.Delta - delta @ p.w).max())
    primal = relaxed_events(p, mass_feasible(p, delta, r), r)
    return Bound(q, "every schedule that meets the demand at every step", primal,
                 residual), delta


def _boxed_inner(p: Problem, r: _Relaxed, mu: np.ndarray, theta_lo: np.ndarray,
                 theta_hi: np.ndarray):
    """Each node's inner minimum for the multipliers mu (S,), with gamma1_n delta_{s,n} in
    [theta_lo_n, theta_hi_n]: (ln sigma_n (N,), G (S,) = sum_n w_n delta*_{s,n}).

    With y = gamma1 delta + b + c, the minimiser has e^{y_s} = clip(kappa mu_s sigma,
    e^{alpha_lo + c_s}, e^{alpha_hi + c_s}) (alpha = theta + b), where sigma = 1 + sum_s e^{y_s}
    is the unique root of that fixed point. Which terms are clipped depends on
    ln r_s = ln mu_s - c_s against a threshold of each node, so one sort of r serves every
    node: the root is bracketed by bisection on ln sigma with prefix sums, then solved
    exactly on its linear piece."""
    kappa = p.gamma2 / p.gamma1
    with np.errstate(divide="ignore"):
        ln_r = np.where(mu > 0, np.log(np.where(mu > 0, mu, 1.0)), -np.inf) - r.c
    order = np.argsort(-ln_r)
    neg_sorted = -ln_r[order]  # ascending
    Pe = np.concatenate([[0.0], np.cumsum(np.exp(r.c[order]))])
    Pm = np.concatenate([[0.0], np.cumsum(np.where(mu > 0, mu, 0.0)[order])])
    a_lo, a_hi = theta_lo + r.b, theta_hi + r.b
    e_lo, e_hi, ln_k = np.exp(a_lo), np.exp(a_hi), np.log(kappa)

    def pieces(ln_sigma):
        j_hi = np.searchsorted(neg_sorted, -(a_hi - ln_k - ln_sigma), side="right")
        j_lo = np.searchsorted(neg_sorted, -(a_lo - ln_k - ln_sigma), side="left")
        j_lo = np.maximum(j_lo, j_hi)
        fixed = 1.0 + e_hi * Pe[j_hi] + e_lo * (Pe[-1] - Pe[j_lo])
        return fixed, kappa * (Pm[j_lo] - Pm[j_hi])

    lo = np.zeros_like(kappa)
    hi = np.log1p(e_hi * Pe[-1])
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        fixed, slope = pieces(mid)
        above = fixed + slope * np.exp(mid) > np.exp(mid)  # the root lies above mid
        lo, hi = np.where(above, mid, lo), np.where(above, hi, mid)
    ln_sigma = 0.5 * (lo + hi)
    fixed, slope = pieces(ln_sigma)
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = np.log(fixed / (1.0 - slope))
    ok = (slope < 1.0) & (np.abs(exact - ln_sigma) <= 1e-9 * np.maximum(1.0, ln_sigma))
    ln_sigma = np.where(ok, exact, ln_sigma)
    # delta* (S, N): the interior value, clipped to the box; mu <= 0 is always at the bottom
    with np.errstate(divide="ignore"):
        ln_mu = np.where(mu > 0, np.log(np.where(mu > 0, mu, 1.0)), -np.inf)
    y_rel = (ln_mu - r.c)[:, None] + (ln_k + ln_sigma - r.b)  # gamma1 delta, unclipped
    gd = np.clip(y_rel, theta_lo, theta_hi)
    G = (gd / p.gamma1) @ p.w
    return ln_sigma, G


def check_limits(p: Problem, u_lower: float, u_upper: float) -> None:
    """Refuse limits that no schedule meeting the demand can keep: the start outside them,
    or a mean pressure (fixed by the demand) that leaves them."""
    MPa = 1e6
    if p.u0.min() < u_lower or p.u0.max() > u_upper:
        raise ValueError(f"the start pressure ({p.u0.min() / MPa:.3f} to {p.u0.max() / MPa:.3f}"
                         f" MPa) lies outside the pressure limits [{u_lower / MPa:g}, "
                         f"{u_upper / MPa:g}] MPa")
    mean = p.mean_pressure()
    k = int(np.argmin(mean) if mean.min() < u_lower else np.argmax(mean))
    if not u_lower <= mean[k] <= u_upper:
        raise ValueError(f"no schedule that meets the demand keeps u in [{u_lower / MPa:g}, "
                         f"{u_upper / MPa:g}] MPa: the demand takes the mean pressure to "
                         f"{mean[k] / MPa:.3f} MPa at step {k}")


def pressure_bound(p: Problem, u_lower: float, u_upper: float, start: np.ndarray | None = None,
                   budget_s: float = 120.0, maxiter: int = 5000) -> tuple[Bound, np.ndarray]:
    """The bound for every schedule that meets the demand at every sub-step and keeps
    u_lower <= u <= u_upper at every node (the mid-step depletion then lies in the box of
    the module docstring). Returns it and its multipliers; ``start``: multipliers to start
    from (the unlimited bound's are a good start)."""
    r = _relaxed(p)
    theta_lo = p.gamma1 * (p.u0 - u_upper)
    theta_hi = p.gamma1 * (p.u0 - u_lower)
    check_limits(p, u_lower, u_upper)
    wg = p.w / p.gamma2
    scale = float(np.min(p.gamma1)) / p.gamma2 / r.Delta.size  # a typical mu_s
    best = [-np.inf, None]
    t_end = time.perf_counter() + budget_s

    def minus_q(nu):
        mu = scale * nu
        ln_sigma, G = _boxed_inner(p, r, mu, theta_lo, theta_hi)
        q = p.events0 + float(mu @ (r.Delta - G)) + float(wg @ ln_sigma)
        if q > best[0]:
            best[0], best[1] = q, mu.copy()
        if time.perf_counter() > t_end:
            raise _Stop
        return -q, -scale * (r.Delta - G)

    nu0 = (start / scale) if start is not None else np.full(r.Delta.size, 0.5)
    try:
        minimize(minus_q, nu0, jac=True, method="L-BFGS-B",
                 options=dict(maxiter=maxiter, maxcor=30, ftol=1e-15, gtol=1e-12))
    except _Stop:
        pass
    mu = best[1]
    # the value reported is q at the best multipliers, recomputed: a bound needs no optimum
    ln_sigma, G = _boxed_inner(p, r, mu, theta_lo, theta_hi)
    q = p.events0 + float(mu @ (r.Delta - G)) + float(wg @ ln_sigma)
    return Bound(q, f"every schedule that meets the demand at every step with "
                    f"{u_lower / 1e6:g} <= u <= {u_upper / 1e6:g} MPa at every node",
                 residual=float(np.abs(r.Delta - G).max())), mu


class _Stop(Exception):
    pass


def linearised(p: Problem, events: float, Q: np.ndarray, grad: np.ndarray, q_max: float,
               block_steps: int | None = None, what: str = "") -> Bound:
    """E(Q^) + min of grad E(Q^) . (Q - Q^) over the schedules with sum_i Q_k,i = D_k and
    |Q_k,i| <= q_max: daily ones, or with ``block_steps`` those of Q_k = D_k/n + x_b,
    x_b constant over blocks of that many steps (Q^ must be one). Convexity makes it a
    bound for every such schedule. Each step's (block's) minimum puts every well at its
    lowest and raises the cheapest first. With demand rows (``p.groups``) each row is met
    on its own wells, Q_k = share_k + x_b with sum_{i in S_r} x_b,i = 0 for every row:
    the minimum is the sum of each row's, found the same way. ``what``: further limits
    the caller's function accounts for, named in ``covers``."""
    starts = np.arange(0, p.n_steps, block_steps or 1)  # a daily schedule: one-step blocks
    lo, hi = p.block_box(starts, q_max)  # (n_blocks, n), the same for a row's wells
    G = np.add.reduceat(grad, starts, axis=0)
    at = Q[starts] - p.share()[starts]
    kind = f"every {block_steps}-step block schedule" if block_steps else "every schedule"
    lp = 0.0
    for g in p.well_groups:
        n = g.size
        Gg = G if p.groups is None else G[:, g]
        low, width = lo[:, g[0]][:, None], (hi - lo)[:, g[0]][:, None]
        order = np.sort(Gg, axis=1)
        room = -n * low - width * np.arange(n)  # left for the j-th cheapest
        fill = np.clip(room, 0.0, width)
        lp += float((low * order + fill * order).sum())
    meets = "the demand" if p.groups is None else f"each of the {p.n_rows} demand rows"
    return Bound(events - float((G * at).sum()) + lp,
                 f"{kind} that meets {meets} at every step with |Q_i| <= {q_max:g} m^3/s"
                 + what)

def lagrangian(p: Problem, Q: np.ndarray, multipliers: np.ndarray,
               limits: tuple[float, float]) -> tuple[float, np.ndarray]:
    """L(Q) = E(Q) + sum lam_lo (u_lower - u) + lam_hi (u - u_upper) over every node and
    sub-step (u in MPa, the optimiser's units), and its gradient in Q. For multipliers
    >= 0, L <= E on every schedule within the limits, and L is convex: so
    :func:`linearised` of L at any Q^ bounds every daily schedule within the well-rate
    box *and* the pressure limits. At the optimiser's result, with its augmented
    Lagrangian's multipliers, it is nearly tight."""
    from .events import evaluate
    lo, hi = limits
    lam_lo, lam_hi = multipliers

    def extra(u):
        g = np.zeros_like(u)
        g[1:] = (lam_hi - lam_lo) / 1e6
        extra.value = float((lam_lo * (lo - u[1:])).sum() + (lam_hi * (u[1:] - hi)).sum()) / 1e6
        return g

    ev = evaluate(p, Q, True, extra)
    return ev.events + extra.value, ev.grad
