"""The perturbation of the error dynamics, measured from a run: the bound C on
||dPsibar/dt|| that the super-twisting gains are tuned for (K1 = 1.5 sqrt(C),
K2 = 1.1 C, the paper's eq:ks with L = sqrt(C)).

With the law Q = W̄ (B0 W̄)^+ v + W^T (W W^T)^-1 D and v = -K1 ⌈sigma⌋^a1 + nu, the
error obeys sigma' = v + Psibar (eq:errordyn, B0 W̄ (B0 W̄)^+ = I), so over a held step

    Psibar_k = (sigma_k+1 - sigma_k) / H - v_k,

with sigma and nu the controller's outputs at t_k. Everything the nominal model leaves
out is in Psibar: the diffusion, the true B against B0, the demand term's effect and
-r'. The demand is monthly, so Psibar jumps at month ends and its daily difference is
dominated by those jumps; the bound reported is the slope of Psibar between means over
``window`` (30 days) one window apart, the scale on which the integral nu has to follow.
The raw daily differences are reported beside it (their 99th percentile and maximum).
Units: MPa/d^2, the paper's (P, T) = (MPa, day).
"""
from __future__ import annotations

import numpy as np

from controller_fmu.configure import build_law
from controller_fmu.law import spow

from ..engine import closed_loop

DAY = 86400.0
MPA_PER_DAY2 = 1e6 / DAY**2


def perturbation_rate(result, window_days: float = 30.0) -> dict:
    """``{"bound_MPa_per_d2", "bound_by_region", "daily_p99_MPa_per_d2",
    "daily_max_MPa_per_d2", "C_MPa_per_d2"}`` of a closed-loop :class:`Result` whose
    rows are every step (record_every = 1), after the scenario's transient."""
    s = result.scenario
    setup = closed_loop.prepare(s)
    law = build_law(setup.controller_params, setup.regions)
    m = setup.regions.m
    t = np.asarray(result["time"], float)
    H = s.step
    if np.any(np.abs(np.diff(t) - H) > 1e-6 * H):
        raise ValueError("perturbation_rate needs every step recorded (record_every = 1)")
    sigma = np.column_stack([result[f"controller.sigma[{i + 1}]"] for i in range(m)])
    nu = np.column_stack([result[f"controller.nu[{i + 1}]"] for i in range(m)])
    v = -law.K1 * spow(sigma, law.a1) + nu
    psi = (sigma[1:] - sigma[:-1]) / H - v[:-1]  # Pa/s over [t_k, t_k+1]
    after = t[:-1] >= s.transient
    psi = psi[after]
    daily = np.abs(np.diff(psi, axis=0)) / H / MPA_PER_DAY2
    w = max(1, int(round(window_days * DAY / H)))
    c = np.cumsum(np.vstack([np.zeros((1, m)), psi]), axis=0)
    means = (c[w:] - c[:-w]) / w  # mean over [k, k + w)
    slope = np.abs(means[w:] - means[:-w]) / (w * H) / MPA_PER_DAY2
    by_region = slope.max(axis=0) if len(slope) else np.zeros(m)
    # C from the scenario's own gains, K2 = 1.1 C in (MPa, day)
    C = float(np.max([setup.controller_params[f"K2[{i + 1}]"] for i in range(m)])) / 1.1
    return {"bound_MPa_per_d2": float(by_region.max()),
            "bound_by_region": dict(zip(setup.regions.names, by_region.tolist())),
            "daily_p99_MPa_per_d2": float(np.percentile(daily.max(axis=1), 99)),
            "daily_max_MPa_per_d2": float(daily.max()),
            "C_MPa_per_d2": C, "window_days": window_days}
