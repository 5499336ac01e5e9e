"""The controller built from its parameters by name, the same way in the FMU and in a
plain-Python loop.

``parameters`` maps the FMU's parameter names (``"K1[1]"``, ``"W[2,15]"``, ``"beta0"``,
...) to numbers in the FMU's units (SI, gains in the normalised form of
:mod:`controller_fmu.gains`). :func:`build_law` validates them and returns the law; a
ValueError names the violated condition. :func:`default_parameters` gives the values a
fresh FMU starts with, so an in-process loop built from them and a master that sets the
same overrides on the FMU run the very same law.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from reservoir.regions import N_R_MAX, OutputRegions, output_regions

from .gains import gains_to_si
from .law import SuperTwistingLaw
from .nominal import check_constants, nominal_B0
from .table import controller_table


def default_parameters(regions: OutputRegions | None = None) -> dict[str, float]:
    return {v.name: float(v.start) for v in controller_table(regions).rows
            if v.causality == "parameter"}


def build_law(parameters: Mapping[str, float],
              regions: OutputRegions | None = None) -> SuperTwistingLaw:
    regions = regions or output_regions()
    m, n = regions.m, regions.n
    p = parameters.__getitem__
    n_demand = p("n_demand")
    if n_demand not in range(N_R_MAX + 1):
        raise ValueError(f"n_demand must be an integer in 0..{N_R_MAX}, got {n_demand!r}")
    for name in ("gain_pressure_unit", "gain_time_unit"):
        if not (np.isfinite(p(name)) and p(name) > 0):
            raise ValueError(f"{name} must be positive and finite, got {p(name)!r}")
    check_constants(p("beta0"), p("beta"), p("gamma10"), p("R0star"), p("gamma1_max"),
                    p("R_bound"))
    incidence = np.array([[p(f"B0_incidence[{i + 1},{j + 1}]") for j in range(n)]
                          for i in range(m)])
    B0 = nominal_B0(regions, p("beta0"), p("thickness"), incidence)
    l = p("l")
    if not (np.isfinite(l) and -1.0 <= l <= 0.0):
        raise ValueError(f"l must lie in [-1, 0] (eq:Q), got {l!r}")
    with np.errstate(all="ignore"):  # float64: an overflow is caught below, by name
        K1, K2 = gains_to_si([p(f"K1[{i + 1}]") for i in range(m)],
                             [p(f"K2[{i + 1}]") for i in range(m)], l,
                             np.float64(p("gain_pressure_unit")), np.float64(p("gain_time_unit")))
    given = np.array([p(f"K{k}[{i + 1}]") for k in (1, 2) for i in range(m)])
    converted = np.concatenate([K1, K2])
    if np.all(given > 0) and not np.all(np.isfinite(converted) & (converted > 0)):
        raise ValueError(f"gain_pressure_unit = {p('gain_pressure_unit')!r} Pa and "
                         f"gain_time_unit = {p('gain_time_unit')!r} s turn K1, K2 into gains "
                         f"that are not finite positive numbers in SI units")
    rate_limit = p("rate_limit")
    if rate_limit not in (0, 1):
        raise ValueError(f"rate_limit must be 0 or 1, got {rate_limit!r}")
    # validated even where unused, so that a bad value is never silently kept
    Q_max = p("Q_max")
    if not (np.isfinite(Q_max) and Q_max > 0):
        raise ValueError(f"Q_max must be positive and finite, got {Q_max!r}")
    bad = [f"W[{r + 1},{j + 1}]" for r in range(N_R_MAX) for j in range(n)
           if not np.isfinite(p(f"W[{r + 1},{j + 1}]"))]
    if bad:
        raise ValueError(f"{bad[0]} = {p(bad[0])!r} is not finite")
    W = np.array([[p(f"W[{r + 1},{j + 1}]") for j in range(n)] for r in range(int(n_demand))])
    return SuperTwistingLaw(B0, K1, K2, l, W.reshape(int(n_demand), n),
                            Q_max if rate_limit else None)
