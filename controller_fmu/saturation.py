"""Optional well-rate limits |Q_i| <= Q_max that keep the demand W Q = D where they can.

The paper names input saturation as future work. This is our extension, off by default.
Given the unconstrained command Q* of eq:Qr, the applied rates are

    Q = argmin ||Q - Q*||_2   subject to   W Q = D',   -Q_max <= Q_i <= Q_max,

that is, the Euclidean projection of Q* onto the box intersected with the demand plane.
When D is feasible, D' = D and the constraint eq:restriction holds exactly. When the
limits make D infeasible, D' is the nearest demand the box can deliver:
D' = W Q_ls, where Q_ls minimises ||W Q - D|| over the box (bounded least squares).
The residual W Q - D != 0 is then reported and not hidden. With no demand rows the
projection is a plain clip.

The projection is a small convex QP (n = 29 unknowns, at most 2 equality rows). When
every well belongs to one row at most (scenarios 1 and 2), the rows separate, and each
is a one-dimensional search for its Lagrange multiplier over a clipped vector, solved
exactly by :class:`RowProjection` (microseconds). Rows that share wells fall back to a
primal active-set method started from the feasible point Q_ls (bounded least squares),
also exact but a hundred times slower.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class Limited(NamedTuple):  # a tuple: built every step, at a third of a dataclass's cost
    """Result of :func:`limit_rates`."""

    Q: np.ndarray
    #: a bound changed the command (Q != Q*)
    active: bool
    #: W Q = D could be met within the bounds
    feasible: bool


def excess(Q: np.ndarray, Q_max: float) -> float:
    """||max(|Q| - Q_max, 0)||_2: how far a command lies outside the box."""
    outside = np.abs(Q)
    outside -= Q_max
    np.maximum(outside, 0.0, out=outside)
    return math.sqrt(outside @ outside)  # norm's own formula, without its wrapper


def limit_rates(Q_star: np.ndarray, W: np.ndarray, D: np.ndarray, Q_max: float) -> Limited:
    return RateLimits(W, Q_max)(np.asarray(Q_star, float), np.asarray(D, float))


class RateLimits:
    """:func:`limit_rates` for one W and Q_max, with what depends on them alone worked out
    once (the law calls it every step)."""

    def __init__(self, W: np.ndarray, Q_max: float):
        self.W, self.Q_max = np.asarray(W, float), float(Q_max)
        support = self.W != 0
        #: every well in one row at most: the rows separate (:class:`RowProjection`)
        self.rows = [(_index(on), RowProjection(self.W[r, on], self.Q_max))
                     for r, on in enumerate(support)] \
            if np.all(support.sum(axis=0) <= 1) else None

    def __call__(self, Q_star: np.ndarray, D: np.ndarray) -> Limited:
        W, Q_max = self.W, self.Q_max
        if not Q_star.size or max(Q_star.max(), -Q_star.min()) <= Q_max:
            return Limited(Q_star.copy(), False, True)
        Q = np.minimum(Q_star, Q_max)
        np.maximum(Q, -Q_max, out=Q)
        if W.shape[0] == 0:
            return Limited(Q, True, True)
        if self.rows is not None:
            feasible = True
            for r, (on, row) in enumerate(self.rows):
                Q[on], ok = row(Q_star[on], float(D[r]))
                feasible &= ok
            return Limited(Q, True, feasible)
        from scipy.optimize import lsq_linear  # here: 0.1 s of import that rows that
        # separate (every scenario of ours) never need
        ls = lsq_linear(W, D, bounds=(-Q_max, Q_max), method="bvls", tol=1e-14)
        Q0 = np.clip(ls.x, -Q_max, Q_max)
        scale = np.linalg.norm(W) * Q_max * np.sqrt(W.shape[1]) + np.linalg.norm(D)
        feasible = bool(np.linalg.norm(W @ Q0 - D) <= 1e-9 * scale)
        target = D if feasible else W @ Q0
        return Limited(_project(Q_star, W, target, Q_max, Q0), True, feasible)


def _index(mask: np.ndarray) -> slice | np.ndarray:
    """The entries of ``mask``: a slice when they are contiguous (a view, not a copy)."""
    on = np.flatnonzero(mask)
    return slice(int(on[0]), int(on[-1]) + 1) if on.size and on[-1] - on[0] == on.size - 1 \
        else on


def project_on_row(q: np.ndarray, w: np.ndarray, d: float, u: float) -> tuple[np.ndarray, bool]:
    """min ||x - q|| s.t. w . x = d, |x_i| <= u, for one row w with no zero entry; when
    d is out of reach, the nearest reachable d' = clip(d, -u ||w||_1, u ||w||_1) instead.
    Returns (x, whether d was reachable). See :class:`RowProjection`."""
    return RowProjection(np.asarray(w, float), float(u))(np.asarray(q, float), float(d))


class RowProjection:
    """:func:`project_on_row` for one row w and bound u, with what depends on them alone
    (the reach u ||w||_1, the work arrays) set up once.

    Exact, with no iteration: the KKT conditions give x(lam) = clip(q + lam w, -u, u),
    and phi(lam) = w . x(lam) is continuous, non-decreasing and piecewise linear, with
    kinks where an entry meets a bound, lam = (+-u - q_i) / w_i. phi at the sorted kinks
    brackets d', and phi is linear in between: one division gives lam. (phi at all 2n
    kinks is a 2n x n product: at n = 29 a handful of numpy calls, cheaper than sorting
    out the slopes one kink at a time.)"""

    def __init__(self, w: np.ndarray, u: float):
        self.w, self.u = w, u
        self.reach = u * np.abs(w).sum()
        n = len(w)
        self._plus_minus_u = np.array([[u], [-u]])
        self._kinks = np.empty(2 * n)
        self._kinks_by_bound = self._kinks.reshape(2, n)  # rows: the kinks at +u, at -u
        self._at_kinks = np.empty((2 * n, n))

    def __call__(self, q: np.ndarray, d: float) -> tuple[np.ndarray, bool]:
        w, u, reach = self.w, self.u, self.reach
        feasible = abs(d) <= reach + 1e-12 * (reach + abs(d))
        d = min(max(d, -reach), reach)
        kinks, X = self._kinks, self._at_kinks
        by_bound = np.subtract(self._plus_minus_u, q, out=self._kinks_by_bound)
        by_bound /= w
        kinks.sort()
        np.multiply(kinks[:, None], w, out=X)
        X += q
        np.minimum(X, u, out=X)
        np.maximum(X, -u, out=X)
        phi = X @ w
        k = int(phi.searchsorted(d))  # phi[k - 1] < d <= phi[k]
        if k == 0:
            lam = kinks[0]
        elif k == len(kinks):
            lam = kinks[-1]
        else:
            lo, hi = kinks[k - 1], kinks[k]
            slope = (phi[k] - phi[k - 1]) / (hi - lo) if hi > lo else 0.0
            lam = lo + (d - phi[k - 1]) / slope if slope > 0 else hi
        x = lam * w
        x += q
        np.minimum(x, u, out=x)
        return np.maximum(x, -u, out=x), bool(feasible)


def _project(q: np.ndarray, W: np.ndarray, b: np.ndarray, u: float, x: np.ndarray) -> np.ndarray:
    """min ||x - q|| s.t. W x = b, |x_i| <= u, from the feasible start ``x``."""
    n = len(q)
    tol = 1e-12 * max(u, 1.0)
    x = x.copy()
    active = np.abs(x) >= u - tol
    x[active] = np.sign(x[active]) * u
    for _ in range(10 * n + 10):
        F = ~active
        WF = W[:, F]
        rhs = b - W[:, active] @ x[active] - WF @ q[F]
        # Stationarity on the free set: x_F = q_F + W_F^T mu.
        mu = np.linalg.lstsq(WF @ WF.T, rhs, rcond=None)[0] if F.any() else np.zeros(len(b))
        target = q[F] + WF.T @ mu
        step = target - x[F]
        if np.linalg.norm(step, np.inf) <= tol:
            x[F] = target
            # KKT for a bound at +u: x - q - W^T mu <= 0; at -u: >= 0.
            r = x - q - W.T @ mu
            wrong = np.where(active, np.where(x > 0, r, -r), -np.inf)
            worst = int(np.argmax(wrong))
            if wrong[worst] <= tol:
                return x
            active[worst] = False
            continue
        xF = x[F]
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(step > 0, (u - xF) / step, np.where(step < 0, (-u - xF) / step, np.inf))
        k = int(np.argmin(room))
        alpha = min(1.0, max(0.0, room[k]))
        x[F] = xF + alpha * step
        if alpha < 1.0:
            idx = np.flatnonzero(F)[k]
            active[idx] = True
            x[idx] = np.sign(step[k]) * u
    raise RuntimeError("rate-limit projection did not converge")
