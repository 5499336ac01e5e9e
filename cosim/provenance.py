"""What a run's summary records of how it was made (summary.json, ``Result.summary``)."""
from __future__ import annotations

from .scenario import Scenario


def provenance(s: Scenario) -> dict:
    """What a summary records of how the run was made: the FMU parameters set outside
    the scenario's file (``--set``, ``set=``) with their values, every parameter the
    scenario gives the FMUs, and the versions of the packages that computed it."""
    from importlib.metadata import PackageNotFoundError, version
    versions = {}
    for package in ("induced-seismicity-cosim", "numpy", "scipy", "scikit-fem", "fmpy",
                    "pythonfmu"):
        try:
            versions[package] = version(package)
        except PackageNotFoundError:
            versions[package] = None
    overrides = {key: getattr(s, key.partition(".")[0]).get(key.partition(".")[2])
                 for key, _ in s.overridden}
    return {"overrides": overrides, "plant_parameters": dict(s.plant),
            "controller_parameters": dict(s.controller), "versions": versions}
