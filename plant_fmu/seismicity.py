"""Exact logistic update of the seismicity rate over a step with u_t held constant.

eq:SR2D at each node:  R_t = R (alpha - gamma2 R),  alpha = -gamma1(x) u_t + gamma2 R*.
With alpha constant over dt the solution is, with g = alpha dt,

    R(dt) = R0 / ( e^{-g} + gamma2 R0 dt (1 - e^{-g}) / g ),

one formula for either sign of g (the ratio (1 - e^{-g})/g tends to 1 as g -> 0). Both
terms of the denominator are positive, so R stays positive for any input; it saturates
at alpha/gamma2 under extreme extraction instead of blowing up. Under extreme injection
R decays like e^{g}; it is held at the smallest positive normal double rather than
underflowing to zero, so log R stays defined.

Written as straight-line numpy over every node, in place. At g = 0 exactly the ratio is
0/0; :func:`logistic_update` gives NaN there unless ``exact_at_zero`` (one comparison
and one masked write more). The plant takes the cheaper form and, in the rare step where
a node has g = 0 exactly (its result is not finite), repeats the step with the exact one.
"""
from __future__ import annotations

import numpy as np

TINY = np.finfo(float).tiny


def logistic_step(R0: np.ndarray, alpha: np.ndarray, gamma2: float, dt: float) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return logistic_update(R0, -(alpha * dt), gamma2 * dt, exact_at_zero=True)


def logistic_update(R0: np.ndarray, minus_g: np.ndarray, gamma2_dt: float,
                    exact_at_zero: bool = False, scratch: np.ndarray | None = None
                    ) -> np.ndarray:
    """:func:`logistic_step` with -g = -alpha dt and gamma2 dt given (the plant forms -g
    from the pressure change, without dividing it by dt and multiplying it back). A new
    array; ``scratch`` (like R0, its contents lost) saves one. The caller silences
    numpy's floating-point warnings (overflow saturates, see above)."""
    em1 = np.expm1(minus_g, out=scratch)  # e^{-g} - 1, exact near g = 0
    denominator = R0 * gamma2_dt
    denominator *= em1
    denominator /= minus_g  # gamma2 dt R0 (1 - e^{-g}) / g
    if exact_at_zero:
        zero = minus_g == 0.0
        denominator[zero] = (R0 * gamma2_dt)[zero]  # the limit of the ratio is 1
    em1 += 1.0  # e^{-g}, formed before the sum: the ratio term must not absorb the 1
    denominator += em1
    R = np.divide(R0, denominator, out=denominator)
    return np.maximum(R, TINY, out=R)
