"""The optimal schedule: the fewest events with the demand met at every step.

    Q_k = D_k / n 1 + x_b(k),   sum_i x_b,i = 0,

a particular part that meets sum_i Q_i = D_k at every step k plus a null-space part x_b,
constant over blocks of whole steps (30 days by default). The null-space part is written
x_b = N z_b with N an orthonormal basis of {x : sum_i x_i = 0}, so z is free.

With several demand rows on disjoint wells S_r (:class:`cosim.optimal.problem.Problem`),
sum_{i in S_r} Q_k,i = D_r,k: the particular part is each well's equal share of its row,
D_r,k / |S_r| (``Problem.share``), and N spans {x : sum_{i in S_r} x_i = 0 for every r},
the null space of the rows' 0/1 matrix; the box projection runs row by row.

E(Q) is convex (cosim.optimal.events), so a local minimum is the global one.
Without well-rate limits z is free and L-BFGS minimises E over it. Limits:
  * well rates |Q_k,i| <= Q_max are a box on x_b, from the block's largest and smallest
    demand. With the sum condition each block's set is a box cut by a plane (one a row),
    onto which projection is a one-dimensional search a row (:func:`project_box`), so the
    spectral projected gradient method (Birgin, Martinez and Raydan 2000, non-monotone
    line search) keeps every iterate exactly feasible;
  * pressures u_lower <= u_s,n <= u_upper at every node and sub-step: all 2 x S x N
    constraints at once, as an augmented Lagrangian term (Powell-Hestenes-Rockafellar)
    tightened over outer rounds. It costs one more term in the adjoint pass (the penalty's
    gradient in u), so no node or step has to be chosen in advance. The final schedule is
    checked at every node and step, and how far it is outside is reported, not hidden.
"""

# Over 300 lines, for a reason: the block schedule, its box projection and the two
# optimisers that use both (L-BFGS and the spectral projected gradient) with their shared
# objective and time budget are one algorithm.

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import null_space
from scipy.optimize import minimize

from .bound import check_limits
from .events import evaluate
from .problem import Problem

MPA = 1e6


@dataclass
class Blocks:
    """The block parametrisation of schedules that meet the demand at every step."""

    problem: Problem
    steps: int  # communication steps a block

    def __post_init__(self):
        p = self.problem
        K, n = p.n_steps, p.n_wells
        self.starts = np.arange(0, K, self.steps)
        self.index = np.arange(K) // self.steps
        rows = np.zeros((p.n_rows, n))  # W: 1 on each row's wells
        for r, g in enumerate(p.well_groups):
            rows[r, g] = 1.0
        self.N = null_space(rows)  # (n, n - n_r), orthonormal
        self.base = p.share()
        #: the rows' wells for the box projection (None: one row over every well)
        self.groups = p.groups

    @property
    def n_blocks(self) -> int:
        return self.starts.size

    @property
    def size(self) -> int:
        return self.n_blocks * self.N.shape[1]

    def x_of(self, z: np.ndarray) -> np.ndarray:
        return z.reshape(self.n_blocks, -1) @ self.N.T

    def z_of(self, x: np.ndarray) -> np.ndarray:
        return (x @ self.N).ravel()

    def schedule(self, x: np.ndarray) -> np.ndarray:
        return self.base + x[self.index]

    def x_gradient(self, grad_Q: np.ndarray) -> np.ndarray:
        return np.add.reduceat(grad_Q, self.starts, axis=0)

    def box(self, q_max: float) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (n_blocks, n) of x_b so that |Q_k,i| <= q_max on every step of block b."""
        return self.problem.block_box(self.starts, q_max)

    def project(self, x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:func:`project_box` onto this parametrisation's set: each row's sum 0."""
        return project_box(x, lo, hi, self.groups)


def project_box(x: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                groups=None) -> np.ndarray:
    """The nearest x' with sum x'_b = 0 and lo <= x'_b <= hi, row by row: x'_b =
    clip(x_b - tau_b), tau_b found by bisection (the sum is monotone in tau).
    ``groups``: index arrays of disjoint sets of columns (the demand rows' wells); then
    the sum over each set is 0 instead, each set projected on its own (the set is a
    product of one such set a group), the columns of no group left as they are."""
    if groups is None:
        return _project_one(x, lo, hi)
    lo, hi = np.broadcast_to(lo, x.shape), np.broadcast_to(hi, x.shape)
    out = np.array(x, float, copy=True)
    for g in groups:
        out[:, g] = _project_one(x[:, g], lo[:, g], hi[:, g])
    return out


def _project_one(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    lo, hi = np.broadcast_to(lo, x.shape), np.broadcast_to(hi, x.shape)
    a = (x - hi).min(axis=1)  # sum(clip(x - a)) >= 0
    b = (x - lo).max(axis=1)  # sum(clip(x - b)) <= 0
    for _ in range(200):
        tau = 0.5 * (a + b)
        above = np.clip(x - tau[:, None], lo, hi).sum(axis=1) > 0
        a, b = np.where(above, tau, a), np.where(above, b, tau)
    return np.clip(x - (0.5 * (a + b))[:, None], lo, hi)


@dataclass
class Optimum:
    Q: np.ndarray  # (K, n_wells) the daily schedule
    events: float
    grad: np.ndarray  # dE/dQ at Q
    u_min: float  # over every node and sub-step [Pa]
    u_max: float
    block_steps: int
    q_max: float | None
    pressure_limits: tuple[float, float] | None
    x: np.ndarray | None = None  # (n_blocks, n_wells) the null-space part
    iterations: int = 0
    evaluations: int = 0
    wall_s: float = 0.0
    stopped_by_budget: bool = False
    #: the largest pressure-limit violation after each outer round [MPa]
    violations: list = field(default_factory=list)
    #: (2, S, N) the pressure limits' multipliers at the end (lower, upper) [events/MPa]
    multipliers: np.ndarray | None = None

    @property
    def violation_MPa(self) -> float:
        """How far the schedule goes outside the pressure limits, at the worst node and
        sub-step [MPa] (0 inside; nan when it was not asked to keep them)."""
        if self.pressure_limits is None:
            return float("nan")
        lo, hi = self.pressure_limits
        return max(0.0, (lo - self.u_min) / MPA, (self.u_max - hi) / MPA)


class _OutOfTime(Exception):
    pass


class _Objective:
    """E(Q(x)) plus the pressure-limit term, with its x-gradient; counts and times calls."""

    def __init__(self, blocks: Blocks, pressure_limits, deadline: float):
        self.blocks, self.limits, self.deadline = blocks, pressure_limits, deadline
        self.evaluations = 0
        self.best = (np.inf, None)  # the lowest value of this round and its x
        self.fresh = False
        self.weight = 1.0  # [events / MPa^2]
        S, N = blocks.problem.n_sub_total, blocks.problem.n_nodes
        self.lam = np.zeros((2, S, N)) if pressure_limits is not None else None

    def _violations(self, u):  # c <= 0 wanted, in MPa, for u_s, s = 1..S
        lo, hi = self.limits
        return ((lo - u[1:]) / MPA, (u[1:] - hi) / MPA)

    def _penalty_u(self, u):
        grad = np.zeros_like(u)
        self.penalty = 0.0
        for sign, c, lam in zip((-1.0, 1.0), self._violations(u), self.lam):
            m = np.maximum(0.0, lam + self.weight * c)
            self.penalty += float((m * m - lam * lam).sum()) / (2 * self.weight)
            grad[1:] += sign * m / MPA
        return grad

    def __call__(self, x: np.ndarray):
        if time.perf_counter() > self.deadline:
            raise _OutOfTime
        self.evaluations += 1
        self.fresh = False
        b = self.blocks
        extra = self._penalty_u if self.lam is not None else None
        ev = evaluate(b.problem, b.schedule(x), True, extra)
        value = ev.events + (self.penalty if extra else 0.0)
        if value < self.best[0]:
            self.best = (value, x.copy())
        return value, b.x_gradient(ev.grad)

    def multipliers(self, x: np.ndarray) -> np.ndarray | None:
        """max(0, lam + weight c) at x: the multipliers' estimate the next round would
        start from (any values >= 0 serve a bound)."""
        if self.lam is None:
            return None
        if self.fresh:  # tighten has just made them, at this x
            return self.lam.copy()
        return self._updated(x)[0]

    def _updated(self, x: np.ndarray) -> tuple[np.ndarray, float]:
        """(max(0, lam + weight c) at x, the largest violation [MPa])."""
        c = self._violations(self.blocks.problem.pressures(self.blocks.schedule(x)))
        lam = np.stack([np.maximum(0.0, lam + self.weight * ci) for ci, lam in zip(c, self.lam)])
        return lam, max(0.0, *(float(ci.max()) for ci in c))

    def tighten(self, x: np.ndarray) -> float:
        """The multipliers' update after a round; the largest violation [MPa]."""
        self.lam, worst = self._updated(x)
        self.weight *= 10.0
        self.best = (np.inf, None)  # another objective from here on
        self.fresh = True
        return worst


def _lbfgs(f: _Objective, blocks: Blocks, x: np.ndarray, maxiter: int) -> tuple[np.ndarray, int]:
    def fz(z):
        value, gx = f(blocks.x_of(z))
        return value, (gx @ blocks.N).ravel()
    done = [0]
    try:
        res = minimize(fz, blocks.z_of(x), jac=True, method="L-BFGS-B",
                       callback=lambda _: done.__setitem__(0, done[0] + 1),
                       options=dict(maxiter=maxiter, maxcor=20, ftol=1e-11, gtol=1e-10))
    except _OutOfTime:  # the best point of the round so far, not the start
        if f.best[1] is None:
            raise
        return f.best[1], done[0]
    return blocks.x_of(res.x), res.nit


def _spg(f: _Objective, project, x: np.ndarray, maxiter: int, memory: int = 10,
         tol: float = 1e-9, rtol: float = 1e-9, window: int = 50) -> tuple[np.ndarray, int]:
    """Spectral projected gradient with a non-monotone Armijo search; the iterate reached
    is kept if time runs out (every iterate is feasible). It stops when the projected
    gradient is below ``tol`` or the value fell by less than ``rtol`` of itself over the
    last ``window`` iterations."""
    x = project(x)
    value, g = f(x)
    alpha = 1.0 / max(np.abs(project(x - g) - x).max(), 1e-12)
    recent = [value]
    it = 0
    try:
        for it in range(1, maxiter + 1):
            d = project(x - alpha * g) - x
            if np.abs(project(x - g) - x).max() <= tol:
                break
            slope, ceiling, step = float((g * d).sum()), max(recent[-memory:]), 1.0
            while True:
                x_new = x + step * d
                v_new, g_new = f(x_new)
                if v_new <= ceiling + 1e-4 * step * slope or step < 1e-12:
                    break
                trial = -0.5 * step * step * slope / (v_new - value - step * slope)
                step = trial if 0.1 * step <= trial <= 0.5 * step else 0.5 * step
            s, y = x_new - x, g_new - g
            sy = float((s * y).sum())
            alpha = min(max(float((s * s).sum()) / sy, 1e-10), 1e10) if sy > 0 else 1e10
            x, value, g = x_new, v_new, g_new
            recent.append(value)
            if len(recent) > window and recent[-window - 1] - value <= rtol * abs(value):
                break
    except _OutOfTime:
        pass
    return x, it


def optimise(problem: Problem, block_steps: int = 30, q_max: float | None = None,
             pressure_limits: tuple[float, float] | None = None, budget_s: float = 600.0,
             x0: np.ndarray | None = None, rounds: int = 6, round_iterations: int = 400,
             coarse: Problem | None = None, weight: float = 1.0) -> Optimum:
    """The block schedule of fewest events within the limits. ``pressure_limits``:
    (u_lower, u_upper) [Pa] or None; ``budget_s``: wall-clock budget (the schedule reached
    when it runs out is returned, ``stopped_by_budget`` set); ``x0``: a null-space part
    (n_blocks, n_wells) to start from; ``coarse``: the problem on steps of one block
    (:func:`cosim.optimal.problem.coarse_problem`), optimised first (half the budget) to
    give x0, about 30 times cheaper an evaluation; ``weight``: the first pressure-penalty
    weight [events/MPa^2]; ``round_iterations``: iterations of each penalty round (the
    projected gradient's, with a well-rate limit, five times as many: it needs more and
    each is cheaper)."""
    p = problem
    blocks = Blocks(p, block_steps)
    if pressure_limits is not None:
        check_limits(p, *pressure_limits)
    start = time.perf_counter()
    if coarse is not None:
        first = optimise(coarse, 1, q_max, pressure_limits, budget_s / 2, rounds=rounds,
                         round_iterations=round_iterations)
        x0 = np.vstack([first.x, np.repeat(first.x[-1:], blocks.n_blocks - coarse.n_steps,
                                           axis=0)])
        weight = 1e2  # near the limits already: a soft first round would leave them
    f = _Objective(blocks, pressure_limits, start + budget_s)
    f.weight = weight
    x = x0.copy() if x0 is not None else np.zeros((blocks.n_blocks, p.n_wells))
    if q_max is not None:
        box = blocks.box(q_max)
        project = lambda v: blocks.project(v, *box)
    iterations, violations, stopped = 0, [], False
    for _ in range(rounds if pressure_limits is not None else 1):
        try:
            if q_max is None:
                x, nit = _lbfgs(f, blocks, x, round_iterations if pressure_limits else 20000)
            else:
                x, nit = _spg(f, project, x, 5 * round_iterations if pressure_limits else 20000)
        except _OutOfTime:
            stopped = True
            break
        iterations += nit
        if time.perf_counter() > f.deadline:
            stopped = True
            break
        if pressure_limits is not None:
            violations.append(f.tighten(x))
            if violations[-1] <= 1e-6:  # 1 Pa: inside to round-off of the trajectory
                break
    if q_max is not None:
        x = project(x)
    Q = blocks.schedule(x)
    ev = evaluate(p, Q)
    return Optimum(Q, ev.events, ev.grad, float(ev.u.min()), float(ev.u.max()),
                   block_steps, q_max, pressure_limits, x, iterations, f.evaluations,
                   time.perf_counter() - start, stopped, violations, f.multipliers(x))
