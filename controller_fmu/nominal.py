"""Nominal control matrix B0 (eq:B01) from the plant's geometry file, and the design
checks of the proof that can be made before a run.

Depth-averaged form (appendix B): V_ui = h A_ui, with h the reservoir thickness. So

    b_ij = + e_ij / (beta0 h A_i)   for the pressure regions i = 1..m_u,
    b_ij = - e_ij / (beta0 h A_R)   for the seismicity region (row m_u + 1),

with the incidence e_ij = 1 if the support V_j* of well j lies in output region i, else 0.
B0 is in Pa/m^3, so B0 Q [m^3/s] is a pressure rate in Pa/s. The regions, their areas A_i
[m^2] and the well supports come from :func:`reservoir.regions.output_regions`, the
same code and geometry file the plant uses. Regions are unions of level-0 triangles, so the areas are
the same at every refinement level.

Checks (each refusal is a ValueError naming the condition):
  * beta0 < 2 beta (eq:constants: |beta0/beta - 1| < 1 in eq:DeltaB2);
  * beta0 gamma1^M R_bound / (beta gamma10 R*0) < 2. This is the SR row of eq:DeltaB2
    with a pointwise bound R <= R_bound in the well supports. It is the depth-averaged,
    pointwise form of the second condition of eq:constants. The paper bounds the L^2
    norm by Gamma_R instead, through Cauchy-Schwarz;
  * every scale (beta0, beta, h, gamma10, R*0, R_bound, gamma1^M) positive and finite.
The structural checks (W and B0 W̄ of full row rank, l in [-1, 0], positive gains) are in
:class:`controller_fmu.law.SuperTwistingLaw`, since they are the law's own arguments.
"""
from __future__ import annotations

import math

import numpy as np

from reservoir.regions import OutputRegions


def nominal_B0(regions: OutputRegions, beta0: float, thickness: float,
               incidence: np.ndarray | None = None) -> np.ndarray:
    """eq:B01 in the depth-averaged form [Pa/m^3]; ``incidence`` defaults to the
    geometry's e_ij."""
    _positive(beta0=beta0, thickness=thickness)
    e = regions.incidence if incidence is None else np.asarray(incidence, float)
    if e.shape != regions.incidence.shape:
        raise ValueError(f"B0 incidence must have shape {regions.incidence.shape}, got {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ValueError("B0 incidence entries must be finite")
    return (regions.sign / (beta0 * thickness * regions.area))[:, None] * e


def check_constants(beta0: float, beta: float, gamma10: float, R0star: float,
                    gamma1_max: float, R_bound: float) -> None:
    """The two conditions of eq:constants (see the module docstring)."""
    _positive(beta0=beta0, beta=beta, gamma10=gamma10, R0star=R0star,
              gamma1_max=gamma1_max, R_bound=R_bound)
    if not beta0 < 2.0 * beta:
        raise ValueError(f"eq:constants requires beta0 < 2 beta (|Delta B_u| < 1); got "
                         f"beta0 = {beta0:.6g} 1/Pa, beta = {beta:.6g} 1/Pa")
    denominator = beta * gamma10 * R0star  # may underflow to 0 for tiny positive values
    ratio = beta0 * gamma1_max * R_bound / denominator if denominator > 0 else math.inf
    if not ratio < 2.0:
        raise ValueError(f"eq:constants requires beta0 gamma1_max R_bound / (beta gamma10 "
                         f"R0star) < 2 (|Delta B_R| < 1); got {ratio:.6g}: raise gamma10 "
                         f"or R0star")


def _positive(**values: float) -> None:
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be positive and finite, got {value!r}")
