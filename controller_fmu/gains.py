"""The paper's controller gains, the units they are written in, and their SI form.

Section 4.2 (Scenario 1) gives l = -1, K1 = 1.5e-2 I6, K2 = 1.1e-4 I6, beta0 = 0.8 beta,
gamma10 = 5.52e4 and R*0 = R*, without units. In eq:Qr the bracket
``-K1 |sigma|^a1 sign(sigma) + nu`` is a pressure rate (B0 Q), so with a pressure unit P
and a time unit T

    [K1] = P^(1 - a1) / T,   [K2] = P^(1 - a2) / T^2,   [nu] = P / T,
    a1 = 1 / (1 - l),   a2 = (1 + l) / (1 - l).

The gains converted to SI (Pa, s) are therefore (:func:`gains_to_si`)

    K1_SI = K1 P^(1 - a1) / T,   K2_SI = K2 P^(1 - a2) / T^2.

For l = -1 (a1 = 1/2, a2 = 0) the units are Pa^(1/2)/s and Pa/s^2. For l = 0 they are
1/s and 1/s^2. Because the SI unit of K1 depends on l, the FMU declares K1 and K2 in this
normalised form with two explicit scale parameters, P and T.

Which P and T the paper uses
----------------------------
P = 1 MPa. sigma_u is a pressure in MPa (beta is given in 1/MPa). sigma_R =
(y_R - r_R)/(gamma10 R*0) is in MPa too, since y_R/R*0 is dimensionless and gamma10 is
per MPa, like gamma1^M = 4.7 1/MPa. In SI, gamma10 = 5.52e4 1/MPa = 5.52e-2 1/Pa.

T = 1 day. The paper states no time unit for its gains. The evidence:

1. The gains follow Levant's classical super-twisting tuning, K1 = 1.5 sqrt(L) and
   K2 = 1.1 L, with L = 1e-4 exactly (1.5 sqrt(1e-4) = 1.5e-2, 1.1 * 1e-4 = 1.1e-4).
   Here L is the bound delta on ||dPsibar/dt|| in eq:Psi2bound, in P/T^2. The theorem
   needs K2 above that bound.
2. Size of the Groningen bound. The pressure falls by about 0.5 MPa/yr, driven by a
   demand of about 40 bcm/yr. The demand term B0 W^T (W W^T)^-1 D puts about 0.76 MPa/yr
   into each town region (2 of the 29 wells, on 40 of the 886 km^2). The monthly,
   strongly seasonal production changes this by tens of percent within a year, so
   ||dPsibar/dt|| is about 1 to 5 MPa/yr^2. The pressure references are sigmoids over
   15 years, so r_u'' adds only about 0.02 MPa/yr^2.
   The same L = 1e-4 P/T^2 in each candidate unit:

     T = 1 s  : L = 1e-4 MPa/s^2 ~ 1e11 MPa/yr^2. Absurd: the band K2 H^2 at H = 1 day
                is 8e5 MPa.
     T = 1 h  : 7.7e3 MPa/yr^2, 1e3 to 1e4 times the bound. With daily sampling, nu
                jumps by K2 H = 23 MPa/yr per step, 30 times the demand-driven rate.
                Q would then chatter far beyond what the paper shows ("the observed
                oscillations are due to the demand signal rather than the control").
     T = 1 day: 13.3 MPa/yr^2, 3 to 13 times the bound, as a designer would pick it.
                With H = 1 day, nu moves by 0.04 MPa/yr per step (5 % of the demand
                rate) and the sigma band K2 H^2 is 1.1e-4 MPa.
     T = 1 yr : 1e-4 MPa/yr^2, four orders below the bound, so no sliding mode. The
                reaching time 2 sqrt(|sigma|)/K1 would also be 133 years for
                sigma = 1 MPa, longer than the 31-year scenario.
3. The reaching time for T = 1 day, 133 days at 1 MPa, fits the paper's "stabilises in
   finite time" over 31 years.

``c_hy`` is given per hour, so T = 1 h was a candidate, but point 2 rules it out.
In SI, for l = -1: K1 = 1.5e-2 * 1e3 / 86400 = 1.736e-4 Pa^(1/2)/s, and
K2 = 1.1e-4 * 1e6 / 86400^2 = 1.474e-8 Pa/s^2.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reservoir.parameters import MPA, PlantParameters
from reservoir.units import SECONDS_PER_DAY

#: pressure unit of the paper's gains and errors [Pa]
PAPER_PRESSURE_UNIT = MPA
#: time unit of the paper's gains [s] (see the module docstring for the evidence)
PAPER_TIME_UNIT = SECONDS_PER_DAY


def exponents(l: float) -> tuple[float, float]:
    """(a1, a2) = (1/(1-l), (1+l)/(1-l)) of eq:Q / eq:Qr."""
    return 1.0 / (1.0 - l), (1.0 + l) / (1.0 - l)


def gains_to_si(K1, K2, l: float, pressure_unit: float = PAPER_PRESSURE_UNIT,
                time_unit: float = PAPER_TIME_UNIT) -> tuple[np.ndarray, np.ndarray]:
    """K1, K2 written for sigma in ``pressure_unit`` [Pa] and time in ``time_unit`` [s],
    converted to sigma in Pa and time in s (module docstring)."""
    a1, a2 = exponents(l)
    K1 = np.asarray(K1, float) * pressure_unit ** (1.0 - a1) / time_unit
    K2 = np.asarray(K2, float) * pressure_unit ** (1.0 - a2) / time_unit**2
    return K1, K2


@dataclass(frozen=True)
class PaperGains:
    """Section 4.2 (Scenario 1) design values, in the paper's units (MPa, day)."""

    #: exponent parameter l of eq:Q; -1 is the MIMO super-twisting law
    l: float = -1.0
    #: diagonal of K1 [MPa^(1-a1)/day]
    K1: float = 1.5e-2
    #: diagonal of K2 [MPa^(1-a2)/day^2]
    K2: float = 1.1e-4
    #: beta0 / beta (eq:constants needs < 2)
    beta0_ratio: float = 0.8
    #: gamma10 [1/MPa]
    gamma10_per_mpa: float = 5.52e4

    def si(self, m: int = 6, plant: PlantParameters = PlantParameters()) -> dict:
        """SI values: K1, K2 (m,), l, beta0 [1/Pa], gamma10 [1/Pa], R0star [1/s]."""
        K1, K2 = gains_to_si(np.full(m, self.K1), np.full(m, self.K2), self.l)
        return {"K1": K1, "K2": K2, "l": self.l,
                "beta0": self.beta0_ratio * plant.compressibility,
                "gamma10": self.gamma10_per_mpa / MPA,
                "R0star": plant.background_rate}
