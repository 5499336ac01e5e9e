"""``build_plant_fmu(out_dir)``: write ``out_dir/ReservoirPlant.fmu`` (reused if up to date)."""
from __future__ import annotations

from pathlib import Path

import fmi_facade
from fmi_facade.build import build_fmu, fingerprint, fmu_fingerprint
from fmi_facade.model_description import model_description
from fmi_facade.variables import SECONDS_PER_DAY, SECONDS_PER_YEAR

from . import fmu as plant_facade

PACKAGES = [Path(plant_facade.__file__).parent, Path(fmi_facade.__file__).parent]


def build_plant_fmu(out_dir: str | Path, force: bool = False) -> Path:
    out_dir = Path(out_dir)
    target = out_dir / f"{plant_facade.MODEL_IDENTIFIER}.fmu"
    print_ = fingerprint(PACKAGES)
    if not force and fmu_fingerprint(target) == print_:
        return target
    cls = plant_facade.ReservoirPlant
    xml = model_description(cls.TABLE, plant_facade.MODEL_IDENTIFIER, cls.description,
                            fingerprint=print_, default_step=SECONDS_PER_DAY,
                            default_stop=31 * SECONDS_PER_YEAR,
                            generation_tool="induced-seismicity toolkit (pythonfmu)")
    return build_fmu("plant_fmu.fmu", plant_facade.MODEL_IDENTIFIER, PACKAGES, out_dir, xml,
                     print_)
