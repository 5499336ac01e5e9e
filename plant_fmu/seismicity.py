"""Exact logistic update of the seismicity rate over a step with u_t held constant.

eq:SR2D at each node:  R_t = R (alpha - gamma2 R),  alpha = -gamma1(x) u_t + gamma2 R*.
With alpha constant over dt the solution is, with g = alpha dt,

    R(dt) = R0 / ( e^{-g} + gamma2 R0 dt (1 - e^{-g}) / g ),

one formula for either sign of g (the ratio (1 - e^{-g})/g tends to 1 as g -> 0). Both
terms of the denominator are positive, so R stays positive for any input; it saturates
at alpha/gamma2 under extreme extraction instead of blowing up. Under extreme injection
R decays like e^{g}; it is held at the smallest positive normal double rather than
underflowing to zero, so log R stays defined.

The number of events of the step is the exact integral of that solution: (ln R)_t =
alpha - gamma2 R, so gamma2 int_0^dt R dt' = g - ln(R(dt)/R0) = g + ln D, D the
denominator above; in full,

    int_0^dt R dt' = (1/gamma2) log1p( gamma2 R0 dt expm1(g) / g )
                   = (1/gamma2) (g + ln D),    D = R0 / R(dt),
    and at g = 0     (1/gamma2) log1p( gamma2 R0 dt ).

:func:`logistic_integral` takes the log1p form, accurate to a few ulp when |g| and
gamma2 R0 dt are small (the plant's daily steps: g ~ 1e-3, gamma2 R* dt ~ 3e-5, where
g + ln D would lose digits to cancellation), and on its exact path g + ln D for
g > :data:`LARGE_G`, where expm1(g) heads for overflow (at g ~ 709) and g + ln D has no
cancellation left (ln D is formed from logarithms there, so a D that underflows under
extreme extraction gives no -inf). Steps compose exactly (1/R follows an affine map):
over sub-steps k with A_k = sum_{j<k} g_j the sum of the step integrals is the closed
form

    int_0^T R dt' = (1/gamma2) ln( 1 + gamma2 R0 sum_k dt e^{A_k} expm1(g_k) / g_k ),

so a count of events built from these integrals is exact for a rate u_t held constant
over each sub-step (the plant's backward-Euler rate). It is convex in the g_k, hence in
the well rates (g is affine in Q): e^{A_k} expm1(g_k)/g_k = int_0^1 e^{A_k + s g_k} ds,
so the argument of ln is 1 plus a positive sum of exponentials of affine functions, a
log-sum-exp.

Written as straight-line numpy over every node, in place. At g = 0 exactly the ratio is
0/0; :func:`logistic_update` and :func:`logistic_integral` give NaN there unless
``exact_at_zero`` (one comparison and one masked write more; for the integral also the
g + ln D form where g > LARGE_G, without which it is inf from g ~ 700 on). The plant
takes the cheaper forms and, in the rare step where a node has g = 0 exactly or
g ~ 700 (a result is not finite), repeats the step with the exact ones.
"""
from __future__ import annotations

import numpy as np

TINY = np.finfo(float).tiny
#: above this g = alpha dt the exact path of :func:`logistic_integral` takes g + ln D:
#: expm1(g) is then beyond 1e13, still finite but on its way to overflow at g ~ 709
LARGE_G = 30.0


def logistic_step(R0: np.ndarray, alpha: np.ndarray, gamma2: float, dt: float) -> np.ndarray:
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return logistic_update(R0, -(alpha * dt), gamma2 * dt, exact_at_zero=True)


def logistic_events(R0: np.ndarray, alpha: np.ndarray, gamma2: float, dt: float
                    ) -> np.ndarray:
    """int_0^dt R dt' at each node along :func:`logistic_step` (module docstring)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return logistic_integral(R0, -(alpha * dt), gamma2 * dt, exact_at_zero=True) / gamma2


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


def logistic_integral(R0: np.ndarray, minus_g: np.ndarray, gamma2_dt: float,
                      exact_at_zero: bool = False, out: np.ndarray | None = None
                      ) -> np.ndarray:
    """gamma2 times the exact int_0^dt R dt' at each node over the step that
    :func:`logistic_update` takes with the same arguments (module docstring), into
    ``out`` (like R0) if given. The cheap form is log1p(gamma2 dt R0 expm1(g)/g)
    everywhere: NaN where g = 0 and inf where it overflows (g beyond about 700), never a
    finite wrong value. ``exact_at_zero`` is the exact path: the limit at g = 0, and
    g + ln D for g > :data:`LARGE_G`. The caller silences numpy's floating-point
    warnings."""
    y = np.negative(minus_g, out=out)
    np.expm1(y, out=y)  # e^{g} - 1, exact near g = 0
    y /= minus_g
    y *= R0
    y *= -gamma2_dt  # gamma2 dt R0 (e^{g} - 1) / g >= 0
    if exact_at_zero:
        zero = minus_g == 0.0
        y[zero] = (R0 * gamma2_dt)[zero]  # the limit of the ratio is 1
    np.log1p(y, out=y)
    if exact_at_zero:
        large = minus_g < -LARGE_G
        g = -minus_g[large]  # g + ln(e^{-g} + gamma2 dt R0 (1 - e^{-g}) / g), in logarithms
        log_ratio = np.log(R0[large]) + np.log(gamma2_dt) + np.log(-np.expm1(-g)) - np.log(g)
        y[large] = g + np.logaddexp(-g, log_ratio)
    return y
