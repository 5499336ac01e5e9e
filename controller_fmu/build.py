"""Build ``SuperTwistingController.fmu`` with pythonfmu and the complete model description.

The FMU carries the packages controller_fmu, reservoir (the geometry file and the
discretisation that B0 is built from) and fmi_facade. The FMU is rebuilt only when the
fingerprint of those sources changes.
"""
from __future__ import annotations

from pathlib import Path

import controller_fmu
import fmi_facade
import reservoir
from fmi_facade.build import build_if_stale

MODEL_IDENTIFIER = "SuperTwistingController"
PACKAGES = [Path(p.__file__).parent for p in (controller_fmu, reservoir, fmi_facade)]
DESCRIPTION = ("Sampled MIMO super-twisting output-feedback controller with demand rows "
               "(induced-seismicity control, eq:Qr)")


def build_controller_fmu(out_dir: str | Path, force: bool = False, geometry=None) -> Path:
    """``out_dir/SuperTwistingController.fmu``, reused when its fingerprint matches;
    ``geometry``: a geometry file other than the installed one (the FMU carries it)."""
    from reservoir.regions import output_regions
    regions, raw, identifier = output_regions(), None, MODEL_IDENTIFIER
    if geometry is not None and output_regions(str(geometry)).digest != regions.digest:
        regions, raw = output_regions(str(geometry)), Path(geometry).read_bytes()
        identifier = f"{MODEL_IDENTIFIER}_{regions.digest[:8]}"  # as cosim's model_identifier

    def table():
        from .table import controller_table  # needs the geometry: import only to build
        return controller_table(regions)

    def computed():
        from reservoir.fem import built_discretization  # the regions' level 0
        from reservoir.geometry import DEFAULT_GEOMETRY, load_geometry

        from .table import shipped_weights
        return {**shipped_weights(regions),
                **built_discretization(load_geometry(geometry or DEFAULT_GEOMETRY))}
    return build_if_stale("controller_fmu.fmu", identifier, table, DESCRIPTION,
                          PACKAGES, out_dir, force, regions.digest, raw, computed)
