"""Exact logistic update of the seismicity rate over a step with u_t held constant.

eq:SR2D at each node:  R_t = R (alpha - gamma2 R),  alpha = -gamma1(x) u_t + gamma2 R*.
With alpha constant over dt the solution is, with g = alpha dt,

    R(dt) = R0 / ( e^{-g} + gamma2 R0 dt (1 - e^{-g}) / g ),

one formula for either sign of g (the ratio (1 - e^{-g})/g tends to 1 as g -> 0). Both
terms of the denominator are positive, so R stays positive for any input; it saturates
at alpha/gamma2 under extreme extraction instead of blowing up. Under extreme injection
R decays like e^{g}; it is held at the smallest positive normal double rather than
underflowing to zero, so log R stays defined.

Written as straight-line numpy over every node (one expm1, one division, one errstate
block): it is half of the plant's step at level 0.
"""
from __future__ import annotations

import numpy as np

TINY = np.finfo(float).tiny


def logistic_step(R0: np.ndarray, alpha: np.ndarray, gamma2: float, dt: float) -> np.ndarray:
    return logistic_update(R0, alpha * dt, gamma2 * dt)


def logistic_update(R0: np.ndarray, g: np.ndarray, gamma2_dt: float) -> np.ndarray:
    """:func:`logistic_step` with g = alpha dt and gamma2 dt given (the plant forms g
    without dividing the pressure change by dt and multiplying it back)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        em1 = np.expm1(-g)  # e^{-g} - 1, exact near g = 0
        ratio = em1 / -g  # (1 - e^{-g}) / g; 0/0 at g = 0, where the limit is 1
        ratio[g == 0.0] = 1.0
        R = R0 / ((em1 + 1.0) + gamma2_dt * R0 * ratio)
    return np.maximum(R, TINY)
