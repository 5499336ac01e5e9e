"""The scenario's external signals on the communication grid: demand D(t), pressure
references r_u(t) and seismicity reference r_R(t). Plain numpy, no FMI.

Demand. Row r is D_r(t) = scale_r * s_r(t) [m^3/s of reservoir volume, > 0 injects]:
  * ``history``: s = f(t), the production file's rate times
    ``RESERVOIR_M3_PER_SURFACE_M3``. The sample for t_k is the mean over
    [t_k, t_k + H], so a zero-order-held Q with W Q_k = D_k delivers the produced volume
    of each step exactly;
  * ``constant``: s = value; ``series``: linear interpolation, held outside the times.

Pressure references [Pa], one per pressure region:
  * ``sigmoid`` (the paper's section 4.2): r_i(t) = y_i(t0) + (u_T - y_i(t0)) S(t - t0),
    with the normalised logistic S(tau) = (L(tau) - L(0)) / (L(T) - L(0)),
    L(tau) = 1 / (1 + exp(-k (tau/T - 1/2))), and S = 1 after T. S(0) = 0 and S(T) = 1
    exactly, so the reference starts at the measured pressure and reaches u_T at T.
    The common target u_T is
      - ``mass-balance``: the reservoir-average pressure the demand implies at t0 + T,
        u_T = u_mean(t0) + int_t0^t0+T sum_r D_r dt / (beta h A). With no-flux
        boundaries, beta h A d(u_mean)/dt = sum_j Q_j exactly, so this is the one
        common value all regions can share when sum_j Q_j = sum_r D_r;
      - ``initial-mean``: the mean of the five y_u(t0);
      - a number: that pressure [Pa];
  * ``constant``: every region at ``value``; ``series``: linear interpolation;
  * ``demand-mean`` (ours, for the feasible design): every region follows the change of
    the mean pressure that the demand implies, smoothed,
    r_i(t) = y_i(t0) + int_t0^t s(t') dt' / (beta h A), where s is sum_r D_r averaged
    over a centred window of ``smoothing`` (clipped at the ends). It is consistent with
    the mass balance at every time, not only at t0 + T, and its slope is continuous.

Seismicity reference [events/s]: ``background`` is the plant's R* (section 4.2), or a
number, or a series.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reservoir.production import RESERVOIR_M3_PER_SURFACE_M3, ProductionHistory

from .scenario import DemandRow, PressureReference, SeismicityReference


@dataclass(frozen=True)
class StartConditions:
    """What the references need from the plant at t0."""

    y_u: np.ndarray  # (m_u,) region pressures [Pa]
    u_mean: float  # reservoir-average pressure [Pa]
    storage: float  # beta h A [m^3/Pa]: reservoir volume per unit of mean pressure
    background_rate: float  # R* [events/s]


def sigmoid(tau: np.ndarray, duration: float, steepness: float) -> np.ndarray:
    """S(tau) of the module docstring: 0 at tau <= 0, 1 at tau >= duration."""
    L = lambda x: 1.0 / (1.0 + np.exp(-steepness * (x - 0.5)))
    x = np.clip(np.asarray(tau, float) / duration, 0.0, 1.0)
    return (L(x) - L(0.0)) / (L(1.0) - L(0.0))


def demand(rows: tuple[DemandRow, ...], production: ProductionHistory, t: np.ndarray,
           step: float, factor: float = RESERVOIR_M3_PER_SURFACE_M3) -> np.ndarray:
    """(len(t), n_r) samples D(t_k); t in s on the FMUs' clock, t_rel = t - t[0]."""
    t = np.asarray(t, float)
    out = np.empty((t.size, len(rows)))
    for r, row in enumerate(rows):
        if row.signal == "history":
            s = production.mean_reservoir_rate(t, t + step, factor)
        elif row.signal == "constant":
            s = np.full(t.size, row.value)
        else:
            s = np.interp(t - t[0], row.times, row.values)
        out[:, r] = row.scale * s
    return out


#: the most samples :func:`demand_volume` takes at once
SAMPLES_AT_ONCE = 1 << 20


def demand_volume(rows: tuple[DemandRow, ...], production: ProductionHistory, t0: float,
                  step: float, n: int, factor: float = RESERVOIR_M3_PER_SURFACE_M3) -> float:
    """sum_k sum_r D_r(t_k) H over the n steps from t0 [m^3]: the demand's volume as the
    run samples it. Up to :data:`SAMPLES_AT_ONCE` steps from the samples themselves;
    beyond (a run cut short by --stop at a step far below the reference's duration, 15
    years at 0.5 s were 423 GiB of samples) without them: a history row's step means
    telescope to the production's exact volume, a constant is n H of it, a series is
    summed a block at a time."""
    if n <= SAMPLES_AT_ONCE:
        return float(demand(rows, production, t0 + step * np.arange(n), step).sum()) * step
    total = 0.0
    for row in rows:
        if row.signal == "history":
            volume = factor * (production.cumulative_surface_volume(t0 + n * step)
                               - production.cumulative_surface_volume(t0))
        elif row.signal == "constant":
            volume = row.value * n * step
        else:
            volume = step * sum(
                float(np.interp(step * np.arange(k, min(n, k + SAMPLES_AT_ONCE)),
                                row.times, row.values).sum())
                for k in range(0, n, SAMPLES_AT_ONCE))
        total += row.scale * float(volume)
    return total


def pressure_references(spec: PressureReference, t_rel: np.ndarray, start: StartConditions,
                        demand_volume: float, demand_total: np.ndarray | None = None,
                        step: float | None = None) -> np.ndarray:
    """(len(t_rel), m_u) references; ``demand_volume`` = int_t0^t0+T sum_r D_r dt [m^3];
    ``demand_total`` = sum_r D_r at every t_k and ``step`` for ``demand-mean``."""
    t_rel = np.asarray(t_rel, float)
    m_u = start.y_u.size
    if spec.profile == "demand-mean":
        path = demand_mean_path(np.asarray(demand_total, float), float(step), spec.smoothing)
        return start.y_u[None, :] + (path / start.storage)[:, None]
    if spec.profile == "constant":
        return np.full((t_rel.size, m_u), spec.value)
    if spec.profile == "series":
        values = np.asarray(spec.values, float)
        if values.shape[1] != m_u:
            raise ValueError(f"references.pressure.values: expected {m_u} pressures per time "
                             f"(one per region), got {values.shape[1]}")
        return np.column_stack([np.interp(t_rel, spec.times, values[:, i]) for i in range(m_u)])
    target = pressure_target(spec, start, demand_volume)
    S = sigmoid(t_rel, spec.duration, spec.steepness)
    return start.y_u[None, :] + (target - start.y_u[None, :]) * S[:, None]


def demand_mean_path(total: np.ndarray, step: float, smoothing: float) -> np.ndarray:
    """int_t0^t_k s dt [m^3] at every t_k, s = ``total`` (held over each step) averaged
    over a centred window of ``smoothing`` seconds, clipped at the ends."""
    n = total.size
    half = max(0, int(round(smoothing / step / 2)))
    c = np.concatenate([[0.0], np.cumsum(total)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    smooth = (c[hi] - c[lo]) / (hi - lo)
    return np.concatenate([[0.0], np.cumsum(smooth[:-1]) * step])


def pressure_target(spec: PressureReference, start: StartConditions,
                    demand_volume: float) -> float:
    if spec.target == "mass-balance":
        return start.u_mean + demand_volume / start.storage
    if spec.target == "initial-mean":
        return float(np.mean(start.y_u))
    return float(spec.target)


def seismicity_reference(spec: SeismicityReference, t_rel: np.ndarray,
                         start: StartConditions) -> np.ndarray:
    t_rel = np.asarray(t_rel, float)
    if spec.profile == "series":
        return np.interp(t_rel, spec.times, spec.values)
    value = start.background_rate if spec.value == "background" else float(spec.value)
    return np.full(t_rel.size, value)
