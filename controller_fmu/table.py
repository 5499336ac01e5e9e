"""The controller FMU's variables as one declarative table, built from the geometry file.

m = 6 outputs (5 pressure regions + the seismicity region) and n = 29 wells come from
the file. The number of demand rows is fixed at N_R_MAX = 2 slots: the inputs
``D[1..2]``, the rows ``W[1..2, j]`` and the outputs ``demand_residual[1..2]`` always
exist. The parameter ``n_demand`` (0, 1 or 2) says how many of them the law uses.
0 gives eq:Q, 1 is Scenario 1, 2 is Scenario 2. Unused slots are ignored and their
residual reads 0.

Gains are declared in the paper's normalised form (unit "1"): the SI gains are
K1 P^(1-a1)/T and K2 P^(1-a2)/T^2, with P = ``gain_pressure_unit`` (default 1 MPa) and
T = ``gain_time_unit`` (default 1 day). The SI unit of K1 depends on l, so no single
declared unit would be honest.

B0 is declared by its factors, so that it never disagrees with beta0:
b_ij = B0_incidence[i,j] sign_i / (beta0 thickness A_i). The incidence defaults to the
geometry's well-in-region matrix of eq:B01, and A_i are the region areas from the file.

Default W is the optimised Scenario 1 row (:mod:`controller_fmu.weights`). W = 1 would be
singular for this geometry. It does not depend on beta0 or on the thickness, which only
scale B0.
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from fmi_facade.variables import Var, VariableTable, vector
from reservoir.parameters import PlantParameters
from reservoir.regions import N_R_MAX, OutputRegions, output_regions, regions_by_digest
from reservoir.units import SECONDS_PER_YEAR

from .gains import PAPER_PRESSURE_UNIT, PAPER_TIME_UNIT, PaperGains
from .nominal import nominal_B0
from .weights import optimise_weights, scenario_pattern

#: default bound on the seismicity rate in the wells' supports, for eq:constants [R*]
R_BOUND_IN_BACKGROUND_RATES = 100.0

#: Each parameter's range, declared as min and max in the modelDescription and refused
#: outside at fmi2ExitInitializationMode. The nominal plant's quantities have the plant
#: FMU's physical ranges (a test keeps them equal); the others admit every shipped study
#: (tests/robustness/test_parameter_ranges.py) with orders of magnitude to spare.
RANGES = {
    # Levant's tuning K1 = 1.5 sqrt(L), K2 = 1.1 L, with L from 1e-12 to 1e6 units P/T^2
    "K1": dict(min=1e-12, max=1e6), "K2": dict(min=1e-12, max=1e6),
    "l": dict(min=-1.0, max=0.0),  # eq:Q
    "gain_pressure_unit": dict(min=1.0, max=1e9),  # 1 Pa .. 1 GPa
    "gain_time_unit": dict(min=1.0, max=100 * SECONDS_PER_YEAR),  # 1 s .. a century
    "beta0": dict(min=1e-12, max=1e-6), "beta": dict(min=1e-12, max=1e-6),
    "thickness": dict(min=1.0, max=1e4),
    # a weight of sigma_R (the paper's 5.52e4 1/MPa is no gamma_1 of the plant's range)
    "gamma10": dict(min=1e-9, max=1e3),
    "R0star": dict(min=1e-14, max=1e-2),
    "gamma1_max": dict(min=1e-9, max=1e-3),
    "R_bound": dict(min=1e-14, max=1.0),
    "n_demand": dict(min=0, max=N_R_MAX),
    # participations of order 1 (the W search keeps them in [0.8, 1.2])
    "W": dict(min=-1e3, max=1e3),
    # the share of a well's support inside the region
    "B0_incidence": dict(min=0.0, max=1.0),
    "rate_limit": dict(min=0, max=1),
    "Q_max": dict(min=1e-6, max=1e6),  # 0.09 m3/d .. far beyond any field
}


#: the default W the FMU's build computed (:func:`shipped_weights`), beside this module
#: in an FMU's copy of the package; absent in the installed package
SHIPPED_WEIGHTS = Path(__file__).with_name("default_weights.json")


def default_weights(regions: OutputRegions | None = None) -> np.ndarray:
    """(N_R_MAX, n): the optimised Scenario 1 row, then a zero row (unused by default)."""
    return _default_weights((regions or output_regions()).digest)


@lru_cache(maxsize=4)
def _default_weights(digest: str) -> np.ndarray:
    regions = regions_by_digest(digest)
    W = np.zeros((N_R_MAX, regions.n))
    shipped = json.loads(SHIPPED_WEIGHTS.read_text()) if SHIPPED_WEIGHTS.is_file() else {}
    if digest in shipped:  # an FMU: its build ran the search (half a second) once
        W[0] = shipped[digest]
        return W
    plant, gains = PlantParameters(), PaperGains()
    B0 = nominal_B0(regions, gains.beta0_ratio * plant.compressibility, plant.thickness)
    W[0] = optimise_weights(B0, scenario_pattern(1, regions.n)).W[0]
    return W


def shipped_weights(regions: OutputRegions) -> dict[str, bytes]:
    """The file an FMU's build ships as ``controller_fmu/default_weights.json``: the
    default W row for ``regions``, every float as its exact repr."""
    row = default_weights(regions)[0].tolist()
    return {"controller_fmu/default_weights.json":
            (json.dumps({regions.digest: row}) + "\n").encode()}


def inputs_of_region(i: int, m_u: int) -> tuple[str, ...]:
    """The inputs sigma[i+1] depends on."""
    return (f"y_u[{i + 1}]", f"r_u[{i + 1}]") if i < m_u else ("y_R[1]", "r_R[1]")


def controller_table(regions: OutputRegions | None = None) -> VariableTable:
    """The table for ``regions`` (default: the installed geometry's)."""
    return _controller_table((regions or output_regions()).digest)


@lru_cache(maxsize=4)
def _controller_table(digest: str) -> VariableTable:
    regions = regions_by_digest(digest)
    m, n, m_u = regions.m, regions.n, regions.m - 1
    plant, gains = PlantParameters(), PaperGains()
    pu = regions.names[:m_u]
    inputs = [f"y_u[{i + 1}]" for i in range(m_u)] + ["y_R[1]"] \
        + [f"r_u[{i + 1}]" for i in range(m_u)] + ["r_R[1]"] \
        + [f"D[{r + 1}]" for r in range(N_R_MAX)] + [f"Q_ff[{j + 1}]" for j in range(n)]
    all_in = tuple(inputs)

    def pressures(name: str, what: str) -> list[Var]:
        return [Var(f"{name}[{i + 1}]", "input", "continuous", "Pa",
                    f"{what} of region {pu[i]} (eq:output)", start=plant.initial_pressure,
                    display_unit="MPa") for i in range(m_u)]

    def rate(name: str, what: str) -> Var:
        return Var(f"{name}[1]", "input", "continuous", "1/s",
                   f"{what} of region {regions.names[-1]} (eq:output)",
                   start=plant.background_rate, display_unit="events/yr")

    # ----- inputs -----------------------------------------------------------------------
    rows = pressures("y_u", "measured average pressure") \
        + [rate("y_R", "measured average seismicity rate")] \
        + pressures("r_u", "reference pressure") + [rate("r_R", "reference seismicity rate")]
    rows += vector("D", N_R_MAX, causality="input", variability="continuous", unit="m3/s",
                   description="demand of row {i} of W Q = D (eq:restriction; > 0 injects)",
                   start=0.0, display_unit="Mm3/yr")
    rows += [Var(f"Q_ff[{j + 1}]", "input", "continuous", "m3/s",
                 f"feedforward rate of well {regions.well_names[j]} (> 0 injects); only its "
                 f"part with W Q_ff = 0 passes, so W Q = D stays exact (ours; 0: eq:Qr)",
                 start=0.0, display_unit="m3/d") for j in range(n)]
    # ----- outputs ----------------------------------------------------------------------
    rows += [Var(f"Q[{j + 1}]", "output", "continuous", "m3/s",
                 f"rate of well {regions.well_names[j]} (> 0 injects; eq:Qr)",
                 display_unit="m3/d", depends_on=all_in) for j in range(n)]
    rows += [Var(f"sigma[{i + 1}]", "output", "continuous", "Pa",
                 f"tracking error of region {regions.names[i]} (eq:error)", display_unit="MPa",
                 depends_on=inputs_of_region(i, m_u),
                 initial_depends_on=inputs_of_region(i, m_u) + (() if i < m_u else
                                                                ("gamma10", "R0star")))
             for i in range(m)]
    rows += [Var(f"nu[{i + 1}]", "output", "continuous", "Pa/s",
                 f"integral state nu of region {regions.names[i]} (eq:Qr); set by the "
                 f"samples before this step", display_unit="MPa/yr", depends_on=(),
                 initial_depends_on=()) for i in range(m)]
    rows += vector("demand_residual", N_R_MAX, causality="output", variability="continuous",
                   unit="m3/s", description="(W Q - D)[{i}]; 0 unless rate limits make the "
                   "demand infeasible, 0 for unused rows", depends_on=all_in,
                   display_unit="Mm3/yr")
    rows.append(Var("limit_active", "output", "discrete", "1",
                    "1 if a well-rate limit changed the last command, else 0", type="Integer",
                    depends_on=all_in))
    # ----- parameters -------------------------------------------------------------------
    def param(name, unit, description, start, **kw):
        return Var(name, "parameter", "fixed", unit, description, start=start, **kw)

    rows += [param(f"K1[{i + 1}]", "1", f"K1 diagonal entry {i + 1} in the normalised form "
                   f"(eq:Qr, eq:ks; see gain_pressure_unit, gain_time_unit)", gains.K1,
                   **RANGES["K1"]) for i in range(m)]
    rows += [param(f"K2[{i + 1}]", "1", f"K2 diagonal entry {i + 1} in the normalised form "
                   f"(eq:Qr, eq:ks)", gains.K2, **RANGES["K2"]) for i in range(m)]
    rows += [
        param("l", "1", "exponent parameter l of eq:Q: -1 super-twisting, 0 linear PI",
              gains.l, **RANGES["l"]),
        param("gain_pressure_unit", "Pa", "pressure unit P of the normalised gains: "
              "K1_SI = K1 P^(1-1/(1-l)) / T", PAPER_PRESSURE_UNIT, display_unit="MPa",
              **RANGES["gain_pressure_unit"]),
        param("gain_time_unit", "s", "time unit T of the normalised gains: "
              "K2_SI = K2 P^(1-(1+l)/(1-l)) / T^2", PAPER_TIME_UNIT, display_unit="d",
              **RANGES["gain_time_unit"]),
        param("beta0", "1/Pa", "nominal compressibility beta0 in B0 (eq:B01)",
              gains.beta0_ratio * plant.compressibility, display_unit="1/MPa",
              **RANGES["beta0"]),
        param("beta", "1/Pa", "compressibility assumed for the plant; checked beta0 < 2 beta "
              "(eq:constants)", plant.compressibility, display_unit="1/MPa", **RANGES["beta"]),
        param("thickness", "m", "reservoir thickness h: V_i = h A_i in B0 (appendix B)",
              plant.thickness, **RANGES["thickness"]),
        param("gamma10", "1/Pa", "nominal gamma1 in sigma_R (eq:error)",
              gains.gamma10_per_mpa / PAPER_PRESSURE_UNIT, display_unit="1/MPa",
              **RANGES["gamma10"]),
        param("R0star", "1/s", "nominal background rate R*0 in sigma_R (eq:error)",
              plant.background_rate, display_unit="events/yr", **RANGES["R0star"]),
        param("gamma1_max", "1/Pa", "upper bound gamma1^M of gamma1, for eq:constants",
              plant.gamma1_max, display_unit="1/MPa", **RANGES["gamma1_max"]),
        param("R_bound", "1/s", "assumed upper bound of the seismicity rate in the well "
              "supports of the SR region, for eq:constants",
              R_BOUND_IN_BACKGROUND_RATES * plant.background_rate, display_unit="events/yr",
              **RANGES["R_bound"]),
        param("n_demand", "1", f"number of demand rows used, 0..{N_R_MAX} (0: eq:Q)", 1,
              type="Integer", **RANGES["n_demand"]),
    ]
    W = default_weights(regions)
    rows += [param(f"W[{r + 1},{j + 1}]", "1", f"participation of well "
                   f"{regions.well_names[j]} in demand row {r + 1} (eq:restriction)",
                   float(W[r, j]), **RANGES["W"]) for r in range(N_R_MAX) for j in range(n)]
    rows += [param(f"B0_incidence[{i + 1},{j + 1}]", "1", f"weight of well "
                   f"{regions.well_names[j]} in B0 row {regions.names[i]} (eq:B01: 1 if its "
                   f"support lies in the region)", float(regions.incidence[i, j]),
                   **RANGES["B0_incidence"])
             for i in range(m) for j in range(n)]
    rows += [
        param("rate_limit", "1", "1: enforce |Q_i| <= Q_max with anti-windup; 0: no limit",
              0, type="Integer", **RANGES["rate_limit"]),
        param("Q_max", "m3/s", "well-rate limit, used when rate_limit = 1", 1.0,
              display_unit="m3/d", **RANGES["Q_max"]),
    ]
    return VariableTable(rows)
