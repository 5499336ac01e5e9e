"""One-off calibration of the event density d(x) against the observed event count.

The paper fits d(x) to the observed event density (fig:density). We keep its shape, a
Gaussian around Loppersum over a small floor (see the geometry file), and fit only the
width so that the uncontrolled history gives the paper's 712 events from December 1991
to January 2023, with the seismicity clock started at R = R* in December 1991 (the
catalogue's start; the pressure runs from 1963). The count grows monotonically with the width (a wider d(x) means larger
gamma_1 over more of the field), so bisection finds it. The result is written into the
geometry file by hand; ``python -m plant_fmu.calibration`` repeats the fit.
"""
from __future__ import annotations

import dataclasses

from reservoir.geometry import Geometry, load_geometry
from reservoir.parameters import PlantParameters
from reservoir.production import OBSERVED_EVENTS, WINDOW

from .model import ReservoirModel
from .uncontrolled import run_history


def events_for_width(geometry: Geometry, width_km: float, params=PlantParameters(),
                     seismicity_start: float | None = WINDOW[0],
                     between: tuple[float, float] = WINDOW) -> float:
    """Events over ``between`` for the density width ``width_km``; ``seismicity_start``
    None runs the SR ODE from 1963 (the old reading)."""
    g = dataclasses.replace(geometry, density=dataclasses.replace(geometry.density,
                                                                   width_km=width_km))
    run = run_history(ReservoirModel(params, g), seismicity_start=seismicity_start)
    return run.events_between(*between)


def calibrate_width(geometry: Geometry | None = None, target: float = OBSERVED_EVENTS,
                    lo: float = 1.0, hi: float = 10.0, tol_km: float = 0.01) -> float:
    geometry = geometry or load_geometry()
    while hi - lo > tol_km:
        mid = 0.5 * (lo + hi)
        if events_for_width(geometry, mid) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


if __name__ == "__main__":
    g = load_geometry()
    width = calibrate_width(g)
    print(f"density width = {width:.2f} km gives {events_for_width(g, width):.1f} events "
          f"Dec 1991 - Jan 2023 from R = R* in Dec 1991 (target {OBSERVED_EVENTS}); "
          f"the geometry file has {g.density.width_km} km")
    before = (0.0, WINDOW[0])
    print(f"the old reading (SR from 1963) at that width: "
          f"{events_for_width(g, width, seismicity_start=None, between=before):.1f} events "
          f"1963 - Dec 1991, {events_for_width(g, width, seismicity_start=None):.1f} in the "
          f"window")
