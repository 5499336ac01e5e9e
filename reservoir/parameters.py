"""Physical parameters of the plant, in SI units (m, s, Pa), validated in one place.

Defaults are the paper's section 4.1 values converted to SI; the conversion is written
out in each field's comment. ``thickness`` and ``initial_pressure`` are our choices (the
paper does not give them): see docs/models.md, "Model choices the paper leaves open".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .units import KM, MPA, SECONDS_PER_HOUR, SECONDS_PER_YEAR


#: the largest pressure limit accepted [Pa], 1 GPa: the lithostatic pressure some 40 km
#: down, beyond any reservoir
PRESSURE_LIMIT_MAX = 1e9


#: the finest mesh: level 6 has 4**6 times the base triangles (about 1 GB to factorise at
#: level 5 already)
MAX_REFINEMENT = 6


@dataclass(frozen=True)
class PlantParameters:
    #: hydraulic diffusivity c_hy [m^2/s]; paper: 4.4e-2 km^2/h
    diffusivity: float = 4.4e-2 * KM**2 / SECONDS_PER_HOUR
    #: mixture compressibility beta [1/Pa]; paper: 5.7e-4 1/MPa
    compressibility: float = 5.7e-4 / MPA
    #: reservoir thickness h [m] of the depth average (eq:diff2D); our choice, ~Slochteren sandstone
    thickness: float = 200.0
    #: gamma_1^M, inverse of the maximum background stress change [1/Pa]; paper: 4.7 1/MPa
    gamma1_max: float = 4.7 / MPA
    #: gamma_2, inverse characteristic number of events [1/event]; paper: 1.08e-2
    gamma2: float = 1.08e-2
    #: background seismicity rate R* [events/s]; paper: 0.99 events/yr
    background_rate: float = 0.99 / SECONDS_PER_YEAR
    #: initial pressure u^0, uniform [Pa]; our choice, ~35 MPa at Groningen's start (fig:uvalidation)
    initial_pressure: float = 35.0 * MPA
    #: refinement level: each level splits every triangle into four (0..MAX_REFINEMENT)
    refinement: int = 0
    #: largest internal time step [s]; a communication step is cut into equal sub-steps
    max_step: float = 86400.0
    #: multiplies the width of the event density d(x) of the geometry file (its spatial
    #: scale; 1 = as calibrated). An amplitude scale would duplicate gamma1_max.
    density_width_scale: float = 1.0
    #: lower pressure limit [Pa]; 0 = zero absolute pressure. A limit, not dynamics: the
    #: plant reports the area of the field below it (``area_below``), the run summaries
    #: whether it was crossed (``physical``), and cosim.optimal reads it as a bound
    u_lower: float = 0.0
    #: upper pressure limit [Pa]; the default initial pressure (35 MPa): no
    #: re-pressurising above the virgin pressure. Reported like u_lower (``area_above``)
    u_upper: float = 35.0 * MPA

    def __post_init__(self):
        positive = ("diffusivity", "compressibility", "thickness", "gamma1_max", "gamma2",
                    "background_rate", "max_step", "density_width_scale")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"{f.name} must be a finite number, got {value!r}")
            if f.name in positive and not value > 0:
                raise ValueError(f"{f.name} must be positive, got {value!r}")
        storage = self.compressibility * self.thickness
        if not (storage > 0 and math.isfinite(1.0 / storage)):
            raise ValueError(f"compressibility * thickness = {storage!r} 1/Pa m makes the "
                             f"source 1/(beta h) overflow")
        for name in ("u_lower", "u_upper"):
            value = getattr(self, name)
            if not 0.0 <= value <= PRESSURE_LIMIT_MAX:
                raise ValueError(f"{name} must be an absolute pressure in "
                                 f"0..{PRESSURE_LIMIT_MAX:g} Pa, got {value!r}")
        if not self.u_lower < self.u_upper:
            raise ValueError(f"u_lower must be below u_upper, got u_lower = {self.u_lower!r} Pa "
                             f"and u_upper = {self.u_upper!r} Pa")
        if int(self.refinement) != self.refinement or \
                not 0 <= self.refinement <= MAX_REFINEMENT:
            raise ValueError(f"refinement must be an integer in 0..{MAX_REFINEMENT}, got "
                             f"{_shown(self.refinement)}")


def _shown(number) -> str:
    """``number`` for a message: an integer of 300 digits (``--set plant.refinement=1e300``
    arrives as one) as a float, so that the message stays one readable line."""
    text = repr(number)
    return text if len(text) <= 20 else f"{float(number):.6g}"
