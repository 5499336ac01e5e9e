"""Exact logistic update of the seismicity rate over a step with u_t held constant.

eq:SR2D at each node:  R_t = R (alpha - gamma2 R),  alpha = -gamma1(x) u_t + gamma2 R*.
With alpha constant over dt the solution is, with g = alpha dt,

    R(dt) = R0 / ( e^{-g} + gamma2 R0 dt (1 - e^{-g}) / g ),

one formula for either sign of g (the ratio (1 - e^{-g})/g tends to 1 as g -> 0). Both
terms of the denominator are positive, so R stays positive for any input; it saturates
at alpha/gamma2 under extreme extraction instead of blowing up. Under extreme injection
R decays like e^{g}; it is held at the smallest positive normal double rather than
underflowing to zero, so log R stays defined.
"""
from __future__ import annotations

import numpy as np

TINY = np.finfo(float).tiny


def _one_minus_exp_over(g: np.ndarray) -> np.ndarray:
    """(1 - e^{-g}) / g, accurate near g = 0 and finite for g -> -inf (returns inf)."""
    out = np.ones_like(g)
    nz = g != 0
    with np.errstate(over="ignore"):
        out[nz] = -np.expm1(-g[nz]) / g[nz]
    return out


def logistic_step(R0: np.ndarray, alpha: np.ndarray, gamma2: float, dt: float) -> np.ndarray:
    g = alpha * dt
    with np.errstate(over="ignore"):
        denom = np.exp(-g) + gamma2 * R0 * dt * _one_minus_exp_over(g)
        R = R0 / denom
    return np.maximum(R, TINY)
