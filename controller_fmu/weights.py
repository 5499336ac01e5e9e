"""Participation weights W of eq:restriction, optimised as in sections 4.2 and 4.3.

Cost (the paper's): J(W) = ||W̄ (B0 W̄)^+||_2, the largest well rate per unit of commanded
pressure rate [m^3/Pa]. W̄ is orthonormal, so J = 1 / s_min(B0 W̄). J is the same for
every basis of the null space and for every scaling of W. It is minimised over the
non-zero entries of a row pattern, each kept in [0.8, 1.2]. The zero entries stay zero,
which fixes the wells each demand row uses.

  * Scenario 1 (section 4.2): one row over all n wells, D = -f(t).
  * Scenario 2 (section 4.3): two rows, the first 14 wells (extraction, D1 = -f) and
    the last 15 (injection, D2 = 1.36 f).

W = 1 on a pattern is singular for this geometry (J = inf). The output regions tile the
reservoir and every well lies in one of them, so with W constant on each region the
demand fixes a weighted sum of the output rates (the mass balance), and B0 W̄ loses a
rank. Only weights that differ between wells of the same region make the six outputs
and the demand independent. The cost surface has many local minima at the corners
{0.8, 1.2}. :func:`optimise_weights` runs SLSQP from seeded random starts, polishes the
best result by single-entry flips between the two bounds, and returns the best W found.
This is a local search: it does not prove a global optimum.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from scipy.linalg import null_space

LOWER, UPPER = 0.8, 1.2
SCENARIO2_SPLIT = 14  # the first 14 wells extract, the rest inject (section 4.3)


def cost(B0: np.ndarray, W: np.ndarray) -> float:
    """||W̄ (B0 W̄)^+||_2; inf when B0 W̄ is rank deficient."""
    s = np.linalg.svd(B0 @ null_space(np.atleast_2d(W)), compute_uv=False)
    return float(1.0 / s[-1]) if s[-1] > 1e-12 * s[0] else float("inf")


def scenario_pattern(scenario: int, n: int) -> np.ndarray:
    """0/1 row pattern of W for the paper's scenario 1 or 2."""
    if scenario == 1:
        return np.ones((1, n))
    if scenario == 2:
        pattern = np.zeros((2, n))
        pattern[0, :SCENARIO2_SPLIT] = 1.0
        pattern[1, SCENARIO2_SPLIT:] = 1.0
        return pattern
    raise ValueError(f"scenario must be 1 or 2, got {scenario!r}")


@dataclass(frozen=True)
class OptimisedWeights:
    W: np.ndarray
    cost: float
    #: cost of W = pattern (all ones on the pattern); inf if singular
    cost_ones: float


def optimise_weights(B0: np.ndarray, pattern: np.ndarray, starts: int = 24,
                     seed: int = 0) -> OptimisedWeights:
    """The search is deterministic (seeded) but takes about half a second, and the FMU's
    default W, every scenario's preparation, sweeps and resumes ask for the same designs:
    it runs once per (B0, pattern) in a process, and a caller may keep the results
    across processes (:func:`searches`, :func:`remember`). The returned W is read-only."""
    B0 = np.asarray(B0, float)
    pattern = np.atleast_2d(np.asarray(pattern, float))
    key = search_key(B0, pattern, starts, seed)
    found = _FOUND.get(key)
    if found is None or found.W.shape != pattern.shape:
        found = _optimise(B0, pattern, starts, seed)
        found.W.flags.writeable = False
        _FOUND[key] = found
    return found


_FOUND: dict[str, OptimisedWeights] = {}


def search_key(B0: np.ndarray, pattern: np.ndarray, starts: int, seed: int) -> str:
    """Everything a search's result depends on: its inputs, this module's source and the
    numpy and scipy versions (SLSQP and the SVD may round differently in another)."""
    h = hashlib.sha256(_source_and_versions())
    for part in (B0.shape, pattern.shape, starts, seed):
        h.update(repr(part).encode())
    h.update(np.ascontiguousarray(B0, float).tobytes())
    h.update(np.ascontiguousarray(pattern, float).tobytes())
    return h.hexdigest()


@lru_cache(maxsize=1)
def _source_and_versions() -> bytes:
    import scipy
    return Path(__file__).read_bytes() + repr((np.__version__, scipy.__version__)).encode()


def searches() -> dict[str, dict]:
    """The searches this process has run or been given, JSON-ready by :func:`search_key`
    (floats as their exact repr)."""
    return {key: {"W": f.W.tolist(), "cost": f.cost, "cost_ones": f.cost_ones}
            for key, f in _FOUND.items()}


def remember(known: dict[str, dict]) -> None:
    """Take results of :func:`searches` (from another process): a search with the same
    key then returns them instead of running. An entry that is not of that form is
    skipped."""
    for key, entry in known.items():
        try:
            W = np.array(entry["W"], dtype=float, ndmin=2)
            found = OptimisedWeights(W, float(entry["cost"]), float(entry["cost_ones"]))
        except (KeyError, TypeError, ValueError):
            continue
        W.flags.writeable = False
        _FOUND.setdefault(key, found)


def _optimise(B0: np.ndarray, pattern: np.ndarray, starts: int, seed: int) -> OptimisedWeights:
    from scipy.optimize import minimize  # here: a run whose W is kept never imports it
    mask = pattern != 0
    scale = np.abs(B0).max()  # J scales with 1/B0: keep the search well conditioned
    Bn = B0 / scale

    def W_of(x):
        W = np.zeros(pattern.shape)
        W[mask] = x
        return W

    def objective(x):
        # log J is better conditioned than J, and a rank-deficient corner stays finite.
        s = np.linalg.svd(Bn @ null_space(W_of(x)), compute_uv=False)
        return -np.log(max(s[-1], 1e-300))

    rng = np.random.default_rng(seed)
    bounds = [(LOWER, UPPER)] * int(mask.sum())
    best = None
    for _ in range(starts):
        res = minimize(objective, rng.uniform(LOWER, UPPER, mask.sum()), method="SLSQP",
                       bounds=bounds)
        x = np.clip(res.x, LOWER, UPPER)
        if best is None or objective(x) < objective(best):
            best = x
    best = _flip_polish(objective, best)
    W = W_of(best)
    return OptimisedWeights(W, cost(B0, W), cost(B0, pattern))


def _flip_polish(objective, x: np.ndarray) -> np.ndarray:
    """Snap entries at a bound exactly onto it, then move single entries to the other
    bound while that lowers the cost."""
    at_bound = np.isclose(x, LOWER, atol=1e-6) | np.isclose(x, UPPER, atol=1e-6)
    snapped = x.copy()
    snapped[at_bound] = np.where(x[at_bound] < 1.0, LOWER, UPPER)
    x = snapped if objective(snapped) <= objective(x) else x.copy()
    current = objective(x)
    improved = True
    while improved:
        improved = False
        for j in np.flatnonzero(at_bound):
            y = x.copy()
            y[j] = LOWER + UPPER - y[j]
            value = objective(y)
            if value < current - 1e-12:
                x, current, improved = y, value, True
    return x
