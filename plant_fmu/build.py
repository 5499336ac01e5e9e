"""``build_plant_fmu(out_dir)``: write ``out_dir/ReservoirPlant.fmu`` (reused if up to date)."""
from __future__ import annotations

from pathlib import Path

import fmi_facade
from fmi_facade.build import build_if_stale

from . import fmu as plant_facade

PACKAGES = [Path(plant_facade.__file__).parent, Path(fmi_facade.__file__).parent]


def build_plant_fmu(out_dir: str | Path, force: bool = False) -> Path:
    cls = plant_facade.ReservoirPlant
    return build_if_stale("plant_fmu.fmu", plant_facade.MODEL_IDENTIFIER, lambda: cls.TABLE,
                          cls.description, PACKAGES, out_dir, force, cls.DIGEST)
