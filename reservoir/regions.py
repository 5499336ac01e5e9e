"""The output regions of eq:output as both FMUs see them: names, areas, which well lies in
which region, and the number of demand-row slots of the FMU interfaces.

The regions, their areas A_i [m^2] and the well supports come from
:func:`reservoir.fem.discretize` at level 0. Regions are unions of level-0 triangles, so
the areas are the same at every refinement level.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .fem import discretization
from .geometry import DEFAULT_GEOMETRY, Geometry, load_geometry

#: demand-row slots of the controller and signals interfaces (D[1..N_R_MAX]); the
#: controller's ``n_demand`` says how many a design uses
N_R_MAX = 2


@dataclass(frozen=True)
class OutputRegions:
    """The m = m_u + m_R output regions as the controller needs them."""

    names: tuple[str, ...]
    #: areas A_i [m^2], the pressure regions first, the seismicity region last
    area: np.ndarray
    #: +1 for a pressure row, -1 for the seismicity row (the sign in eq:B01)
    sign: np.ndarray
    #: e_ij (m, n): 1 where well j's support lies in region i
    incidence: np.ndarray
    well_names: tuple[str, ...]
    #: sha256 of the geometry file
    digest: str
    #: the reservoir's area [m^2] (more than area.sum() when a free remainder is left)
    total_area: float = 0.0
    #: the geometry file (None: given as bytes)
    path: str | None = None

    @property
    def m(self) -> int:
        return len(self.names)

    @property
    def n(self) -> int:
        return len(self.well_names)


@lru_cache(maxsize=4)
def output_regions(path: str | Path = DEFAULT_GEOMETRY) -> OutputRegions:
    return regions_of(load_geometry(path), str(path))


_BY_DIGEST: dict[str, OutputRegions] = {}


def known() -> list[OutputRegions]:
    """The regions this process has computed, for :func:`remember` in another one."""
    return list(_BY_DIGEST.values())


def remember(regions: list[OutputRegions]) -> None:
    """Take regions another process computed (:func:`known`): a process that draws a
    run's figures then needs no mesh (0.45 s of scikit-fem's import and a level-0
    discretisation where no stored one is at hand)."""
    for r in regions:
        _BY_DIGEST.setdefault(r.digest, r)


def regions_of(geometry: Geometry, path: str | None = None) -> OutputRegions:
    """The output regions of a geometry (kept per geometry digest). A well of the free
    remainder has no incidence: its column of B0 is zero."""
    if geometry.digest in _BY_DIGEST:
        return _BY_DIGEST[geometry.digest]
    disc = discretization(geometry, 0)
    m = geometry.n_pressure_regions + 1
    incidence = np.zeros((m, geometry.n_wells))
    held = disc.well_region < m
    incidence[disc.well_region[held], np.flatnonzero(held)] = 1.0
    sign = np.ones(m)
    sign[-1] = -1.0
    names = tuple(r.name for r in geometry.pressure_regions) + (geometry.seismicity_region_name,)
    area = disc.region_area[:m].copy()
    for a in (area, sign, incidence):
        a.flags.writeable = False
    regions = OutputRegions(names, area, sign, incidence, geometry.well_names, geometry.digest,
                            disc.area, path)
    _BY_DIGEST[geometry.digest] = regions
    return regions


def regions_by_digest(digest: str) -> OutputRegions:
    """The regions of a geometry already read (:func:`output_regions`, :func:`regions_of`)."""
    if digest not in _BY_DIGEST:
        output_regions()
    return _BY_DIGEST[digest]
