"""The events of a schedule: exact, convex in the well rates, with its adjoint gradient.

At each node the plant's seismicity rate obeys R_t = R (alpha - gamma2 R) with
alpha = -gamma1 u_t + gamma2 R*, constant over a sub-step (plant_fmu.seismicity), so
z = 1/R obeys a linear ODE and the count integrates in closed form. Over the sub-steps
s = 0..S-1 of length dt, with g_s = alpha_s dt = gamma1 (u_s - u_{s+1}) + gamma2 R* dt
and A_s = sum_{j<s} g_j = gamma1 (u_0 - u_s) + gamma2 R* s dt,

    int R dt = (1/gamma2) ln(1 + gamma2 R0 sum_s dt e^{A_s} psi(g_s)),   psi(g) = expm1(g)/g,

and the whole-reservoir count is E = events0 + sum_n w_n int R_n dt. Each term
dt e^{A_s} psi(g_s) is the integral over the sub-step of the exponential of a function
affine in u, and u is affine in Q (cosim.optimal.problem): a log of one plus a sum of
integrals of exponentials of affine functions is convex, so E(Q) is convex. It is the
plant's own count, which integrates each sub-step exactly.

Evaluated in the log domain (log-sum-exp), so no exponent overflows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .problem import Problem

def log_psi(g: np.ndarray) -> np.ndarray:
    """ln(expm1(g)/g) = max(g, 0) + ln((1 - e^{-|g|}) / |g|), with its limit 0 at g = 0: one
    form for either sign that neither overflows nor cancels."""
    a = np.maximum(np.abs(g), _TINY)
    return np.maximum(g, 0.0) + np.log(-np.expm1(-a) / a)


def dlog_psi(g: np.ndarray) -> np.ndarray:
    """d/dg ln psi(g) = 1/(1 - e^{-g}) - 1/g, in (0, 1); below |g| = 1e-4 its series
    1/2 + g/12 - g^3/720 (the closed form cancels there, to 0.625 at g = 1e-15)."""
    small = np.abs(g) < 1e-4
    safe = np.where(small, 1.0, g)
    return np.where(small, 0.5 + g / 12.0 - g ** 3 / 720.0, -1.0 / np.expm1(-safe) - 1.0 / safe)


_TINY = np.finfo(float).tiny


@dataclass
class Evaluation:
    events: float
    u: np.ndarray  # (S + 1, N) the pressure trajectory
    node_events: np.ndarray  # (N,) int R dt at each node
    grad: np.ndarray | None = None  # (K, n_wells) dE/dQ


def evaluate(problem: Problem, Q: np.ndarray, gradient: bool = True,
             grad_u_extra=None) -> Evaluation:
    """E(Q) for the schedule Q (K, n_wells), with dE/dQ if ``gradient``.
    ``grad_u_extra(u)``: a further term's gradient in u, (S + 1, N), added before the
    adjoint pass (the optimiser's pressure penalty), so one pass serves both."""
    p = problem
    u = p.pressures(Q)
    return events_of_pressures(p, u, Q.shape, gradient, grad_u_extra)


def events_of_pressures(p: Problem, u: np.ndarray, q_shape=None, gradient: bool = False,
                        grad_u_extra=None) -> Evaluation:
    dt, g1 = p.dt, p.gamma1
    drive = p.gamma2 * p.background_rate * dt
    g = g1 * (u[:-1] - u[1:]) + drive  # (S, N)
    s = np.arange(u.shape[0] - 1)[:, None]
    X = g1 * (p.u0 - u[:-1]) + drive * s + log_psi(g) + np.log(p.gamma2 * p.R0 * dt)
    top = X.max(axis=0)
    shifted = np.exp(X - top)
    lse = top + np.log(shifted.sum(axis=0))  # ln sum_s e^{X_s}
    L = np.logaddexp(0.0, lse)  # ln(1 + gamma2 R0 sum_s dt e^{A_s} psi(g_s))
    node_events = L / p.gamma2
    result = Evaluation(p.events0 + float(p.w @ node_events), u, node_events)
    if not gradient:
        return result
    pi = shifted * np.exp(top - L)  # dL/dX_s: each sub-step's share, sum_s pi < 1
    c = (p.w / p.gamma2) * g1  # d(w_n L_n / gamma2)/dX times d(X)/d(gamma1 u)
    pg = pi * dlog_psi(g)  # dL/dg_s
    grad_u = np.zeros_like(u)
    grad_u[1:-1] = c * (-pi[1:] + pg[1:] - pg[:-1])  # u_s in A_s, g_s and g_{s-1}
    grad_u[-1] = -c * pg[-1]
    if grad_u_extra is not None:
        grad_u += grad_u_extra(u)
    result.grad = p.pull_back(grad_u)
    return result
