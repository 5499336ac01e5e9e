"""``build_plant_fmu(out_dir)``: write ``out_dir/ReservoirPlant.fmu`` (reused if up to date)."""
from __future__ import annotations

from pathlib import Path

import fmi_facade
import plant_fmu
import reservoir
from fmi_facade.build import build_if_stale
from reservoir.fem import built_discretization

from . import fmu as plant_facade

PACKAGES = [Path(p.__file__).parent for p in (plant_fmu, reservoir, fmi_facade)]


def build_plant_fmu(out_dir: str | Path, force: bool = False, geometry=None) -> Path:
    """``geometry``: a geometry file other than the installed one (the FMU carries it)."""
    cls = plant_facade.ReservoirPlant
    raw, identifier = None, plant_facade.MODEL_IDENTIFIER
    if geometry is not None and Path(geometry).read_bytes() != cls.GEOMETRY.raw:
        raw = Path(geometry).read_bytes()
        cls = cls.for_geometry(raw)
        identifier = f"{identifier}_{cls.DIGEST[:8]}"  # cosim.engine.fmus.model_identifier
    return build_if_stale("plant_fmu.fmu", identifier, lambda: cls.TABLE,
                          cls.description, PACKAGES, out_dir, force, cls.DIGEST, raw,
                          lambda: built_discretization(cls.GEOMETRY))
